"""Safe checkpoint I/O: any pytree to flax msgpack (no pickle), written atomically."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any, TypeVar

import jax
import numpy as np
from flax import serialization

T = TypeVar("T")


def _to_numpy(tree: Any) -> Any:
    return jax.tree_util.tree_map(np.asarray, tree)


def save_pytree(path: str | Path, tree: Any) -> Path:
    """Write ``tree`` (arrays, dataclass pytrees, PRNG keys as uint32 arrays) to ``path``.

    The file is written to a temporary name and renamed, so a crash never leaves half a file.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = serialization.msgpack_serialize(serialization.to_state_dict(_to_numpy(tree)))
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=out.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def load_pytree(path: str | Path, template: T) -> T:
    """Read a pytree saved by :func:`save_pytree` into the structure of ``template``."""
    raw = serialization.msgpack_restore(Path(path).read_bytes())
    return serialization.from_state_dict(template, raw)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` via a temporary file and a rename."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=out.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out

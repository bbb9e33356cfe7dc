"""Atomic file writes and safe serialisation, shared by every layer (a leaf module).

Pytrees go to flax msgpack (never pickle); JSON documents are written atomically, so a crash
leaves the old file or the new one, never half of either.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, TypeVar

import jax
import numpy as np
from flax import serialization

T = TypeVar("T")


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename.

    A crash never leaves half a file: readers see the old content or the new one.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=out.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def save_pytree(path: str | Path, tree: Any) -> Path:
    """Write ``tree`` (arrays, dataclass pytrees, PRNG keys as uint32 arrays) to ``path``."""
    host = jax.tree_util.tree_map(np.asarray, tree)
    data = serialization.msgpack_serialize(serialization.to_state_dict(host))
    return write_bytes_atomic(path, data)


def load_pytree(path: str | Path, template: T) -> T:
    """Read a pytree saved by :func:`save_pytree` into the structure of ``template``."""
    raw = serialization.msgpack_restore(Path(path).read_bytes())
    return serialization.from_state_dict(template, raw)


def to_jsonable(value: Any) -> Any:
    """``value`` with arrays and NumPy scalars turned into (nested) Python lists and numbers."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray | np.generic | jax.Array):
        return np.asarray(value).tolist()
    return value


def write_json_atomic(path: str | Path, data: Any, indent: int | None = 2) -> Path:
    """Write ``data`` (arrays allowed, see :func:`to_jsonable`) as JSON to ``path`` atomically."""
    return write_text_atomic(path, json.dumps(to_jsonable(data), indent=indent))


def read_json(path: str | Path) -> Any:
    """Read a JSON document written by :func:`write_json_atomic`."""
    return json.loads(Path(path).read_text())

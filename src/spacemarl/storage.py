"""Atomic file writes and safe serialisation, shared by every layer (a leaf module).

Pytrees go to flax msgpack (never pickle); JSON documents are written atomically, so a crash
leaves the old file or the new one, never half of either. A *checked* pytree file
(:func:`save_checked_pytree`, used for training checkpoints) wraps the msgpack payload with its
SHA-256, so a flipped byte or an edited file is refused on reading instead of trusted. Every
reader names the file when its content cannot be read (``ValueError: <path>: …``).
"""

from __future__ import annotations

import hashlib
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


def check_writable_dir(path: str | Path, what: str = "output folder") -> Path:
    """Check, without creating anything, that ``path`` is (or can be made) a writable folder.

    The first existing folder on the way must be a folder (not a file) this process may write
    into. Called before anything compiles or trains, so a bad ``--out`` fails in a second with a
    message instead of a traceback after the first chunk.

    Raises:
        ValueError: naming ``path``: a file stands where a folder is needed, or the folder
            cannot be written.
    """
    target = Path(path)
    probe = target
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        where = "" if probe == target else f" (its part {probe} is a file)"
        raise ValueError(f"{what} {target} cannot be a folder{where}; choose a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        where = "" if probe == target else f" ({probe}, where it would be made, is not writable)"
        raise ValueError(f"{what} {target} is not writable{where}; choose another folder")
    return target


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def save_pytree(path: str | Path, tree: Any) -> Path:
    """Write ``tree`` (arrays, dataclass pytrees, PRNG keys as uint32 arrays) to ``path``."""
    host = jax.tree_util.tree_map(np.asarray, tree)
    data = serialization.msgpack_serialize(serialization.to_state_dict(host))
    return write_bytes_atomic(path, data)


CHECKED_FORMAT = "spacemarl.checked-msgpack/1"


def read_msgpack(path: str | Path) -> Any:
    """The raw state dict of a msgpack file; ``ValueError`` naming the file if it is corrupt."""
    source = Path(path)
    data = source.read_bytes()
    try:
        return serialization.msgpack_restore(data)
    except Exception as error:  # msgpack raises several unrelated types for bad input
        raise ValueError(
            f"{source}: not a readable msgpack file ({type(error).__name__}: {error}); it is "
            "truncated or damaged"
        ) from None


def load_pytree(path: str | Path, template: T) -> T:
    """Read a pytree saved by :func:`save_pytree` into the structure of ``template``."""
    raw = read_msgpack(path)
    try:
        return serialization.from_state_dict(template, raw)
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{path}: does not hold the expected structure ({error})") from None


def save_checked_pytree(path: str | Path, tree: Any) -> Path:
    """Write ``tree`` like :func:`save_pytree`, wrapped with the payload's SHA-256.

    The file is ``msgpack({"format": CHECKED_FORMAT, "sha256": hex, "payload": bytes})`` with
    ``payload`` the msgpack of the tree; :func:`read_checked_pytree` refuses a file whose
    payload no longer matches its checksum. One file, written atomically: the checksum can
    never belong to another version of the payload.
    """
    host = jax.tree_util.tree_map(np.asarray, tree)
    payload = serialization.msgpack_serialize(serialization.to_state_dict(host))
    wrapper = {
        "format": CHECKED_FORMAT,
        "sha256": hashlib.sha256(payload).hexdigest(),
        "payload": payload,
    }
    return write_bytes_atomic(path, serialization.msgpack_serialize(wrapper))


def read_checked_pytree(path: str | Path) -> Any:
    """The raw state dict written by :func:`save_checked_pytree`, after checking its SHA-256.

    Raises:
        ValueError: naming the file — it is not readable msgpack, not a checked file, or its
            payload does not match the checksum written with it (edited or damaged).
    """
    outer = read_msgpack(path)
    if not isinstance(outer, dict) or outer.get("format") != CHECKED_FORMAT:
        raise ValueError(
            f"{path}: not a checksummed spacemarl file (format {CHECKED_FORMAT!r} expected)"
        )
    payload = outer.get("payload")
    if not isinstance(payload, bytes):
        raise ValueError(f"{path}: the checksummed file has no payload")
    digest = hashlib.sha256(payload).hexdigest()
    if digest != outer.get("sha256"):
        raise ValueError(
            f"{path}: checksum mismatch (stored sha256 {outer.get('sha256')}, content {digest}): "
            "the file was changed or damaged after it was written; it is not used"
        )
    try:
        return serialization.msgpack_restore(payload)
    except Exception as error:
        raise ValueError(f"{path}: the payload is not readable msgpack ({error})") from None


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
    """Read a JSON document written by :func:`write_json_atomic`.

    Raises:
        FileNotFoundError: the file is missing.
        ValueError: naming the file, when it is not valid UTF-8 JSON (truncated or damaged).
    """
    source = Path(path)
    try:
        return json.loads(source.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{source}: not a readable JSON file ({error})") from None

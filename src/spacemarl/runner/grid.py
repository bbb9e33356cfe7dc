"""Experiment grids: cells, their result files, and the in-process backend.

A *cell* is one point of an experiment grid (environment preset × parameters × reward structure
× algorithm); its seeds are vmapped inside the cell function. A cell function is a module-level
callable ``fn(cell_dir: Path, **kwargs) -> dict`` importable in a fresh process; it writes any
artefacts (policies, curves) under ``cell_dir`` and returns a JSON-serialisable result. The
runner writes ``<out_dir>/results/<key>.json`` atomically once the function returns, so a rerun
of the same folder skips finished cells and a crash loses at most the cells in flight.
"""

from __future__ import annotations

import importlib
import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spacemarl.storage import read_json, write_text_atomic

_KEY = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.=+,-]*$")
RESULT_FORMAT = "spacemarl.cell-result/1"


@dataclass(frozen=True)
class Cell:
    """One grid cell: a unique file-safe ``key``, the function ``"module:function"``, kwargs."""

    key: str
    fn: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not _KEY.match(self.key):
            raise ValueError(
                f"Cell.key = {self.key!r} is not allowed; expected letters, digits and _.=+,- "
                "(a file name), starting with a letter or digit"
            )
        if self.fn.count(":") != 1:
            raise ValueError(f"Cell.fn = {self.fn!r} is not allowed; expected 'module:function'")
        try:
            json.dumps(dict(self.kwargs))
        except TypeError as error:
            raise ValueError(
                f"Cell.kwargs of {self.key!r} must be JSON-serialisable: {error}"
            ) from error

    def to_json(self) -> dict[str, Any]:
        """The cell as plain JSON (it is stored beside its result)."""
        return {"key": self.key, "fn": self.fn, "kwargs": dict(self.kwargs)}


def resolve(fn: str) -> Callable[..., dict[str, Any]]:
    """Import ``"module:function"`` and return the function."""
    module_name, _, attr = fn.partition(":")
    function = getattr(importlib.import_module(module_name), attr, None)
    if not callable(function):
        raise ValueError(f"Cell.fn = {fn!r}: {module_name} has no function {attr!r}")
    return function


def result_path(out_dir: str | Path, key: str) -> Path:
    """Where the result of cell ``key`` lives: ``<out_dir>/results/<key>.json``."""
    return Path(out_dir) / "results" / f"{key}.json"


def cell_dir(out_dir: str | Path, key: str) -> Path:
    """The artefact folder of cell ``key``: ``<out_dir>/cells/<key>/``."""
    return Path(out_dir) / "cells" / key


def load_result(out_dir: str | Path, cell: Cell) -> dict[str, Any] | None:
    """The stored result of ``cell``, or None when it has not finished.

    A stored result of a different cell under the same key is an error, not a silent reuse.
    """
    path = result_path(out_dir, cell.key)
    if not path.exists():
        return None
    stored = read_json(path)
    if not isinstance(stored, dict) or stored.get("format") != RESULT_FORMAT:
        raise ValueError(f"{path}: not a {RESULT_FORMAT} file; delete it to rerun the cell")
    missing = [k for k in ("cell", "result") if k not in stored]
    if missing:
        raise ValueError(
            f"{path}: the result file lacks the key(s) {missing}; it is damaged — delete it to "
            "rerun the cell"
        )
    if stored.get("cell") != cell.to_json():
        raise ValueError(
            f"{path} holds a result of a different cell ({stored.get('cell')}); expected "
            f"{cell.to_json()} — use a fresh experiment folder or delete the stale file"
        )
    result: dict[str, Any] = stored["result"]
    return result


class CellError(RuntimeError):
    """A cell failed: its function raised, or its worker died more often than allowed."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"cell {key!r}: {message}")
        self.key = key


def cell_from_json(data: Mapping[str, Any]) -> Cell:
    """Inverse of :meth:`Cell.to_json` (how a cell travels to a worker process)."""
    return Cell(key=data["key"], fn=data["fn"], kwargs=dict(data["kwargs"]))


def execute_cell(out_dir: str | Path, cell: Cell) -> dict[str, Any]:
    """Run one cell in this process and store its result atomically; returns the result."""
    folder = cell_dir(out_dir, cell.key)
    folder.mkdir(parents=True, exist_ok=True)
    result = resolve(cell.fn)(folder, **dict(cell.kwargs))
    payload = {"format": RESULT_FORMAT, "cell": cell.to_json(), "result": result}
    write_text_atomic(result_path(out_dir, cell.key), json.dumps(payload, indent=1))
    return result


def execute_cell_once(out_dir: str | Path, cell: Cell) -> dict[str, Any]:
    """:func:`execute_cell` unless the cell's result is already on disk (then that result).

    Workers call this: an attempt that was killed after writing its result is not rerun, and a
    retried cell never produces a second, different result file.
    """
    stored = load_result(out_dir, cell)
    if stored is not None:
        return stored
    return execute_cell(out_dir, cell)


def check_cells(cells: Sequence[Cell]) -> None:
    """Refuse a grid with repeated keys (two cells would share one result file)."""
    seen: set[str] = set()
    for cell in cells:
        if cell.key in seen:
            raise ValueError(f"grid: cell key {cell.key!r} appears twice")
        seen.add(cell.key)

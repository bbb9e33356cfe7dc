"""``run_grid``: skip finished cells, run the rest on a backend, return every result."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from spacemarl.runner.grid import Cell, check_cells, execute_cell, load_result

BACKENDS: tuple[str, ...] = ("inprocess",)


def run_grid(
    cells: Sequence[Cell],
    out_dir: str | Path,
    *,
    backend: str = "inprocess",
    progress: bool = True,
) -> dict[str, dict[str, Any]]:
    """Run every unfinished cell of ``cells`` and return ``{key: result}`` in grid order.

    Finished cells (a result file under ``<out_dir>/results/``) are loaded, not rerun.
    """
    if backend not in BACKENDS:
        raise ValueError(f"run_grid: backend = {backend!r} is not allowed; expected {BACKENDS}")
    check_cells(cells)
    results: dict[str, dict[str, Any]] = {}
    todo: list[Cell] = []
    for cell in cells:
        stored = load_result(out_dir, cell)
        if stored is None:
            todo.append(cell)
        else:
            results[cell.key] = stored
    bar = tqdm(total=len(cells), initial=len(results), desc="cells", disable=not progress)
    for cell in todo:
        bar.set_postfix_str(cell.key)
        results[cell.key] = execute_cell(out_dir, cell)
        bar.update(1)
    bar.close()
    return {cell.key: results[cell.key] for cell in cells}

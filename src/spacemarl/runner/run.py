"""``run_grid``: skip finished cells, run the rest on a backend, return every result."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from spacemarl.runner.grid import Cell, check_cells, execute_cell, load_result

BACKENDS: tuple[str, ...] = ("inprocess", "pool", "ray")
DEFAULT_RETRIES = 2


def default_workers() -> int:
    """Worker processes when none are asked for: the cores this process may use."""
    if hasattr(os, "sched_getaffinity"):
        return max(len(os.sched_getaffinity(0)), 1)
    return os.cpu_count() or 1


def run_grid(
    cells: Sequence[Cell],
    out_dir: str | Path,
    *,
    backend: str = "inprocess",
    progress: bool = True,
    workers: int | None = None,
    retries: int = DEFAULT_RETRIES,
    address: str | None = None,
    object_store_memory: int | None = None,
) -> dict[str, dict[str, Any]]:
    """Run every unfinished cell of ``cells`` and return ``{key: result}`` in grid order.

    Finished cells (a result file under ``<out_dir>/results/``) are loaded, not rerun; every
    other cell's result file is written atomically by whoever runs it, as soon as it ends.

    Args:
        cells: the grid; keys must be unique.
        out_dir: the experiment folder (``results/<key>.json``, ``cells/<key>/``).
        backend: ``"inprocess"`` (cells one after the other in this process), ``"pool"``
            (spawned local worker processes) or ``"ray"`` (Ray tasks).
        progress: draw a progress bar over cells.
        workers: worker processes of ``pool`` / CPUs of a local Ray instance (default: the
            usable cores); with ``address``, the most cells in flight at once.
        retries: how often a cell whose worker process died is run again (``pool``, ``ray``)
            before a :class:`~spacemarl.runner.grid.CellError` naming it is raised.
        address: Ray only: join this running cluster instead of starting a local instance.
        object_store_memory: Ray only: bytes of a local instance's object store.
    """
    if backend not in BACKENDS:
        raise ValueError(f"run_grid: backend = {backend!r} is not allowed; expected {BACKENDS}")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ValueError(f"run_grid: workers = {workers!r} is not allowed; expected ≥ 1")
    if isinstance(retries, bool) or retries < 0:
        raise ValueError(f"run_grid: retries = {retries!r} is not allowed; expected ≥ 0")
    if backend != "ray" and (address is not None or object_store_memory is not None):
        raise ValueError(
            f"run_grid: address / object_store_memory apply to backend 'ray', not {backend!r}"
        )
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

    def done(cell: Cell, result: dict[str, Any]) -> None:
        results[cell.key] = result
        bar.set_postfix_str(cell.key)
        bar.update(1)

    try:
        if not todo:
            pass
        elif backend == "inprocess":
            for cell in todo:
                bar.set_postfix_str(cell.key)
                try:
                    result = execute_cell(out_dir, cell)
                except Exception as error:
                    error.add_note(f"in grid cell {cell.key!r} ({cell.fn})")
                    raise
                done(cell, result)
        elif backend == "pool":
            from spacemarl.runner.pool import run_pool

            run_pool(todo, out_dir, done, workers=workers or default_workers(), retries=retries)
        else:
            from spacemarl.runner.ray_tasks import run_ray

            run_ray(
                todo,
                out_dir,
                done,
                workers=workers,
                retries=retries,
                address=address,
                object_store_memory=object_store_memory,
            )
    finally:
        bar.close()
    return {cell.key: results[cell.key] for cell in cells}

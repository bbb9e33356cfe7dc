"""The ``ray`` backend: one Ray task per cell (needs the optional extra ``spacemarl[ray]``).

Without ``address`` the runner starts a local Ray instance (``num_cpus = workers``, a bounded
object store, no dashboard) and shuts it down when the grid ends; with ``address`` it joins that
cluster and only disconnects; when this process is already connected to Ray (``ray.init`` was
called by the caller) that connection is used and left open. Every task runs in a worker whose
environment has one XLA thread (:func:`worker_environment`, passed as the task's
``runtime_env``) and writes its own cell's result file. Ray retries a task whose worker process
died (``max_retries = retries``); an exception raised by the cell function is not retried.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from spacemarl.runner.grid import Cell, CellError
from spacemarl.runner.worker import run_cell_json, worker_environment

OnDone = Callable[[Cell, dict[str, Any]], None]
# Results are small JSON dicts; the store only needs room for those and Ray's own objects.
DEFAULT_OBJECT_STORE_BYTES = 256 * 1024**2


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as error:
        raise ImportError(
            "backend 'ray' needs Ray: pip install 'spacemarl[ray]' (or pip install 'ray>=2.40')"
        ) from error
    return ray


def run_ray(
    cells: Sequence[Cell],
    out_dir: str | Path,
    on_done: OnDone,
    *,
    workers: int | None,
    retries: int,
    address: str | None = None,
    object_store_memory: int | None = None,
) -> None:
    """Run ``cells`` as Ray tasks; ``on_done(cell, result)`` as each one ends (any order).

    Args:
        cells: the cells to run.
        out_dir: the experiment folder (it must be reachable by the workers: a shared file
            system on a multi-node cluster).
        on_done: called in this process with every finished cell's result.
        workers: CPUs of the local instance (default: this machine's cores); with ``address``,
            at most this many cells in flight at once (default: as many as the cluster takes).
        retries: times a cell is retried when its worker process dies.
        address: a Ray cluster to join (``"ray://host:10001"``, ``"host:6379"`` or ``"auto"``).
        object_store_memory: bytes of the local instance's object store (default 256 MiB).

    Raises:
        CellError: a cell function raised, or its worker died more than ``retries`` times.
    """
    if retries < 0 or (workers is not None and workers < 1):
        raise ValueError(f"ray: workers = {workers} must be ≥ 1 and retries = {retries} ≥ 0")
    ray = _import_ray()
    owned = not ray.is_initialized()
    if owned and address is not None:
        ray.init(address=address)
    elif owned:
        ray.init(
            num_cpus=workers or os.cpu_count() or 1,
            object_store_memory=object_store_memory or DEFAULT_OBJECT_STORE_BYTES,
            include_dashboard=False,
        )
    in_flight: dict[Any, Cell] = {}
    try:
        task = ray.remote(run_cell_json).options(
            num_cpus=1,
            max_retries=retries,
            retry_exceptions=False,
            runtime_env={"env_vars": worker_environment()},
            name="spacemarl-cell",
        )
        # A local instance's num_cpus already bounds concurrency; elsewhere ``workers`` caps it.
        local = owned and address is None
        limit = workers if workers is not None and not local else max(len(cells), 1)
        pending = list(cells)
        paths = list(sys.path)
        while pending or in_flight:
            while pending and len(in_flight) < limit:
                cell = pending.pop(0)
                in_flight[task.remote(str(out_dir), cell.to_json(), paths)] = cell
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in ready:
                cell = in_flight.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as error:
                    raise CellError(cell.key, f"the cell function raised:\n{error}") from error
                except ray.exceptions.RayError as error:
                    raise CellError(
                        cell.key,
                        f"its Ray task failed after retries = {retries} "
                        f"({type(error).__name__}): {error}",
                    ) from error
                on_done(cell, result)
    except BaseException:
        for ref in in_flight:  # lost cells: the next run of the grid does them again
            with contextlib.suppress(Exception):  # already finished or gone
                ray.cancel(ref, force=True)
        raise
    finally:
        if owned:
            ray.shutdown()

"""The ``pool`` backend: cells on a local pool of *spawned* worker processes.

Workers are started with the ``spawn`` method — never ``fork``, which would copy a parent whose
JAX runtime already holds threads and locks — and with :func:`worker_environment` (one XLA
thread each, the shared compilation cache) in place before they import JAX. Each worker runs
one cell at a time and writes that cell's result file itself; the parent only collects what the
worker sends back. The parent watches every worker's process: a worker that dies (SIGKILL, a
segfault, the out-of-memory killer) loses only the cell it was running, which goes back to the
front of the queue on a fresh worker, at most ``retries`` times. Each worker in turn watches its
parent: when the parent dies (SIGKILL included) the worker exits at once, also in the middle of
a cell, so no orphan keeps computing beside a resumed run.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import threading
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any

from spacemarl.runner.grid import Cell, CellError
from spacemarl.runner.worker import run_cell_json, worker_environment

OnDone = Callable[[Cell, dict[str, Any]], None]


PARENT_GONE_EXIT = 75  # a worker's exit status when its parent died


def _watch_parent(parent_pid: int) -> None:
    """Exit this process as soon as the parent process ``parent_pid`` is gone.

    A daemon thread waits on the parent's sentinel (ready when the parent ends, however it
    ends), so a worker never outlives a killed parent, even while a cell computes. The pid
    check covers a parent handle that could not be had.
    """
    parent = mp.parent_process()

    def watch() -> None:
        if parent is not None:
            wait([parent.sentinel])
        else:
            while os.getppid() == parent_pid:
                threading.Event().wait(0.5)
        os._exit(PARENT_GONE_EXIT)  # no cleanup: the cell in flight is lost, as on SIGKILL

    threading.Thread(target=watch, name="spacemarl-parent-watch", daemon=True).start()


def _worker_main(conn: Connection, sys_path: list[str], parent_pid: int | None = None) -> None:
    """Body of one pool worker: run the cells the parent sends until it sends ``None``."""
    _watch_parent(os.getppid() if parent_pid is None else parent_pid)
    while True:
        try:
            task = conn.recv()
        except EOFError:  # the parent went away
            return
        if task is None:
            return
        out_dir, cell_json = task
        try:
            result = run_cell_json(out_dir, cell_json, sys_path)
        except Exception:
            conn.send(("error", traceback.format_exc()))
        else:
            conn.send(("ok", result))


@contextmanager
def _environment(extra: Mapping[str, str]) -> Iterator[None]:
    """Set ``extra`` in ``os.environ`` for the duration (a spawned child copies it at start)."""
    saved = {name: os.environ.get(name) for name in extra}
    os.environ.update(extra)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@dataclass
class _Worker:
    process: BaseProcess
    conn: Connection
    cell: Cell | None = None


def _start_worker(context: Any, env: Mapping[str, str]) -> _Worker:
    parent_end, child_end = context.Pipe(duplex=True)
    process = context.Process(
        target=_worker_main,
        args=(child_end, list(sys.path), os.getpid()),
        name="spacemarl-pool-worker",
        daemon=True,
    )
    with _environment(env):
        process.start()
    child_end.close()
    return _Worker(process, parent_end)


def _stop(pool: list[_Worker], *, graceful: bool) -> None:
    for worker in pool:
        if graceful and worker.process.is_alive():
            with suppress(OSError):  # it died meanwhile (BrokenPipeError is an OSError)
                worker.conn.send(None)
        else:
            worker.process.terminate()
    for worker in pool:
        worker.process.join(timeout=10 if graceful else 5)
        if worker.process.is_alive():
            worker.process.kill()
            worker.process.join()
        worker.conn.close()


def run_pool(
    cells: Sequence[Cell],
    out_dir: str | Path,
    on_done: OnDone,
    *,
    workers: int,
    retries: int,
) -> None:
    """Run ``cells`` on ``workers`` spawned processes; ``on_done(cell, result)`` as each ends.

    Raises:
        CellError: a cell function raised (its traceback is in the message; the pool is
            stopped, cells in flight are lost and run again by the next call), or a cell's
            worker died more than ``retries`` times.
    """
    if workers < 1 or retries < 0:
        raise ValueError(f"pool: workers = {workers} must be ≥ 1 and retries = {retries} ≥ 0")
    context = mp.get_context("spawn")
    env = worker_environment()
    queue: deque[Cell] = deque(cells)
    deaths: dict[str, int] = {}
    pool: list[_Worker] = []
    graceful = False
    try:
        while queue or any(w.cell is not None for w in pool):
            for worker in pool:
                if worker.cell is None and queue:
                    worker.cell = queue.popleft()
                    worker.conn.send((str(out_dir), worker.cell.to_json()))
            while queue and len(pool) < workers:
                worker = _start_worker(context, env)
                worker.cell = queue.popleft()
                worker.conn.send((str(out_dir), worker.cell.to_json()))
                pool.append(worker)
            busy = [w for w in pool if w.cell is not None]
            wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for worker in busy:
                cell = worker.cell
                assert cell is not None
                message, closed = None, False
                if worker.conn.poll():
                    try:
                        message = worker.conn.recv()
                    except EOFError:  # the worker's end closed: it died or is dying
                        closed = True
                if message is not None:
                    status, payload = message
                    if status == "error":
                        raise CellError(cell.key, f"the cell function raised:\n{payload}")
                    worker.cell = None
                    on_done(cell, payload)
                elif closed or not worker.process.is_alive():
                    worker.process.join(timeout=30)
                    if worker.process.is_alive():
                        worker.process.kill()
                        worker.process.join()
                    code = worker.process.exitcode
                    deaths[cell.key] = deaths.get(cell.key, 0) + 1
                    worker.conn.close()
                    pool.remove(worker)
                    if deaths[cell.key] > retries:
                        raise CellError(
                            cell.key,
                            f"its worker died {deaths[cell.key]} times (last exit code {code}); "
                            f"gave up after retries = {retries}",
                        )
                    queue.appendleft(cell)
        graceful = True
    finally:
        _stop(pool, graceful=graceful)

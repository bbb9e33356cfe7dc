"""What every worker process (pool or Ray) gets before it imports JAX.

Each worker runs one cell at a time with its seeds vmapped, so XLA's own thread pools are
limited to one thread per worker: ``workers`` processes then share the cores instead of each
one spawning a thread per core and thrashing. The environment has to be in place before JAX is
imported in the worker, which is why it is handed to the process at start rather than set by
the worker itself.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spacemarl.runner.grid import cell_from_json, execute_cell_once

# XLA flags that make the CPU backend single-threaded in each worker.
WORKER_XLA_FLAGS: tuple[str, ...] = (
    "--xla_cpu_multi_thread_eigen=false",
    "intra_op_parallelism_threads=1",
)
# Other libraries' thread pools (NumPy's BLAS) limited the same way.
_THREAD_VARS: tuple[str, ...] = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
DEFAULT_JAX_CACHE = Path.home() / ".cache" / "spacemarl" / "jax"


def worker_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment variables a worker process starts with (added to the parent's).

    ``XLA_FLAGS`` keeps the parent's other flags and adds :data:`WORKER_XLA_FLAGS`;
    ``JAX_COMPILATION_CACHE_DIR`` is the parent's, or ``~/.cache/spacemarl/jax``, so workers
    share compiled programs across cells and runs; BLAS/OpenMP pools get one thread.
    """
    env = dict(os.environ if base is None else base)
    ours = {flag.split("=")[0] for flag in WORKER_XLA_FLAGS}
    kept = [f for f in env.get("XLA_FLAGS", "").split() if f.split("=")[0] not in ours]
    out = {
        "XLA_FLAGS": " ".join([*kept, *WORKER_XLA_FLAGS]),
        "JAX_COMPILATION_CACHE_DIR": env.get("JAX_COMPILATION_CACHE_DIR", str(DEFAULT_JAX_CACHE)),
    }
    out.update({name: "1" for name in _THREAD_VARS})
    return out


def extend_sys_path(paths: Sequence[str]) -> None:
    """Append the parent's import paths this process lacks (cell functions must resolve here).

    Appended, not prepended, so a worker's own installation is never shadowed; a path that
    does not exist on this machine (a remote Ray node) is harmless.
    """
    for entry in paths:
        if entry not in sys.path:
            sys.path.append(entry)


def run_cell_json(out_dir: str, cell_json: dict[str, Any], sys_path: Sequence[str]) -> Any:
    """Worker entry point: rebuild the cell, run it unless already finished, write its result."""
    extend_sys_path(sys_path)
    return execute_cell_once(out_dir, cell_from_json(cell_json))

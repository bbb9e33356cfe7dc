"""Tiny cell functions for the runner tests (pure Python/NumPy, importable as ``runner.cells``).

Each call leaves a marker file under ``calls_dir`` so a test can count how often a cell ran,
whatever process ran it.
"""

from __future__ import annotations

import os
import signal
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np


def _mark(calls_dir: str, key: str) -> None:
    folder = Path(calls_dir) / key
    folder.mkdir(parents=True, exist_ok=True)
    (folder / uuid.uuid4().hex).touch()


def calls(calls_dir: str | Path, key: str) -> int:
    """How many times cell ``key`` was invoked (to the end of its function's first line)."""
    folder = Path(calls_dir) / key
    return len(list(folder.iterdir())) if folder.exists() else 0


def square(cell_dir: Path, *, x: int, calls_dir: str, key: str) -> dict[str, Any]:
    """``x²`` and a seeded NumPy draw (the same in any process), with an artefact file."""
    _mark(calls_dir, key)
    draws = np.random.default_rng(x).normal(size=3)
    (cell_dir / "artefact.txt").write_text(str(x))
    return {"x": x, "square": x * x, "draws": draws.tolist()}


def killed_once(cell_dir: Path, *, x: int, calls_dir: str, key: str) -> dict[str, Any]:
    """SIGKILL this process on the first invocation (a marker says so), then behave as square."""
    marker = Path(calls_dir) / f"{key}.killed"
    if not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return square(cell_dir, x=x, calls_dir=calls_dir, key=key)


def always_killed(cell_dir: Path, *, calls_dir: str, key: str) -> dict[str, Any]:
    """SIGKILL this process every time (retries must run out)."""
    _mark(calls_dir, key)
    os.kill(os.getpid(), signal.SIGKILL)
    return {}


def fails(cell_dir: Path, *, calls_dir: str, key: str) -> dict[str, Any]:
    """Raise an ordinary exception (not retried)."""
    _mark(calls_dir, key)
    raise RuntimeError("boom from the cell function")


def environment(cell_dir: Path) -> dict[str, Any]:
    """The worker's XLA and cache settings, and whether JAX was imported before the cell ran."""
    return {
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
        "JAX_COMPILATION_CACHE_DIR": os.environ.get("JAX_COMPILATION_CACHE_DIR", ""),
        "pid": os.getpid(),
    }


def sleeps(cell_dir: Path, *, pid_file: str, seconds: float) -> dict[str, Any]:
    """Write this worker's pid to ``pid_file``, then compute nothing for ``seconds``."""
    Path(pid_file).write_text(str(os.getpid()))
    time.sleep(seconds)
    return {"slept": seconds}

"""The start every reproduction shares: check the size and the backend, make the run folder."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from spacemarl.analysis.provenance import provenance
from spacemarl.analysis.report import new_run_dir
from spacemarl.runner import BACKENDS

S = TypeVar("S")


def begin_run(
    name: str,
    sizes: Mapping[str, S],
    size_name: str,
    out_root: str | Path,
    *,
    run_dir: str | Path | None = None,
    command: list[str] | None = None,
    backend: str = "inprocess",
) -> tuple[S, Path, dict[str, Any]]:
    """Validate ``size_name`` and ``backend`` before anything runs, then open the run folder.

    Args:
        name: the reproduction's name (``runs/<name>/…``, and the prefix of every error).
        sizes: the reproduction's sizes by name.
        size_name: the size to run.
        out_root: where ``<name>/<timestamp>/`` is created.
        run_dir: an earlier run folder to continue instead (finished cells are skipped).
        command: the command line for the provenance (default: ``sys.argv``).
        backend: the runner backend that will run the cells.

    Returns:
        The size, the run folder (created, with ``results/``) and the provenance.
    """
    if size_name not in sizes:
        raise ValueError(
            f"{name}: size = {size_name!r} is not allowed; expected one of {tuple(sizes)}"
        )
    if backend not in BACKENDS:
        raise ValueError(f"{name}: backend = {backend!r} is not allowed; expected {BACKENDS}")
    folder = Path(run_dir) if run_dir is not None else new_run_dir(out_root, name)
    (folder / "results").mkdir(parents=True, exist_ok=True)
    return sizes[size_name], folder, provenance(command)

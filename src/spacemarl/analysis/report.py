"""Pieces shared by report folders (``runs/<name>/<timestamp>/``): folders, CSV, Markdown.

A report folder holds ``config.json`` (settings + provenance), ``results/``, ``figures/`` and a
``report.md`` that starts with the provenance block of :mod:`spacemarl.analysis.provenance`.
Claims and the one claims table live in :mod:`spacemarl.analysis.claims`.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.analysis.stats import bootstrap_ci, iqm
from spacemarl.storage import write_text_atomic


def new_run_dir(out_root: str | Path, name: str) -> Path:
    """Create and return ``<out_root>/<name>/<timestamp>/`` (``-1``, ``-2`` … if taken)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(out_root) / name / stamp
    suffix = 1
    while True:
        try:
            run_dir.mkdir(parents=True, exist_ok=False)
            return run_dir
        except FileExistsError:
            run_dir = Path(out_root) / name / f"{stamp}-{suffix}"
            suffix += 1


def write_csv(path: str | Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV file atomically (floats with 6 decimals); returns its path."""
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    for row in rows:
        writer.writerow([f"{v:.6f}" if isinstance(v, float) else v for v in row])
    return write_text_atomic(path, buffer.getvalue())


def format_ci(mean: float, low: float, high: float, digits: int = 3) -> str:
    """``"+0.123 [+0.045, +0.201]"``: a signed estimate and its interval."""
    return f"{mean:+.{digits}f} [{low:+.{digits}f}, {high:+.{digits}f}]"


def iqm_summary(values: Any, seed: int = 0) -> dict[str, float | int]:
    """IQM, its 95 % bootstrap interval, mean and count of ``values (n_seeds,)``."""
    arr = np.asarray(values, dtype=np.float64)
    low, high = bootstrap_ci(arr, seed=seed)
    return {
        "iqm": float(iqm(arr)),
        "ci_low": float(low),
        "ci_high": float(high),
        "mean": float(np.mean(arr)),
        "n": int(arr.shape[0]),
    }


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    """Lines of a Markdown table (floats with 3 decimals)."""
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    for row in rows:
        cells = [f"{v:.3f}" if isinstance(v, float) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def figures_markdown(figures: Mapping[str, Path], run_dir: Path) -> list[str]:
    """Markdown image links to ``figures`` (title -> PNG), relative to ``run_dir``."""
    lines: list[str] = []
    for title, path in figures.items():
        lines += [f"![{title}]({Path(path).relative_to(run_dir).as_posix()})", ""]
    return lines

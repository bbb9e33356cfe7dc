"""The runner cell every CCEA reproduction and study shares: train a spec, evaluate, save.

``training_cell(key, spec)`` makes the :class:`~spacemarl.runner.Cell`; the runner calls
:func:`train_cell` (in-process, in a spawned pool worker or as a Ray task), which trains the
spec's seeds vmapped, evaluates every champion team on the learner's fixed evaluation keys and
saves the policies as ``policies/<key>.{msgpack,json}`` under the cell's folder, returning
plain JSON.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.experiments.training import TrainSpec, evaluate_teams, save_policies, train
from spacemarl.runner import Cell

TRAIN_CELL = "spacemarl.experiments.cells:train_cell"


def training_cell(key: str, spec: TrainSpec) -> Cell:
    """The cell that trains ``spec`` (its JSON form travels to the worker)."""
    return Cell(key, TRAIN_CELL, {"spec": spec.to_json()})


def train_cell(
    cell_dir: Path, spec: dict[str, Any], progress: bool = False, name: str | None = None
) -> dict[str, Any]:
    """Train ``spec`` (a :meth:`TrainSpec.to_json` dict), evaluate, save policies.

    The policies are ``policies/<name>.{msgpack,json}`` (``name`` defaults to the cell key).

    Returns ``final`` (seeds,) — the champion team's G on the fixed evaluation episodes —,
    ``champion`` and ``mean_team`` (seeds, generations) — the training curves — and the
    path of the saved policy description relative to ``cell_dir``.
    """
    train_spec = TrainSpec.from_json(spec)
    result = train(train_spec, progress=progress)
    final = evaluate_teams(result.algo, result.params, result.champion_teams())
    policy = save_policies(cell_dir, name or Path(cell_dir).name, result)
    return {
        "final": _floats(final),
        "champion": _floats(result.metrics.champion_objective),
        "mean_team": _floats(result.metrics.mean_objective),
        "policies": policy.relative_to(cell_dir).as_posix(),
    }


def _floats(values: Any) -> Any:
    """Arrays to nested lists of Python floats (JSON), rounding nothing."""
    return np.asarray(values, dtype=np.float64).tolist()

"""Learning curves: a run's per-update metrics averaged over blocks of ``log_every`` updates.

Per update a learner reports :class:`~spacemarl.algos.api.Metrics`: the standard episode part
(the mean return, length and final info of the training episodes that finished during the
update, and how many did) beside its own diagnostics. A curve point summarises one block of
``log_every`` updates (the last block may be shorter):

- episode quantities (``returns`` — averaged over agents —, ``lengths`` and every ``info``
  field — averaged over any agent axis) are the mean over the *episodes* that finished in the
  block: each update's mean weighted by its ``finished`` count. A block in which no episode
  finished repeats the previous block's point (the last measured one; zeros before a seed's
  first finished episode, see :func:`backfill_unfinished`);
- ``finished`` is the number of episodes that finished in the block;
- every learner diagnostic is the plain mean over the block's updates (per-agent diagnostics
  averaged over agents first).

Curves are plain JSON: ``(seeds, points)`` nested lists.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from spacemarl.algos.api import Metrics
from spacemarl.core.params import check_int
from spacemarl.pipeline.evaluate import info_fields


def _per_update(leaf: Any) -> np.ndarray:
    """``(S, U, …)`` → ``(S, U)`` float64, averaging any trailing (agent) axes."""
    x = np.asarray(leaf, dtype=np.float64)
    return x.reshape(x.shape[0], x.shape[1], -1).mean(axis=-1)


def block_means(
    values: np.ndarray, log_every: int, weights: np.ndarray | None = None
) -> np.ndarray:
    """``(S, U)`` → ``(S, ceil(U / log_every))`` block means (weighted where ``weights`` is given).

    Args:
        values: ``(S, U)`` per-update values.
        log_every: updates per block; the last block holds the remainder.
        weights: ``(S, U)`` non-negative weights (episodes finished); a block whose weights
            sum to 0 takes the plain mean of its values.
    """
    check_int("block_means", "log_every", log_every, 1)
    seeds, updates = values.shape
    points = math.ceil(updates / log_every)
    pad = points * log_every - updates
    v = np.pad(values, ((0, 0), (0, pad))).reshape(seeds, points, log_every)
    present = np.pad(np.ones_like(values), ((0, 0), (0, pad))).reshape(seeds, points, log_every)
    plain = (v * present).sum(-1) / present.sum(-1)
    if weights is None:
        return plain
    w = np.pad(np.asarray(weights, np.float64), ((0, 0), (0, pad))).reshape(v.shape)
    total = w.sum(-1)
    weighted = (v * w).sum(-1) / np.where(total > 0, total, 1.0)
    return np.where(total > 0, weighted, plain)


def block_ends(updates: int, log_every: int) -> list[int]:
    """The update count at the end of every block: ``[log_every, 2·log_every, …, updates]``."""
    return [min(b * log_every, updates) for b in range(1, math.ceil(updates / log_every) + 1)]


def learning_curves(metrics: Metrics, log_every: int) -> dict[str, Any]:
    """The block-averaged curves of ``metrics`` (leaves ``(seeds, updates, …)``, NumPy).

    Returns:
        ``updates`` ``(points,)`` the update count at each block's end; ``episodes`` with
        ``returns``, ``lengths``, ``finished`` and ``info`` ``{field: …}``; ``learner``
        ``{diagnostic: …}`` — every curve ``(seeds, points)``.
    """
    episodes = metrics.episodes
    finished = np.asarray(episodes.finished, dtype=np.float64)
    updates = finished.shape[1]
    counts = block_means(finished, log_every) * _block_sizes(updates, log_every)[None, :]

    def weighted(leaf: Any) -> list[Any]:
        points = block_means(_per_update(leaf), log_every, finished)
        return repeat_unmeasured(points, counts).tolist()

    return {
        "log_every": log_every,
        "updates": block_ends(updates, log_every),
        "episodes": {
            "returns": weighted(episodes.returns),
            "lengths": weighted(episodes.lengths),
            "finished": np.rint(counts).astype(np.int64).tolist(),
            "info": {name: weighted(leaf) for name, leaf in info_fields(episodes.info).items()},
        },
        "learner": {
            name: block_means(_per_update(leaf), log_every).tolist()
            for name, leaf in info_fields(metrics.learner).items()
        },
    }


def repeat_unmeasured(points: np.ndarray, finished: np.ndarray) -> np.ndarray:
    """``(S, P)`` curve points where each block without a finished episode repeats the previous
    block's point (the last measured one), not the last single update's mean.

    Args:
        points: ``(S, P)`` block means (:func:`block_means` weighted by episodes finished).
        finished: ``(S, P)`` episodes finished in each block.
    """
    measured = np.asarray(finished) > 0
    # index of the last measured block at or before each block (0 before the first: the
    # metrics' zeros)
    index = np.where(measured, np.arange(points.shape[1])[None, :], 0)
    return np.take_along_axis(points, np.maximum.accumulate(index, axis=1), axis=1)


def backfill_unfinished(values: Any, finished: Any) -> np.ndarray:
    """A per-episode curve with the points before a seed's first finished episode filled.

    :func:`learning_curves` gives a point in which no episode finished the last measured value,
    and 0 before the first episode of a seed ended (no episode measured those zeros). Where a
    reading of the curve's first points would mistake those zeros for a level (the initial
    level of a curve, its area), fill them with the seed's first measured value instead; a
    seed in which no episode ever finished keeps its zeros.

    Args:
        values: ``(seeds, points)`` a curve of ``learning_curves(...)["episodes"]``.
        finished: ``(seeds, points)`` its ``finished`` counts.

    Returns:
        ``(seeds, points)`` float64.
    """
    out = np.array(values, dtype=np.float64)
    counts = np.asarray(finished)
    if out.ndim != 2 or counts.shape != out.shape:
        raise ValueError(
            f"backfill_unfinished: values {out.shape} and finished {counts.shape} must be the "
            "same (seeds, points) shape"
        )
    for row, done in zip(out, counts, strict=True):
        measured = np.flatnonzero(done > 0)
        if measured.size:
            row[: measured[0]] = row[measured[0]]
    return out


def _block_sizes(updates: int, log_every: int) -> np.ndarray:
    ends = np.asarray(block_ends(updates, log_every))
    return np.diff(np.concatenate([[0], ends])).astype(np.float64)

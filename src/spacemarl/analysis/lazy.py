"""The lazy-agent measure of an EOS constellation: who captures, who downlinks, who relays.

Seed 001's three heterogeneous satellites went "lazy": a few of them did almost everything and
transfers nearly stopped. Totals do not show that (and a policy that passes images back and
forth scores many transfers), so the measure takes each satellite's share of the team's work
and separates useful transfers — units downlinked by a satellite other than the one that
captured them — from passes that never paid off.

Pure NumPy over the episode info arrays the environment records (``EOSMetrics``: ``captured``,
``downlinked``, ``transferred``, ``relayed_downlinked``, ``stored_sum``, ``length``); any leading
axes (seeds, episodes) are kept. Nothing here imports an environment or a learner.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

FIELDS = ("captured", "downlinked", "transferred", "relayed_downlinked", "stored_sum", "length")


@dataclass(frozen=True)
class LazyMeasure:
    """Per-satellite shares and team transfer figures (leading axes ``…`` as given).

    Attributes:
        capture_share: ``(…, N)`` each satellite's share of the team's captures (0 where the
            team captured nothing).
        downlink_share: ``(…, N)`` its share of the units the team downlinked.
        memory_fill: ``(…, N)`` mean share of its memory in use over the episode's steps.
        transfers: ``(…)`` memory units passed to a neighbour (every pass counts).
        useful_transfers: ``(…)`` units downlinked by a satellite that did not capture them.
        useful_fraction: ``(…)`` ``useful_transfers / transfers`` (0 without transfers).
        min_capture_share: ``(…)`` the smallest satellite's capture share; ``1 / N`` means an
            even split, 0 a satellite that never captured.
    """

    capture_share: np.ndarray
    downlink_share: np.ndarray
    memory_fill: np.ndarray
    transfers: np.ndarray
    useful_transfers: np.ndarray
    useful_fraction: np.ndarray
    min_capture_share: np.ndarray

    def lazy(self, share_floor: float) -> np.ndarray:
        """``(…, N) bool``: satellites whose capture share is below ``share_floor``."""
        if not 0.0 <= share_floor <= 1.0:
            raise ValueError(f"LazyMeasure.lazy: share_floor = {share_floor} must be in [0, 1]")
        return self.capture_share < share_floor


def _share(per_agent: np.ndarray) -> np.ndarray:
    total = per_agent.sum(axis=-1, keepdims=True)
    return np.divide(per_agent, total, out=np.zeros_like(per_agent), where=total > 0)


def lazy_measure(
    captured: Any,
    downlinked: Any,
    transferred: Any,
    relayed_downlinked: Any,
    stored_sum: Any,
    length: Any,
    memory_capacity: float,
) -> LazyMeasure:
    """The lazy-agent measure of episodes' final info arrays.

    Args:
        captured, downlinked, transferred, relayed_downlinked, stored_sum: ``(…, N)`` the
            episode totals of ``EOSMetrics`` (images captured, units downlinked, units sent,
            relayed units downlinked, memory in use summed over steps).
        length: ``(…)`` episode lengths in steps.
        memory_capacity: memory of one satellite in units (``EOSParams.memory_capacity``).

    Returns:
        :class:`LazyMeasure`. Raises ``ValueError`` on mismatched shapes, negative counts or
        useful transfers above the downlinked units.
    """
    arrays = {
        "captured": captured,
        "downlinked": downlinked,
        "transferred": transferred,
        "relayed_downlinked": relayed_downlinked,
        "stored_sum": stored_sum,
    }
    per = {k: np.asarray(v, np.float64) for k, v in arrays.items()}
    shape = per["captured"].shape
    if len(shape) < 1:
        raise ValueError(f"lazy_measure: captured has shape {shape}; expected (…, num_agents)")
    for name, value in per.items():
        if value.shape != shape:
            raise ValueError(f"lazy_measure: {name} has shape {value.shape}, captured {shape}")
        if np.any(value < 0):
            raise ValueError(f"lazy_measure: {name} holds negative counts")
    steps = np.asarray(length, np.float64)
    if steps.shape != shape[:-1]:
        raise ValueError(f"lazy_measure: length has shape {steps.shape}; expected {shape[:-1]}")
    if not memory_capacity > 0:
        raise ValueError(f"lazy_measure: memory_capacity = {memory_capacity} must be > 0")
    if np.any(per["relayed_downlinked"] > per["downlinked"]):
        raise ValueError("lazy_measure: relayed_downlinked exceeds downlinked for a satellite")
    capacity_steps = steps[..., None] * float(memory_capacity)
    fill = np.divide(
        per["stored_sum"],
        capacity_steps,
        out=np.zeros(shape),
        where=capacity_steps > 0,
    )
    transfers = per["transferred"].sum(axis=-1)
    useful = per["relayed_downlinked"].sum(axis=-1)
    capture_share = _share(per["captured"])
    return LazyMeasure(
        capture_share=capture_share,
        downlink_share=_share(per["downlinked"]),
        memory_fill=fill,
        transfers=transfers,
        useful_transfers=useful,
        useful_fraction=np.divide(
            useful, transfers, out=np.zeros_like(transfers), where=transfers > 0
        ),
        min_capture_share=capture_share.min(axis=-1),
    )


def lazy_measure_of(info: Any, memory_capacity: float) -> LazyMeasure:
    """:func:`lazy_measure` of an info pytree with the ``EOSMetrics`` fields (any array type);
    ``ValueError`` naming the missing field otherwise."""
    missing = [name for name in FIELDS if not hasattr(info, name)]
    if missing:
        raise ValueError(
            f"lazy_measure_of: {type(info).__name__} lacks {missing}; the lazy-agent measure "
            f"needs {list(FIELDS)} (the EOS episode info)"
        )
    captured, downlinked, transferred, relayed, stored_sum, length = (
        np.asarray(getattr(info, name)) for name in FIELDS
    )
    return lazy_measure(
        captured, downlinked, transferred, relayed, stored_sum, length, memory_capacity
    )


def contribution_share(captured: Any, downlinked: Any) -> np.ndarray:
    """``(…, N)`` each satellite's share of the team's work: its captures plus its downlinks
    over the team's (0 where the team did nothing).

    A relay satellite on the ground station's orbit captures little but downlinks what the
    others send it, so its capture share alone would call it lazy; a satellite that stopped
    once its memory was full (seed 001's reading of its lazy agents) has a small share of both.

    Args:
        captured, downlinked: ``(…, N)`` images captured and units downlinked per satellite.

    Raises:
        ValueError: mismatched shapes or negative counts.
    """
    c, d = np.asarray(captured, np.float64), np.asarray(downlinked, np.float64)
    if c.shape != d.shape or c.ndim < 1:
        raise ValueError(
            f"contribution_share: captured {c.shape} and downlinked {d.shape} must be the same "
            "(…, num_agents) shape"
        )
    if np.any(c < 0) or np.any(d < 0):
        raise ValueError("contribution_share: captured and downlinked must be ≥ 0")
    return _share(c + d)


def lazy_measure_of_summary(summary: Any, memory_capacity: float) -> LazyMeasure:
    """:func:`lazy_measure` of a pipeline evaluation summary (``Evaluation.summary()`` JSON).

    The summary holds, per seed, the mean over the evaluation episodes of every per-satellite
    field (``info_per_agent``: ``(S, N)``) and of the episode length (``info["length"]``:
    ``(S,)``), so the shares are shares of those means (the team's totals over the episodes)
    and the memory fill is the mean memory in use over the mean length.

    Raises:
        ValueError: naming the fields the summary lacks.
    """
    per_agent = summary.get("info_per_agent", {})
    missing = [name for name in FIELDS[:-1] if name not in per_agent]
    if missing or "length" not in summary.get("info", {}):
        raise ValueError(
            f"lazy_measure_of_summary: the summary lacks per-satellite {missing} or the "
            f"episode length; the lazy-agent measure needs {list(FIELDS)} (the EOS episode info)"
        )
    return lazy_measure(
        per_agent["captured"],
        per_agent["downlinked"],
        per_agent["transferred"],
        per_agent["relayed_downlinked"],
        per_agent["stored_sum"],
        summary["info"]["length"],
        memory_capacity,
    )

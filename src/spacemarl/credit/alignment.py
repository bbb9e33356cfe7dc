"""Alignment (factoredness) and sensitivity (learnability) of any reward on any environment.

Definitions (SPEC ROVER DETAILS, after Agogino & Tumer 2008). For a sampled joint state ``z``,
an agent ``i`` and perturbations that change only one side of the system, open loop (the other
side is replayed unchanged):

* alignment ``F(g_i)``: over pairs ``(z, z')`` where ``z'`` changes only agent ``i``'s part, the
  fraction where ``g_i(z) − g_i(z')`` and ``G(z) − G(z')`` have the same sign. A change with
  ``|Δ| < tolerance`` counts as 0; pairs where both changes are 0 are *left out* (counted and
  reported); pairs where only one is 0 count as misaligned.
* sensitivity ``L(g_i, z) = E_{z'_i} |g_i(z) − g_i(z'_i, z_−i)| / E_{z'_−i} |g_i(z) − g_i(z_i,
  z'_−i)|``: the change caused by agent ``i`` over the change caused by the others. It is
  ``+inf`` when only the others' change is 0 (P's case) and undefined (NaN, counted) when both
  are 0.

The estimator works on *summaries* — whatever an environment's ``objective(summary,
agent_weights, participation)`` hook reads — so the environment-specific part (how a state is
perturbed and summarised) stays with the caller, and any reward works: a reward is a function
``reward(summary, agent) -> ()``, and :func:`structure_reward` builds one for each of G, P, D,
D(PO) and D++ from the objective hook. Everything is jittable and vmapped over samples.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.typing import ArrayLike

from spacemarl.credit.structures import check_structure, dpp_select

Array = jax.Array
RewardFn = Callable[[Any, Array], Array]
"""``reward(summary, agent () int) -> ()``: agent ``agent``'s reward for an episode summary."""
ObjectiveFn = Callable[..., Array]

DEFAULT_TOLERANCE = 1e-5


@struct.dataclass
class AlignmentResult:
    """Per-sample alignment and sensitivity values and their summary.

    Per sample (``S`` sampled states, each with ``K`` own and ``K'`` others' perturbations):

    Attributes:
        aligned: ``(S,) int32`` pairs whose reward and objective changes have the same sign.
        counted: ``(S,) int32`` pairs taking part (not both changes 0).
        left_out: ``(S,) int32`` pairs where both changes were 0.
        alignment: ``(S,) float32`` ``aligned / counted`` (NaN where every pair was left out).
        self_change: ``(S,)`` mean ``|Δ g_i|`` over the agent's own perturbations.
        others_change: ``(S,)`` mean ``|Δ g_i|`` over the others' perturbations.
        sensitivity: ``(S,)`` ``self_change / others_change`` (``+inf`` when only the others'
            change is 0, NaN when both are).

    Summary (``()``):

    Attributes:
        mean_alignment: the fraction of aligned pairs over every counted pair (NaN if none).
        median_sensitivity: the median of the defined per-sample sensitivities (``+inf``
            included; NaN if none is defined).
        pairs_left_out: pairs left out of the alignment.
        pairs_counted: pairs in the alignment.
        undefined_sensitivity: samples whose sensitivity is undefined (both changes 0).
        infinite_sensitivity: samples whose sensitivity is ``+inf``.
    """

    aligned: Array
    counted: Array
    left_out: Array
    alignment: Array
    self_change: Array
    others_change: Array
    sensitivity: Array
    mean_alignment: Array
    median_sensitivity: Array
    pairs_left_out: Array
    pairs_counted: Array
    undefined_sensitivity: Array
    infinite_sensitivity: Array

    def to_summary(self) -> dict[str, float | int]:
        """The summary as plain Python numbers (for JSON and report tables)."""
        return {
            "mean_alignment": float(self.mean_alignment),
            "median_sensitivity": float(self.median_sensitivity),
            "pairs_left_out": int(self.pairs_left_out),
            "pairs_counted": int(self.pairs_counted),
            "undefined_sensitivity": int(self.undefined_sensitivity),
            "infinite_sensitivity": int(self.infinite_sensitivity),
            "samples": int(self.aligned.shape[0]),
        }


def structure_reward(
    structure: str,
    objective: ObjectiveFn,
    num_agents: int,
    participation: Callable[[Any, Array], Any] | None = None,
    local_objective: Callable[[Any, Array], Array] | None = None,
) -> RewardFn:
    """Agent ``i``'s reward under ``structure`` from an objective hook, for one agent at a time.

    Evaluates only the counterfactuals agent ``i`` needs (G: 1, P: 1, D and D(PO): 2, D++: N),
    and agrees with ``episodic_credit(structure, …)[i]`` of :mod:`spacemarl.credit.structures`.

    Args:
        structure: one of ``global``, ``local``, ``difference``, ``difference_po``, ``dpp``.
        objective: ``objective(summary, agent_weights (num_agents,), participation) -> ()``.
        num_agents: team size N.
        participation: ``participation(summary, viewer ()) -> masks`` (needed for D(PO)).
        local_objective: ``local_objective(summary, agent_weights) -> ()`` for an agent alone
            (defaults to ``objective`` without participation).

    Returns:
        ``reward(summary, agent () int32) -> ()``.
    """
    check_structure(structure)
    ones = jnp.ones((num_agents,), jnp.int32)
    if structure == "difference_po" and participation is None:
        raise ValueError("structure_reward: difference_po needs a participation function")

    def one_hot(agent: Array) -> Array:
        return jax.nn.one_hot(agent, num_agents, dtype=jnp.int32)

    def reward(summary: Any, agent: Array) -> Array:
        e_i = one_hot(agent)
        if structure == "global":
            return objective(summary, ones, None)
        if structure == "local":
            if local_objective is not None:
                return local_objective(summary, e_i)
            return objective(summary, e_i, None)
        if structure == "difference":
            return objective(summary, ones, None) - objective(summary, ones - e_i, None)
        if structure == "difference_po":
            assert participation is not None
            seen = participation(summary, agent)
            return objective(summary, ones, seen) - objective(summary, ones - e_i, seen)
        # dpp: D_i, then D++_i(n) for n = 1..N − 1 and SPEC's selection rule
        full = objective(summary, ones, None)
        difference = full - objective(summary, ones - e_i, None)
        extra = jnp.arange(1, num_agents, dtype=jnp.int32)
        added = jax.vmap(lambda n: objective(summary, ones + n * e_i, None))(extra)
        plus = (added - full) / extra.astype(added.dtype)
        return dpp_select(difference[None], plus[None])[0]

    return reward


def env_reward(env: Any, structure: str) -> RewardFn:
    """:func:`structure_reward` from an environment's hooks.

    ``env`` needs ``num_agents`` and ``objective(summary, agent_weights, participation)``; D(PO)
    also uses ``env.participation(summary, viewer)`` and P uses ``env.local_objective(summary,
    agent_weights)`` when the environment defines them.
    """
    return structure_reward(
        structure,
        env.objective,
        env.num_agents,
        participation=getattr(env, "participation", None),
        local_objective=getattr(env, "local_objective", None),
    )


def env_objective(env: Any) -> Callable[[Any], Array]:
    """The system objective ``G(summary) -> ()`` of the whole team of ``env``."""
    ones = jnp.ones((env.num_agents,), jnp.int32)
    return lambda summary: env.objective(summary, ones, None)


def _sign(change: Array, tolerance: float) -> Array:
    return jnp.where(jnp.abs(change) < tolerance, 0, jnp.sign(change)).astype(jnp.int32)


def sample_values(
    reward: RewardFn,
    objective: Callable[[Any], Array],
    base: Any,
    self_perturbed: Any,
    others_perturbed: Any,
    agent: Array,
    tolerance: float = DEFAULT_TOLERANCE,
) -> tuple[Array, ...]:
    """Per-sample counts and changes, before any summary (jittable).

    Args:
        reward: ``reward(summary, agent) -> ()``.
        objective: ``G(summary) -> ()``.
        base: summaries ``z`` with leading axis ``(S, …)``.
        self_perturbed: ``(S, K, …)``: only agent ``agent[s]``'s part of ``z_s`` changed.
        others_perturbed: ``(S, K', …)``: only the other agents' parts changed.
        agent: ``(S,) int32`` the perturbed agent of every sample.
        tolerance: ``|Δ| < tolerance`` counts as no change.

    Returns:
        aligned, counted, left_out ``(S,) int32``; self_change, others_change ``(S,)``.
    """

    def one(z: Any, z_self: Any, z_others: Any, i: Array) -> tuple[Array, ...]:
        # z, its own and its others' perturbations go through ONE batched evaluation: XLA may
        # round a batched and an unbatched evaluation of the same summary differently (by an
        # ulp), which would show up as a spurious change of a reward that did not move
        stacked = jax.tree_util.tree_map(
            lambda b, s, o: jnp.concatenate([b[None], s, o]), z, z_self, z_others
        )
        n_self = jax.tree_util.tree_leaves(z_self)[0].shape[0]
        rewards = jax.vmap(lambda s: reward(s, i))(stacked)  # (1 + K + K',)
        objectives = jax.vmap(objective)(stacked)  # (1 + K + K',); the others' ones unused
        g, g_self, g_others = rewards[0], rewards[1 : 1 + n_self], rewards[1 + n_self :]
        big_g, big_g_self = objectives[0], objectives[1 : 1 + n_self]
        sign_reward = _sign(g - g_self, tolerance)
        sign_objective = _sign(big_g - big_g_self, tolerance)
        both_zero = (sign_reward == 0) & (sign_objective == 0)
        same = (sign_reward == sign_objective) & ~both_zero
        return (
            jnp.sum(same).astype(jnp.int32),
            jnp.sum(~both_zero).astype(jnp.int32),
            jnp.sum(both_zero).astype(jnp.int32),
            jnp.mean(jnp.abs(g - g_self)),
            jnp.mean(jnp.abs(g - g_others)),
        )

    return jax.vmap(one)(base, self_perturbed, others_perturbed, agent)


def summarize(
    aligned: ArrayLike,
    counted: ArrayLike,
    left_out: ArrayLike,
    self_change: ArrayLike,
    others_change: ArrayLike,
    tolerance: float = DEFAULT_TOLERANCE,
) -> AlignmentResult:
    """Per-sample ratios and the summary from per-sample counts and changes ``(S,)`` (jittable).

    A mean change below ``tolerance`` counts as 0 for the sensitivity ratio.
    """
    aligned = jnp.asarray(aligned, jnp.int32)
    counted = jnp.asarray(counted, jnp.int32)
    left_out = jnp.asarray(left_out, jnp.int32)
    self_change = jnp.asarray(self_change, jnp.float32)
    others_change = jnp.asarray(others_change, jnp.float32)
    alignment = jnp.where(counted > 0, aligned / jnp.maximum(counted, 1), jnp.nan)
    self_zero = self_change < tolerance
    others_zero = others_change < tolerance
    ratio = self_change / jnp.where(others_zero, 1.0, others_change)
    sensitivity = jnp.where(
        others_zero, jnp.where(self_zero, jnp.nan, jnp.inf), jnp.where(self_zero, 0.0, ratio)
    )
    total = jnp.sum(counted)
    mean_alignment = jnp.where(total > 0, jnp.sum(aligned) / jnp.maximum(total, 1), jnp.nan)
    return AlignmentResult(
        aligned=aligned,
        counted=counted,
        left_out=left_out,
        alignment=alignment.astype(jnp.float32),
        self_change=self_change,
        others_change=others_change,
        sensitivity=sensitivity.astype(jnp.float32),
        mean_alignment=mean_alignment.astype(jnp.float32),
        median_sensitivity=jnp.nanmedian(sensitivity).astype(jnp.float32),
        pairs_left_out=jnp.sum(left_out),
        pairs_counted=total,
        undefined_sensitivity=jnp.sum(others_zero & self_zero).astype(jnp.int32),
        infinite_sensitivity=jnp.sum(others_zero & ~self_zero).astype(jnp.int32),
    )


def estimate_alignment(
    reward: RewardFn,
    objective: Callable[[Any], Array],
    base: Any,
    self_perturbed: Any,
    others_perturbed: Any,
    agent: Array,
    tolerance: float = DEFAULT_TOLERANCE,
) -> AlignmentResult:
    """Alignment and sensitivity of ``reward`` against ``objective`` on sampled summaries.

    Jittable (close over ``reward`` and ``objective``); see :func:`sample_values` for the
    arguments' shapes. For many samples, run :func:`sample_values` on chunks and combine them
    with :func:`combine`.
    """
    aligned, counted, left_out, self_change, others_change = sample_values(
        reward, objective, base, self_perturbed, others_perturbed, agent, tolerance
    )
    return summarize(aligned, counted, left_out, self_change, others_change, tolerance)


def combine(
    results: Sequence[AlignmentResult], tolerance: float = DEFAULT_TOLERANCE
) -> AlignmentResult:
    """One result over the samples of several (chunks of one estimate, or several estimates)."""
    if not results:
        raise ValueError("combine: no results to combine")

    def cat(name: str) -> Array:
        return jnp.concatenate([jnp.asarray(getattr(r, name)) for r in results])

    return summarize(
        cat("aligned"),
        cat("counted"),
        cat("left_out"),
        cat("self_change"),
        cat("others_change"),
        tolerance=tolerance,
    )


def select(
    result: AlignmentResult, mask: Any, tolerance: float = DEFAULT_TOLERANCE
) -> AlignmentResult:
    """The result restricted to the samples where ``mask (S,) bool`` holds (eagerly)."""
    keep = np.asarray(mask, bool)
    return summarize(
        np.asarray(result.aligned)[keep],
        np.asarray(result.counted)[keep],
        np.asarray(result.left_out)[keep],
        np.asarray(result.self_change)[keep],
        np.asarray(result.others_change)[keep],
        tolerance=tolerance,
    )

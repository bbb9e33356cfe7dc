"""The rover team objective (ROVER DETAILS of SPEC) and its order-statistics closed form.

Everything here works on distances of one step, ``(n_pois, n_rovers)``; an episode's objective
is, per POI, the best step: ``G = Σ_j max_t value_t(j)``. Two implementations:

* :func:`weighted_step_values` — any multiset of rovers given by integer ``weights`` (0 removes a
  rover, 1 + n adds n copies): the generic objective hook the credit layer vmaps over;
* :func:`closed_form_step_values` — G, every rover removed (for D) and every rover alone (for
  P) at once from the k + 1 smallest distances per POI, with no re-evaluation per rover.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array


def metric_distance(squared_norm: Array, delta_min: Array | float, metric: str) -> Array:
    """δ(a, b) from ``‖a − b‖²``: ``max(‖·‖², δ_min²)`` (``squared``) or ``max(‖·‖, δ_min)``."""
    if metric == "squared":
        return jnp.maximum(squared_norm, jnp.square(delta_min))
    return jnp.maximum(jnp.sqrt(squared_norm), delta_min)


def smallest_sorted_reduce(masked: Array, width: int) -> Array:
    """The ``width`` smallest entries of each row of ``masked (…, N)``, ascending, with ties.

    One variadic ``lax.reduce`` over the last axis whose carry is the ``width`` smallest so far
    as a sorted tuple; two sorted tuples merge by ``c_j = min_i max(a_{i-1}, b_{j-i})`` (with
    ``a_{-1} = -inf``), an associative and commutative combine. Equal to
    ``-lax.top_k(-masked, width)[0]``, ties and ``inf`` entries included.
    """
    inf = jnp.asarray(jnp.inf, masked.dtype)

    def combine(a: tuple[Array, ...], b: tuple[Array, ...]) -> tuple[Array, ...]:
        out = []
        for j in range(width):
            best = b[j]  # i = 0: max(a_{-1} = -inf, b_j)
            for i in range(1, j + 2):
                term = a[i - 1] if j - i < 0 else jnp.maximum(a[i - 1], b[j - i])
                best = jnp.minimum(best, term)
            out.append(best)
        return tuple(out)

    operands = (masked, *(jnp.full_like(masked, jnp.inf) for _ in range(width - 1)))
    out = jax.lax.reduce(operands, (inf,) * width, combine, (masked.ndim - 1,))
    return jnp.stack(out, axis=-1)


def weighted_step_values(
    delta: Array, eligible: Array, poi_values: Array, weights: Array, coupling: int
) -> Array:
    """Per-POI value of one step for a weighted multiset of rovers.

    Args:
        delta: ``(n_pois, n_rovers) float32`` metric distances δ.
        eligible: ``(n_pois, n_rovers) bool`` rover within r_obs of the POI, alive and taking part.
        poi_values: ``(n_pois,)`` V_j.
        weights: ``(n_rovers,)`` how many times each rover counts.
        coupling: k, the observers a POI needs at once.

    Returns:
        ``(n_pois,)``: V_j / mean of the k smallest δ among the counted rovers (each rover
        counted ``weights`` times), or 0 if fewer than k rovers are counted.
    """
    w = jnp.where(eligible, weights[None, :].astype(jnp.float32), 0.0)
    masked = jnp.where(w > 0, delta, jnp.inf)
    order = jnp.argsort(masked, axis=-1)
    d_sorted = jnp.take_along_axis(masked, order, axis=-1)
    w_sorted = jnp.take_along_axis(w, order, axis=-1)
    before = jnp.cumsum(w_sorted, axis=-1) - w_sorted
    take = jnp.clip(coupling - before, 0.0, w_sorted)
    total = jnp.sum(jnp.where(take > 0, take * d_sorted, 0.0), axis=-1)
    enough = jnp.sum(w, axis=-1) >= coupling
    mean = jnp.where(enough, total / coupling, 1.0)
    return jnp.where(enough, poi_values / mean, 0.0)


def closed_form_step_values(
    delta: Array, eligible: Array, poi_values: Array, coupling: int
) -> tuple[Array, Array, Array]:
    """G's, D's and P's per-POI values of one step from order statistics.

    Args:
        delta: ``(n_pois, n_rovers)`` metric distances δ.
        eligible: ``(n_pois, n_rovers) bool`` rover within r_obs and alive.
        poi_values: ``(n_pois,)`` V_j.
        coupling: k.

    Returns:
        full: ``(n_pois,)`` the whole team's value; removed: ``(n_pois, n_rovers)`` the value with
        rover i removed; alone: ``(n_pois, n_rovers)`` rover i alone with k treated as 1.
    """
    n_rovers = delta.shape[-1]
    masked = jnp.where(eligible, delta, jnp.inf)
    alone = jnp.where(eligible, poi_values[:, None] / jnp.where(eligible, delta, 1.0), 0.0)
    if coupling == 1:
        # the two smallest per POI: removing the best observer leaves the second best
        if n_rovers >= 2:
            two = smallest_sorted_reduce(masked, 2)  # top_k lowers to a full sort on CPU
            s1, s2 = two[:, 0], two[:, 1]
        else:
            s1, s2 = masked[:, 0], jnp.full(masked.shape[:1], jnp.inf)
        full = jnp.where(jnp.isfinite(s1), poi_values / jnp.where(jnp.isfinite(s1), s1, 1.0), 0.0)
        rest = jnp.where(masked <= s1[:, None], s2[:, None], s1[:, None])
        removed = jnp.where(
            jnp.isfinite(rest), poi_values[:, None] / jnp.where(jnp.isfinite(rest), rest, 1.0), 0.0
        )
        return full, removed, alone
    k = coupling
    width = min(k + 1, n_rovers)
    smallest = smallest_sorted_reduce(masked, width)
    if width < k + 1:
        pad = jnp.full((*smallest.shape[:1], k + 1 - width), jnp.inf)
        smallest = jnp.concatenate([smallest, pad], axis=-1)
    kth = smallest[:, k - 1]
    sum_k = jnp.sum(jnp.where(jnp.isfinite(smallest[:, :k]), smallest[:, :k], 0.0), axis=-1)
    has_k = jnp.isfinite(kth)
    full = jnp.where(has_k, poi_values * k / jnp.where(has_k, sum_k, 1.0), 0.0)
    # removing a rover among the k smallest brings in the (k+1)-th
    kplus = smallest[:, k]
    has_kplus = jnp.isfinite(kplus)
    swapped = sum_k[:, None] - jnp.where(jnp.isfinite(masked), masked, 0.0) + kplus[:, None]
    among = masked <= kth[:, None]
    removed_ok = jnp.where(among, has_kplus[:, None], has_k[:, None])
    removed_sum = jnp.where(among, swapped, sum_k[:, None])
    removed = jnp.where(
        removed_ok, poi_values[:, None] * k / jnp.where(removed_ok, removed_sum, 1.0), 0.0
    )
    return full, removed, alone


def closed_form_copies_values(
    delta: Array, eligible: Array, poi_values: Array, coupling: int, full: Array
) -> Array:
    """D++'s per-POI values of one step, rover ``i`` counted ``1 + n`` times, from order
    statistics (no evaluation per counterfactual).

    The ``k`` smallest of the team plus ``n`` extra copies of ``δ_i`` take ``c`` copies and the
    ``k − c`` smallest of the team, the split of least sum, so the sum is
    ``min_{c = 0..min(n, k)} (c · δ_i + S_{k−c})`` with ``S_m`` the sum of the team's ``m``
    smallest (``inf`` with fewer than ``m`` eligible). ``c = 0`` is the team itself, and a
    superset's ``k`` smallest never sum to more, so the value is ``max(full, V_j · k /
    min_{c ≥ 1} …)``: exactly ``full`` where the copies do not help (``k = 1``, ``i`` not
    eligible, ``i`` too far), as the counterfactual evaluation gives.

    Args:
        delta: ``(n_pois, n_rovers)`` metric distances δ.
        eligible: ``(n_pois, n_rovers) bool`` rover within r_obs and alive.
        poi_values: ``(n_pois,)`` V_j.
        coupling: k.
        full: ``(n_pois,)`` the team's values (:func:`closed_form_step_values`).

    Returns:
        ``(n_rovers, n_rovers − 1, n_pois)``: ``[i, n − 1, j]`` the value of POI ``j`` with
        rover ``i`` counted ``1 + n`` times, ``n = 1 … N − 1``.
    """
    n_pois, n_rovers = delta.shape
    extra = n_rovers - 1
    if coupling == 1 or extra == 0:
        return jnp.broadcast_to(full[None, None, :], (n_rovers, extra, n_pois))
    k = coupling
    masked = jnp.where(eligible, delta, jnp.inf)
    width = min(k, n_rovers)
    smallest = smallest_sorted_reduce(masked, width)  # (M, width)
    # S_m, m = 0 … k − 1, summed in order (inf once a missing one enters)
    sums = [jnp.zeros((n_pois,), delta.dtype)]
    for m in range(1, k):
        nxt = smallest[:, m - 1] if m - 1 < width else jnp.full((n_pois,), jnp.inf)
        sums.append(sums[-1] + nxt)
    d_i = masked.T  # (N, M): inf where rover i is not eligible
    # best[c] = min over c' = 1..c of (c' · δ_i + S_{k − c'}): the least sum with ≤ c copies
    best = []
    running = jnp.full((n_rovers, n_pois), jnp.inf)
    for c in range(1, k + 1):
        running = jnp.minimum(running, c * d_i + sums[k - c][None, :])
        best.append(running)
    # n copies allow c ≤ min(n, k)
    totals = jnp.stack([best[min(n, k) - 1] for n in range(1, n_rovers)], axis=1)  # (N, N−1, M)
    finite = jnp.isfinite(totals)
    copies = jnp.where(finite, poi_values[None, None, :] * k / jnp.where(finite, totals, 1.0), 0.0)
    return jnp.maximum(full[None, None, :], copies)


@struct.dataclass
class RoverSummary:
    """What a rover episode leaves for the credit layer (steps t = 1..T after each move).

    Attributes:
        delta: ``(T, n_pois, n_rovers)`` metric distances δ.
        poi_distance: ``(T, n_pois, n_rovers)`` Euclidean rover–POI distances.
        rover_distance: ``(T, n_rovers, n_rovers)`` Euclidean rover–rover distances.
        alive: ``(T, n_rovers) bool`` rovers counting in the objective at step t.
        poi_values: ``(n_pois,)`` V_j.
        observation_radius, communication_radius, poi_sensing_radius: ``()`` r_obs, r_c, r_s.
    """

    delta: Array
    poi_distance: Array
    rover_distance: Array
    alive: Array
    poi_values: Array
    observation_radius: Array
    communication_radius: Array
    poi_sensing_radius: Array


@struct.dataclass
class Participation:
    """Who and what takes part: ``agents (T, n_rovers) bool`` and ``targets (T, n_pois) bool``."""

    agents: Array
    targets: Array


def eligibility(summary: RoverSummary) -> Array:
    """``(T, n_pois, n_rovers) bool``: rover alive and within r_obs of the POI at step t."""
    within = summary.poi_distance <= summary.observation_radius
    return within & summary.alive[:, None, :]


def objective(
    summary: RoverSummary,
    agent_weights: Array,
    participation: Participation | None = None,
    coupling: int = 1,
) -> Array:
    """System objective G of an episode for the weighted team ``agent_weights (n_rovers,)``."""
    eligible = eligibility(summary)
    if participation is not None:
        eligible = eligible & participation.agents[:, None, :] & participation.targets[:, :, None]
    per_step = jax.vmap(weighted_step_values, in_axes=(0, 0, None, None, None))(
        summary.delta, eligible, summary.poi_values, agent_weights, coupling
    )
    return jnp.sum(jnp.max(per_step, axis=0))


def participation_of(summary: RoverSummary, viewer: Array) -> Participation:
    """What rover ``viewer`` senses per step: rovers within r_c (itself too), POIs within r_s."""
    agents = summary.rover_distance[:, viewer, :] <= summary.communication_radius
    agents = agents.at[:, viewer].set(True)
    targets = summary.poi_distance[:, :, viewer] <= summary.poi_sensing_radius
    return Participation(agents=agents, targets=targets)


def closed_form_credit(summary: RoverSummary, coupling: int) -> tuple[Array, Array, Array]:
    """Episodic G ``()``, D ``(n_rovers,)`` and P ``(n_rovers,)`` from order statistics.

    For k = 1 this is the form of SPEC: each rover's best over the episode, then the two
    smallest over rovers; for k ≥ 2 the per-step k + 1 smallest, then the best step.
    """
    eligible = eligibility(summary)
    if coupling == 1:
        best = jnp.min(jnp.where(eligible, summary.delta, jnp.inf), axis=0)  # (M, N)
        full, removed, alone = closed_form_step_values(
            best, jnp.isfinite(best), summary.poi_values, 1
        )
        g = jnp.sum(full)
        return g, g - jnp.sum(removed, axis=0), jnp.sum(alone, axis=0)
    full, removed, alone = jax.vmap(closed_form_step_values, in_axes=(0, 0, None, None))(
        summary.delta, eligible, summary.poi_values, coupling
    )
    g = jnp.sum(jnp.max(full, axis=0))
    return g, g - jnp.sum(jnp.max(removed, axis=0), axis=0), jnp.sum(jnp.max(alone, axis=0), axis=0)


def closed_form_dpp_values(summary: RoverSummary, coupling: int) -> Array:
    """Every D++ counterfactual's episodic objective ``(C,)`` from order statistics.

    The values are ordered as :func:`spacemarl.credit.structures.counterfactuals` lists
    them for ``dpp``: the team, each rover removed, then rover ``i`` with ``n`` extra copies
    (``i`` major, ``n = 1 … N − 1``); per POI the best step counts, as in :func:`objective`.
    ``credit_from_values("dpp", …)`` of them is D++.
    """
    eligible = eligibility(summary)

    def step(delta: Array, elig: Array) -> Array:
        full, removed, _ = closed_form_step_values(delta, elig, summary.poi_values, coupling)
        copies = closed_form_copies_values(delta, elig, summary.poi_values, coupling, full)
        n = delta.shape[-1]
        return jnp.concatenate([full[None, :], removed.T, copies.reshape(n * (n - 1), -1)])

    per_step = jax.vmap(step)(summary.delta, eligible)  # (T, C, M)
    return jnp.sum(jnp.max(per_step, axis=0), axis=-1)

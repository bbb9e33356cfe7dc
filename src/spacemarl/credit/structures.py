"""Reward structures G, P, D, D(PO) and D++ built from any environment's system objective.

An environment with a system objective exposes
``objective(summary, agent_weights, participation=None) -> ()`` where ``agent_weights
(num_agents,)`` says how many times each agent counts (0 removed, 1 as is, 1 + n for n extra
copies) and ``participation`` optionally restricts who and what takes part (for D(PO)). Every
structure is a fixed list of *counterfactual* evaluations of that objective; a structure's
credit is a function of those values. Because the list is static, an environment can also
keep the counterfactuals' running values inside ``step`` and pay per-step rewards
``r_t = F(1..t) − F(1..t−1)`` that sum to the episodic credit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array

RewardStructure = Literal["global", "local", "difference", "difference_po", "dpp"]
REWARD_STRUCTURES: tuple[str, ...] = ("global", "local", "difference", "difference_po", "dpp")
SHORT_NAMES: dict[str, str] = {
    "global": "G",
    "local": "P",
    "difference": "D",
    "difference_po": "D(PO)",
    "dpp": "D++",
}


def check_structure(structure: str) -> None:
    """Raise ``ValueError`` unless ``structure`` is one of :data:`REWARD_STRUCTURES`."""
    if structure not in REWARD_STRUCTURES:
        raise ValueError(
            f"reward = {structure!r} is not allowed; expected one of {REWARD_STRUCTURES}"
        )


def counterfactuals(structure: str, num_agents: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The evaluations a structure needs, as static arrays.

    Returns:
        weights: ``(C, num_agents) int32`` agent weights of each evaluation.
        viewer: ``(C,) int32`` the agent whose view restricts participation (−1: no restriction).
        local: ``(C,) bool`` evaluations of an agent alone, where an environment may relax
            coupling (the rover's P under coupling k counts k as 1).
    """
    check_structure(structure)
    n = num_agents
    ones = np.ones((1, n), np.int32)
    removed = 1 - np.eye(n, dtype=np.int32)
    alone = np.eye(n, dtype=np.int32)
    none = np.full((n,), -1, np.int32)
    if structure == "global":
        return ones, np.array([-1], np.int32), np.array([False])
    if structure == "local":
        return alone, none, np.ones((n,), bool)
    if structure == "difference":
        return (
            np.concatenate([ones, removed]),
            np.full((n + 1,), -1, np.int32),
            np.zeros(n + 1, bool),
        )
    if structure == "difference_po":
        viewers = np.arange(n, dtype=np.int32)
        weights = np.concatenate([np.ones((n, n), np.int32), removed])
        return weights, np.concatenate([viewers, viewers]), np.zeros(2 * n, bool)
    # dpp: full team, each agent removed, then agent i with n extra copies for n = 1..N−1
    copies = [
        ones[0] + extra * np.eye(n, dtype=np.int32)[i] for i in range(n) for extra in range(1, n)
    ]
    extra_rows = np.asarray(copies, np.int32).reshape(-1, n)
    weights = np.concatenate([ones, removed, extra_rows])
    return weights, np.full((len(weights),), -1, np.int32), np.zeros(len(weights), bool)


def dpp_select(difference: Array, dpp_values: Array) -> Array:
    """D++ selection rule of SPEC (after Rahmattalabi et al. 2016).

    Args:
        difference: ``(num_agents,)`` D_i.
        dpp_values: ``(num_agents, num_agents − 1)`` D++_i(n) for n = 1..N − 1.

    Returns:
        ``(num_agents,)``: D_i if D++_i(N − 1) ≤ D_i, else the first D++_i(n) that exceeds D_i.
    """
    if dpp_values.shape[-1] == 0:
        return difference
    top = dpp_values[:, -1]
    improves = dpp_values > difference[:, None]
    first = jnp.argmax(improves, axis=-1)
    chosen = jnp.take_along_axis(dpp_values, first[:, None], axis=-1)[:, 0]
    return jnp.where(top <= difference, difference, chosen)


def credit_from_values(structure: str, values: Array, num_agents: int) -> Array:
    """Each agent's credit ``(num_agents,)`` from the counterfactual objective values ``(C,)``.

    ``values`` are ordered as :func:`counterfactuals` lists them.
    """
    n = num_agents
    if structure == "global":
        return jnp.broadcast_to(values[0], (n,))
    if structure == "local":
        return values
    if structure == "difference":
        return values[0] - values[1 : n + 1]
    if structure == "difference_po":
        return values[:n] - values[n : 2 * n]
    if structure == "dpp":
        difference = values[0] - values[1 : n + 1]
        extra = jnp.arange(1, n, dtype=values.dtype)
        plus = (values[n + 1 :].reshape(n, n - 1) - values[0]) / extra
        return dpp_select(difference, plus)
    raise ValueError(f"unknown reward structure {structure!r}")


Objective = Callable[..., Array]
ParticipationFn = Callable[[Any, Array], Any]


def episodic_credit(
    structure: str,
    objective: Objective,
    summary: Any,
    num_agents: int,
    participation: ParticipationFn | None = None,
    local_objective: Objective | None = None,
) -> Array:
    """Episodic credit ``(num_agents,)`` of ``structure`` by vmapped objective evaluations.

    Args:
        structure: one of :data:`REWARD_STRUCTURES`.
        objective: ``objective(summary, agent_weights (n,), participation) -> ()``.
        summary: what the episode left (a pytree the objective reads).
        num_agents: team size.
        participation: ``participation(summary, viewer ()) -> masks`` (needed for D(PO)).
        local_objective: objective used for agents alone (defaults to ``objective``).
    """
    weights, viewer, local = counterfactuals(structure, num_agents)
    weights_j = jnp.asarray(weights)
    if structure == "difference_po":
        if participation is None:
            raise ValueError("difference_po needs a participation function")
        part_fn = participation

        def evaluate_po(w: Array, v: Array) -> Array:
            return objective(summary, w, part_fn(summary, v))

        values = jax.vmap(evaluate_po)(weights_j, jnp.asarray(viewer))
    elif bool(local.all()) and local_objective is not None:
        alone_fn = local_objective
        values = jax.vmap(lambda w: alone_fn(summary, w))(weights_j)
    else:
        values = jax.vmap(lambda w: objective(summary, w, None))(weights_j)
    return credit_from_values(structure, values, num_agents)


def per_step_from_running(structure: str, running_values: Array, num_agents: int) -> Array:
    """Per-step rewards ``(T, num_agents)`` from running counterfactual values ``(T, C)``.

    ``running_values[t]`` is each counterfactual's objective over steps 1..t+1; the rewards
    telescope, so their sum over t equals the episodic credit.
    """
    credit = jax.vmap(lambda v: credit_from_values(structure, v, num_agents))(running_values)
    previous = jnp.concatenate([jnp.zeros_like(credit[:1]), credit[:-1]])
    return credit - previous

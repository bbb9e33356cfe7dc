"""Scripted scout policies: a heuristic (reads the true state, both control modes) and a
uniform random policy.

The heuristic drills where drilling tells something (an undrilled frontier cell or an
uncleared suspected site under the scout), otherwise works a frontier that is within two
decisions' reach, otherwise heads for a suspected site (scout ``i`` takes the
``(i mod k)``-th nearest of the ``k ≤ 3`` it knows, so the team spreads over the prior), and
otherwise goes to any frontier; with nothing left it drills in place. At low level it turns
towards the same target, thrusts once facing it, and drills where the high level would.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.envs.scouts.env import (
    DRILL,
    FRONTIER,
    N_NEAREST,
    ScoutsEnv,
    ScoutsParams,
    ScoutsState,
    frontier_cells,
)

Array = jax.Array


def heuristic_decisions(env: ScoutsEnv, state: ScoutsState, params: ScoutsParams) -> Array:
    """``(N,) int32`` the heuristic's high-level decision per scout (see the module doc)."""
    points, exists, distance = env.targets(state)
    del points
    cell = env.cell_of(state.pose[:, :2])
    drilled = state.checked.reshape(-1)[cell]
    on_frontier = frontier_cells(state.checked, state.concentration).reshape(-1)[cell]
    site_cells = env.cell_of(state.suspected)
    uncleared = ~state.checked.reshape(-1)[site_cells]
    on_site = jnp.any((site_cells[None] == cell[:, None]) & uncleared[None], axis=-1)
    drill_here = ~drilled & (on_frontier | on_site)
    n_known = jnp.sum(exists[:, :N_NEAREST], axis=-1)
    pick = jnp.arange(env.num_agents) % jnp.maximum(n_known, 1)
    reach = params.speed * env.ticks_per_decision
    near_frontier = exists[:, FRONTIER] & (distance[:, FRONTIER] <= 2 * reach)
    action = jnp.where(
        near_frontier,
        FRONTIER,
        jnp.where(n_known > 0, pick, jnp.where(exists[:, FRONTIER], FRONTIER, DRILL)),
    )
    return jnp.where(drill_here, DRILL, action).astype(jnp.int32)


def heuristic_policy(env: ScoutsEnv, state: ScoutsState, params: ScoutsParams) -> Array:
    """The heuristic's team actions: ``(N,) int32`` decisions at high level, ``(N, 3)
    float32`` (thrust, turn, drill) at low level."""
    decision = heuristic_decisions(env, state, params)
    if env.control == "high":
        return decision
    points, exists, _ = env.targets(state)
    pick = jnp.minimum(decision, FRONTIER)
    goal = jnp.take_along_axis(points, pick[:, None, None], axis=1)[:, 0]
    has_goal = jnp.take_along_axis(exists, pick[:, None], axis=1)[:, 0] & (decision != DRILL)
    gap = goal - state.pose[:, :2]
    dist = jnp.linalg.norm(gap, axis=-1)
    bearing = jnp.arctan2(gap[:, 1], gap[:, 0]) - state.pose[:, 2]
    bearing = jnp.mod(bearing + jnp.pi, 2 * jnp.pi) - jnp.pi
    turn = jnp.clip(bearing / jnp.maximum(params.turn_rate, 1e-6), -1.0, 1.0)
    facing = jnp.abs(bearing) <= params.turn_rate
    thrust = jnp.where(facing, jnp.minimum(dist / params.speed, 1.0), 0.0)
    move = jnp.stack([thrust, turn, -jnp.ones_like(turn)], axis=-1)
    drill = jnp.array([0.0, 0.0, 1.0])
    # a scout at its goal (or with none) drills where the high level would, else waits
    arrived = dist < 1e-4
    wait = jnp.zeros(3)
    act = jnp.where(has_goal[:, None] & ~arrived[:, None], move, wait)
    return jnp.where((decision == DRILL)[:, None], drill, act).astype(jnp.float32)


def random_policy(env: ScoutsEnv, key: Array) -> Array:
    """A uniform random policy: ``(N,) int32`` decisions in ``0..4`` (masks ignored: a move
    without a target is a no-op) or ``(N, 3)`` uniform in ``[−1, 1]`` at low level."""
    if env.control == "high":
        return jax.random.randint(key, (env.num_agents,), 0, DRILL + 1, dtype=jnp.int32)
    return jax.random.uniform(key, (env.num_agents, 3), minval=-1.0, maxval=1.0)


ScriptedPolicy = Callable[[ScoutsEnv, Any, Any, Array], Array]

SCRIPTED_POLICIES: dict[str, ScriptedPolicy] = {
    "random": lambda env, state, params, key: random_policy(env, key),
    "heuristic": lambda env, state, params, key: heuristic_policy(env, state, params),
}
"""The scripted policies by name, each ``policy(env, state, params, key) -> actions``."""

"""Scripted policies for ship tracking: random tilting (the seed's baseline), a decentralised
heuristic, and the oracle (a central planner that knows where the ship is).

All three are jit-safe. ``heuristic_policy`` and ``oracle_policy`` read the true state
(``policy(env, state, params) -> actions``, the registry's heuristic signature);
``random_policy(env, key)`` draws. :data:`SCRIPTED_POLICIES` gives each under one signature,
``policy(env, state, params, key) -> actions``, so a reproduction reaches them by name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.envs.ship_tracking.env import (
    MINUS_X,
    MINUS_Y,
    PLUS_X,
    PLUS_Y,
    STAY,
    TILT_MOVES,
    ShipTrackingEnv,
    ShipTrackingParams,
    ShipTrackingState,
    wrapped_offset,
)

Array = jax.Array


def steer(env: ShipTrackingEnv, tilt: Array, desired: Array, params: ShipTrackingParams) -> Array:
    """Team actions moving each camera's tilt ``(N, 2)`` towards ``desired (N, 2)``.

    Discrete: one axis per step, the one with the larger gap (x on ties), ``STAY`` when both
    gaps are under half a ``tilt_rate``. Continuous: the gap in units of ``tilt_rate``, clipped
    to ``[−1, 1]`` per axis.
    """
    gap = desired - tilt
    if env.action_type == "continuous":
        return jnp.clip(gap / params.tilt_rate, -1.0, 1.0).astype(jnp.float32)
    along_x = jnp.abs(gap[:, 0]) >= jnp.abs(gap[:, 1])
    x_move = jnp.where(gap[:, 0] > 0, PLUS_X, MINUS_X)
    y_move = jnp.where(gap[:, 1] > 0, PLUS_Y, MINUS_Y)
    move = jnp.where(along_x, x_move, y_move)
    idle = jnp.max(jnp.abs(gap), axis=-1) < 0.5 * params.tilt_rate
    return jnp.where(idle, STAY, move).astype(jnp.int32)


def predicted_ship(env: ShipTrackingEnv, state: ShipTrackingState) -> Array:
    """``(2,) int32`` the ship's cell after the next step, as a planner that knows its route
    predicts it: the next hop to its port (shuttling: to the other port once it has arrived;
    in the random-ports experiment it stays put in the prediction until the draw is known)."""
    ports = jnp.asarray(env.port_cells)[state.map_index]
    arrived = state.ship == ports[state.target]
    if env.ship_route == "shuttle":
        first, second = env.shuttle_ports
        other = jnp.where(state.target == first, second, first)
        target = jnp.where(arrived, other, state.target)
        return env.ship_xy(jnp.asarray(env.next_hop)[state.map_index, target, state.ship])
    hop = jnp.asarray(env.next_hop)[state.map_index, state.target, state.ship]
    return env.ship_xy(jnp.where(arrived, state.ship, hop))


def oracle_policy(
    env: ShipTrackingEnv, state: ShipTrackingState, params: ShipTrackingParams
) -> Array:
    """The central planner: every camera aims at where the ship will be after the step.

    It knows the ship's route (:func:`predicted_ship`) and each satellite's next nadir, and
    steers each tilt towards the ship's offset from that nadir, clipped to ``[−T, T]``: the
    satellite over the ship keeps it centred, the others wait at the edge of their reach
    nearest to it, ready for the hand-over. Along a moving axis of a ground track, a ship that
    has fallen behind the reach (offset below ``−(T + h)`` against the motion) is only met
    again on the next pass, from the front, so the camera waits tilted fully forward instead
    of following the wrapped offset (which would swing it from one edge to the other as the
    ship crosses the far side of the grid). Team actions ``(N,)`` or ``(N, 2)``.
    """
    ship = predicted_ship(env, state).astype(jnp.float32)
    nadir = env.nadirs(state.time + 1, params).astype(jnp.float32)
    offset = wrapped_offset(ship[None, :], nadir, jnp.asarray(env.size))
    limit = params.tilt_limit
    velocity = jnp.asarray(params.track_velocity, jnp.float32)
    behind = (velocity != 0) & (offset * velocity < -(limit + params.footprint_half_width))
    desired = jnp.where(behind, limit * velocity, jnp.clip(offset, -limit, limit))
    if env.action_type == "continuous":
        return steer(env, state.tilt, desired, params)
    # discrete: one axis a step, so look one step ahead: the move that keeps most of the
    # ship's cell in view after the step, then the one that ends nearest the desired tilt
    moves = jnp.asarray(TILT_MOVES) * params.tilt_rate  # (5, 2)
    tilts = jnp.clip(state.tilt[:, None, :] + moves[None], -limit, limit)  # (N, 5, 2)
    share = jax.vmap(lambda t: env.footprint_share(ship, nadir + t, params), in_axes=1)(tilts)
    gap = jnp.abs(tilts - desired[:, None, :])
    score = 10.0 * share.T - jnp.max(gap, axis=-1) - 0.01 * jnp.sum(gap, axis=-1)
    return jnp.argmax(score, axis=-1).astype(jnp.int32)


def heuristic_policy(
    env: ShipTrackingEnv, state: ShipTrackingState, params: ShipTrackingParams
) -> Array:
    """A decentralised rule from what each satellite observes (its own nadir, tilt, track and
    sighting, and with ``communication`` the team's last report).

    1. A satellite that sees the ship keeps it centred, leading its own nadir's next move.
    2. Otherwise, with ``communication`` and a report, it aims at the reported position.
    3. Otherwise it sweeps across its track: the y tilt runs a triangle wave between ``−T``
       and ``T`` (one cell a step, satellites in different phases) and the x tilt returns to 0.

    Team actions ``(N,)`` or ``(N, 2)``.
    """
    size = jnp.asarray(env.size)
    nadir = env.nadirs(state.time, params).astype(jnp.float32)
    nadir_next = env.nadirs(state.time + 1, params).astype(jnp.float32)
    ship = env.ship_xy(state.ship).astype(jnp.float32)
    limit = params.tilt_limit
    # seen: the ship's offset from the nadir now (the footprint holds it), the nadir's move
    # subtracted so the camera is where the ship is after the step if it stood still
    seen_target = wrapped_offset(ship[None, :], nadir, size) - (nadir_next - nadir)
    report = state.report.astype(jnp.float32)
    report_target = wrapped_offset(report[None, :], nadir_next, size)
    period = jnp.maximum(4.0 * limit, 1.0)
    phase = (state.time + jnp.arange(env.num_agents) * period / env.num_agents) % period
    wave = jnp.where(phase < 2 * limit, -limit + phase, 3 * limit - phase)
    sweep = jnp.stack([jnp.zeros_like(wave), wave], axis=-1)
    desired = sweep
    if env.communication:
        known = state.report_time >= 0
        desired = jnp.where(known, report_target, desired)
    desired = jnp.where(state.sees[:, None], seen_target, desired)
    desired = jnp.clip(desired, -limit, limit)
    return steer(env, state.tilt, desired, params)


def random_policy(env: ShipTrackingEnv, key: Array) -> Array:
    """Random tilting, the seed's baseline: a uniform discrete action per satellite
    (``(N,) int32``), or a uniform tilt change in ``[−1, 1]²`` (``(N, 2)``) for continuous
    actions."""
    if env.action_type == "discrete":
        return jax.random.randint(key, (env.num_agents,), 0, 5, dtype=jnp.int32)
    return jax.random.uniform(key, (env.num_agents, 2), minval=-1.0, maxval=1.0)


ScriptedPolicy = Callable[[ShipTrackingEnv, Any, Any, Array], Array]

SCRIPTED_POLICIES: dict[str, ScriptedPolicy] = {
    "random": lambda env, state, params, key: random_policy(env, key),
    "heuristic": lambda env, state, params, key: heuristic_policy(env, state, params),
    "oracle": lambda env, state, params, key: oracle_policy(env, state, params),
}
"""The three scripted policies by name, each ``policy(env, state, params, key) -> actions``."""

"""Scripted push policies: a heuristic (reads the true state) and a uniform random policy.

The heuristic works on one target at a time, the whole team together: the active target
nearest to a goal. It pushes that target along a face normal towards the goal (an axis of the
world, since targets do not rotate; vertically until the target is level with the goal, then
horizontally). Each acting robot takes a slot behind the target's back face (slots spread
along the face in the order the robots stand across it, as many as fit; the others wait
behind them), walks round the target when it is in front of it (first beside it, then down
beside it to the back), and once in its slot drives straight along the push direction.
Robots slow to half speed when a teammate is just ahead, below the fall threshold of the
presets. With ``attach`` (carry-to-goal) a robot drives to the target and, once carrying it,
to the nearest goal point.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.envs.push.env import EPS, PushEnv, PushParams, PushState, goal_point

Array = jax.Array

SLOT_TOLERANCE = 1.5  # distance from its slot at which a robot starts pushing
FACE_GAP = 0.5  # slots sit this far behind the back face
AXIS_TOLERANCE = 0.5  # a vertical gap to the goal below this counts as closed
SLOT_GAP = 0.2  # gap between neighbouring robots in their slots
DETOUR = 3.0  # clearance kept when walking round the target


def drive_to(pose: Array, waypoint: Array, params: PushParams) -> Array:
    """``(N, 2)`` unicycle commands ``(forward, turn)`` that steer each pose ``(N, 3)``
    towards its waypoint ``(N, 2)``: turn towards it, drive once roughly facing it, slow
    down on arrival."""
    gap = waypoint - pose[:, :2]
    dist = jnp.linalg.norm(gap, axis=-1)
    bearing = jnp.arctan2(gap[:, 1], gap[:, 0]) - pose[:, 2]
    bearing = jnp.mod(bearing + jnp.pi, 2 * jnp.pi) - jnp.pi
    turn = jnp.clip(bearing / params.turn_rate, -1.0, 1.0)
    forward = jnp.where(jnp.abs(bearing) < jnp.pi / 3, jnp.cos(bearing), 0.0)
    forward = forward * jnp.minimum(dist / params.robot_speed, 1.0)
    return jnp.stack([forward, turn], -1)


def heuristic_policy(env: PushEnv, state: PushState, params: PushParams) -> Array:
    """``(N, 2) float32`` the heuristic's ``(forward, turn)`` per robot (module docstring)."""
    pos, theta = state.pose[:, :2], state.pose[:, 2]
    radius = params.robot_radius
    acting = env.alive(state)
    free = state.active & (state.carrier < 0)
    to_goal = goal_point(state.targets, state.goals) - state.targets  # (M, 2)
    gdist = jnp.where(free, jnp.linalg.norm(to_goal, axis=-1), jnp.inf)
    k = jnp.argmin(gdist)
    centre, g = state.targets[k], to_goal[k]
    half = jnp.asarray(params.target_size)[k] / 2.0
    # a fixed order of the axes (close the vertical gap, then the horizontal one): choosing
    # the larger gap flips between faces on a diagonal and the team keeps walking round
    x_axis = jnp.abs(g[1]) <= AXIS_TOLERANCE
    d = jnp.where(
        x_axis,
        jnp.array([1.0, 0.0]) * jnp.where(g[0] >= 0, 1.0, -1.0),
        jnp.array([0.0, 1.0]) * jnp.where(g[1] >= 0, 1.0, -1.0),
    )
    perp = jnp.stack([-d[1], d[0]])
    half_d, half_p = jnp.sum(half * jnp.abs(d)), jnp.sum(half * jnp.abs(perp))

    # slots along the back face, one per acting robot in the order they stand across the
    # push direction (so nobody crosses a teammate's path to its slot), as many as fit with
    # their centres on the face; the others wait one robot further back
    rel = pos - centre[None]
    along, across = rel @ d, rel @ perp
    order = jnp.argsort(jnp.where(acting, across, jnp.inf))
    rank = jnp.argsort(order)
    spacing = 2.0 * radius + SLOT_GAP
    fit = jnp.floor(2.0 * half_p / spacing) + 1.0
    pushers = jnp.minimum(jnp.maximum(jnp.sum(acting), 1), fit)
    waiting = rank >= pushers
    offset = jnp.where(waiting, 0.0, (rank - (pushers - 1) / 2.0) * spacing)
    back = half_d + radius + FACE_GAP
    depth = back + jnp.where(waiting, 2.0 * radius + DETOUR, 0.0)
    slot = centre[None] - d[None] * depth[:, None] + perp[None] * offset[:, None]

    side = jnp.where(across >= 0, 1.0, -1.0)
    beside = half_p + radius + DETOUR
    in_front = along > -(half_d + radius)
    blocking = jnp.abs(across) < half_p + radius + 1.0
    step_aside = centre[None] + perp[None] * (side * beside)[:, None] + d[None] * along[:, None]
    go_back = centre[None] + perp[None] * (side * beside)[:, None] - d[None] * back
    waypoint = jnp.where(
        (in_front & blocking)[:, None], step_aside, jnp.where(in_front[:, None], go_back, slot)
    )
    command = drive_to(state.pose, waypoint, params)
    standing = waiting & (jnp.linalg.norm(pos - slot, axis=-1) < SLOT_TOLERANCE)
    command = jnp.where(standing[:, None], 0.0, command)

    # in the slot: push straight along d, correcting drift across the face
    in_slot = (jnp.linalg.norm(pos - slot, axis=-1) < SLOT_TOLERANCE) & ~waiting
    # perp is d turned left: a robot right of its slot (across < offset) steers left
    want = jnp.arctan2(d[1], d[0]) + 0.1 * jnp.clip(offset - across, -3.0, 3.0)
    err = jnp.mod(want - theta + jnp.pi, 2 * jnp.pi) - jnp.pi
    push = jnp.stack(
        [jnp.where(jnp.abs(err) < 0.35, 1.0, 0.0), jnp.clip(err / params.turn_rate, -1.0, 1.0)],
        -1,
    )
    command = jnp.where(in_slot[:, None], push, command)

    if env.attach:
        mine = state.carrier[None, :] == jnp.arange(env.num_agents)[:, None]
        carrying = jnp.any(mine & state.active[None, :], axis=-1)
        dist = jnp.linalg.norm(pos[:, None] - state.targets[None], axis=-1)
        nearest = jnp.argmin(jnp.where(free[None, :], dist, jnp.inf), axis=-1)
        aim = jnp.where(carrying[:, None], goal_point(pos, state.goals), state.targets[nearest])
        command = drive_to(state.pose, aim, params)

    # never ram a teammate: half speed with one just ahead (below the presets' fall speed)
    heading = jnp.stack([jnp.cos(theta), jnp.sin(theta)], -1)
    gap = pos[None, :, :] - pos[:, None, :]  # (N, N, 2) i → j
    dist = jnp.linalg.norm(gap, axis=-1)
    ahead = jnp.sum(heading[:, None] * gap, -1) / jnp.maximum(dist, EPS) > 0.3
    near = ahead & (dist < 2.0 * radius + 2.0) & state.working[None, :]
    near = near & ~jnp.eye(env.num_agents, dtype=bool)
    slow = jnp.any(near, axis=-1)
    forward = jnp.where(slow, jnp.minimum(command[:, 0], 0.5), command[:, 0])
    command = jnp.stack([forward, command[:, 1]], -1)
    nothing = ~jnp.any(free) & ~(env.attach & jnp.any(state.active))
    command = jnp.where(nothing | ~acting[:, None], 0.0, command)
    return command.astype(jnp.float32)


def random_policy(env: PushEnv, key: Array) -> Array:
    """``(N, 2) float32`` uniform ``(forward, turn)`` in ``[−1, 1]²``."""
    return jax.random.uniform(key, (env.num_agents, 2), minval=-1.0, maxval=1.0)


ScriptedPolicy = Callable[[PushEnv, Any, Any, Array], Array]

SCRIPTED_POLICIES: dict[str, ScriptedPolicy] = {
    "random": lambda env, state, params, key: random_policy(env, key),
    "heuristic": lambda env, state, params, key: heuristic_policy(env, state, params),
}
"""The scripted policies by name, each ``policy(env, state, params, key) -> actions``."""

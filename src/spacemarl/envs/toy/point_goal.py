"""A continuous point-to-goal task with an exactly known optimal return (Box actions).

Every agent is a point in the square ``[−1, 1]²`` with its own goal, both drawn uniformly at
reset. Its action ``a ∈ [−1, 1]²`` moves it by ``speed · a`` (actions are clipped to the box,
positions to the square); the reward after each step is minus its distance to its goal,
``r_t = −‖p_t − g‖``. Episodes are truncated at ``max_steps`` and never terminate, so a learner
must bootstrap the time-out from ``final_obs``.

The optimum is known exactly. Each axis moves independently by at most ``speed`` per step, so
after ``t`` steps the offset on axis ``k`` is at least ``max(0, |Δ_k| − t · speed)``
(``Δ = g − p_0``), and the greedy action ``clip((g − p) / speed, −1, 1)`` reaches that bound on
every axis at every step at once. Hence the optimal return of an episode is
``−Σ_{t=1}^{T} ‖max(0, |Δ| − t · speed)‖`` (:meth:`PointGoalEnv.optimal_return`), and 0 is an
upper bound on every return.

Observation of agent ``i``: ``[p_i, g_i − p_i]`` (4 numbers in ``[−2, 2]``); the global state
is every agent's ``[p, g]``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int, param
from spacemarl.core.spaces import Box
from spacemarl.core.types import TimeStep
from spacemarl.envs.toy.settings import build_params, split_settings

Array = jax.Array

PRESETS: tuple[str, ...] = ("single", "team")


@struct.dataclass
class PointGoalParams:
    """Numeric parameters of the point-to-goal task (every field vmappable)."""

    speed: float = param(
        0.2, "largest move per axis and step (an action of ±1)", low=0.0, low_open=True, high=2.0
    )


@struct.dataclass
class PointGoalState:
    """State of a point-to-goal episode.

    Attributes:
        positions: ``(num_agents, 2) float32`` in ``[−1, 1]²``.
        goals: ``(num_agents, 2) float32`` in ``[−1, 1]²``.
        time: ``() int32`` steps taken.
    """

    positions: Array
    goals: Array
    time: Array


@struct.dataclass
class PointGoalMetrics:
    """Per-step metrics.

    Attributes:
        distance: ``(num_agents,) float32`` each agent's distance to its goal after the step.
    """

    distance: Array


class PointGoalEnv(MultiAgentEnv[PointGoalState, PointGoalParams]):
    """Points that move to their own goals: ``Box(−1, 1, (2,))`` actions, reward −distance.

    Args:
        num_agents: team size.
        max_steps: the episode's length (a truncation).
    """

    name = "point_goal"

    def __init__(self, num_agents: int = 1, max_steps: int = 10) -> None:
        check_int("PointGoalEnv", "num_agents", num_agents, 1, 1024)
        check_int("PointGoalEnv", "max_steps", max_steps, 1, 100_000)
        self.num_agents = num_agents
        self.max_steps = max_steps

    # -- parameters ------------------------------------------------------------------------
    def make_params(self, **fields: Any) -> PointGoalParams:
        """Validated parameters."""
        return build_params(PointGoalParams, fields)

    def default_params(self) -> PointGoalParams:
        """Speed 0.2."""
        return self.make_params()

    # -- known answers -----------------------------------------------------------------------
    def optimal_return(self, state: PointGoalState, params: PointGoalParams) -> Array:
        """``(num_agents,)`` the optimal undiscounted return from ``state`` (a fresh episode's, or
        any state: the remaining ``max_steps − time`` steps), jittable."""
        offset = jnp.abs(state.goals - state.positions)  # (N, 2)
        steps = jnp.arange(1, self.max_steps + 1, dtype=jnp.float32)  # (T,)
        left = jnp.maximum(0.0, offset[None] - steps[:, None, None] * params.speed)  # (T, N, 2)
        distance = jnp.sqrt(jnp.sum(jnp.square(left), axis=-1))  # (T, N)
        counted = (steps + state.time <= self.max_steps)[:, None]
        return -jnp.sum(jnp.where(counted, distance, 0.0), axis=0)

    # -- specs -----------------------------------------------------------------------------
    def observation_spec(self, params: PointGoalParams) -> Box:
        """``(4,)``: own position, offset to the goal."""
        return Box(-2.0, 2.0, (4,))

    def action_spec(self, params: PointGoalParams) -> Box:
        """``(2,)`` move in ``[−1, 1]²`` (scaled by ``speed``)."""
        return Box(-1.0, 1.0, (2,))

    def global_state(self, state: PointGoalState, params: PointGoalParams) -> Array:
        """``(num_agents, 4 · num_agents)``: every agent's ``[p, g]``, in every row."""
        row = jnp.concatenate([state.positions, state.goals], axis=-1).reshape(-1)
        return jnp.broadcast_to(row, (self.num_agents, row.shape[0]))

    def team_state(self, global_state: Array, params: PointGoalParams) -> Array:
        """``(4 · num_agents,)``: every agent's ``[p, g]`` (the rows are all the same)."""
        return global_state[0]

    # -- dynamics --------------------------------------------------------------------------
    def _timestep(self, state: PointGoalState, reward: Array) -> TimeStep:
        offset = state.goals - state.positions
        obs = jnp.concatenate([state.positions, offset], axis=-1)
        mask = jnp.ones((self.num_agents, 1), bool)
        info = PointGoalMetrics(distance=jnp.sqrt(jnp.sum(jnp.square(offset), axis=-1)))
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward,
            terminated=jnp.asarray(False),
            truncated=jnp.asarray(False),
            alive=jnp.ones((self.num_agents,), bool),
            action_mask=mask,
            final_action_mask=mask,
            info=info,
        )

    def reset_env(self, key: Array, params: PointGoalParams) -> tuple[PointGoalState, TimeStep]:
        """Positions and goals uniform in the square."""
        k_pos, k_goal = jax.random.split(key)
        shape = (self.num_agents, 2)
        state = PointGoalState(
            positions=jax.random.uniform(k_pos, shape, jnp.float32, -1.0, 1.0),
            goals=jax.random.uniform(k_goal, shape, jnp.float32, -1.0, 1.0),
            time=jnp.int32(0),
        )
        return state, self._timestep(state, jnp.zeros((self.num_agents,), jnp.float32))

    def step_env(
        self, key: Array, state: PointGoalState, actions: Array, params: PointGoalParams
    ) -> tuple[PointGoalState, TimeStep]:
        """Move by ``speed · clip(actions (num_agents, 2))``; reward −distance to the goal."""
        del key
        move = params.speed * jnp.clip(actions.astype(jnp.float32), -1.0, 1.0)
        positions = jnp.clip(state.positions + move, -1.0, 1.0)
        nxt = PointGoalState(positions=positions, goals=state.goals, time=state.time + 1)
        distance = jnp.sqrt(jnp.sum(jnp.square(state.goals - positions), axis=-1))
        return nxt, self._timestep(nxt, -distance)


def optimal_policy(env: PointGoalEnv, state: PointGoalState, params: PointGoalParams) -> Array:
    """``(num_agents, 2)`` the optimal actions ``clip((g − p) / speed, −1, 1)`` (the registry's
    heuristic; it attains :meth:`PointGoalEnv.optimal_return`)."""
    del env
    return jnp.clip((state.goals - state.positions) / params.speed, -1.0, 1.0)


def make_point_goal(
    preset: str = "single", **overrides: Any
) -> tuple[PointGoalEnv, PointGoalParams]:
    """Build a preset: ``single`` (1 agent) or ``team`` (3 agents, each its own goal), both
    10 steps at speed 0.2; ``overrides`` set ``num_agents``, ``max_steps`` or ``speed``."""
    if preset not in PRESETS:
        raise ValueError(f"point_goal: unknown preset {preset!r}; expected one of {PRESETS}")
    env_kwargs, param_kwargs = split_settings(
        "point_goal", overrides, ("num_agents", "max_steps"), PointGoalParams
    )
    env_kwargs = {"num_agents": 1 if preset == "single" else 3, **env_kwargs}
    env = PointGoalEnv(**env_kwargs)
    return env, env.make_params(**param_kwargs)

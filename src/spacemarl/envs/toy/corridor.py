"""A short 1-D corridor with a goal and a known optimal return, where masking matters.

Every agent walks its own corridor of ``length`` cells from cell 0 to the goal, the last cell.
Actions: 0 = left, 1 = right, 2 = dash (two cells right, stopping at the goal). Dashing is
forbidden on ``no_dash_cell``: the action mask says so, and a forbidden dash leaves the agent
where it is. Every step before the goal costs ``step_cost``; reaching it pays ``goal_reward``.
The episode terminates when every agent is at its goal and is truncated at ``max_steps``.

With the defaults (5 cells, no dash on cell 2) the shortest allowed path takes 3 steps
(dash, right, dash or right, dash, right) for an optimal return of 1 − 3 · 0.1 = 0.7 per agent;
ignoring the mask it would take 2 (dash, dash: 0.8).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int, param, validate_fields
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep

Array = jax.Array

PRESETS: tuple[str, ...] = ("default", "team")
LEFT, RIGHT, DASH = 0, 1, 2
MOVES = (-1, 1, 2)


@struct.dataclass
class CorridorParams:
    """Numeric parameters of the corridor (every field vmappable)."""

    step_cost: float = param(0.1, "cost of every step taken before the goal", low=0.0)
    goal_reward: float = param(1.0, "reward on the step that reaches the goal", low=0.0)
    no_dash_cell: int = param(2, "cell where the dash action is forbidden (−1: nowhere)", low=-1)


@struct.dataclass
class CorridorState:
    """State of a corridor episode.

    Attributes:
        positions: ``(num_agents,) int32`` cell of every agent.
        time: ``() int32`` steps taken.
    """

    positions: Array
    time: Array


@struct.dataclass
class CorridorMetrics:
    """Per-step metrics.

    Attributes:
        at_goal: ``(num_agents,) bool`` agents at their goal after the step.
        forbidden_taken: ``(num_agents,) bool`` agents that chose a forbidden action this step.
    """

    at_goal: Array
    forbidden_taken: Array


class CorridorEnv(MultiAgentEnv[CorridorState, CorridorParams]):
    """The corridor for ``num_agents`` agents, each in its own lane.

    Observation: one-hot of the agent's cell, ``(length,)``. Action: ``Discrete(3)``.
    """

    name = "corridor"

    def __init__(self, num_agents: int = 1, length: int = 5, max_steps: int = 20) -> None:
        check_int("CorridorEnv", "num_agents", num_agents, 1, 1024)
        check_int("CorridorEnv", "length", length, 2, 10_000)
        check_int("CorridorEnv", "max_steps", max_steps, 1, 1_000_000)
        self.num_agents = num_agents
        self.length = length
        self.max_steps = max_steps

    @property
    def goal(self) -> int:
        """The goal cell, ``length − 1``."""
        return self.length - 1

    # -- parameters ------------------------------------------------------------------------
    def make_params(self, **fields: Any) -> CorridorParams:
        """Validated parameters."""
        names = {f.name for f in dataclasses.fields(CorridorParams)}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(f"CorridorParams has no field(s) {sorted(unknown)}; fields: {names}")
        params = CorridorParams(**fields)
        validate_fields(params)
        check_int("CorridorParams", "no_dash_cell", params.no_dash_cell, -1, self.length - 1)
        return params

    def default_params(self) -> CorridorParams:
        """Step cost 0.1, goal reward 1, no dash on cell 2."""
        return self.make_params()

    def shortest_path(self, params: CorridorParams, use_mask: bool = True) -> int:
        """Fewest steps from cell 0 to the goal (breadth-first search; concrete params)."""
        blocked = int(params.no_dash_cell) if use_mask else -1
        frontier, seen, steps = {0}, {0}, 0
        while self.goal not in frontier:
            steps += 1
            nxt = set()
            for cell in frontier:
                for action, move in enumerate(MOVES):
                    if action == DASH and cell == blocked:
                        continue
                    nxt.add(min(max(cell + move, 0), self.goal))
            frontier = nxt - seen
            seen |= nxt
        return steps

    def optimal_return(self, params: CorridorParams, use_mask: bool = True) -> float:
        """Undiscounted return of the shortest path: ``goal_reward − step_cost · steps``."""
        steps = self.shortest_path(params, use_mask)
        return float(params.goal_reward) - float(params.step_cost) * steps

    # -- specs -----------------------------------------------------------------------------
    def observation_spec(self, params: CorridorParams) -> Box:
        """``(length,)`` one-hot of the agent's cell."""
        return Box(0.0, 1.0, (self.length,))

    def action_spec(self, params: CorridorParams) -> Discrete:
        """Left, right, dash."""
        return Discrete(3)

    def global_state(self, state: CorridorState, params: CorridorParams) -> Array:
        """``(num_agents, num_agents)``: every agent's position divided by the goal cell."""
        row = state.positions.astype(jnp.float32) / self.goal
        return jnp.broadcast_to(row, (self.num_agents, self.num_agents))

    # -- dynamics --------------------------------------------------------------------------
    def _mask(self, positions: Array, params: CorridorParams) -> Array:
        dash_ok = positions != params.no_dash_cell
        ones = jnp.ones_like(dash_ok)
        return jnp.stack([ones, ones, dash_ok], axis=-1)

    def _timestep(
        self, positions: Array, params: CorridorParams, reward: Array, done: Array, info: Any
    ) -> TimeStep:
        obs = jax.nn.one_hot(positions, self.length, dtype=jnp.float32)
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward,
            terminated=done,
            truncated=jnp.asarray(False),
            alive=jnp.ones((self.num_agents,), bool),
            action_mask=self._mask(positions, params),
            final_action_mask=self._mask(positions, params),
            info=info,
        )

    def reset_env(self, key: Array, params: CorridorParams) -> tuple[CorridorState, TimeStep]:
        """Every agent starts on cell 0."""
        del key
        positions = jnp.zeros((self.num_agents,), jnp.int32)
        none = jnp.zeros((self.num_agents,), bool)
        info = CorridorMetrics(at_goal=none, forbidden_taken=none)
        zeros = jnp.zeros((self.num_agents,), jnp.float32)
        ts = self._timestep(positions, params, zeros, jnp.asarray(False), info)
        return CorridorState(positions=positions, time=jnp.int32(0)), ts

    def step_env(
        self, key: Array, state: CorridorState, actions: Array, params: CorridorParams
    ) -> tuple[CorridorState, TimeStep]:
        """Move every agent not yet at its goal; ``actions (num_agents,) int32``."""
        del key
        pos = state.positions
        active = pos < self.goal
        allowed = jnp.take_along_axis(self._mask(pos, params), actions[:, None], 1)[:, 0]
        move = jnp.asarray(MOVES, jnp.int32)[actions]
        new = jnp.where(active & allowed, jnp.clip(pos + move, 0, self.goal), pos)
        arrived = active & (new == self.goal)
        reward = jnp.where(active, -params.step_cost, 0.0) + jnp.where(
            arrived, params.goal_reward, 0.0
        )
        done = jnp.all(new == self.goal)
        info = CorridorMetrics(at_goal=new == self.goal, forbidden_taken=active & ~allowed)
        ts = self._timestep(new, params, reward.astype(jnp.float32), done, info)
        return CorridorState(positions=new, time=state.time + 1), ts


def make_corridor(preset: str = "default", **overrides: Any) -> tuple[CorridorEnv, CorridorParams]:
    """Build a corridor preset: ``default`` (1 agent) or ``team`` (2 agents, own lanes).

    ``overrides`` set constructor arguments (``num_agents``, ``length``, ``max_steps``) or
    parameter fields.
    """
    if preset not in PRESETS:
        raise ValueError(f"corridor: unknown preset {preset!r}; expected one of {PRESETS}")
    env_kwargs: dict[str, Any] = {"num_agents": 1 if preset == "default" else 2}
    fields = {f.name for f in dataclasses.fields(CorridorParams)}
    param_kwargs: dict[str, Any] = {}
    for name, value in overrides.items():
        if name in ("num_agents", "length", "max_steps"):
            env_kwargs[name] = value
        elif name in fields:
            param_kwargs[name] = value
        else:
            raise ValueError(
                f"corridor: unknown setting {name!r}; constructor arguments ('num_agents', "
                f"'length', 'max_steps'), parameters {tuple(sorted(fields))}"
            )
    env = CorridorEnv(**env_kwargs)
    return env, env.make_params(**param_kwargs)

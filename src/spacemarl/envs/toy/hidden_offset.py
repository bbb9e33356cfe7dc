"""A cue-matching team game whose return carries a large offset only the global state shows.

Every step each agent sees its own cue ``c_i ∈ {0, …, K − 1}`` (drawn uniformly, afresh each
step) and is right when its action equals the cue. The whole team is paid, every step,

    r_t = (1 / N) Σ_i 1[a_{i,t} = c_{i,t}] + h,

where the offset ``h ~ Uniform[−offset_scale, offset_scale]`` is drawn at reset and held for
the episode's ``max_steps`` steps; the last step terminates the episode (a fixed horizon, not
a time-out). The offset does not depend on any action, so the optimal policy (``a_i = c_i``)
ignores it and its system objective — the episode's mean share of right actions,
``info.objective`` — is 1 (:meth:`HiddenOffsetEnv.optimal_objective`), against ``1 / K`` for
random actions (:meth:`HiddenOffsetEnv.random_objective`).

What each learner can know:

- an agent's observation is ``[one_hot(c_i), t / max_steps]``: its own cue and the time,
  never the offset nor the team-mates' cues;
- its row of the global state is ``[one_hot(c_i), t / max_steps, one_hot(c_1), …,
  one_hot(c_N), h]``: the offset and every cue.

So the value of a state, ``V(s_t) = (max_steps − t) (h + E[share right]) − …``, is a function
of the global state, but from an observation it is ambiguous by ``(max_steps − t) · h``: a
critic on observations (IPPO) leaves that spread — of standard deviation ``(max_steps − t) ·
offset_scale / √3`` — in every advantage, while a critic on the global state (MAPPO) can remove
it. The actors see the same observations in both, so a difference between the two comes from
the critic alone.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.core.env import MultiAgentEnv, agent_specific_state
from spacemarl.core.params import check_int, param
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep
from spacemarl.envs.toy.settings import build_params, split_settings

Array = jax.Array

PRESETS: tuple[str, ...] = ("default",)


@struct.dataclass
class HiddenOffsetParams:
    """Numeric parameters of the hidden-offset game (every field vmappable)."""

    offset_scale: float = param(
        3.0, "the episode's offset h is uniform on [−offset_scale, offset_scale]", low=0.0
    )


@struct.dataclass
class HiddenOffsetState:
    """State of a hidden-offset episode.

    Attributes:
        cues: ``(num_agents,) int32`` the cues of the current step.
        offset: ``() float32`` the episode's offset ``h``.
        time: ``() int32`` steps taken.
        right: ``() float32`` sum over the steps taken of the team's share of right actions.
    """

    cues: Array
    offset: Array
    time: Array
    right: Array


@struct.dataclass
class HiddenOffsetMetrics:
    """Per-step metrics.

    Attributes:
        objective: ``() float32`` the episode's mean share of right actions so far (0 at
            reset): the system objective, free of the offset.
        offset: ``() float32`` the episode's offset.
    """

    objective: Array
    offset: Array


class HiddenOffsetEnv(MultiAgentEnv[HiddenOffsetState, HiddenOffsetParams]):
    """``num_agents`` agents match their own cues among ``n_cues``; the team reward adds an
    offset seen only in the global state (module docstring).

    Observation ``(n_cues + 1,)``; action ``Discrete(n_cues)``; global-state rows
    ``(n_cues + 1 + num_agents · n_cues + 1,)``; ``max_steps`` steps, the last terminates.
    """

    name = "hidden_offset"

    def __init__(self, num_agents: int = 2, n_cues: int = 3, max_steps: int = 4) -> None:
        check_int("HiddenOffsetEnv", "num_agents", num_agents, 1, 64)
        check_int("HiddenOffsetEnv", "n_cues", n_cues, 2, 64)
        check_int("HiddenOffsetEnv", "max_steps", max_steps, 1, 10_000)
        self.num_agents = num_agents
        self.n_cues = n_cues
        self.max_steps = max_steps

    # -- parameters ------------------------------------------------------------------------
    def make_params(self, **fields: Any) -> HiddenOffsetParams:
        """Validated parameters (``offset_scale`` ≥ 0)."""
        return build_params(HiddenOffsetParams, fields)

    def default_params(self) -> HiddenOffsetParams:
        """Offsets on [−3, 3]."""
        return self.make_params()

    # -- known answers -----------------------------------------------------------------------
    def optimal_objective(self) -> float:
        """The optimal policy's objective: every action right, 1."""
        return 1.0

    def random_objective(self) -> float:
        """The expected objective of uniformly random actions, ``1 / n_cues``."""
        return 1.0 / self.n_cues

    def optimal_return(self, state: HiddenOffsetState, params: HiddenOffsetParams) -> Array:
        """``()`` the optimal undiscounted return from ``state``: every remaining step pays
        ``1 + h``."""
        del params
        return (self.max_steps - state.time).astype(jnp.float32) * (1.0 + state.offset)

    # -- specs -----------------------------------------------------------------------------
    def observation_spec(self, params: HiddenOffsetParams) -> Box:
        """``(n_cues + 1,)``: the own cue's one-hot and the elapsed fraction of the episode."""
        return Box(0.0, 1.0, (self.n_cues + 1,))

    def action_spec(self, params: HiddenOffsetParams) -> Discrete:
        """One of ``n_cues``."""
        return Discrete(self.n_cues)

    def _obs(self, state: HiddenOffsetState) -> Array:
        cues = jax.nn.one_hot(state.cues, self.n_cues, dtype=jnp.float32)  # (N, K)
        time = jnp.full((self.num_agents, 1), state.time / self.max_steps, jnp.float32)
        return jnp.concatenate([cues, time], axis=-1)

    def global_state(self, state: HiddenOffsetState, params: HiddenOffsetParams) -> Array:
        """``(num_agents, n_cues + 1 + num_agents · n_cues + 1)``: each agent's observation,
        then every agent's cue one-hot and the offset ``h``."""
        del params
        all_cues = jnp.reshape(jax.nn.one_hot(state.cues, self.n_cues, dtype=jnp.float32), (-1,))
        shared = jnp.concatenate([all_cues, state.offset[None]])
        return agent_specific_state(self._obs(state), shared)

    def team_state(self, global_state: Array, params: HiddenOffsetParams) -> Array:
        """``(num_agents · n_cues + 2,)``: the time, every cue and the offset."""
        del params
        return global_state[0, self.n_cues :]

    # -- dynamics --------------------------------------------------------------------------
    def _timestep(
        self, state: HiddenOffsetState, reward: Array, done: Array, info: HiddenOffsetMetrics
    ) -> TimeStep:
        obs = self._obs(state)
        mask = jnp.ones((self.num_agents, self.n_cues), bool)
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=jnp.full((self.num_agents,), reward, jnp.float32),
            terminated=jnp.asarray(done),
            truncated=jnp.asarray(False),
            alive=jnp.ones((self.num_agents,), bool),
            action_mask=mask,
            final_action_mask=mask,
            info=info,
        )

    def _cues(self, key: Array) -> Array:
        return jax.random.randint(key, (self.num_agents,), 0, self.n_cues, jnp.int32)

    def reset_env(
        self, key: Array, params: HiddenOffsetParams
    ) -> tuple[HiddenOffsetState, TimeStep]:
        """Draw the offset and the first cues."""
        k_cue, k_offset = jax.random.split(key)
        scale = jnp.asarray(params.offset_scale, jnp.float32)
        offset = jax.random.uniform(k_offset, (), jnp.float32, -1.0, 1.0) * scale
        state = HiddenOffsetState(
            cues=self._cues(k_cue), offset=offset, time=jnp.int32(0), right=jnp.float32(0.0)
        )
        info = HiddenOffsetMetrics(objective=jnp.float32(0.0), offset=offset)
        return state, self._timestep(state, jnp.float32(0.0), jnp.asarray(False), info)

    def step_env(
        self,
        key: Array,
        state: HiddenOffsetState,
        actions: Array,
        params: HiddenOffsetParams,
    ) -> tuple[HiddenOffsetState, TimeStep]:
        """Pay the share of right actions plus the offset; draw the next cues."""
        del params
        share = jnp.mean((actions.astype(jnp.int32) == state.cues).astype(jnp.float32))
        time = state.time + 1
        right = state.right + share
        nxt = HiddenOffsetState(cues=self._cues(key), offset=state.offset, time=time, right=right)
        info = HiddenOffsetMetrics(objective=right / time.astype(jnp.float32), offset=state.offset)
        return nxt, self._timestep(nxt, share + state.offset, time >= self.max_steps, info)


def optimal_policy(
    env: HiddenOffsetEnv, state: HiddenOffsetState, params: HiddenOffsetParams
) -> Array:
    """``(num_agents,) int32``: every agent plays its cue (the registry's heuristic)."""
    del env, params
    return state.cues


def make_hidden_offset(
    preset: str = "default", **overrides: Any
) -> tuple[HiddenOffsetEnv, HiddenOffsetParams]:
    """Build the hidden-offset game (``default``: 2 agents, 3 cues, 4 steps, offsets on
    [−3, 3]); ``overrides`` set ``num_agents``, ``n_cues``, ``max_steps`` or
    ``offset_scale``."""
    if preset not in PRESETS:
        raise ValueError(f"hidden_offset: unknown preset {preset!r}; expected one of {PRESETS}")
    env_kwargs, param_kwargs = split_settings(
        "hidden_offset", overrides, ("num_agents", "n_cues", "max_steps"), HiddenOffsetParams
    )
    env = HiddenOffsetEnv(**env_kwargs)
    return env, env.make_params(**param_kwargs)

"""Environment wrappers with typed states and infos: episode statistics, agent ids, global state."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Box, Space
from spacemarl.core.types import TimeStep

Array = jax.Array


class Wrapper(MultiAgentEnv[Any, Any]):
    """Delegates everything to ``env``; subclasses override the public ``reset``/``step``."""

    def __init__(self, env: MultiAgentEnv[Any, Any]) -> None:
        self.env = env
        self.num_agents = env.num_agents
        self.max_steps = env.max_steps
        self.name = env.name
        self.supports_render = env.supports_render

    def default_params(self) -> Any:
        """The wrapped environment's default parameters."""
        return self.env.default_params()

    def reset_env(self, key: Array, params: Any) -> tuple[Any, TimeStep]:
        """Delegate to the wrapped environment's public ``reset``."""
        return self.reset(key, params)

    def step_env(self, key: Array, state: Any, actions: Array, params: Any) -> tuple[Any, TimeStep]:
        """Delegate to the wrapped environment's public ``step``."""
        return self.step(key, state, actions, params)

    def reset(self, key: Array, params: Any) -> tuple[Any, TimeStep]:
        """Reset the wrapped environment."""
        return self.env.reset(key, params)

    def step(self, key: Array, state: Any, actions: Array, params: Any) -> tuple[Any, TimeStep]:
        """Step the wrapped environment (which auto-resets)."""
        return self.env.step(key, state, actions, params)

    def observation_spec(self, params: Any) -> Space:
        """The wrapped environment's observation spec."""
        return self.env.observation_spec(params)

    def action_spec(self, params: Any) -> Space:
        """The wrapped environment's action spec."""
        return self.env.action_spec(params)

    def global_state(self, state: Any, params: Any) -> Array:
        """The wrapped environment's global state."""
        return self.env.global_state(self.unwrap_state(state), params)

    def unwrap_state(self, state: Any) -> Any:
        """The wrapped environment's state inside this wrapper's state (itself if none added)."""
        return state

    def render(self, state: Any, params: Any) -> Any:
        """Render the wrapped environment."""
        return self.env.render(self.unwrap_state(state), params)


@struct.dataclass
class EpisodeStatsState:
    """Wrapper state: the inner state and the running episode's return and length."""

    env_state: Any
    episode_return: Array  # (n_agents,) float32
    episode_length: Array  # () int32
    last_return: Array  # (n_agents,) float32 — return of the last finished episode
    last_length: Array  # () int32

    @property
    def time(self) -> Array:
        """Steps taken in the current episode."""
        return self.env_state.time


@struct.dataclass
class EpisodeStatsInfo:
    """Info of :class:`EpisodeStatistics`: the inner info and the last finished episode's totals."""

    env: Any
    episode_return: Array  # (n_agents,) float32
    episode_length: Array  # () int32
    returned_episode: Array  # () bool — an episode finished at this step


class EpisodeStatistics(Wrapper):
    """Accumulates each agent's undiscounted return and the episode length."""

    def reset(self, key: Array, params: Any) -> tuple[EpisodeStatsState, TimeStep]:
        """Reset with zeroed statistics."""
        env_state, ts = self.env.reset(key, params)
        zeros = jnp.zeros((self.num_agents,), jnp.float32)
        state = EpisodeStatsState(env_state, zeros, jnp.int32(0), zeros, jnp.int32(0))
        info = EpisodeStatsInfo(ts.info, zeros, jnp.int32(0), jnp.asarray(False))
        return state, dataclasses.replace(ts, info=info)

    def step(
        self, key: Array, state: EpisodeStatsState, actions: Array, params: Any
    ) -> tuple[EpisodeStatsState, TimeStep]:
        """Step and update the statistics; they restart with each new episode."""
        env_state, ts = self.env.step(key, state.env_state, actions, params)
        ret = state.episode_return + ts.reward
        length = state.episode_length + 1
        done = ts.done
        last_return = jnp.where(done, ret, state.last_return)
        last_length = jnp.where(done, length, state.last_length)
        new_state = EpisodeStatsState(
            env_state,
            jnp.where(done, 0.0, ret),
            jnp.where(done, 0, length),
            last_return,
            last_length,
        )
        info = EpisodeStatsInfo(ts.info, last_return, last_length, done)
        return new_state, dataclasses.replace(ts, info=info)

    def unwrap_state(self, state: Any) -> Any:
        """The wrapped environment's state."""
        return state.env_state


class AgentIds(Wrapper):
    """Appends a one-hot agent id ``(n_agents,)`` to every observation (and ``final_obs``)."""

    def _add_ids(self, ts: TimeStep) -> TimeStep:
        ids = jnp.eye(self.num_agents, dtype=jnp.float32)
        return dataclasses.replace(
            ts,
            obs=jnp.concatenate([ts.obs, ids], axis=-1),
            final_obs=jnp.concatenate([ts.final_obs, ids], axis=-1),
        )

    def reset(self, key: Array, params: Any) -> tuple[Any, TimeStep]:
        """Reset and append ids."""
        state, ts = self.env.reset(key, params)
        return state, self._add_ids(ts)

    def step(self, key: Array, state: Any, actions: Array, params: Any) -> tuple[Any, TimeStep]:
        """Step and append ids."""
        state, ts = self.env.step(key, state, actions, params)
        return state, self._add_ids(ts)

    def observation_spec(self, params: Any) -> Space:
        """The inner observation spec widened by ``n_agents``."""
        inner = self.env.observation_spec(params)
        if not isinstance(inner, Box) or len(inner.shape) != 1:
            raise TypeError("AgentIds needs a flat Box observation spec")
        return Box(min(inner.low, 0.0), max(inner.high, 1.0), (inner.shape[0] + self.num_agents,))


@struct.dataclass
class GlobalStateInfo:
    """Info of :class:`GlobalState`: the inner info and ``global_state (n_agents, state_dim)``."""

    env: Any
    global_state: Array


class GlobalState(Wrapper):
    """Puts ``env.global_state`` of the state that ``obs`` describes into the info."""

    def reset(self, key: Array, params: Any) -> tuple[Any, TimeStep]:
        """Reset and attach the global state."""
        state, ts = self.env.reset(key, params)
        return state, dataclasses.replace(
            ts, info=GlobalStateInfo(ts.info, self.global_state(state, params))
        )

    def step(self, key: Array, state: Any, actions: Array, params: Any) -> tuple[Any, TimeStep]:
        """Step and attach the global state."""
        state, ts = self.env.step(key, state, actions, params)
        return state, dataclasses.replace(
            ts, info=GlobalStateInfo(ts.info, self.global_state(state, params))
        )

"""Environment wrappers with typed states and infos: episode statistics, agent ids, global state.

A wrapper transforms what the wrapped environment returns. It does so on both paths: the
public ``step`` (which auto-resets, through the wrapped environment's own ``step``) and
``step_env`` (no auto-reset, for drivers such as the PettingZoo adapter that manage episodes
themselves), so a wrapped environment honours the whole contract.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Box, ObservationEntities, Space
from spacemarl.core.types import TimeStep

Array = jax.Array


class Wrapper(MultiAgentEnv[Any, Any]):
    """Delegates to ``env``; subclasses override :meth:`wrap_reset` and :meth:`wrap_step`."""

    def __init__(self, env: MultiAgentEnv[Any, Any]) -> None:
        self.env = env
        self.num_agents = env.num_agents
        self.max_steps = env.max_steps
        self.name = env.name
        self.supports_render = env.supports_render

    # -- what a wrapper changes --------------------------------------------------------------
    def wrap_reset(
        self, key: Array, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[Any, TimeStep]:
        """This wrapper's state and time step after the wrapped environment reset."""
        del key, params
        return inner

    def wrap_step(
        self, state: Any, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[Any, TimeStep]:
        """This wrapper's next state and time step from its ``state`` and the inner result."""
        del state, params
        return inner

    def unwrap_state(self, state: Any) -> Any:
        """The wrapped environment's state inside this wrapper's state (itself if none added)."""
        return state

    # -- the contract, on both paths ---------------------------------------------------------
    def default_params(self) -> Any:
        """The wrapped environment's default parameters."""
        return self.env.default_params()

    def reset_env(self, key: Array, params: Any) -> tuple[Any, TimeStep]:
        """Reset the wrapped environment (``reset_env``) and transform the result."""
        return self.wrap_reset(key, self.env.reset_env(key, params), params)

    def step_env(self, key: Array, state: Any, actions: Array, params: Any) -> tuple[Any, TimeStep]:
        """Step the wrapped environment without auto-reset and transform the result."""
        inner = self.env.step_env(key, self.unwrap_state(state), actions, params)
        return self.wrap_step(state, inner, params)

    def reset(self, key: Array, params: Any) -> tuple[Any, TimeStep]:
        """Reset the wrapped environment and transform the result."""
        return self.wrap_reset(key, self.env.reset(key, params), params)

    def step(
        self,
        key: Array,
        state: Any,
        actions: Array,
        params: Any,
        *,
        check_actions: bool = False,
    ) -> tuple[Any, TimeStep]:
        """Step the wrapped environment (which auto-resets, and checks the actions as its own
        ``step`` does) and transform the result."""
        inner = self.env.step(
            key, self.unwrap_state(state), actions, params, check_actions=check_actions
        )
        return self.wrap_step(state, inner, params)

    def observation_spec(self, params: Any) -> Space:
        """The wrapped environment's observation spec."""
        return self.env.observation_spec(params)

    def action_spec(self, params: Any) -> Space:
        """The wrapped environment's action spec."""
        return self.env.action_spec(params)

    def global_state(self, state: Any, params: Any) -> Array:
        """The wrapped environment's global state."""
        return self.env.global_state(self.unwrap_state(state), params)

    def team_state(self, global_state: Array, params: Any) -> Array:
        """The wrapped environment's team state."""
        return self.env.team_state(global_state, params)

    def observation_entities(self, params: Any) -> ObservationEntities | None:
        """The wrapped environment's observation entity layout."""
        return self.env.observation_entities(params)

    def render(self, state: Any, params: Any) -> Any:
        """Render the wrapped environment."""
        return self.env.render(self.unwrap_state(state), params)


@struct.dataclass
class EpisodeStatsState:
    """Wrapper state: the inner state and the running episode's return and length."""

    env_state: Any
    episode_return: Array  # (num_agents,) float32
    episode_length: Array  # () int32
    last_return: Array  # (num_agents,) float32 — return of the last finished episode
    last_length: Array  # () int32

    @property
    def time(self) -> Array:
        """Steps taken in the current episode."""
        return self.env_state.time


@struct.dataclass
class EpisodeStatsInfo:
    """Info of :class:`EpisodeStatistics`: the inner info and the last finished episode's totals."""

    env: Any
    episode_return: Array  # (num_agents,) float32
    episode_length: Array  # () int32
    returned_episode: Array  # () bool — an episode finished at this step


class EpisodeStatistics(Wrapper):
    """Accumulates each agent's undiscounted return and the episode length."""

    def wrap_reset(
        self, key: Array, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[EpisodeStatsState, TimeStep]:
        """Zeroed statistics around the inner state."""
        env_state, ts = inner
        zeros = jnp.zeros((self.num_agents,), jnp.float32)
        state = EpisodeStatsState(env_state, zeros, jnp.int32(0), zeros, jnp.int32(0))
        info = EpisodeStatsInfo(ts.info, zeros, jnp.int32(0), jnp.asarray(False))
        return state, dataclasses.replace(ts, info=info)

    def wrap_step(
        self, state: EpisodeStatsState, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[EpisodeStatsState, TimeStep]:
        """Add the step's reward; when the episode ends, publish and restart the totals."""
        env_state, ts = inner
        ret = state.episode_return + ts.reward
        length = state.episode_length + 1
        # on the step_env path (no auto-reset) the time limit is not yet in ts.truncated
        done = ts.done | (env_state.time >= self.max_steps)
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
    """Appends a one-hot agent id ``(num_agents,)`` to every observation (and ``final_obs``)."""

    def _add_ids(self, ts: TimeStep) -> TimeStep:
        ids = jnp.eye(self.num_agents, dtype=jnp.float32)
        return dataclasses.replace(
            ts,
            obs=jnp.concatenate([ts.obs, ids], axis=-1),
            final_obs=jnp.concatenate([ts.final_obs, ids], axis=-1),
        )

    def wrap_reset(
        self, key: Array, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[Any, TimeStep]:
        """Append ids to the first observation."""
        return inner[0], self._add_ids(inner[1])

    def wrap_step(
        self, state: Any, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[Any, TimeStep]:
        """Append ids to the observations."""
        return inner[0], self._add_ids(inner[1])

    def observation_spec(self, params: Any) -> Space:
        """The inner observation spec widened by ``num_agents`` entries bounded by ``[0, 1]``."""
        inner = self.env.observation_spec(params)
        if not isinstance(inner, Box) or len(inner.shape) != 1:
            raise TypeError("AgentIds needs a flat Box observation spec")
        n = self.num_agents
        low = np.concatenate([inner.low_array, np.zeros(n)])
        high = np.concatenate([inner.high_array, np.ones(n)])
        return Box(low, high, (inner.shape[0] + n,), inner.dtype)

    def observation_entities(self, params: Any) -> ObservationEntities | None:
        """The inner layout with the ids as ``num_agents`` more own features (at the end)."""
        inner = self.env.observation_entities(params)
        if inner is None:
            return None
        return dataclasses.replace(
            inner, self_dim=inner.self_dim + self.num_agents, entity_start=inner.start
        )


@struct.dataclass
class GlobalStateInfo:
    """Info of :class:`GlobalState`: the inner info and ``global_state (num_agents, state_dim)``."""

    env: Any
    global_state: Array


class GlobalState(Wrapper):
    """Puts ``env.global_state`` of the state that ``obs`` describes into the info."""

    def _attach(self, inner: tuple[Any, TimeStep], params: Any) -> tuple[Any, TimeStep]:
        state, ts = inner
        info = GlobalStateInfo(ts.info, self.env.global_state(state, params))
        return state, dataclasses.replace(ts, info=info)

    def wrap_reset(
        self, key: Array, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[Any, TimeStep]:
        """Attach the first state's global state."""
        return self._attach(inner, params)

    def wrap_step(
        self, state: Any, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[Any, TimeStep]:
        """Attach the next state's global state."""
        return self._attach(inner, params)

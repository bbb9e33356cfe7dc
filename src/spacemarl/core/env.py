"""The environment base class: public ``reset``/``step`` with auto-reset and truncation.

Environments write ``reset_env`` and ``step_env`` only. Static (shape- or branch-determining)
settings are constructor arguments; every numeric setting is a field of the environment's
``Params`` pytree, passed on every call so that a study can ``vmap`` over it.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, Generic, Protocol, TypeVar

import jax
import jax.numpy as jnp

from spacemarl.core.spaces import Discrete, Space
from spacemarl.core.types import TimeStep

Array = jax.Array


class HasTime(Protocol):
    """Every environment state carries ``time: () int32``, the steps taken in this episode."""

    time: Array


State = TypeVar("State", bound=HasTime)
Params = TypeVar("Params")


class MultiAgentEnv(ABC, Generic[State, Params]):
    """A vectorisable multi-agent environment with stacked agent arrays.

    Subclasses set ``num_agents`` and ``max_steps`` (the episode's time limit, static because it
    fixes rollout shapes) in their constructor and implement ``default_params``, ``reset_env``,
    ``step_env``, ``observation_spec``, ``action_spec`` and ``global_state``.
    """

    num_agents: int
    max_steps: int
    name: str = "env"
    # True for environments whose ``step_env`` may itself report ``truncated`` before
    # ``max_steps`` (a state-dependent limit such as the EOS capture cap); ``check_env``
    # accepts such early truncations only then.
    early_truncation: bool = False

    # -- written by each environment -------------------------------------------------------
    @abstractmethod
    def default_params(self) -> Params:
        """The environment's default numeric parameters (a validated pytree)."""

    @abstractmethod
    def reset_env(self, key: Array, params: Params) -> tuple[State, TimeStep]:
        """Start an episode; ``state.time`` is 0."""

    @abstractmethod
    def step_env(
        self, key: Array, state: State, actions: Array, params: Params
    ) -> tuple[State, TimeStep]:
        """Advance one step without auto-reset; must increment ``state.time``."""

    @abstractmethod
    def observation_spec(self, params: Params) -> Space:
        """One agent's observation space; team arrays are ``(num_agents, *spec.shape)``."""

    @abstractmethod
    def action_spec(self, params: Params) -> Space:
        """One agent's action space; team actions are ``(num_agents, *spec.shape)``."""

    @abstractmethod
    def global_state(self, state: State, params: Params) -> Array:
        """``(num_agents, state_dim) float32`` agent-specific global state for central critics."""

    # -- public API ------------------------------------------------------------------------
    def reset(self, key: Array, params: Params) -> tuple[State, TimeStep]:
        """Start an episode. ``key``: PRNG key; returns the state and the first time step."""
        return self.reset_env(key, params)

    def step(
        self, key: Array, state: State, actions: Array, params: Params
    ) -> tuple[State, TimeStep]:
        """Advance one step and start a new episode when this one ends.

        The episode is truncated at ``max_steps``, or earlier where ``step_env`` itself reports
        ``truncated`` (environments with ``early_truncation``, e.g. a cap on captured images).

        Args:
            key: PRNG key for the transition and, if the episode ends, the reset.
            state: the current state.
            actions: ``(num_agents, *action_spec.shape)``.
            params: numeric parameters.

        Returns:
            The next state (a fresh episode's if this one ended) and the time step, whose
            ``obs``, ``alive`` and ``action_mask`` then belong to the new episode while
            ``final_obs``, ``final_action_mask``, ``reward``, ``terminated``, ``truncated`` and
            ``info`` belong to the transition that ended the old one.
        """
        key_step, key_reset = jax.random.split(key)
        next_state, ts = self.step_env(key_step, state, actions, params)
        truncated = (ts.truncated | (next_state.time >= self.max_steps)) & ~ts.terminated
        done = ts.terminated | truncated
        reset_state, reset_ts = self.reset_env(key_reset, params)
        merged_state = jax.tree_util.tree_map(
            lambda r, s: jnp.where(done, r, s), reset_state, next_state
        )
        merged_ts = dataclasses.replace(
            ts,
            obs=jnp.where(done, reset_ts.obs, ts.obs),
            final_obs=ts.obs,
            truncated=truncated,
            alive=jnp.where(done, reset_ts.alive, ts.alive),
            action_mask=jnp.where(done, reset_ts.action_mask, ts.action_mask),
            final_action_mask=ts.action_mask,
        )
        return merged_state, merged_ts

    def n_actions(self, params: Params) -> int:
        """Width of ``action_mask``: the number of choices, or 1 for continuous actions."""
        spec = self.action_spec(params)
        return spec.n if isinstance(spec, Discrete) else 1

    supports_render: bool = False

    def render(self, state: State, params: Params) -> Any:
        """An RGB frame ``(H, W, 3) uint8`` of ``state`` (outside jit), where supported."""
        raise TypeError(f"{type(self).__name__} does not render (supports_render is False)")

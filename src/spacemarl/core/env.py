"""The environment base class: public ``reset``/``step`` with auto-reset and truncation.

Environments write ``reset_env`` and ``step_env`` only. Static (shape- or branch-determining)
settings are constructor arguments; every numeric setting is a field of the environment's
``Params`` pytree, passed on every call so that a study can ``vmap`` over it.

Actions are checked when ``step`` / ``step_once`` is traced: their shape must be
``(num_agents, *action_spec.shape)`` and their dtype integer for ``Discrete`` /
``MultiDiscrete`` spaces, floating for ``Box`` — a ``TypeError``/``ValueError`` naming the
environment, free under ``jit`` (shapes and dtypes are static), so an ``(N, 3)`` action no longer
drops a column and ``(1, 2)`` no longer broadcasts to every agent. Values are not checked on the
default path (that would cost a device round trip): a NaN or infinite continuous action
propagates into that agent's state (a rover's position becomes NaN for the rest of the episode);
an out-of-range discrete index is whatever the environment makes of it. ``step(...,
check_actions=True)`` also checks the values of every agent's action against its space
(finite, inside the bounds, a valid index): directly when the actions are concrete, through a
host callback under ``jit`` (the error then surfaces when the result is read).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, Generic, Protocol, TypeVar

import jax
import jax.numpy as jnp
import numpy as np

from spacemarl.core.spaces import Box, Discrete, MultiDiscrete, ObservationEntities, Space
from spacemarl.core.types import TimeStep

Array = jax.Array


def agent_specific_state(own: Array, shared: Array) -> Array:
    """The agent-specific global state MAPPO-style critics read: row ``i`` is agent ``i``'s
    own features followed by the features every row shares.

    Args:
        own: ``(N, d)`` per-agent features.
        shared: ``(s,)`` team-level features.

    Returns:
        ``(N, d + s) float32``.
    """
    rows = jnp.broadcast_to(shared, (own.shape[0], shared.shape[0]))
    return jnp.concatenate([own, rows], axis=-1).astype(jnp.float32)


class HasTime(Protocol):
    """Every environment state carries ``time: () int32``, the steps taken in this episode."""

    time: Array


State = TypeVar("State", bound=HasTime)
Params = TypeVar("Params")


class MultiAgentEnv(ABC, Generic[State, Params]):
    """A vectorisable multi-agent environment with stacked agent arrays.

    Subclasses set ``num_agents`` and ``max_steps`` (the episode's time limit, static because it
    fixes rollout shapes) in their constructor and implement ``default_params``, ``reset_env``,
    ``step_env``, ``observation_spec``, ``action_spec`` and ``global_state``. They may override
    ``team_state`` (a compact team-level state for mixers) and ``observation_entities`` (an
    observation that lists teammates as rows).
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

    def team_state(self, global_state: Array, params: Params) -> Array:
        """``(team_dim,) float32`` team-level state for mixers (QMIX), from the global rows.

        A function of ``global_state (num_agents, state_dim)`` only, so a learner forms it for
        ``TimeStep.global_state`` and ``final_global_state`` alike. The default flattens the
        rows (``team_dim = num_agents * state_dim``); an environment may override it with a
        compact team-level description (each row repeats what the whole team shares).
        """
        del params
        return jnp.reshape(global_state, (-1,))

    def observation_entities(self, params: Params) -> ObservationEntities | None:
        """The entity layout of one agent's observation, or ``None`` for a flat vector.

        An environment whose observation lists teammates (or other entities) in rows of equal
        width declares it here, so a learner can attend over the rows (masking absent ones by
        the presence flag) instead of reading one flat vector; see
        :class:`~spacemarl.core.spaces.ObservationEntities`. ``check_env`` checks that the
        layout adds up to the observation width and that presence flags are 0 or 1. The
        default is ``None``: the observation is flat.
        """
        del params
        return None

    # -- public API ------------------------------------------------------------------------
    def complete(self, state: State, ts: TimeStep, params: Params) -> TimeStep:
        """Fill the fields the core owns (``final_alive``, ``global_state``,
        ``final_global_state``) of a time step ``reset_env``/``step_env`` returned for
        ``state``, the state it describes."""
        rows = self.global_state(state, params)
        return dataclasses.replace(
            ts, final_alive=ts.alive, global_state=rows, final_global_state=rows
        )

    def reset(self, key: Array, params: Params) -> tuple[State, TimeStep]:
        """Start an episode. ``key``: PRNG key; returns the state and the first time step."""
        state, ts = self.reset_env(key, params)
        return state, self.complete(state, ts, params)

    def check_action_shape(self, actions: Any, params: Params) -> None:
        """Refuse actions of the wrong shape or dtype (static: free under ``jit``).

        Raises:
            ValueError: ``actions`` is not ``(num_agents, *action_spec.shape)``.
            TypeError: a float for a discrete space or an integer/bool for a ``Box``.
        """
        space = self.action_spec(params)
        want = (self.num_agents, *tuple(getattr(space, "shape", ())))
        shape = tuple(np.shape(actions))
        if shape != want:
            raise ValueError(
                f"{self.name}.step: actions have shape {shape}; expected {want} "
                f"(num_agents × the action space {type(space).__name__}{tuple(want[1:])})"
            )
        dtype = jnp.result_type(actions)
        if isinstance(space, Discrete | MultiDiscrete) and not jnp.issubdtype(dtype, jnp.integer):
            raise TypeError(
                f"{self.name}.step: actions have dtype {dtype}; the {type(space).__name__} "
                "action space takes integer indices (e.g. int32)"
            )
        if isinstance(space, Box) and not jnp.issubdtype(dtype, jnp.floating):
            raise TypeError(
                f"{self.name}.step: actions have dtype {dtype}; the Box action space takes "
                "floating-point values (e.g. float32)"
            )

    def check_action_values(self, actions: Any, params: Params) -> None:
        """Raise ``ValueError`` naming the agent if any concrete action is outside its space
        (non-finite, out of bounds, an invalid index)."""
        space = self.action_spec(params)
        values = np.asarray(actions)
        for agent in range(self.num_agents):
            space.validate(values[agent], f"{self.name}.step: action of agent {agent}")

    def _checked_values(self, actions: Array, params: Params) -> Array:
        """``actions``, their values checked now (concrete) or by a host callback (traced)."""
        if not isinstance(actions, jax.core.Tracer):
            self.check_action_values(actions, params)
            return actions
        jax.debug.callback(lambda a: self.check_action_values(a, params), actions)
        return actions

    def step_once(
        self, key: Array, state: State, actions: Array, params: Params
    ) -> tuple[State, TimeStep]:
        """One step without auto-reset: ``step_env``, the time limit, the core's fields.

        For drivers that manage episodes themselves (episode rollouts, the PettingZoo
        adapter). ``truncated`` is set at ``max_steps`` (or by ``step_env`` itself with
        ``early_truncation``) and cleared where the episode terminated. ``key`` is the key
        ``step_env`` receives; :meth:`step` calls this with the first half of its own key.
        """
        self.check_action_shape(actions, params)
        next_state, ts = self.step_env(key, state, actions, params)
        truncated = (ts.truncated | (next_state.time >= self.max_steps)) & ~ts.terminated
        ts = dataclasses.replace(ts, truncated=truncated)
        return next_state, self.complete(next_state, ts, params)

    def step(
        self,
        key: Array,
        state: State,
        actions: Array,
        params: Params,
        *,
        check_actions: bool = False,
    ) -> tuple[State, TimeStep]:
        """Advance one step and start a new episode when this one ends.

        The episode is truncated at ``max_steps``, or earlier where ``step_env`` itself reports
        ``truncated`` (environments with ``early_truncation``, e.g. a cap on captured images).

        Args:
            key: PRNG key for the transition and, if the episode ends, the reset.
            state: the current state.
            actions: ``(num_agents, *action_spec.shape)``: integer indices for discrete
                spaces, floats for ``Box`` (shape and dtype checked at trace time).
            params: numeric parameters.
            check_actions: also check every action's value against the action space (see
                the module docstring); off by default, as it costs a host round trip.

        Returns:
            The next state (a fresh episode's if this one ended) and the time step, whose
            ``obs``, ``alive``, ``action_mask`` and ``global_state`` then belong to the new
            episode while ``final_obs``, ``final_alive``, ``final_action_mask``,
            ``final_global_state``, ``reward``, ``terminated``, ``truncated`` and ``info``
            belong to the transition that ended the old one.
        """
        if check_actions:
            self.check_action_shape(actions, params)
            actions = self._checked_values(actions, params)
        key_step, key_reset = jax.random.split(key)
        next_state, ts = self.step_once(key_step, state, actions, params)
        reset_state, reset_ts = self.reset(key_reset, params)
        return self.merge_reset(ts.done, reset_state, reset_ts, next_state, ts)

    def merge_reset(
        self,
        done: Array,
        reset_state: State,
        reset_ts: TimeStep,
        next_state: State,
        ts: TimeStep,
    ) -> tuple[State, TimeStep]:
        """The auto-reset of :meth:`step`: where ``done``, the fresh episode's state and first
        ``obs``/``alive``/``action_mask``/``global_state``; the ``final_*`` fields always from
        ``ts``, the time step ``step_once`` returned for ``next_state``.

        Args:
            done: ``() bool`` the episode ended on this step.
            reset_state, reset_ts: what :meth:`reset` returned for the new episode.
            next_state, ts: what :meth:`step_once` returned.

        Returns:
            The merged state and time step (see :meth:`step`). The reset strategies of
            :mod:`spacemarl.core.reset` call this with reset states from elsewhere.
        """
        merged_state = jax.tree_util.tree_map(
            lambda r, s: jnp.where(done, r, s), reset_state, next_state
        )
        merged_ts = dataclasses.replace(
            ts,
            obs=jnp.where(done, reset_ts.obs, ts.obs),
            final_obs=ts.obs,
            alive=jnp.where(done, reset_ts.alive, ts.alive),
            final_alive=ts.alive,
            action_mask=jnp.where(done, reset_ts.action_mask, ts.action_mask),
            final_action_mask=ts.action_mask,
            global_state=jnp.where(done, reset_ts.global_state, ts.global_state),
            final_global_state=ts.global_state,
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

"""A PettingZoo ``ParallelEnv`` over any spacemarl :class:`~spacemarl.core.env.MultiAgentEnv`.

The adapter drives ``env.step_once`` directly (no auto-reset), holds the JAX state and PRNG key,
removes failed agents from ``agents``, puts each agent's action mask in its ``info`` and checks
every incoming action before stepping.

Key schedule (so that a JAX rollout can reproduce an adapter's): ``reset(seed=s)`` sets
``key = PRNGKey(s)``, then ``key, k = split(key)`` and ``reset(k, params)``; every ``step``
does ``key, k = split(key)`` and ``step_once(k, state, actions, params)``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from pettingzoo import ParallelEnv

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.registry import make
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep
from spacemarl.interop.gymnasium_spaces import MaskedDiscrete, to_gymnasium

Array = jax.Array

_MAX_SEED = 2**63  # jax.random.PRNGKey takes a 64-bit signed integer


# -- jitted kernels -------------------------------------------------------------------------
# ``env`` is a static argument: adapters over the same environment object share one compiled
# function (environments hash by identity), and JAX never retraces per call. JAX's jit cache
# keeps a reference to each environment it compiled for.


def _reset_impl(
    env: MultiAgentEnv[Any, Any], key: Array, params: Any
) -> tuple[Array, Any, TimeStep]:
    key, k_reset = jax.random.split(key)
    state, ts = env.reset(k_reset, params)
    return key, state, _host_fields(ts)


def _step_impl(
    env: MultiAgentEnv[Any, Any], key: Array, state: Any, actions: Array, params: Any
) -> tuple[Array, Any, TimeStep, Array]:
    key, k_step = jax.random.split(key)
    next_state, ts = env.step_once(k_step, state, actions, params)
    return key, next_state, _host_fields(ts), ts.truncated


def _host_fields(ts: TimeStep) -> TimeStep:
    """The fields the adapter reads: the core's learner-side fields stay on the device."""
    return dataclasses.replace(ts, final_alive=None, global_state=None, final_global_state=None)


def _global_state_impl(env: MultiAgentEnv[Any, Any], state: Any, params: Any) -> Array:
    return jnp.reshape(env.global_state(state, params), (-1,))


_JIT_RESET = jax.jit(_reset_impl, static_argnums=0)
_JIT_STEP = jax.jit(_step_impl, static_argnums=0)
_JIT_GLOBAL_STATE = jax.jit(_global_state_impl, static_argnums=0)


def _compiled(env: MultiAgentEnv[Any, Any]) -> tuple[Callable[..., Any], ...]:
    """Jitted ``(reset, step, global_state)`` bound to ``env``."""
    try:
        hash(env)
    except TypeError:  # an unhashable environment gets its own jitted closures
        return (
            jax.jit(functools.partial(_reset_impl, env)),
            jax.jit(functools.partial(_step_impl, env)),
            jax.jit(functools.partial(_global_state_impl, env)),
        )
    return (
        functools.partial(_JIT_RESET, env),
        functools.partial(_JIT_STEP, env),
        functools.partial(_JIT_GLOBAL_STATE, env),
    )


# -- host-side conversion ---------------------------------------------------------------------


def to_python(value: Any) -> Any:
    """Convert a metrics pytree to plain Python / NumPy.

    Dataclasses (including ``flax.struct`` ones) and mappings become ``dict``; named tuples become
    ``dict``; lists and tuples keep their type; 0-d arrays become Python scalars; other arrays
    become (copied) NumPy arrays; ``None`` and Python scalars pass through.
    """
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_python(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {k: to_python(v) for k, v in value.items()}
    if isinstance(value, tuple) and hasattr(value, "_asdict"):
        return {k: to_python(v) for k, v in value._asdict().items()}
    if isinstance(value, list | tuple):
        return type(value)(to_python(v) for v in value)
    arr = np.asarray(value)
    if arr.ndim == 0:
        return arr.item()
    return np.array(arr, copy=True)


class SpacemarlParallelEnv(ParallelEnv[str, np.ndarray, Any]):
    """PettingZoo ``ParallelEnv`` adapter of a spacemarl environment.

    Agents are named ``f"{env.name}_{i}"``. Observations are ``float32`` NumPy arrays of the
    observation spec's shape; rewards are Python floats; ``infos[agent]`` holds ``action_mask``
    (NumPy bool, the agent's row of the time step's mask) and the environment's metrics as plain
    Python/NumPy (see :func:`to_python`; a non-mapping metrics value goes under ``"metrics"``).

    Agents whose ``alive`` flag is False are not in ``agents``: those dead at reset never appear,
    and one that fails during a step gets a last entry with ``terminated`` True from that step
    and is gone afterwards. ``terminated`` is the time step's team flag (or the agent's death);
    ``truncated`` is set when ``state.time`` reaches ``env.max_steps``. When the episode ends
    ``agents`` becomes empty; stepping with no live agents returns empty dictionaries.

    Every incoming action is validated before the environment steps (missing, unknown or removed
    agents, shape, dtype, NaN/inf, bounds, action mask); all problems are reported together in one
    ``ValueError`` whose message names each agent.

    Args:
        env: any spacemarl ``MultiAgentEnv`` (wrappers included).
        params: its parameters (``env.default_params()`` or the second value of ``make``).
        render_mode: ``None`` or ``"rgb_array"`` (needs ``env.supports_render``).
    """

    metadata: dict[str, Any] = {  # noqa: RUF012  (PettingZoo's instance attribute)
        "render_modes": ["rgb_array"],
        "name": "spacemarl",
        "is_parallelizable": True,
    }

    def __init__(
        self, env: MultiAgentEnv[Any, Any], params: Any, render_mode: str | None = None
    ) -> None:
        if not isinstance(env, MultiAgentEnv):
            raise TypeError(f"SpacemarlParallelEnv needs a spacemarl MultiAgentEnv, got {env!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode {render_mode!r} is not supported; expected None or one of "
                f"{self.metadata['render_modes']}"
            )
        if render_mode == "rgb_array" and not env.supports_render:
            raise ValueError(f"{type(env).__name__} does not render (supports_render is False)")
        self.env = env
        self.params = params
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "name": env.name}
        self.possible_agents: list[str] = [f"{env.name}_{i}" for i in range(env.num_agents)]
        self.agents: list[str] = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}

        self._action_spec = env.action_spec(params)
        self._obs_spec = env.observation_spec(params)
        self._action_dtype = np.dtype(self._action_spec.dtype)
        self.observation_spaces: dict[str, gymnasium.spaces.Space[Any]] = {
            agent: to_gymnasium(self._obs_spec) for agent in self.possible_agents
        }
        self.action_spaces: dict[str, gymnasium.spaces.Space[Any]] = {
            agent: self._make_action_space(i) for i, agent in enumerate(self.possible_agents)
        }
        self._reset_fn, self._step_fn, self._global_state_fn = _compiled(env)

        self._key: Array | None = None
        self._state: Any = None
        self._mask: np.ndarray | None = None
        self._state_space: gymnasium.spaces.Box | None = None

    # -- spaces ------------------------------------------------------------------------------
    def _make_action_space(self, i: int) -> gymnasium.spaces.Space[Any]:
        """Agent ``i``'s space; a discrete one samples only what the current mask allows."""
        if isinstance(self._action_spec, Discrete):
            return MaskedDiscrete(
                int(self._action_spec.n),
                lambda: None if self._mask is None else self._mask[i],
            )
        return to_gymnasium(self._action_spec)

    def observation_space(self, agent: str) -> gymnasium.spaces.Space[Any]:
        """The (cached, per-agent) Gymnasium observation space of ``agent``."""
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> gymnasium.spaces.Space[Any]:
        """The (cached, per-agent) Gymnasium action space of ``agent``."""
        return self.action_spaces[self._check_agent(agent)]

    @property
    def state_space(self) -> gymnasium.spaces.Box:
        """``Box(-inf, inf, (num_agents · state_dim,), float32)``: the space of :meth:`state`.

        Raises ``AttributeError`` where the environment has no ``global_state``.
        """
        if self._state_space is None:

            def flat_state(key: Array, params: Any) -> Array:
                state, _ = self.env.reset_env(key, params)
                return _global_state_impl(self.env, state, params)

            try:
                shape = jax.eval_shape(flat_state, jax.random.PRNGKey(0), self.params).shape
            except NotImplementedError as err:
                raise AttributeError(f"{type(self.env).__name__} has no global_state") from err
            self._state_space = gymnasium.spaces.Box(-np.inf, np.inf, shape, np.float32)
        return self._state_space

    def _check_agent(self, agent: str) -> str:
        if agent not in self._index:
            raise KeyError(f"unknown agent {agent!r}; possible agents {self.possible_agents}")
        return agent

    # -- episode -----------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode.

        Args:
            seed: an integer in ``[0, 2**63)``; the same seed gives the same trajectory for the
                same actions. ``None`` draws a fresh seed from NumPy's default entropy.
            options: accepted for API compatibility and ignored.

        Returns:
            ``(observations, infos)`` for the agents alive at the start.
        """
        del options
        if seed is None:
            seed = int(np.random.default_rng().integers(0, _MAX_SEED - 1))
        elif isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise TypeError(f"reset: seed must be an integer or None, got {seed!r}")
        elif not 0 <= int(seed) < _MAX_SEED:
            raise ValueError(f"reset: seed {seed} is outside [0, 2**63)")
        key, state, ts = self._reset_fn(jax.random.PRNGKey(int(seed)), self.params)
        host = jax.device_get(ts)
        self._key, self._state = key, state
        self._mask = np.asarray(host.action_mask, dtype=bool)
        alive = np.asarray(host.alive, dtype=bool)
        self.agents = [a for a in self.possible_agents if alive[self._index[a]]]
        obs = np.asarray(host.obs, dtype=np.float32)
        observations = {a: np.array(obs[self._index[a]]) for a in self.agents}
        infos = {a: self._info(host, self._index[a]) for a in self.agents}
        return observations, infos

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Validate ``actions`` (one per live agent) and advance the environment one step.

        Returns:
            ``(observations, rewards, terminations, truncations, infos)`` keyed by the agents
            that were live before the step (the ones that fail in it included, terminated).

        Raises:
            RuntimeError: ``reset`` has not been called.
            TypeError: ``actions`` is not a mapping.
            ValueError: an action is missing, for an unknown or removed agent, or not valid in
                the agent's action space or mask; the message names every offending agent.
        """
        if self._state is None or self._key is None:
            raise RuntimeError("step() called before reset()")
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        team = self._team_actions(actions)
        if not self.agents:
            return {}, {}, {}, {}, {}
        key, state, ts, truncated_arr = self._step_fn(self._key, self._state, team, self.params)
        host, truncated_np = jax.device_get((ts, truncated_arr))
        self._key, self._state = key, state
        self._mask = np.asarray(host.action_mask, dtype=bool)
        terminated = bool(host.terminated)
        truncated = bool(truncated_np)
        alive = np.asarray(host.alive, dtype=bool)
        obs = np.asarray(host.final_obs, dtype=np.float32)
        reward = np.asarray(host.reward)

        observations: dict[str, np.ndarray] = {}
        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        truncations: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        for agent in self.agents:
            i = self._index[agent]
            died = not alive[i]
            observations[agent] = np.array(obs[i])
            rewards[agent] = float(reward[i])
            terminations[agent] = terminated or died
            truncations[agent] = truncated and not died
            infos[agent] = self._info(host, i)
        if terminated or truncated:
            self.agents = []
        else:
            self.agents = [a for a in self.agents if alive[self._index[a]]]
        return observations, rewards, terminations, truncations, infos

    def _info(self, host: TimeStep, i: int) -> dict[str, Any]:
        """Agent ``i``'s info: its action mask and the time step's metrics."""
        assert self._mask is not None
        info: dict[str, Any] = {"action_mask": np.array(self._mask[i], dtype=bool)}
        metrics = to_python(host.info)
        if isinstance(metrics, dict):
            info.update({k: v for k, v in metrics.items() if k != "action_mask"})
        elif metrics is not None:
            info["metrics"] = metrics
        return info

    def _team_actions(self, actions: Mapping[str, Any]) -> np.ndarray:
        """Check every action and stack them to ``(num_agents, *shape)``; fillers for the rest."""
        assert self._mask is not None
        spec = self._action_spec
        team = np.zeros((self.env.num_agents, *spec.shape), dtype=self._action_dtype)
        if isinstance(spec, Box):
            team[...] = np.clip(0.0, spec.low, spec.high)
        elif isinstance(spec, Discrete):
            team[...] = np.argmax(self._mask, axis=-1)  # an allowed choice for idle agents
        live = set(self.agents)
        problems = [
            f"{agent}: missing action (every live agent must act; live agents {self.agents})"
            for agent in self.agents
            if agent not in actions
        ]
        for agent, action in actions.items():
            if agent not in self._index:
                problems.append(
                    f"{agent!r}: unknown agent (possible agents {self.possible_agents})"
                )
                continue
            if agent not in live:
                problems.append(
                    f"{agent}: not a live agent (it failed or the episode ended); "
                    f"give actions only for {self.agents}"
                )
                continue
            i = self._index[agent]
            try:
                arr = np.asarray(action)
            except Exception as err:
                problems.append(f"{agent}: action {action!r} is not array-like ({err})")
                continue
            try:
                spec.validate(arr, name=agent)
            except ValueError as err:
                problems.append(str(err))
                continue
            mask = self._mask[i]
            if isinstance(spec, Discrete):
                if not mask[int(arr)]:
                    allowed = np.flatnonzero(mask).tolist()
                    problems.append(
                        f"{agent}: action {int(arr)} is masked out (allowed actions {allowed})"
                    )
                    continue
            elif not mask.any():
                problems.append(f"{agent}: masked out (its action mask allows no action)")
                continue
            cast = arr.astype(self._action_dtype)
            if np.issubdtype(cast.dtype, np.floating) and not np.all(np.isfinite(cast)):
                problems.append(f"{agent}: {arr.tolist()} overflows {self._action_dtype}")
                continue
            team[i] = cast
        if problems:
            raise ValueError("invalid actions: " + "; ".join(problems))
        return team

    # -- extras ------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """The current RGB frame ``(H, W, 3) uint8`` when ``render_mode == "rgb_array"``.

        With ``render_mode=None`` it warns and returns ``None``.
        """
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; create the adapter with "
                "render_mode='rgb_array' to get frames"
            )
            return None
        if self._state is None:
            raise RuntimeError("render() called before reset()")
        return np.asarray(self.env.render(self._state, self.params), dtype=np.uint8)

    def state(self) -> np.ndarray:
        """The environment's ``global_state`` of the current state, flattened (``float32``).

        Raises:
            RuntimeError: ``reset`` has not been called.
            NotImplementedError: the environment has no ``global_state``.
        """
        if self._state is None:
            raise RuntimeError("state() called before reset()")
        return np.array(self._global_state_fn(self._state, self.params), dtype=np.float32)

    def close(self) -> None:
        """Release the held episode; ``reset`` starts a new one."""
        self._state = None
        self._key = None
        self._mask = None
        self.agents = []

    @property
    def jax_state(self) -> Any:
        """The environment state of the running episode (``None`` before ``reset``)."""
        return self._state


def make_parallel_env(
    env_id: str, preset: str | None = None, render_mode: str | None = None, **overrides: Any
) -> SpacemarlParallelEnv:
    """Build a registered environment (see :func:`spacemarl.core.registry.make`) as a
    PettingZoo ``ParallelEnv``.

    Args:
        env_id: a registered id such as ``"rover-v0"``.
        preset: a named scenario (the environment's default when ``None``).
        render_mode: ``None`` or ``"rgb_array"``.
        **overrides: constructor settings or parameter fields that replace the preset's.
    """
    import spacemarl.envs  # noqa: F401  (registers the built-in environments)

    env, params = make(env_id, preset, **overrides)
    return SpacemarlParallelEnv(env, params, render_mode=render_mode)

"""A PettingZoo ``ParallelEnv`` over any spacemarl :class:`~spacemarl.core.env.MultiAgentEnv`.

The adapter drives ``env.step_once`` directly (no auto-reset), holds the JAX state and PRNG key,
removes failed agents from ``agents``, puts each agent's action mask in its ``info`` (discrete
action spaces only, as ``np.int8``, PettingZoo's convention) and checks every incoming action
before stepping.

Key schedule (so that a JAX rollout can reproduce an adapter's): ``reset(seed=s)`` sets
``key = PRNGKey(s)``, then ``key, k = split(key)`` and ``reset(k, params)``; every ``step``
does ``key, k = split(key)`` and ``step_once(k, state, actions, params)``.

Speed: each ``reset``/``step`` is one compiled call whose host-side outputs (observations,
rewards, flags, masks, metrics) are packed into one byte buffer on the device, so a step costs
one device-to-host transfer; the metrics are converted to Python once per step. Adapters over
the same environment object share one compiled program, ``make_parallel_env`` hands out one
environment object per setting, and an adapter built by ``make_parallel_env`` pickles as its
settings (env id, preset, overrides), so the copies that SuperSuit and Ray make with cloudpickle
reuse the compiled step in the same process and the persistent compilation cache
(:mod:`spacemarl.interop.compile_cache`) in another.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from collections.abc import Callable, Mapping
from typing import Any, Literal

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from pettingzoo import ParallelEnv

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.registry import make
from spacemarl.core.spaces import Box, Discrete
from spacemarl.interop.compile_cache import enable_compile_cache
from spacemarl.interop.gymnasium_spaces import MaskedDiscrete, to_gymnasium

Array = jax.Array
InvalidAction = Literal["raise", "noop", "resample"]
INVALID_ACTION_MODES: tuple[str, ...] = ("raise", "noop", "resample")
RENDER_MODES: tuple[str, ...] = ("human", "rgb_array")

_MAX_SEED = 2**63  # jax.random.PRNGKey takes a 64-bit signed integer

enable_compile_cache()  # before anything here compiles


# -- packing: one device-to-host transfer per call --------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Leaf:
    """Where one array lives in the packed byte buffer."""

    offset: int
    nbytes: int
    dtype: np.dtype[Any]
    shape: tuple[int, ...]


def _to_bytes(x: Array) -> Array:
    """``x`` flattened to its raw bytes ``(x.size · itemsize,) uint8`` (bool as one byte)."""
    x = jnp.ravel(x)
    if x.dtype == jnp.bool_:
        return x.astype(jnp.uint8)
    if x.dtype.itemsize == 1:
        return jax.lax.bitcast_convert_type(x, jnp.uint8)
    return jnp.ravel(jax.lax.bitcast_convert_type(x, jnp.uint8))


def _pack(tree: Any) -> Array:
    """Every leaf of ``tree`` as bytes, concatenated: ``(total_bytes,) uint8``."""
    leaves = [jnp.asarray(leaf) for leaf in jax.tree_util.tree_leaves(tree)]
    if not leaves:
        return jnp.zeros((0,), jnp.uint8)
    return jnp.concatenate([_to_bytes(leaf) for leaf in leaves])


def _layout(tree_shapes: Any) -> tuple[Any, tuple[_Leaf, ...]]:
    """The tree structure and each leaf's place in :func:`_pack`'s buffer (from shapes only)."""
    leaves, treedef = jax.tree_util.tree_flatten(tree_shapes)
    out: list[_Leaf] = []
    offset = 0
    for leaf in leaves:
        dtype = np.dtype(leaf.dtype)
        nbytes = math.prod(leaf.shape) * dtype.itemsize
        out.append(_Leaf(offset, nbytes, dtype, tuple(leaf.shape)))
        offset += nbytes
    return treedef, tuple(out)


def _unpack(buffer: np.ndarray, treedef: Any, layout: tuple[_Leaf, ...]) -> Any:
    """Rebuild the tree from the host copy of the packed buffer (views into it, no copies)."""
    leaves = [
        np.frombuffer(
            buffer, dtype=leaf.dtype, count=math.prod(leaf.shape), offset=leaf.offset
        ).reshape(leaf.shape)
        for leaf in layout
    ]
    return jax.tree_util.tree_unflatten(treedef, leaves)


@dataclasses.dataclass(frozen=True)
class _Host:
    """The time-step fields the adapter reads (the core's learner-side fields stay on device)."""

    obs: Any
    reward: Any
    terminated: Any
    truncated: Any
    alive: Any
    action_mask: Any
    info: Any


jax.tree_util.register_dataclass(
    _Host,
    data_fields=["obs", "reward", "terminated", "truncated", "alive", "action_mask", "info"],
    meta_fields=[],
)


def _host_view(ts: Any) -> _Host:
    # ``step_once`` never auto-resets, so ``final_obs`` is the observation of the state reached
    return _Host(
        ts.final_obs.astype(jnp.float32),
        ts.reward,
        ts.terminated,
        ts.truncated,
        ts.alive,
        ts.action_mask,
        ts.info,
    )


# -- jitted kernels -------------------------------------------------------------------------
# ``env`` is a static argument: adapters over the same environment object share one compiled
# function (environments hash by identity), and JAX never retraces per call.


def _reset_impl(env: MultiAgentEnv[Any, Any], key: Array, params: Any) -> tuple[Array, Any, Any]:
    key, k_reset = jax.random.split(key)
    state, ts = env.reset(k_reset, params)
    return key, state, _pack(_host_view(ts))


def _step_impl(
    env: MultiAgentEnv[Any, Any], key: Array, state: Any, actions: Array, params: Any
) -> tuple[Array, Any, Any]:
    key, k_step = jax.random.split(key)
    next_state, ts = env.step_once(k_step, state, actions, params)
    return key, next_state, _pack(_host_view(ts))


def _global_state_impl(env: MultiAgentEnv[Any, Any], state: Any, params: Any) -> Array:
    return jnp.reshape(env.global_state(state, params), (-1,)).astype(jnp.float32)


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


def agent_prefix(name: str) -> str:
    """The environment's name in lower-case ASCII letters only (``"matrix_game"`` →
    ``"matrixgame"``), so agent names match PettingZoo's recommended ``[a-z]+_[0-9]+``;
    ``"agent"`` if nothing is left."""
    return re.sub(r"[^a-z]", "", name.lower()) or "agent"


@dataclasses.dataclass(frozen=True)
class AdapterSettings:
    """How :func:`make_parallel_env` built an adapter: what it pickles as.

    Attributes:
        env_id, preset: the registered id and preset (``None``: the default).
        overrides: the constructor settings / parameter fields given.
        render_mode, invalid_action, noop_action: the adapter's options.
    """

    env_id: str
    preset: str | None
    overrides: tuple[tuple[str, Any], ...]
    render_mode: str | None
    invalid_action: str
    noop_action: int | None


class SpacemarlParallelEnv(ParallelEnv[str, np.ndarray, Any]):
    """PettingZoo ``ParallelEnv`` adapter of a spacemarl environment.

    Agents are named ``f"{agent_prefix(env.name)}_{i}"`` (``rover_0``, ``matrixgame_1``: the
    environment's name in lower-case letters only, PettingZoo's recommended form). Observations
    are ``float32`` NumPy arrays of the observation spec's shape; rewards are Python floats;
    ``infos[agent]`` holds the environment's metrics as plain Python/NumPy (see
    :func:`to_python`; a non-mapping metrics value goes under ``"metrics"``) and, for a
    ``Discrete`` action space, ``action_mask``: the agent's row of the time step's mask,
    ``(n,) np.int8`` (PettingZoo's idiom ``env.action_space(a).sample(info[a]["action_mask"])``
    then works). Continuous and
    multi-discrete spaces carry no mask in ``info``.

    Agents whose ``alive`` flag is False are not in ``agents``: those dead at reset never appear,
    and one that fails during a step gets a last entry with ``terminated`` True from that step
    and is gone afterwards. ``terminated`` is the time step's team flag (or the agent's death);
    ``truncated`` is set when ``state.time`` reaches ``env.max_steps``. When the episode ends
    ``agents`` becomes empty; stepping with no live agents returns empty dictionaries.

    Every incoming action is validated before the environment steps (missing, unknown or removed
    agents, shape, dtype, NaN/inf, bounds, action mask); all problems are reported together in one
    ``ValueError`` whose message names each agent. A masked-out (but otherwise valid) discrete
    action is handled by ``invalid_action``:

    * ``"raise"`` (default): the ``ValueError`` above;
    * ``"noop"``: replaced by ``noop_action`` (which must then be given, and allowed);
    * ``"resample"``: replaced by a uniformly random allowed action, drawn from a NumPy
      generator seeded by ``reset(seed)`` (so a seeded episode is reproducible).

    With ``"noop"`` or ``"resample"``, each agent's info has ``action_replaced`` (bool).

    Args:
        env: any spacemarl ``MultiAgentEnv`` (wrappers included).
        params: its parameters (``env.default_params()`` or the second value of ``make``).
        render_mode: ``None``, ``"rgb_array"`` (needs ``env.supports_render``) or ``"human"``:
            accepted, like PettingZoo's own environments, but spacemarl opens no windows, so it
            warns once and ``render()`` returns ``None`` (write GIFs with ``spacemarl render``).
        invalid_action: ``"raise"``, ``"noop"`` or ``"resample"`` (above).
        noop_action: the discrete action that replaces a masked one under ``"noop"``.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012  (PettingZoo's instance attribute)
        "render_modes": list(RENDER_MODES),
        "name": "spacemarl",
        "is_parallelizable": True,
    }

    def __init__(
        self,
        env: MultiAgentEnv[Any, Any],
        params: Any,
        render_mode: str | None = None,
        invalid_action: str = "raise",
        noop_action: int | None = None,
    ) -> None:
        if not isinstance(env, MultiAgentEnv):
            raise TypeError(f"SpacemarlParallelEnv needs a spacemarl MultiAgentEnv, got {env!r}")
        modes = ["human", "rgb_array"] if env.supports_render else ["human"]
        if render_mode not in (None, *RENDER_MODES):
            raise ValueError(
                f"render_mode {render_mode!r} is not supported; expected None or one of {modes}"
            )
        if render_mode == "rgb_array" and not env.supports_render:
            raise ValueError(f"{type(env).__name__} does not render (supports_render is False)")
        if invalid_action not in INVALID_ACTION_MODES:
            raise ValueError(
                f"invalid_action {invalid_action!r} is not one of {list(INVALID_ACTION_MODES)}"
            )
        self._action_spec = env.action_spec(params)
        self._discrete = isinstance(self._action_spec, Discrete)
        if invalid_action != "raise" and not self._discrete:
            raise ValueError(
                f"invalid_action={invalid_action!r} replaces masked discrete actions; "
                f"{type(env).__name__}'s action space is {self._action_spec}"
            )
        if invalid_action == "noop":
            assert isinstance(self._action_spec, Discrete)
            n = int(self._action_spec.n)
            if isinstance(noop_action, bool) or not isinstance(noop_action, int | np.integer):
                raise ValueError(
                    f"invalid_action='noop' needs noop_action, the index in [0, {n}) of the "
                    f"action that does nothing (got {noop_action!r})"
                )
            if not 0 <= int(noop_action) < n:
                raise ValueError(f"noop_action {noop_action} is outside Discrete({n})")
        if render_mode == "human":
            gymnasium.logger.warn(
                "render_mode='human': spacemarl opens no windows, so render() returns None; "
                "use render_mode='rgb_array' for frames or `spacemarl render` for a GIF"
            )
        self.env = env
        self.params = params
        self.render_mode = render_mode
        self.invalid_action = invalid_action
        self.noop_action = None if noop_action is None else int(noop_action)
        self.metadata = {**type(self).metadata, "name": env.name, "render_modes": modes}
        self.possible_agents: list[str] = [
            f"{agent_prefix(env.name)}_{i}" for i in range(env.num_agents)
        ]
        self.agents: list[str] = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self._settings: AdapterSettings | None = None

        self._obs_spec = env.observation_spec(params)
        self._action_dtype = np.dtype(self._action_spec.dtype)
        self.observation_spaces: dict[str, gymnasium.spaces.Space[Any]] = {
            agent: to_gymnasium(self._obs_spec) for agent in self.possible_agents
        }
        self.action_spaces: dict[str, gymnasium.spaces.Space[Any]] = {
            agent: self._make_action_space(i) for i, agent in enumerate(self.possible_agents)
        }
        self._reset_fn, self._step_fn, self._global_state_fn = _compiled(env)
        self._layouts: dict[str, tuple[Any, tuple[_Leaf, ...]]] = {}

        self._key: Array | None = None
        self._state: Any = None
        self._mask: np.ndarray | None = None
        self._rng = np.random.default_rng(0)
        self._state_space: gymnasium.spaces.Box | None = None

    # -- pickling: as settings where the registry built it -------------------------------------
    def __reduce__(self) -> Any:
        """Pickle as the :class:`AdapterSettings` (copies share compiled programs); an adapter
        built around an environment object pickles that object as usual."""
        if self._settings is None:
            return super().__reduce__()
        return (_from_settings, (self._settings,))

    @property
    def settings(self) -> AdapterSettings | None:
        """How :func:`make_parallel_env` built this adapter (``None`` if built directly)."""
        return self._settings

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

    def action_masks(self) -> np.ndarray:
        """The current action mask of every possible agent, ``(num_agents, n) np.int8``.

        Rows of agents that are not live are all zeros. This is the method sb3-contrib's
        ``MaskablePPO`` calls (through :func:`spacemarl.interop.sb3.maskable_vec_env` for a
        SuperSuit vector env).

        Raises:
            RuntimeError: ``reset`` has not been called.
            TypeError: the action space is not ``Discrete``.
        """
        if not self._discrete:
            raise TypeError(f"action_masks: the action space {self._action_spec} is not Discrete")
        if self._mask is None:
            raise RuntimeError("action_masks() called before reset()")
        live = np.zeros((self.env.num_agents, 1), np.int8)
        live[[self._index[a] for a in self.agents]] = 1
        return self._mask.astype(np.int8) * live

    # -- episode -----------------------------------------------------------------------------
    def _host(self, which: str, packed: Array, shapes: Callable[[], Any]) -> _Host:
        """One transfer of the packed outputs of ``which`` ("reset"/"step"), unpacked into
        NumPy views; ``shapes()`` gives the unpacked tree's shapes the first time."""
        if which not in self._layouts:
            self._layouts[which] = _layout(shapes())
        treedef, leaves = self._layouts[which]
        host = _unpack(np.asarray(jax.device_get(packed)), treedef, leaves)
        assert isinstance(host, _Host)
        return host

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
        start = jax.random.PRNGKey(int(seed))
        key, state, packed = self._reset_fn(start, self.params)
        host = self._host(
            "reset",
            packed,
            lambda: jax.eval_shape(
                lambda k, p: _host_view(self.env.reset(k, p)[1]), start, self.params
            ),
        )
        self._key, self._state = key, state
        self._rng = np.random.default_rng(int(seed))
        self._mask = np.array(host.action_mask, dtype=bool)
        alive = host.alive.astype(bool)
        self.agents = [a for a in self.possible_agents if alive[self._index[a]]]
        observations = {a: np.array(host.obs[self._index[a]]) for a in self.agents}
        metrics = self._metrics(host)
        infos = {a: self._info(metrics, self._index[a]) for a in self.agents}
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
                the agent's action space or mask (masked actions: unless ``invalid_action``
                replaces them); the message names every offending agent.
        """
        if self._state is None or self._key is None:
            raise RuntimeError("step() called before reset()")
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        team, replaced = self._team_actions(actions)
        if not self.agents:
            return {}, {}, {}, {}, {}
        key, state, packed = self._step_fn(self._key, self._state, team, self.params)
        host = self._host(
            "step",
            packed,
            lambda: jax.eval_shape(
                lambda k, s, a, p: _host_view(self.env.step_once(k, s, a, p)[1]),
                self._key,
                self._state,
                team,
                self.params,
            ),
        )
        self._key, self._state = key, state
        self._mask = np.array(host.action_mask, dtype=bool)
        terminated = bool(host.terminated)
        truncated = bool(host.truncated)
        alive = host.alive.astype(bool)
        reward = host.reward.tolist()
        metrics = self._metrics(host)

        observations: dict[str, np.ndarray] = {}
        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        truncations: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        for agent in self.agents:
            i = self._index[agent]
            died = not alive[i]
            observations[agent] = np.array(host.obs[i])
            rewards[agent] = float(reward[i])
            terminations[agent] = terminated or died
            truncations[agent] = truncated and not died
            infos[agent] = self._info(metrics, i)
            if self.invalid_action != "raise":
                infos[agent]["action_replaced"] = agent in replaced
        if terminated or truncated:
            self.agents = []
        else:
            self.agents = [a for a in self.agents if alive[self._index[a]]]
        return observations, rewards, terminations, truncations, infos

    def _metrics(self, host: _Host) -> dict[str, Any]:
        """The time step's metrics as Python values, once per step (shared by every agent)."""
        metrics = to_python(host.info)
        if isinstance(metrics, dict):
            return {k: v for k, v in metrics.items() if k != "action_mask"}
        return {} if metrics is None else {"metrics": metrics}

    def _info(self, metrics: dict[str, Any], i: int) -> dict[str, Any]:
        """Agent ``i``'s info: the metrics and, for discrete actions, its ``int8`` mask."""
        info = dict(metrics)  # one dict per agent: wrappers (SuperSuit) add keys to it
        if self._discrete:
            assert self._mask is not None
            info["action_mask"] = self._mask[i].astype(np.int8)
        return info

    def _team_actions(self, actions: Mapping[str, Any]) -> tuple[np.ndarray, set[str]]:
        """Check every action and stack them to ``(num_agents, *shape)``; fillers for the rest.

        Returns the team array and the agents whose masked action was replaced.
        """
        assert self._mask is not None
        spec = self._action_spec
        team = np.zeros((self.env.num_agents, *spec.shape), dtype=self._action_dtype)
        if isinstance(spec, Box):
            team[...] = np.clip(0.0, spec.low, spec.high)
        elif isinstance(spec, Discrete):
            team[...] = np.argmax(self._mask, axis=-1)  # an allowed choice for idle agents
        fast = self._fast_actions(actions, team)
        if fast is not None:
            return fast
        live = set(self.agents)
        replaced: set[str] = set()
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
                    substitute = self._substitute(i)
                    if substitute is None:
                        allowed = np.flatnonzero(mask).tolist()
                        why = (
                            ""
                            if self.invalid_action == "raise"
                            else (f"; noop_action {self.noop_action} is masked out too")
                        )
                        problems.append(
                            f"{agent}: action {int(arr)} is masked out (allowed actions "
                            f"{allowed}){why}"
                        )
                        continue
                    replaced.add(agent)
                    arr = np.asarray(substitute)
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
        return team, replaced

    def _substitute(self, i: int) -> int | None:
        """The replacement of agent ``i``'s masked action, or ``None`` (then it is an error)."""
        assert self._mask is not None
        mask = self._mask[i]
        if self.invalid_action == "noop":
            assert self.noop_action is not None
            return self.noop_action if mask[self.noop_action] else None
        if self.invalid_action == "resample" and mask.any():
            return int(self._rng.choice(np.flatnonzero(mask)))
        return None

    def _fast_actions(
        self, actions: Mapping[str, Any], team: np.ndarray
    ) -> tuple[np.ndarray, set[str]] | None:
        """All checks at once for the common case (exactly the live agents, all valid);
        ``None`` sends the step to the agent-by-agent path, which names each problem."""
        if len(actions) != len(self.agents) or self.invalid_action != "raise":
            return None
        try:
            idx = [self._index[a] for a in self.agents]
            given = [np.asarray(actions[a]) for a in self.agents]
        except (KeyError, ValueError, TypeError):
            return None
        spec = self._action_spec
        allowed_kinds = "iu" if isinstance(spec, Discrete) else "fiu"
        if any(g.dtype.kind not in allowed_kinds or g.shape != spec.shape for g in given):
            return None  # each action's own dtype and shape (a stack would upcast them)
        arr = np.stack(given) if given else np.zeros((0, *spec.shape), self._action_dtype)
        assert self._mask is not None
        if isinstance(spec, Discrete):
            if np.any((arr < 0) | (arr >= spec.n)) or not np.all(self._mask[idx, arr]):
                return None
        elif isinstance(spec, Box):
            if not np.all(np.isfinite(arr)) or not self._mask[idx].any(axis=-1).all():
                return None
            if np.any(arr < spec.low) or np.any(arr > spec.high):
                return None
            cast = arr.astype(self._action_dtype)
            if not np.all(np.isfinite(cast)):
                return None
            arr = cast
        else:
            return None  # MultiDiscrete: the agent-by-agent checks
        team[idx] = arr
        return team, set()

    # -- extras ------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """The current RGB frame ``(H, W, 3) uint8`` when ``render_mode == "rgb_array"``.

        With ``render_mode="human"`` it returns ``None`` (see the class docstring); with
        ``render_mode=None`` it warns and returns ``None``.
        """
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; create the adapter with "
                "render_mode='rgb_array' to get frames"
            )
            return None
        if self.render_mode == "human":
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


# one (env, params) per setting: adapters of equal settings share the compiled programs
_ENVS: dict[tuple[Any, ...], tuple[MultiAgentEnv[Any, Any], Any]] = {}


def _settings_key(env_id: str, preset: str | None, overrides: Mapping[str, Any]) -> tuple[Any, ...]:
    return (env_id, preset, tuple(sorted((k, repr(v)) for k, v in overrides.items())))


def _from_settings(settings: AdapterSettings) -> SpacemarlParallelEnv:
    """Rebuild a pickled adapter from its settings (a fresh episode: call ``reset``)."""
    return make_parallel_env(
        settings.env_id,
        settings.preset,
        render_mode=settings.render_mode,
        invalid_action=settings.invalid_action,
        noop_action=settings.noop_action,
        **dict(settings.overrides),
    )


def make_parallel_env(
    env_id: str,
    preset: str | None = None,
    render_mode: str | None = None,
    invalid_action: str = "raise",
    noop_action: int | None = None,
    **overrides: Any,
) -> SpacemarlParallelEnv:
    """Build a registered environment (see :func:`spacemarl.core.registry.make`) as a
    PettingZoo ``ParallelEnv``.

    Adapters of equal settings in one process share one environment object, and so one
    compiled ``reset``/``step``; the adapter pickles as its settings.

    Args:
        env_id: a registered id such as ``"rover-v0"``.
        preset: a named scenario (the environment's default when ``None``).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (see the adapter).
        invalid_action: ``"raise"`` (default), ``"noop"`` or ``"resample"``: what a masked
            discrete action does (see :class:`SpacemarlParallelEnv`).
        noop_action: the action that replaces a masked one under ``"noop"``.
        **overrides: constructor settings or parameter fields that replace the preset's.
    """
    import spacemarl.envs  # noqa: F401  (registers the built-in environments)

    key = _settings_key(env_id, preset, overrides)
    if key not in _ENVS:
        _ENVS[key] = make(env_id, preset, **overrides)
    env, params = _ENVS[key]
    adapter = SpacemarlParallelEnv(
        env, params, render_mode=render_mode, invalid_action=invalid_action, noop_action=noop_action
    )
    adapter._settings = AdapterSettings(
        env_id,
        preset,
        tuple(sorted(overrides.items())),
        render_mode,
        invalid_action,
        adapter.noop_action,
    )
    return adapter

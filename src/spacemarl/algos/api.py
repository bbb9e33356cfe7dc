"""The learner protocol every algorithm implements, its registry and the standard metrics.

Every learner — evolution, value-based, on-policy, off-policy, value decomposition — is an
:class:`Algorithm`:

```python
algo = make_algorithm("a2c", env, {"learning_rate": 1e-3})   # or an A2CConfig
state = algo.init(key, env_params)                 # the whole TrainState (a pytree)
state, metrics = algo.update(state)                # pure, not jitted: one update / generation
state, metrics = algo.run(state, n)                # a scan over ``update`` (``n`` static)
states, metrics = jax.jit(jax.vmap(lambda k: algo.run(algo.init(k, p), N)))(keys)
act = algo.policy(state, deterministic=True)
actions, carry = act(obs, key, mask, carry)        # carry: () for feed-forward policies
carry0 = algo.init_carry()
```

Callers jit and vmap; nothing here is jitted, so one learner object serves a single seed, a
vmapped batch of seeds and a study vmapped over environment parameters alike.

A trained policy is ``policy_params(state)`` — the smallest pytree that acts (a champion team,
the online network), never the replay buffer or the optimiser — and
``make_policy(policy_params, deterministic)`` turns it back into an :data:`Act`, so a saved
policy loads without the training state.
"""

from __future__ import annotations

import dataclasses
import typing
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, TypeVar

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Box, Discrete, Space

Array = jax.Array
S = TypeVar("S")

# act(obs (N, obs_dim), key, action_mask (N, n_actions), carry) -> (actions (N, …), carry)
Act = Callable[[Array, Array, Array, Any], tuple[Array, Any]]


@struct.dataclass
class EpisodeMetrics:
    """The standard episode part of every learner's metrics (one update's worth).

    Attributes:
        returns: ``(num_agents,) float32`` mean undiscounted return of the training episodes
            that finished during the update.
        lengths: ``() float32`` their mean length in steps.
        finished: ``() int32`` how many finished during the update.
        info: the environment's typed ``info`` with every leaf the ``float32`` mean over those
            episodes (each episode's final info).

    When no episode finished during an update, ``returns``, ``lengths`` and ``info`` repeat the
    last update in which some did (zeros before the first); ``finished`` is then 0.
    """

    returns: Array
    lengths: Array
    finished: Array
    info: Any


@struct.dataclass
class Metrics:
    """What ``update`` returns: the standard episode part and the learner's own diagnostics.

    Attributes:
        episodes: :class:`EpisodeMetrics` of the training episodes.
        learner: the learner's own diagnostics (a ``flax.struct`` dataclass of arrays).
    """

    episodes: EpisodeMetrics
    learner: Any


ACTION_KINDS = ("discrete", "continuous")


@dataclass(frozen=True)
class Requirements:
    """What a learner needs of an environment; checked when the learner is built.

    Attributes:
        actions: the action-space kinds it can act in (``"discrete"``: ``Discrete``;
            ``"continuous"``: ``Box``).
        bounded_actions: continuous actions must have finite bounds (squashing, clipping).
        flat_observations: observations must be one flat vector per agent.
        global_state: it reads ``TimeStep.global_state`` (a centralised critic).
        team_state: it reads ``env.team_state`` (a mixer).
        objective: it reads the system objective ``info.objective`` (evolution on G).
        recurrent: its policy carries a recurrent state (``init_carry`` is not ``()``).
    """

    actions: tuple[str, ...] = ACTION_KINDS
    bounded_actions: bool = False
    flat_observations: bool = True
    global_state: bool = False
    team_state: bool = False
    objective: bool = False
    recurrent: bool = False

    def __post_init__(self) -> None:
        unknown = set(self.actions) - set(ACTION_KINDS)
        if not self.actions or unknown:
            raise ValueError(
                f"Requirements.actions = {self.actions!r} must be a non-empty subset of "
                f"{ACTION_KINDS}"
            )


def action_kind(space: Space) -> str:
    """``"discrete"`` for a ``Discrete`` space, ``"continuous"`` for a ``Box``."""
    if isinstance(space, Discrete):
        return "discrete"
    if isinstance(space, Box):
        return "continuous"
    return type(space).__name__


def check_requirements(
    env: MultiAgentEnv[Any, Any], params: Any, requires: Requirements, owner: str
) -> None:
    """Raise ``ValueError`` naming what ``env`` lacks that a learner ``owner`` requires."""
    where = f"{owner} on {env.name} ({type(env).__name__})"
    kind = action_kind(env.action_spec(params))
    if kind not in requires.actions:
        raise ValueError(
            f"{where}: the action space is {kind}, but {owner} acts only in "
            f"{' or '.join(requires.actions)} action spaces"
        )
    spec = env.action_spec(params)
    if requires.bounded_actions and isinstance(spec, Box):
        low, high = jnp.asarray(spec.low), jnp.asarray(spec.high)
        if not (bool(jnp.all(jnp.isfinite(low))) and bool(jnp.all(jnp.isfinite(high)))):
            raise ValueError(f"{where}: {owner} needs finite action bounds (Box low/high)")
    obs = env.observation_spec(params)
    if requires.flat_observations and len(obs.shape) != 1:
        raise ValueError(
            f"{where}: {owner} needs one flat observation vector per agent; the observation "
            f"shape is {obs.shape}"
        )
    if requires.global_state or requires.team_state:
        try:
            shape = jax.eval_shape(
                lambda k: env.global_state(env.reset(k, params)[0], params),
                jax.random.PRNGKey(0),
            ).shape
        except (NotImplementedError, AttributeError) as err:
            raise ValueError(f"{where}: {owner} needs global_state, which fails: {err}") from err
        if len(shape) != 2 or shape[0] != env.num_agents:
            raise ValueError(
                f"{where}: {owner} needs global_state rows (num_agents, state_dim); got {shape}"
            )
    if requires.objective:
        info = jax.eval_shape(lambda k: env.reset(k, params)[1].info, jax.random.PRNGKey(0))
        if not hasattr(info, "objective"):
            raise ValueError(
                f"{where}: {owner} reads the system objective info.objective, which this "
                f"environment's metrics ({type(info).__name__}) do not report"
            )


C = TypeVar("C")


class Algorithm(ABC, Generic[S]):
    """The learner protocol. Subclasses set ``name``, ``config_class`` and ``requires`` and
    implement ``init``, ``update``, ``policy_params`` and ``make_policy``.

    Args:
        env: the environment (any, within ``requires``).
        config: an instance of ``config_class`` (``None``: the defaults).
    """

    name: ClassVar[str] = "algorithm"
    config_class: ClassVar[type[Any]]
    requires: ClassVar[Requirements] = Requirements()

    def __init__(self, env: MultiAgentEnv[Any, Any], config: Any = None) -> None:
        if config is None:
            config = self.config_class()
        if not isinstance(config, self.config_class):
            raise TypeError(
                f"{self.name}: config must be a {self.config_class.__name__}, "
                f"got {type(config).__name__}"
            )
        check_requirements(env, env.default_params(), self.requires, self.name)
        self.env = env
        self.config = config

    # -- written by each learner ---------------------------------------------------------------
    @abstractmethod
    def init(self, key: Array, env_params: Any) -> S:
        """The whole training state for one seed (networks, optimiser or populations,
        environment states, replay, keys, counters, ``env_params``)."""

    @abstractmethod
    def update(self, state: S) -> tuple[S, Metrics]:
        """One update (a generation, a rollout and its gradient steps); pure, not jitted."""

    @abstractmethod
    def policy_params(self, state: S) -> Any:
        """The pytree a trained policy consists of (what is saved and loaded)."""

    @abstractmethod
    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        """The team policy of ``policy_params``: greedy (``deterministic``) or the learner's
        stochastic acting policy. Dead agents' actions are ignored by the environments."""

    # -- supplied once -------------------------------------------------------------------------
    def run(self, state: S, n: int) -> tuple[S, Metrics]:
        """``n`` updates in one ``lax.scan`` (``n`` static); metrics stacked ``(n, …)``."""
        return jax.lax.scan(lambda s, _: self.update(s), state, None, length=n)

    def policy(self, state: S, deterministic: bool = True) -> Act:
        """The team policy of a training state (see :meth:`make_policy`)."""
        return self.make_policy(self.policy_params(state), deterministic)

    def init_carry(self) -> Any:
        """The policy's initial carry for one team: ``()`` for feed-forward policies."""
        return ()

    def policy_template(self, env_params: Any) -> Any:
        """Shapes and dtypes of one seed's ``policy_params`` (to load a saved policy)."""
        return jax.eval_shape(
            lambda k: self.policy_params(self.init(k, env_params)), jax.random.PRNGKey(0)
        )


# -- configs ------------------------------------------------------------------------------------


def config_to_dict(config: Any) -> dict[str, Any]:
    """A frozen config dataclass as a JSON-ready dict (tuples become lists)."""
    return {f.name: _plain(getattr(config, f.name)) for f in dataclasses.fields(config)}


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def config_from_dict(config_class: type[C], data: Mapping[str, Any], owner: str = "") -> C:
    """Build ``config_class`` from ``data``; unknown fields are refused by name, lists become
    tuples for tuple-typed fields, and the class's own validation runs."""
    names = {f.name: f for f in dataclasses.fields(config_class)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(
            f"{owner or config_class.__name__}: unknown config field(s) {unknown}; "
            f"{config_class.__name__} has {sorted(names)}"
        )
    hints = typing.get_type_hints(config_class)
    values = {}
    for key, value in data.items():
        hint = hints.get(key)
        if isinstance(value, list) and typing.get_origin(hint) is tuple:
            value = tuple(value)
        values[key] = value
    return config_class(**values)


# -- registry -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class KnownAnswer:
    """A tiny task a learner must solve in ``check_algorithm`` (named by environment id, so
    ``algos`` imports no environment).

    Attributes:
        env_id: registered environment id; preset, overrides: its setting.
        config: config fields that differ from the learner's defaults.
        updates: updates to run per seed.
        threshold: the greedy policy's mean team return (mean over agents and evaluation
            episodes, then the minimum over seeds) must reach this.
        seeds: seeds vmapped.
        eval_episodes: evaluation episodes per seed.
        metric: what ``threshold`` applies to: ``"return"`` (the mean team return above) or
            ``"objective"`` (the mean system objective ``info.objective`` of the episodes).
    """

    env_id: str
    updates: int
    threshold: float
    preset: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    config: Mapping[str, Any] = field(default_factory=dict)
    seeds: int = 3
    eval_episodes: int = 16
    metric: str = "return"

    def __post_init__(self) -> None:
        if self.metric not in ("return", "objective"):
            raise ValueError(
                f"KnownAnswer.metric = {self.metric!r}; expected 'return' or 'objective'"
            )


@dataclass(frozen=True)
class AlgorithmSpec:
    """A registered learner: its class (with ``config_class``), a summary and known answers."""

    name: str
    cls: type[Algorithm[Any]]
    summary: str
    known_answers: tuple[KnownAnswer, ...] = ()


_REGISTRY: dict[str, AlgorithmSpec] = {}


def register_algorithm(
    cls: type[Algorithm[Any]], summary: str, known_answers: tuple[KnownAnswer, ...] = ()
) -> type[Algorithm[Any]]:
    """Register ``cls`` under ``cls.name``; every learner module calls this once."""
    name = cls.name
    if name in _REGISTRY and _REGISTRY[name].cls is not cls:
        raise ValueError(f"register_algorithm: {name!r} is registered already")
    _REGISTRY[name] = AlgorithmSpec(name, cls, summary, tuple(known_answers))
    return cls


def registered_algorithms() -> list[str]:
    """The registered learners' names, sorted."""
    return sorted(_REGISTRY)


def algorithm_spec(name: str) -> AlgorithmSpec:
    """The registry entry of ``name`` (``ValueError`` listing the known names otherwise)."""
    if name not in _REGISTRY:
        raise ValueError(
            f"unknown algorithm {name!r}; registered: {', '.join(registered_algorithms())}"
        )
    return _REGISTRY[name]


def make_config(name: str, config: Any = None) -> Any:
    """The config of learner ``name``: its defaults, a dict of fields, or an instance."""
    cls = algorithm_spec(name).cls.config_class
    if config is None:
        return cls()
    if isinstance(config, cls):
        return config
    if isinstance(config, Mapping):
        return config_from_dict(cls, config, owner=name)
    raise TypeError(f"{name}: config must be a {cls.__name__} or a dict, got {type(config)}")


def make_algorithm(name: str, env: MultiAgentEnv[Any, Any], config: Any = None) -> Algorithm[Any]:
    """Build learner ``name`` on ``env`` with ``config`` (instance, dict of fields or None)."""
    return algorithm_spec(name).cls(env, make_config(name, config))

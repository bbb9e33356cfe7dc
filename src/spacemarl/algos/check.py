"""The conformance harness every registered learner passes: ``check_algorithm``.

The learners' twin of :func:`spacemarl.core.check.check_env`. For one learner it checks:

- **jit**: ``init`` and ``run`` (the base class's scan over ``update``) compile, and ``run``
  returns the state's own structure and :class:`~spacemarl.algos.api.Metrics` stacked over the
  updates (``episodes.returns (n, num_agents)``, ``lengths (n,)``, ``finished (n,) int``);
- **vmap over seeds**: seeds run batched equal the same seeds run one by one (floating leaves to
  a tolerance, integers, booleans and keys exactly);
- **same key, same result**: two runs from one key agree exactly;
- **checkpoint and resume**: the whole state after one chunk, serialised to msgpack bytes and
  restored into an ``init`` template of another key, continues bit-identically to the
  uninterrupted run (state and metrics);
- **NaN stop**: a state whose floating leaves are NaN makes
  :func:`~spacemarl.algos.common.driver.run_chunked` raise ``FloatingPointError``, and the last
  state it handed to its callback is the good one before;
- **policy round trip**: ``policy_params`` has the shapes of ``policy_template``, survives the
  same serialisation exactly, and ``make_policy`` (deterministic and stochastic) gives actions of
  the right shape inside the action space that respect random action masks; the deterministic
  policy ignores the key;
- **requirements**: on every registered environment (default preset) the learner is refused
  with a ``ValueError`` naming it and the environment exactly where its ``requires`` are not
  met, and built without error where they are;
- **known answers**: every registered :class:`~spacemarl.algos.api.KnownAnswer` is solved by
  the greedy policy on fixed evaluation keys.

Compiled runs are shared: for a registered name the first known answer's task is also the
setting of the other checks, its batched training run is the vmap check, and every unbatched
check reuses one compiled chunk. The environment registry must be filled first (``import
spacemarl.envs``): this module names environments by id only.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from spacemarl.algos.api import (
    Algorithm,
    EpisodeMetrics,
    KnownAnswer,
    Metrics,
    algorithm_spec,
    check_requirements,
    make_config,
)
from spacemarl.algos.common.driver import run_chunked
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.registry import make, registered
from spacemarl.core.spaces import Box, Discrete

Array = jax.Array

# the fixed keys: seeds are split from SEED_KEY, evaluation episodes from EVAL_KEY, so every
# learner is scored on the same episodes of a task
SEED_KEY = 0
EVAL_KEY = 4321
# floating leaves of a batched and an unbatched run may round differently
RTOL = 1e-4
ATOL = 1e-5


class AlgorithmCheckError(AssertionError):
    """A learner broke the protocol; the message names the learner and the check."""


@dataclass(frozen=True)
class KnownAnswerResult:
    """How a learner did on one known answer.

    Attributes:
        known_answer: the task.
        scores: ``(seeds,)`` each seed's greedy score (``known_answer.metric``: mean team return
            or mean objective over the evaluation episodes).
        seconds: wall time of its training and evaluation.
    """

    known_answer: KnownAnswer
    scores: np.ndarray
    seconds: float

    @property
    def solved(self) -> bool:
        """Every seed reached the threshold."""
        return bool(np.min(self.scores) >= self.known_answer.threshold)


@dataclass(frozen=True)
class AlgorithmReport:
    """What :func:`check_algorithm` checked.

    Attributes:
        name: the learner.
        checks: the checks that passed, in order.
        known_answers: one result per known answer (all solved).
        refused_on: ids of the registered environments the learner was (rightly) refused on.
        accepted_on: ids of those it was built on.
        seconds: wall time of the whole check.
    """

    name: str
    checks: tuple[str, ...]
    known_answers: tuple[KnownAnswerResult, ...] = ()
    refused_on: tuple[str, ...] = ()
    accepted_on: tuple[str, ...] = ()
    seconds: float = 0.0


@dataclass
class _Setting:
    """One learner on one task, with its compiled functions (built once, shared)."""

    algo: Algorithm[Any]
    params: Any
    seeds: int
    updates: int
    chunk: int
    single: Callable[[Any, int], tuple[Any, Metrics]] = field(init=False)
    batched: Callable[[Any, int], tuple[Any, Metrics]] = field(init=False)
    init_one: Callable[[Array, Any], Any] = field(init=False)
    init_many: Callable[[Array, Any], Any] = field(init=False)

    def __post_init__(self) -> None:
        algo = self.algo
        self.single = jax.jit(algo.run, static_argnums=1)
        self.batched = jax.jit(
            lambda states, n: jax.vmap(lambda s: algo.run(s, n))(states), static_argnums=1
        )
        self.init_one = jax.jit(algo.init)
        self.init_many = jax.jit(jax.vmap(algo.init, in_axes=(0, None)))

    @property
    def keys(self) -> Array:
        """``(seeds, 2)`` the seeds' keys."""
        return jax.random.split(jax.random.PRNGKey(SEED_KEY), self.seeds)


def _fail(name: str, what: str) -> None:
    raise AlgorithmCheckError(f"check_algorithm({name!r}): {what}")


def _leaves(tree: Any) -> list[tuple[str, np.ndarray]]:
    flat = jax.tree_util.tree_flatten_with_path(tree)[0]
    return [(jax.tree_util.keystr(path), np.asarray(leaf)) for path, leaf in flat]


def _same_structure(a: Any, b: Any) -> bool:
    structure: Any = jax.tree_util.tree_structure(a)
    return bool(structure == jax.tree_util.tree_structure(b))


def _compare(name: str, a: Any, b: Any, what: str, exact: bool) -> None:
    """Fail unless ``a`` and ``b`` have one structure and equal leaves (see module doc)."""
    if not _same_structure(a, b):
        _fail(name, f"{what}: the two pytrees have different structures")
    for (path, x), (_, y) in zip(_leaves(a), _leaves(b), strict=True):
        if x.shape != y.shape or x.dtype != y.dtype:
            _fail(name, f"{what}: leaf {path} is {x.dtype}{x.shape} vs {y.dtype}{y.shape}")
        if exact or not np.issubdtype(x.dtype, np.floating):
            if not np.array_equal(x, y, equal_nan=np.issubdtype(x.dtype, np.floating)):
                _fail(name, f"{what}: leaf {path} differs")
        elif not np.allclose(x, y, rtol=RTOL, atol=ATOL, equal_nan=True):
            worst = float(np.nanmax(np.abs(x.astype(np.float64) - y)))
            _fail(name, f"{what}: leaf {path} differs (max |Δ| {worst:.3g})")


def _seed(tree: Any, i: int) -> Any:
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def _concat(a: Any, b: Any) -> Any:
    return jax.tree_util.tree_map(lambda x, y: np.concatenate([x, y]), a, b)


def _to_bytes(tree: Any) -> bytes:
    return serialization.to_bytes(jax.tree_util.tree_map(np.asarray, tree))


def poison(state: Any) -> Any:
    """``state`` with every floating leaf set to NaN (integer, boolean and key leaves kept)."""
    return jax.tree_util.tree_map(
        lambda x: jnp.full_like(x, jnp.nan) if jnp.issubdtype(x.dtype, jnp.floating) else x,
        state,
    )


def default_chunk(updates: int) -> int:
    """Updates per chunk: the largest divisor of ``updates`` that leaves at least four chunks
    (one compiled run serves every chunk; the unbatched checks run a few chunks)."""
    if updates < 2:
        raise ValueError(f"check_algorithm: updates = {updates} must be ≥ 2 (two chunks)")
    quarter = max(1, updates // 4)
    return max(d for d in range(1, quarter + 1) if updates % d == 0)


# -- the checks -----------------------------------------------------------------------------


def _check_metrics(name: str, setting: _Setting, state0: Any, state: Any, metrics: Any) -> None:
    n, num_agents = setting.chunk, setting.algo.env.num_agents
    if not isinstance(metrics, Metrics) or not isinstance(metrics.episodes, EpisodeMetrics):
        _fail(name, f"update must return Metrics(EpisodeMetrics, …), got {type(metrics)}")
    ep = metrics.episodes
    expected = {
        "returns": ((n, num_agents), np.float32),
        "lengths": ((n,), np.float32),
        "finished": ((n,), np.int32),
    }
    for field_name, (shape, dtype) in expected.items():
        value = np.asarray(getattr(ep, field_name))
        if value.shape != shape or value.dtype != dtype:
            _fail(
                name,
                f"Metrics.episodes.{field_name} is {value.dtype}{value.shape} after run(state, "
                f"{n}); expected {np.dtype(dtype)}{shape}",
            )
    for path, leaf in _leaves((ep.info, metrics.learner)):
        if leaf.shape[:1] != (n,):
            _fail(name, f"metric {path} has shape {leaf.shape}: not stacked over {n} updates")
    # run keeps the state's structure, shapes and dtypes (what a checkpoint template relies on)
    shapes = jax.tree_util.tree_map(lambda x: (np.shape(x), np.asarray(x).dtype), state0)
    after = jax.tree_util.tree_map(lambda x: (np.shape(x), np.asarray(x).dtype), state)
    if shapes != after:
        _fail(name, "run changed the training state's structure, shapes or dtypes")


def _check_unbatched(name: str, setting: _Setting) -> tuple[Any, list[str]]:
    """Same key → same result, NaN stop, checkpoint + resume; returns the final state."""
    c = setting.chunk
    key = setting.keys[0]
    done: list[str] = []

    # the uninterrupted run: two chunks
    seen: list[Any] = []
    state0 = setting.init_one(key, setting.params)
    full_state, full_metrics = run_chunked(
        setting.single,
        state0,
        2 * c,
        c,
        progress=False,
        on_chunk=lambda d, s, m: seen.append(s),
    )
    first_state = seen[0]
    first_metrics = jax.tree_util.tree_map(lambda x: x[:c], full_metrics)
    second_metrics = jax.tree_util.tree_map(lambda x: x[c:], full_metrics)
    _check_metrics(name, setting, state0, full_state, second_metrics)
    done.append("jit")

    # the same key again; the second chunk starts from a poisoned state
    calls = [0]
    kept: list[tuple[Any, Any]] = []

    def poisoned_run(s: Any, n: int) -> tuple[Any, Any]:
        calls[0] += 1
        return setting.single(poison(s) if calls[0] == 2 else s, n)

    try:
        run_chunked(
            poisoned_run,
            setting.init_one(key, setting.params),
            2 * c,
            c,
            progress=False,
            on_chunk=lambda d, s, m: kept.append((s, m)),
            check_state=False,  # the metrics themselves must reveal the poisoned state
        )
    except FloatingPointError:
        pass
    else:
        _fail(name, "a state poisoned with NaN ran a chunk without any NaN metric")
    if len(kept) != 1:
        _fail(name, f"run_chunked handed {len(kept)} states on; expected the one good chunk")
    again_state, again_metrics = kept[0]
    _compare(name, again_state, first_state, "same key, same result (state)", exact=True)
    _compare(name, again_metrics, first_metrics, "same key, same result (metrics)", exact=True)
    done += ["same key, same result", "NaN stop"]

    # checkpoint after one chunk, restore into another key's template, continue
    data = _to_bytes(again_state)
    template = setting.init_one(jax.random.PRNGKey(SEED_KEY + 1), setting.params)
    restored = serialization.from_bytes(template, data)
    _compare(name, restored, again_state, "checkpoint round trip", exact=True)
    resumed, resumed_metrics = setting.single(restored, c)
    _compare(name, resumed, full_state, "resumed vs uninterrupted state", exact=True)
    _compare(name, resumed_metrics, second_metrics, "resumed vs uninterrupted metrics", True)
    done.append("checkpoint + resume")
    return full_state, done


def _check_batched(name: str, setting: _Setting, total: int) -> Any:
    """Run every seed batched for ``total`` updates; the first chunk of each seed must equal
    that seed run alone. Returns the final batched states."""
    firsts: list[tuple[Any, Any]] = []

    def keep_first(done: int, states: Any, metrics: Any) -> None:
        if not firsts:
            firsts.append((states, metrics))

    states, _ = run_chunked(
        setting.batched,
        setting.init_many(setting.keys, setting.params),
        total,
        setting.chunk,
        progress=False,
        update_axis=1,
        on_chunk=keep_first,
    )
    batched_state, batched_metrics = firsts[0]
    for i, key in enumerate(setting.keys):
        state, metrics = setting.single(setting.init_one(key, setting.params), setting.chunk)
        _compare(name, _seed(batched_state, i), state, f"vmapped seed {i} vs alone", False)
        _compare(name, _seed(batched_metrics, i), metrics, f"vmapped seed {i} metrics", False)
    return states


def _observations(env: MultiAgentEnv[Any, Any], params: Any, n: int) -> tuple[Array, Array, Any]:
    """``n`` reset time steps and random masks that leave each agent ≥ 1 allowed action."""
    keys = jax.random.split(jax.random.PRNGKey(EVAL_KEY + 1), n)
    _, ts = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    mask = ts.action_mask
    if isinstance(env.action_spec(params), Discrete):
        k_mask, k_one = jax.random.split(jax.random.PRNGKey(EVAL_KEY + 2))
        some = jax.random.bernoulli(k_mask, 0.5, mask.shape)
        one = jax.random.randint(k_one, mask.shape[:-1], 0, mask.shape[-1])
        mask = some | jax.nn.one_hot(one, mask.shape[-1], dtype=bool)
    return ts.obs, mask, ts.alive


def _check_policy(name: str, algo: Algorithm[Any], params: Any, state: Any) -> None:
    env = algo.env
    spec = env.action_spec(params)
    policy_params = algo.policy_params(state)
    template = algo.policy_template(params)
    shapes = jax.tree_util.tree_map(lambda x: (tuple(x.shape), np.dtype(x.dtype)), template)
    actual = jax.tree_util.tree_map(
        lambda x: (tuple(np.shape(x)), np.asarray(x).dtype), policy_params
    )
    if shapes != actual:
        _fail(name, "policy_params does not have the shapes of policy_template")
    zeros = jax.tree_util.tree_map(lambda x: np.zeros(x.shape, x.dtype), template)
    loaded = serialization.from_bytes(zeros, _to_bytes(policy_params))
    _compare(name, loaded, policy_params, "policy_params round trip", exact=True)

    n = 32
    obs, mask, alive = _observations(env, params, n)
    keys = jax.random.split(jax.random.PRNGKey(EVAL_KEY + 3), n)
    other_keys = jax.random.split(jax.random.PRNGKey(EVAL_KEY + 4), n)
    carry = algo.init_carry()
    for deterministic in (True, False):
        variant = "deterministic" if deterministic else "stochastic"

        def acts(pp: Any, ks: Array, det: bool = deterministic) -> tuple[Array, Any]:
            act = algo.make_policy(pp, det)
            return jax.vmap(lambda o, k, m: act(o, k, m, carry))(obs, ks, mask)

        run = jax.jit(acts)
        actions, carries = run(policy_params, keys)
        loaded_actions, _ = run(loaded, keys)
        _compare(name, loaded_actions, actions, f"{variant} acts of loaded params", True)
        if not _same_structure(_seed(carries, 0), carry):
            _fail(name, f"{variant} policy changed the carry's structure")
        expected = (n, env.num_agents, *spec.shape)
        if tuple(actions.shape) != expected:
            _fail(name, f"{variant} actions have shape {actions.shape}; expected {expected}")
        inside = jax.vmap(jax.vmap(spec.contains))(actions)
        if not bool(jnp.all(inside)):
            _fail(name, f"{variant} actions fall outside the action space {spec!r}")
        if isinstance(spec, Discrete):
            allowed = jnp.take_along_axis(mask, actions[..., None].astype(jnp.int32), -1)[..., 0]
            if bool(jnp.any(alive & ~allowed)):
                _fail(name, f"{variant} policy took actions its mask forbids")
        elif isinstance(spec, Box) and not jnp.issubdtype(actions.dtype, jnp.floating):
            _fail(name, f"{variant} actions are {actions.dtype}; a Box needs floats")
        if deterministic:
            again, _ = run(policy_params, other_keys)
            _compare(name, again, actions, "deterministic policy with other keys", True)


def _check_requirements(name: str, algo: Algorithm[Any]) -> tuple[list[str], list[str]]:
    refused, accepted = [], []
    cls = type(algo)
    for entry in registered():
        env, _ = make(entry.env_id)
        try:
            check_requirements(env, env.default_params(), algo.requires, algo.name)
        except ValueError:
            lacks = True
        else:
            lacks = False
        try:
            cls(env, algo.config)
        except ValueError as err:
            message = str(err)
            if not lacks:
                _fail(name, f"{entry.env_id} meets its requirements but was refused: {message}")
            if algo.name not in message or env.name not in message:
                _fail(name, f"the refusal on {entry.env_id} does not name both: {message!r}")
            refused.append(entry.env_id)
            continue
        except Exception as err:  # any other error means `requires` under-declares
            _fail(
                name,
                f"building it on {entry.env_id} failed with {type(err).__name__}: {err} "
                "(declare the need in `requires`, so it is refused with a clear error)",
            )
        if lacks:
            _fail(name, f"{entry.env_id} lacks its requirements, yet it was built")
        accepted.append(entry.env_id)
    return refused, accepted


def _score(algo: Algorithm[Any], params: Any, states: Any, known: KnownAnswer) -> np.ndarray:
    """``(seeds,)`` greedy scores of batched ``states`` on the fixed evaluation keys."""
    keys = jax.random.split(jax.random.PRNGKey(EVAL_KEY), known.eval_episodes)

    def one(state: Any) -> tuple[Array, Array]:
        result = evaluate(algo.env, params, algo.policy(state, True), keys, algo.init_carry())
        if known.metric == "objective":
            score = jnp.mean(result.info.objective)
        else:
            score = jnp.mean(result.returns)
        return score, jnp.sum(result.forbidden_actions)

    scores, forbidden = jax.jit(jax.vmap(one))(states)
    if int(np.sum(forbidden)) != 0:
        raise AlgorithmCheckError(
            f"{algo.name} on {known.env_id}: the greedy policy took {int(np.sum(forbidden))} "
            "forbidden actions in evaluation"
        )
    return np.asarray(scores)


def _known_setting(name: str, known: KnownAnswer, chunk: int | None) -> _Setting:
    spec = algorithm_spec(name)
    env, params = make(known.env_id, known.preset, **dict(known.overrides))
    algo = spec.cls(env, make_config(name, dict(known.config)))
    return _Setting(algo, params, known.seeds, known.updates, chunk or default_chunk(known.updates))


def _solve(name: str, setting: _Setting, known: KnownAnswer, states: Any, start: float) -> Any:
    scores = _score(setting.algo, setting.params, states, known)
    result = KnownAnswerResult(known, scores, time.perf_counter() - start)
    if not result.solved:
        where = f"{known.env_id} {known.preset or ''} {dict(known.overrides)}".strip()
        _fail(
            name,
            f"known answer on {where} not solved: greedy {known.metric} per seed "
            f"{np.round(scores, 4).tolist()}, threshold {known.threshold} after "
            f"{known.updates} updates",
        )
    return result


def check_algorithm(
    algorithm: str | Algorithm[Any],
    *,
    env_params: Any = None,
    seeds: int = 2,
    updates: int = 4,
    chunk: int | None = None,
    known_answers: bool | None = None,
    requirements: bool = True,
) -> AlgorithmReport:
    """Check that a learner honours the learner protocol (see the module docstring).

    Args:
        algorithm: a registered name — the first :class:`KnownAnswer` is then the setting of
            every check — or a built learner, checked on its own environment.
        env_params: a built learner's environment parameters (default: its defaults).
        seeds, updates: a built learner's seeds vmapped and updates run (≥ 2: two chunks).
        chunk: updates per compiled chunk (default :func:`default_chunk`).
        known_answers: solve the registered known answers (default: for a name, yes; for a
            built learner, no).
        requirements: check the refusals on every registered environment.

    Returns:
        An :class:`AlgorithmReport`. Raises :class:`AlgorithmCheckError` naming the first check
        that failed.
    """
    start = time.perf_counter()
    results: list[KnownAnswerResult] = []
    if isinstance(algorithm, str):
        name = algorithm
        registered_answers = algorithm_spec(name).known_answers
        if not registered_answers:
            _fail(name, "the learner registers no KnownAnswer (register_algorithm(…))")
        setting = _known_setting(name, registered_answers[0], chunk)
        solve = registered_answers if known_answers is not False else ()
    else:
        name = algorithm.name
        params = algorithm.env.default_params() if env_params is None else env_params
        setting = _Setting(algorithm, params, seeds, updates, chunk or default_chunk(updates))
        solve = algorithm_spec(name).known_answers if known_answers else ()

    final_state, checks = _check_unbatched(name, setting)
    ka_start = time.perf_counter()
    states = _check_batched(name, setting, setting.updates)
    checks.append("vmap over seeds")
    _check_policy(name, setting.algo, setting.params, final_state)
    checks.append("policy round trip")
    refused: list[str] = []
    accepted: list[str] = []
    if requirements:
        refused, accepted = _check_requirements(name, setting.algo)
        checks.append("requirements")
    for i, known in enumerate(solve):
        if i == 0 and isinstance(algorithm, str):
            results.append(_solve(name, setting, known, states, ka_start))
            continue
        other_start = time.perf_counter()
        other = _known_setting(name, known, None)
        other_states, _ = run_chunked(
            other.batched,
            other.init_many(other.keys, other.params),
            other.updates,
            other.chunk,
            progress=False,
            update_axis=1,
        )
        results.append(_solve(name, other, known, other_states, other_start))
    if solve:
        checks.append("known answers")
    return AlgorithmReport(
        name=name,
        checks=tuple(checks),
        known_answers=tuple(results),
        refused_on=tuple(refused),
        accepted_on=tuple(accepted),
        seconds=time.perf_counter() - start,
    )

"""check_algorithm itself: a tiny correct learner passes it, and each kind of broken learner is
caught by the check written for it (a harness that cannot fail would prove nothing)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos import api
from spacemarl.algos.api import (
    Act,
    Algorithm,
    KnownAnswer,
    Metrics,
    Requirements,
    register_algorithm,
)
from spacemarl.algos.check import AlgorithmCheckError, check_algorithm, default_chunk, poison
from spacemarl.algos.common.distributions import MaskedCategorical, masked_argmax
from spacemarl.algos.common.team import discrete_dims
from spacemarl.algos.common.vec_env import EpisodeTracker, reset_envs, step_envs
from spacemarl.core.params import param
from spacemarl.core.registry import make, registered
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep

Array = jax.Array


@dataclass(frozen=True)
class TinyConfig:
    """Settings of the tiny bandit learner."""

    num_envs: int = param(8, "environments stepped in parallel", low=1)
    learning_rate: float = param(0.2, "step size of the value estimates", low=0.0)


@struct.dataclass
class TinyState:
    """Value estimates ``(num_agents, n_actions)`` and the environments."""

    values: Array
    env_state: Any
    timestep: TimeStep
    episodes: EpisodeTracker
    key: Array
    env_params: Any


@struct.dataclass
class TinyMetrics:
    """The mean value estimate."""

    mean_value: Array


class Tiny(Algorithm[TinyState]):
    """Action values from uniform exploration over the allowed actions (observation-free)."""

    name = "tiny-check-test"
    config_class = TinyConfig
    requires = Requirements(actions=("discrete",))
    config: TinyConfig

    def __init__(self, env: Any, config: TinyConfig | None = None) -> None:
        super().__init__(env, config)
        self.n_actions, _ = discrete_dims(env, self.name)

    def init(self, key: Array, env_params: Any) -> TinyState:
        k_env, k_state = jax.random.split(key)
        env_state, ts = reset_envs(self.env, k_env, env_params, self.config.num_envs)
        values = jnp.zeros((self.env.num_agents, self.n_actions), jnp.float32)
        return TinyState(values, env_state, ts, EpisodeTracker.create(ts), k_state, env_params)

    def update(self, state: TinyState) -> tuple[TinyState, Metrics]:
        key, k_act, k_env = jax.random.split(state.key, 3)
        ts = state.timestep
        uniform = jnp.zeros(ts.action_mask.shape, jnp.float32)
        actions = MaskedCategorical.create(uniform, ts.action_mask).sample(k_act)  # (E, N)
        env_state, nxt = step_envs(self.env, k_env, state.env_state, actions, state.env_params)
        taken = jax.nn.one_hot(actions, self.n_actions)  # (E, N, A)
        error = (nxt.reward[..., None] - state.values[None]) * taken
        values = state.values + self.config.learning_rate * jnp.mean(error, axis=0)
        episodes, episode_metrics = state.episodes.update(nxt).metrics()
        state = dataclasses.replace(
            state, values=values, env_state=env_state, timestep=nxt, episodes=episodes, key=key
        )
        return state, Metrics(episode_metrics, TinyMetrics(jnp.mean(values)))

    def policy_params(self, state: TinyState) -> Array:
        return state.values

    def make_policy(self, policy_params: Array, deterministic: bool = True) -> Act:
        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            if deterministic:
                return masked_argmax(jnp.broadcast_to(policy_params, mask.shape), mask), carry
            return MaskedCategorical.create(jnp.zeros(mask.shape), mask).sample(key), carry

        return act


class HidesNaN(Tiny):
    """Cleans its metrics of NaN, so a poisoned run would go on unnoticed."""

    def update(self, state: TinyState) -> tuple[TinyState, Metrics]:
        state, metrics = super().update(state)
        return state, jax.tree_util.tree_map(jnp.nan_to_num, metrics)


class IgnoresMask(Tiny):
    """Greedy over every action, allowed or not."""

    def make_policy(self, policy_params: Array, deterministic: bool = True) -> Act:
        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            ranks = jnp.broadcast_to(jnp.arange(mask.shape[-1]), mask.shape)
            return jnp.argmax(ranks, axis=-1).astype(jnp.int32), carry

        return act


class Undeclared(Tiny):
    """Claims to act in any action space, yet needs a Discrete one."""

    requires = Requirements()


class KeepsStateOutside(Tiny):
    """Counts its traces in a Python attribute: each compilation bakes another count in, so
    the batched and the unbatched run of one seed disagree."""

    def update(self, state: TinyState) -> tuple[TinyState, Metrics]:
        state, metrics = super().update(state)
        self.traced = getattr(self, "traced", 0) + 1
        return dataclasses.replace(state, values=state.values + self.traced), metrics


def _action_space(env_id: str) -> type:
    env, params = make(env_id)
    return type(env.action_spec(params))


@pytest.fixture(scope="module")
def bandit() -> tuple[Any, Any]:
    return make("bandit-v0", "masked")


def test_default_chunk_leaves_at_least_four_chunks() -> None:
    assert [default_chunk(n) for n in (400, 600, 20, 60, 4, 7)] == [100, 150, 5, 15, 1, 1]
    with pytest.raises(ValueError, match="updates = 1"):
        default_chunk(1)


def test_poison_sets_only_floating_leaves() -> None:
    tree = {"x": jnp.ones(3), "n": jnp.arange(2), "key": jax.random.PRNGKey(0)}
    out = poison(tree)
    assert np.all(np.isnan(np.asarray(out["x"])))
    np.testing.assert_array_equal(np.asarray(out["n"]), [0, 1])
    np.testing.assert_array_equal(np.asarray(out["key"]), np.asarray(tree["key"]))


def test_a_correct_learner_passes_and_solves_its_known_answer(
    bandit: tuple[Any, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    env, params = bandit
    report = check_algorithm(Tiny(env), env_params=params, seeds=2, updates=4)
    assert report.checks == (
        "jit",
        "same key, same result",
        "NaN stop",
        "checkpoint + resume",
        "vmap over seeds",
        "policy round trip",
        "requirements",
    )
    # Discrete only: refused exactly on the registered environments with Box actions
    kinds = {e.env_id: _action_space(e.env_id) for e in registered()}
    assert "rover-v0" in report.refused_on and "bandit-v0" in report.accepted_on
    assert set(report.refused_on) == {i for i, kind in kinds.items() if kind is Box}
    assert set(report.accepted_on) == {i for i, kind in kinds.items() if kind is Discrete}
    # registered (in a copy of the registry) with a known answer: the best allowed arms pay
    # 0.75 each (±0.1 noise); any other greedy choice of one agent pays ≤ (0.75 + 0.5) / 2
    monkeypatch.setattr(api, "_REGISTRY", dict(api._REGISTRY))
    known = KnownAnswer("bandit-v0", preset="masked", updates=40, threshold=0.7, seeds=2)
    register_algorithm(Tiny, "test learner", known_answers=(known,))
    report = check_algorithm("tiny-check-test", requirements=False)
    (result,) = report.known_answers
    assert result.solved and result.scores.shape == (2,)
    np.testing.assert_allclose(result.scores, 0.75, atol=0.05)


def test_an_unreachable_known_answer_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(api, "_REGISTRY", dict(api._REGISTRY))
    known = KnownAnswer("bandit-v0", preset="masked", updates=4, threshold=0.8, seeds=2)
    register_algorithm(Tiny, "test learner", known_answers=(known,))
    with pytest.raises(AlgorithmCheckError, match=r"not solved: greedy return per seed"):
        check_algorithm("tiny-check-test", requirements=False)


def test_a_learner_without_known_answer_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(api, "_REGISTRY", dict(api._REGISTRY))
    register_algorithm(Tiny, "test learner")
    with pytest.raises(AlgorithmCheckError, match="registers no KnownAnswer"):
        check_algorithm("tiny-check-test")


@pytest.mark.parametrize(
    ("cls", "message"),
    [
        (HidesNaN, "poisoned with NaN ran a chunk without any NaN metric"),
        (IgnoresMask, "took actions its mask forbids"),
        (Undeclared, r"building it on \S+ failed with TypeError: .*needs a Discrete"),
        # caught by whichever check first runs a second compilation of the same chunk
        (KeepsStateOutside, "vmapped seed 0 vs alone|resumed vs uninterrupted state"),
    ],
)
def test_broken_learners_are_caught(bandit: tuple[Any, Any], cls: type[Tiny], message: str) -> None:
    env, params = bandit
    with pytest.raises(AlgorithmCheckError, match=message):
        check_algorithm(cls(env), env_params=params, seeds=2, updates=4)

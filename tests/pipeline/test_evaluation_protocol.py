"""The evaluation protocol: fixed keys, the same episodes for every method, greedy and
stochastic, recurrent policies through init_carry, heuristics on the same episodes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pipeline.tiny import corridor_a2c
from spacemarl.algos.api import Act, Algorithm, Metrics
from spacemarl.algos.common.evolution import evaluation_keys as evolution_keys
from spacemarl.algos.common.rollout import play_episode, stateless_actor
from spacemarl.core.registry import make
from spacemarl.core.registry import spec as env_entry
from spacemarl.envs.toy.corridor import LEFT, RIGHT
from spacemarl.pipeline import evaluate_heuristic, evaluate_policies, evaluation_keys, train


def test_evaluation_keys_are_the_evolution_learners_keys() -> None:
    np.testing.assert_array_equal(
        np.asarray(evaluation_keys(1234, 5)), np.asarray(evolution_keys(1234, 5))
    )
    np.testing.assert_array_equal(
        np.asarray(evaluation_keys(7, 3)),
        np.asarray(jax.random.split(jax.random.PRNGKey(7), 3)),
    )


@dataclass(frozen=True)
class _NoConfig:
    """No settings."""


class _Scripted(Algorithm[Any]):
    """A test learner whose policy is a script over the step count kept in its carry:
    LEFT first, then RIGHT (``policy_params`` = how many LEFT steps) — it can only reach the
    goal if the carry is threaded through the episode."""

    name = "scripted-test"
    config_class = _NoConfig

    def init(self, key: Any, env_params: Any) -> Any:
        return {"left_steps": jnp.int32(1)}

    def update(self, state: Any) -> tuple[Any, Metrics]:
        raise NotImplementedError

    def policy_params(self, state: Any) -> Any:
        return state

    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        def act(obs: Any, key: Any, mask: Any, carry: Any) -> tuple[Any, Any]:
            action = jnp.where(carry < policy_params["left_steps"], LEFT, RIGHT)
            return jnp.full((obs.shape[0],), action, jnp.int32), carry + 1

        return act

    def init_carry(self) -> Any:
        return jnp.int32(0)


def test_a_recurrent_policy_gets_its_carry() -> None:
    env, params = make("corridor-v0", "team")
    algo = _Scripted(env)
    # seed 0: 1 LEFT step (stays on cell 0), then 4 RIGHT: 5 steps, 1 − 5 · 0.1 = 0.5;
    # seed 1: 3 LEFT steps, then 4 RIGHT: 7 steps, 0.3. Without the carry (always LEFT)
    # the agents never arrive: −0.1 · 20 = −2.
    policies = {"left_steps": jnp.array([1, 3], jnp.int32)}
    result = evaluate_policies(algo, params, policies, eval_seed=0, episodes=2)
    summary = result.summary()
    np.testing.assert_allclose(summary["return"], [0.5, 0.3], rtol=1e-6)
    assert summary["length"] == [5.0, 7.0]
    assert result.returns.shape == (2, 2, 2) and result.lengths.shape == (2, 2)
    assert summary["info"]["at_goal"] == [1.0, 1.0]
    assert summary["forbidden_actions"] == [0, 0]


def test_every_seed_and_method_plays_the_same_episodes() -> None:
    # the noisy bandit: an episode's reward noise comes from its evaluation key alone, so
    # whatever arm a method pulls, reward − the arm's mean is the same in that episode
    env, params = make("bandit-v0", "team")
    means = np.asarray(params.arm_means)  # (agents, arms)
    keys = evaluation_keys(99, 4)

    def noise_when_pulling(arm: int) -> np.ndarray:
        actor = stateless_actor(lambda s, ts, k: jnp.full((3,), arm, jnp.int32))
        returns = jax.vmap(lambda k: play_episode(env, params, actor, k))(keys).returns
        return np.asarray(returns) - means[:, arm]  # (episodes, agents)

    noise = np.stack([noise_when_pulling(arm) for arm in range(4)])
    np.testing.assert_allclose(noise, np.broadcast_to(noise[0], noise.shape), atol=1e-6)
    assert np.std(noise[0]) > 0.01  # there is noise to share

    result = train(corridor_a2c(env_id="bandit-v0", updates=2, chunk=2), progress=False)
    evaluation = evaluate_policies(
        result.algo, result.params, result.policies(), eval_seed=99, episodes=4
    )
    for seed in range(2):
        arms = np.asarray(_greedy_arms(result, seed))
        expected = means[np.arange(3), arms][None, :] + noise[0]
        np.testing.assert_allclose(evaluation.returns[seed], expected, rtol=1e-5, atol=1e-6)


def _greedy_arms(result: Any, seed: int) -> Any:
    """The arms seed ``seed``'s greedy policy pulls (the bandit's observation is constant)."""
    act = result.algo.make_policy(jax.tree_util.tree_map(lambda x: x[seed], result.policies()))
    obs = jnp.ones((result.env.num_agents, 1), jnp.float32)
    return act(obs, jax.random.PRNGKey(0), jnp.asarray(result.params.arm_mask), ())[0]


def test_greedy_and_stochastic_policies_and_same_key_same_result() -> None:
    result = train(corridor_a2c(updates=1, chunk=1), progress=False)
    args = (result.algo, result.params, result.policies())
    greedy = evaluate_policies(*args, eval_seed=3, episodes=6)
    sampled = evaluate_policies(*args, eval_seed=3, episodes=6, deterministic=False)
    again = evaluate_policies(*args, eval_seed=3, episodes=6, deterministic=False)
    assert greedy.deterministic and not sampled.deterministic
    np.testing.assert_array_equal(sampled.returns, again.returns)
    # an untrained greedy policy repeats one action per cell: every episode alike
    assert np.all(greedy.returns == greedy.returns[:, :1])
    # the sampling policy wanders: its episodes differ
    assert not np.all(sampled.lengths == sampled.lengths[:, :1])
    # the summary is the mean of the raw results
    summary = sampled.summary()
    np.testing.assert_allclose(summary["return"], sampled.returns.mean(axis=(1, 2)), rtol=1e-6)
    np.testing.assert_allclose(summary["length"], sampled.lengths.mean(axis=1), rtol=1e-6)
    np.testing.assert_allclose(
        summary["info"]["at_goal"], np.asarray(sampled.info.at_goal).mean(axis=(1, 2)), rtol=1e-6
    )
    assert summary["forbidden_actions"] == sampled.forbidden_actions.sum(axis=1).tolist()


def test_the_heuristic_plays_the_same_episodes() -> None:
    env, params = make("rover-v0", "paper-fig4", n_rovers=3, max_steps=8)
    heuristic = env_entry("rover-v0").heuristic
    assert heuristic is not None
    evaluation = evaluate_heuristic(env, params, heuristic, eval_seed=5, episodes=3)
    actor = stateless_actor(lambda state, ts, key: heuristic(env, state, params))
    direct = jax.vmap(lambda k: play_episode(env, params, actor, k))(evaluation_keys(5, 3))
    np.testing.assert_allclose(evaluation.returns[0], np.asarray(direct.returns), rtol=1e-6)
    np.testing.assert_allclose(
        evaluation.summary()["info"]["objective"],
        [float(np.mean(np.asarray(direct.info.objective)))],
        rtol=1e-6,
    )
    assert evaluation.score("objective").shape == (1,)

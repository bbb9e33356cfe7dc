"""REINFORCE: returns worked out by hand, the loss against a plain-NumPy reference, known
answers on the bandit (every baseline), the corridor and the point-to-goal task, masking, the
continuous policy's recorded draws, parameter sharing, jit == eager and config errors.

check_algorithm (tests/algos/test_conformance.py) covers vmap over seeds, same key → same
result, checkpoint + resume and the registered known answers' thresholds.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the toy environments)
from spacemarl.algos.api import algorithm_spec, make_algorithm
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.algos.reinforce import (
    CORRIDOR_CONFIG,
    POINT_GOAL_CONFIG,
    Reinforce,
    ReinforceConfig,
    batch_mean_baseline,
    episode_complete,
    monte_carlo_returns,
)
from spacemarl.core.registry import make

SEEDS = 3
EVAL_KEYS = jax.random.split(jax.random.PRNGKey(99), 16)


def _seed(tree: Any, i: int) -> Any:
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def _train(env_id: str, preset: str, config: dict[str, Any], n: int) -> dict[str, Any]:
    env, params = make(env_id, preset)
    algo = make_algorithm("reinforce", env, config)
    keys = jax.random.split(jax.random.PRNGKey(0), SEEDS)
    states, metrics = jax.jit(jax.vmap(lambda k: algo.run(algo.init(k, params), n)))(keys)
    return {"env": env, "params": params, "algo": algo, "states": states, "metrics": metrics}


# -- returns and baselines, by hand ---------------------------------------------------------
def test_returns_to_go_stop_at_episode_ends_and_bootstrap_nothing() -> None:
    rewards = jnp.array([1.0, 2.0, 3.0, 4.0])
    done = jnp.array([False, True, False, False])
    # γ = 0.5: G_1 = 2 (the episode ends), G_0 = 1 + 0.5·2 = 2; G_3 = 4 (window ends: no
    # bootstrap), G_2 = 3 + 0.5·4 = 5
    np.testing.assert_allclose(monte_carlo_returns(rewards, done, 0.5), [2.0, 2.0, 5.0, 4.0])
    np.testing.assert_array_equal(episode_complete(done), [True, True, False, False])
    # a team axis broadcasts from the left: (T, E=1, N=2), the second agent's rewards doubled
    team = jnp.stack([rewards, 2 * rewards], axis=-1)[:, None, :]
    got = monte_carlo_returns(team, done[:, None], 0.5)
    np.testing.assert_allclose(got[:, 0, 1], [4.0, 4.0, 10.0, 8.0])
    # γ = 1: plain sums to the episode's end
    np.testing.assert_allclose(monte_carlo_returns(rewards, done, 1.0), [3.0, 2.0, 7.0, 4.0])


def test_batch_mean_baseline_is_each_agents_mean_over_kept_steps() -> None:
    returns = jnp.array([[[1.0, 10.0]], [[3.0, 20.0]], [[8.0, 30.0]]])  # (T=3, E=1, N=2)
    weight = jnp.array([[[1.0, 1.0]], [[1.0, 0.0]], [[0.0, 1.0]]])
    # agent 0 keeps 1 and 3 (mean 2), agent 1 keeps 10 and 30 (mean 20)
    np.testing.assert_allclose(batch_mean_baseline(returns, weight), [2.0, 20.0])
    np.testing.assert_allclose(batch_mean_baseline(returns, jnp.zeros_like(weight)), [0.0, 0.0])


# -- the loss against a plain-NumPy reference ----------------------------------------------------
def _numpy_loss(rollout: Any, logits: np.ndarray, values: np.ndarray, cfg: ReinforceConfig) -> Any:
    """REINFORCE's loss terms from loops over the rollout (no JAX)."""
    rewards = np.asarray(rollout.rewards, np.float64)
    done = np.asarray(rollout.done)
    alive = np.asarray(rollout.alive)
    t_len, n_envs, n_agents = rewards.shape
    returns = np.zeros_like(rewards)
    complete = np.zeros(done.shape, bool)
    for e in range(n_envs):
        running, ended = np.zeros(n_agents), False
        for t in reversed(range(t_len)):
            if done[t, e]:
                running, ended = np.zeros(n_agents), True
            running = rewards[t, e] + cfg.gamma * running
            returns[t, e] = running
            complete[t, e] = ended
    keep = alive & (complete[..., None] if cfg.incomplete == "drop" else True)
    count = max(keep.sum(), 1)
    if cfg.baseline == "value":
        baseline = values
    elif cfg.baseline == "batch_mean":
        baseline = np.array([returns[..., i][keep[..., i]].mean() for i in range(n_agents)])
    else:
        baseline = np.zeros(n_agents)
    advantages = returns - baseline
    mask = np.asarray(rollout.action_mask)
    masked = np.where(mask, logits, -1e9)
    log_probs = masked - masked.max(-1, keepdims=True)
    log_probs -= np.log(np.exp(log_probs).sum(-1, keepdims=True))
    actions = np.asarray(rollout.actions)
    chosen = np.take_along_axis(log_probs, actions[..., None], -1)[..., 0]
    probs = np.exp(log_probs)
    entropy = -np.where(mask, probs * log_probs, 0.0).sum(-1)
    policy = -(chosen * advantages * keep).sum() / count
    value = ((returns - values) ** 2 * keep).sum() / count if cfg.baseline == "value" else 0.0
    return policy, value, (entropy * keep).sum() / count, keep.sum() / alive.sum()


@pytest.mark.parametrize(
    ("baseline", "incomplete"),
    [("none", "truncate"), ("batch_mean", "drop"), ("value", "truncate"), ("value", "drop")],
)
def test_loss_matches_numpy_reference(baseline: str, incomplete: str) -> None:
    env, params = make("corridor-v0", "team")
    cfg = ReinforceConfig(
        num_envs=3,
        rollout_length=7,
        hidden_sizes=(8,),
        baseline=baseline,
        incomplete=incomplete,
        gamma=0.9,
    )
    algo = Reinforce(env, cfg)
    state = algo.init(jax.random.PRNGKey(3), params)
    state, rollout = algo.collect(state)
    assert bool(jnp.any(rollout.done))  # the window holds episode ends and cut tails
    assert not bool(jnp.all(episode_complete(rollout.done)))
    total, terms = algo.loss(state.params, rollout)
    logits = np.asarray(algo.actor.apply(state.params["actor"], rollout.obs), np.float64)
    values = (
        np.asarray(algo.critic.apply(state.params["critic"], rollout.obs), np.float64)
        if algo.critic is not None
        else np.zeros(rollout.rewards.shape)
    )
    policy, value, entropy, used = _numpy_loss(rollout, logits, values, cfg)
    np.testing.assert_allclose(float(terms["policy_loss"]), policy, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(float(terms["value_loss"]), value, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(float(terms["entropy"]), entropy, rtol=1e-4)
    np.testing.assert_allclose(float(terms["used_fraction"]), used, rtol=1e-6)
    expected = policy + cfg.value_coef * value - cfg.entropy_coef * entropy
    np.testing.assert_allclose(float(total), expected, rtol=1e-4, atol=1e-6)
    if incomplete == "truncate":
        assert float(terms["used_fraction"]) == 1.0
    else:
        assert 0.0 < float(terms["used_fraction"]) < 1.0


def test_policy_term_reaches_the_actor_only() -> None:
    # the policy term holds the baseline constant: its gradient reaches the actor only, and the
    # value loss reaches the critic only
    env, params = make("corridor-v0", "team")
    algo = Reinforce(env, ReinforceConfig(num_envs=2, rollout_length=5, hidden_sizes=(8,)))
    algo_v = Reinforce(env, dataclasses.replace(algo.config, baseline="value", entropy_coef=0.0))
    state = algo_v.init(jax.random.PRNGKey(4), params)
    state, rollout = algo_v.collect(state)

    def policy_only(p: Any) -> Any:
        return algo_v.loss(p, rollout)[1]["policy_loss"]

    grads = jax.grad(policy_only)(state.params)
    assert all(
        float(jnp.max(jnp.abs(g))) == 0.0 for g in jax.tree_util.tree_leaves(grads["critic"])
    )
    assert any(float(jnp.max(jnp.abs(g))) > 0.0 for g in jax.tree_util.tree_leaves(grads["actor"]))
    assert "critic" not in algo.init(jax.random.PRNGKey(4), params).params


# -- known answers ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def corridor() -> dict[str, Any]:
    return _train("corridor-v0", "team", CORRIDOR_CONFIG, 200)


def test_corridor_greedy_return_is_optimal_every_seed(corridor: dict[str, Any]) -> None:
    env, params, algo = corridor["env"], corridor["params"], corridor["algo"]
    assert env.optimal_return(params) == pytest.approx(0.7)
    for i in range(SEEDS):
        result = evaluate(env, params, algo.policy(_seed(corridor["states"], i)), EVAL_KEYS)
        np.testing.assert_allclose(np.asarray(result.returns), 0.7, atol=1e-5)
        assert int(np.sum(result.forbidden_actions)) == 0
    metrics = corridor["metrics"]
    assert int(np.sum(metrics.learner.forbidden_actions)) == 0
    # entropy falls as the policy settles; training returns rise from the random policy's
    entropy = np.asarray(metrics.learner.entropy)
    assert np.all(entropy[:, -10:].mean(1) < 0.5 * entropy[:, :10].mean(1))
    returns = np.asarray(metrics.episodes.returns).mean(-1)
    assert np.all(returns[:, :5].mean(1) < 0.5) and np.all(returns[:, -10:].mean(1) > 0.65)


@pytest.mark.parametrize("baseline", ["none", "batch_mean", "value"])
def test_bandit_pulls_the_best_allowed_arm_with_every_baseline(baseline: str) -> None:
    config = {
        "num_envs": 16,
        "rollout_length": 4,
        "hidden_sizes": (16,),
        "learning_rate": 3e-3,
        "baseline": baseline,
        "share_parameters": True,
    }
    run = _train("bandit-v0", "masked", config, 150)
    env, params, algo = run["env"], run["params"], run["algo"]
    best = env.best_arms(params)
    np.testing.assert_array_equal(best, [2, 3])  # each agent's best arm (3 and 0) is masked
    obs = jnp.ones((env.num_agents, 1), jnp.float32)
    for i in range(SEEDS):
        actor = algo.policy_params(_seed(run["states"], i))
        actions, _ = algo.make_policy(actor)(obs, EVAL_KEYS[0], params.arm_mask, ())
        np.testing.assert_array_equal(np.asarray(actions), best)
        probs = np.asarray(algo.distribution(actor, obs, params.arm_mask).probs)
        assert np.all(probs[[0, 1], best] > 0.8)
        assert np.all(probs[~np.asarray(params.arm_mask)] == 0.0)
    assert int(np.sum(run["metrics"].learner.forbidden_actions)) == 0


@pytest.fixture(scope="module")
def point_goal() -> dict[str, Any]:
    return _train("point-goal-v0", "single", POINT_GOAL_CONFIG, 200)


def test_point_goal_greedy_policy_reaches_the_goal(point_goal: dict[str, Any]) -> None:
    env, params, algo = point_goal["env"], point_goal["params"], point_goal["algo"]
    keys = jax.random.split(jax.random.PRNGKey(4321), 16)  # check_algorithm's evaluation keys

    def still(obs: Any, key: Any, mask: Any, carry: Any) -> Any:
        return jnp.zeros((env.num_agents, 2)), carry

    def optimal(obs: Any, key: Any, mask: Any, carry: Any) -> Any:
        return jnp.clip(obs[:, 2:4] / params.speed, -1.0, 1.0), carry

    still_score = float(jnp.mean(evaluate(env, params, still, keys).returns))
    best = float(jnp.mean(evaluate(env, params, optimal, keys).returns))
    # the registered threshold: 80 % of the gap from standing still to the optimum
    threshold = algorithm_spec("reinforce").known_answers[1].threshold
    assert best == pytest.approx(-3.035, abs=1e-3) and still_score == pytest.approx(
        -11.714, abs=1e-3
    )
    assert threshold == pytest.approx(best + 0.2 * (still_score - best), abs=0.05)
    for i in range(SEEDS):
        result = evaluate(env, params, algo.policy(_seed(point_goal["states"], i)), keys)
        assert float(jnp.mean(result.returns)) >= threshold
        assert float(jnp.mean(result.returns)) <= best + 1e-4  # nothing beats the optimum


def test_continuous_actions_are_the_squashed_recorded_draws() -> None:
    env, params = make("point-goal-v0", "team")
    algo = Reinforce(env, ReinforceConfig(num_envs=4, rollout_length=6, hidden_sizes=(8,)))
    state = algo.init(jax.random.PRNGKey(5), params)
    _, rollout = algo.collect(state)
    u = rollout.extras  # (T, E, N, 2) pre-squash draws
    assert u.shape == (6, 4, env.num_agents, 2)
    np.testing.assert_allclose(np.asarray(rollout.actions), np.tanh(np.asarray(u)), atol=1e-6)
    assert float(jnp.max(jnp.abs(rollout.actions))) <= 1.0
    dist = algo.distribution(state.params["actor"], rollout.obs, rollout.action_mask)
    # away from the bounds the atanh inversion agrees with the exact pre-squash density
    inside = np.abs(np.asarray(u)).max(-1) < 3.0
    np.testing.assert_allclose(
        np.asarray(dist.log_prob(rollout.actions))[inside],
        np.asarray(dist.log_prob_pre_squash(u))[inside],
        rtol=1e-3,
        atol=1e-3,
    )
    greedy, _ = algo.make_policy(state.params["actor"])(
        rollout.obs[0, 0], jax.random.PRNGKey(0), rollout.action_mask[0, 0], ()
    )
    mean, _ = algo.actor.apply(state.params["actor"], rollout.obs[0, 0])
    np.testing.assert_allclose(np.asarray(greedy), np.tanh(np.asarray(mean)), atol=1e-6)


# -- sharing, jit, errors ---------------------------------------------------------------------
def test_per_agent_and_shared_networks() -> None:
    env, params = make("corridor-v0", "team")
    key = jax.random.PRNGKey(6)
    own = Reinforce(env, ReinforceConfig(hidden_sizes=(8,), baseline="value"))
    shared = Reinforce(env, ReinforceConfig(hidden_sizes=(8,), share_parameters=True))
    n, obs_dim = env.num_agents, own.obs_dim
    own_kernel = own.init(key, params).params["actor"]["params"]["Dense_0"]["kernel"]
    shared_kernel = shared.init(key, params).params["actor"]["params"]["Dense_0"]["kernel"]
    assert own_kernel.shape == (n, obs_dim, 8)  # one network per agent
    assert shared_kernel.shape == (obs_dim + n, 8)  # one network, a one-hot agent id appended
    critic = jax.tree_util.tree_leaves(own.init(key, params).params["critic"])
    assert critic and all(leaf.shape[0] == n for leaf in critic)  # one value network per agent


def test_update_jit_equals_eager() -> None:
    env, params = make("corridor-v0", "team")
    algo = Reinforce(env, ReinforceConfig(num_envs=2, rollout_length=3, hidden_sizes=(8,)))
    state = algo.init(jax.random.PRNGKey(7), params)
    eager = algo.update(state)
    jitted = jax.jit(algo.update)(state)
    for a, b in zip(
        jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted), strict=True
    ):
        a, b = np.asarray(a), np.asarray(b)
        if np.issubdtype(a.dtype, np.floating):
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
        else:
            np.testing.assert_array_equal(a, b)


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match="baseline"):
        ReinforceConfig(baseline="mean")
    with pytest.raises(ValueError, match="incomplete"):
        ReinforceConfig(incomplete="bootstrap")
    with pytest.raises(ValueError, match="rollout_length"):
        ReinforceConfig(rollout_length=0)
    with pytest.raises(ValueError, match="unknown config field"):
        make_algorithm("reinforce", make("corridor-v0", "team")[0], {"lambda": 0.9})

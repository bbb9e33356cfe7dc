"""A2C: known answers on the bandit and the corridor, masking, determinism, vmap, resume."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the toy environments)
from spacemarl.algos.a2c import A2C, A2CConfig
from spacemarl.algos.common.driver import run_chunked
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.core.params import field_docs
from spacemarl.core.registry import make
from spacemarl.storage import load_pytree, save_pytree

SEEDS = 3
EVAL_KEYS = jax.random.split(jax.random.PRNGKey(99), 4)

BANDIT_CONFIG = A2CConfig(
    num_envs=16,
    trunk_sizes=(16,),
    trunk_activations=("tanh",),
    learning_rate=3e-3,
    share_parameters=True,
)
BANDIT_UPDATES = 200

CORRIDOR_CONFIG = A2CConfig(
    num_envs=16,
    trunk_sizes=(32,),
    trunk_activations=("tanh",),
    learning_rate=3e-3,
    gae_lambda=0.95,
)
CORRIDOR_UPDATES = 400
CHUNK = 100


def _seed(tree: Any, i: int) -> Any:
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def _assert_trees(a: Any, b: Any, exact: bool) -> None:
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb, strict=True):
        x, y = np.asarray(x), np.asarray(y)
        if exact or not np.issubdtype(x.dtype, np.floating):
            np.testing.assert_array_equal(x, y)
        else:
            np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-4)


def _train_vmapped(env_id: str, preset: str, config: A2CConfig, n: int) -> dict[str, Any]:
    env, params = make(env_id, preset)
    algo = A2C(env, config)
    keys = jax.random.split(jax.random.PRNGKey(0), SEEDS)
    states, metrics = jax.jit(jax.vmap(lambda k: algo.run(algo.init(k, params), n)))(keys)
    evals = [evaluate(env, params, algo.policy(_seed(states, i)), EVAL_KEYS) for i in range(SEEDS)]
    return {
        "env": env,
        "params": params,
        "algo": algo,
        "run": jax.jit(algo.run, static_argnums=1),
        "keys": keys,
        "states": states,
        "metrics": metrics,
        "evals": evals,
    }


@pytest.fixture(scope="module")
def bandit() -> dict[str, Any]:
    return _train_vmapped("bandit-v0", "masked", BANDIT_CONFIG, BANDIT_UPDATES)


@pytest.fixture(scope="module")
def corridor() -> dict[str, Any]:
    return _train_vmapped("corridor-v0", "team", CORRIDOR_CONFIG, CORRIDOR_UPDATES)


@pytest.fixture(scope="module")
def chunked(corridor: dict[str, Any]) -> Any:
    """Each seed run on its own, in chunks of CHUNK updates (one compiled ``run``)."""
    algo, params, run = corridor["algo"], corridor["params"], corridor["run"]
    return [
        run_chunked(run, algo.init(key, params), CORRIDOR_UPDATES, CHUNK, progress=False)
        for key in corridor["keys"]
    ]


# -- known answers ---------------------------------------------------------------------------
def test_bandit_greedy_policy_pulls_best_allowed_arm_every_seed(bandit: dict[str, Any]) -> None:
    env, params, algo, states = bandit["env"], bandit["params"], bandit["algo"], bandit["states"]
    best = env.best_arms(params)
    np.testing.assert_array_equal(best, [2, 3])  # each agent's best arm (3 and 0) is masked
    obs = jnp.ones((env.num_agents, 1), jnp.float32)
    for i in range(SEEDS):
        state = _seed(states, i)
        act = algo.policy(state)
        actions, carry = act(obs, EVAL_KEYS[0], params.arm_mask, ())
        np.testing.assert_array_equal(np.asarray(actions), best)
        assert carry == ()
        logits, value = algo.network.apply(state.params, obs)
        probs = np.asarray(jax.nn.softmax(jnp.where(params.arm_mask, logits, -1e9)))
        assert np.all(probs[[0, 1], best] > 0.9)
        assert np.all(probs[~np.asarray(params.arm_mask)] == 0.0)
        np.testing.assert_allclose(np.asarray(value), 0.75, atol=0.1)


def test_corridor_greedy_return_is_optimal_every_seed(corridor: dict[str, Any]) -> None:
    env, params = corridor["env"], corridor["params"]
    optimum = env.optimal_return(params)
    assert optimum == pytest.approx(0.7)
    for result in corridor["evals"]:
        np.testing.assert_allclose(np.asarray(result.returns), optimum, atol=1e-5)
        np.testing.assert_array_equal(np.asarray(result.lengths), 3)
        assert int(np.sum(result.forbidden_actions)) == 0


def test_masked_actions_never_taken(bandit: dict[str, Any], corridor: dict[str, Any]) -> None:
    for run in (bandit, corridor):
        assert int(np.sum(run["metrics"].learner.forbidden_actions)) == 0
    assert int(np.sum(corridor["metrics"].episodes.finished, axis=1).min()) > 1000


def test_stochastic_policy_samples_the_masked_softmax(bandit: dict[str, Any]) -> None:
    env, params, algo = bandit["env"], bandit["params"], bandit["algo"]
    state = _seed(bandit["states"], 0)
    n = 20_000
    obs = jnp.ones((n, env.num_agents, 1), jnp.float32)
    mask = jnp.broadcast_to(params.arm_mask, (n, *params.arm_mask.shape))
    keys = jax.random.split(jax.random.PRNGKey(7), n)
    act = algo.make_policy(algo.policy_params(state), deterministic=False)
    actions = np.asarray(jax.jit(jax.vmap(lambda o, k, m: act(o, k, m, ())[0]))(obs, keys, mask))
    logits, _ = algo.network.apply(state.params, obs[0])
    probs = np.asarray(jax.nn.softmax(jnp.where(params.arm_mask, logits, -1e9)))
    for agent in range(env.num_agents):
        freq = np.bincount(actions[:, agent], minlength=probs.shape[-1]) / n
        # binomial std over 2e4 draws ≤ 0.0036
        np.testing.assert_allclose(freq, probs[agent], atol=0.015)
    assert np.all(np.asarray(params.arm_mask)[np.arange(env.num_agents), actions])


def test_entropy_falls_and_metrics_have_update_axis(corridor: dict[str, Any]) -> None:
    m = corridor["metrics"]
    assert m.episodes.returns.shape == (SEEDS, CORRIDOR_UPDATES, 2)
    # 16 environments × 5 steps per update
    np.testing.assert_array_equal(np.asarray(m.learner.env_steps[0, :2]), [80, 160])
    entropy = np.asarray(m.learner.entropy)
    # uniform over 3 actions at first (small policy head), and almost uniform is ln 3 ≈ 1.0986;
    # where the dash is masked (cell 2) the maximum is ln 2, so the team mean starts just below
    assert np.all(entropy[:, 0] > 0.95) and np.all(entropy[:, 0] <= np.log(3) + 1e-5)
    assert np.all(entropy[:, -1] < entropy[:, 0] - 0.3)
    np.testing.assert_allclose(np.asarray(m.episodes.returns[:, -20:]).mean(), 0.7, atol=0.05)


# -- contract --------------------------------------------------------------------------------
def test_vmapped_seeds_equal_individual_seeds(corridor: dict[str, Any], chunked: Any) -> None:
    for i, (state, metrics) in enumerate(chunked):
        _assert_trees(state, _seed(corridor["states"], i), exact=False)
        _assert_trees(metrics, _seed(corridor["metrics"], i), exact=False)


def test_same_key_same_result(corridor: dict[str, Any], chunked: Any) -> None:
    algo, params, key = corridor["algo"], corridor["params"], corridor["keys"][0]
    state, _ = run_chunked(
        corridor["run"], algo.init(key, params), CORRIDOR_UPDATES, CHUNK, progress=False
    )
    _assert_trees(state, chunked[0][0], exact=True)
    mine = np.asarray(jax.tree_util.tree_leaves(state.params)[0])
    other = np.asarray(jax.tree_util.tree_leaves(chunked[1][0].params)[0])
    assert not np.array_equal(mine, other)


def test_resume_is_bit_identical(corridor: dict[str, Any], chunked: Any, tmp_path: Path) -> None:
    algo, params, key = corridor["algo"], corridor["params"], corridor["keys"][0]
    run = corridor["run"]
    state, first = run_chunked(
        run, algo.init(key, params), CORRIDOR_UPDATES, CHUNK, progress=False, max_chunks=1
    )
    save_pytree(tmp_path / "a2c.msgpack", state)
    del state
    restored = load_pytree(tmp_path / "a2c.msgpack", algo.init(jax.random.PRNGKey(5), params))
    state, rest = run_chunked(run, restored, CORRIDOR_UPDATES, CHUNK, progress=False, start=CHUNK)
    full_state, full_metrics = chunked[0]
    _assert_trees(state, full_state, exact=True)
    merged = jax.tree_util.tree_map(lambda a, b: np.concatenate([a, b]), first, rest)
    _assert_trees(merged, full_metrics, exact=True)


def test_defaults_are_the_seed_network() -> None:
    cfg = A2CConfig()
    assert (cfg.trunk_sizes, cfg.trunk_activations) == ((1024, 512), ("relu", "tanh"))
    assert (cfg.learning_rate, cfg.gamma) == (3e-4, 0.99)
    env, _ = make("corridor-v0")
    algo = A2C(env, cfg)
    net = algo.network.init(jax.random.PRNGKey(0))
    shapes = [x.shape[1:] for x in jax.tree_util.tree_leaves(net)]  # leading axis: 1 agent
    # 5 → 1024 → 512, then a 3-logit policy head and a 1-unit value head
    assert sorted(shapes) == sorted(
        [(1024,), (5, 1024), (512,), (1024, 512), (3,), (512, 3), (1,), (512, 1)]
    )


def test_loss_terms_by_hand() -> None:
    """One agent, one env, rollout of 2 steps, no discounting cross-check of the loss terms."""
    env, params = make("corridor-v0")
    cfg = A2CConfig(num_envs=1, rollout_length=2, trunk_sizes=(4,), trunk_activations=("tanh",))
    algo = A2C(env, cfg)
    state = algo.init(jax.random.PRNGKey(0), params)
    _, rollout = algo.collect(state)
    total, (pg, vl, ent) = algo.loss(state.params, rollout)
    logits, values = algo.network.apply(state.params, rollout.obs)
    _, next_values = algo.network.apply(state.params, rollout.final_obs)
    r = np.asarray(rollout.rewards)[:, 0, 0]
    v = np.asarray(values)[:, 0, 0]
    nv = np.asarray(next_values)[:, 0, 0]
    g = cfg.gamma
    # λ = 1 and no episode end within 2 steps (the goal is 3 steps away):
    # A_1 = r_1 + γ V'_1 − V_1 and A_0 = r_0 + γ r_1 + γ² V'_1 − V_0
    adv = np.array([r[0] + g * r[1] + g * g * nv[1] - v[0], r[1] + g * nv[1] - v[1]])
    ret = adv + v
    logp_all = np.asarray(jax.nn.log_softmax(jnp.where(rollout.action_mask, logits, -1e9)))[:, 0, 0]
    a = np.asarray(rollout.actions)[:, 0, 0]
    logp = logp_all[np.arange(2), a]
    p = np.exp(logp_all)
    mask = np.asarray(rollout.action_mask)[:, 0, 0]
    entropy = -np.sum(np.where(mask, p * logp_all, 0.0), axis=-1)
    np.testing.assert_allclose(float(pg), -np.mean(logp * adv), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(vl), np.mean((ret - v) ** 2), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(ent), np.mean(entropy), rtol=1e-5)
    expected = float(pg) + 0.5 * float(vl) - 0.01 * float(ent)
    np.testing.assert_allclose(float(total), expected, rtol=1e-6)


# -- config validation -----------------------------------------------------------------------
BAD_VALUES: dict[str, Any] = {
    "num_envs": 0,
    "rollout_length": 0,
    "learning_rate": -1e-3,
    "gamma": 1.01,
    "gae_lambda": -0.1,
    "entropy_coef": -0.01,
    "value_coef": "half",
    "max_grad_norm": 0.0,
    "optimizer": "sgd",
    "normalize_advantages": 0,
    "trunk_sizes": (1024, -512),
    "trunk_activations": ("relu", "swish"),
    "share_parameters": "no",
    "agent_ids": 1.0,
}


def test_every_field_has_a_doc_and_a_bad_value() -> None:
    docs = field_docs(A2CConfig)
    assert set(docs) == set(BAD_VALUES)
    assert all(doc for doc, _, _ in docs.values())


@pytest.mark.parametrize("name", sorted(BAD_VALUES))
def test_bad_value_raises_naming_field(name: str) -> None:
    with pytest.raises(ValueError, match=rf"A2CConfig\.{name} = "):
        A2CConfig(**{name: BAD_VALUES[name]})


def test_trunk_lengths_must_match() -> None:
    with pytest.raises(ValueError, match="one entry per trunk layer"):
        A2CConfig(trunk_sizes=(64, 64, 64))

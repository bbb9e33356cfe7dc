"""DQN / IQL: known answers on the bandit and the corridor, masking, the ε-greedy policy,
determinism, vmap, resume, and the refusal of continuous actions."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the toy environments)
from spacemarl.algos.api import make_algorithm
from spacemarl.algos.common.driver import run_chunked
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.algos.dqn import DQN, DQNConfig
from spacemarl.core.params import field_docs
from spacemarl.core.registry import make
from spacemarl.storage import load_pytree, save_pytree

SEEDS = 3
EVAL_KEYS = jax.random.split(jax.random.PRNGKey(99), 4)

BANDIT_CONFIG = DQNConfig(
    num_envs=8,
    total_updates=300,
    buffer_capacity=1_000,
    batch_size=64,
    learning_starts=64,
    learning_rate=3e-3,
    epsilon_schedule="linear",
    epsilon_decay_updates=100,
    epsilon_end=0.05,
    target_update="soft",
    target_tau=0.05,
    hidden_sizes=(16,),
    share_parameters=True,
)
BANDIT_UPDATES = 300

CORRIDOR_CONFIG = DQNConfig(
    num_envs=8,
    total_updates=600,
    buffer_capacity=5_000,
    batch_size=64,
    learning_starts=64,
    epsilon_schedule="linear",
    epsilon_decay_updates=300,
    epsilon_end=0.05,
    target_update_period=50,
    double_dqn=True,
    hidden_sizes=(32,),
)
CORRIDOR_UPDATES = 600
CHUNK = 150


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


def _train_vmapped(env_id: str, preset: str, config: DQNConfig, n: int) -> dict[str, Any]:
    env, params = make(env_id, preset)
    algo = DQN(env, config)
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
    out = []
    for key in corridor["keys"]:
        state, metrics = run_chunked(
            run, algo.init(key, params), CORRIDOR_UPDATES, CHUNK, progress=False
        )
        out.append((state, metrics))
    return out


# -- known answers ---------------------------------------------------------------------------
def test_bandit_greedy_policy_pulls_best_allowed_arm_every_seed(bandit: dict[str, Any]) -> None:
    env, params, algo, states = bandit["env"], bandit["params"], bandit["algo"], bandit["states"]
    best = env.best_arms(params)
    np.testing.assert_array_equal(best, [2, 3])  # each agent's best arm (3 and 0) is masked
    obs = np.ones((env.num_agents, 1), np.float32)
    for i in range(SEEDS):
        act = algo.policy(_seed(states, i))
        actions, carry = act(obs, EVAL_KEYS[0], params.arm_mask, ())
        np.testing.assert_array_equal(np.asarray(actions), best)
        assert carry == ()
        # learnt values are close to the arm means of the allowed arms
        q = np.asarray(algo.network.apply(_seed(states, i).params, obs))
        np.testing.assert_allclose(q[[0, 1], best], [0.75, 0.75], atol=0.1)


def test_corridor_greedy_return_is_optimal_every_seed(corridor: dict[str, Any]) -> None:
    env, params = corridor["env"], corridor["params"]
    optimum = env.optimal_return(params)
    assert optimum == pytest.approx(0.7)
    assert env.optimal_return(params, use_mask=False) == pytest.approx(0.8)
    for result in corridor["evals"]:
        np.testing.assert_allclose(np.asarray(result.returns), optimum, atol=1e-5)
        np.testing.assert_array_equal(np.asarray(result.lengths), 3)
        assert int(np.sum(result.forbidden_actions)) == 0


def test_masked_actions_never_taken(bandit: dict[str, Any], corridor: dict[str, Any]) -> None:
    for run in (bandit, corridor):
        assert int(np.sum(run["metrics"].learner.forbidden_actions)) == 0
    # the corridor's forbidden dash was offered often enough for the check to mean something
    assert int(np.sum(corridor["metrics"].episodes.finished, axis=1).min()) > 100


def test_stochastic_policy_is_epsilon_greedy_at_epsilon_end(bandit: dict[str, Any]) -> None:
    env, params, algo = bandit["env"], bandit["params"], bandit["algo"]
    state = _seed(bandit["states"], 0)
    best = env.best_arms(params)
    n = 20_000
    obs = jnp.ones((n, env.num_agents, 1), jnp.float32)
    mask = jnp.broadcast_to(params.arm_mask, (n, *params.arm_mask.shape))
    keys = jax.random.split(jax.random.PRNGKey(7), n)
    act = algo.make_policy(algo.policy_params(state), deterministic=False)
    actions = np.asarray(jax.jit(jax.vmap(lambda o, k, m: act(o, k, m, ())[0]))(obs, keys, mask))
    assert np.all(np.asarray(params.arm_mask)[np.arange(env.num_agents), actions])
    # explore with ε = epsilon_end = 0.05, uniformly over the 3 allowed arms: another arm than
    # the greedy one with probability 0.05 · 2/3 ≈ 0.0333 (binomial std over 2e4 ≈ 0.0013)
    off_greedy = np.mean(actions != best[None, :], axis=0)
    np.testing.assert_allclose(off_greedy, 0.05 * 2 / 3, atol=0.006)


def test_refuses_continuous_actions_naming_the_learner() -> None:
    env, _ = make("rover-v0")
    with pytest.raises(ValueError, match=r"dqn on rover .*continuous.*only in discrete"):
        make_algorithm("dqn", env)


def test_metrics_shapes_and_schedule(corridor: dict[str, Any]) -> None:
    m, learner = corridor["metrics"], corridor["metrics"].learner
    assert m.episodes.returns.shape == (SEEDS, CORRIDOR_UPDATES, 2)
    assert learner.loss.shape == (SEEDS, CORRIDOR_UPDATES)
    # 8 environments, one step each per update
    np.testing.assert_array_equal(np.asarray(learner.env_steps[0, :3]), [8, 16, 24])
    eps = np.asarray(learner.epsilon[0])
    assert eps[0] == pytest.approx(1.0)
    assert eps[-1] == pytest.approx(0.05)
    # no gradient step (so no ε decay) before learning_starts transitions are stored
    first = int(np.argmax(np.asarray(learner.buffer_size[0]) >= 64))
    assert np.all(np.asarray(learner.loss[0, :first]) == 0.0)
    np.testing.assert_array_equal(np.asarray(learner.gradient_steps[0, :first]), 0)
    np.testing.assert_array_equal(np.asarray(learner.buffer_size[0, :3]), [8, 16, 24])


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
    other = jax.tree_util.tree_leaves(chunked[1][0].params)[0]
    assert not np.array_equal(
        np.asarray(other), np.asarray(jax.tree_util.tree_leaves(state.params)[0])
    )


def test_resume_is_bit_identical(corridor: dict[str, Any], chunked: Any, tmp_path: Path) -> None:
    algo, params, key = corridor["algo"], corridor["params"], corridor["keys"][0]
    run = corridor["run"]
    state, first = run_chunked(
        run, algo.init(key, params), CORRIDOR_UPDATES, CHUNK, progress=False, max_chunks=2
    )
    save_pytree(tmp_path / "dqn.msgpack", state)
    del state
    template = algo.init(jax.random.PRNGKey(123), params)
    restored = load_pytree(tmp_path / "dqn.msgpack", template)
    state, rest = run_chunked(
        run, restored, CORRIDOR_UPDATES, CHUNK, progress=False, start=2 * CHUNK
    )
    full_state, full_metrics = chunked[0]
    _assert_trees(state, full_state, exact=True)
    merged = jax.tree_util.tree_map(lambda a, b: np.concatenate([a, b]), first, rest)
    _assert_trees(merged, full_metrics, exact=True)


def test_buffer_sized_to_the_run_and_memory_refusal() -> None:
    env, _ = make("corridor-v0")
    algo = DQN(env, DQNConfig(num_envs=4, total_updates=100, steps_per_update=2))
    assert algo.capacity == 4 * 100 * 2  # < the seed's 1e6
    per_item = 2 * 5 * 4 + 4 + 4 + 3 + 1 + 1  # obs + next_obs float32, action, reward, mask…
    assert algo.memory_bytes() == per_item * 800
    assert algo.memory_bytes(n_seeds=10) == per_item * 8000
    big = DQN(env, DQNConfig(total_updates=10**9, buffer_capacity=10**9))  # 53 B × 1e9
    with pytest.raises(MemoryError, match=r"needs about 49\.4 GiB but only 1\.0 GiB"):
        big.check_memory(n_seeds=1, available=2**30)


def test_defaults_follow_seed_table_3_1() -> None:
    cfg = DQNConfig()
    assert (cfg.buffer_capacity, cfg.batch_size, cfg.gamma, cfg.learning_rate) == (
        1_000_000,
        512,
        0.99,
        1e-3,
    )
    assert (cfg.epsilon_start, cfg.epsilon_decay, cfg.epsilon_end) == (1.0, 0.999, 0.15)
    assert (cfg.target_update, cfg.target_update_period, cfg.hidden_sizes) == (
        "hard",
        10,
        (256, 256),
    )
    env, _ = make("corridor-v0")
    algo = DQN(env, cfg)
    # 1.0 · 0.999^k reaches 0.15 after ln(0.15)/ln(0.999) ≈ 1896 gradient steps (SPEC §6)
    assert float(algo.epsilon(jax.numpy.int32(1000))) == pytest.approx(0.999**1000, rel=1e-4)
    assert float(algo.epsilon(jax.numpy.int32(1895))) > 0.15
    assert float(algo.epsilon(jax.numpy.int32(1897))) == pytest.approx(0.15)


# -- config validation -----------------------------------------------------------------------
BAD_VALUES: dict[str, Any] = {
    "num_envs": 0,
    "steps_per_update": 1.5,
    "total_updates": 0,
    "buffer_capacity": -1,
    "batch_size": 0,
    "learning_starts": 0,
    "learning_rate": 0.0,
    "gamma": 1.5,
    "epsilon_start": -0.1,
    "epsilon_end": 2.0,
    "epsilon_schedule": "cosine",
    "epsilon_decay": 0.0,
    "epsilon_decay_updates": 0,
    "target_update": "sometimes",
    "target_update_period": 0,
    "target_tau": 1.5,
    "double_dqn": 1,
    "loss": "l1",
    "max_grad_norm": -1.0,
    "hidden_sizes": (64, 0),
    "activation": "gelu",
    "share_parameters": "yes",
    "agent_ids": None,
}


def test_every_field_has_a_doc_and_a_bad_value() -> None:
    docs = field_docs(DQNConfig)
    assert set(docs) == set(BAD_VALUES)
    assert all(doc for doc, _, _ in docs.values())


@pytest.mark.parametrize("name", sorted(BAD_VALUES))
def test_bad_value_raises_naming_field(name: str) -> None:
    with pytest.raises(ValueError, match=rf"DQNConfig\.{name} = "):
        DQNConfig(**{name: BAD_VALUES[name]})


def test_cross_field_checks_and_empty_tuple() -> None:
    with pytest.raises(ValueError, match="epsilon_end"):
        DQNConfig(epsilon_start=0.1, epsilon_end=0.2)
    with pytest.raises(ValueError, match=r"hidden_sizes = \(\) must be a non-empty tuple"):
        DQNConfig(hidden_sizes=())
    with pytest.raises(ValueError, match=r"out of range; allowed \[0, 1\]"):
        DQNConfig(gamma=-0.5)

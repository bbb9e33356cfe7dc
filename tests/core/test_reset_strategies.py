"""Reset strategies (``spacemarl.core.reset``): the contract under each, for every registered
environment, and what each strategy computes."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import EpisodeStatistics, check_env, make, registered, sample_actions
from spacemarl.core.check import check_reset_strategy
from spacemarl.core.reset import POOL_SALT, BatchedEnv

# short episodes keep the sweep quick (as tests/envs/test_all_envs.py does)
SMALL: dict[str, dict[str, Any]] = {
    "rover-v0": {"max_steps": 5},
    "eos-v0": {"max_steps": 12, "segment_length": 20},
    "push-v0": {"max_steps": 8},
    "ship-tracking-v0": {"max_steps": 8},
    "scouts-v0": {"episode_ticks": 8},
}
IDS = [entry.env_id for entry in registered()]


@pytest.mark.parametrize("strategy", ["optimistic", "per-episode"])
@pytest.mark.parametrize("env_id", IDS)
def test_check_reset_strategy_every_registered_env(env_id: str, strategy: str) -> None:
    env, params = make(env_id, None, **SMALL.get(env_id, {}))
    assert env.max_steps <= 40, f"{env_id}: add a short time limit to SMALL (test budget)"
    check_reset_strategy(env, params, strategy, batch=2)


def _rollout(batched: BatchedEnv, params: Any, key: jax.Array, steps: int) -> Any:
    env = batched.env
    state, ts = batched.reset(key, params)

    def body(carry: Any, k: jax.Array) -> tuple[Any, Any]:
        state, ts = carry
        k_act, k_step = jax.random.split(k)
        actions = jax.vmap(lambda kk, t: sample_actions(env, kk, t, params))(
            jax.random.split(k_act, batched.num_envs), ts
        )
        state, ts = batched.step(jax.random.split(k_step, batched.num_envs), state, actions, params)
        return (state, ts), (state.envs, ts)

    return jax.lax.scan(body, (state, ts), jax.random.split(key, steps))[1]


def _equal(a: Any, b: Any) -> bool:
    return all(
        np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True)
    )


@pytest.mark.parametrize(
    ("env_id", "overrides"),
    [("rover-v0", {"max_steps": 4, "reward": "difference"}), ("eos-v0", SMALL["eos-v0"])],
)
def test_per_episode_is_bit_identical_to_every_step(env_id: str, overrides: dict) -> None:
    env, params = make(env_id, None, **overrides)
    key = jax.random.PRNGKey(3)
    every = jax.jit(lambda k: _rollout(BatchedEnv(env, 4), params, k, 3 * env.max_steps))(key)
    per = jax.jit(
        lambda k: _rollout(BatchedEnv(env, 4, reset="per-episode"), params, k, 3 * env.max_steps)
    )(key)
    assert bool(np.asarray(every[1].done).any())
    assert _equal(every, per)


def test_every_step_is_vmap_of_step() -> None:
    env, params = make("rover-v0", None, max_steps=3)
    batched = BatchedEnv(env, 3)
    key = jax.random.PRNGKey(0)
    state, ts = batched.reset(key, params)
    want = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, 3), params)
    assert _equal((state.envs, ts), want)
    assert state.pool is None
    actions = jnp.zeros((3, env.num_agents, 2), jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    got = batched.step(keys, state, actions, params)
    assert _equal(
        (got[0].envs, got[1]),
        jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, state.envs, actions, params),
    )


def test_optimistic_takes_pool_entries_in_batch_order_and_redraws() -> None:
    # every rover episode lasts 2 steps: 4 environments end together at steps 2, 4, …; a pool
    # of 6 serves the first 4 endings, then is drawn again (2 leftovers discarded)
    env, params = make("rover-v0", None, max_steps=2)
    batched = BatchedEnv(env, 4, reset="optimistic", pool_size=6)
    key = jax.random.PRNGKey(5)
    state, _ = batched.reset(key, params)
    pool_key = jax.random.fold_in(key, POOL_SALT)
    draw1_next, draw1 = jax.random.split(pool_key)
    _, draw2 = jax.random.split(draw1_next)
    first = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(draw1, 6), params)
    second = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(draw2, 6), params)
    assert state.pool is not None
    assert _equal(state.pool.states, first[0])
    actions = jnp.zeros((4, env.num_agents, 2), jnp.float32)
    step = jax.jit(batched.step)
    for t in range(4):
        keys = jax.random.split(jax.random.PRNGKey(10 + t), 4)
        state, ts = step(keys, state, actions, params)
        assert state.pool is not None
        if t == 1:  # the first endings: entries 0..3 of the first draw
            assert _equal(state.envs, jax.tree_util.tree_map(lambda x: x[:4], first[0]))
            assert _equal(ts.obs, first[1].obs[:4])
            assert int(state.pool.cursor) == 4 and int(state.pool.draws) == 1
        if t == 3:  # 4 more endings do not fit the 2 left: a new draw, entries 0..3
            assert _equal(state.envs, jax.tree_util.tree_map(lambda x: x[:4], second[0]))
            assert int(state.pool.cursor) == 4 and int(state.pool.draws) == 2
        assert bool(np.all(np.asarray(ts.done))) == (t % 2 == 1)


def test_optimistic_plays_the_same_transitions_until_an_episode_ends() -> None:
    env, params = make("eos-v0", None, **SMALL["eos-v0"])
    key = jax.random.PRNGKey(2)
    every = jax.jit(lambda k: _rollout(BatchedEnv(env, 5), params, k, 30))(key)
    opt = jax.jit(lambda k: _rollout(BatchedEnv(env, 5, "optimistic"), params, k, 30))(key)
    done = np.asarray(every[1].done)
    first_end = done.argmax(axis=0)  # per environment
    assert done.any(axis=0).all()
    for b in range(5):
        upto = int(first_end[b]) + 1  # the ending step's reward/final_obs still agree
        assert np.array_equal(
            np.asarray(every[1].reward)[:upto, b], np.asarray(opt[1].reward)[:upto, b]
        )
        assert np.array_equal(
            np.asarray(every[1].final_obs)[:upto, b], np.asarray(opt[1].final_obs)[:upto, b]
        )
    # after the endings the new episodes start elsewhere (the pool's keys, not the step's)
    assert not np.array_equal(np.asarray(every[0].targets), np.asarray(opt[0].targets))


def test_bad_settings_are_refused() -> None:
    env, _ = make("rover-v0", None)
    with pytest.raises(ValueError, match="reset = 'sometimes'"):
        BatchedEnv(env, 2, reset="sometimes")
    with pytest.raises(ValueError, match="pool_size = 1"):
        BatchedEnv(env, 2, reset="optimistic", pool_size=1)
    with pytest.raises(ValueError, match="only used by reset = 'optimistic'"):
        BatchedEnv(env, 2, pool_size=4)
    with pytest.raises(ValueError, match="num_envs = 0"):
        BatchedEnv(env, 0)
    with pytest.raises(ValueError, match="overrides step"):
        BatchedEnv(EpisodeStatistics(env), 2, reset="per-episode")
    BatchedEnv(EpisodeStatistics(env), 2)  # every-step is vmap(env.step): any environment


def test_check_env_runs_the_strategy_check() -> None:
    env, params = make("bandit-v0", None)
    check_env(env, params, batch=2, reset_strategy="optimistic")
    with pytest.raises(ValueError, match="reset = 'sometimes'"):
        check_env(env, params, batch=2, reset_strategy="sometimes")

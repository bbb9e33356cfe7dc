"""Shared learner pieces: chunked driver, NaN stop, checkpoints, rollouts."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl
from spacemarl.algos.common.driver import run_chunked
from spacemarl.algos.common.rollout import (
    observation_actor,
    play_episode,
    record_episode,
    run_episode,
    stateless_actor,
    team_act,
)
from spacemarl.envs.rover.env import RoverEnv
from spacemarl.envs.rover.heuristics import heuristic_policy
from spacemarl.storage import load_pytree, save_pytree


def _counter_run(state: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
    steps = state + jnp.arange(1, n + 1)
    return state + n, steps


def test_run_chunked_concatenates_chunks_and_calls_back() -> None:
    seen: list[int] = []
    state, metrics = run_chunked(
        _counter_run, jnp.int32(0), 7, 3, progress=False, on_chunk=lambda d, s, m: seen.append(d)
    )
    assert int(state) == 7
    np.testing.assert_array_equal(metrics, np.arange(1, 8))
    assert seen == [3, 6, 7]


def test_run_chunked_stops_on_nan_naming_the_metric() -> None:
    def bad(state: jax.Array, n: int) -> tuple[jax.Array, dict[str, jax.Array]]:
        return state, {"loss": jnp.full((n,), jnp.nan)}

    with pytest.raises(FloatingPointError, match="loss"):
        run_chunked(bad, jnp.int32(0), 4, 2, progress=False)


def test_run_chunked_rejects_bad_sizes() -> None:
    with pytest.raises(ValueError, match="chunk"):
        run_chunked(_counter_run, jnp.int32(0), 4, 0, progress=False)


def test_checkpoint_round_trip_is_exact(tmp_path: Path) -> None:
    env, params = spacemarl.make("rover-v0")
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    tree = {"state": state, "key": jax.random.PRNGKey(5), "step": jnp.int32(3)}
    path = save_pytree(tmp_path / "ckpt.msgpack", tree)
    assert not list(tmp_path.glob("*.tmp"))
    back = load_pytree(path, tree)
    for a, b in zip(jax.tree_util.tree_leaves(tree), jax.tree_util.tree_leaves(back), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_run_episode_sums_rewards_to_the_episodic_credit() -> None:
    env, params = spacemarl.make("rover-v0", reward="difference", max_steps=10)
    policy = lambda obs, key: jnp.tile(jnp.array([0.3, 1.0]), (env.num_agents, 1))  # noqa: E731
    result = jax.jit(lambda k: run_episode(env, params, policy, k))(jax.random.PRNGKey(0))
    assert int(result.length) == 10
    np.testing.assert_allclose(
        np.asarray(result.returns), np.asarray(result.info.credit), rtol=1e-5, atol=1e-6
    )
    states, steps = record_episode(env, params, team_act(policy), jax.random.PRNGKey(0))
    assert states.positions.shape == (11, env.num_agents, 2)
    np.testing.assert_allclose(
        float(steps.info.objective[-1]), float(result.info.objective), rtol=1e-6
    )


def test_heuristic_reaches_more_than_random_in_run_episode() -> None:
    env, params = spacemarl.make("rover-v0", reward="global")
    assert isinstance(env, RoverEnv)
    state, ts = env.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(env.step_env)
    for t in range(env.max_steps):
        state, ts = step(jax.random.PRNGKey(t), state, heuristic_policy(env, state, params), params)
    assert float(ts.info.objective) > 10.0  # most of the 12 small POIs and the big one


def _reference_episode(env, params, policy, key):
    """The literal rollout: ``env.step`` (with auto-reset) and masking after the end."""
    key_reset, key_run = jax.random.split(key)
    state, ts = env.reset(key_reset, params)
    returns, length, done, objective = np.zeros(env.num_agents), 0, False, None
    for k in jax.random.split(key_run, env.max_steps):
        k_act, k_step = jax.random.split(k)
        state, ts = env.step(k_step, state, policy(ts.obs, k_act), params)
        if not done:
            returns, length = returns + np.asarray(ts.reward), length + 1
            objective = float(ts.info.objective)
        done = done or bool(ts.done)
    return returns, length, objective


def test_run_episode_plays_the_episode_env_step_plays() -> None:
    """Skipping the auto-reset changes nothing: same keys, same episode, stochastic faults on."""
    env, params = spacemarl.make(
        "rover-v0",
        "random",
        reward="difference",
        max_steps=8,
        failure_prob=0.5,
        sensor_dropout=0.3,
        observation_noise=0.2,
    )

    def policy(obs: jax.Array, key: jax.Array) -> jax.Array:
        return jax.random.uniform(key, (env.num_agents, 2)) + 0.01 * obs[:, :2]

    key = jax.random.PRNGKey(3)
    result = jax.jit(lambda k: run_episode(env, params, policy, k))(key)
    returns, length, objective = _reference_episode(env, params, policy, key)
    assert int(result.length) == length == 8
    np.testing.assert_allclose(np.asarray(result.returns), returns, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(result.info.objective), objective, rtol=1e-6)
    _, steps = record_episode(env, params, team_act(policy), key)
    np.testing.assert_allclose(float(steps.info.objective[-1]), objective, rtol=1e-6)


def test_play_episode_threads_the_policy_carry() -> None:
    """A counting carry: the policy sees 0, 1, … and moves by it; the final reward reflects it."""
    env, params = spacemarl.make("rover-v0", reward="global", max_steps=6)

    def act(
        obs: jax.Array, key: jax.Array, mask: jax.Array, carry: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        speed = jnp.where(carry >= 3, 0.0, 1.0)  # stand still from the fourth step on
        return jnp.full((env.num_agents, 2), speed), carry + 1

    key = jax.random.PRNGKey(2)
    stepped = jax.jit(lambda k: play_episode(env, params, observation_actor(act), k, jnp.int32(0)))
    result = stepped(key)

    # the same episode with a carry-free policy that stops at the same step
    def scripted(state: Any, ts: Any, k: jax.Array) -> jax.Array:
        return jnp.full((env.num_agents, 2), jnp.where(state.time >= 3, 0.0, 1.0))

    reference = jax.jit(lambda k: play_episode(env, params, stateless_actor(scripted), k))(key)
    np.testing.assert_allclose(np.asarray(result.returns), np.asarray(reference.returns))
    states, _ = record_episode(env, params, act, key, jnp.int32(0))
    moves = np.linalg.norm(np.diff(np.asarray(states.positions), axis=0), axis=-1)
    assert np.all(moves[3:] == 0.0) and np.all(moves[:3] > 0.0)


def test_play_episode_ends_at_an_environments_own_truncation() -> None:
    """EOS ends an episode at its capture cap (a truncation before ``max_steps``)."""
    from spacemarl.envs.eos import make_eos
    from spacemarl.envs.eos.heuristics import heuristic_policy as eos_heuristic

    env, params = make_eos("single")
    actor = stateless_actor(lambda s, ts, kk: eos_heuristic(env, s, params))
    result = jax.jit(lambda k: play_episode(env, params, actor, k))(jax.random.PRNGKey(0))
    assert int(result.info.captured_total) == 200  # the cap: 20 × the initial memory
    assert 0 < int(result.length) < env.max_steps
    assert int(result.info.length) == int(result.length)
    assert int(result.forbidden) == 0

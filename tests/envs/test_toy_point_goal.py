"""point-goal-v0: conformance, dynamics by hand (clipping, walls), the exact optimal return
against a NumPy reference and against the optimal policy's episodes, random play below it."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import check_env
from spacemarl.core.registry import make, spec
from spacemarl.envs.toy.point_goal import PointGoalEnv, PointGoalState, make_point_goal

KEY = jax.random.PRNGKey(0)


@pytest.mark.parametrize("preset", ["single", "team"])
def test_check_env(preset: str) -> None:
    env, params = make("point-goal-v0", preset)
    check_env(env, params)


def _state(positions: list, goals: list) -> PointGoalState:
    return PointGoalState(
        positions=jnp.asarray(positions, jnp.float32),
        goals=jnp.asarray(goals, jnp.float32),
        time=jnp.int32(0),
    )


def test_dynamics_by_hand() -> None:
    env, params = make_point_goal("single")  # speed 0.2
    state = _state([[0.0, 0.0]], [[0.5, -0.1]])
    nxt, ts = env.step_env(KEY, state, jnp.array([[1.0, -1.0]]), params)
    np.testing.assert_allclose(np.asarray(nxt.positions), [[0.2, -0.2]], atol=1e-7)
    # offset to the goal (0.3, 0.1): reward −√0.1
    np.testing.assert_allclose(float(ts.reward[0]), -np.sqrt(0.1), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ts.obs), [[0.2, -0.2, 0.3, 0.1]], atol=1e-7)
    # actions are clipped to [−1, 1]: (5, 0) moves like (1, 0); positions stop at the wall
    wall = _state([[0.95, 0.0]], [[0.0, 0.0]])
    nxt, _ = env.step_env(KEY, wall, jnp.array([[5.0, 0.0]]), params)
    np.testing.assert_allclose(np.asarray(nxt.positions), [[1.0, 0.0]])
    assert not bool(ts.terminated)


def test_optimal_return_by_hand() -> None:
    # offset (0.5, 0.1) at speed 0.2, 3 steps: residuals (0.3, 0), (0.1, 0), (0, 0)
    env = PointGoalEnv(num_agents=1, max_steps=3)
    params = env.default_params()
    state = _state([[0.0, 0.0]], [[-0.5, 0.1]])
    np.testing.assert_allclose(np.asarray(env.optimal_return(state, params)), [-0.4], atol=1e-6)
    # from step 2 of 3 only one step remains: residual (0.3, 0)
    later = state.replace(time=jnp.int32(2))
    np.testing.assert_allclose(np.asarray(env.optimal_return(later, params)), [-0.3], atol=1e-6)


def reference_optimal_return(offset: np.ndarray, speed: float, steps: int) -> np.ndarray:
    """float64: move every axis toward the goal by at most ``speed`` per step, sum −distance."""
    left = np.abs(offset.astype(np.float64))
    total = np.zeros(offset.shape[0])
    for _ in range(steps):
        left = np.maximum(0.0, left - speed)
        total -= np.sqrt(np.sum(left**2, axis=-1))
    return total


def _play(
    env: PointGoalEnv, params: Any, policy: Any, key: jax.Array
) -> tuple[Any, jax.Array, jax.Array]:
    """The start state, the team's undiscounted return and the truncation flags of one
    episode."""
    key_reset, key_run = jax.random.split(key)
    state, _ = env.reset(key_reset, params)

    def body(carry: Any, k: jax.Array) -> tuple[Any, jax.Array]:
        s, total = carry
        s, ts = env.step_once(k, s, policy(env, s, params, k), params)
        return (s, total + ts.reward), ts.truncated

    (_, total), truncated = jax.lax.scan(
        body, (state, jnp.zeros(env.num_agents)), jax.random.split(key_run, env.max_steps)
    )
    return state, total, truncated


def test_the_optimal_policy_attains_the_optimal_return_and_random_play_does_not() -> None:
    env, params = make("point-goal-v0", "team")
    heuristic = spec("point-goal-v0").heuristic
    assert heuristic is not None
    keys = jax.random.split(KEY, 64)

    def optimal(e: Any, s: Any, p: Any, k: jax.Array) -> jax.Array:
        return heuristic(e, s, p)

    def random(e: Any, s: Any, p: Any, k: jax.Array) -> jax.Array:
        return jax.random.uniform(k, (e.num_agents, 2), minval=-1.0, maxval=1.0)

    starts, best, truncated = jax.jit(jax.vmap(lambda k: _play(env, params, optimal, k)))(keys)
    _, rand, _ = jax.jit(jax.vmap(lambda k: _play(env, params, random, k)))(keys)
    claimed = jax.vmap(lambda s: env.optimal_return(s, params))(starts)
    np.testing.assert_allclose(np.asarray(best), np.asarray(claimed), atol=1e-5)
    offset = np.asarray(starts.goals - starts.positions).reshape(-1, 2)
    want = reference_optimal_return(offset, float(params.speed), env.max_steps).reshape(64, 3)
    np.testing.assert_allclose(np.asarray(claimed), want, atol=1e-5)
    assert np.all(np.asarray(rand) <= np.asarray(claimed) + 1e-5)  # an upper bound
    assert float(jnp.mean(rand)) < float(jnp.mean(claimed)) - 1.0
    assert np.all(np.asarray(claimed) <= 0.0)
    # the episode is truncated exactly at its last step
    np.testing.assert_array_equal(np.asarray(truncated[0]), [False] * 9 + [True])


def test_global_state_and_errors() -> None:
    env, params = make_point_goal("team")
    state, ts = env.reset(KEY, params)
    row = np.concatenate([np.asarray(state.positions), np.asarray(state.goals)], axis=-1)
    np.testing.assert_allclose(np.asarray(ts.global_state), np.tile(row.reshape(1, -1), (3, 1)))
    np.testing.assert_allclose(np.asarray(env.team_state(ts.global_state, params)), row.ravel())
    with pytest.raises(ValueError, match=r"PointGoalParams.speed = 0.0 is out of range"):
        make_point_goal("single", speed=0.0)
    with pytest.raises(ValueError, match=r"point_goal: unknown setting 'goal'"):
        make_point_goal("single", goal=1.0)
    with pytest.raises(ValueError, match=r"PointGoalEnv.max_steps = 0"):
        make_point_goal("single", max_steps=0)

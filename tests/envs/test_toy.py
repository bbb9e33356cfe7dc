"""The known-answer toy environments: conformance, hand-checked dynamics, known optima."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import check_env
from spacemarl.core.registry import make
from spacemarl.envs.toy import BanditEnv, CorridorEnv, make_bandit, make_corridor
from spacemarl.envs.toy.corridor import DASH, LEFT, RIGHT


@pytest.mark.parametrize(
    ("env_id", "preset"),
    [
        ("bandit-v0", "single"),
        ("bandit-v0", "team"),
        ("bandit-v0", "masked"),
        ("corridor-v0", "default"),
        ("corridor-v0", "team"),
    ],
)
def test_check_env(env_id: str, preset: str) -> None:
    env, params = make(env_id, preset)
    check_env(env, params)


def test_bandit_known_answers() -> None:
    env, params = make_bandit("team")
    np.testing.assert_allclose(env.default_means()[0], [0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(env.best_arms(params), [3, 0, 1])
    env, params = make_bandit("masked")
    np.testing.assert_array_equal(env.best_arms(params), [2, 3])
    np.testing.assert_allclose(env.optimal_return(params), [0.75, 0.75])


def test_bandit_rewards_and_forbidden_arm() -> None:
    env, params = make_bandit("masked", reward_noise=0.0)
    state, ts = env.reset(jax.random.PRNGKey(0), params)
    np.testing.assert_array_equal(np.asarray(ts.action_mask[0]), [True, True, True, False])
    _, nxt = env.step(jax.random.PRNGKey(1), state, jnp.array([2, 0], jnp.int32), params)
    # agent 0 pulls its best allowed arm (0.75); agent 1 pulls its forbidden best arm: 0
    np.testing.assert_allclose(np.asarray(nxt.reward), [0.75, 0.0])
    assert bool(nxt.terminated) and not bool(nxt.truncated)
    np.testing.assert_array_equal(np.asarray(nxt.info.best_arm_pulled), [True, False])
    np.testing.assert_array_equal(np.asarray(nxt.info.forbidden_pulled), [False, True])


def test_corridor_dynamics_by_hand() -> None:
    env, params = make_corridor("default")
    state, ts = env.reset(jax.random.PRNGKey(0), params)
    np.testing.assert_array_equal(np.asarray(ts.obs[0]), [1, 0, 0, 0, 0])
    step = jax.jit(env.step_env)
    key = jax.random.PRNGKey(0)
    state, ts = step(key, state, jnp.array([DASH]), params)  # 0 → 2
    assert int(state.positions[0]) == 2 and float(ts.reward[0]) == pytest.approx(-0.1)
    np.testing.assert_array_equal(np.asarray(ts.action_mask[0]), [True, True, False])
    state, ts = step(key, state, jnp.array([DASH]), params)  # forbidden: stays on 2
    assert int(state.positions[0]) == 2 and bool(ts.info.forbidden_taken[0])
    state, ts = step(key, state, jnp.array([LEFT]), params)  # 2 → 1
    assert int(state.positions[0]) == 1
    state, ts = step(key, state, jnp.array([DASH]), params)  # 1 → 3
    state, ts = step(key, state, jnp.array([RIGHT]), params)  # 3 → 4, the goal
    assert int(state.positions[0]) == 4
    assert float(ts.reward[0]) == pytest.approx(0.9) and bool(ts.terminated)


def test_corridor_known_optimum_and_team_lanes() -> None:
    env, params = make_corridor("default")
    assert env.shortest_path(params) == 3 and env.shortest_path(params, use_mask=False) == 2
    assert env.optimal_return(params) == pytest.approx(0.7)
    longer, p2 = make_corridor("default", length=8, no_dash_cell=-1)
    assert longer.shortest_path(p2) == 4  # ceil(7 / 2)
    team, tp = make_corridor("team")
    state, _ = team.reset(jax.random.PRNGKey(0), tp)
    # agent 0 reaches the goal first and then earns nothing while agent 1 walks on
    for a0, a1, r0, r1 in [
        (DASH, RIGHT, -0.1, -0.1),
        (RIGHT, RIGHT, -0.1, -0.1),
        (DASH, RIGHT, 0.9, -0.1),
        (LEFT, RIGHT, 0.0, 0.9),
    ]:
        state, ts = team.step_env(jax.random.PRNGKey(0), state, jnp.array([a0, a1]), tp)
        np.testing.assert_allclose(np.asarray(ts.reward), [r0, r1], atol=1e-6)
    assert bool(ts.terminated)


def test_corridor_truncates_at_max_steps() -> None:
    env, params = make_corridor("default", max_steps=3)
    state, ts = env.reset(jax.random.PRNGKey(0), params)
    for _ in range(3):
        state, ts = env.step(jax.random.PRNGKey(0), state, jnp.array([LEFT]), params)
    assert bool(ts.truncated) and not bool(ts.terminated) and int(state.time) == 0


def test_bad_settings_raise() -> None:
    with pytest.raises(ValueError, match="no_dash_cell"):
        make_corridor("default", no_dash_cell=7)
    with pytest.raises(ValueError, match="step_cost"):
        make_corridor("default", step_cost=-1.0)
    with pytest.raises(ValueError, match="arm_means has shape"):
        make_bandit("single", arm_means=np.zeros((2, 4)))
    with pytest.raises(ValueError, match="forbids every arm"):
        make_bandit("single", arm_mask=np.zeros((1, 4), bool))
    with pytest.raises(ValueError, match="unknown setting"):
        make_corridor("default", width=3)
    with pytest.raises(ValueError, match="n_arms"):
        BanditEnv(n_arms=1)
    with pytest.raises(ValueError, match="length"):
        CorridorEnv(length=1)

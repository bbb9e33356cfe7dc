"""matrix-game-v0: conformance, payoffs by hand, the known optimum, why independent learners
miss it (row means against a uniform partner, pure equilibria), noise, N-agent payoffs."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import check_env
from spacemarl.core.registry import make, spec
from spacemarl.envs.toy.matrix_game import MatrixGameEnv, make_matrix_game

KEY = jax.random.PRNGKey(0)


@pytest.mark.parametrize("preset", ["climbing", "penalty"])
def test_check_env(preset: str) -> None:
    env, params = make("matrix-game-v0", preset)
    check_env(env, params)


def _pay(env: MatrixGameEnv, params, joint: tuple[int, ...]):  # type: ignore[no-untyped-def]
    state, _ = env.reset(KEY, params)
    return env.step(KEY, state, jnp.array(joint, jnp.int32), params)[1]


def test_climbing_payoffs_by_hand() -> None:
    env, params = make_matrix_game("climbing")
    for joint, value in [((0, 0), 11.0), ((0, 1), -30.0), ((1, 2), 6.0), ((2, 2), 5.0)]:
        ts = _pay(env, params, joint)
        np.testing.assert_array_equal(np.asarray(ts.reward), [value, value])  # a team reward
        assert bool(ts.terminated) and not bool(ts.truncated)
        assert bool(ts.info.optimal) == (joint == (0, 0))
        assert float(ts.info.payoff) == value


def test_known_optimum_and_what_independent_learners_see() -> None:
    env, params = make_matrix_game("climbing")
    assert env.optimal_return(params) == 11.0
    assert env.optimal_actions(params) == [(0, 0)]
    # against a uniform partner, row means for agent 0: (11 − 30 + 0) / 3, (−30 + 7 + 6) / 3,
    # (0 + 0 + 5) / 3; column means for agent 1 (the game is not symmetric): (11 − 30 + 0) / 3,
    # (−30 + 7 + 0) / 3, (0 + 6 + 5) / 3
    means = env.mean_payoff_vs_uniform(params)
    np.testing.assert_allclose(
        means, [[-19 / 3, -17 / 3, 5 / 3], [-19 / 3, -23 / 3, 11 / 3]], rtol=1e-6
    )
    assert np.argmax(means, axis=1).tolist() == [2, 2]  # both drawn away from the optimum 0
    # (1, 1) = 7 is an equilibrium besides the optimum: a deviation alone only loses
    assert env.pure_equilibria(params) == [(0, 0), (1, 1)]
    penalty_env, penalty = make_matrix_game("penalty")
    assert penalty_env.optimal_return(penalty) == 10.0
    assert penalty_env.optimal_actions(penalty) == [(0, 0), (2, 2)]
    np.testing.assert_allclose(penalty_env.mean_payoff_vs_uniform(penalty)[0], [-30, 2 / 3, -30])
    assert penalty_env.pure_equilibria(penalty) == [(0, 0), (1, 1), (2, 2)]


def test_the_registered_heuristic_plays_the_optimum() -> None:
    env, params = make("matrix-game-v0", "penalty")
    state, _ = env.reset(KEY, params)
    actions = spec("matrix-game-v0").heuristic(env, state, params)  # type: ignore[misc]
    np.testing.assert_array_equal(np.asarray(actions), [0, 0])
    assert float(env.step(KEY, state, actions, params)[1].reward[0]) == 10.0


def test_noise_is_key_determined_and_centred() -> None:
    env, params = make_matrix_game("climbing", reward_noise=2.0)
    state, _ = env.reset(KEY, params)
    joint = jnp.array([1, 1], jnp.int32)
    keys = jax.random.split(KEY, 4000)
    rewards = jax.vmap(lambda k: env.step(k, state, joint, params)[1].reward)(keys)
    np.testing.assert_array_equal(np.asarray(rewards[:, 0]), np.asarray(rewards[:, 1]))
    assert float(jnp.mean(rewards)) == pytest.approx(7.0, abs=0.15)  # 3.5 σ / √4000 ≈ 0.11
    assert float(jnp.std(rewards[:, 0])) == pytest.approx(2.0, rel=0.05)
    again = env.step(keys[0], state, joint, params)[1].reward
    np.testing.assert_array_equal(np.asarray(again), np.asarray(rewards[0]))


def test_three_agents_and_errors() -> None:
    payoff = np.zeros((2, 2, 2), np.float32)
    payoff[1, 0, 1] = 3.0
    env, params = make_matrix_game("climbing", num_agents=3, n_actions=2, payoff=payoff)
    assert env.optimal_actions(params) == [(1, 0, 1)]
    assert float(_pay(env, params, (1, 0, 1)).reward[2]) == 3.0
    assert float(_pay(env, params, (1, 1, 1)).reward[2]) == 0.0
    check_env(env, params)
    with pytest.raises(ValueError, match=r"payoff has shape \(2, 2\); expected \(3, 3\)"):
        make_matrix_game("climbing", payoff=np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"pass a payoff of shape \(2, 2, 2\)"):
        make_matrix_game("climbing", num_agents=3, n_actions=2)
    with pytest.raises(ValueError, match=r"unknown setting 'noise'"):
        make_matrix_game("climbing", noise=1.0)
    with pytest.raises(ValueError, match=r"reward_noise = -1.0 is out of range"):
        make_matrix_game("climbing", reward_noise=-1.0)
    with pytest.raises(ValueError, match=r"unknown preset 'stag'"):
        make_matrix_game("stag")

"""posthumous-v0: conformance, episodes by hand (deaths, the late team reward, final_alive at
the end and after the auto-reset), observations, the known optimum and the uncredited return."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import check_env
from spacemarl.core.registry import make, spec
from spacemarl.envs.toy.posthumous import make_posthumous

KEY = jax.random.PRNGKey(0)


@pytest.mark.parametrize("preset", ["default", "team"])
def test_check_env(preset: str) -> None:
    env, params = make("posthumous-v0", preset)
    check_env(env, params)


def test_default_episode_by_hand() -> None:
    # agent 0 (the pioneer) decides 1 and dies; agent 1 survives and is paid 1 at step 3
    env, params = make_posthumous("default")
    state, ts = env.reset(KEY, params)
    np.testing.assert_array_equal(np.asarray(ts.alive), [True, True])
    # observation: step one-hot (4), own alive flag, decided, pending
    np.testing.assert_array_equal(np.asarray(ts.obs), [[1, 0, 0, 0, 1, 0, 0]] * 2)
    rewards, alive, final_alive = [], [], []
    for action in ([1, 0], [0, 1], [1, 1]):
        state, ts = env.step(KEY, state, jnp.array(action), params)
        rewards.append(np.asarray(ts.reward).tolist())
        alive.append(np.asarray(ts.alive).tolist())
        final_alive.append(np.asarray(ts.final_alive).tolist())
        if action == [1, 0]:
            # the pioneer is gone, the decision shows to everyone
            np.testing.assert_array_equal(
                np.asarray(ts.obs), [[0, 1, 0, 0, 0, 1, 1], [0, 1, 0, 0, 1, 1, 1]]
            )
    assert rewards == [[0, 0], [0, 0], [0, 1]]
    assert bool(ts.terminated) and float(ts.info.paid) == 1.0
    # the last step: final_alive is the ending episode's, alive the new episode's
    assert final_alive == [[False, True]] * 3
    assert alive == [[False, True], [False, True], [True, True]]
    assert int(state.time) == 0  # auto-reset


def test_team_preset_averages_the_pioneers_decisions() -> None:
    env, params = make_posthumous("team")  # 4 agents, pioneers 0 and 1, horizon 4
    state, _ = env.reset(KEY, params)
    total = np.zeros(4)
    for t in range(4):
        # pioneers decide 1 and 0 (mean 0.5); the survivors' actions never matter
        actions = jnp.array([1, 0, t % 2, 1 - t % 2])
        state, ts = env.step_once(KEY, state, actions, params)
        total += np.asarray(ts.reward)
    np.testing.assert_allclose(total, [0, 0, 0.5, 0.5])
    np.testing.assert_array_equal(np.asarray(ts.final_alive), [False, False, True, True])
    assert bool(ts.terminated)
    # the global state shows every agent's alive flag
    np.testing.assert_array_equal(
        np.asarray(ts.global_state[0]), [0, 0, 0, 0, 1, 0, 0, 1, 1, 1, 0.5]
    )


def test_known_answers_and_the_heuristic() -> None:
    env, params = make("posthumous-v0", "team")
    np.testing.assert_allclose(env.optimal_return(params), [0, 0, 1, 1])
    np.testing.assert_allclose(env.uncredited_return(params), [0, 0, 0.5, 0.5])
    heuristic = spec("posthumous-v0").heuristic
    assert heuristic is not None
    state, _ = env.reset(KEY, params)
    total = np.zeros(4)
    for _ in range(env.max_steps):
        state, ts = env.step_once(KEY, state, heuristic(env, state, params), params)
        total += np.asarray(ts.reward)
    np.testing.assert_allclose(total, env.optimal_return(params))
    # pioneers deciding uniformly at random: the survivors' mean return is mean(payoff)
    keys = jax.random.split(KEY, 4000)

    def random_episode(k: jax.Array) -> jax.Array:
        s, _ = env.reset(k, params)
        out = jnp.zeros(4)
        for kk in jax.random.split(k, env.max_steps):
            s, t = env.step_once(kk, s, jax.random.randint(kk, (4,), 0, 2), params)
            out = out + t.reward
        return out

    returns = jax.jit(jax.vmap(random_episode))(keys)
    np.testing.assert_allclose(
        np.asarray(returns.mean(axis=0)), env.uncredited_return(params), atol=0.02
    )


def test_three_decisions_and_errors() -> None:
    env, params = make_posthumous("default", n_actions=3)
    np.testing.assert_allclose(np.asarray(params.decision_payoff), [0.0, 0.5, 1.0])
    check_env(env, params)
    with pytest.raises(ValueError, match=r"PosthumousEnv.n_pioneers = 2 is out of range"):
        make_posthumous("default", n_pioneers=2)
    with pytest.raises(ValueError, match=r"PosthumousEnv.horizon = 1 is out of range"):
        make_posthumous("default", horizon=1)
    with pytest.raises(ValueError, match=r"decision_payoff has shape \(3,\); expected \(2,\)"):
        make_posthumous("default", decision_payoff=[0.0, 0.5, 1.0])
    with pytest.raises(ValueError, match=r"decision_payoff = \[2.0\] is out of range"):
        make_posthumous("default", decision_payoff=[0.0, 2.0])

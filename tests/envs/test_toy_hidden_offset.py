"""hidden-offset-v0: conformance, rewards and objective by hand, what the observation and the
global state hold, the optimal policy's return and objective, random actions' objective."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import check_env
from spacemarl.core.registry import make, spec
from spacemarl.envs.toy.hidden_offset import HiddenOffsetEnv, HiddenOffsetParams, make_hidden_offset

KEY = jax.random.PRNGKey(0)


def test_check_env() -> None:
    env, params = make("hidden-offset-v0")
    check_env(env, params)
    env, params = make("hidden-offset-v0", num_agents=3, n_cues=2, max_steps=2)
    check_env(env, params)


def test_episode_by_hand() -> None:
    env, params = make_hidden_offset(offset_scale=2.0)
    state, ts = env.reset(KEY, params)
    h = float(state.offset)
    assert -2.0 <= h <= 2.0 and float(ts.info.objective) == 0.0
    rights = [(True, True), (True, False), (False, False), (True, True)]
    total, shares = 0.0, []
    for t, (r0, r1) in enumerate(rights):
        cues = np.asarray(state.cues)
        wrong = (cues + 1) % env.n_cues
        actions = jnp.array([cues[0] if r0 else wrong[0], cues[1] if r1 else wrong[1]])
        state, ts = env.step_once(jax.random.PRNGKey(t + 1), state, actions, params)
        share = (r0 + r1) / 2
        shares.append(share)
        # every agent is paid the team's share of right actions plus the episode's offset
        np.testing.assert_allclose(np.asarray(ts.reward), [share + h] * 2, rtol=1e-6)
        assert float(ts.info.objective) == pytest.approx(np.mean(shares))
        assert bool(ts.terminated) == (t == 3) and not bool(ts.truncated)
        total += share + h
    # objective (1 + 0.5 + 0 + 1) / 4, the offset left out
    assert float(ts.info.objective) == pytest.approx(0.625)
    assert float(ts.info.offset) == pytest.approx(h)


def test_offset_is_in_the_global_state_only() -> None:
    env, params = make_hidden_offset()
    states = jax.vmap(lambda k: env.reset(k, params)[0])(jax.random.split(KEY, 64))
    obs = jax.vmap(env._obs)(states)  # (64, N, K + 1)
    rows = jax.vmap(env.global_state, in_axes=(0, None))(states, params)
    k, n = env.n_cues, env.num_agents
    assert obs.shape == (64, n, k + 1) and rows.shape == (64, n, k + 1 + n * k + 1)
    np.testing.assert_array_equal(np.asarray(rows[..., : k + 1]), np.asarray(obs))
    offsets = np.broadcast_to(np.asarray(states.offset)[:, None], (64, n))
    np.testing.assert_array_equal(np.asarray(rows[..., -1]), offsets)
    one_hots = np.asarray(jax.nn.one_hot(states.cues, k)).reshape(64, -1)
    np.testing.assert_array_equal(np.asarray(rows[:, 0, k + 1 : -1]), one_hots)
    # the offsets vary, the observations hold nothing of them: an observation's time entry
    # is 0 at reset and its cue part is a one-hot of the own cue
    assert float(np.std(np.asarray(states.offset))) > 1.0
    np.testing.assert_array_equal(np.asarray(obs[..., -1]), 0.0)
    np.testing.assert_array_equal(np.asarray(obs[..., :k].sum(-1)), 1.0)
    team = env.team_state(rows[0], params)
    np.testing.assert_array_equal(np.asarray(team), np.asarray(rows[0, 0, k:]))


def _episodes(env: HiddenOffsetEnv, params: HiddenOffsetParams, policy: str, n: int) -> tuple:
    def one(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        k_reset, k_run = jax.random.split(key)
        state, ts = env.reset(k_reset, params)
        best = env.optimal_return(state, params)

        def body(carry: tuple, k: jax.Array) -> tuple:
            state, ts, total = carry
            k_act, k_step = jax.random.split(k)
            random = jax.random.randint(k_act, (env.num_agents,), 0, env.n_cues)
            actions = state.cues if policy == "optimal" else random
            state, ts = env.step_once(k_step, state, actions, params)
            return (state, ts, total + ts.reward[0]), None

        (state, ts, total), _ = jax.lax.scan(
            body, (state, ts, jnp.float32(0.0)), jax.random.split(k_run, env.max_steps)
        )
        return total, best, ts.info.objective

    return jax.vmap(one)(jax.random.split(KEY, n))


def test_optimal_and_random_known_answers() -> None:
    env, params = make_hidden_offset()
    total, best, objective = _episodes(env, params, "optimal", 32)
    np.testing.assert_allclose(np.asarray(total), np.asarray(best), rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(objective), env.optimal_objective())
    _, _, objective = _episodes(env, params, "random", 2000)
    # mean of 8000 Bernoulli(1/3) shares: std ≈ 0.0053
    assert float(np.mean(np.asarray(objective))) == pytest.approx(env.random_objective(), abs=0.02)
    # the registry's heuristic is the optimal policy
    state, _ = env.reset(KEY, params)
    heuristic = spec("hidden-offset-v0").heuristic
    assert heuristic is not None
    np.testing.assert_array_equal(np.asarray(heuristic(env, state, params)), np.asarray(state.cues))


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="n_cues"):
        make_hidden_offset(n_cues=1)
    with pytest.raises(ValueError, match="offset_scale"):
        make_hidden_offset(offset_scale=-1.0)
    with pytest.raises(ValueError, match="unknown setting"):
        make_hidden_offset(offset=1.0)
    with pytest.raises(ValueError, match="preset"):
        make_hidden_offset("hard")

"""two-step-v0 (the QMIX paper's game): conformance, every trajectory by hand, the optimum, the
optimal joint Q-values, why an additive factorisation settles for 7, global and team state."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import check_env
from spacemarl.core.registry import make, spec
from spacemarl.envs.toy.two_step import ACTION_A, ACTION_B, make_two_step

KEY = jax.random.PRNGKey(0)
A, B = ACTION_A, ACTION_B


def test_check_env() -> None:
    env, params = make("two-step-v0")
    check_env(env, params)


def _episode(first: tuple[int, int], second: tuple[int, int]) -> tuple[list, list]:
    env, params = make_two_step()
    state, ts0 = env.reset(KEY, params)
    state, ts1 = env.step_once(KEY, state, jnp.array(first), params)
    _, ts2 = env.step_once(KEY, state, jnp.array(second), params)
    return [ts0, ts1, ts2], [float(ts1.reward[0]), float(ts2.reward[0])]


@pytest.mark.parametrize(
    ("first", "second", "payoff"),
    [
        # agent 0 picks A: state 2A pays 7 whatever is played (agent 1's first action is moot)
        ((A, A), (A, A), 7.0),
        ((A, B), (B, A), 7.0),
        ((A, B), (B, B), 7.0),
        # agent 0 picks B: state 2B pays 0 / 1 / 1 / 8
        ((B, A), (A, A), 0.0),
        ((B, B), (A, B), 1.0),
        ((B, A), (B, A), 1.0),
        ((B, B), (B, B), 8.0),
    ],
)
def test_every_trajectory_by_hand(first: tuple, second: tuple, payoff: float) -> None:
    steps, rewards = _episode(first, second)
    assert rewards == [0.0, payoff]
    ts0, ts1, ts2 = steps
    np.testing.assert_array_equal(np.asarray(ts0.obs), [[1, 0, 0]] * 2)  # state 1
    second_state = [0, 1, 0] if first[0] == A else [0, 0, 1]
    np.testing.assert_array_equal(np.asarray(ts1.obs), [second_state] * 2)
    assert not bool(ts1.terminated) and bool(ts2.terminated) and not bool(ts2.truncated)
    assert bool(ts2.info.chose_2b) == (first[0] == B)
    np.testing.assert_array_equal(np.asarray(ts2.reward), [payoff, payoff])


def test_optimum_and_optimal_q_values() -> None:
    env, params = make_two_step()
    assert env.optimal_return(params) == 8.0
    q = env.optimal_q_values(params, gamma=0.99)
    assert q.shape == (3, 2, 2)
    # state 1: A leads to 7, B to 8, discounted once; agent 1's action does not matter
    np.testing.assert_allclose(q[0], [[6.93, 6.93], [7.92, 7.92]], rtol=1e-6)
    np.testing.assert_allclose(q[1], 7.0)
    np.testing.assert_allclose(q[2], [[0, 1], [1, 8]])


def test_an_additive_factorisation_prefers_the_safe_state() -> None:
    # the least-squares fit Q(a0, a1) ≈ q0(a0) + q1(a1) of 2B's payoff under uniform
    # exploration is row mean + column mean − grand mean = [[−1.5, 2.5], [2.5, 6.5]]: its best
    # value 6.5 is below 2A's 7, so an additive learner sends agent 0 to 2A (VDN; the paper's
    # Table 2), while the true optimum is 8
    _, params = make_two_step()
    m = np.asarray(params.payoff_2b, np.float64)
    fit = m.mean(axis=1, keepdims=True) + m.mean(axis=0, keepdims=True) - m.mean()
    np.testing.assert_allclose(fit, [[-1.5, 2.5], [2.5, 6.5]])
    design = np.array([[1, 0, 1, 0], [1, 0, 0, 1], [0, 1, 1, 0], [0, 1, 0, 1]], np.float64)
    coef, *_ = np.linalg.lstsq(design, m.reshape(-1), rcond=None)
    np.testing.assert_allclose((design @ coef).reshape(2, 2), fit, atol=1e-12)
    assert fit.max() < np.asarray(params.payoff_2a).max() < m.max()


def test_heuristic_states_and_overrides() -> None:
    env, params = make("two-step-v0")
    heuristic = spec("two-step-v0").heuristic
    assert heuristic is not None
    state, ts = env.reset(KEY, params)
    total = 0.0
    for _ in range(2):
        state, ts = env.step_once(KEY, state, heuristic(env, state, params), params)
        total += float(ts.reward[0])
    assert total == 8.0
    # global state: the state's one-hot in every row; team state: one row
    np.testing.assert_array_equal(np.asarray(ts.global_state), [[0, 0, 1]] * 2)
    np.testing.assert_array_equal(np.asarray(env.team_state(ts.global_state, params)), [0, 0, 1])
    # a 2A worth 9 everywhere: the optimum and the heuristic move there
    env9, p9 = make_two_step(payoff_2a=np.full((2, 2), 9.0))
    assert env9.optimal_return(p9) == 9.0
    s9, _ = env9.reset(KEY, p9)
    np.testing.assert_array_equal(np.asarray(heuristic(env9, s9, p9)), [A, A])
    with pytest.raises(ValueError, match=r"payoff_2b must be a finite \(2, 2\) array"):
        make_two_step(payoff_2b=np.zeros(3))
    with pytest.raises(ValueError, match=r"two_step: unknown setting 'payoff'"):
        make_two_step(payoff=np.zeros((2, 2)))

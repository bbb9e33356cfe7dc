"""The shared policy-gradient loss terms against hand-worked values and a plain-NumPy
reference: clipped surrogate, clipped Huber value loss, masked averaging over alive agents,
entropy, ratio diagnostics and coefficient schedules."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.policy_gradient import (
    clipped_surrogate_loss,
    clipped_value_loss,
    coefficient_schedule,
    entropy_bonus,
    huber,
    masked_average,
    policy_gradient_loss,
    ratio_diagnostics,
)

RNG = np.random.default_rng(0)


# -- plain-NumPy references (float64) ------------------------------------------------------------
def np_masked_mean(x: np.ndarray, mask: np.ndarray) -> float:
    w = np.broadcast_to(mask.astype(np.float64), x.shape)
    return float((x * w).sum() / w.sum()) if w.sum() > 0 else 0.0


def np_surrogate(
    lp: np.ndarray, old: np.ndarray, adv: np.ndarray, eps: float, mask: np.ndarray
) -> float:
    ratio = np.exp(lp - old)
    obj = np.minimum(ratio * adv, np.clip(ratio, 1 - eps, 1 + eps) * adv)
    return -np_masked_mean(obj, mask)


def np_huber(x: np.ndarray, delta: float) -> np.ndarray:
    return np.where(np.abs(x) <= delta, 0.5 * x**2, delta * (np.abs(x) - 0.5 * delta))


def np_value_loss(
    v: np.ndarray,
    old: np.ndarray,
    ret: np.ndarray,
    eps: float,
    mask: np.ndarray,
    delta: float | None,
) -> float:
    clipped = old + np.clip(v - old, -eps, eps)
    err = (lambda x: 0.5 * x**2) if delta is None else (lambda x: np_huber(x, delta))
    return np_masked_mean(np.maximum(err(ret - v), err(ret - clipped)), mask)


# -- masked averaging ----------------------------------------------------------------------------
def test_masked_average_hand_worked() -> None:
    x = jnp.array([[1.0, 100.0], [3.0, 5.0]])
    alive = jnp.array([[True, False], [True, True]])
    # (1 + 3 + 5) / 3 = 3: the dead agent's 100 is left out, not averaged in as a zero
    assert float(masked_average(x, alive)) == pytest.approx(3.0)
    assert float(masked_average(x)) == pytest.approx(27.25)
    # float weights: (1·1 + 3·0.5) / 1.5
    assert float(masked_average(jnp.array([1.0, 3.0]), jnp.array([1.0, 0.5]))) == pytest.approx(
        2.5 / 1.5
    )
    # a per-sample mask broadcast over agents: (B,) → (B, N) is not NumPy broadcasting, so pass
    # (B, 1); the first row counts twice (two agents)
    assert float(masked_average(x, jnp.array([[True], [False]]))) == pytest.approx(50.5)


def test_masked_average_all_dead_is_zero_with_finite_gradient() -> None:
    x = jnp.array([2.0, -4.0])
    dead = jnp.zeros(2, bool)
    assert float(masked_average(x, dead)) == 0.0
    grad = jax.grad(lambda y: masked_average(y, dead))(x)
    np.testing.assert_array_equal(np.asarray(grad), np.zeros(2))


# -- clipped surrogate ---------------------------------------------------------------------------
def test_surrogate_hand_worked() -> None:
    eps = 0.2
    # ratios 1.5, 0.5, 1.1, 0.9 (log-ratios given), advantages +1, +1, −2, −2:
    #   ρ = 1.5, A = +1 → min(1.5, 1.2) = 1.2
    #   ρ = 0.5, A = +1 → min(0.5, 0.8) = 0.5
    #   ρ = 1.1, A = −2 → min(−2.2, −2.2) = −2.2
    #   ρ = 0.9, A = −2 → min(−1.8, −1.8) = −1.8
    # loss = −mean = −(1.2 + 0.5 − 2.2 − 1.8) / 4 = 0.575
    log_ratio = jnp.log(jnp.array([1.5, 0.5, 1.1, 0.9]))
    adv = jnp.array([1.0, 1.0, -2.0, -2.0])
    loss = clipped_surrogate_loss(log_ratio, jnp.zeros(4), adv, eps)
    assert float(loss) == pytest.approx(0.575, rel=1e-6)
    # only the first two with the last one dead: −(1.2 + 0.5 − 2.2) / 3
    alive = jnp.array([True, True, True, False])
    loss = clipped_surrogate_loss(log_ratio, jnp.zeros(4), adv, eps, alive)
    assert float(loss) == pytest.approx(0.5 / 3, rel=1e-5)


def test_surrogate_gradient_vanishes_where_the_clip_binds() -> None:
    eps = 0.2
    # ρ = 1.5 with A > 0 is clipped (no gradient); ρ = 0.5 with A > 0 is not (gradient
    # −ρ A / n = −0.5 / 2 with respect to log π)
    log_ratio = jnp.log(jnp.array([1.5, 0.5]))
    grad = jax.grad(lambda lp: clipped_surrogate_loss(lp, jnp.zeros(2), jnp.ones(2), eps))(
        log_ratio
    )
    np.testing.assert_allclose(np.asarray(grad), [0.0, -0.25], rtol=1e-6)
    # the old log-probabilities and the advantages are constants
    g_old = jax.grad(lambda o: clipped_surrogate_loss(log_ratio, o, jnp.ones(2), eps))(jnp.zeros(2))
    np.testing.assert_array_equal(np.asarray(g_old), np.zeros(2))


def test_surrogate_equals_numpy_reference() -> None:
    lp = RNG.normal(0, 0.3, (64, 3)).astype(np.float32)
    old = RNG.normal(0, 0.3, (64, 3)).astype(np.float32)
    adv = RNG.normal(0, 1.0, (64, 3)).astype(np.float32)
    mask = RNG.random((64, 3)) < 0.7
    got = clipped_surrogate_loss(
        jnp.asarray(lp), jnp.asarray(old), jnp.asarray(adv), 0.1, jnp.asarray(mask)
    )
    assert float(got) == pytest.approx(np_surrogate(lp, old, adv, 0.1, mask), rel=1e-5, abs=1e-6)


def test_surrogate_at_ratio_one_is_minus_the_mean_advantage() -> None:
    adv = jnp.array([0.3, -1.2, 2.0])
    lp = jnp.array([-0.5, -1.0, -2.0])
    assert float(clipped_surrogate_loss(lp, lp, adv, 0.2)) == pytest.approx(-1.1 / 3, rel=1e-6)


def test_policy_gradient_loss_hand_worked() -> None:
    lp = jnp.array([-1.0, -2.0, -3.0])
    adv = jnp.array([1.0, 2.0, 3.0])
    # −(−1 − 4 − 9) / 3 = 14 / 3; with the last one dead −(−1 − 4) / 2 = 2.5
    assert float(policy_gradient_loss(lp, adv)) == pytest.approx(14 / 3)
    assert float(policy_gradient_loss(lp, adv, jnp.array([1, 1, 0], bool))) == pytest.approx(2.5)
    grad = jax.grad(lambda a: policy_gradient_loss(lp, a))(adv)
    np.testing.assert_array_equal(np.asarray(grad), np.zeros(3))  # advantages are constants


# -- value loss ----------------------------------------------------------------------------------
def test_huber_hand_worked() -> None:
    # δ = 1: 0.5 → 0.125; −1 → 0.5 (the join); 3 → 1·(3 − 0.5) = 2.5
    np.testing.assert_allclose(
        np.asarray(huber(jnp.array([0.5, -1.0, 3.0]), 1.0)), [0.125, 0.5, 2.5], rtol=1e-6
    )
    # slope continuous at δ and equal to δ beyond it
    g = jax.grad(lambda x: jnp.sum(huber(x, 2.0)))(jnp.array([2.0, 5.0, -7.0]))
    np.testing.assert_allclose(np.asarray(g), [2.0, 2.0, -2.0])


def test_value_loss_hand_worked() -> None:
    # ε = 0.5, squared error. Sample 1: V_old 0, V 2, R 3 → V_clip 0.5;
    #   ½(3 − 2)² = 0.5, ½(3 − 0.5)² = 3.125 → max 3.125 (the clip keeps the worse one)
    # Sample 2: V_old 0, V 2, R 0 → V_clip 0.5; ½·4 = 2, ½·0.25 = 0.125 → max 2
    # mean = 2.5625
    v, old, ret = jnp.array([2.0, 2.0]), jnp.zeros(2), jnp.array([3.0, 0.0])
    loss = clipped_value_loss(v, old, ret, 0.5, huber_delta=None)
    assert float(loss) == pytest.approx(2.5625)
    # Huber δ = 1: sample 1: huber(1) = 0.5, huber(2.5) = 2.0 → 2.0; sample 2: huber(−2) = 1.5,
    # huber(−0.5) = 0.125 → 1.5; mean 1.75
    assert float(clipped_value_loss(v, old, ret, 0.5, huber_delta=1.0)) == pytest.approx(1.75)
    # gradient: sample 1 takes the clipped branch (constant in V) → 0; sample 2 the unclipped,
    # d/dV huber(0 − V) at V = 2 is +δ = 1, over 2 samples → 0.5
    grad = jax.grad(lambda x: clipped_value_loss(x, old, ret, 0.5, huber_delta=1.0))(v)
    np.testing.assert_allclose(np.asarray(grad), [0.0, 0.5])


def test_value_loss_unclipped_with_infinite_eps() -> None:
    v, old, ret = jnp.array([2.0, -1.0]), jnp.array([10.0, 10.0]), jnp.array([3.0, 1.0])
    # ½(1² + 2²) / 2 = 1.25, whatever V_old is
    loss = clipped_value_loss(v, old, ret, jnp.inf, huber_delta=None)
    assert float(loss) == pytest.approx(1.25)


@pytest.mark.parametrize("delta", [None, 10.0, 0.3])
def test_value_loss_equals_numpy_reference(delta: float | None) -> None:
    v = RNG.normal(0, 1, (32, 4)).astype(np.float32)
    old = v + RNG.normal(0, 0.5, (32, 4)).astype(np.float32)
    ret = RNG.normal(0, 2, (32, 4)).astype(np.float32)
    mask = RNG.random((32, 4)) < 0.6
    got = clipped_value_loss(
        jnp.asarray(v), jnp.asarray(old), jnp.asarray(ret), 0.2, jnp.asarray(mask), delta
    )
    want = np_value_loss(v, old, ret, 0.2, mask, delta)
    assert float(got) == pytest.approx(want, rel=1e-5)


def test_dead_agents_rows_are_left_out_of_every_loss() -> None:
    # the masked loss over (B, N) equals the unmasked loss over the alive entries alone, and
    # huge garbage in the dead rows changes nothing
    shape = (16, 3)
    alive = RNG.random(shape) < 0.6
    a, b, c = (RNG.normal(0, 1, shape).astype(np.float32) for _ in range(3))
    junk = np.where(alive, 0.0, 1e6).astype(np.float32)
    losses = (
        lambda x, y, z, m: clipped_surrogate_loss(x, y, z, 0.2, m),
        lambda x, y, z, m: clipped_value_loss(x, y, z, 0.2, m),
        lambda x, y, z, m: entropy_bonus(x, m),
    )
    for loss in losses:
        masked = float(loss(jnp.asarray(a), jnp.asarray(b), jnp.asarray(c), jnp.asarray(alive)))
        alone = float(
            loss(jnp.asarray(a[alive]), jnp.asarray(b[alive]), jnp.asarray(c[alive]), None)
        )
        garbage = float(
            loss(jnp.asarray(a + junk), jnp.asarray(b + junk), jnp.asarray(c - junk), alive)
        )
        assert masked == pytest.approx(alone, rel=1e-5)
        assert garbage == pytest.approx(masked, rel=1e-5)


def test_entropy_bonus_is_masked_mean() -> None:
    ent = jnp.array([[1.0, 9.0], [2.0, 3.0]])
    assert float(entropy_bonus(ent, jnp.array([[True, False], [True, True]]))) == pytest.approx(2.0)


# -- diagnostics and schedules -------------------------------------------------------------------
def test_ratio_diagnostics_hand_worked() -> None:
    # ρ = e^{0.5}, 1, e^{−0.1}: clipped (ε 0.2) only the first (|1.6487 − 1| > 0.2)
    log_ratio = jnp.array([0.5, 0.0, -0.1])
    kl, frac = ratio_diagnostics(log_ratio, jnp.zeros(3), 0.2)
    want_kl = np.mean(np.exp([0.5, 0.0, -0.1]) - 1 - np.array([0.5, 0.0, -0.1]))
    assert float(kl) == pytest.approx(want_kl, rel=1e-5)
    assert float(frac) == pytest.approx(1 / 3)
    assert float(kl) >= 0.0


def test_coefficient_schedule() -> None:
    assert float(coefficient_schedule(0.2, 50, 100)) == pytest.approx(0.2)
    assert float(coefficient_schedule(0.2, 0, 100, "linear")) == pytest.approx(0.2)
    assert float(coefficient_schedule(0.2, 25, 100, "linear")) == pytest.approx(0.15)
    assert float(coefficient_schedule(0.2, 50, 100, "linear", 0.5)) == pytest.approx(0.15)
    assert float(coefficient_schedule(0.2, 500, 100, "linear", 0.5)) == pytest.approx(0.1)
    # traced step (inside a scan) gives the same value
    assert float(jax.jit(lambda s: coefficient_schedule(1.0, s, 10, "linear"))(5)) == 0.5
    with pytest.raises(ValueError, match="schedule"):
        coefficient_schedule(0.2, 0, 100, "cosine")
    with pytest.raises(ValueError, match="final_fraction"):
        coefficient_schedule(0.2, 0, 100, "linear", 1.5)

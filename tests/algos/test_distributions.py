"""The tanh-squashed Gaussian against a float64 NumPy reference: log-densities (with the tanh
correction, stable far in the tails), finite-difference density checks against the analytic
CDF, samples' distribution, entropy estimate, mode, per-dimension Box bounds, errors. The
Gumbel-softmax (MADDPG's relaxed discrete actions): its argmax is the masked categorical, its
soft sample the tempered softmax of the noisy logits, straight-through one-hots with the soft
gradient, forbidden actions at probability 0; the logit regulariser."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.distributions import (
    TanhGaussian,
    gumbel_noise,
    gumbel_softmax,
    log_one_minus_tanh_sq,
    logit_penalty,
)
from spacemarl.core.spaces import Box

RNG = np.random.default_rng(0)
KEY = jax.random.PRNGKey(0)

# three dimensions with different boxes: [−1, 1], [0, 2], [−3, 5]
LOW = np.array([-1.0, 0.0, -3.0])
HIGH = np.array([1.0, 2.0, 5.0])


def reference_log_prob(u: np.ndarray, mean: np.ndarray, log_std: np.ndarray) -> np.ndarray:
    """float64 log-density of ``a = c + s · tanh(u)`` by the change of variables, written
    directly: log N(u; μ, σ) − log s − log(1 − tanh² u), summed over the last axis."""
    sigma = np.exp(log_std)
    gaussian = -0.5 * ((u - mean) / sigma) ** 2 - np.log(sigma) - 0.5 * np.log(2 * np.pi)
    jacobian = np.log((HIGH - LOW) / 2) + np.log(1.0 - np.tanh(u) ** 2)
    return np.sum(gaussian - jacobian, axis=-1)


def normal_cdf(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.vectorize(math.erf)(x / math.sqrt(2.0)))


def squashed_cdf(a: np.ndarray, mu: float, sigma: float, low: float, high: float) -> np.ndarray:
    """P(action ≤ a) in one dimension: the Gaussian CDF at the pre-image atanh((a − c) / s)."""
    c, s = (high + low) / 2, (high - low) / 2
    return normal_cdf((np.arctanh((a - c) / s) - mu) / sigma)


def test_log_prob_matches_the_numpy_reference() -> None:
    mean = RNG.normal(0.0, 1.0, size=(5, 3))
    log_std = RNG.uniform(-1.0, 0.5, size=(5, 3))
    u = RNG.normal(0.0, 1.5, size=(5, 3))
    dist = TanhGaussian.create(jnp.asarray(mean), jnp.asarray(log_std), LOW, HIGH)
    want = reference_log_prob(u, mean, log_std)
    got = np.asarray(dist.log_prob_pre_squash(jnp.asarray(u, jnp.float32)))
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    # from the action itself (atanh inverts the squash; |u| < 5 is well inside float32)
    actions = (HIGH + LOW) / 2 + (HIGH - LOW) / 2 * np.tanh(u)
    np.testing.assert_allclose(
        np.asarray(dist.log_prob(jnp.asarray(actions, jnp.float32))), want, rtol=1e-3, atol=1e-3
    )
    assert got.shape == (5,)


def test_density_is_the_derivative_of_the_analytic_cdf() -> None:
    # one dimension on [0, 2], μ 0.3, σ 0.7: p(a) = dF/da, checked by central differences
    mu, sigma, low, high = 0.3, 0.7, 0.0, 2.0
    dist = TanhGaussian.create(jnp.array([mu]), jnp.array([math.log(sigma)]), low, high)
    points = np.array([0.05, 0.4, 1.0, 1.5, 1.9])
    h = 1e-5
    finite_diff = (
        squashed_cdf(points + h, mu, sigma, low, high)
        - squashed_cdf(points - h, mu, sigma, low, high)
    ) / (2 * h)
    density = np.exp(np.asarray(dist.log_prob(jnp.asarray(points[:, None], jnp.float32))))
    np.testing.assert_allclose(density, finite_diff, rtol=1e-3)
    # and it integrates to 1 over the box (trapezoid on a fine grid)
    grid = np.linspace(low + 1e-6, high - 1e-6, 20001)
    pdf = np.exp(np.asarray(dist.log_prob(jnp.asarray(grid[:, None], jnp.float32))))
    assert float(np.sum((pdf[1:] + pdf[:-1]) / 2 * np.diff(grid))) == pytest.approx(1.0, abs=2e-3)


def test_samples_follow_the_squashed_distribution() -> None:
    mean, log_std = jnp.array([0.3, -1.0, 0.8]), jnp.array([math.log(0.7), 0.0, -0.5])
    dist = TanhGaussian.create(jnp.broadcast_to(mean, (20000, 3)), log_std, LOW, HIGH)
    a = np.asarray(dist.sample(KEY))
    assert a.shape == (20000, 3)
    assert np.all(a >= LOW) and np.all(a <= HIGH)
    # reparameterised: a = squash(μ + σ ε) with ε the standard normal draw of the key
    eps = np.asarray(jax.random.normal(KEY, (20000, 3)))
    want = (HIGH + LOW) / 2 + (HIGH - LOW) / 2 * np.tanh(np.asarray(mean) + np.exp(log_std) * eps)
    np.testing.assert_allclose(a, want, rtol=1e-5, atol=1e-5)
    # empirical CDF against the analytic one, dimension by dimension (±0.012 ≈ 3.5 σ at n = 2e4)
    for d in range(3):
        points = LOW[d] + (HIGH[d] - LOW[d]) * np.array([0.1, 0.3, 0.5, 0.7, 0.9])
        empirical = (a[:, d][:, None] <= points).mean(axis=0)
        sigma = float(np.exp(log_std[d]))
        analytic = squashed_cdf(points, float(mean[d]), sigma, LOW[d], HIGH[d])
        np.testing.assert_allclose(empirical, analytic, atol=0.012)
    # sample_and_log_prob: the same draw and its density
    b, logp = dist.sample_and_log_prob(KEY)
    np.testing.assert_array_equal(np.asarray(b), a)
    u = np.asarray(mean) + np.exp(np.asarray(log_std)) * eps
    np.testing.assert_allclose(
        np.asarray(logp)[:50],
        reference_log_prob(u, np.asarray(mean), np.asarray(log_std))[:50],
        rtol=1e-4,
        atol=1e-4,
    )


def test_tails_stay_finite_where_the_naive_form_is_minus_inf() -> None:
    u = jnp.array([-50.0, -20.0, -9.5, 0.0, 9.5, 20.0, 50.0])
    naive = jnp.log(1.0 - jnp.tanh(u) ** 2)
    assert np.isneginf(np.asarray(naive)[[0, 1, -2, -1]]).all()  # float32 tanh(20) == 1
    stable = np.asarray(log_one_minus_tanh_sq(u))
    # float64 reference: log sech² u = −2 log cosh u = −2 (|u| + log1p(e^{−2|u|}) − log 2)
    x = np.abs(np.asarray(u, np.float64))
    want = -2.0 * (x + np.log1p(np.exp(-2.0 * x)) - np.log(2.0))
    np.testing.assert_allclose(stable, want, rtol=1e-6, atol=1e-6)
    # the density far in the tail and its gradient are finite
    dist = TanhGaussian.create(jnp.zeros((1,)), jnp.zeros((1,)))
    value, grad = jax.value_and_grad(lambda v: dist.log_prob_pre_squash(v[None]))(30.0)
    assert np.isfinite(float(value)) and np.isfinite(float(grad))
    # an action exactly on a bound: clipped to 1 − eps, finite
    assert np.isfinite(float(dist.log_prob(jnp.array([1.0]))))


def test_entropy_estimate_and_its_closed_form_bound() -> None:
    # one dimension on [−1, 1], μ 0.5, σ 0.8; the entropy by quadrature over u:
    # H(a) = H(u) + E[log(1 − tanh² u)] (half-width 1)
    mu, sigma = 0.5, 0.8
    dist = TanhGaussian.create(jnp.array([mu]), jnp.array([math.log(sigma)]))
    u = np.linspace(mu - 10 * sigma, mu + 10 * sigma, 200001)
    pdf = np.exp(-0.5 * ((u - mu) / sigma) ** 2) / (sigma * np.sqrt(2 * np.pi))
    gaussian_h = 0.5 * np.log(2 * np.pi * np.e * sigma**2)
    h = gaussian_h + np.sum(pdf * np.log(1 - np.tanh(u) ** 2)) * (u[1] - u[0])
    keys = jax.random.split(KEY, 20000)
    estimates = np.asarray(jax.vmap(dist.entropy)(keys))
    assert float(estimates.mean()) == pytest.approx(h, abs=0.02)
    assert float(dist.gaussian_entropy()) == pytest.approx(gaussian_h, rel=1e-6)
    assert float(dist.gaussian_entropy()) >= h  # log half-width 0: the closed form bounds it


def test_mode_and_per_dimension_box_bounds() -> None:
    mean = jnp.array([[0.0, 0.5, -2.0]])
    box = Box(low=-3.0, high=5.0, shape=(3,))
    dist = TanhGaussian.for_box(mean, jnp.zeros(3), box)
    np.testing.assert_allclose(np.asarray(dist.mode()), 1.0 + 4.0 * np.tanh(np.asarray(mean)))
    per_dim = TanhGaussian.create(mean, jnp.zeros(3), LOW, HIGH)
    np.testing.assert_allclose(np.asarray(per_dim.centre[0]), [0.0, 1.0, 1.0])
    np.testing.assert_allclose(np.asarray(per_dim.half_width[0]), [1.0, 1.0, 4.0])
    np.testing.assert_allclose(
        np.asarray(per_dim.mode()[0]),
        [0.0, 1.0 + np.tanh(0.5), 1.0 + 4.0 * np.tanh(-2.0)],
        rtol=1e-6,
    )
    # jit == eager, and batched over a leading axis
    jitted = jax.jit(lambda m: TanhGaussian.create(m, jnp.zeros(3), LOW, HIGH).sample(KEY))(mean)
    np.testing.assert_allclose(np.asarray(jitted), np.asarray(per_dim.sample(KEY)), rtol=1e-6)


def test_bad_bounds_are_refused() -> None:
    with pytest.raises(ValueError, match=r"action bounds must be finite"):
        TanhGaussian.create(jnp.zeros(2), jnp.zeros(2), -np.inf, 1.0)
    with pytest.raises(ValueError, match=r"need low < high in every dimension"):
        TanhGaussian.create(jnp.zeros(2), jnp.zeros(2), np.array([0.0, 1.0]), 1.0)


# -- Gumbel-softmax ------------------------------------------------------------------------------

LOGITS = np.array([0.5, -1.0, 2.0, 0.0], np.float32)
MASK = np.array([True, True, False, True])


def test_gumbel_argmax_samples_the_masked_categorical() -> None:
    n = 40_000
    keys = jax.random.split(KEY, n)
    soft = jax.vmap(lambda k: gumbel_softmax(k, jnp.asarray(LOGITS), jnp.asarray(MASK), 0.5))(keys)
    counts = np.bincount(np.asarray(jnp.argmax(soft, -1)), minlength=4) / n
    allowed = np.where(MASK, np.exp(LOGITS.astype(np.float64)), 0.0)
    expected = allowed / allowed.sum()  # whatever the temperature
    assert counts[2] == 0.0
    # binomial standard error ≤ 0.0025 per entry at n = 40 000: 4 of them
    np.testing.assert_allclose(counts, expected, atol=0.01)


def test_gumbel_soft_sample_is_the_tempered_softmax_of_the_noisy_logits() -> None:
    key = jax.random.PRNGKey(3)
    temperature = 0.7
    soft = np.asarray(gumbel_softmax(key, jnp.asarray(LOGITS), jnp.asarray(MASK), temperature))
    g = np.asarray(gumbel_noise(key, LOGITS.shape), np.float64)
    z = np.where(MASK, (LOGITS + g) / temperature, -np.inf)
    reference = np.exp(z - z.max()) / np.exp(z - z.max()).sum()
    np.testing.assert_allclose(soft, reference, rtol=1e-5, atol=1e-7)
    assert soft[2] == 0.0 and abs(soft.sum() - 1.0) < 1e-6


def test_straight_through_is_one_hot_forward_with_the_soft_gradient() -> None:
    key = jax.random.PRNGKey(5)
    weights = jnp.array([1.0, -2.0, 3.0, 0.5])
    logits = jnp.asarray(LOGITS)
    mask = jnp.asarray(MASK)
    hard = gumbel_softmax(key, logits, mask, 1.0, hard=True)
    soft = gumbel_softmax(key, logits, mask, 1.0)
    assert set(np.asarray(hard).tolist()) <= {0.0, 1.0} and float(hard.sum()) == 1.0
    assert int(jnp.argmax(hard)) == int(jnp.argmax(soft))
    g_hard = jax.grad(lambda x: jnp.sum(weights * gumbel_softmax(key, x, mask, 1.0, True)))(logits)
    g_soft = jax.grad(lambda x: jnp.sum(weights * gumbel_softmax(key, x, mask, 1.0)))(logits)
    np.testing.assert_allclose(np.asarray(g_hard), np.asarray(g_soft), rtol=1e-5, atol=1e-7)
    assert float(g_soft[2]) == 0.0  # nothing flows to a forbidden action
    assert np.all(np.isfinite(np.asarray(g_soft)))


def test_gumbel_row_with_nothing_allowed_is_uniform_over_all_and_noise_is_finite() -> None:
    soft = gumbel_softmax(KEY, jnp.zeros((3, 4)), jnp.zeros((3, 4), bool))
    assert np.all(np.asarray(soft) > 0.0)
    np.testing.assert_allclose(np.asarray(soft.sum(-1)), 1.0, rtol=1e-6)
    g = np.asarray(gumbel_noise(KEY, (100_000,)))
    assert np.all(np.isfinite(g))
    # the standard Gumbel has mean γ ≈ 0.5772 and variance π²/6; standard error 0.004
    assert abs(g.mean() - 0.5772) < 0.02 and abs(g.var() - math.pi**2 / 6) < 0.05


def test_logit_penalty_is_the_mean_square() -> None:
    x = jnp.array([[1.0, -2.0], [3.0, 0.0]])
    assert float(logit_penalty(x)) == (1 + 4 + 9 + 0) / 4

"""make_optimizer: the learning-rate schedule's values inside the optimiser, the global-norm
clip against a NumPy Adam, RMSprop's settings, and clear errors."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from spacemarl.algos.common.optim import (
    global_norm,
    learning_rate_schedule,
    linear_decay,
    make_optimizer,
)


def _updates(opt: optax.GradientTransformation, grads: list[np.ndarray]) -> np.ndarray:
    """The update of every step for the gradient sequence ``grads`` (params never read)."""
    params = jnp.zeros_like(jnp.asarray(grads[0]))
    state = opt.init(params)
    out = []
    for g in grads:
        u, state = opt.update(jnp.asarray(g), state, params)
        out.append(np.asarray(u))
    return np.stack(out)


def numpy_adam(grads: list[np.ndarray], lrs: list[float], clip: float = math.inf) -> np.ndarray:
    """Adam (β₁ 0.9, β₂ 0.999, ε 1e-8, bias-corrected) after a global-norm clip, in float64."""
    m = np.zeros_like(grads[0], np.float64)
    v = np.zeros_like(grads[0], np.float64)
    out = []
    for t, (g, lr) in enumerate(zip(grads, lrs, strict=True), start=1):
        g = g.astype(np.float64)
        norm = np.sqrt(np.sum(g**2))
        if norm > clip:
            g = g * clip / norm
        m = 0.9 * m + 0.1 * g
        v = 0.999 * v + 0.001 * g**2
        m_hat, v_hat = m / (1 - 0.9**t), v / (1 - 0.999**t)
        out.append(-lr * m_hat / (np.sqrt(v_hat) + 1e-8))
    return np.stack(out)


def test_linear_schedule_values_inside_adam() -> None:
    # a constant gradient of 1: Adam's bias-corrected m̂ = 1 and v̂ = 1 at every step, so each
    # update is −lr_t / (1 + 1e-8) (up to float32 rounding of the bias corrections, ~1e-5):
    # the update sequence reads the schedule off directly.
    # lr 0.1 decaying to 0.1 · 0.2 = 0.02 over 4 steps: 0.1, 0.08, 0.06, 0.04, then 0.02 on
    opt = make_optimizer("adam", 0.1, lr_schedule="linear", decay_steps=4, final_lr_fraction=0.2)
    u = _updates(opt, [np.ones(1, np.float32)] * 7)[:, 0]
    np.testing.assert_allclose(-u, [0.1, 0.08, 0.06, 0.04, 0.02, 0.02, 0.02], rtol=1e-4)
    constant = _updates(make_optimizer("adam", 0.1), [np.ones(1, np.float32)] * 3)[:, 0]
    np.testing.assert_allclose(-constant, [0.1, 0.1, 0.1], rtol=1e-4)


def test_schedule_object_and_linear_decay() -> None:
    schedule = learning_rate_schedule(1e-3, "linear", decay_steps=10)
    assert callable(schedule)
    values = [float(schedule(s)) for s in (0, 5, 10, 20)]  # type: ignore[operator]
    np.testing.assert_allclose(values, [1e-3, 5e-4, 0.0, 0.0], atol=1e-10)
    assert learning_rate_schedule(3e-4) == 3e-4
    # MA-POCA-style annealing of a coefficient: 0.2 → 0.1 over 100 updates
    np.testing.assert_allclose(
        [float(linear_decay(0.2, 0.1, s, 100)) for s in (0, 25, 100, 150)],
        [0.2, 0.175, 0.1, 0.1],
        rtol=1e-6,
    )
    jitted = jax.jit(lambda s: linear_decay(0.2, 0.1, s, 100))(jnp.int32(50))
    assert float(jitted) == pytest.approx(0.15)


def test_global_norm_clip_against_numpy_adam() -> None:
    # Adam is scale-invariant step by step, so the clip shows across steps whose gradients
    # have different norms: 5 (clipped to 1: (0.6, 0.8)) then 0.5 (unchanged)
    grads = [np.array([3.0, 4.0], np.float32), np.array([0.3, -0.4], np.float32)]
    lrs = [0.01, 0.01]
    clipped = _updates(make_optimizer("adam", 0.01, max_grad_norm=1.0), grads)
    # float32 against float64: the clipped gradient's rounding shows at ~1e-5
    np.testing.assert_allclose(clipped, numpy_adam(grads, lrs, clip=1.0), rtol=1e-4)
    free = _updates(make_optimizer("adam", 0.01, max_grad_norm=math.inf), grads)
    np.testing.assert_allclose(free, numpy_adam(grads, lrs), rtol=1e-4)
    assert not np.allclose(clipped[1], free[1], rtol=1e-3)
    # inf: no clip element in the chain at all
    assert len(make_optimizer("adam", 0.01).init(jnp.zeros(2))) == 1
    assert len(make_optimizer("adam", 0.01, max_grad_norm=0.5).init(jnp.zeros(2))) == 2
    assert float(global_norm({"a": jnp.array([3.0]), "b": jnp.array([4.0])})) == 5.0


def test_rmsprop_settings() -> None:
    # RMSprop (decay 0.99, ε 1e-5 inside the root, optax's form), first step: v = 0.01 g²,
    # update = −lr g / √(v + ε)
    g = np.array([2.0, -0.5], np.float32)
    u = _updates(make_optimizer("rmsprop", 0.01), [g])[0]
    want = -0.01 * g / np.sqrt(0.01 * g.astype(np.float64) ** 2 + 1e-5)
    np.testing.assert_allclose(u, want, rtol=1e-5)


def test_bad_settings_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"make_optimizer.optimizer = 'sgd' is not allowed"):
        make_optimizer("sgd", 0.1)
    with pytest.raises(ValueError, match=r"lr_schedule 'linear' needs decay_steps"):
        make_optimizer("adam", 0.1, lr_schedule="linear")
    with pytest.raises(ValueError, match=r"make_optimizer.lr_schedule = 'cosine'"):
        make_optimizer("adam", 0.1, lr_schedule="cosine")
    with pytest.raises(ValueError, match=r"max_grad_norm = 0.0 must be > 0"):
        make_optimizer("adam", 0.1, max_grad_norm=0.0)
    with pytest.raises(ValueError, match=r"learning_rate = -0.1 must be > 0"):
        make_optimizer("adam", -0.1)
    with pytest.raises(ValueError, match=r"final_lr_fraction = 2"):
        make_optimizer("adam", 0.1, lr_schedule="linear", decay_steps=3, final_lr_fraction=2)
    with pytest.raises(ValueError, match=r"total_steps = 0"):
        linear_decay(1.0, 0.0, 0, 0)

"""Running mean / variance against np.mean / np.var over the concatenated batches, masks,
merging statistics kept apart, normalise ∘ denormalise, masked standardisation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.normalize import RunningMeanStd, masked_mean_std, standardize

RNG = np.random.default_rng(0)


def _batches(shape: tuple[int, ...]) -> list[np.ndarray]:
    # batches of different sizes and scales, far from zero mean (where naive sums lose digits)
    sizes = (5, 1, 17, 64)
    return [
        (RNG.normal(100.0 * (k + 1), 3.0 + k, size=(n, *shape))).astype(np.float32)
        for k, n in enumerate(sizes)
    ]


def test_hand_worked_two_batches() -> None:
    # {1, 2, 3} then {10}: mean 4, population variance (9 + 4 + 1 + 36) / 4 = 12.5
    stats = RunningMeanStd.create().update(jnp.array([1.0, 2.0, 3.0])).update(jnp.array([10.0]))
    assert float(stats.count) == 4.0
    assert float(stats.mean) == pytest.approx(4.0)
    assert float(stats.var) == pytest.approx(12.5)


def test_sequential_updates_equal_numpy_over_the_concatenation() -> None:
    batches = _batches((3,))
    stats = RunningMeanStd.create((3,))
    for b in batches:
        stats = stats.update(jnp.asarray(b))
    data = np.concatenate(batches).astype(np.float64)
    np.testing.assert_allclose(np.asarray(stats.mean), data.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(stats.var), data.var(axis=0), rtol=1e-4)
    assert float(stats.count) == len(data)


def test_leading_axes_are_batch_axes_and_scalars_work() -> None:
    # a (T, E, N) rollout of scalar values (returns) against one flat batch
    x = RNG.normal(5.0, 2.0, size=(4, 3, 2)).astype(np.float32)
    stats = RunningMeanStd.create().update(jnp.asarray(x))
    assert stats.mean.shape == ()
    np.testing.assert_allclose(float(stats.mean), x.astype(np.float64).mean(), rtol=1e-6)
    np.testing.assert_allclose(float(stats.var), x.astype(np.float64).var(), rtol=1e-5)


def test_masked_update_leaves_dead_agents_out() -> None:
    x = RNG.normal(0.0, 1.0, size=(6, 2)).astype(np.float32)  # (steps, agents), scalar stats
    alive = np.array([[1, 1], [1, 0], [1, 0], [0, 0], [1, 1], [1, 0]], bool)
    stats = RunningMeanStd.create().update(jnp.asarray(x), jnp.asarray(alive))
    kept = x[alive].astype(np.float64)
    assert float(stats.count) == alive.sum()
    np.testing.assert_allclose(float(stats.mean), kept.mean(), rtol=1e-5)
    np.testing.assert_allclose(float(stats.var), kept.var(), rtol=1e-5)
    # an all-dead batch changes nothing
    same = stats.update(jnp.asarray(x), jnp.zeros_like(jnp.asarray(alive)))
    for a, b in zip(jax.tree_util.tree_leaves(same), jax.tree_util.tree_leaves(stats), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_merging_statistics_kept_apart() -> None:
    # two sets of statistics (two seeds, two devices) combine to those of all the samples
    a, b = _batches((2,))[:2], _batches((2,))[2:]
    left, right = RunningMeanStd.create((2,)), RunningMeanStd.create((2,))
    for x in a:
        left = left.update(jnp.asarray(x))
    for x in b:
        right = right.update(jnp.asarray(x))
    both = left.combine(right)
    data = np.concatenate(a + b).astype(np.float64)
    np.testing.assert_allclose(np.asarray(both.mean), data.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(both.var), data.var(axis=0), rtol=1e-4)
    # merging is symmetric, and an empty set is the identity
    other = right.combine(left)
    np.testing.assert_allclose(np.asarray(other.mean), np.asarray(both.mean), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(other.var), np.asarray(both.var), rtol=1e-5)
    empty = left.combine(RunningMeanStd.create((2,)))
    np.testing.assert_array_equal(np.asarray(empty.mean), np.asarray(left.mean))
    np.testing.assert_array_equal(np.asarray(empty.var), np.asarray(left.var))


def test_one_sample_updates_are_welfords() -> None:
    x = RNG.normal(-7.0, 0.5, size=20).astype(np.float32)
    stats = RunningMeanStd.create()
    for v in x:
        stats = stats.update(jnp.asarray([v]))
    np.testing.assert_allclose(float(stats.mean), x.astype(np.float64).mean(), rtol=1e-6)
    np.testing.assert_allclose(float(stats.var), x.astype(np.float64).var(), rtol=1e-4)


def test_normalize_denormalize_and_jit() -> None:
    fresh = RunningMeanStd.create((2,))
    x = jnp.array([[3.0, -4.0]])
    # before any sample: mean 0, var 1, so (nearly) the identity
    np.testing.assert_allclose(np.asarray(fresh.normalize(x)), np.asarray(x), rtol=1e-7)
    stats = jax.jit(RunningMeanStd.update)(fresh, jnp.array([[0.0, 10.0], [4.0, 20.0]]))
    # means (2, 15), variances (4, 25): (3 − 2) / 2 = 0.5, (−4 − 15) / 5 = −3.8
    np.testing.assert_allclose(np.asarray(stats.normalize(x)), [[0.5, -3.8]], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(stats.normalize(x, clip=2.0)), [[0.5, -2.0]], rtol=1e-6)
    z = jnp.array([[0.3, -1.7], [2.0, 0.0]])
    np.testing.assert_allclose(
        np.asarray(stats.normalize(stats.denormalize(z))), np.asarray(z), rtol=1e-6
    )
    eager = fresh.update(jnp.array([[0.0, 10.0], [4.0, 20.0]]))
    np.testing.assert_allclose(np.asarray(eager.var), np.asarray(stats.var), rtol=1e-7)


def test_shape_mismatch_is_refused() -> None:
    with pytest.raises(ValueError, match=r"samples of shape \(4, 3\) do not end in .*\(2,\)"):
        RunningMeanStd.create((2,)).update(jnp.zeros((4, 3)))


def test_masked_standardize_ignores_dead_agents() -> None:
    adv = jnp.array([[1.0, 100.0], [3.0, -50.0], [5.0, 7.0]])
    alive = jnp.array([[True, False], [True, False], [True, True]])
    mean, std = masked_mean_std(adv, alive)
    kept = np.array([1.0, 3.0, 5.0, 7.0])  # mean 4, population std √5
    assert float(mean) == pytest.approx(4.0) and float(std) == pytest.approx(np.sqrt(5.0))
    out = np.asarray(standardize(adv, alive))
    np.testing.assert_allclose(out[np.asarray(alive)], (kept - 4.0) / np.sqrt(5.0), rtol=1e-6)
    # nothing alive: mean and std 0, no NaN
    mean0, std0 = masked_mean_std(adv, jnp.zeros_like(alive))
    assert float(mean0) == 0.0 and float(std0) == 0.0
    assert np.all(np.isfinite(np.asarray(standardize(adv, jnp.zeros_like(alive)))))

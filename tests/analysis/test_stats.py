"""Value tests for spacemarl.analysis.stats."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spacemarl.analysis.stats import (
    PairedDifference,
    bootstrap_ci,
    iqm,
    paired_difference,
    relative_improvement,
    running_average,
)

# --------------------------------------------------------------------------- #
# iqm
# --------------------------------------------------------------------------- #


def test_iqm_of_one_to_eight_is_mean_of_three_to_six() -> None:
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)
    assert iqm(np.arange(1, 9)) == pytest.approx(np.mean([3, 4, 5, 6]))


def test_iqm_trim_mean_semantics_for_size_five() -> None:
    # n = 5: floor(0.25 * 5) = 1 value cut from each end -> mean(2, 3, 4) = 3.
    assert iqm([1, 2, 3, 4, 100]) == pytest.approx(3.0)
    assert iqm([100, 3, 1, 4, 2]) == pytest.approx(3.0)  # order does not matter


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ([7.0], 7.0),  # n = 1: nothing cut
        ([1.0, 5.0], 3.0),  # n = 2: nothing cut
        ([1.0, 2.0, 30.0], 11.0),  # n = 3: floor(0.75) = 0, plain mean
        ([1.0, 2.0, 3.0, 50.0], 2.5),  # n = 4: cut 1 each end -> mean(2, 3)
        ([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 99.0], 3.0),  # n = 7: cut 1 -> mean(1..5)
        ([-50.0, 1, 2, 3, 4, 5, 6, 7, 8, 500.0], 4.5),  # n = 10: cut 2 -> mean(2..7)
    ],
)
def test_iqm_small_sizes_by_hand(values: list[float], expected: float) -> None:
    assert iqm(values) == pytest.approx(expected)


def test_iqm_along_axes() -> None:
    x = np.array([[1.0, 2.0, 3.0, 4.0], [10.0, 20.0, 30.0, 40.0]])
    np.testing.assert_allclose(iqm(x), [2.5, 25.0])  # axis=-1 default
    np.testing.assert_allclose(iqm(x, axis=1), [2.5, 25.0])
    np.testing.assert_allclose(iqm(x, axis=0), [5.5, 11.0, 16.5, 22.0])  # n = 2: mean
    # flattened: sorted [1,2,3,4,10,20,30,40], middle 4 -> mean(3, 4, 10, 20)
    assert iqm(x, axis=None) == pytest.approx(9.25)
    assert iqm(np.zeros((3, 5, 8)), axis=1).shape == (3, 8)


def test_iqm_matches_scipy_trim_mean() -> None:
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(1)
    for n in range(1, 30):
        x = rng.standard_cauchy(size=(n, 3))
        np.testing.assert_allclose(iqm(x, axis=0), stats.trim_mean(x, 0.25, axis=0))


def test_iqm_ignores_outliers() -> None:
    x = np.r_[np.full(8, 1.0), 1e9, -1e9]
    assert iqm(x) == pytest.approx(1.0)


# --------------------------------------------------------------------------- #
# bootstrap_ci
# --------------------------------------------------------------------------- #


def test_bootstrap_ci_contains_true_mean_and_narrows_with_n() -> None:
    rng = np.random.default_rng(123)
    sample = rng.normal(loc=3.0, scale=2.0, size=4000)
    low, high = bootstrap_ci(sample, np.mean)
    assert low < 3.0 < high
    assert low.shape == () and high.shape == ()
    # ~ 2 * 1.96 * sigma / sqrt(n) = 0.124
    assert 0.09 < high - low < 0.16
    widths = []
    for n in (25, 250, 4000):
        lo, hi = bootstrap_ci(sample[:n], "mean")
        assert lo < 3.0 < hi
        widths.append(float(hi - lo))
    assert widths[0] > widths[1] > widths[2]


@pytest.mark.parametrize("statistic", ["mean", iqm])
def test_bootstrap_ci_coverage_is_close_to_nominal(statistic: object) -> None:
    # 300 independent N(-1, 1) experiments with 40 seeds each: a 95 % interval of the
    # (symmetric, so unbiased) mean / IQM should cover -1 in roughly 95 % of them.
    rng = np.random.default_rng(7)
    covered = 0
    for k in range(300):
        sample = rng.normal(loc=-1.0, scale=1.0, size=40)
        low, high = bootstrap_ci(sample, statistic, n_boot=500, seed=k)  # type: ignore[arg-type]
        covered += bool(low < -1.0 < high)
    assert 0.88 <= covered / 300 <= 0.99


def test_bootstrap_ci_is_deterministic_for_a_seed() -> None:
    x = np.random.default_rng(0).normal(size=12)
    a = bootstrap_ci(x, seed=5)
    b = bootstrap_ci(x, seed=5)
    c = bootstrap_ci(x, seed=6)
    assert a[0] == b[0] and a[1] == b[1]
    assert (a[0], a[1]) != (c[0], c[1])


def test_bootstrap_ci_curves_per_timestep() -> None:
    rng = np.random.default_rng(3)
    curves = rng.normal(size=(10, 7)).cumsum(axis=1)
    low, high = bootstrap_ci(curves, iqm, n_boot=500, seed=2)
    assert low.shape == (7,) and high.shape == (7,)
    assert np.all(low <= high)
    # Resampling indices are shared across T, so each column equals the 1-D call.
    for t in range(7):
        lo_t, hi_t = bootstrap_ci(curves[:, t], iqm, n_boot=500, seed=2)
        assert low[t] == pytest.approx(float(lo_t))
        assert high[t] == pytest.approx(float(hi_t))


def test_bootstrap_ci_chunking_matches_single_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    from spacemarl.analysis import stats

    curves = np.random.default_rng(4).normal(size=(6, 50))
    full = bootstrap_ci(curves, n_boot=300, seed=1)
    monkeypatch.setattr(stats, "_MAX_CHUNK_ELEMENTS", 7 * curves.size)  # 7 resamples/chunk
    chunked = bootstrap_ci(curves, n_boot=300, seed=1)
    np.testing.assert_array_equal(full[0], chunked[0])
    np.testing.assert_array_equal(full[1], chunked[1])


def test_bootstrap_ci_constant_and_single_seed() -> None:
    low, high = bootstrap_ci(np.full(9, 2.5))
    assert float(low) == 2.5 and float(high) == 2.5
    low, high = bootstrap_ci([4.0], n_boot=10)
    assert float(low) == 4.0 and float(high) == 4.0


def test_bootstrap_ci_higher_confidence_is_wider() -> None:
    x = np.random.default_rng(9).normal(size=30)
    lo50, hi50 = bootstrap_ci(x, np.mean, confidence=0.5)
    lo99, hi99 = bootstrap_ci(x, np.mean, confidence=0.99)
    assert lo99 < lo50 < hi50 < hi99


def test_bootstrap_ci_accepts_named_and_callable_statistics() -> None:
    x = np.random.default_rng(10).normal(size=20)
    np.testing.assert_equal(bootstrap_ci(x, "median"), bootstrap_ci(x, np.median))
    np.testing.assert_equal(bootstrap_ci(x, "iqm"), bootstrap_ci(x, iqm))


# --------------------------------------------------------------------------- #
# paired_difference
# --------------------------------------------------------------------------- #


def test_paired_difference_exact_shift_has_degenerate_interval() -> None:
    b = np.array([3.0, -7.0, 12.5, 0.0, 4.25, 100.0, -2.0, 8.0])
    a = b + 1.0
    res = paired_difference(a, b)
    assert isinstance(res, PairedDifference)
    assert res.mean == pytest.approx(1.0)
    assert res.low == pytest.approx(1.0)
    assert res.high == pytest.approx(1.0)
    assert res.n == 8
    assert res.statistic_name == "mean"
    assert res.excludes_zero and res.significant_positive and not res.significant_negative


def test_paired_difference_noisy_positive_shift() -> None:
    rng = np.random.default_rng(42)
    seed_effect = rng.normal(0.0, 10.0, size=20)  # large between-seed variance
    b = seed_effect + rng.normal(0.0, 0.5, size=20)
    a = seed_effect + 2.0 + rng.normal(0.0, 0.5, size=20)
    res = paired_difference(a, b, n_boot=4000)
    assert res.low > 0.0
    assert res.low < res.mean < res.high
    assert res.mean == pytest.approx(float(np.mean(a - b)))
    assert 1.0 < res.mean < 3.0
    assert res.significant_positive and res.excludes_zero


def test_paired_difference_no_shift_contains_zero() -> None:
    rng = np.random.default_rng(43)
    seed_effect = rng.normal(0.0, 10.0, size=20)
    a = seed_effect + rng.normal(0.0, 0.5, size=20)
    b = seed_effect + rng.normal(0.0, 0.5, size=20)
    res = paired_difference(a, b)
    assert res.low < 0.0 < res.high
    assert not res.excludes_zero and not res.significant_positive
    assert not res.significant_negative


def test_paired_difference_negative_shift_and_statistic_names() -> None:
    b = np.linspace(0.0, 1.0, 12)
    a = b - 0.5 + 0.01 * np.sin(np.arange(12))
    res = paired_difference(a, b, statistic="iqm")
    assert res.high < 0.0
    assert res.significant_negative and res.excludes_zero and not res.significant_positive
    assert res.statistic_name == "iqm"
    assert paired_difference(a, b, statistic=np.median).statistic_name == "median"


def test_paired_difference_is_frozen_and_deterministic() -> None:
    a, b = np.arange(6.0), np.arange(6.0)[::-1]
    res = paired_difference(a, b, seed=3)
    assert res == paired_difference(a, b, seed=3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.mean = 0.0  # type: ignore[misc]


# --------------------------------------------------------------------------- #
# relative_improvement
# --------------------------------------------------------------------------- #


def test_relative_improvement_values() -> None:
    assert relative_improvement([11.0, 13.0], [10.0, 10.0]) == pytest.approx(20.0)
    assert relative_improvement([5.0], [10.0, 10.0, 10.0]) == pytest.approx(-50.0)
    # negative baseline: -8 is better than -10 -> +20 %
    assert relative_improvement([-8.0, -8.0], [-10.0, -10.0]) == pytest.approx(20.0)
    assert relative_improvement([2.0], [2.0]) == 0.0


def test_relative_improvement_zero_baseline_is_nan() -> None:
    assert np.isnan(relative_improvement([1.0, 2.0], [-1.0, 1.0]))
    assert np.isnan(relative_improvement([1.0], [1e-12]))
    assert np.isnan(relative_improvement([1.0], [0.5], atol=1.0))


# --------------------------------------------------------------------------- #
# running_average
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize(
    ("window", "expected"),
    [
        (1, [1.0, 2.0, 3.0, 4.0, 5.0]),
        (2, [1.0, 1.5, 2.5, 3.5, 4.5]),
        (3, [1.0, 1.5, 2.0, 3.0, 4.0]),
        (5, [1.0, 1.5, 2.0, 2.5, 3.0]),
        (99, [1.0, 1.5, 2.0, 2.5, 3.0]),  # longer than the series: cumulative mean
    ],
)
def test_running_average_by_hand(window: int, expected: list[float]) -> None:
    np.testing.assert_allclose(running_average([1, 2, 3, 4, 5], window), expected)


def test_running_average_last_axis_matches_naive_loop() -> None:
    x = np.random.default_rng(5).normal(size=(3, 4, 17))
    out = running_average(x, 4)
    assert out.shape == x.shape
    naive = np.stack([x[..., max(0, t - 3) : t + 1].mean(axis=-1) for t in range(17)], axis=-1)
    np.testing.assert_allclose(out, naive, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(running_average(x, np.int64(1)), x)


# --------------------------------------------------------------------------- #
# validation
# --------------------------------------------------------------------------- #

NAN = float("nan")


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: iqm([]), "empty"),
        (lambda: iqm(np.zeros((3, 0))), "empty"),
        (lambda: iqm([1.0, NAN, 2.0]), "NaN"),
        (lambda: iqm([1.0, np.inf]), "inf"),
        (lambda: iqm(3.0), "at least 1-D"),
        (lambda: iqm(np.zeros((2, 3)), axis=2), "out of range"),
        (lambda: iqm(np.zeros((2, 3)), axis=-3), "axis"),
        (lambda: iqm(["a", "b"]), "numeric"),
        (lambda: bootstrap_ci([]), "empty"),
        (lambda: bootstrap_ci([1.0, NAN]), "NaN"),
        (lambda: bootstrap_ci(np.zeros((2, 3, 4))), "n_seeds"),
        (lambda: bootstrap_ci([1.0, 2.0], confidence=0.0), "confidence"),
        (lambda: bootstrap_ci([1.0, 2.0], confidence=1.0), "confidence"),
        (lambda: bootstrap_ci([1.0, 2.0], confidence=1.5), "confidence"),
        (lambda: bootstrap_ci([1.0, 2.0], confidence=-0.1), "confidence"),
        (lambda: bootstrap_ci([1.0, 2.0], confidence=NAN), "confidence"),
        (lambda: bootstrap_ci([1.0, 2.0], n_boot=0), "n_boot"),
        (lambda: bootstrap_ci([1.0, 2.0], n_boot=-3), "n_boot"),
        (lambda: bootstrap_ci([1.0, 2.0], n_boot=2.5), "n_boot"),  # type: ignore[arg-type]
        (lambda: bootstrap_ci([1.0, 2.0], n_boot=True), "n_boot"),
        (lambda: bootstrap_ci([1.0, 2.0], seed=-1), "seed"),
        (lambda: bootstrap_ci([1.0, 2.0], statistic="mode"), "unknown statistic"),  # type: ignore[arg-type]
        (lambda: bootstrap_ci([1.0, 2.0], statistic=lambda s, axis: s), "shape"),
        (lambda: paired_difference([1.0, 2.0], [1.0, 2.0, 3.0]), "equal length"),
        (lambda: paired_difference(np.zeros((2, 2)), np.zeros((2, 2))), "1-D"),
        (lambda: paired_difference([], []), "empty"),
        (lambda: paired_difference([1.0, NAN], [1.0, 2.0]), "NaN"),
        (lambda: paired_difference([1.0, 2.0], [1.0, 2.0], n_boot=0), "n_boot"),
        (lambda: paired_difference([1.0, 2.0], [1.0, 2.0], confidence=2.0), "confidence"),
        (lambda: relative_improvement([], [1.0]), "empty"),
        (lambda: relative_improvement([1.0], [NAN]), "NaN"),
        (lambda: relative_improvement(np.ones((2, 2)), [1.0]), "1-D"),
        (lambda: relative_improvement([1.0], [1.0], atol=-1.0), "atol"),
        (lambda: running_average([1.0, 2.0], 0), "window"),
        (lambda: running_average([1.0, 2.0], -2), "window"),
        (lambda: running_average([1.0, 2.0], 1.5), "window"),  # type: ignore[arg-type]
        (lambda: running_average([], 2), "empty"),
        (lambda: running_average([1.0, NAN], 2), "NaN"),
        (lambda: running_average(1.0, 2), "at least 1-D"),
    ],
)
def test_invalid_inputs_raise_value_error(call: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()  # type: ignore[operator]


def test_seed_and_episode_levels() -> None:
    from spacemarl.analysis.stats import episode_level, seed_level

    # IQM of 1..8 is the mean of 3, 4, 5, 6; every resample's IQM lies within [1, 8]
    seeds = seed_level([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
    assert seeds.estimate == pytest.approx(4.5) and (seeds.n, seeds.unit) == (8, "seeds")
    assert 1.0 <= seeds.low <= 4.5 <= seeds.high <= 8.0
    episodes = episode_level([0.0, 1.0, 1.0, 0.0])
    assert episodes.estimate == pytest.approx(0.5) and episodes.unit == "episodes"
    assert 0.0 <= episodes.low <= 0.5 <= episodes.high <= 1.0

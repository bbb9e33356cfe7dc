"""analysis.regression: factorial designs, OLS on standardised factors, t and bootstrap
intervals (known answers on synthetic data with known coefficients), grouped summaries and
the study figures."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from spacemarl.analysis.regression import (
    bootstrap_coefficients,
    coefficient_plot,
    factorial_heatmap,
    full_factorial,
    grouped_plot,
    grouped_summary,
    ols,
    standardise,
    t_quantile,
)


def test_t_quantile_matches_the_tables() -> None:
    # two-sided 95 % critical values from the standard tables
    table = {1: 12.7062047, 2: 4.30265273, 4: 2.77644511, 10: 2.22813885, 30: 2.04227246}
    for dof, value in table.items():
        assert t_quantile(0.975, dof) == pytest.approx(value, rel=1e-7)
    assert t_quantile(0.995, 5) == pytest.approx(4.03214298, rel=1e-7)
    assert t_quantile(0.025, 10) == pytest.approx(-2.22813885, rel=1e-7)
    assert t_quantile(0.5, 3) == pytest.approx(0.0, abs=1e-10)
    assert t_quantile(0.975, 1e7) == pytest.approx(1.95996398, rel=1e-6)  # the normal's
    for bad_p, bad_dof in ((0.0, 3), (1.0, 3), (0.9, 0), (0.9, math.nan)):
        with pytest.raises(ValueError, match="t_quantile"):
            t_quantile(bad_p, bad_dof)


def test_full_factorial_lists_every_combination_last_factor_fastest() -> None:
    design = full_factorial({"agents": [1, 6, 12], "id": [0, 1]})
    np.testing.assert_array_equal(design.runs, [[1, 0], [1, 1], [6, 0], [6, 1], [12, 0], [12, 1]])
    assert design.cells()[3] == {"agents": 6.0, "id": 1.0}
    seed = full_factorial({"agents": [1, 6, 12], **{f: [0, 1] for f in "abcd"}})
    assert seed.runs.shape == (48, 5)  # the seed's 3 × 2⁴
    assert len({tuple(r) for r in seed.runs}) == 48
    x, cell, trial = design.with_trials(5)
    assert x.shape == (30, 2)
    np.testing.assert_array_equal(cell[:7], [0, 0, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(trial[:7], [0, 1, 2, 3, 4, 0, 1])
    np.testing.assert_array_equal(x[5], [1, 1])
    assert full_factorial({"a": [0, 1], "b": [0, 1, 2], "c": [1, 2, 3]}).runs.shape == (18, 3)
    bads: list[dict[str, list[float]]] = [{}, {"a": []}, {"a": [1, 1]}, {"a": [1, math.nan]}]
    for bad in bads:
        with pytest.raises(ValueError, match="full_factorial"):
            full_factorial(bad)
    with pytest.raises(ValueError, match="trials"):
        design.with_trials(0)


def test_exact_data_recover_the_coefficients() -> None:
    design = full_factorial({"a": [1, 2, 3], "b": [0, 1], "c": [10, 30]})
    x = design.runs
    y = 2.0 + 3.0 * x[:, 0] - 1.0 * x[:, 1] + 0.0 * x[:, 2]
    raw = ols(x, y, ["a", "b", "c"], standardise_factors=False)
    np.testing.assert_allclose(raw.coef, [3.0, -1.0, 0.0], atol=1e-10)
    assert raw.intercept == pytest.approx(2.0)
    assert raw.r2 == pytest.approx(1.0)
    fit = ols(x, y, ["a", "b", "c"])
    # standardised: β_j × sd_j (sd over the runs: a = √(2/3), b = 0.5, c = 10)
    np.testing.assert_allclose(fit.coef, [3.0 * math.sqrt(2 / 3), -0.5, 0.0], atol=1e-10)
    assert fit.intercept == pytest.approx(y.mean())
    assert fit.ranking() == ["a", "b", "c"]
    z, _, scale = standardise(x)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z.std(axis=0), 1.0)
    np.testing.assert_allclose(scale, [math.sqrt(2 / 3), 0.5, 10.0])


def test_classical_interval_by_hand() -> None:
    # one factor, y = x + e with e = (+1, −1, −1, +1) on x = (−1, −1, 1, 1) (standardised
    # already): β̂ = 1, RSS = 4, σ̂² = 4 / 2, se = √(σ̂² / Σx²) = √(2 / 4)
    x = np.array([-1.0, -1.0, 1.0, 1.0])
    y = x + np.array([1.0, -1.0, -1.0, 1.0])
    fit = ols(x, y, ["x"], standardise_factors=False)
    se = math.sqrt(0.5)
    assert fit.coef[0] == pytest.approx(1.0) and fit.stderr[0] == pytest.approx(se)
    half = t_quantile(0.975, 2) * se
    assert fit.low[0] == pytest.approx(1.0 - half) and fit.high[0] == pytest.approx(1.0 + half)
    assert fit.dof == 2 and fit.sigma == pytest.approx(math.sqrt(2.0))


def _synthetic(
    rng: np.random.Generator, trials: int = 5
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 3 × 2 × 2 factorial, ``trials`` per cell; known raw coefficients (0.05, −0.02, 0) and
    noise sd 0.05 (a zero-effect third factor)."""
    design = full_factorial({"agents": [1, 6, 12], "size": [0.5, 2.0], "fake": [0, 20]})
    x, _, trial = design.with_trials(trials)
    y = 0.2 + 0.05 * x[:, 0] - 0.02 * x[:, 1] + 0.0 * x[:, 2] + 0.05 * rng.normal(size=len(x))
    return x, y, trial


TRUTH_RAW = np.array([0.05, -0.02, 0.0])


def test_t_intervals_cover_the_truth_at_the_stated_rate() -> None:
    rng = np.random.default_rng(1)
    draws = 1000
    covered = np.zeros((draws, 3), bool)
    for i in range(draws):
        x, y, _ = _synthetic(rng)
        fit = ols(x, y, ["agents", "size", "fake"])
        truth = TRUTH_RAW * fit.scale  # the standardised coefficients
        covered[i] = (fit.low <= truth) & (truth <= fit.high)
    rate = covered.mean(axis=0)
    # 95 % nominal; 1000 draws: binomial sd 0.0069, so ±3 sd is [0.929, 0.971]
    assert np.all((rate >= 0.929) & (rate <= 0.971)), rate
    # the zero-effect factor's interval contains 0 at the same rate
    assert 0.929 <= covered[:, 2].mean() <= 0.971


def test_a_zero_effect_gets_an_interval_containing_zero_and_a_real_one_does_not() -> None:
    x, y, _ = _synthetic(np.random.default_rng(7))
    fit = ols(x, y, ["agents", "size", "fake"])
    assert fit.low[2] < 0.0 < fit.high[2]
    assert fit.low[0] > 0.0 and fit.high[1] < 0.0
    assert fit.ranking()[0] == "agents"
    rows = fit.table()
    assert [r["factor"] for r in rows] == ["agents", "size", "fake"]
    assert rows[0]["low"] < rows[0]["coef"] < rows[0]["high"]


def test_bootstrap_over_trials_covers_the_truth() -> None:
    rng = np.random.default_rng(2)
    draws = 150
    covered = np.zeros((draws, 3), bool)
    for i in range(draws):
        x, y, trial = _synthetic(rng)
        cell = np.arange(len(y)) // 5
        # the independent unit is one training (cell, trial): here every row
        fit = ols(
            x,
            y,
            ["agents", "size", "fake"],
            method="bootstrap",
            groups=cell * 5 + trial,
            n_boot=300,
            seed=i,
        )
        truth = TRUTH_RAW * fit.scale
        covered[i] = (fit.low <= truth) & (truth <= fit.high)
    rate = covered.mean(axis=0)
    # percentile bootstrap at n = 60 runs a little under nominal; 150 draws: sd 0.018, so
    # the pre-registered band is [0.88, 1.0]
    assert np.all(rate >= 0.88), rate


def test_group_bootstrap_widens_for_shared_team_effects() -> None:
    # every trial's 12 cells share one team effect (sd 0.1): the rows are not independent
    # for a factor that varies only between teams. The group bootstrap over trials sees it,
    # so its interval for that factor is wider than the row-independent t interval.
    rng = np.random.default_rng(3)
    teams = 40
    x = np.repeat(rng.uniform(0, 1, size=teams), 12)  # a team-level factor
    w = np.tile(np.linspace(0, 1, 12), teams)  # a within-team factor
    team = np.repeat(np.arange(teams), 12)
    y = (
        0.5 * x
        + 0.2 * w
        + np.repeat(0.1 * rng.normal(size=teams), 12)
        + 0.01 * rng.normal(size=x.size)
    )
    t_fit = ols(np.stack([x, w], 1), y, ["x", "w"])
    b_fit = ols(np.stack([x, w], 1), y, ["x", "w"], method="bootstrap", groups=team, n_boot=500)
    assert (b_fit.high[0] - b_fit.low[0]) > 2 * (t_fit.high[0] - t_fit.low[0])


def test_ols_refuses_bad_input_naming_it() -> None:
    x = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    with pytest.raises(ValueError, match=r"\['b'\] are constant"):
        ols(x, np.arange(4.0), ["a", "b"])
    with pytest.raises(ValueError, match="collinear"):
        ols(np.stack([x[:, 0], 2 * x[:, 0]], 1), np.arange(4.0), ["a", "c"])
    with pytest.raises(ValueError, match="need n > k"):
        ols(x[:2, :1], np.arange(2.0))
    with pytest.raises(ValueError, match="NaN"):
        ols(x[:, :1], np.array([0.0, 1.0, math.nan, 2.0]))
    with pytest.raises(ValueError, match="method"):
        ols(x[:, :1], np.arange(4.0), method="jackknife")
    with pytest.raises(ValueError, match="confidence"):
        ols(x[:, :1], np.arange(4.0), confidence=1.5)
    with pytest.raises(ValueError, match="groups"):
        ols(x[:, :1], np.arange(4.0), method="bootstrap", groups=[0, 1])


def test_grouped_summary_by_hand() -> None:
    x = np.array([[1, 0], [1, 0], [1, 1], [6, 0], [6, 1], [6, 1]], float)
    y = np.array([0.1, 0.3, 0.5, 0.6, 0.8, 1.0])
    s = grouped_summary(x, y, ["agents", "id"], factor="id", within="agents")
    assert s.levels == (0.0, 1.0) and s.within_levels == (1.0, 6.0)
    np.testing.assert_allclose(s.mean, [[0.2, 0.5], [0.6, 0.9]])
    np.testing.assert_allclose(s.std, [[math.sqrt(0.02), 0.0], [0.0, math.sqrt(0.02)]])
    np.testing.assert_array_equal(s.count, [[2, 1], [1, 2]])
    with pytest.raises(ValueError, match="unknown factor 'size'"):
        grouped_summary(x, y, ["agents", "id"], factor="size", within="agents")


def test_figures_are_written(tmp_path: Path) -> None:
    x, y, _ = _synthetic(np.random.default_rng(0))
    names = ["agents", "size", "fake"]
    fit = ols(x, y, names)
    paths = [
        coefficient_plot(fit, tmp_path / "coef.png"),
        grouped_plot(
            [grouped_summary(x, y, names, f, "agents") for f in ("size", "fake")],
            tmp_path / "grouped.png",
        ),
        factorial_heatmap(x, y, names, "agents", "size", tmp_path / "heat.png"),
    ]
    for path in paths:
        assert path.exists() and path.stat().st_size > 1000
    with pytest.raises(ValueError, match="no summaries"):
        grouped_plot([], tmp_path / "none.png")


def test_bootstrap_coefficients_recover_known_effects_and_rank_them() -> None:
    # y = 1 + 2 a − 0.5 b + noise on a 3 × 2 design, 20 repeats: a ∈ {0, 1, 2} (sd √(2/3)),
    # b ∈ {0, 4} (sd 2): standardised β_a = 2 √(2/3) ≈ 1.633, β_b = −0.5 × 2 = −1
    rng = np.random.default_rng(1)
    a, b = np.meshgrid([0.0, 1.0, 2.0], [0.0, 4.0], indexing="ij")
    x = np.tile(np.stack([a.ravel(), b.ravel()], 1), (20, 1))
    y = 1 + 2 * x[:, 0] - 0.5 * x[:, 1] + rng.normal(0, 0.1, len(x))
    fit, draws = bootstrap_coefficients(x, y, ["a", "b"], n_boot=400, seed=0)
    np.testing.assert_allclose(fit.coef, [2 * math.sqrt(2 / 3), -1.0], atol=0.03)
    assert draws.shape == (400, 2)
    np.testing.assert_allclose(draws.mean(axis=0), fit.coef, atol=0.01)
    contrast = np.abs(draws[:, 0]) - np.abs(draws[:, 1])
    assert np.quantile(contrast, 0.025) > 0.5  # |β_a| − |β_b| ≈ 0.63, well determined
    # the draws are per standard deviation of the full sample: the same as ols's bootstrap
    boot = ols(x, y, ["a", "b"], method="bootstrap", n_boot=400, seed=0)
    np.testing.assert_allclose(np.quantile(draws, [0.025, 0.975], axis=0), [boot.low, boot.high])
    with pytest.raises(ValueError, match="groups has shape"):
        bootstrap_coefficients(x, y, ["a", "b"], groups=np.zeros(3))

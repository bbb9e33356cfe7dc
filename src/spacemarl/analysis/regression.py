"""Mission-parameter studies (seed 002; SPEC §8): full-factorial designs, ordinary least squares
on standardised factors with coefficient intervals, grouped per-parameter summaries, and their
figures (coefficient plots as the seed's Figs. 4 and 7, per-parameter panels as Fig. 3,
two-factor heatmaps as Figs. 6 and 8).

Pure NumPy (no SciPy): the Student-t quantile of the classical interval is computed here from
the regularised incomplete beta function. Factors are standardised to mean 0 and standard
deviation 1 over the runs (population standard deviation), so a coefficient is the change in
the response per standard deviation of its factor, comparable across factors with different
units and ranges, which is how the seed ranks them.

Intervals:
- ``"t"``: the classical OLS interval ``β̂ ± t_{1−α/2, n−p} · se``, with ``se² = σ̂² ((AᵀA)⁻¹)_jj``
  and ``σ̂² = RSS / (n − p)`` (independent, homoscedastic errors).
- ``"bootstrap"``: the percentile bootstrap over the independent unit: whole groups (a trial,
  a team) are resampled with replacement and the model refitted; with no groups, rows are.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.analysis.plots import heatmap
from spacemarl.style import STYLE, new_figure, save_figure

__all__ = [
    "FactorialDesign",
    "GroupedSummary",
    "Regression",
    "bootstrap_coefficients",
    "coefficient_plot",
    "factorial_heatmap",
    "full_factorial",
    "grouped_plot",
    "grouped_summary",
    "ols",
    "standardise",
    "t_quantile",
]


# -- the Student-t quantile ------------------------------------------------------------------
def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny, eps = 1e-300, 1e-15
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 500):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < eps:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function ``I_x(a, b)``."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    front = math.exp(log_front)
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def _t_cdf(t: float, dof: float) -> float:
    """``P(T ≤ t)`` for Student's t with ``dof`` degrees of freedom."""
    tail = 0.5 * _betainc(dof / 2.0, 0.5, dof / (dof + t * t))
    return 1.0 - tail if t >= 0 else tail


def t_quantile(p: float, dof: float) -> float:
    """The ``p``-quantile of Student's t with ``dof > 0`` degrees of freedom (bisection on the
    CDF to 1e-12; ``t_quantile(0.975, 10) = 2.2281…``).

    Raises:
        ValueError: ``p`` outside ``(0, 1)`` or ``dof <= 0``.
    """
    if not (0.0 < p < 1.0) or not math.isfinite(p):
        raise ValueError(f"t_quantile: p = {p!r} must lie in (0, 1)")
    if not (dof > 0) or not math.isfinite(dof):
        raise ValueError(f"t_quantile: dof = {dof!r} must be a positive finite number")
    if p < 0.5:
        return -t_quantile(1.0 - p, dof)
    low, high = 0.0, 1.0
    while _t_cdf(high, dof) < p:
        high *= 2.0
    for _ in range(200):
        mid = 0.5 * (low + high)
        if _t_cdf(mid, dof) < p:
            low = mid
        else:
            high = mid
        if high - low < 1e-12 * max(1.0, high):
            break
    return 0.5 * (low + high)


# -- designs -------------------------------------------------------------------------------
@dataclass(frozen=True)
class FactorialDesign:
    """A full-factorial design.

    Attributes:
        names: the factors, in order.
        levels: each factor's levels.
        runs: ``(n_runs, n_factors) float64`` every combination, the last factor varying
            fastest (``n_runs = Π len(levels)``).
    """

    names: tuple[str, ...]
    levels: tuple[tuple[float, ...], ...]
    runs: np.ndarray

    def cells(self) -> list[dict[str, float]]:
        """The runs as ``{factor: level}`` dicts, in the order of :attr:`runs`."""
        return [dict(zip(self.names, map(float, row), strict=True)) for row in self.runs]

    def with_trials(self, trials: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every run repeated ``trials`` times.

        Returns:
            ``(X (n_runs · trials, n_factors), cell (n,) int, trial (n,) int)``, run-major
            (all trials of run 0 first).
        """
        if not isinstance(trials, int | np.integer) or isinstance(trials, bool) or trials < 1:
            raise ValueError(
                f"FactorialDesign.with_trials: trials = {trials!r} must be an int >= 1"
            )
        n_runs = self.runs.shape[0]
        cell = np.repeat(np.arange(n_runs), trials)
        trial = np.tile(np.arange(trials), n_runs)
        return self.runs[cell], cell, trial


def full_factorial(levels: Mapping[str, Sequence[float]]) -> FactorialDesign:
    """The full-factorial design of ``levels`` (factor → its levels; insertion order kept).

    ``{"agents": [1, 6, 12], "id": [0, 1]}`` gives 6 runs ``(1, 0), (1, 1), (6, 0), …``; the
    seed's 3 × 2⁴ design has 48.

    Raises:
        ValueError: no factors, a factor without levels, repeated or non-finite levels.
    """
    if not isinstance(levels, Mapping) or not levels:
        raise ValueError("full_factorial: levels must be a non-empty {factor: levels} mapping")
    names: list[str] = []
    values: list[tuple[float, ...]] = []
    for name, lv in levels.items():
        try:
            arr = np.asarray(list(lv), dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"full_factorial: levels of {name!r} must be numbers ({err})"
            ) from None
        if arr.ndim != 1 or arr.size == 0:
            raise ValueError(f"full_factorial: factor {name!r} has no levels")
        if not np.all(np.isfinite(arr)):
            raise ValueError(
                f"full_factorial: levels of {name!r} contain NaN or inf: {arr.tolist()}"
            )
        if len(set(arr.tolist())) != arr.size:
            raise ValueError(f"full_factorial: levels of {name!r} repeat: {arr.tolist()}")
        names.append(str(name))
        values.append(tuple(arr.tolist()))
    runs = np.array(list(itertools.product(*values)), dtype=np.float64).reshape(-1, len(names))
    return FactorialDesign(tuple(names), tuple(values), runs)


# -- least squares -------------------------------------------------------------------------
def _as_matrix(x: Any, y: Any, func: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        xa = np.asarray(x, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{func}: X and y must be numeric ({err})") from None
    if xa.ndim == 1:
        xa = xa[:, None]
    if xa.ndim != 2 or ya.ndim != 1 or xa.shape[0] != ya.shape[0]:
        raise ValueError(f"{func}: X must be (n, k) and y (n,), got {xa.shape} and {ya.shape}")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
        raise ValueError(f"{func}: X or y contains NaN or inf")
    return xa, ya


def standardise(
    x: Any, names: Sequence[str] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns of ``x (n, k)`` to mean 0 and (population) standard deviation 1.

    Returns:
        ``(z (n, k), mean (k,), scale (k,))`` with ``z = (x − mean) / scale``.

    Raises:
        ValueError: a constant column (named), which has no effect to estimate.
    """
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim == 1:
        xa = xa[:, None]
    mean = xa.mean(axis=0)
    scale = xa.std(axis=0)
    labels = list(names) if names is not None else [f"x{j}" for j in range(xa.shape[1])]
    flat = [labels[j] for j in np.flatnonzero(scale <= 1e-12 * np.maximum(np.abs(mean), 1.0))]
    if flat:
        raise ValueError(f"standardise: factor(s) {flat} are constant over the runs")
    return (xa - mean) / scale, mean, scale


@dataclass(frozen=True)
class Regression:
    """An OLS fit ``y ≈ intercept + Σ_j coef_j · z_j`` with intervals.

    Attributes:
        names: the factors.
        coef: ``(k,)`` coefficients (per standard deviation of the factor when standardised).
        intercept: the fitted intercept (the mean response when standardised).
        stderr: ``(k,)`` classical standard errors.
        low, high: ``(k,)`` the interval's bounds (``method``).
        confidence: the interval's nominal coverage.
        method: ``"t"`` or ``"bootstrap"``.
        dof: residual degrees of freedom ``n − k − 1``.
        r2: coefficient of determination.
        sigma: residual standard deviation ``√(RSS / dof)``.
        n: observations.
        standardised: whether the factors were standardised.
        mean, scale: ``(k,)`` the standardisation (0 and 1 when not standardised).
    """

    names: tuple[str, ...]
    coef: np.ndarray
    intercept: float
    stderr: np.ndarray
    low: np.ndarray
    high: np.ndarray
    confidence: float
    method: str
    dof: int
    r2: float
    sigma: float
    n: int
    standardised: bool
    mean: np.ndarray
    scale: np.ndarray

    def table(self) -> list[dict[str, Any]]:
        """One row per factor: name, coef, stderr, low, high (floats), ordered as fitted."""
        return [
            {
                "factor": name,
                "coef": float(self.coef[j]),
                "stderr": float(self.stderr[j]),
                "low": float(self.low[j]),
                "high": float(self.high[j]),
            }
            for j, name in enumerate(self.names)
        ]

    def ranking(self) -> list[str]:
        """Factors by decreasing ``|coef|`` (the seed's reading of Figs. 4 and 7)."""
        return [self.names[j] for j in np.argsort(-np.abs(self.coef), kind="stable")]


def _fit(a: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares ``β (p,)`` of ``y ≈ a β``."""
    return np.linalg.lstsq(a, y, rcond=None)[0]


def ols(
    x: Any,
    y: Any,
    names: Sequence[str] | None = None,
    *,
    standardise_factors: bool = True,
    confidence: float = 0.95,
    method: str = "t",
    groups: Any = None,
    n_boot: int = 2000,
    seed: int = 0,
) -> Regression:
    """Ordinary least squares of ``y (n,)`` on the factors ``x (n, k)`` with an intercept.

    Args:
        x: ``(n, k)`` factor values per observation (e.g. :meth:`FactorialDesign.with_trials`).
        y: ``(n,)`` responses (e.g. a team's final R).
        names: the ``k`` factor names (default ``x0, x1, …``).
        standardise_factors: fit on standardised factors (the default, the seed's reading).
        confidence: the intervals' coverage, in ``(0, 1)``.
        method: ``"t"`` (classical) or ``"bootstrap"`` (percentile, over ``groups``).
        groups: ``(n,)`` labels of the independent unit (a trial, a team): the bootstrap
            resamples whole groups; ``None`` resamples rows.
        n_boot: bootstrap resamples (``>= 1``).
        seed: the bootstrap's NumPy seed.

    Raises:
        ValueError: bad shapes, non-finite values, too few observations (``n ≤ k + 1``), a
            constant or collinear factor, an unknown method, a bad confidence.
    """
    func = "ols"
    xa, ya = _as_matrix(x, y, func)
    n, k = xa.shape
    labels = tuple(names) if names is not None else tuple(f"x{j}" for j in range(k))
    if len(labels) != k:
        raise ValueError(f"{func}: {len(labels)} names for {k} factors")
    if method not in ("t", "bootstrap"):
        raise ValueError(f"{func}: method = {method!r}; expected 't' or 'bootstrap'")
    if not (isinstance(confidence, float | int) and 0.0 < float(confidence) < 1.0):
        raise ValueError(f"{func}: confidence = {confidence!r} must lie in (0, 1)")
    dof = n - k - 1
    if dof < 1:
        raise ValueError(
            f"{func}: {n} observations for {k} factors and an intercept: need n > k + 1"
        )
    if standardise_factors:
        z, mean, scale = standardise(xa, labels)
    else:
        z, mean, scale = xa, np.zeros(k), np.ones(k)
    a = np.concatenate([np.ones((n, 1)), z], axis=1)
    if np.linalg.matrix_rank(a) < k + 1:
        raise ValueError(f"{func}: the factors {list(labels)} are collinear (with the intercept)")
    beta = _fit(a, ya)
    resid = ya - a @ beta
    rss = float(resid @ resid)
    sigma2 = rss / dof
    cov = sigma2 * np.linalg.inv(a.T @ a)
    stderr = np.sqrt(np.diag(cov))[1:]
    tss = float(((ya - ya.mean()) ** 2).sum())
    r2 = 1.0 - rss / tss if tss > 0 else 1.0
    conf = float(confidence)
    if method == "t":
        half = t_quantile(0.5 + conf / 2.0, dof) * stderr
        low, high = beta[1:] - half, beta[1:] + half
    else:
        if not isinstance(n_boot, int) or isinstance(n_boot, bool) or n_boot < 1:
            raise ValueError(f"{func}: n_boot = {n_boot!r} must be an int >= 1")
        unit = np.arange(n) if groups is None else np.asarray(groups)
        if unit.shape != (n,):
            raise ValueError(f"{func}: groups has shape {unit.shape}; expected ({n},)")
        _, members = np.unique(unit, return_inverse=True)
        g = int(members.max()) + 1
        index = [np.flatnonzero(members == i) for i in range(g)]
        rng = np.random.default_rng(seed)
        draws = np.empty((n_boot, k))
        kept = 0
        for _ in range(n_boot):
            rows = np.concatenate([index[i] for i in rng.integers(0, g, size=g)])
            sample = a[rows]
            if np.linalg.matrix_rank(sample) < k + 1:
                continue  # a resample that lost a factor's variation has no estimate
            draws[kept] = _fit(sample, ya[rows])[1:]
            kept += 1
        if kept < max(10, n_boot // 2):
            raise ValueError(
                f"{func}: only {kept} of {n_boot} bootstrap resamples could be fitted; use more "
                "groups (the independent units) or method='t'"
            )
        alpha = 1.0 - conf
        low, high = np.quantile(draws[:kept], [alpha / 2.0, 1.0 - alpha / 2.0], axis=0)
    return Regression(
        names=labels,
        coef=beta[1:],
        intercept=float(beta[0]),
        stderr=stderr,
        low=np.asarray(low),
        high=np.asarray(high),
        confidence=conf,
        method=method,
        dof=dof,
        r2=r2,
        sigma=math.sqrt(sigma2),
        n=n,
        standardised=standardise_factors,
        mean=mean,
        scale=scale,
    )


def bootstrap_coefficients(
    x: Any,
    y: Any,
    names: Sequence[str] | None = None,
    *,
    groups: Any = None,
    n_boot: int = 2000,
    seed: int = 0,
) -> tuple[Regression, np.ndarray]:
    """The standardised OLS fit and its bootstrap draws, for statistics of several coefficients
    (``|β_agents| − max |β_other|``, ``|β_size| − |β_spread|``) that one coefficient's interval
    does not give.

    The factors are standardised once, over all rows (so every draw is per standard deviation
    of the full sample, as the fit is); whole ``groups`` (the independent unit; ``None``: rows)
    are resampled with replacement and the model refitted; a resample that lost a factor's
    variation is skipped.

    Returns:
        ``(fit, draws)``: :func:`ols`'s classical fit and ``draws (n_kept, k)`` the refitted
        coefficients.

    Raises:
        ValueError: as :func:`ols`; fewer than ``max(10, n_boot // 2)`` resamples fitted.
    """
    fit = ols(x, y, names)
    xa, ya = _as_matrix(x, y, "bootstrap_coefficients")
    n, k = xa.shape
    z = (xa - fit.mean) / fit.scale
    a = np.concatenate([np.ones((n, 1)), z], axis=1)
    unit = np.arange(n) if groups is None else np.asarray(groups)
    if unit.shape != (n,):
        raise ValueError(f"bootstrap_coefficients: groups has shape {unit.shape}; expected ({n},)")
    if not isinstance(n_boot, int) or isinstance(n_boot, bool) or n_boot < 1:
        raise ValueError(f"bootstrap_coefficients: n_boot = {n_boot!r} must be an int >= 1")
    _, members = np.unique(unit, return_inverse=True)
    g = int(members.max()) + 1
    index = [np.flatnonzero(members == i) for i in range(g)]
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(n_boot):
        rows = np.concatenate([index[i] for i in rng.integers(0, g, size=g)])
        if np.linalg.matrix_rank(a[rows]) < k + 1:
            continue
        draws.append(_fit(a[rows], ya[rows])[1:])
    if len(draws) < max(10, n_boot // 2):
        raise ValueError(
            f"bootstrap_coefficients: only {len(draws)} of {n_boot} resamples could be fitted; "
            "use more groups (the independent units)"
        )
    return fit, np.asarray(draws)


# -- grouped summaries (Fig. 3) ------------------------------------------------------------
@dataclass(frozen=True)
class GroupedSummary:
    """The response grouped by one factor's levels within each level of another (seed Fig. 3:
    each parameter's effect, per number of agents).

    Attributes:
        factor: the factor grouped by; levels: its levels.
        within: the factor of the panels' x axis (e.g. ``agents``); within_levels: its levels.
        mean, std: ``(len(within_levels), len(levels))`` the response's mean and standard
            deviation (ddof 1; 0 for a single observation) per cell; NaN where no run.
        count: ``(len(within_levels), len(levels)) int`` observations per cell.
    """

    factor: str
    levels: tuple[float, ...]
    within: str
    within_levels: tuple[float, ...]
    mean: np.ndarray
    std: np.ndarray
    count: np.ndarray


def grouped_summary(
    x: Any, y: Any, names: Sequence[str], factor: str, within: str
) -> GroupedSummary:
    """Group ``y (n,)`` by the levels of ``factor`` within each level of ``within``.

    Raises:
        ValueError: an unknown factor name, ``factor == within``, bad shapes or values.
    """
    func = "grouped_summary"
    xa, ya = _as_matrix(x, y, func)
    labels = list(names)
    if len(labels) != xa.shape[1]:
        raise ValueError(f"{func}: {len(labels)} names for {xa.shape[1]} factors")
    for which in (factor, within):
        if which not in labels:
            raise ValueError(f"{func}: unknown factor {which!r}; factors: {labels}")
    if factor == within:
        raise ValueError(f"{func}: factor and within are both {factor!r}")
    col, wcol = xa[:, labels.index(factor)], xa[:, labels.index(within)]
    levels, wlevels = np.unique(col), np.unique(wcol)
    mean = np.full((wlevels.size, levels.size), np.nan)
    std = np.full_like(mean, np.nan)
    count = np.zeros(mean.shape, np.int64)
    for i, w in enumerate(wlevels):
        for j, v in enumerate(levels):
            cell = ya[(wcol == w) & (col == v)]
            count[i, j] = cell.size
            if cell.size:
                mean[i, j] = cell.mean()
                std[i, j] = cell.std(ddof=1) if cell.size > 1 else 0.0
    return GroupedSummary(
        factor, tuple(levels.tolist()), within, tuple(wlevels.tolist()), mean, std, count
    )


# -- figures -------------------------------------------------------------------------------
def coefficient_plot(reg: Regression, path: str | Path, title: str = "") -> Path:
    """The seed's Figs. 4 and 7: each factor's coefficient with its interval, largest
    ``|coef|`` on top, a line at 0. Saves a PNG to ``path`` and returns it."""
    order = np.argsort(np.abs(reg.coef), kind="stable")  # smallest at the bottom
    fig, ax = new_figure((5.0, 0.6 + 0.45 * len(reg.names)))
    y = np.arange(len(order))
    coef = reg.coef[order]
    err = np.stack([coef - reg.low[order], reg.high[order] - coef])
    ax.barh(y, coef, color=["C0" if c >= 0 else "C3" for c in coef], alpha=0.8)
    ax.errorbar(coef, y, xerr=err, fmt="none", ecolor="k", capsize=3, lw=1)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_yticks(y)
    ax.set_yticklabels([reg.names[j] for j in order])
    unit = "per standard deviation of the factor" if reg.standardised else "per unit"
    ax.set_xlabel(f"coefficient ({unit}); {100 * reg.confidence:g} % {reg.method} interval")
    ax.set_title(title or f"linear regression, R² = {reg.r2:.2f}, n = {reg.n}")
    return save_figure(fig, path)


def grouped_plot(summaries: Sequence[GroupedSummary], path: str | Path, title: str = "") -> Path:
    """The seed's Fig. 3: one panel per summary (per parameter), grouped bars of the mean
    response (± one standard deviation) per level of ``within`` (the x axis), one bar per
    level of the parameter. Saves a PNG to ``path`` and returns it."""
    import matplotlib.pyplot as plt

    if not summaries:
        raise ValueError("grouped_plot: no summaries to draw")
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(
            1, len(summaries), figsize=(3.2 * len(summaries), 3.0), squeeze=False, sharey=True
        )
    for ax, s in zip(axes[0], summaries, strict=True):
        n_levels = len(s.levels)
        width = 0.8 / n_levels
        x = np.arange(len(s.within_levels))
        for j, level in enumerate(s.levels):
            ax.bar(
                x - 0.4 + width * (j + 0.5),
                s.mean[:, j],
                width,
                yerr=s.std[:, j],
                capsize=2,
                label=f"{s.factor} = {level:g}",
                color=f"C{j % 10}",
            )
        ax.set_xticks(x)
        ax.set_xticklabels([f"{w:g}" for w in s.within_levels])
        ax.set_xlabel(s.within)
        ax.set_title(s.factor)
        ax.legend(fontsize=6)
    axes[0][0].set_ylabel("response (mean ± sd)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def factorial_heatmap(
    x: Any,
    y: Any,
    names: Sequence[str],
    row: str,
    col: str,
    path: str | Path,
    title: str = "",
    cbar_label: str = "mean response",
) -> Path:
    """The seed's Figs. 6 and 8: the mean response per (``row`` level, ``col`` level),
    averaged over every other factor and trial, through :func:`spacemarl.analysis.plots.heatmap`
    (rows top to bottom in increasing level). Returns the PNG's path."""
    s = grouped_summary(x, y, names, factor=col, within=row)
    return heatmap(
        s.mean,
        [f"{v:g}" for v in s.within_levels],
        [f"{v:g}" for v in s.levels],
        path,
        title=title or f"{cbar_label} by {row} and {col}",
        cbar_label=cbar_label,
    )

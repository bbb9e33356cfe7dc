"""Aggregate statistics for RL results across seeds (pure NumPy).

Conventions: results from independent training seeds live on axis 0, so a set of
final returns is ``(n_seeds,)`` and a set of learning curves is ``(n_seeds, T)``.
All functions validate their inputs and raise :class:`ValueError` with a clear
message on empty arrays, NaN/inf values, wrong shapes or bad parameters.

The interquartile mean (IQM) follows rliable (Agarwal et al., 2021): the mean of
the middle 50 % of the values, with ``scipy.stats.trim_mean(x, 0.25)`` semantics.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, SupportsIndex, TypeAlias

import numpy as np

__all__ = [
    "Level",
    "PairedDifference",
    "Statistic",
    "bootstrap_ci",
    "episode_level",
    "iqm",
    "paired_difference",
    "relative_improvement",
    "running_average",
    "seed_level",
]

# Bootstrap resamples are processed in chunks so that ``chunk * n_seeds * T`` stays
# below this many elements (memory stays bounded for long curves).
_MAX_CHUNK_ELEMENTS = 1 << 22

Statistic: TypeAlias = Callable[..., Any] | Literal["iqm", "mean", "median"]
"""A statistic: ``f(x, axis=k)`` reducing axis ``k`` of an array, or a name."""


# --------------------------------------------------------------------------- #
# validation helpers
# --------------------------------------------------------------------------- #
def _as_finite_array(x: Any, name: str, func: str) -> np.ndarray:
    """``x`` as a float64 array; raises on empty, 0-d or non-finite input."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{func}: {name} must be numeric array-like ({err})") from None
    if arr.ndim == 0:
        raise ValueError(f"{func}: {name} must be at least 1-D, got a scalar")
    if arr.size == 0:
        raise ValueError(f"{func}: {name} is empty (shape {arr.shape})")
    if np.isnan(arr).any():
        raise ValueError(f"{func}: {name} contains NaN ({int(np.isnan(arr).sum())} values)")
    if not np.isfinite(arr).all():
        raise ValueError(f"{func}: {name} contains inf")
    return arr


def _check_int(value: Any, name: str, func: str, minimum: int) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{func}: {name} must be an int, got bool")
    try:
        ivalue = operator.index(value)
    except TypeError:
        raise ValueError(f"{func}: {name} must be an int, got {type(value).__name__}") from None
    if ivalue < minimum:
        raise ValueError(f"{func}: {name} must be >= {minimum}, got {ivalue}")
    return ivalue


def _check_confidence(confidence: Any, func: str) -> float:
    try:
        c = float(confidence)
    except (TypeError, ValueError):
        raise ValueError(f"{func}: confidence must be a float in (0, 1)") from None
    if not (0.0 < c < 1.0):
        raise ValueError(f"{func}: confidence must be in the open interval (0, 1), got {c}")
    return c


def _resolve_statistic(statistic: Statistic, func: str) -> tuple[Callable[..., Any], str]:
    """``(callable f(x, axis=k), display name)`` for a statistic or its name."""
    if isinstance(statistic, str):
        table: dict[str, Callable[..., Any]] = {"iqm": iqm, "mean": np.mean, "median": np.median}
        if statistic not in table:
            raise ValueError(
                f"{func}: unknown statistic {statistic!r}; use one of {sorted(table)} or a callable"
            )
        return table[statistic], statistic
    if not callable(statistic):
        raise ValueError(f"{func}: statistic must be callable or a name, got {statistic!r}")
    return statistic, getattr(statistic, "__name__", type(statistic).__name__)


# --------------------------------------------------------------------------- #
# point statistics
# --------------------------------------------------------------------------- #
def iqm(x: Any, axis: int | None = -1) -> Any:
    """Interquartile mean: the mean of the middle 50 % of ``x`` along ``axis``.

    Identical to ``scipy.stats.trim_mean(x, 0.25, axis)`` (rliable's IQM): with
    ``n`` values along ``axis``, ``k = floor(0.25 * n)`` values are cut from each
    end and the remaining ``n - 2k`` are averaged. Examples: ``n = 8`` keeps the
    middle 4; ``n = 5`` cuts one from each end and averages 3; ``n <= 3`` cuts
    nothing (plain mean).

    Args:
        x: array of any shape ``(..., n, ...)``; finite, non-empty.
        axis: the axis to reduce; ``None`` reduces over the flattened array.

    Returns:
        ``x.shape`` with ``axis`` removed (a NumPy float for a 1-D input or
        ``axis=None``).
    """
    arr = _as_finite_array(x, "x", "iqm")
    if axis is None:
        arr, ax = arr.reshape(-1), 0
    else:
        ax = _check_int(axis, "axis", "iqm", -arr.ndim)
        if ax >= arr.ndim:
            raise ValueError(f"iqm: axis {axis} is out of range for an array of shape {arr.shape}")
        ax %= arr.ndim
    n = arr.shape[ax]
    cut = int(0.25 * n)
    if cut == 0:
        return np.mean(arr, axis=ax)
    part = np.partition(arr, (cut, n - cut - 1), axis=ax)
    middle = np.take(part, np.arange(cut, n - cut), axis=ax)
    return np.mean(middle, axis=ax)


def relative_improvement(a: Any, b: Any, atol: float = 1e-8) -> float:
    """Relative improvement of ``mean(a)`` over ``mean(b)`` in percent.

    ``100 * (mean(a) - mean(b)) / |mean(b)|``. For a positive baseline this is
    ``100 * (mean(a) / mean(b) - 1)``; the absolute value in the denominator keeps
    the sign meaningful for negative returns (positive means ``a`` is larger).

    Args:
        a: ``(n_a,)`` results of the new method (e.g. final returns per seed).
        b: ``(n_b,)`` results of the baseline; need not be paired with ``a``.
        atol: when ``|mean(b)| <= atol`` the ratio is meaningless and the
            function returns ``nan`` (no exception, no warning).

    Returns:
        The improvement in percent as a float, or ``nan`` when ``mean(b) ≈ 0``.
    """
    func = "relative_improvement"
    arr_a = _as_finite_array(a, "a", func)
    arr_b = _as_finite_array(b, "b", func)
    if arr_a.ndim != 1 or arr_b.ndim != 1:
        raise ValueError(
            f"{func}: a and b must be 1-D (n_seeds,), got shapes {arr_a.shape} and {arr_b.shape}"
        )
    if not (np.isfinite(atol) and atol >= 0):
        raise ValueError(f"{func}: atol must be finite and >= 0, got {atol}")
    mean_a, mean_b = float(arr_a.mean()), float(arr_b.mean())
    if abs(mean_b) <= atol:
        return float("nan")
    return 100.0 * (mean_a - mean_b) / abs(mean_b)


def running_average(x: Any, window: SupportsIndex) -> np.ndarray:
    """Trailing running mean along the last axis.

    ``out[..., t] = mean(x[..., max(0, t - window + 1) : t + 1])``: each value is
    the mean of the last ``window`` values up to and including ``t``; the first
    ``window - 1`` entries average only what exists so far (so ``out[..., 0] ==
    x[..., 0]``). ``window = 1`` returns a copy of ``x``; a window longer than
    the series gives the cumulative mean.

    Args:
        x: ``(..., T)`` finite, non-empty.
        window: integer ``>= 1`` (Python or NumPy int).

    Returns:
        ``(..., T)`` float64, same shape as ``x``.
    """
    arr = _as_finite_array(x, "x", "running_average")
    w = _check_int(window, "window", "running_average", 1)
    t = arr.shape[-1]
    csum = np.cumsum(arr, axis=-1)
    lagged = np.zeros_like(csum)
    if w < t:
        lagged[..., w:] = csum[..., : t - w]
    counts = np.minimum(np.arange(1, t + 1), w)
    return np.asarray((csum - lagged) / counts, dtype=np.float64)


# --------------------------------------------------------------------------- #
# bootstrap
# --------------------------------------------------------------------------- #
def _bootstrap_distribution(
    arr: np.ndarray, stat: Callable[..., Any], n_boot: int, seed: int, func: str
) -> np.ndarray:
    """``(n_boot, *arr.shape[1:])`` statistic of seed-resamples of ``arr`` (axis 0)."""
    n = arr.shape[0]
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    per_boot = max(1, arr.size)
    chunk = max(1, _MAX_CHUNK_ELEMENTS // per_boot)
    out = np.empty((n_boot, *arr.shape[1:]), dtype=np.float64)
    for start in range(0, n_boot, chunk):
        stop = min(start + chunk, n_boot)
        samples = arr[idx[start:stop]]  # (chunk, n, *rest)
        value = np.asarray(stat(samples, axis=1), dtype=np.float64)
        expected = (stop - start, *arr.shape[1:])
        if value.shape != expected:
            raise ValueError(
                f"{func}: statistic returned shape {value.shape} for input {samples.shape} "
                f"with axis=1; expected {expected}"
            )
        out[start:stop] = value
    return out


def bootstrap_ci(
    x: Any,
    statistic: Statistic = iqm,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile-bootstrap confidence interval of ``statistic`` over seeds.

    Seeds (axis 0) are resampled with replacement ``n_boot`` times (vectorised,
    one draw of indices shared by all time steps so a resample keeps whole
    curves); the interval is the ``(1 - confidence) / 2`` and
    ``(1 + confidence) / 2`` quantiles of the resampled statistic. Deterministic
    for a given ``seed``.

    Args:
        x: ``(n_seeds,)`` final results or ``(n_seeds, T)`` curves; finite.
        statistic: ``f(x, axis=k)`` reducing axis ``k`` (e.g. :func:`iqm`,
            ``np.mean``) or one of ``"iqm"``, ``"mean"``, ``"median"``.
        n_boot: number of bootstrap resamples, ``>= 1``.
        confidence: coverage in the open interval ``(0, 1)``.
        seed: seed of the NumPy generator used for resampling.

    Returns:
        ``(low, high)``: arrays of shape ``x.shape[1:]``, i.e. 0-d for a
        ``(n_seeds,)`` input (usable as floats) and ``(T,)`` for curves.
    """
    func = "bootstrap_ci"
    arr = _as_finite_array(x, "x", func)
    if arr.ndim not in (1, 2):
        raise ValueError(f"{func}: x must be (n_seeds,) or (n_seeds, T), got shape {arr.shape}")
    stat, _ = _resolve_statistic(statistic, func)
    n_boot = _check_int(n_boot, "n_boot", func, 1)
    conf = _check_confidence(confidence, func)
    seed = _check_int(seed, "seed", func, 0)
    dist = _bootstrap_distribution(arr, stat, n_boot, seed, func)
    alpha = 1.0 - conf
    low, high = np.quantile(dist, [alpha / 2.0, 1.0 - alpha / 2.0], axis=0)
    return np.asarray(low), np.asarray(high)


@dataclass(frozen=True)
class PairedDifference:
    """Bootstrap summary of a paired-by-seed difference ``a - b``.

    Attributes:
        mean: the statistic of the per-seed differences (the mean difference for
            the default ``statistic=mean``).
        low: lower end of the percentile-bootstrap interval.
        high: upper end of the interval.
        n: number of paired seeds.
        statistic_name: name of the statistic (``"mean"``, ``"iqm"``, ...).
    """

    mean: float
    low: float
    high: float
    n: int
    statistic_name: str

    @property
    def excludes_zero(self) -> bool:
        """True when the interval lies strictly on one side of 0."""
        return self.low > 0.0 or self.high < 0.0

    @property
    def significant_positive(self) -> bool:
        """True when ``a`` beats ``b``: the whole interval is above 0 (``low > 0``)."""
        return self.low > 0.0

    @property
    def significant_negative(self) -> bool:
        """True when ``b`` beats ``a``: the whole interval is below 0 (``high < 0``)."""
        return self.high < 0.0


def paired_difference(
    a: Any,
    b: Any,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    statistic: Statistic = "mean",
) -> PairedDifference:
    """Paired-by-seed comparison of two methods: bootstrap of ``statistic(a - b)``.

    ``a[i]`` and ``b[i]`` must come from the same seed (same environment seeds,
    same initial conditions). Seeds are resampled jointly, i.e. the per-seed
    differences ``d = a - b`` are resampled, which removes between-seed variance
    shared by both methods.

    Args:
        a: ``(n_seeds,)`` results of method A.
        b: ``(n_seeds,)`` results of method B, same shape as ``a``.
        n_boot: number of bootstrap resamples, ``>= 1``.
        confidence: coverage in ``(0, 1)``.
        seed: seed of the resampling generator.
        statistic: statistic of the differences (default ``"mean"``); a callable
            ``f(x, axis=k)`` or ``"iqm"``/``"mean"``/``"median"``.

    Returns:
        :class:`PairedDifference` with the point estimate, the interval and ``n``.
    """
    func = "paired_difference"
    arr_a = _as_finite_array(a, "a", func)
    arr_b = _as_finite_array(b, "b", func)
    if arr_a.ndim != 1 or arr_a.shape != arr_b.shape:
        raise ValueError(
            f"{func}: a and b must be 1-D (n_seeds,) of equal length, "
            f"got shapes {arr_a.shape} and {arr_b.shape}"
        )
    stat, name = _resolve_statistic(statistic, func)
    diff = arr_a - arr_b
    low, high = bootstrap_ci(diff, stat, n_boot=n_boot, confidence=confidence, seed=seed)
    point = float(np.asarray(stat(diff, axis=0)))
    return PairedDifference(
        mean=point, low=float(low), high=float(high), n=int(diff.shape[0]), statistic_name=name
    )


@dataclass(frozen=True)
class Level:
    """An estimate with its 95 % interval over ``n`` independent units (seeds or episodes)."""

    estimate: float
    low: float
    high: float
    n: int
    unit: str


def seed_level(values: Any) -> Level:
    """``(seeds,)`` learned results -> their IQM with a bootstrap interval over seeds."""
    values = np.asarray(values, np.float64)
    low, high = bootstrap_ci(values, iqm)
    return Level(float(iqm(values)), float(low), float(high), len(values), "seeds")


def episode_level(values: Any) -> Level:
    """``(episodes,)`` one fixed policy's results -> their mean with a bootstrap interval over
    the episodes (for a scripted policy, which has no training seed)."""
    values = np.asarray(values, np.float64)
    low, high = bootstrap_ci(values, np.mean)
    return Level(float(np.mean(values)), float(low), float(high), len(values), "episodes")

"""Standard result figures: learning curves, final-performance bars, sweeps, heatmaps.

Every function validates its inputs (``ValueError`` on bad shapes / values), draws
with the project style from :mod:`spacemarl.style` (matplotlib Agg),
saves a PNG to ``path`` (parent folders created) and returns that path.

Aggregation follows :mod:`spacemarl.analysis.stats`: the line / bar is the
across-seed interquartile mean (IQM) and the band / error bar is a percentile
bootstrap confidence interval of the IQM over seeds (95 % by default).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from spacemarl.analysis.stats import bootstrap_ci, iqm
from spacemarl.style import new_figure, save_figure

__all__ = ["final_bars", "heatmap", "learning_curves", "sweep_plot"]

_FIGSIZE = (5.0, 3.5)


def _color(i: int) -> Any:
    return matplotlib.colormaps["tab10"](i % 10)


def _finite(x: Any, name: str, func: str, ndim: int) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{func}: {name} must be numeric array-like ({err})") from None
    if arr.ndim != ndim:
        raise ValueError(f"{func}: {name} must be {ndim}-D, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{func}: {name} is empty (shape {arr.shape})")
    if not np.isfinite(arr).all():
        raise ValueError(f"{func}: {name} contains NaN or inf")
    return arr


def _check_methods(data: Mapping[str, Any], name: str, func: str) -> None:
    if not isinstance(data, Mapping) or len(data) == 0:
        raise ValueError(f"{func}: {name} must be a non-empty dict of method name -> array")


def _iqm_and_ci(
    samples: np.ndarray, n_boot: int, confidence: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Across-seed IQM and bootstrap CI of ``samples (n_seeds, ...)`` (axis 0)."""
    centre = np.asarray(iqm(samples, axis=0))
    low, high = bootstrap_ci(samples, iqm, n_boot=n_boot, confidence=confidence, seed=seed)
    return centre, low, high


def _pct(confidence: float) -> str:
    return f"{100 * confidence:g} %"


def learning_curves(
    curves: Mapping[str, Any],
    x: Any,
    path: str | Path,
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    reference_lines: Mapping[str, float] | None = None,
    *,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    figsize: tuple[float, float] = _FIGSIZE,
) -> Path:
    """Across-seed IQM learning curve per method with a shaded bootstrap band.

    Args:
        curves: method name -> ``(n_seeds, T)`` array (one row per seed); every
            method must have the same ``T`` as ``x`` (``n_seeds`` may differ).
        x: ``(T,)`` x-axis values (e.g. environment steps).
        path: output PNG path.
        title, xlabel, ylabel: figure texts.
        reference_lines: optional label -> y value, drawn as dashed horizontal
            lines (e.g. an oracle or a published score).
        n_boot, confidence, seed: bootstrap settings (see ``stats.bootstrap_ci``).
        figsize: figure size in inches ``(width, height)``.

    Returns:
        The saved PNG's path.
    """
    func = "learning_curves"
    _check_methods(curves, "curves", func)
    xs = _finite(x, "x", func, 1)
    arrays = {}
    for name, c in curves.items():
        arr = _finite(c, f"curves[{name!r}]", func, 2)
        if arr.shape[1] != xs.shape[0]:
            raise ValueError(
                f"{func}: curves[{name!r}] has shape {arr.shape}, expected (n_seeds, {xs.shape[0]})"
                " to match x"
            )
        arrays[name] = arr
    refs = dict(reference_lines or {})
    for label, value in refs.items():
        if not np.isfinite(value):
            raise ValueError(f"{func}: reference_lines[{label!r}] must be finite, got {value}")

    fig, ax = new_figure(figsize)
    try:
        for i, (name, arr) in enumerate(arrays.items()):
            centre, low, high = _iqm_and_ci(arr, n_boot, confidence, seed)
            color = _color(i)
            ax.plot(xs, centre, color=color, lw=1.6, label=f"{name} (n={arr.shape[0]})")
            ax.fill_between(xs, low, high, color=color, alpha=0.25, lw=0)
        for j, (label, value) in enumerate(refs.items()):
            ax.axhline(float(value), color="0.35", lw=1.0, ls=("--", ":", "-.")[j % 3], label=label)
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, frameon=False, title=f"IQM ± {_pct(confidence)} CI")
    except Exception:
        plt.close(fig)
        raise
    return save_figure(fig, path)


def final_bars(
    finals: Mapping[str, Any],
    path: str | Path,
    title: str = "",
    ylabel: str = "",
    *,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    figsize: tuple[float, float] = _FIGSIZE,
) -> Path:
    """Bar of the across-seed IQM per method, bootstrap CI error bar and seed dots.

    Args:
        finals: method name -> ``(n_seeds,)`` final results (one per seed).
        path: output PNG path.
        title, ylabel: figure texts.
        n_boot, confidence, seed: bootstrap settings (``seed`` also fixes the
            horizontal jitter of the dots).
        figsize: figure size in inches ``(width, height)``.

    Returns:
        The saved PNG's path.
    """
    func = "final_bars"
    _check_methods(finals, "finals", func)
    arrays = {name: _finite(v, f"finals[{name!r}]", func, 1) for name, v in finals.items()}
    rng = np.random.default_rng(seed)

    fig, ax = new_figure(figsize)
    try:
        for i, (_name, arr) in enumerate(arrays.items()):
            centre, low, high = _iqm_and_ci(arr, n_boot, confidence, seed)
            color = _color(i)
            ax.bar(i, float(centre), width=0.6, color=color, alpha=0.55, edgecolor=color)
            # Draw exactly [low, high]: a percentile interval need not contain the IQM.
            ax.errorbar(
                i,
                float(low + high) / 2.0,
                yerr=float(high - low) / 2.0,
                fmt="none",
                ecolor="black",
                elinewidth=1.2,
                capsize=5,
                zorder=3,
            )
            jitter = rng.uniform(-0.18, 0.18, size=arr.shape[0])
            ax.scatter(i + jitter, arr, s=12, color="black", alpha=0.7, zorder=4, linewidths=0)
        names = list(arrays)
        ax.set_xticks(np.arange(len(names)))
        long_names = sum(len(n) for n in names) > 40
        ax.set_xticklabels(
            [f"{n}\n(n={arrays[n].shape[0]})" for n in names],
            rotation=30 if long_names else 0,
            ha="right" if long_names else "center",
        )
        ax.set_xlim(-0.6, len(names) - 0.4)
        ax.set_title(title)
        ax.set_ylabel(ylabel)
        ax.text(
            0.99,
            0.99,
            f"IQM, {_pct(confidence)} bootstrap CI",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=7,
            color="0.3",
        )
    except Exception:
        plt.close(fig)
        raise
    return save_figure(fig, path)


def sweep_plot(
    x_values: Any,
    results: Mapping[str, Any],
    path: str | Path,
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    log_x: bool = False,
    *,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    figsize: tuple[float, float] = _FIGSIZE,
) -> Path:
    """Across-seed IQM (markers + line) and bootstrap band versus a swept parameter.

    Args:
        x_values: ``(n_x,)`` values of the swept parameter (``> 0`` if ``log_x``).
        results: method name -> ``(n_x, n_seeds)`` results; row ``i`` holds the
            seeds run at ``x_values[i]``.
        path: output PNG path.
        title, xlabel, ylabel: figure texts.
        log_x: logarithmic x axis.
        n_boot, confidence, seed: bootstrap settings.
        figsize: figure size in inches ``(width, height)``.

    Returns:
        The saved PNG's path.
    """
    func = "sweep_plot"
    _check_methods(results, "results", func)
    xs = _finite(x_values, "x_values", func, 1)
    if log_x and (xs <= 0).any():
        raise ValueError(f"{func}: log_x=True needs x_values > 0, got min {xs.min()}")
    arrays = {}
    for name, r in results.items():
        arr = _finite(r, f"results[{name!r}]", func, 2)
        if arr.shape[0] != xs.shape[0]:
            raise ValueError(
                f"{func}: results[{name!r}] has shape {arr.shape}, expected "
                f"({xs.shape[0]}, n_seeds) to match x_values"
            )
        arrays[name] = arr
    order = np.argsort(xs, kind="stable")

    fig, ax = new_figure(figsize)
    try:
        for i, (name, arr) in enumerate(arrays.items()):
            centre, low, high = _iqm_and_ci(arr.T, n_boot, confidence, seed)  # over seeds
            color = _color(i)
            ax.plot(
                xs[order],
                centre[order],
                marker="o",
                ms=4,
                color=color,
                lw=1.5,
                label=f"{name} (n={arr.shape[1]})",
            )
            ax.fill_between(xs[order], low[order], high[order], color=color, alpha=0.25, lw=0)
        if log_x:
            ax.set_xscale("log")
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, frameon=False, title=f"IQM ± {_pct(confidence)} CI")
    except Exception:
        plt.close(fig)
        raise
    return save_figure(fig, path)


def heatmap(
    values: Any,
    row_labels: Sequence[Any],
    col_labels: Sequence[Any],
    path: str | Path,
    title: str = "",
    cbar_label: str = "",
    *,
    cmap: str = "viridis",
    annotate: bool = True,
    fmt: str = ".3g",
    figsize: tuple[float, float] | None = None,
) -> Path:
    """Heatmap of a ``(n_rows, n_cols)`` table (e.g. a two-parameter sweep).

    Args:
        values: ``(n_rows, n_cols)``; NaN cells (missing runs) are left blank,
            inf is rejected, and at least one value must be finite.
        row_labels: ``n_rows`` labels (y axis, top to bottom).
        col_labels: ``n_cols`` labels (x axis, left to right).
        path: output PNG path.
        title, cbar_label: figure title and colour-bar label.
        cmap: matplotlib colormap name.
        annotate: write each cell's value (format ``fmt``) when the table has at
            most 400 cells.
        fmt: format spec for the annotations.
        figsize: inches ``(width, height)``; by default sized from the table.

    Returns:
        The saved PNG's path.
    """
    func = "heatmap"
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{func}: values must be numeric array-like ({err})") from None
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"{func}: values must be non-empty 2-D (n_rows, n_cols), got {arr.shape}")
    if np.isinf(arr).any():
        raise ValueError(f"{func}: values contains inf")
    if np.isnan(arr).all():
        raise ValueError(f"{func}: values is all NaN")
    n_rows, n_cols = arr.shape
    if len(row_labels) != n_rows or len(col_labels) != n_cols:
        raise ValueError(
            f"{func}: got {len(row_labels)} row / {len(col_labels)} col labels for values of "
            f"shape {arr.shape}"
        )
    if cmap not in matplotlib.colormaps:
        raise ValueError(f"{func}: unknown colormap {cmap!r}")
    if figsize is None:
        figsize = (min(14.0, 2.5 + 0.7 * n_cols), min(12.0, 1.5 + 0.5 * n_rows))

    fig, ax = new_figure(figsize)
    try:
        masked = np.ma.masked_invalid(arr)
        im = ax.imshow(masked, cmap=cmap, aspect="auto", interpolation="nearest")
        ax.grid(False)
        ax.set_xticks(np.arange(n_cols))
        ax.set_xticklabels([str(c) for c in col_labels])
        ax.set_yticks(np.arange(n_rows))
        ax.set_yticklabels([str(r) for r in row_labels])
        cbar = fig.colorbar(im, ax=ax)
        cbar.set_label(cbar_label)
        if annotate and arr.size <= 400:
            colormap = matplotlib.colormaps[cmap]
            for (r, c), v in np.ndenumerate(arr):
                if np.isnan(v):
                    continue
                red, green, blue, _ = colormap(im.norm(v))
                luminance = 0.299 * red + 0.587 * green + 0.114 * blue
                ax.text(
                    c,
                    r,
                    format(v, fmt),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="black" if luminance > 0.5 else "white",
                )
        ax.set_title(title)
    except Exception:
        plt.close(fig)
        raise
    return save_figure(fig, path)

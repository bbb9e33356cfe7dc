"""Smoke + content tests for spacemarl.analysis.plots (PNG files written and readable)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from spacemarl.analysis.plots import final_bars, heatmap, learning_curves, sweep_plot

TAB_BLUE = np.array([31, 119, 180])  # first tab10 colour, used for the first method


def _open_png(path: Path) -> tuple[tuple[int, int], np.ndarray]:
    assert path.is_file() and path.stat().st_size > 0
    with Image.open(path) as img:
        assert img.format == "PNG"
        size = img.size  # (width, height)
        rgb = np.asarray(img.convert("RGB")).astype(int)
    assert rgb.shape == (size[1], size[0], 3)
    return size, rgb


def _n_non_white(rgb: np.ndarray) -> int:
    return int((rgb.min(axis=-1) < 200).sum())


def _n_near(rgb: np.ndarray, colour: np.ndarray, tol: int = 40) -> int:
    return int((np.abs(rgb - colour).max(axis=-1) < tol).sum())


@pytest.fixture(autouse=True)
def _no_figure_leak() -> object:
    plt.close("all")
    yield
    assert plt.get_fignums() == [], "plot function left a figure open"


def _curves(rng: np.random.Generator, shift: float, n_seeds: int = 5, t: int = 40) -> np.ndarray:
    steps = rng.normal(0.1 + shift, 0.3, size=(n_seeds, t))
    return steps.cumsum(axis=1)


def test_learning_curves_writes_png(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1e6, 40)
    out = learning_curves(
        {"ippo": _curves(rng, 0.0), "mappo": _curves(rng, 0.1, n_seeds=3)},
        x,
        tmp_path / "nested" / "curves.png",
        "Rover return",
        "env steps",
        "return",
        reference_lines={"oracle": 8.0, "paper": 5.0},
        n_boot=200,
    )
    assert isinstance(out, Path) and out == tmp_path / "nested" / "curves.png"
    (w, h), rgb = _open_png(out)
    assert w > h  # default 5 x 3.5 in figure
    assert _n_non_white(rgb) > 2000
    assert _n_near(rgb, TAB_BLUE) > 50  # the first method's line/band is drawn


def test_final_bars_writes_png(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    finals = {"a": rng.normal(5, 1, 10), "b": rng.normal(3, 1, 10), "c": rng.normal(-1, 2, 4)}
    out = final_bars(finals, tmp_path / "bars.png", "Final return", "return", n_boot=200)
    (w, h), rgb = _open_png(out)
    assert w > h
    assert _n_non_white(rgb) > 2000
    assert _n_near(rgb, TAB_BLUE, tol=80) > 200  # the first (translucent) bar


def test_final_bars_single_seed_and_constant(tmp_path: Path) -> None:
    out = final_bars({"only": np.array([2.0]), "flat": np.full(3, 1.0)}, tmp_path / "b.png")
    _open_png(out)


def test_sweep_plot_writes_png_linear_and_log(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    xs = np.array([1e-4, 3e-4, 1e-3, 3e-3])
    results = {
        "lr": rng.normal(size=(4, 6)) + np.arange(4)[:, None],
        "lr2": rng.normal(size=(4, 3)),
    }
    for log_x in (False, True):
        out = sweep_plot(
            xs,
            results,
            tmp_path / f"sweep_{log_x}.png",
            "LR sweep",
            "lr",
            "return",
            log_x=log_x,
            n_boot=200,
        )
        (w, h), rgb = _open_png(out)
        assert w > h
        assert _n_non_white(rgb) > 2000
        assert _n_near(rgb, TAB_BLUE) > 50


def test_heatmap_writes_png_with_expected_orientation(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    wide = rng.normal(size=(3, 10))
    wide[1, 2] = np.nan  # a missing cell is allowed
    out = heatmap(wide, ["a", "b", "c"], list(range(10)), tmp_path / "wide.png", "wide", "return")
    (w, h), rgb = _open_png(out)
    assert w > h
    assert _n_non_white(rgb) > 5000

    tall = rng.normal(size=(10, 2))
    out = heatmap(tall, [f"r{i}" for i in range(10)], ["x", "y"], tmp_path / "tall.png", "t", "v")
    (w, h), rgb = _open_png(out)
    assert h > w
    assert _n_non_white(rgb) > 5000


def test_heatmap_constant_values(tmp_path: Path) -> None:
    _open_png(heatmap(np.ones((2, 2)), ["a", "b"], ["c", "d"], tmp_path / "c.png", "", ""))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda p: learning_curves({}, np.arange(3), p), "non-empty"),
        (lambda p: learning_curves({"a": np.zeros((2, 4))}, np.arange(3), p), "match x"),
        (lambda p: learning_curves({"a": np.zeros(3)}, np.arange(3), p), "2-D"),
        (lambda p: learning_curves({"a": np.full((2, 3), np.nan)}, np.arange(3), p), "NaN"),
        (
            lambda p: learning_curves(
                {"a": np.zeros((2, 3))}, np.arange(3), p, reference_lines={"r": np.inf}
            ),
            "finite",
        ),
        (lambda p: final_bars({}, p), "non-empty"),
        (lambda p: final_bars({"a": np.array([])}, p), "empty"),
        (lambda p: final_bars({"a": np.zeros((2, 2))}, p), "1-D"),
        (lambda p: sweep_plot([1, 2], {"a": np.zeros((3, 4))}, p), "match x_values"),
        (lambda p: sweep_plot([0, 1], {"a": np.zeros((2, 4))}, p, log_x=True), "> 0"),
        (lambda p: heatmap(np.zeros((2, 3)), ["a"], ["x", "y", "z"], p), "labels"),
        (lambda p: heatmap(np.zeros(3), ["a"], ["x"], p), "2-D"),
        (lambda p: heatmap(np.array([[np.inf]]), ["a"], ["x"], p), "inf"),
        (lambda p: heatmap(np.array([[np.nan]]), ["a"], ["x"], p), "all NaN"),
        (lambda p: heatmap(np.zeros((1, 1)), ["a"], ["x"], p, cmap="nope"), "colormap"),
    ],
)
def test_plot_input_validation(tmp_path: Path, call: object, match: str) -> None:
    path = tmp_path / "bad.png"
    with pytest.raises(ValueError, match=match):
        call(path)  # type: ignore[operator]
    assert not path.exists()

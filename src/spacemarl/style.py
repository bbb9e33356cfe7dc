"""One figure style across spacemarl: figure creation, RGB conversion and GIF writing."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from PIL import Image

STYLE: Any = {
    "figure.dpi": 100,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "font.size": 9,
}


def new_figure(figsize: tuple[float, float] = (5.0, 3.5)) -> tuple[Any, Any]:
    """A matplotlib ``(figure, axes)`` in the project style."""
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=figsize)
    return fig, ax


def figure_to_rgb(fig: Any) -> np.ndarray:
    """Rasterise and close ``fig``; returns ``(H, W, 3) uint8``."""
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    plt.close(fig)
    return np.ascontiguousarray(rgba[..., :3])


def save_figure(fig: Any, path: str | Path) -> Path:
    """Save ``fig`` as PNG to ``path`` (parents created) and close it."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight", dpi=120)
    plt.close(fig)
    return out


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: int = 8) -> str:
    """Write ``frames`` (each ``(H, W, 3) uint8``) as a looping GIF; returns the path."""
    if not frames:
        raise ValueError("save_gif: no frames")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(f, np.uint8)) for f in frames]
    images[0].save(
        out,
        save_all=True,
        append_images=images[1:],
        duration=int(1000 / fps),
        loop=0,
        optimize=False,
    )
    return str(out)

"""Rendering of EOS episodes: orbits, targets (red), the ground station (green), satellites
with memory bars. Frames are ``(H, W, 3) uint8``; episodes go to GIF, single frames to PNG."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.envs.eos.generator import station_cells
from spacemarl.style import figure_to_rgb, new_figure, save_gif

TARGET_COLOR = "#d62728"
STATION_COLOR = "#2ca02c"


def cell_coordinates(env: Any) -> np.ndarray:
    """``(C, 2)`` plot coordinates of every orbit cell.

    ``parallel``: segment i is a ring of radius ``1 + 0.45 i``; ``single``: the segments form
    one ring of radius 1.5 (cell 0 at the top, running clockwise).
    """
    cells = np.arange(env.n_cells)
    length = env.segment_length
    if env.layout == "parallel":
        radius = 1.0 + 0.45 * (cells // length)
        angle = 2 * np.pi * (cells % length) / length
    else:
        radius = np.full(cells.shape, 1.5)
        angle = 2 * np.pi * cells / env.n_cells
    return np.stack([radius * np.sin(angle), radius * np.cos(angle)], axis=-1)


def render_frame(env: Any, params: Any, state: Any, title: str = "") -> np.ndarray:
    """An RGB frame ``(H, W, 3) uint8`` of one unbatched ``EOSState``.

    Args:
        env: the :class:`~spacemarl.envs.eos.env.EOSEnv`.
        params: its parameters.
        state: the state to draw.
        title: text above the orbits (default: step and team totals).
    """
    fig, ax = new_figure(figsize=(6.4, 4.0))
    ax.set_position((0.02, 0.04, 0.6, 0.86))
    xy = cell_coordinates(env)
    # orbits: one closed ring per segment (parallel) or one ring with segment ticks (single)
    length = env.segment_length
    rings = range(env.n_segments) if env.layout == "parallel" else [None]
    for segment in rings:
        ring = xy if segment is None else xy[segment * length : (segment + 1) * length]
        line = np.concatenate([ring, ring[:1]])
        ax.plot(line[:, 0], line[:, 1], color="#9e9e9e", lw=0.8, zorder=1)
    if env.layout == "single":
        for start in xy[::length]:
            ax.plot([0.92 * start[0], 1.08 * start[0]], [0.92 * start[1], 1.08 * start[1]], "k-")
    # ground-station window and targets
    window = np.asarray(station_cells(params, env.n_segments, env.segment_length))
    ax.scatter(xy[window, 0], xy[window, 1], s=22, c=STATION_COLOR, marker="s", zorder=2)
    centre = xy[int(params.gs_segment) * env.segment_length + int(params.gs_offset)]
    ax.annotate("GS", 1.18 * centre, color=STATION_COLOR, ha="center", va="center", fontsize=8)
    targets = np.asarray(state.targets)
    ax.scatter(xy[targets, 0], xy[targets, 1], s=10, c=TARGET_COLOR, zorder=2)
    # satellites
    position = np.asarray(state.position)
    alive = np.asarray(state.alive)
    colors = [f"C{i % 10}" if alive[i] else "grey" for i in range(env.num_agents)]
    ax.scatter(
        xy[position, 0], xy[position, 1], s=70, c=colors, marker="D", edgecolors="k", zorder=3
    )
    for i, p in enumerate(position):
        ax.annotate(str(i), 0.86 * xy[p], ha="center", va="center", fontsize=7, zorder=3)
    extent = 1.25 * float(np.abs(xy).max())
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_axis_off()
    captured = int(np.sum(np.asarray(state.captured)))
    downlinked = int(np.sum(np.asarray(state.downlinked)))
    ax.set_title(
        title or f"eos  t = {int(state.time)}  captured {captured}  downlinked {downlinked}",
        fontsize=9,
    )
    # memory bars
    bars = fig.add_axes((0.7, 0.2, 0.27, 0.6))
    capacity = float(params.memory_capacity)
    stored = np.asarray(state.stored, np.float64)
    rows = np.arange(env.num_agents)
    bars.barh(rows, np.full(rows.shape, capacity), color="#eeeeee", edgecolor="#9e9e9e")
    bars.barh(rows, stored, color=colors)
    bars.set_yticks(rows, [f"sat {i}" for i in rows])
    bars.set_xlim(0, capacity)
    bars.invert_yaxis()
    bars.set_xlabel("memory used", fontsize=8)
    return figure_to_rgb(fig)


def render_episode(
    env: Any, params: Any, states: Sequence[Any], path: str | Path, fps: int = 8
) -> str:
    """Write a GIF of ``states`` (one frame per state) to ``path``; returns the path."""
    return save_gif([render_frame(env, params, s) for s in states], path, fps)


def save_png(env: Any, params: Any, state: Any, path: str | Path) -> str:
    """Write one frame of ``state`` as a PNG to ``path``; returns the path."""
    from PIL import Image

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(render_frame(env, params, state)).save(out)
    return str(out)

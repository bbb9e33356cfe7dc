"""Rendering of rover episodes: POIs sized by value, rovers with headings and trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from spacemarl.style import figure_to_rgb, new_figure, save_gif


def render_frame(env: Any, params: Any, states: Sequence[Any], title: str = "") -> np.ndarray:
    """An RGB frame ``(H, W, 3) uint8`` of the last of ``states``, with the trajectories so far.

    Args:
        env: the :class:`~spacemarl.envs.rover.env.RoverEnv`.
        params: its parameters.
        states: the episode's states up to the frame (one unbatched ``RoverState`` each).
        title: text above the plot.
    """
    fig, ax = new_figure(figsize=(4.2, 4.2))
    width, height = float(params.world_width), float(params.world_height)
    last = states[-1]
    poi_pos = np.asarray(last.poi_positions)
    poi_val = np.asarray(last.poi_values)
    observed = np.asarray(last.best_objective) > 0
    sizes = 30 + 40 * poi_val / max(float(poi_val.max(initial=1.0)), 1e-9) * 4
    ax.scatter(
        poi_pos[:, 0],
        poi_pos[:, 1],
        s=sizes,
        c=np.where(observed, "#2ca02c", "#98df8a"),
        edgecolors="#1b5e20",
        linewidths=0.8,
        zorder=2,
        label="POI",
    )
    track = np.stack([np.asarray(s.positions) for s in states])  # (T, N, 2)
    colors = [f"C{i % 10}" for i in range(track.shape[1])]
    for i in range(track.shape[1]):
        ax.plot(track[:, i, 0], track[:, i, 1], color=colors[i], lw=0.8, alpha=0.7, zorder=1)
    pos = np.asarray(last.positions)
    heading = np.asarray(last.headings)
    alive = np.asarray(last.alive)
    arrow = 0.035 * max(width, height)
    for i in range(pos.shape[0]):
        ax.annotate(
            "",
            xy=(pos[i, 0] + arrow * np.cos(heading[i]), pos[i, 1] + arrow * np.sin(heading[i])),
            xytext=(pos[i, 0], pos[i, 1]),
            arrowprops={"arrowstyle": "-|>", "color": colors[i] if alive[i] else "grey", "lw": 1.2},
            zorder=3,
        )
        ax.plot(pos[i, 0], pos[i, 1], "o", ms=4, color=colors[i] if alive[i] else "grey", zorder=3)
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)
    ax.set_aspect("equal")
    ax.set_title(title or f"rover  t = {int(last.time)}", fontsize=9)
    return figure_to_rgb(fig)


def render_episode(env: Any, params: Any, states: Sequence[Any], path: str, fps: int = 8) -> str:
    """Write a GIF of ``states`` (one frame per state) to ``path``; returns the path."""
    frames = [render_frame(env, params, states[: t + 1]) for t in range(len(states))]
    return save_gif(frames, path, fps)

"""Rendering of ship-tracking episodes: the sea/land map with its ports (the red start port in
red), the ship and its wake, each satellite's ground track, nadir and camera footprint (solid
when it sees the ship). Frames are ``(H, W, 3) uint8``; episodes go to GIF, frames to PNG."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.style import figure_to_rgb, new_figure, save_gif

SEA_COLOR = (0.62, 0.79, 0.93)
LAND_COLOR = (0.55, 0.75, 0.45)
PORT_COLOR = "#1b5e20"
RED_PORT_COLOR = "#d62728"
SHIP_COLOR = "#111111"
# satellites avoid red (the red port) and green (land, ports)
SATELLITE_COLORS = ("C0", "C1", "C4", "C6", "C9", "C5", "C7", "C8")


def _wrapped_pieces(low: float, high: float, size: int) -> list[tuple[float, float]]:
    """The intervals of ``[low, high]`` (plot units) folded onto ``[0, size]`` (a torus)."""
    pieces = []
    for shift in (-size, 0, size):
        a, b = max(low + shift, 0.0), min(high + shift, float(size))
        if b > a:
            pieces.append((a, b))
    return pieces


def render_frame(env: Any, params: Any, states: Sequence[Any], title: str = "") -> np.ndarray:
    """An RGB frame ``(H, W, 3) uint8`` of the last of ``states``, with the ship's wake so far.

    Cell ``(x, y)`` is the unit square ``[x, x + 1] × [y, y + 1]`` with row 0 at the top, as
    the map's rows read. A footprint is drawn wrapped on the torus, the way it sees.

    Args:
        env: the :class:`~spacemarl.envs.ship_tracking.env.ShipTrackingEnv`.
        params: its parameters.
        states: the episode's states up to the frame (unbatched ``ShipTrackingState`` each).
        title: text above the map (default: step, coverage so far).
    """
    from matplotlib.patches import Rectangle

    last = states[-1]
    width, height = env.width, env.height
    map_index = int(np.asarray(last.map_index))
    land = np.asarray(env.land[map_index]).reshape(height, width)
    fig, ax = new_figure(figsize=(4.6, 4.8))
    image = np.where(land[..., None], np.array(LAND_COLOR), np.array(SEA_COLOR))
    ax.imshow(image, extent=(0, width, height, 0), interpolation="nearest", zorder=0)
    ports = np.asarray(env.port_cells[map_index])
    for i, cell in enumerate(ports):
        x, y = int(cell) % width, int(cell) // width
        color = RED_PORT_COLOR if i == 0 else PORT_COLOR
        ax.add_patch(Rectangle((x + 0.15, y + 0.15), 0.7, 0.7, color=color, zorder=1))
    # ground tracks: the line each nadir runs along (one period), dotted
    time = int(np.asarray(last.time))
    nadirs = np.asarray(env.nadirs(time, params))
    start = np.asarray(params.track_start)
    velocity = np.asarray(params.track_velocity)
    period = max(width, height)
    colors = [SATELLITE_COLORS[i % len(SATELLITE_COLORS)] for i in range(env.num_agents)]
    for i in range(env.num_agents):
        track = (start[i] + velocity[i] * np.arange(period)[:, None]) % (width, height)
        ax.scatter(track[:, 0] + 0.5, track[:, 1] + 0.5, s=2, color=colors[i], zorder=2)
    # footprints around nadir + tilt (wrapped), solid when the camera sees the ship
    half = float(params.footprint_half_width)
    tilt = np.asarray(last.tilt)
    sees = np.asarray(last.sees)
    alive = np.asarray(last.alive)
    for i in range(env.num_agents):
        cx, cy = nadirs[i] + tilt[i] + 0.5
        color = colors[i] if alive[i] else "grey"
        for x0, x1 in _wrapped_pieces(cx - half - 0.5, cx + half + 0.5, width):
            for y0, y1 in _wrapped_pieces(cy - half - 0.5, cy + half + 0.5, height):
                ax.add_patch(
                    Rectangle(
                        (x0, y0),
                        x1 - x0,
                        y1 - y0,
                        fill=bool(sees[i]),
                        alpha=0.35 if sees[i] else 0.9,
                        facecolor=color,
                        edgecolor=color,
                        lw=1.2,
                        zorder=3,
                    )
                )
        marker = "x" if not alive[i] else "^"
        ax.plot(nadirs[i, 0] + 0.5, nadirs[i, 1] + 0.5, marker, color=color, ms=6, zorder=4)
    # the ship and its wake
    cells = np.array([int(np.asarray(s.ship)) for s in states])
    wake = np.stack([cells % width, cells // width], axis=-1) + 0.5
    ax.plot(wake[:, 0], wake[:, 1], "-", color=SHIP_COLOR, lw=0.8, alpha=0.6, zorder=5)
    ax.plot(wake[-1, 0], wake[-1, 1], "o", color=SHIP_COLOR, ms=7, mfc="white", mew=2, zorder=6)
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.grid(False)
    ax.set_xticks([])
    ax.set_yticks([])
    covered = int(np.asarray(last.covered_steps))
    share = covered / time if time else 0.0
    ax.set_title(
        title or f"ship tracking  t = {time}  seen {covered}/{time} ({100 * share:.0f} %)",
        fontsize=9,
    )
    return figure_to_rgb(fig)


def render_episode(
    env: Any, params: Any, states: Sequence[Any], path: str | Path, fps: int = 6
) -> str:
    """Write a GIF of ``states`` (one frame per state, with the wake so far) to ``path``."""
    frames = [render_frame(env, params, states[: t + 1]) for t in range(len(states))]
    return save_gif(frames, path, fps)


def save_png(env: Any, params: Any, states: Sequence[Any], path: str | Path) -> str:
    """Write the frame of the last of ``states`` as a PNG to ``path``; returns the path."""
    from PIL import Image

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(render_frame(env, params, states)).save(out)
    return str(out)

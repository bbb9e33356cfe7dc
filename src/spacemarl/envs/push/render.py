"""Rendering of push-v0: the arena, goal regions (green), targets (labelled with the robots
they need), robots as discs with a heading line and their tracks so far (grey once removed by
a fault, hollow while down after a fall). Frames are ``(H, W, 3) uint8``, drawn outside jit."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from spacemarl.style import STYLE, figure_to_rgb

GOAL_COLOR = "#98df8a"
TARGET_COLORS = ("#ffbb78", "#ff7f0e", "#d62728", "#8c564b")  # by robots needed 1, 2, 3, 4+
ROBOT_COLOR = "#1f77b4"
REMOVED_COLOR = "#7f7f7f"


def draw_arena(ax: Any, env: Any, params: Any, states: Sequence[Any]) -> None:
    """The last of ``states`` on ``ax``, with every robot's track over ``states``."""
    from matplotlib.patches import Circle, Rectangle

    last = states[-1]
    size = float(params.arena_size)
    for x0, y0, x1, y1 in np.asarray(last.goals):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=GOAL_COLOR, zorder=0))
    sizes = np.asarray(params.target_size)
    needed = np.floor(np.asarray(params.target_friction)).astype(int) + 1
    targets, active = np.asarray(last.targets), np.asarray(last.active)
    for k, centre in enumerate(targets):
        if not active[k]:
            continue
        w, h = sizes[k]
        color = TARGET_COLORS[min(needed[k], len(TARGET_COLORS)) - 1]
        ax.add_patch(Rectangle((centre[0] - w / 2, centre[1] - h / 2), w, h, color=color, zorder=1))
        ax.text(centre[0], centre[1], str(needed[k]), ha="center", va="center", fontsize=7)
    track = np.stack([np.asarray(s.pose)[:, :2] for s in states])  # (T, N, 2)
    radius = float(params.robot_radius)
    pose = np.asarray(last.pose)
    working = np.asarray(last.working)
    up = np.asarray(env.alive(last))
    for i in range(env.num_agents):
        color = ROBOT_COLOR if working[i] else REMOVED_COLOR
        ax.plot(track[:, i, 0], track[:, i, 1], color=color, lw=0.6, alpha=0.4, zorder=2)
        ax.add_patch(
            Circle(
                (pose[i, 0], pose[i, 1]),
                radius,
                facecolor=color if up[i] or not working[i] else "none",
                edgecolor=color,
                zorder=3,
            )
        )
        tip = pose[i, :2] + 1.6 * radius * np.array([np.cos(pose[i, 2]), np.sin(pose[i, 2])])
        ax.plot([pose[i, 0], tip[0]], [pose[i, 1], tip[1]], color="k", lw=1.0, zorder=4)
    ax.set_xlim(0, size)
    ax.set_ylim(0, size)
    ax.set_aspect("equal")
    ax.grid(False)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(
        f"step {int(np.asarray(last.time))}: {int(np.asarray(last.deliveries))} delivered, "
        f"{int(np.asarray(last.falls))} falls"
    )


def render_frame(env: Any, params: Any, states: Sequence[Any]) -> np.ndarray:
    """An RGB frame ``(H, W, 3) uint8`` of the last of ``states`` (tracks over all of them).

    Args:
        env: the :class:`~spacemarl.envs.push.env.PushEnv`.
        params: its parameters.
        states: the episode's unbatched states up to the frame.
    """
    import matplotlib.pyplot as plt

    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(4.2, 4.4))
    draw_arena(ax, env, params, states)
    fig.tight_layout()
    return figure_to_rgb(fig)

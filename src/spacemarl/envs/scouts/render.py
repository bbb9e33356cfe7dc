"""Rendering of the scouts: the seed's Fig. 1 (the resource field, the cluster edges in blue,
the satellite prior and the scouts as arrows) and Fig. 2 (the map the team built: yellow high
concentration, green low, blue unmapped). Frames are ``(H, W, 3) uint8``, drawn outside jit."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from spacemarl.style import STYLE, figure_to_rgb

UNMAPPED_COLOR = "#1f4e99"
EDGE_COLOR = "#1f77b4"
SCOUT_COLOR = "#d62728"
DEAD_COLOR = "#7f7f7f"


def draw_field(ax: Any, env: Any, states: Sequence[Any]) -> None:
    """Fig. 1 on ``ax``: concentration (grey to brown), cluster edges (blue), suspected sites
    (real ``+``, fake ``x``; hollow once cleared), scouts' tracks and poses (arrows; grey when
    not alive)."""
    last = states[-1]
    g = env.grid_size
    conc = np.asarray(last.concentration)
    extent = (0, g, 0, g)
    ax.imshow(conc.T, origin="lower", extent=extent, cmap="YlOrBr", vmin=0.0, zorder=0)
    centres = np.arange(g) + 0.5
    if np.any(conc > 0):
        ax.contour(
            centres,
            centres,
            (conc > 0).T.astype(float),
            levels=[0.5],
            colors=EDGE_COLOR,
            linewidths=1.0,
            zorder=1,
        )
    sites = np.asarray(last.suspected)
    real = np.asarray(last.suspected_real)
    ax.scatter(
        sites[real, 0],
        sites[real, 1],
        marker="+",
        color="k",
        s=40,
        zorder=2,
        label="suspected (real)",
    )
    if np.any(~real):
        ax.scatter(
            sites[~real, 0],
            sites[~real, 1],
            marker="x",
            color="#9467bd",
            s=30,
            zorder=2,
            label="suspected (fake)",
        )
    track = np.stack([np.asarray(s.pose)[:, :2] for s in states])  # (T, N, 2)
    for i in range(env.num_agents):
        ax.plot(track[:, i, 0], track[:, i, 1], color=SCOUT_COLOR, lw=0.6, alpha=0.5, zorder=3)
    pose = np.asarray(last.pose)
    alive = np.asarray(last.alive)
    colors = [SCOUT_COLOR if a else DEAD_COLOR for a in alive]
    ax.quiver(
        pose[:, 0],
        pose[:, 1],
        np.cos(pose[:, 2]),
        np.sin(pose[:, 2]),
        color=colors,
        angles="xy",
        scale_units="xy",
        scale=0.5,
        width=0.012,
        zorder=4,
    )
    ax.set_xlim(0, g)
    ax.set_ylim(0, g)
    ax.set_aspect("equal")
    ax.grid(False)
    ax.set_title(f"field, step {int(np.asarray(last.time))}")
    ax.legend(loc="upper right", fontsize=6, framealpha=0.7)


def draw_team_map(ax: Any, env: Any, state: Any) -> None:
    """Fig. 2 on ``ax``: checked cells coloured by concentration (``summer``: green low,
    yellow high), unmapped cells blue."""
    from matplotlib.colors import ListedColormap

    g = env.grid_size
    conc = np.asarray(state.concentration)
    checked = np.asarray(state.checked)
    top = max(float(conc.max()), 1e-6)
    ax.imshow(
        np.ones((g, g)),
        origin="lower",
        extent=(0, g, 0, g),
        cmap=ListedColormap([UNMAPPED_COLOR]),
        zorder=0,
    )
    shown = np.ma.masked_where(~checked, conc)
    ax.imshow(
        shown.T, origin="lower", extent=(0, g, 0, g), cmap="summer", vmin=0.0, vmax=top, zorder=1
    )
    quality = float(np.sum(conc[checked]) / max(float(np.sum(conc)), 1e-12))
    ax.set_xlim(0, g)
    ax.set_ylim(0, g)
    ax.set_aspect("equal")
    ax.grid(False)
    ax.set_title(f"team map, R = {quality:.2f}")


def render_frame(env: Any, params: Any, states: Sequence[Any]) -> np.ndarray:
    """An RGB frame ``(H, W, 3) uint8`` of the last of ``states``: Fig. 1 (with the tracks so
    far) beside Fig. 2.

    Args:
        env: the :class:`~spacemarl.envs.scouts.env.ScoutsEnv`.
        params: its parameters (unused: the state holds the field).
        states: the episode's unbatched states up to the frame.
    """
    import matplotlib.pyplot as plt

    del params
    with plt.rc_context(STYLE):
        fig, (left, right) = plt.subplots(1, 2, figsize=(8.4, 4.2))
    draw_field(left, env, states)
    draw_team_map(right, env, states[-1])
    fig.tight_layout()
    return figure_to_rgb(fig)

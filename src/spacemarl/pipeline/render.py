"""Frames of an episode for any registered environment, and scripted episodes to draw.

The renderer comes from the environment registry: the registered ``renderer`` (which sees the
episode so far, e.g. the rover's trajectories), else the environment's own ``render`` of the
last state, else :func:`state_frame`, a plain view of the state's arrays, so an episode of any
environment — a toy task included — can be drawn. Scripted episodes play the registered
heuristic or uniform random actions within each agent's action mask.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from spacemarl.algos.common.rollout import step_key
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.registry import EnvEntry
from spacemarl.pipeline.evaluate import info_fields

Array = jax.Array
SCRIPTED = ("heuristic", "random")


def state_frame(states: Sequence[Any], title: str = "") -> np.ndarray:
    """An RGB frame ``(H, W, 3) uint8`` of ``states[-1]``: one heat strip per state array.

    The fallback for environments without a renderer: every numeric field (at most 8) is drawn
    as rows of cells with its values, ``time`` in the title.
    """
    from spacemarl.style import figure_to_rgb, new_figure

    last = states[-1]
    fields = {
        name: np.asarray(leaf, dtype=np.float64)
        for name, leaf in info_fields(last).items()
        if name != "time" and np.asarray(leaf).dtype.kind in "biuf"
    }
    shown = list(fields.items())[:8]
    fig, _ = new_figure(figsize=(5.0, 0.9 + 0.8 * max(len(shown), 1)))
    fig.clf()  # one row of axes per field instead of the single default axes
    fig.subplots_adjust(left=0.22, right=0.97)
    for i, (name, values) in enumerate(shown):
        ax = fig.add_subplot(len(shown), 1, i + 1)
        grid = values.reshape(1, -1) if values.ndim < 2 else values.reshape(values.shape[0], -1)
        ax.imshow(grid, aspect="auto", cmap="viridis")
        if grid.size <= 40:
            for (r, c), v in np.ndenumerate(grid):
                ax.text(c, r, f"{v:g}", ha="center", va="center", fontsize=7, color="white")
        ax.set_yticks([])
        ax.set_xticks([])
        ax.set_ylabel(name, rotation=0, ha="right", va="center", fontsize=8)
        ax.grid(False)
    time = np.asarray(getattr(last, "time", len(states) - 1))
    fig.suptitle(title or f"t = {int(time)}", fontsize=9)
    return figure_to_rgb(fig)


def frames(
    entry: EnvEntry, env: MultiAgentEnv[Any, Any], params: Any, states: Sequence[Any]
) -> list[np.ndarray]:
    """One RGB frame per state of an episode, drawn with ``entry``'s renderer (see module)."""
    if entry.renderer is not None:
        renderer = entry.renderer
        return [np.asarray(renderer(env, params, states[: t + 1])) for t in range(len(states))]
    if env.supports_render:
        return [np.asarray(env.render(state, params)) for state in states]
    return [state_frame(states[: t + 1]) for t in range(len(states))]


def random_actions(env: MultiAgentEnv[Any, Any], params: Any, key: Array, mask: Array) -> Array:
    """Uniform random team actions ``(num_agents, …)`` within every agent's ``mask`` row."""
    spec = env.action_spec(params)
    keys = jax.random.split(key, env.num_agents)
    return jax.vmap(spec.sample)(keys, mask)


def scripted_episode(
    entry: EnvEntry,
    env: MultiAgentEnv[Any, Any],
    params: Any,
    policy: str,
    key: Array,
    steps: int | None = None,
) -> list[Any]:
    """The states of one episode of the registered heuristic or of random actions.

    The episode uses the keys :func:`~spacemarl.algos.common.rollout.play_episode` uses for
    ``key``, so it is the evaluation episode of that key; it is stepped from Python (a jitted
    step at a time) because the heuristic reads the true state.

    Args:
        entry: the environment's registry entry (its ``heuristic``).
        env, params: the environment.
        policy: ``"heuristic"`` or ``"random"``.
        key: the episode's key.
        steps: stop after at most this many steps (``None``: at the episode's end).

    Returns:
        The unbatched states from the reset to the last step played.

    Raises:
        ValueError: an unknown ``policy``, or ``"heuristic"`` for an environment that
            registers none.
    """
    if policy not in SCRIPTED:
        raise ValueError(f"render: policy {policy!r} is not allowed here; expected {SCRIPTED}")
    heuristic = entry.heuristic
    if policy == "heuristic" and heuristic is None:
        raise ValueError(
            f"{entry.env_id} registers no heuristic policy; use --policy random, or register "
            "one with core.registry.register(..., heuristic=...)"
        )

    def act(state: Any, ts: Any, k: Array) -> Array:
        if heuristic is not None and policy == "heuristic":
            return jnp.asarray(heuristic(env, state, params))
        return random_actions(env, params, k, ts.action_mask)

    def step(state: Any, ts: Any, k: Array) -> tuple[Any, Any]:
        k_act, k_step = jax.random.split(k)
        return env.step_once(step_key(k_step), state, act(state, ts, k_act), params)

    key_reset, key_run = jax.random.split(key)
    state, ts = jax.jit(env.reset)(key_reset, params)
    step_fn = jax.jit(step)
    states = [jax.device_get(state)]
    limit = env.max_steps if steps is None else min(steps, env.max_steps)
    for k in jax.random.split(key_run, env.max_steps)[:limit]:
        state, ts = step_fn(state, ts, k)
        states.append(jax.device_get(state))
        if bool(ts.terminated | ts.truncated):
            break
    return states

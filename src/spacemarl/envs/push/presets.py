"""Named push scenarios (the seed's tasks and VMAS transport's) and the registry factory.

Frictions are in robot pushes: a target needing ``n`` robots has ``n − ½`` (SPEC §4), except
the main task's bar, whose three masses are three frictions: 10 kg ``0.9`` (one robot moves it
when pushing almost straight, "possible, although difficult"), 15 kg ``1.5`` and 20 kg ``1.8``
(two robots needed; the heavier moves slower). The masses are labels only.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any

import numpy as np

from spacemarl.core.params import split_settings
from spacemarl.envs.push.env import PushEnv, PushParams

PRESETS: tuple[str, ...] = (
    "carry-to-goal",
    "push-single",
    "push-multi",
    "push-heavy-10",
    "push-heavy-15",
    "push-heavy-20",
    "transport-like",
)
"""``carry-to-goal``: seed §5.1, one robot carries a ball (attaches on contact) to a 10 × 10
goal placed at random. ``push-single``: §5.2, one robot pushes a 6 × 6 cube to a goal strip on
the left or right. ``push-multi``: §5.3, 3 robots, 6 cubes needing 1 / 1 / 2 / 2 / 3 / 3
robots (the seed's 10 / 150 / 250 kg), removed when delivered, the episode ends when all are.
``push-heavy-10/15/20``: ch. 6–7, 2 robots, the 20 × 1 bar, goal strips at the bottom and top,
the bar respawns after each delivery. ``transport-like``: VMAS ``transport``, 4 robots, one
16 × 16 package needing 3 of them, a 10 × 10 goal at a random place in the upper half."""

CONSTRUCTOR_ARGS = tuple(p for p in inspect.signature(PushEnv.__init__).parameters if p != "self")
PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(PushParams))

HEAVY_FRICTION = {"push-heavy-10": 0.9, "push-heavy-15": 1.5, "push-heavy-20": 1.8}
LEFT_STRIP = [[0.0, 0.0, 5.0, 100.0]]  # mirrored to the right side with probability 1/2


def _random_starts(n: int, centre: tuple[float, float]) -> np.ndarray:
    """``(n, 3)`` start poses at ``centre`` spread 6 apart in x (for ``start_jitter``)."""
    xs = centre[0] + 6.0 * (np.arange(n) - (n - 1) / 2)
    return np.stack([xs, np.full(n, centre[1]), np.full(n, math.pi / 2)], -1).astype(np.float32)


def preset_settings(preset: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Constructor settings and parameter fields of a preset."""
    if preset == "carry-to-goal":
        env = {"num_agents": 1, "n_targets": 1, "n_goals": 1, "max_steps": 200}
        env.update(respawn_targets=False, attach=True)
        return env, {
            "target_size": [[3.0, 3.0]],
            "target_friction": [0.5],
            "spawn_box": [10.0, 10.0, 90.0, 90.0],
            "goal_rects": [[45.0, 45.0, 55.0, 55.0]],
            "goal_shift": [[40.0, 40.0]],
            "start_poses": _random_starts(1, (50.0, 50.0)),
            "start_jitter": 40.0,
            "heading_jitter": math.pi,
        }
    if preset == "push-single":
        env = {"num_agents": 1, "n_targets": 1, "n_goals": 1, "max_steps": 300}
        env.update(respawn_targets=False)
        return env, {
            "target_size": [[6.0, 6.0]],
            "target_friction": [0.5],
            "spawn_box": [20.0, 15.0, 80.0, 85.0],
            "goal_rects": LEFT_STRIP,
            "goal_shift": [[0.0, 0.0]],
            "goal_mirror_prob": 0.5,
            "start_poses": _random_starts(1, (50.0, 50.0)),
            "start_jitter": 40.0,
            "heading_jitter": math.pi,
        }
    if preset == "push-multi":
        env = {"num_agents": 3, "n_targets": 6, "n_goals": 1, "max_steps": 500}
        env.update(respawn_targets=False)
        needed = np.array([1, 1, 2, 2, 3, 3], np.float32)
        side = 5.0 * needed + 1.0  # room for `needed` robots side by side on one face
        return env, {
            "target_size": np.stack([side, side], -1),
            "target_friction": needed - 0.5,
            "spawn_box": [15.0, 5.0, 85.0, 95.0],
            "goal_rects": LEFT_STRIP,
            "goal_shift": [[0.0, 0.0]],
            "goal_mirror_prob": 0.5,
            "start_poses": _random_starts(3, (50.0, 50.0)),
            "start_jitter": 40.0,
            "heading_jitter": math.pi,
        }
    if preset in HEAVY_FRICTION:
        env = {"num_agents": 2, "n_targets": 1, "n_goals": 2, "max_steps": 500}
        return env, {
            "target_size": [[20.0, 1.0]],
            "target_friction": [HEAVY_FRICTION[preset]],
            "spawn_box": [15.0, 10.0, 85.0, 90.0],
            "goal_rects": [[0.0, 0.0, 100.0, 5.0], [0.0, 95.0, 100.0, 100.0]],
            "goal_shift": [[0.0, 0.0], [0.0, 0.0]],
            "start_poses": [[35.0, 50.0, math.pi / 2], [65.0, 50.0, math.pi / 2]],
        }
    if preset == "transport-like":
        env = {"num_agents": 4, "n_targets": 1, "n_goals": 1, "max_steps": 200}
        env.update(respawn_targets=False)
        starts = np.stack(
            [np.array([20.0, 40.0, 60.0, 80.0]), np.full(4, 8.0), np.full(4, math.pi / 2)], -1
        )
        return env, {
            "target_size": [[16.0, 16.0]],
            "target_friction": [2.5],
            "spawn_box": [20.0, 20.0, 80.0, 40.0],
            "goal_rects": [[45.0, 70.0, 55.0, 80.0]],
            "goal_shift": [[35.0, 15.0]],
            "start_poses": starts.astype(np.float32),
            "start_jitter": 5.0,
            "heading_jitter": math.pi,
        }
    raise ValueError(f"push: unknown preset {preset!r}; expected one of {PRESETS}")


def make_push(preset: str = "push-heavy-15", **overrides: Any) -> tuple[PushEnv, PushParams]:
    """Build a preset; ``overrides`` may set constructor arguments or parameter fields.

    A preset's array fields fit its numbers of robots, targets and goals; overriding one of
    those numbers without the matching arrays falls back to the arrays of
    :func:`~spacemarl.envs.push.env.default_fields` for them.

    Raises:
        ValueError: an unknown preset or setting (the message lists both kinds of names).
    """
    env_kwargs, param_kwargs = preset_settings(preset)
    extra_env, extra_params = split_settings("push", overrides, CONSTRUCTOR_ARGS, PARAM_FIELDS)
    resized = {k for k in ("num_agents", "n_targets", "n_goals") if k in extra_env}
    drop = {
        "num_agents": ("start_poses",),
        "n_targets": ("target_size", "target_friction"),
        "n_goals": ("goal_rects", "goal_shift"),
    }
    for name in resized:
        if extra_env[name] != env_kwargs.get(name):
            for field in drop[name]:
                param_kwargs.pop(field, None)
    env_kwargs.update(extra_env)
    param_kwargs.update(extra_params)
    env = PushEnv(**env_kwargs)
    return env, env.make_params(**param_kwargs)

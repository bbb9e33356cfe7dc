"""Named rover scenarios (SPEC ROVER DETAILS) and the registry factory."""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

import numpy as np

from spacemarl.core.params import split_settings
from spacemarl.envs.rover.env import RoverEnv, RoverParams

PRESETS: tuple[str, ...] = ("paper-fig4", "random", "coupled")


def paper_fig4_layout(seed: int = 2014) -> tuple[np.ndarray, np.ndarray]:
    """The seed's Fig. 4 layout on a 40 × 40 world, drawn once from ``seed``.

    12 POIs of value 1 uniform over the left third and one POI of value 10 uniform over the
    right third (kept 2 units from the walls). Returns positions ``(13, 2)`` and values ``(13,)``.
    """
    rng = np.random.default_rng(seed)
    small = np.stack([rng.uniform(2.0, 40.0 / 3.0, 12), rng.uniform(2.0, 38.0, 12)], -1)
    big = np.array([[rng.uniform(80.0 / 3.0, 38.0), rng.uniform(2.0, 38.0)]])
    positions = np.concatenate([small, big]).astype(np.float32)
    values = np.concatenate([np.ones(12), [10.0]]).astype(np.float32)
    return positions, values


def coupled_layout(seed: int = 2016) -> tuple[np.ndarray, np.ndarray]:
    """6 POIs on a 30 × 30 world, values 1–10, drawn once from ``seed`` (kept 3 units in)."""
    rng = np.random.default_rng(seed)
    positions = rng.uniform(3.0, 27.0, (6, 2)).astype(np.float32)
    values = rng.uniform(1.0, 10.0, 6).round(1).astype(np.float32)
    return positions, values


def preset_settings(preset: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Constructor settings and parameter fields of a preset."""
    if preset == "paper-fig4":
        positions, values = paper_fig4_layout()
        return (
            {"n_rovers": 8, "n_pois": 13, "max_steps": 40, "poi_layout": "fixed"},
            {"poi_positions": positions, "poi_values": values},
        )
    if preset == "random":
        return (
            {"n_rovers": 8, "n_pois": 12, "max_steps": 40, "poi_layout": "random"},
            {},
        )
    if preset == "coupled":
        positions, values = coupled_layout()
        return (
            {"n_rovers": 9, "n_pois": 6, "max_steps": 30, "coupling": 3, "poi_layout": "fixed"},
            {
                "world_width": 30.0,
                "world_height": 30.0,
                "start_x": 15.0,
                "start_y": 15.0,
                "observation_radius": 4.0,
                "poi_positions": positions,
                "poi_values": values,
            },
        )
    raise ValueError(f"rover: unknown preset {preset!r}; expected one of {PRESETS}")


CONSTRUCTOR_ARGS = tuple(p for p in inspect.signature(RoverEnv.__init__).parameters if p != "self")
PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(RoverParams))


def make_rover(preset: str = "paper-fig4", **overrides: Any) -> tuple[RoverEnv, RoverParams]:
    """Build a rover preset; ``overrides`` may set constructor arguments or parameter fields.

    Changing ``n_pois`` of a fixed-layout preset needs new ``poi_positions``/``poi_values``.
    """
    env_kwargs, param_kwargs = preset_settings(preset)
    extra_env, extra_params = split_settings("rover", overrides, CONSTRUCTOR_ARGS, PARAM_FIELDS)
    env_kwargs.update(extra_env)
    param_kwargs.update(extra_params)
    env = RoverEnv(**env_kwargs)
    return env, env.make_params(**param_kwargs)

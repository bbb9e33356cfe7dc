"""Named ship-tracking scenarios (the seed's two experiments) and the registry factory."""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

from spacemarl.core.params import split_settings
from spacemarl.envs.ship_tracking.env import ShipTrackingEnv, ShipTrackingParams

PRESETS: tuple[str, ...] = ("exp1", "exp2")
"""``exp1``: the ship shuttles between two ports; ``exp2``: it starts at the red port and sails
between all ports at random. Both: 4 satellites, the default map, 50 steps, discrete actions
(``action_type="continuous"`` for the continuous version)."""

CONSTRUCTOR_ARGS = tuple(
    p for p in inspect.signature(ShipTrackingEnv.__init__).parameters if p != "self"
)
PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(ShipTrackingParams))


def preset_settings(preset: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Constructor settings and parameter fields of a preset."""
    if preset == "exp1":
        return {"ship_route": "shuttle"}, {}
    if preset == "exp2":
        return {"ship_route": "random"}, {}
    raise ValueError(f"ship-tracking: unknown preset {preset!r}; expected one of {PRESETS}")


def make_ship_tracking(
    preset: str = "exp1", **overrides: Any
) -> tuple[ShipTrackingEnv, ShipTrackingParams]:
    """Build a preset; ``overrides`` may set constructor arguments or parameter fields.

    Raises:
        ValueError: an unknown preset or setting (the message lists both kinds of names).
    """
    env_kwargs, param_kwargs = preset_settings(preset)
    extra_env, extra_params = split_settings(
        "ship-tracking", overrides, CONSTRUCTOR_ARGS, PARAM_FIELDS
    )
    env_kwargs.update(extra_env)
    param_kwargs.update(extra_params)
    env = ShipTrackingEnv(**env_kwargs)
    return env, env.make_params(**param_kwargs)

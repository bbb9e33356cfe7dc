"""Named scout scenarios and the registry factory."""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

from spacemarl.core.params import split_settings
from spacemarl.envs.scouts.env import ScoutsEnv, ScoutsParams

PRESETS: tuple[str, ...] = ("seed", "small", "small-fake", "small-low")
"""``seed``: the seed's domain (64 × 64 cells, 5 real clusters, 6 scouts, 400 ticks, 4 ticks
per decision, size 1.0, spread 20, faults off). ``small``: a 16 × 16 world, 2 clusters, 3
scouts, 40 ticks (10 decisions) for tests. ``small-fake``: ``small`` with 3 fake groups, the
binary agent id, sensor failure 0.1 and agent failure 0.15 (the seed's rate).
``small-low``: ``small`` under low-level control (40 ticks, one per step)."""

DEFAULT_CLUSTER_SIZE = ScoutsParams().cluster_size
CONSTRUCTOR_ARGS = tuple(p for p in inspect.signature(ScoutsEnv.__init__).parameters if p != "self")
PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(ScoutsParams))

_SMALL_ENV: dict[str, Any] = {"num_agents": 3, "n_real": 2, "grid_size": 16, "episode_ticks": 40}
_SMALL_PARAMS: dict[str, Any] = {"cluster_spread": 5.0}


def preset_settings(preset: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Constructor settings and parameter fields of a preset."""
    if preset == "seed":
        return {}, {}
    if preset == "small":
        return dict(_SMALL_ENV), dict(_SMALL_PARAMS)
    if preset == "small-fake":
        faults = {"sensor_dropout": 0.1, "dead_at_start_prob": 0.15}
        return {**_SMALL_ENV, "n_fake": 3, "agent_id": True}, {**_SMALL_PARAMS, **faults}
    if preset == "small-low":
        return {**_SMALL_ENV, "control": "low"}, dict(_SMALL_PARAMS)
    raise ValueError(f"scouts: unknown preset {preset!r}; expected one of {PRESETS}")


def make_scouts(preset: str = "seed", **overrides: Any) -> tuple[ScoutsEnv, ScoutsParams]:
    """Build a preset; ``overrides`` may set constructor arguments or parameter fields.

    Raises:
        ValueError: an unknown preset or setting (the message lists both kinds of names).
    """
    env_kwargs, param_kwargs = preset_settings(preset)
    extra_env, extra_params = split_settings("scouts", overrides, CONSTRUCTOR_ARGS, PARAM_FIELDS)
    env_kwargs.update(extra_env)
    param_kwargs.update(extra_params)
    # the field's window fits the parameters' own cluster size unless asked otherwise (a
    # size that is not a valid number is left to ScoutsParams' validation to name)
    size = param_kwargs.get("cluster_size", DEFAULT_CLUSTER_SIZE)
    if isinstance(size, int | float) and not isinstance(size, bool) and 0.1 <= size <= 4.0:
        env_kwargs.setdefault("max_cluster_size", float(size))
    env = ScoutsEnv(**env_kwargs)
    return env, env.make_params(**param_kwargs)

"""Ship tracking by a satellite constellation (seed 004)."""

from spacemarl.envs.ship_tracking.env import (
    ACTIONS,
    ShipTrackingEnv,
    ShipTrackingMetrics,
    ShipTrackingParams,
    ShipTrackingState,
    default_tracks,
    wrapped_offset,
)
from spacemarl.envs.ship_tracking.heuristics import (
    SCRIPTED_POLICIES,
    heuristic_policy,
    oracle_policy,
    random_policy,
)
from spacemarl.envs.ship_tracking.maps import DEFAULT_MAP, ShipMap, parse_map, routing_table
from spacemarl.envs.ship_tracking.presets import PRESETS, make_ship_tracking

__all__ = [
    "ACTIONS",
    "DEFAULT_MAP",
    "PRESETS",
    "SCRIPTED_POLICIES",
    "ShipMap",
    "ShipTrackingEnv",
    "ShipTrackingMetrics",
    "ShipTrackingParams",
    "ShipTrackingState",
    "default_tracks",
    "heuristic_policy",
    "make_ship_tracking",
    "oracle_policy",
    "parse_map",
    "random_policy",
    "routing_table",
    "wrapped_offset",
]

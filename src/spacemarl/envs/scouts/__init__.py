"""Lunar mining scouts (seed 002)."""

from spacemarl.envs.scouts.env import (
    ACTIONS,
    ScoutsEnv,
    ScoutsMetrics,
    ScoutsParams,
    ScoutsState,
    binary_ids,
    frontier_cells,
)
from spacemarl.envs.scouts.generator import cluster_field, sample_field, sample_prior
from spacemarl.envs.scouts.heuristics import SCRIPTED_POLICIES, heuristic_policy, random_policy
from spacemarl.envs.scouts.presets import PRESETS, make_scouts

__all__ = [
    "ACTIONS",
    "PRESETS",
    "SCRIPTED_POLICIES",
    "ScoutsEnv",
    "ScoutsMetrics",
    "ScoutsParams",
    "ScoutsState",
    "binary_ids",
    "cluster_field",
    "frontier_cells",
    "heuristic_policy",
    "make_scouts",
    "random_policy",
    "sample_field",
    "sample_prior",
]

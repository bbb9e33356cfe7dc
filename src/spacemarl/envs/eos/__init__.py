"""The Earth-observation satellite constellation (seed 001)."""

from spacemarl.envs.eos.env import (
    ACTIONS,
    EOSEnv,
    EOSMetrics,
    EOSParams,
    EOSState,
    derive_max_steps,
)
from spacemarl.envs.eos.heuristics import heuristic_policy, random_policy
from spacemarl.envs.eos.presets import COVERAGE, PRESETS, make_eos

__all__ = [
    "ACTIONS",
    "COVERAGE",
    "PRESETS",
    "EOSEnv",
    "EOSMetrics",
    "EOSParams",
    "EOSState",
    "derive_max_steps",
    "heuristic_policy",
    "make_eos",
    "random_policy",
]

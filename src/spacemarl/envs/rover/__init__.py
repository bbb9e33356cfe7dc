"""The continuous rover domain (seed 000)."""

from spacemarl.envs.rover.env import RoverEnv, RoverMetrics, RoverParams, RoverState
from spacemarl.envs.rover.heuristics import heuristic_policy, random_policy
from spacemarl.envs.rover.objective import Participation, RoverSummary
from spacemarl.envs.rover.presets import PRESETS, make_rover

__all__ = [
    "PRESETS",
    "Participation",
    "RoverEnv",
    "RoverMetrics",
    "RoverParams",
    "RoverState",
    "RoverSummary",
    "heuristic_policy",
    "make_rover",
    "random_policy",
]

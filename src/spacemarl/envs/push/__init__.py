"""Collaborative push (seed 003): robots push quasi-static targets to goal regions."""

from spacemarl.envs.push.env import (
    REWARDS,
    PushEnv,
    PushMetrics,
    PushParams,
    PushState,
    default_fields,
    disc_overlaps,
    disc_rect_contact,
    goal_point,
    rects_overlap,
    robots_needed,
    shaping_reward,
)
from spacemarl.envs.push.heuristics import SCRIPTED_POLICIES, heuristic_policy, random_policy
from spacemarl.envs.push.presets import PRESETS, make_push

__all__ = [
    "PRESETS",
    "REWARDS",
    "SCRIPTED_POLICIES",
    "PushEnv",
    "PushMetrics",
    "PushParams",
    "PushState",
    "default_fields",
    "disc_overlaps",
    "disc_rect_contact",
    "goal_point",
    "heuristic_policy",
    "make_push",
    "random_policy",
    "rects_overlap",
    "robots_needed",
    "shaping_reward",
]

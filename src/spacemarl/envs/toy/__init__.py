"""Tiny known-answer environments for testing learners: a bandit, a corridor, a cooperative
matrix game, the QMIX two-step game, a continuous point-to-goal task, a posthumous-credit
task and a hidden-offset task for centralised critics (each module documents its known optimum)."""

from spacemarl.envs.toy.bandit import PRESETS as BANDIT_PRESETS
from spacemarl.envs.toy.bandit import BanditEnv, BanditMetrics, BanditParams, make_bandit
from spacemarl.envs.toy.corridor import PRESETS as CORRIDOR_PRESETS
from spacemarl.envs.toy.corridor import (
    CorridorEnv,
    CorridorMetrics,
    CorridorParams,
    make_corridor,
)
from spacemarl.envs.toy.hidden_offset import HiddenOffsetEnv, make_hidden_offset

__all__ = [
    "BANDIT_PRESETS",
    "CORRIDOR_PRESETS",
    "BanditEnv",
    "BanditMetrics",
    "BanditParams",
    "CorridorEnv",
    "CorridorMetrics",
    "CorridorParams",
    "HiddenOffsetEnv",
    "make_bandit",
    "make_corridor",
    "make_hidden_offset",
]

"""Learners under one protocol (:mod:`spacemarl.algos.api`); importing this registers them."""

from spacemarl.algos import a2c as _a2c  # noqa: F401  (registers "a2c")
from spacemarl.algos import annealing as _annealing  # noqa: F401  (registers "annealing")
from spacemarl.algos import ccea as _ccea  # noqa: F401  (registers "ccea")
from spacemarl.algos import dqn as _dqn  # noqa: F401  (registers "dqn")
from spacemarl.algos import maddpg as _maddpg  # noqa: F401  (registers "maddpg" and "matd3")
from spacemarl.algos import mapoca as _mapoca  # noqa: F401  (registers "mapoca")
from spacemarl.algos import neuroevolution as _neuroevolution  # noqa: F401  (registers it)
from spacemarl.algos import ppo as _ppo  # noqa: F401  (registers "ippo" and "mappo")
from spacemarl.algos import qmix as _qmix  # noqa: F401  (registers "qmix" and "vdn")
from spacemarl.algos import reinforce as _reinforce  # noqa: F401  (registers "reinforce")
from spacemarl.algos.api import (
    Act,
    Algorithm,
    EpisodeMetrics,
    KnownAnswer,
    Metrics,
    Requirements,
    algorithm_spec,
    make_algorithm,
    make_config,
    register_algorithm,
    registered_algorithms,
)

__all__ = [
    "Act",
    "Algorithm",
    "EpisodeMetrics",
    "KnownAnswer",
    "Metrics",
    "Requirements",
    "algorithm_spec",
    "make_algorithm",
    "make_config",
    "register_algorithm",
    "registered_algorithms",
]

"""Learners under one protocol (:mod:`spacemarl.algos.api`); importing this registers them."""

from spacemarl.algos import a2c as _a2c  # noqa: F401  (registers "a2c")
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

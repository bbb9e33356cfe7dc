"""Environment contract: base class, time steps, specs, wrappers, registry and conformance check."""

from spacemarl.core.check import EnvCheckError, check_env, sample_actions
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param, validate_fields
from spacemarl.core.registry import make, register, registered, spec
from spacemarl.core.spaces import Box, Discrete, MultiDiscrete, Space
from spacemarl.core.types import TimeStep
from spacemarl.core.wrappers import AgentIds, EpisodeStatistics, GlobalState, Wrapper

__all__ = [
    "AgentIds",
    "Box",
    "Discrete",
    "EnvCheckError",
    "EpisodeStatistics",
    "GlobalState",
    "MultiAgentEnv",
    "MultiDiscrete",
    "Space",
    "TimeStep",
    "Wrapper",
    "check_env",
    "make",
    "param",
    "register",
    "registered",
    "sample_actions",
    "spec",
    "validate_fields",
]

"""Environment contract: base class, time steps, specs, the shared fault model, wrappers, registry,
reset strategies and conformance check."""

from spacemarl.core.check import EnvCheckError, check_env, check_reset_strategy, sample_actions
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.faults import FaultParams, corrupt_readings, sample_faults, still_alive
from spacemarl.core.params import param, validate_fields
from spacemarl.core.registry import make, register, registered, spec
from spacemarl.core.reset import RESET_STRATEGIES, BatchedEnv, BatchState, ResetPool
from spacemarl.core.spaces import Box, Discrete, MultiDiscrete, ObservationEntities, Space
from spacemarl.core.types import TimeStep
from spacemarl.core.wrappers import AgentIds, EpisodeStatistics, GlobalState, Wrapper

__all__ = [
    "RESET_STRATEGIES",
    "AgentIds",
    "BatchState",
    "BatchedEnv",
    "Box",
    "Discrete",
    "EnvCheckError",
    "EpisodeStatistics",
    "FaultParams",
    "GlobalState",
    "MultiAgentEnv",
    "MultiDiscrete",
    "ObservationEntities",
    "ResetPool",
    "Space",
    "TimeStep",
    "Wrapper",
    "check_env",
    "check_reset_strategy",
    "corrupt_readings",
    "make",
    "param",
    "register",
    "registered",
    "sample_actions",
    "sample_faults",
    "spec",
    "still_alive",
    "validate_fields",
]

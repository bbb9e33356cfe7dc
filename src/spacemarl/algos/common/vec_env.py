"""Many copies of one environment stepped together, and running episode statistics.

The learners keep ``num_envs`` environments (each a whole team) inside their training state and
advance all of them with ``vmap``; :class:`EpisodeTracker` turns their per-step rewards into the
returns and lengths of the episodes that finish.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.types import TimeStep

Array = jax.Array


def reset_envs(
    env: MultiAgentEnv[Any, Any], key: Array, params: Any, num_envs: int
) -> tuple[Any, TimeStep]:
    """Reset ``num_envs`` environments; every leaf gains a leading ``(num_envs,)`` axis."""
    keys = jax.random.split(key, num_envs)
    return jax.vmap(env.reset, in_axes=(0, None))(keys, params)


def step_envs(
    env: MultiAgentEnv[Any, Any], key: Array, states: Any, actions: Array, params: Any
) -> tuple[Any, TimeStep]:
    """Step (with auto-reset) every environment; ``actions (num_envs, n_agents, …)``."""
    num_envs = actions.shape[0]
    keys = jax.random.split(key, num_envs)
    return jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, states, actions, params)


@struct.dataclass
class EpisodeTracker:
    """Running and last-finished episode totals of ``num_envs`` environments.

    Attributes:
        running_return: ``(num_envs, n_agents)`` undiscounted return of the episode in progress.
        running_length: ``(num_envs,) int32`` its steps so far.
        last_return: ``(num_envs, n_agents)`` return of each environment's last finished episode.
        last_length: ``(num_envs,) int32`` its length.
        completed: ``() int32`` episodes finished over all environments.
    """

    running_return: Array
    running_length: Array
    last_return: Array
    last_length: Array
    completed: Array

    @classmethod
    def create(cls, num_envs: int, num_agents: int) -> EpisodeTracker:
        """All zeros."""
        zeros = jnp.zeros((num_envs, num_agents), jnp.float32)
        lengths = jnp.zeros((num_envs,), jnp.int32)
        return cls(zeros, lengths, zeros, lengths, jnp.int32(0))

    def update(self, reward: Array, done: Array) -> EpisodeTracker:
        """Add one step: ``reward (num_envs, n_agents)``, ``done (num_envs,) bool``."""
        ret = self.running_return + reward
        length = self.running_length + 1
        return EpisodeTracker(
            running_return=jnp.where(done[:, None], 0.0, ret),
            running_length=jnp.where(done, 0, length),
            last_return=jnp.where(done[:, None], ret, self.last_return),
            last_length=jnp.where(done, length, self.last_length),
            completed=self.completed + jnp.sum(done).astype(jnp.int32),
        )

    def mean_return(self) -> Array:
        """``(n_agents,)`` last finished return averaged over the environments."""
        return jnp.mean(self.last_return, axis=0)

    def mean_length(self) -> Array:
        """``()`` last finished length averaged over the environments."""
        return jnp.mean(self.last_length.astype(jnp.float32))

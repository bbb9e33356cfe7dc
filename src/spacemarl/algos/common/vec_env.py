"""Many copies of one environment stepped together, and running episode statistics.

The learners keep ``num_envs`` environments (each a whole team) inside their training state and
advance all of them with ``vmap``; :class:`EpisodeTracker` turns their per-step rewards into the
returns and lengths of the episodes that finish.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.algos.api import EpisodeMetrics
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
    """Step (with auto-reset) every environment; ``actions (num_envs, num_agents, …)``."""
    num_envs = actions.shape[0]
    keys = jax.random.split(key, num_envs)
    return jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, states, actions, params)


def _float_tree(tree: Any) -> Any:
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), tree)


@struct.dataclass
class EpisodeTracker:
    """Running episode totals of ``num_envs`` environments and the standard episode metrics.

    Between two calls of :meth:`metrics` (one update) it sums the returns, lengths and final
    ``info`` of the episodes that finish; :meth:`metrics` turns the sums into means
    (:class:`~spacemarl.algos.api.EpisodeMetrics`) and starts the next window.

    Attributes:
        running_return: ``(num_envs, num_agents)`` undiscounted return of the episode in progress.
        running_length: ``(num_envs,) int32`` its steps so far.
        window_finished: ``() int32`` episodes finished in this window.
        window_return: ``(num_agents,)`` sum of their returns.
        window_length: ``()`` sum of their lengths.
        window_info: the environment's info, every leaf ``float32``: sum of their final infos.
        last: the last window's metrics in which some episode finished (repeated otherwise).
        completed: ``() int32`` episodes finished over all environments since ``create``.
    """

    running_return: Array
    running_length: Array
    window_finished: Array
    window_return: Array
    window_length: Array
    window_info: Any
    last: EpisodeMetrics
    completed: Array

    @classmethod
    def create(cls, timestep: TimeStep) -> EpisodeTracker:
        """All zeros for the batched ``timestep`` of ``reset_envs`` (leaves ``(num_envs, …)``)."""
        num_envs, num_agents = timestep.reward.shape
        info = jax.tree_util.tree_map(
            lambda x: jnp.zeros(jnp.shape(x)[1:], jnp.float32), timestep.info
        )
        agents = jnp.zeros((num_agents,), jnp.float32)
        zero = jnp.float32(0.0)
        return cls(
            running_return=jnp.zeros((num_envs, num_agents), jnp.float32),
            running_length=jnp.zeros((num_envs,), jnp.int32),
            window_finished=jnp.int32(0),
            window_return=agents,
            window_length=zero,
            window_info=info,
            last=EpisodeMetrics(agents, zero, jnp.int32(0), info),
            completed=jnp.int32(0),
        )

    def update(self, timestep: TimeStep) -> EpisodeTracker:
        """Add one vectorised step's ``timestep`` (``reward (num_envs, num_agents)``, ``done
        (num_envs,)``, ``info`` leaves ``(num_envs, …)``)."""
        done = timestep.done
        ret = self.running_return + timestep.reward
        length = self.running_length + 1
        weight = done.astype(jnp.float32)

        def add(total: Array, leaf: Array) -> Array:
            leaf = jnp.asarray(leaf, jnp.float32)
            w = jnp.reshape(weight, (-1,) + (1,) * (leaf.ndim - 1))
            return total + jnp.sum(leaf * w, axis=0)

        finished = jnp.sum(done).astype(jnp.int32)
        return dataclasses.replace(
            self,
            running_return=jnp.where(done[:, None], 0.0, ret),
            running_length=jnp.where(done, 0, length),
            window_finished=self.window_finished + finished,
            window_return=self.window_return + jnp.sum(ret * weight[:, None], axis=0),
            window_length=self.window_length + jnp.sum(length * weight),
            window_info=jax.tree_util.tree_map(add, self.window_info, timestep.info),
            completed=self.completed + finished,
        )

    def metrics(self) -> tuple[EpisodeTracker, EpisodeMetrics]:
        """This window's :class:`EpisodeMetrics` and the tracker with an empty window."""
        count = self.window_finished
        some = count > 0
        scale = 1.0 / jnp.maximum(count, 1).astype(jnp.float32)

        def pick(total: Array, last: Array) -> Array:
            return jnp.where(some, total * scale, last)

        out = EpisodeMetrics(
            returns=pick(self.window_return, self.last.returns),
            lengths=pick(self.window_length, self.last.lengths),
            finished=count,
            info=jax.tree_util.tree_map(pick, self.window_info, self.last.info),
        )
        zeros = jax.tree_util.tree_map(jnp.zeros_like, self.window_info)
        fresh = dataclasses.replace(
            self,
            window_finished=jnp.int32(0),
            window_return=jnp.zeros_like(self.window_return),
            window_length=jnp.float32(0.0),
            window_info=zeros,
            last=jax.tree_util.tree_map(lambda new, old: jnp.where(some, new, old), out, self.last),
        )
        return fresh, out


def episode_metrics(returns: Array, lengths: Array, info: Any) -> EpisodeMetrics:
    """:class:`EpisodeMetrics` of a batch of whole episodes (evolution learners).

    Args:
        returns: ``(E, num_agents)`` episode returns; lengths: ``(E,)``; info: final infos with
            leaves ``(E, …)``.
    """
    return EpisodeMetrics(
        returns=jnp.mean(returns.astype(jnp.float32), axis=0),
        lengths=jnp.mean(lengths.astype(jnp.float32)),
        finished=jnp.int32(returns.shape[0]),
        info=jax.tree_util.tree_map(lambda x: jnp.mean(_float_tree(x), axis=0), info),
    )

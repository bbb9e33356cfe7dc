"""One network per agent or one shared network, behind a single ``init`` / ``apply``.

With ``share_parameters`` every agent uses the same weights (optionally told apart by a one-hot
agent id appended to its observation); without it each agent has its own weights, stacked on a
leading ``num_agents`` axis and applied with ``vmap`` — independent learners.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Box, Discrete

Array = jax.Array


def discrete_dims(env: MultiAgentEnv[Any, Any], owner: str) -> tuple[int, int]:
    """``(n_actions, obs_dim)`` of an environment with a ``Discrete`` action spec and a flat
    ``Box`` observation; ``TypeError`` naming ``owner`` otherwise."""
    params = env.default_params()
    action_spec, obs_spec = env.action_spec(params), env.observation_spec(params)
    if not isinstance(action_spec, Discrete):
        raise TypeError(f"{owner} needs a Discrete action spec, got {action_spec!r}")
    if not isinstance(obs_spec, Box) or len(obs_spec.shape) != 1:
        raise TypeError(f"{owner} needs a flat Box observation, got {obs_spec!r}")
    return action_spec.n, obs_spec.shape[0]


@dataclass(frozen=True)
class TeamNetwork:
    """A flax module applied to every agent's observation.

    Attributes:
        module: maps ``(…, input_dim)`` to any pytree of ``(…, *out)`` arrays.
        num_agents: team size N.
        obs_dim: one agent's observation width.
        share_parameters: one set of weights for all agents (else one per agent).
        agent_ids: append a one-hot agent id (N wide) to each observation.
    """

    module: nn.Module
    num_agents: int
    obs_dim: int
    share_parameters: bool
    agent_ids: bool

    @property
    def input_dim(self) -> int:
        """Width the module sees: the observation plus the id if appended."""
        return self.obs_dim + (self.num_agents if self.agent_ids else 0)

    def init(self, key: Array) -> Any:
        """Fresh parameters: one set, or ``num_agents`` sets stacked on a leading axis."""
        dummy = jnp.zeros((self.input_dim,), jnp.float32)
        if self.share_parameters:
            return self.module.init(key, dummy)
        keys = jax.random.split(key, self.num_agents)
        return jax.vmap(self.module.init, in_axes=(0, None))(keys, dummy)

    def apply(self, params: Any, obs: Array) -> Any:
        """Outputs for ``obs (…, num_agents, obs_dim)``: every leaf is ``(…, num_agents, *out)``."""
        x = obs
        if self.agent_ids:
            ids = jnp.broadcast_to(
                jnp.eye(self.num_agents, dtype=obs.dtype), (*obs.shape[:-1], self.num_agents)
            )
            x = jnp.concatenate([obs, ids], axis=-1)
        if self.share_parameters:
            return self.module.apply(params, x)
        agent_axis = x.ndim - 2
        per_agent = jax.vmap(self.module.apply)(params, jnp.moveaxis(x, agent_axis, 0))
        return jax.tree_util.tree_map(lambda o: jnp.moveaxis(o, 0, agent_axis), per_agent)

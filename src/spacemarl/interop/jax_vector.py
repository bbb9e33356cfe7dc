"""A JAX-native vectorised view: ``num_envs`` copies of an environment stepped as one program.

For JAX users who want batched ``(num_envs, num_agents, …)`` arrays without the Python loop of
the PettingZoo adapter: :class:`JaxVectorEnv` ``vmap``\\ s the environment's auto-resetting
``step`` (and ``reset``) over a batch and ``jit``\\ s them once. Everything stays on the device:
actions are ``(num_envs, num_agents, *action_shape)`` arrays, results are batched
:class:`~spacemarl.core.types.TimeStep`\\ s (``obs``, ``reward``, ``action_mask`` … with the
batch axis first). Episodes restart on their own (the core's ``step``: ``final_obs`` is the
last observation of an episode that ended, ``obs`` the next one's first).

Keys: ``reset(key)`` splits ``key`` into one key per copy; ``step(key, …)`` likewise.
"""

from __future__ import annotations

from typing import Any

import jax

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.registry import make
from spacemarl.core.types import TimeStep

Array = jax.Array


class JaxVectorEnv:
    """``num_envs`` copies of one environment, reset and stepped by jitted ``vmap``\\ s.

    Args:
        env: a spacemarl environment; params: its parameters.
        num_envs: the batch size (≥ 1).

    Raises:
        ValueError: ``num_envs`` < 1.
    """

    def __init__(self, env: MultiAgentEnv[Any, Any], params: Any, num_envs: int) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"JaxVectorEnv: num_envs must be an integer >= 1, got {num_envs!r}")
        self.env = env
        self.params = params
        self.num_envs = num_envs
        self.action_spec = env.action_spec(params)
        self.observation_spec = env.observation_spec(params)
        self._reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
        self._step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
        self._sample = jax.jit(
            jax.vmap(jax.vmap(self.action_spec.sample, in_axes=(0, 0)), in_axes=(0, 0))
        )

    def reset(self, key: Array) -> tuple[Any, TimeStep]:
        """``(states, time_steps)`` of ``num_envs`` new episodes (leaves batched on axis 0)."""
        return self._reset(jax.random.split(key, self.num_envs), self.params)

    def step(self, key: Array, states: Any, actions: Array) -> tuple[Any, TimeStep]:
        """One step of every copy; ``actions``: ``(num_envs, num_agents, *action_shape)``.

        Raises:
            ValueError: ``actions`` has the wrong leading shape.
        """
        want = (self.num_envs, self.env.num_agents, *self.action_spec.shape)
        if tuple(actions.shape) != want:
            raise ValueError(f"JaxVectorEnv.step: actions have shape {actions.shape}, want {want}")
        return self._step(jax.random.split(key, self.num_envs), states, actions, self.params)

    def sample_actions(self, key: Array, action_mask: Array) -> Array:
        """Uniform random actions within ``action_mask`` ``(num_envs, num_agents, n)``:
        ``(num_envs, num_agents, *action_shape)``."""
        keys = jax.random.split(key, self.num_envs * self.env.num_agents)
        keys = keys.reshape(self.num_envs, self.env.num_agents, *keys.shape[1:])
        return self._sample(keys, action_mask)  # Box and MultiDiscrete ignore the mask


def make_vector_env(
    env_id: str, preset: str | None = None, num_envs: int = 64, **overrides: Any
) -> JaxVectorEnv:
    """A registered environment as a :class:`JaxVectorEnv` of ``num_envs`` copies."""
    import spacemarl.envs  # noqa: F401  (registers the built-in environments)

    env, params = make(env_id, preset, **overrides)
    return JaxVectorEnv(env, params, num_envs)

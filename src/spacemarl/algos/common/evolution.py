"""Building blocks of the evolutionary learners: mutation and tournament selection."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.algos.common.networks import FlatMLP, output_to_action
from spacemarl.algos.common.rollout import TeamPolicy, run_episode
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Box, Space

Array = jax.Array


def gaussian_mutation(key: Array, theta: Array, prob: float | Array, std: float | Array) -> Array:
    """Add N(0, std²) to each weight of ``theta (…, D)`` independently with probability ``prob``."""
    k_mask, k_noise = jax.random.split(key)
    mask = jax.random.uniform(k_mask, theta.shape) < prob
    return theta + jnp.where(mask, std * jax.random.normal(k_noise, theta.shape), 0.0)


def tournament_with_elite(
    key: Array, population: Array, fitness: Array, prob: float | Array, std: float | Array
) -> Array:
    """Next generation of one population: the elite, then mutated binary-tournament winners.

    Args:
        key: PRNG key.
        population: ``(P, D)`` weight vectors.
        fitness: ``(P,)`` their fitness.
        prob, std: Gaussian mutation probability per weight and standard deviation.

    Returns:
        ``(P, D)``: row 0 is the fittest member unchanged; every other row is a mutated copy of
        the winner of a tournament between two random members (ties decided by a coin flip).
    """
    size = population.shape[0]
    k_pairs, k_coin, k_mut = jax.random.split(key, 3)
    pairs = jax.random.randint(k_pairs, (size - 1, 2), 0, size)
    fa, fb = fitness[pairs[:, 0]], fitness[pairs[:, 1]]
    coin = jax.random.bernoulli(k_coin, 0.5, (size - 1,))
    first_wins = (fa > fb) | ((fa == fb) & coin)
    winners = jnp.where(first_wins, pairs[:, 0], pairs[:, 1])
    children = gaussian_mutation(k_mut, population[winners], prob, std)
    elite = population[jnp.argmax(fitness)]
    return jnp.concatenate([elite[None], children], axis=0)


# -- flat-MLP teams playing an environment (shared by the evolutionary learners) -------------


@dataclass(frozen=True)
class NetworkTeam:
    """Flat-MLP agents playing an environment: one weight vector per agent.

    Built by :meth:`for_env` from any environment with a flat Box observation and a bounded Box
    or Discrete action spec. With ``agent_ids`` each agent's observation gets its one-hot id
    appended (``obs_dim + n_agents`` inputs), so one shared network can still tell agents apart.

    Attributes:
        env: the environment.
        network: the per-agent :class:`FlatMLP` (hidden and output activation ``activation``).
        action_spec: one agent's action space.
        activation: ``sigmoid`` or ``tanh`` (decides how outputs map to actions).
        agent_ids: append a one-hot agent id to every observation.
    """

    env: MultiAgentEnv[Any, Any]
    network: FlatMLP
    action_spec: Space
    activation: str
    agent_ids: bool = False

    @classmethod
    def for_env(
        cls,
        env: MultiAgentEnv[Any, Any],
        hidden_size: int,
        activation: str,
        agent_ids: bool = False,
        owner: str = "learner",
    ) -> NetworkTeam:
        """An ``obs_dim (+ n_agents) → hidden_size → action_dim`` network for ``env``.

        Raises ``TypeError`` naming ``owner`` if the observation is not a flat Box.
        """
        params = env.default_params()
        obs_spec = env.observation_spec(params)
        if not isinstance(obs_spec, Box) or len(obs_spec.shape) != 1:
            raise TypeError(f"{owner} needs a flat Box observation, got {obs_spec!r}")
        action_spec = env.action_spec(params)
        out_dim = action_spec.shape[0] if isinstance(action_spec, Box) else env.n_actions(params)
        in_dim = obs_spec.shape[0] + (env.num_agents if agent_ids else 0)
        network = FlatMLP((in_dim, hidden_size, out_dim), activation, activation)
        return cls(env, network, action_spec, activation, agent_ids)

    def policy(self, team: Array) -> TeamPolicy:
        """``team (n_agents, num_params)`` → deterministic ``(obs (N, obs_dim), key) → actions``."""

        def act(obs: Array, key: Array) -> Array:
            del key
            if self.agent_ids:
                obs = jnp.concatenate([obs, jnp.eye(self.env.num_agents, dtype=obs.dtype)], -1)
            out = jax.vmap(self.network.apply)(team, obs)
            return output_to_action(out, self.action_spec, self.activation)

        return act

    def evaluate(self, team: Array, env_params: Any, keys: Array) -> tuple[Array, Array]:
        """Mean credit ``(n_agents,)`` and mean objective ``()`` of ``team`` over ``keys (E, 2)``.

        The credit is each agent's summed per-step reward (the environment's reward structure);
        the objective is the system objective the environment reports as ``info.objective``.
        """
        results = jax.vmap(lambda k: run_episode(self.env, env_params, self.policy(team), k))(keys)
        if not hasattr(results.info, "objective"):
            raise TypeError("this learner needs an environment whose metrics carry `objective`")
        return jnp.mean(results.returns, axis=0), jnp.mean(results.info.objective)


def evaluation_keys(seed: int, n_episodes: int) -> Array:
    """The fixed evaluation keys ``(n_episodes, 2)`` of ``seed`` (same split as CCEA's)."""
    return jax.random.split(jax.random.PRNGKey(seed), n_episodes)

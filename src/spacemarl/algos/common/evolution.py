"""Building blocks of the evolutionary learners: mutation, tournament selection, and flat-MLP
teams that play an environment and report the episodes of a generation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.algos.api import Act, EpisodeMetrics
from spacemarl.algos.common.distributions import masked_argmax
from spacemarl.algos.common.networks import FlatMLP, output_to_action
from spacemarl.algos.common.rollout import EpisodeResult, observation_actor, play_episode
from spacemarl.algos.common.vec_env import episode_metrics
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Box, Discrete, Space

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
    appended (``obs_dim + num_agents`` inputs), so one shared network can still tell agents apart.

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
        """An ``obs_dim (+ num_agents) → hidden_size → action_dim`` network for ``env``.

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

    def actions(self, team: Array, obs: Array, mask: Array | None = None) -> Array:
        """The team's actions: ``team (num_agents, num_params)``, ``obs (num_agents, obs_dim)``.

        A Box action is the network output mapped into the bounds (:func:`output_to_action`);
        a Discrete action is the largest output among the actions ``mask (num_agents, n_actions)``
        allows (all of them when ``mask`` is ``None``).
        """
        if self.agent_ids:
            obs = jnp.concatenate([obs, jnp.eye(self.env.num_agents, dtype=obs.dtype)], -1)
        out = jax.vmap(self.network.apply)(team, obs)
        if isinstance(self.action_spec, Discrete):
            return masked_argmax(out, mask)
        return output_to_action(out, self.action_spec, self.activation)

    def act(self, team: Array) -> Act:
        """``team (num_agents, num_params)`` → the deterministic team :data:`Act` (the key is
        unused; the carry is passed through)."""

        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            del key
            return self.actions(team, obs, mask), carry

        return act

    def play(self, team: Array, env_params: Any, keys: Array) -> EpisodeResult:
        """One episode of ``team`` per key ``(E, 2)``: results with leaves ``(E, …)``."""
        act = observation_actor(self.act(team))
        return jax.vmap(lambda k: play_episode(self.env, env_params, act, k))(keys)

    def evaluate(self, team: Array, env_params: Any, keys: Array) -> tuple[Array, Array]:
        """Mean credit ``(num_agents,)`` and mean objective ``()`` of ``team`` over ``keys (E, 2)``.

        The credit is each agent's summed per-step reward (the environment's reward structure);
        the objective is the system objective the environment reports as ``info.objective``.
        """
        credit, objective, _ = self.score(team, env_params, keys)
        return credit, objective

    def score(
        self, team: Array, env_params: Any, keys: Array
    ) -> tuple[Array, Array, EpisodeResult]:
        """:meth:`evaluate`'s means and the episodes they come from (leaves ``(E, …)``)."""
        results = self.play(team, env_params, keys)
        return (
            jnp.mean(results.returns, axis=0),
            jnp.mean(results.info.objective),
            results,
        )


def generation_episodes(results: EpisodeResult) -> EpisodeMetrics:
    """The standard episode metrics of every episode a generation played.

    Args:
        results: episode results with any number of leading batch axes (teams, episodes);
            they are flattened into one batch of whole episodes.
    """
    batch = results.length.ndim
    flat = jax.tree_util.tree_map(lambda x: jnp.reshape(x, (-1, *jnp.shape(x)[batch:])), results)
    return episode_metrics(flat.returns, flat.length, flat.info)


def evaluation_keys(seed: int, n_episodes: int) -> Array:
    """The fixed evaluation keys ``(n_episodes, 2)`` of ``seed`` (same split as CCEA's)."""
    return jax.random.split(jax.random.PRNGKey(seed), n_episodes)

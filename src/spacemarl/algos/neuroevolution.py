"""Mutation-only neuroevolution of one homogeneous team policy (seed 002).

A population of P flat MLPs; each network plays as the whole team (copied to every agent,
optionally with a one-hot agent id appended to each observation). Fitness is the team's
episodic return averaged over agents — the environment's reward, so under a global reward it is
the system objective. Every generation the population is split into P/2 disjoint random pairs;
in each pair the loser is replaced by a mutated copy of the winner (Gaussian noise on each
weight with probability ``mutation_prob``; ties decided by a coin flip). Winners survive
unchanged and in place, so the generation's best network is always kept; its index is the
champion. All networks of a generation play the same episodes (common random numbers), so a
pair is decided by the networks, not by their start states.

Under the learner protocol one ``update`` is one generation; its standard episode metrics are
over the generation's team episodes (``population_size × episodes_per_network``). The trained
policy is the champion copied to every agent, ``(num_agents, num_params)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.algos.api import (
    Act,
    Algorithm,
    KnownAnswer,
    Metrics,
    Requirements,
    register_algorithm,
)
from spacemarl.algos.common.evolution import (
    NetworkTeam,
    evaluation_keys,
    gaussian_mutation,
    generation_episodes,
)
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param, validate_fields

Array = jax.Array


@dataclass(frozen=True)
class NeuroevolutionConfig:
    """Settings of neuroevolution (defaults: SPEC §3 and §6, seed 002)."""

    population_size: int = param(50, "networks in the population", low=2, high=100_000)
    hidden_size: int = param(10, "hidden units of the 1-hidden-layer MLP", low=1, high=4096)
    activation: str = param("sigmoid", "hidden and output activation", choices=("sigmoid", "tanh"))
    init_std: float = param(1.0, "std of the initial Gaussian weights", low=0.0, low_open=True)
    mutation_prob: float = param(0.1, "probability each weight is mutated", low=0.0, high=1.0)
    mutation_std: float = param(0.2, "std of the Gaussian mutation", low=0.0)
    agent_ids: bool = param(
        False, "append a one-hot agent id to every observation (input grows by num_agents)"
    )
    episodes_per_network: int = param(
        1, "episodes each network plays per generation", low=1, high=1000
    )
    eval_episodes: int = param(8, "fixed evaluation episodes of the champion", low=1, high=10_000)
    eval_seed: int = param(1234, "seed of the fixed evaluation keys (same for every method)", low=0)

    def __post_init__(self) -> None:
        for name in (
            "population_size",
            "hidden_size",
            "episodes_per_network",
            "eval_episodes",
            "eval_seed",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"NeuroevolutionConfig.{name} = {value!r} must be an integer")
        if not isinstance(self.agent_ids, bool):
            raise ValueError(
                f"NeuroevolutionConfig.agent_ids = {self.agent_ids!r} must be True or False"
            )
        validate_fields(self)


@struct.dataclass
class NeuroevolutionState:
    """Training state of neuroevolution.

    Attributes:
        population: ``(P, num_params)`` weight vectors.
        champion: ``() int32`` row of the last generation's fittest network (0 before any).
        key: PRNG key.
        generation: ``() int32`` generations run.
        env_params: the environment's parameters (traced, so a study can vmap over them).
    """

    population: Array
    champion: Array
    key: Array
    generation: Array
    env_params: Any


@struct.dataclass
class NeuroevolutionMetrics:
    """Neuroevolution's own per-generation diagnostics (``Metrics.learner``; stacked by ``run``).

    Attributes:
        champion_objective: ``()`` the generation's fittest network, played by the whole team,
            mean system objective over the fixed evaluation episodes.
        mean_fitness: ``()`` mean fitness over the population.
        best_fitness: ``()`` best fitness.
        mean_objective: ``()`` mean system objective over the population's episodes.
        best_objective: ``()`` best system objective of a network this generation.
        weight_rms: ``()`` root-mean-square weight of the population after the tournament
            (NaN weights would otherwise go unseen: a rover with NaN actions observes nothing
            and scores 0).
    """

    champion_objective: Array
    mean_fitness: Array
    best_fitness: Array
    mean_objective: Array
    best_objective: Array
    weight_rms: Array


def pair_tournament(
    key: Array, population: Array, fitness: Array, prob: float | Array, std: float | Array
) -> tuple[Array, Array]:
    """Random-pairs tournament: the loser of each pair becomes a mutated copy of its winner.

    Args:
        key: PRNG key.
        population: ``(P, D)`` weight vectors.
        fitness: ``(P,)`` their fitness.
        prob, std: Gaussian mutation probability per weight and standard deviation.

    Returns:
        ``(P, D)`` next population and ``(P,) bool`` survivors: the members are split into
        ``P // 2`` disjoint random pairs; each winner (higher fitness, ties by a coin flip) stays
        unchanged in its row and each loser's row becomes a mutated copy of its winner; with odd
        ``P`` the unpaired member survives unchanged.
    """
    size = population.shape[0]
    k_perm, k_coin, k_mut = jax.random.split(key, 3)
    pairs = jax.random.permutation(k_perm, size)[: 2 * (size // 2)].reshape(-1, 2)
    fa, fb = fitness[pairs[:, 0]], fitness[pairs[:, 1]]
    coin = jax.random.bernoulli(k_coin, 0.5, (size // 2,))
    first_wins = (fa > fb) | ((fa == fb) & coin)
    winners = jnp.where(first_wins, pairs[:, 0], pairs[:, 1])
    losers = jnp.where(first_wins, pairs[:, 1], pairs[:, 0])
    children = gaussian_mutation(k_mut, population[winners], prob, std)
    survived = jnp.ones((size,), bool).at[losers].set(False)
    return population.at[losers].set(children), survived


class Neuroevolution(Algorithm[NeuroevolutionState]):
    """Neuroevolution under the learner protocol (:class:`~spacemarl.algos.api.Algorithm`).

    Args:
        env: any environment with a bounded Box or Discrete action spec and a flat Box
            observation, whose metrics report ``objective``.
        config: :class:`NeuroevolutionConfig`.
    """

    name = "neuroevolution"
    config_class = NeuroevolutionConfig
    requires = Requirements(bounded_actions=True, objective=True)
    config: NeuroevolutionConfig

    def __init__(
        self, env: MultiAgentEnv[Any, Any], config: NeuroevolutionConfig | None = None
    ) -> None:
        super().__init__(env, config)
        self.players = NetworkTeam.for_env(
            env,
            self.config.hidden_size,
            self.config.activation,
            agent_ids=self.config.agent_ids,
            owner="Neuroevolution",
        )
        self.network = self.players.network

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> NeuroevolutionState:
        """A random population ``(P, num_params)`` and a fresh key."""
        cfg = self.config
        k_pop, k_state = jax.random.split(key)
        shape = (cfg.population_size, self.network.num_params)
        population = cfg.init_std * jax.random.normal(k_pop, shape, jnp.float32)
        return NeuroevolutionState(population, jnp.int32(0), k_state, jnp.int32(0), env_params)

    def policy_params(self, state: NeuroevolutionState) -> Array:
        """The champion network copied to every agent: ``(num_agents, num_params)``."""
        return self.homogeneous_team(state.population[state.champion])

    def make_policy(self, policy_params: Array, deterministic: bool = True) -> Act:
        """The team ``policy_params (num_agents, num_params)`` as an :data:`Act` (with the agent
        ids appended if the config asks for them).

        The networks are deterministic, so the deterministic and the stochastic variant are the
        same policy (the key is unused); Discrete actions take the best allowed output.
        """
        del deterministic  # one policy: evolution trains deterministic networks
        return self.players.act(policy_params)

    def update(self, state: NeuroevolutionState) -> tuple[NeuroevolutionState, Metrics]:
        """One generation: every network plays as the team, then the random-pairs tournament."""
        cfg = self.config
        key, k_eval, k_select = jax.random.split(state.key, 3)
        keys = jax.random.split(k_eval, cfg.episodes_per_network)
        fitness, objective, episodes = jax.vmap(
            lambda theta: self.score_network(theta, state.env_params, keys)
        )(state.population)  # (P,), (P,), leaves (P, episodes_per_network, …)
        population, survived = pair_tournament(
            k_select, state.population, fitness, cfg.mutation_prob, cfg.mutation_std
        )
        # the best survivor has the best fitness (the top pair's winner); argmax alone could
        # name a member that lost a tie to an equally fit partner and was overwritten
        champion = jnp.argmax(jnp.where(survived, fitness, -jnp.inf)).astype(jnp.int32)
        _, champion_objective = self.evaluate_network(
            population[champion], state.env_params, self.evaluation_keys()
        )
        learner = NeuroevolutionMetrics(
            champion_objective=champion_objective,
            mean_fitness=jnp.mean(fitness),
            best_fitness=jnp.max(fitness),
            mean_objective=jnp.mean(objective),
            best_objective=jnp.max(objective),
            weight_rms=jnp.sqrt(jnp.mean(jnp.square(population))),
        )
        new_state = dataclasses.replace(
            state,
            population=population,
            champion=champion,
            key=key,
            generation=state.generation + 1,
        )
        return new_state, Metrics(generation_episodes(episodes), learner)

    # -- pieces ------------------------------------------------------------------------------
    def homogeneous_team(self, theta: Array) -> Array:
        """``theta (num_params,)`` → ``(num_agents, num_params)``: one network for every agent."""
        return jnp.broadcast_to(theta, (self.env.num_agents, theta.shape[-1]))

    def evaluation_keys(self) -> Array:
        """The fixed evaluation keys ``(eval_episodes, 2)``, shared by every method and seed."""
        return evaluation_keys(self.config.eval_seed, self.config.eval_episodes)

    def evaluate_network(self, theta: Array, env_params: Any, keys: Array) -> tuple[Array, Array]:
        """Fitness ``()`` (return averaged over agents), objective ``()`` over ``keys (E, 2)``."""
        fitness, objective, _ = self.score_network(theta, env_params, keys)
        return fitness, objective

    def score_network(self, theta: Array, env_params: Any, keys: Array) -> tuple[Array, Array, Any]:
        """:meth:`evaluate_network`'s fitness and objective and the episodes (leaves ``(E, …)``)."""
        credit, objective, episodes = self.players.score(
            self.homogeneous_team(theta), env_params, keys
        )
        return jnp.mean(credit), objective, episodes


register_algorithm(
    Neuroevolution,
    "mutation-only neuroevolution of one homogeneous team network, random-pairs tournament",
    known_answers=(
        # tests/algos/test_neuroevolution.py's learning test (population 16, global reward)
        # with the level tests/algos/test_ccea.py asserts on the same task and objective:
        # G > 7, clearly above random teams' G ≈ 4-5. Every seed must reach it, so the test's
        # 60 generations are doubled (at 60 the weakest of 4 seeds measured 6.50, the others
        # 11.63-17.67)
        KnownAnswer(
            env_id="rover-v0",
            preset="paper-fig4",
            overrides={"reward": "global"},
            config={"population_size": 16, "eval_episodes": 4},
            updates=120,
            threshold=7.0,
            seeds=4,
            metric="objective",
        ),
    ),
)

"""Cooperative co-evolution (CCEA) with fitness from the environment's reward structure.

One sub-population of flat MLPs per agent. Every generation each sub-population is shuffled,
network ``w`` of every agent forms team ``w``, all teams play (vmapped), and each network's
fitness is its agent's episodic credit — the sum of the environment's per-step rewards, which
for the rover domain telescopes to G, P, D, D(PO) or D++ as the environment was built. Selection
keeps one elite and fills the rest by binary tournament + Gaussian mutation.

Under the learner protocol one ``update`` is one generation; its standard episode metrics are
over the generation's team episodes (``population_size × episodes_per_team``), and its own
diagnostics (:class:`CCEAMetrics`) include the champion team's objective on fixed evaluation
keys. The trained policy is the champion team (every population's row 0).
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
    generation_episodes,
    tournament_with_elite,
)
from spacemarl.algos.common.rollout import TeamPolicy
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param, validate_fields

Array = jax.Array


@dataclass(frozen=True)
class CCEAConfig:
    """Settings of CCEA (defaults: SPEC ROVER DETAILS)."""

    population_size: int = param(50, "networks per agent sub-population", low=2, high=100_000)
    hidden_size: int = param(10, "hidden units of the 1-hidden-layer MLP", low=1, high=4096)
    activation: str = param("sigmoid", "hidden and output activation", choices=("sigmoid", "tanh"))
    init_std: float = param(1.0, "std of the initial Gaussian weights", low=0.0, low_open=True)
    mutation_prob: float = param(0.1, "probability each weight is mutated", low=0.0, high=1.0)
    mutation_std: float = param(0.2, "std of the Gaussian mutation", low=0.0)
    episodes_per_team: int = param(1, "episodes each team plays per generation", low=1, high=1000)
    eval_episodes: int = param(
        8, "fixed evaluation episodes of the champion team", low=1, high=10_000
    )
    eval_seed: int = param(1234, "seed of the fixed evaluation keys (same for every method)", low=0)

    def __post_init__(self) -> None:
        for name in (
            "population_size",
            "hidden_size",
            "episodes_per_team",
            "eval_episodes",
            "eval_seed",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"CCEAConfig.{name} = {value!r} must be an integer")
        validate_fields(self)


@struct.dataclass
class CCEAState:
    """Training state of CCEA.

    Attributes:
        populations: ``(num_agents, P, num_params)``; row 0 of each is the last generation's elite.
        key: PRNG key.
        generation: ``() int32`` generations run.
        env_params: the environment's parameters (traced, so a study can vmap over them).
    """

    populations: Array
    key: Array
    generation: Array
    env_params: Any


@struct.dataclass
class CCEAMetrics:
    """CCEA's own per-generation diagnostics (``Metrics.learner``; stacked by ``run``).

    Attributes:
        champion_objective: ``()`` the champion team's (every population's best network) mean
            system objective over the fixed evaluation episodes.
        mean_objective: ``()`` mean objective over this generation's teams.
        best_objective: ``()`` best team objective this generation.
        mean_fitness: ``(num_agents,)`` mean fitness per sub-population.
        best_fitness: ``(num_agents,)`` best fitness per sub-population.
        weight_rms: ``(num_agents,)`` root-mean-square weight of each sub-population after
            selection (NaN weights would otherwise go unseen: a rover with NaN actions
            observes nothing and scores 0).
    """

    champion_objective: Array
    mean_objective: Array
    best_objective: Array
    mean_fitness: Array
    best_fitness: Array
    weight_rms: Array


class CCEA(Algorithm[CCEAState]):
    """CCEA under the learner protocol (:class:`~spacemarl.algos.api.Algorithm`).

    Args:
        env: any environment with a bounded Box or Discrete action spec and a flat Box
            observation, whose metrics report ``objective``.
        config: :class:`CCEAConfig`.
    """

    name = "ccea"
    config_class = CCEAConfig
    requires = Requirements(bounded_actions=True, objective=True)
    config: CCEAConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: CCEAConfig | None = None) -> None:
        super().__init__(env, config)
        self.team = NetworkTeam.for_env(
            env, self.config.hidden_size, self.config.activation, owner="CCEA"
        )
        self.network = self.team.network

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> CCEAState:
        """Random populations ``(num_agents, P, num_params)`` and a fresh key."""
        cfg = self.config
        k_pop, k_state = jax.random.split(key)
        shape = (self.env.num_agents, cfg.population_size, self.network.num_params)
        populations = cfg.init_std * jax.random.normal(k_pop, shape, jnp.float32)
        return CCEAState(populations, k_state, jnp.int32(0), env_params)

    def policy_params(self, state: CCEAState) -> Array:
        """The champion team ``(num_agents, num_params)``: row 0 (the elite) of every population."""
        return state.populations[:, 0]

    def make_policy(self, policy_params: Array, deterministic: bool = True) -> Act:
        """The team ``policy_params (num_agents, num_params)`` as an :data:`Act`.

        The networks are deterministic, so the deterministic and the stochastic variant are the
        same policy (the key is unused); Discrete actions take the best allowed output.
        """
        del deterministic  # one policy: evolution trains deterministic networks
        return self.team.act(policy_params)

    def update(self, state: CCEAState) -> tuple[CCEAState, Metrics]:
        """One generation: shuffle into teams, evaluate all teams, select and mutate."""
        cfg = self.config
        n, size = self.env.num_agents, cfg.population_size
        key, k_perm, k_eval, k_select = jax.random.split(state.key, 4)
        perms = jax.vmap(lambda k: jax.random.permutation(k, size))(jax.random.split(k_perm, n))
        teams = jnp.swapaxes(
            jax.vmap(lambda pop, perm: pop[perm])(state.populations, perms), 0, 1
        )  # (P, N, D)
        team_keys = jax.random.split(k_eval, size * cfg.episodes_per_team).reshape(
            size, cfg.episodes_per_team, -1
        )
        credit, objective, episodes = jax.vmap(
            lambda t, k: self.team.score(t, state.env_params, k)
        )(teams, team_keys)  # (P, N), (P,), leaves (P, episodes_per_team, …)
        fitness = jax.vmap(lambda perm, f: jnp.zeros((size,)).at[perm].set(f))(perms, credit.T)
        populations = jax.vmap(
            lambda k, pop, fit: tournament_with_elite(
                k, pop, fit, cfg.mutation_prob, cfg.mutation_std
            )
        )(jax.random.split(k_select, n), state.populations, fitness)
        _, champion = self.evaluate_team(
            populations[:, 0], state.env_params, self.evaluation_keys()
        )
        learner = CCEAMetrics(
            champion_objective=champion,
            mean_objective=jnp.mean(objective),
            best_objective=jnp.max(objective),
            mean_fitness=jnp.mean(fitness, axis=1),
            best_fitness=jnp.max(fitness, axis=1),
            weight_rms=jnp.sqrt(jnp.mean(jnp.square(populations), axis=(1, 2))),
        )
        new_state = dataclasses.replace(
            state, populations=populations, key=key, generation=state.generation + 1
        )
        return new_state, Metrics(generation_episodes(episodes), learner)

    # -- pieces ------------------------------------------------------------------------------
    def team_policy(self, team: Array) -> TeamPolicy:
        """``team (num_agents, num_params)`` → the deterministic ``(obs, key) -> actions`` that
        :meth:`make_policy` wraps (no mask: every action allowed)."""
        return lambda obs, key: self.team.actions(team, obs)

    def evaluate_team(self, team: Array, env_params: Any, keys: Array) -> tuple[Array, Array]:
        """Mean credit ``(num_agents,)``, mean objective ``()`` of a team over ``keys (E, 2)``."""
        return self.team.evaluate(team, env_params, keys)

    def evaluation_keys(self) -> Array:
        """The fixed evaluation keys ``(eval_episodes, 2)``, shared by every method and seed."""
        return evaluation_keys(self.config.eval_seed, self.config.eval_episodes)


register_algorithm(
    CCEA,
    "cooperative co-evolution: one population of flat MLPs per agent, fitness = own credit",
    known_answers=(
        # tests/algos/test_ccea.py's learning threshold: on paper-fig4 random teams reach
        # G ≈ 4-5, and 20 generations of CCEA with D (population 12) reach G > 7 on average
        # over seeds; every seed must here, so the budget is doubled (at 20 the weakest of 3
        # seeds measured 6.72, the others 9.90 and 10.64)
        KnownAnswer(
            env_id="rover-v0",
            preset="paper-fig4",
            overrides={"reward": "difference"},
            config={"population_size": 12, "eval_episodes": 2},
            updates=40,
            threshold=7.0,
            metric="objective",
        ),
    ),
)

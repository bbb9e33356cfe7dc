"""Cooperative co-evolution (CCEA) with fitness from the environment's reward structure.

One sub-population of flat MLPs per agent. Every generation each sub-population is shuffled,
network ``w`` of every agent forms team ``w``, all teams play (vmapped), and each network's
fitness is its agent's episodic credit — the sum of the environment's per-step rewards, which
for the rover domain telescopes to G, P, D, D(PO) or D++ as the environment was built. Selection
keeps one elite and fills the rest by binary tournament + Gaussian mutation.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.algos.common.evolution import NetworkTeam, evaluation_keys, tournament_with_elite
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
        populations: ``(n_agents, P, num_params)``; row 0 of each is the last generation's elite.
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
    """Per-generation metrics (stacked ``(n_generations, …)`` by ``run``).

    Attributes:
        champion_objective: ``()`` the champion team's (every population's best network) mean
            system objective over the fixed evaluation episodes.
        mean_objective: ``()`` mean objective over this generation's teams.
        best_objective: ``()`` best team objective this generation.
        mean_fitness: ``(n_agents,)`` mean fitness per sub-population.
        best_fitness: ``(n_agents,)`` best fitness per sub-population.
    """

    champion_objective: Array
    mean_objective: Array
    best_objective: Array
    mean_fitness: Array
    best_fitness: Array


class CCEA:
    """CCEA under the algorithm contract: ``init``, ``run``, ``policy``.

    Args:
        env: any environment with a bounded Box or Discrete action spec and a flat Box
            observation, whose metrics report ``objective``.
        config: :class:`CCEAConfig`.
    """

    def __init__(self, env: MultiAgentEnv[Any, Any], config: CCEAConfig | None = None) -> None:
        self.env = env
        self.config = config or CCEAConfig()
        self.team = NetworkTeam.for_env(
            env, self.config.hidden_size, self.config.activation, owner="CCEA"
        )
        self.network = self.team.network
        self.run = jax.jit(self._run, static_argnums=1)

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> CCEAState:
        """Random populations ``(n_agents, P, num_params)`` and a fresh key."""
        cfg = self.config
        k_pop, k_state = jax.random.split(key)
        shape = (self.env.num_agents, cfg.population_size, self.network.num_params)
        populations = cfg.init_std * jax.random.normal(k_pop, shape, jnp.float32)
        return CCEAState(populations, k_state, jnp.int32(0), env_params)

    def _run(self, state: CCEAState, n_generations: int) -> tuple[CCEAState, CCEAMetrics]:
        return jax.lax.scan(lambda s, _: self.generation(s), state, None, length=n_generations)

    def policy(self, state: CCEAState) -> TeamPolicy:
        """The champion team (row 0 of every population) as ``(obs, key) -> actions``."""
        return self.team_policy(state.populations[:, 0])

    # -- pieces ------------------------------------------------------------------------------
    def team_policy(self, team: Array) -> TeamPolicy:
        """``team (n_agents, num_params)`` → a deterministic team policy."""
        return self.team.policy(team)

    def evaluate_team(self, team: Array, env_params: Any, keys: Array) -> tuple[Array, Array]:
        """Mean credit ``(n_agents,)`` and mean objective ``()`` of a team over ``keys (E, 2)``."""
        return self.team.evaluate(team, env_params, keys)

    def evaluation_keys(self) -> Array:
        """The fixed evaluation keys ``(eval_episodes, 2)``, shared by every method and seed."""
        return evaluation_keys(self.config.eval_seed, self.config.eval_episodes)

    def generation(self, state: CCEAState) -> tuple[CCEAState, CCEAMetrics]:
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
        credit, objective = jax.vmap(lambda t, k: self.evaluate_team(t, state.env_params, k))(
            teams, team_keys
        )  # (P, N), (P,)
        fitness = jax.vmap(lambda perm, f: jnp.zeros((size,)).at[perm].set(f))(perms, credit.T)
        populations = jax.vmap(
            lambda k, pop, fit: tournament_with_elite(
                k, pop, fit, cfg.mutation_prob, cfg.mutation_std
            )
        )(jax.random.split(k_select, n), state.populations, fitness)
        _, champion = self.evaluate_team(
            populations[:, 0], state.env_params, self.evaluation_keys()
        )
        metrics = CCEAMetrics(
            champion_objective=champion,
            mean_objective=jnp.mean(objective),
            best_objective=jnp.max(objective),
            mean_fitness=jnp.mean(fitness, axis=1),
            best_fitness=jnp.max(fitness, axis=1),
        )
        new_state = dataclasses.replace(
            state, populations=populations, key=key, generation=state.generation + 1
        )
        return new_state, metrics

"""Simulated-annealing policy search (seed 000): one flat MLP per agent, one SA chain per agent.

Decision ("online" SA): every agent runs its own annealing chain on its own credit, and all
agents propose at once. Each iteration

1. every agent's current network is perturbed (each weight with probability ``mutation_prob``
   by N(0, ``mutation_std``²)), ``proposals`` times independently;
2. the current team and every proposed team play the same ``episodes_per_evaluation`` episodes
   (common random numbers, so a difference in credit is the networks', not the start states');
3. agent i takes its best proposal k* by its own credit and accepts it with the Metropolis rule
   on Δ_i = credit_i(proposal k*) − credit_i(current): always if Δ_i ≥ 0, else with
   probability exp(Δ_i / T);
4. the temperature follows the geometric schedule T_t = max(T_0 · cooling^t, T_min).

An agent's credit is its summed per-step reward, so the environment's reward structure decides
whether the chains climb G, P, D, D(PO) or D++. The current team is re-evaluated every iteration
rather than carrying a stale estimate, because after per-agent acceptance it is a new team.
Independent restarts of the whole search are seeds: ``jax.vmap`` over ``init`` keys.

Under the learner protocol one ``update`` is one iteration; its standard episode metrics are
over the iteration's team episodes (the current team and every proposal,
``(proposals + 1) × episodes_per_evaluation``). The trained policy is the current team.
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
class AnnealingConfig:
    """Settings of simulated annealing (defaults: SPEC ROVER DETAILS, seed 000)."""

    hidden_size: int = param(
        10, "hidden units of each agent's 1-hidden-layer MLP", low=1, high=4096
    )
    activation: str = param("sigmoid", "hidden and output activation", choices=("sigmoid", "tanh"))
    init_std: float = param(1.0, "std of the initial Gaussian weights", low=0.0, low_open=True)
    mutation_prob: float = param(
        0.1, "probability p_mut that a proposal perturbs each weight", low=0.0, high=1.0
    )
    mutation_std: float = param(0.2, "std σ of a weight's Gaussian perturbation", low=0.0)
    # in units of credit: on rover D (median worsening ≈ 0.01) T_0 = 0.1 accepts ~60 % of worse
    # proposals at first, and 0.995 per iteration freezes the chain (T < 1e-3) by ~900
    initial_temperature: float = param(
        0.1, "temperature T_0 of the first iteration (units of credit)", low=0.0, low_open=True
    )
    cooling: float = param(
        0.995,
        "geometric cooling factor per iteration: T_{t+1} = cooling · T_t",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    min_temperature: float = param(
        1e-4, "floor of the temperature (0: pure hill climbing once reached)", low=0.0
    )
    proposals: int = param(
        1,
        "proposals per agent per iteration (each agent keeps its best; 1 = classic SA)",
        low=1,
        high=100_000,
    )
    episodes_per_evaluation: int = param(
        1, "episodes the current and proposed teams play per iteration", low=1, high=1000
    )
    eval_episodes: int = param(
        8, "fixed evaluation episodes of the current team", low=1, high=10_000
    )
    eval_seed: int = param(1234, "seed of the fixed evaluation keys (same for every method)", low=0)

    def __post_init__(self) -> None:
        for name in (
            "hidden_size",
            "proposals",
            "episodes_per_evaluation",
            "eval_episodes",
            "eval_seed",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"AnnealingConfig.{name} = {value!r} must be an integer")
        validate_fields(self)
        if self.min_temperature > self.initial_temperature:
            raise ValueError(
                f"AnnealingConfig.min_temperature = {self.min_temperature!r} must not exceed "
                f"initial_temperature = {self.initial_temperature!r}"
            )


@struct.dataclass
class AnnealingState:
    """Training state of simulated annealing.

    Attributes:
        team: ``(num_agents, num_params)`` every agent's current network.
        key: PRNG key.
        iteration: ``() int32`` iterations run (the temperature is a function of it).
        env_params: the environment's parameters (traced, so a study can vmap over them).
    """

    team: Array
    key: Array
    iteration: Array
    env_params: Any


@struct.dataclass
class AnnealingMetrics:
    """Annealing's own per-iteration diagnostics (``Metrics.learner``; stacked by ``run``).

    Attributes:
        champion_objective: ``()`` the team after this iteration's acceptance, mean system
            objective over the fixed evaluation episodes.
        temperature: ``()`` the temperature this iteration's acceptance used.
        accepted: ``(num_agents,)`` 1.0 where the agent accepted its proposal; its mean over
            iterations is the agent's acceptance rate.
        acceptance_rate: ``()`` fraction of agents that accepted this iteration.
        current_credit: ``(num_agents,)`` credit of the team before acceptance on this iteration's
            episodes.
        proposed_credit: ``(num_agents,)`` each agent's credit in its best proposed team.
        current_objective: ``()`` system objective of the team before acceptance on this
            iteration's episodes.
        weight_rms: ``(num_agents,)`` root-mean-square weight of each agent's network after
            acceptance (NaN weights would otherwise go unseen: a rover with NaN actions
            observes nothing and scores 0).
    """

    champion_objective: Array
    temperature: Array
    accepted: Array
    acceptance_rate: Array
    current_credit: Array
    proposed_credit: Array
    current_objective: Array
    weight_rms: Array


def metropolis_accept(key: Array, delta: Array, temperature: Array | float) -> Array:
    """Metropolis rule: accept where ``delta ≥ 0``, else with probability ``exp(delta / T)``.

    Args:
        key: PRNG key.
        delta: ``(…)`` improvement (proposal minus current; larger is better).
        temperature: ``()`` or broadcastable to ``delta``, ≥ 0; at 0 only ``delta ≥ 0`` passes.

    Returns:
        ``(…) bool`` acceptance. NaN deltas are rejected.
    """
    delta = jnp.asarray(delta)
    u = jax.random.uniform(key, delta.shape)
    # log(u)·T < Δ ⇔ u < exp(Δ/T) for T > 0, without dividing by T (safe at T = 0)
    return (delta >= 0) | (jnp.log(u) * temperature < delta)


def geometric_temperature(
    iteration: Array | int, initial: float, cooling: float, minimum: float
) -> Array:
    """``max(initial · cooling^iteration, minimum)``: the temperature of iteration ``iteration``."""
    t = jnp.asarray(iteration, jnp.float32)
    return jnp.maximum(initial * jnp.power(jnp.float32(cooling), t), minimum)


class SimulatedAnnealing(Algorithm[AnnealingState]):
    """Simulated annealing under the learner protocol (:class:`~spacemarl.algos.api.Algorithm`).

    Args:
        env: any environment with a bounded Box or Discrete action spec and a flat Box
            observation, whose metrics report ``objective``.
        config: :class:`AnnealingConfig`.
    """

    name = "annealing"
    config_class = AnnealingConfig
    requires = Requirements(bounded_actions=True, objective=True)
    config: AnnealingConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: AnnealingConfig | None = None) -> None:
        super().__init__(env, config)
        self.players = NetworkTeam.for_env(
            env, self.config.hidden_size, self.config.activation, owner="SimulatedAnnealing"
        )
        self.network = self.players.network

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> AnnealingState:
        """A random team ``(num_agents, num_params)`` and a fresh key."""
        k_team, k_state = jax.random.split(key)
        shape = (self.env.num_agents, self.network.num_params)
        team = self.config.init_std * jax.random.normal(k_team, shape, jnp.float32)
        return AnnealingState(team, k_state, jnp.int32(0), env_params)

    def policy_params(self, state: AnnealingState) -> Array:
        """The current team ``(num_agents, num_params)``."""
        return state.team

    def make_policy(self, policy_params: Array, deterministic: bool = True) -> Act:
        """The team ``policy_params (num_agents, num_params)`` as an :data:`Act`.

        The networks are deterministic, so the deterministic and the stochastic variant are the
        same policy (the key is unused); Discrete actions take the best allowed output.
        """
        del deterministic  # one policy: annealing searches deterministic networks
        return self.players.act(policy_params)

    def update(self, state: AnnealingState) -> tuple[AnnealingState, Metrics]:
        """One iteration: all agents propose, current and proposals play, per-agent Metropolis."""
        cfg = self.config
        num_agents = self.env.num_agents
        key, k_mut, k_eval, k_accept = jax.random.split(state.key, 4)
        proposals = jax.vmap(
            lambda k: gaussian_mutation(k, state.team, cfg.mutation_prob, cfg.mutation_std)
        )(jax.random.split(k_mut, cfg.proposals))  # (K, N, D)
        keys = jax.random.split(k_eval, cfg.episodes_per_evaluation)
        teams = jnp.concatenate([state.team[None], proposals], axis=0)  # (K + 1, N, D)
        credit, objective, episodes = jax.vmap(
            lambda t: self.players.score(t, state.env_params, keys)
        )(teams)  # (K + 1, N), (K + 1,), leaves (K + 1, episodes_per_evaluation, …)
        current_credit, proposed = credit[0], credit[1:]
        best = jnp.argmax(proposed, axis=0)  # (N,) each agent's best proposal
        agents = jnp.arange(num_agents)
        proposed_credit = proposed[best, agents]
        temperature = self.temperature(state.iteration)
        accepted = metropolis_accept(k_accept, proposed_credit - current_credit, temperature)
        team = jnp.where(accepted[:, None], proposals[best, agents], state.team)
        _, champion = self.evaluate_team(team, state.env_params, self.evaluation_keys())
        learner = AnnealingMetrics(
            champion_objective=champion,
            temperature=temperature,
            accepted=accepted.astype(jnp.float32),
            acceptance_rate=jnp.mean(accepted.astype(jnp.float32)),
            current_credit=current_credit,
            proposed_credit=proposed_credit,
            current_objective=objective[0],
            weight_rms=jnp.sqrt(jnp.mean(jnp.square(team), axis=-1)),
        )
        new_state = dataclasses.replace(state, team=team, key=key, iteration=state.iteration + 1)
        return new_state, Metrics(generation_episodes(episodes), learner)

    # -- pieces ------------------------------------------------------------------------------
    def evaluation_keys(self) -> Array:
        """The fixed evaluation keys ``(eval_episodes, 2)``, shared by every method and seed."""
        return evaluation_keys(self.config.eval_seed, self.config.eval_episodes)

    def evaluate_team(self, team: Array, env_params: Any, keys: Array) -> tuple[Array, Array]:
        """Mean credit ``(num_agents,)``, mean objective ``()`` of ``team`` over ``keys (E, 2)``."""
        return self.players.evaluate(team, env_params, keys)

    def temperature(self, iteration: Array | int) -> Array:
        """``()`` the temperature of iteration ``iteration`` under the config's schedule."""
        cfg = self.config
        return geometric_temperature(
            iteration, cfg.initial_temperature, cfg.cooling, cfg.min_temperature
        )


register_algorithm(
    SimulatedAnnealing,
    "online simulated annealing: one Metropolis chain per agent on its own credit (seed 000)",
    known_answers=(
        # tests/algos/test_annealing.py's learning test: 60 iterations of best-of-4 proposals
        # on paper-fig4 with D raise the champion's G at least 1.5-fold; 2.7 is 1.5 × the
        # highest starting level that test records (1.79), so every seed must beat it
        KnownAnswer(
            env_id="rover-v0",
            preset="paper-fig4",
            overrides={"reward": "difference"},
            config={"proposals": 4, "eval_episodes": 4},
            updates=60,
            threshold=2.7,
            seeds=4,
            metric="objective",
        ),
    ),
)

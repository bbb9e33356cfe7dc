"""Synchronous advantage actor-critic (A2C) for any environment with discrete actions.

``num_envs`` environments are stepped together for ``rollout_length`` steps; the advantages
are generalised advantage estimates (λ = 1, the default, is the classic A2C return: rewards to
the end of the rollout, bootstrapped from the critic; bootstrapping uses ``final_obs`` at a
time-out and stops at a termination). One gradient step on the policy-gradient loss, the
value loss and an entropy bonus follows each rollout. Sampling, log-probabilities, entropy and
the greedy evaluation policy all respect the action mask.

Network (seed 001): a shared trunk 1024 ReLU → 512 tanh branching into a softmax policy head
and a value head; lr 3e-4, γ 0.99. One network per agent (independent learners) or, with
``share_parameters``, one network for the team with a one-hot agent id.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from spacemarl.algos.api import (
    Act,
    Algorithm,
    KnownAnswer,
    Metrics,
    Requirements,
    register_algorithm,
)
from spacemarl.algos.common.collector import Collector, EnvLoop, Sampler, Transition
from spacemarl.algos.common.config import validate_config
from spacemarl.algos.common.distributions import MaskedCategorical, forbidden_taken
from spacemarl.algos.common.networks import ActorCritic
from spacemarl.algos.common.normalize import standardize
from spacemarl.algos.common.optim import global_norm, make_optimizer
from spacemarl.algos.common.returns import gae
from spacemarl.algos.common.team import TeamNetwork, discrete_dims
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param
from spacemarl.core.types import TimeStep

Array = jax.Array


@dataclass(frozen=True)
class A2CConfig:
    """Settings of A2C (network, lr and γ: seed 001; the rest: Mnih et al. 2016's A2C)."""

    num_envs: int = param(16, "environments stepped in parallel", low=1, high=1_000_000)
    rollout_length: int = param(5, "steps per environment between updates", low=1)
    learning_rate: float = param(3e-4, "optimiser learning rate", low=0.0, low_open=True)
    gamma: float = param(0.99, "discount factor", low=0.0, high=1.0)
    gae_lambda: float = param(
        1.0, "GAE λ (1: n-step returns to the rollout's end; 0: one-step TD)", low=0.0, high=1.0
    )
    entropy_coef: float = param(0.01, "weight of the entropy bonus", low=0.0)
    value_coef: float = param(0.5, "weight of the value loss", low=0.0)
    max_grad_norm: float = param(
        0.5, "global gradient-norm clip (inf: none)", low=0.0, low_open=True, high=math.inf
    )
    optimizer: str = param("adam", "optimiser", choices=("adam", "rmsprop"))
    normalize_advantages: bool = param(False, "standardise advantages over the rollout")
    trunk_sizes: tuple[int, ...] = param((1024, 512), "shared trunk widths", low=1)
    trunk_activations: tuple[str, ...] = param(
        ("relu", "tanh"), "activation of each trunk layer", choices=("relu", "tanh", "sigmoid")
    )
    share_parameters: bool = param(
        False, "one network for all agents (else one per agent: independent learners)"
    )
    agent_ids: bool = param(True, "append a one-hot agent id to observations when sharing")

    def __post_init__(self) -> None:
        validate_config(self)
        if len(self.trunk_sizes) != len(self.trunk_activations):
            raise ValueError(
                f"A2CConfig.trunk_activations = {self.trunk_activations!r} must have one entry "
                f"per trunk layer ({len(self.trunk_sizes)})"
            )


@struct.dataclass
class A2CState:
    """Training state of A2C (everything a resumed run needs).

    Attributes:
        params: actor-critic parameters; opt_state: optimiser state.
        loop: the ``num_envs`` environments, their last time steps, the episode statistics,
            the collection key and the team-transition count (:class:`EnvLoop`).
        updates: ``() int32``.
        env_params: the environment's parameters.
    """

    params: Any
    opt_state: Any
    loop: EnvLoop
    updates: Array
    env_params: Any


@struct.dataclass
class A2CMetrics:
    """A2C's own per-update diagnostics (``Metrics.learner``).

    Attributes:
        policy_loss, value_loss, entropy: ``()`` this update's loss terms (means over alive
            agent-steps); grad_norm: ``()`` global gradient norm before clipping.
        forbidden_actions: ``() int32`` masked actions taken while acting (always 0).
        env_steps: ``() int32`` team transitions collected so far (all environments).
    """

    policy_loss: Array
    value_loss: Array
    entropy: Array
    grad_norm: Array
    forbidden_actions: Array
    env_steps: Array


class A2C(Algorithm[A2CState]):
    """A2C under the learner protocol (:class:`~spacemarl.algos.api.Algorithm`).

    Args:
        env: any environment with a ``Discrete`` action spec and a flat ``Box`` observation.
        config: :class:`A2CConfig`.
    """

    name = "a2c"
    config_class = A2CConfig
    requires = Requirements(actions=("discrete",))
    config: A2CConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: A2CConfig | None = None) -> None:
        super().__init__(env, config)
        self.n_actions, self.obs_dim = discrete_dims(env, "A2C")
        cfg = self.config
        self.network = TeamNetwork(
            ActorCritic(self.n_actions, tuple(cfg.trunk_sizes), tuple(cfg.trunk_activations)),
            env.num_agents,
            self.obs_dim,
            cfg.share_parameters,
            cfg.agent_ids and cfg.share_parameters,
        )
        self.optimizer = make_optimizer(cfg.optimizer, cfg.learning_rate, cfg.max_grad_norm)
        # A2C's critic reads the observations, so the global state is not recorded
        self.collector = Collector(env, cfg.num_envs, record_global_state=False)

    def memory_bytes(self, n_seeds: int = 1) -> int:
        """Bytes of one rollout's storage for ``n_seeds`` runs (A2C keeps no replay)."""
        params = jax.eval_shape(self.network.init, jax.random.PRNGKey(0))
        return self.collector.rollout_bytes(
            self.sampler(params),
            self.env.default_params(),
            self.config.rollout_length,
            n_seeds=n_seeds,
        )

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> A2CState:
        """A fresh network and optimiser and ``num_envs`` reset environments."""
        k_net, k_env, k_loop = jax.random.split(key, 3)
        params = self.network.init(k_net)
        return A2CState(
            params=params,
            opt_state=self.optimizer.init(params),
            loop=self.collector.start(k_env, k_loop, env_params),
            updates=jnp.int32(0),
            env_params=env_params,
        )

    def policy_params(self, state: A2CState) -> Any:
        """The actor-critic parameters."""
        return state.params

    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        """Greedy (``deterministic``) or sampling masked policy of the actor."""

        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            logits, _ = self.network.apply(policy_params, obs)
            dist = MaskedCategorical.create(logits, mask)
            return (dist.greedy() if deterministic else dist.sample(key)), carry

        return act

    # -- pieces ------------------------------------------------------------------------------
    def sampler(self, params: Any) -> Sampler:
        """The collector's sampling policy: masked samples of the actor, for all environments
        at once (nothing extra recorded: the loss recomputes log-probabilities and values)."""

        def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
            logits, _ = self.network.apply(params, ts.obs)
            return MaskedCategorical.create(logits, ts.action_mask).sample(key), (), carry

        return sample

    def collect(self, state: A2CState) -> tuple[A2CState, Transition]:
        """Step every environment ``rollout_length`` times with the sampling policy."""
        loop, rollout = self.collector.collect(
            state.loop, self.sampler(state.params), state.env_params, self.config.rollout_length
        )
        return dataclasses.replace(state, loop=loop), rollout

    def loss(self, params: Any, rollout: Transition) -> tuple[Array, tuple[Array, Array, Array]]:
        """Total loss ``policy + value_coef · value − entropy_coef · entropy`` and its terms.

        Advantages and λ-returns are computed from the current critic and held constant.
        """
        cfg = self.config
        logits, values = self.network.apply(params, rollout.obs)  # (T, E, N, A), (T, E, N)
        _, next_values = self.network.apply(params, rollout.final_obs)
        advantages, returns = gae(
            rollout.rewards,
            jax.lax.stop_gradient(values),
            jax.lax.stop_gradient(next_values),
            rollout.terminated,
            rollout.done,
            cfg.gamma,
            cfg.gae_lambda,
        )
        weight = rollout.alive.astype(jnp.float32)
        count = jnp.maximum(jnp.sum(weight), 1.0)
        if cfg.normalize_advantages:
            advantages = standardize(advantages, rollout.alive)
        dist = MaskedCategorical.create(logits, rollout.action_mask)
        log_prob = dist.log_prob(rollout.actions)
        policy_loss = -jnp.sum(log_prob * advantages * weight) / count
        value_loss = jnp.sum(((returns - values) ** 2) * weight) / count
        entropy = jnp.sum(dist.entropy() * weight) / count
        total = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
        return total, (policy_loss, value_loss, entropy)

    def update(self, state: A2CState) -> tuple[A2CState, Metrics]:
        """One rollout and one gradient step."""
        state, rollout = self.collect(state)
        grads, (policy_loss, value_loss, entropy) = jax.grad(self.loss, has_aux=True)(
            state.params, rollout
        )
        updates, opt_state = self.optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        bad = forbidden_taken(rollout.actions, rollout.action_mask, rollout.alive)
        loop, episode_metrics = state.loop.take_metrics()
        state = dataclasses.replace(
            state,
            params=params,
            opt_state=opt_state,
            loop=loop,
            updates=state.updates + 1,
        )
        learner = A2CMetrics(
            policy_loss=policy_loss,
            value_loss=value_loss,
            entropy=entropy,
            grad_norm=global_norm(grads),
            forbidden_actions=bad,
            env_steps=state.loop.env_steps,
        )
        return state, Metrics(episode_metrics, learner)


register_algorithm(
    A2C,
    "synchronous advantage actor-critic (discrete, masked), per-agent or shared networks",
    known_answers=(
        # the team corridor's optimum is 0.7 per agent (docs: envs/toy/corridor.py)
        KnownAnswer(
            env_id="corridor-v0",
            preset="team",
            config={
                "num_envs": 16,
                "trunk_sizes": (32,),
                "trunk_activations": ("tanh",),
                "learning_rate": 3e-3,
                "gae_lambda": 0.95,
            },
            updates=400,
            threshold=0.69,
        ),
    ),
)

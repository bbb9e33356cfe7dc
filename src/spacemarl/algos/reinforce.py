"""REINFORCE: the plain Monte-Carlo policy gradient (Williams 1992), discrete or continuous.

``num_envs`` environments are stepped together for ``rollout_length`` steps with the current
policy; then one gradient step on ``−Σ log π(a_t | o_t) · (G_t − b_t)`` over the alive agents'
steps, with ``G_t = Σ_k γ^k r_{t+k}`` the discounted **return-to-go** inside the collected
window, cut at every episode end and bootstrapping nothing: no critic value enters ``G_t``,
at a termination, at a time-out or at the window's end (this is what tells REINFORCE apart
from A2C, whose target bootstraps from its critic). The return is computed by
:func:`~spacemarl.algos.common.returns.gae` with all values zero and λ = 1, which is exactly
that sum.

An episode still running when the window closes has its tail cut: its last steps' returns miss
the rewards after the window (at most ``γ^(steps left in the window)`` of the future is
missing). ``incomplete`` chooses what to do with those steps:

- ``"truncate"`` (default): keep them with the truncated return — every step is used; the
  bias is small when the window is long against the horizon ``1 / (1 − γ)`` or the episodes;
- ``"drop"``: leave them out of the loss — the loss then uses only steps whose episode ended
  inside the window, whose returns are exact Monte-Carlo returns (a time-out counts as the
  episode's end, as in REINFORCE's episodic setting). With episodes longer than the window
  nothing is left to learn from (the metrics' ``used_fraction`` shows it).

The baseline ``b_t`` (``baseline``) is ``"none"`` (the plain estimator), ``"batch_mean"``
(each agent's mean return over the rollout's kept steps: a constant, so the estimator's bias
is only that of including a sample in its own mean, O(1/samples)) or ``"value"`` (a learned
state-value ``V(o_t)`` regressed on the same returns; the advantage ``G_t − V(o_t)`` is held
constant in the policy loss). ``normalize_advantages`` standardises the advantages over the
kept steps.

Actions: ``Discrete`` spaces sample a :class:`MaskedCategorical` of the policy's logits
(forbidden actions never drawn; the greedy policy is the most probable allowed action);
bounded ``Box`` spaces a :class:`TanhGaussian` (a state-independent log-std; the pre-squash
draw is recorded, so ``log π`` is exact without inverting the squash; the greedy policy is the
squashed mean; the entropy bonus is the pre-squash Gaussian's closed form). Policies are one
network per agent or one shared network with a one-hot agent id
(:class:`~spacemarl.algos.common.team.TeamNetwork`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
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
from spacemarl.algos.common.distributions import MaskedCategorical, TanhGaussian, forbidden_taken
from spacemarl.algos.common.networks import GaussianActor, OrthoMLP, ValueMLP
from spacemarl.algos.common.normalize import standardize
from spacemarl.algos.common.optim import global_norm, make_optimizer
from spacemarl.algos.common.policy_gradient import (
    entropy_bonus,
    masked_average,
    policy_gradient_loss,
)
from spacemarl.algos.common.returns import gae
from spacemarl.algos.common.team import TeamNetwork
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep

Array = jax.Array

BASELINES = ("none", "batch_mean", "value")
INCOMPLETE = ("truncate", "drop")


@dataclass(frozen=True)
class ReinforceConfig:
    """Settings of REINFORCE (defaults: decisions of this project, see docs/algos/reinforce.md)."""

    num_envs: int = param(16, "environments stepped in parallel", low=1, high=1_000_000)
    rollout_length: int = param(
        64, "steps per environment collected for each update (the return window)", low=1
    )
    learning_rate: float = param(1e-3, "optimiser learning rate", low=0.0, low_open=True)
    gamma: float = param(0.99, "discount factor of the returns", low=0.0, high=1.0)
    baseline: str = param(
        "batch_mean",
        "subtracted from the returns: none, each agent's batch mean, or a learned value",
        choices=BASELINES,
    )
    incomplete: str = param(
        "truncate",
        "steps of an episode still running at the window's end: keep with the truncated "
        "return (truncate) or leave out of the loss (drop)",
        choices=INCOMPLETE,
    )
    normalize_advantages: bool = param(False, "standardise the advantages over the kept steps")
    entropy_coef: float = param(0.01, "weight of the entropy bonus", low=0.0)
    value_coef: float = param(0.5, "weight of the value loss (baseline 'value')", low=0.0)
    max_grad_norm: float = param(
        0.5, "global gradient-norm clip (inf: none)", low=0.0, low_open=True
    )
    optimizer: str = param("adam", "optimiser", choices=("adam", "rmsprop"))
    hidden_sizes: tuple[int, ...] = param((64, 64), "hidden widths of policy and value", low=1)
    activation: str = param("tanh", "hidden activation", choices=("relu", "tanh", "sigmoid"))
    init_log_std: float = param(
        0.0, "initial log-std of the Gaussian policy (continuous actions)", low=-5.0, high=2.0
    )
    share_parameters: bool = param(
        False, "one network for all agents (else one per agent: independent learners)"
    )
    agent_ids: bool = param(True, "append a one-hot agent id to observations when sharing")

    def __post_init__(self) -> None:
        validate_config(self)


@struct.dataclass
class ReinforceState:
    """Training state of REINFORCE (everything a resumed run needs).

    Attributes:
        params: ``{"actor": …}`` and, with baseline ``"value"``, ``{"critic": …}``.
        opt_state: optimiser state.
        loop: the environments, their last time steps, episode statistics, collection key and
            team-transition count (:class:`EnvLoop`).
        updates: ``() int32``.
        env_params: the environment's parameters.
    """

    params: Any
    opt_state: Any
    loop: EnvLoop
    updates: Array
    env_params: Any


@struct.dataclass
class ReinforceMetrics:
    """REINFORCE's own per-update diagnostics (``Metrics.learner``).

    Attributes:
        policy_loss, value_loss, entropy: ``()`` this update's loss terms (means over the
            kept agent-steps; ``value_loss`` 0 without a learned baseline).
        mean_return: ``()`` mean Monte-Carlo return-to-go of the kept agent-steps.
        used_fraction: ``()`` kept agent-steps ÷ alive agent-steps (1 with ``truncate``).
        grad_norm: ``()`` global gradient norm before clipping.
        forbidden_actions: ``() int32`` masked actions taken while acting (always 0).
        env_steps: ``() int32`` team transitions collected so far (all environments).
    """

    policy_loss: Array
    value_loss: Array
    entropy: Array
    mean_return: Array
    used_fraction: Array
    grad_norm: Array
    forbidden_actions: Array
    env_steps: Array


def monte_carlo_returns(rewards: Array, done: Array, gamma: float | Array) -> Array:
    """``(T, …)`` discounted returns-to-go inside a window, cut at episode ends, nothing
    bootstrapped: ``G_t = r_t + γ (1 − done_t) G_{t+1}``, ``G_T = 0``.

    Args:
        rewards: ``(T, …) float32`` (e.g. ``(T, E, N)``).
        done: ``(T, …) bool`` the episode ended at the step (broadcast from the left).
        gamma: discount.
    """
    zeros = jnp.zeros_like(rewards)
    # GAE with zero values and λ = 1 is the discounted reward sum to the episode's end
    return gae(rewards, zeros, zeros, done, done, gamma, 1.0)[0]


def episode_complete(done: Array) -> Array:
    """``(T, …) bool``: the step's episode ends at this step or later inside the window
    (its return-to-go is then the exact Monte-Carlo return)."""
    ended_later = jnp.cumsum(done[::-1].astype(jnp.int32), axis=0)[::-1]
    return ended_later > 0


def batch_mean_baseline(returns: Array, weight: Array) -> Array:
    """``(N,)`` each agent's mean of ``returns (T, E, N)`` over the steps ``weight`` keeps
    (0 for an agent with none)."""
    total = jnp.sum(returns * weight, axis=(0, 1))
    return total / jnp.maximum(jnp.sum(weight, axis=(0, 1)), 1.0)


def _action_setup(env: MultiAgentEnv[Any, Any]) -> tuple[Discrete | Box, int]:
    """The action space and the flat observation width (``TypeError`` otherwise)."""
    params = env.default_params()
    space, obs_spec = env.action_spec(params), env.observation_spec(params)
    if not isinstance(space, Discrete | Box):
        raise TypeError(f"REINFORCE needs a Discrete or Box action spec, got {space!r}")
    if isinstance(space, Box) and len(space.shape) != 1:
        raise TypeError(f"REINFORCE needs flat Box actions (d,), got shape {space.shape}")
    if not isinstance(obs_spec, Box) or len(obs_spec.shape) != 1:
        raise TypeError(f"REINFORCE needs a flat Box observation, got {obs_spec!r}")
    return space, obs_spec.shape[0]


class Reinforce(Algorithm[ReinforceState]):
    """REINFORCE under the learner protocol (:class:`~spacemarl.algos.api.Algorithm`).

    Args:
        env: any environment with a ``Discrete`` or bounded flat ``Box`` action spec and a flat
            ``Box`` observation.
        config: :class:`ReinforceConfig`.
    """

    name = "reinforce"
    config_class = ReinforceConfig
    requires = Requirements(actions=("discrete", "continuous"), bounded_actions=True)
    config: ReinforceConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: ReinforceConfig | None = None) -> None:
        super().__init__(env, config)
        cfg = self.config
        self.action_space, self.obs_dim = _action_setup(env)
        self.discrete = isinstance(self.action_space, Discrete)
        hidden = tuple(cfg.hidden_sizes)
        actor: nn.Module
        if isinstance(self.action_space, Discrete):
            # final gain 0.01: the first policy is nearly uniform over the allowed actions
            actor = OrthoMLP(hidden, self.action_space.n, cfg.activation, final_gain=0.01)
        else:
            actor = GaussianActor(
                hidden,
                self.action_space.shape[0],
                cfg.activation,
                init_log_std=cfg.init_log_std,
            )
        ids = cfg.agent_ids and cfg.share_parameters
        self.actor = TeamNetwork(actor, env.num_agents, self.obs_dim, cfg.share_parameters, ids)
        self.critic = (
            TeamNetwork(
                ValueMLP(hidden, cfg.activation),
                env.num_agents,
                self.obs_dim,
                cfg.share_parameters,
                ids,
            )
            if cfg.baseline == "value"
            else None
        )
        self.optimizer = make_optimizer(cfg.optimizer, cfg.learning_rate, cfg.max_grad_norm)
        # nothing reads the global state: REINFORCE's baseline (if any) sees the observations
        self.collector = Collector(env, cfg.num_envs, record_global_state=False)

    # -- distributions -------------------------------------------------------------------------
    def distribution(self, actor_params: Any, obs: Array, mask: Array) -> Any:
        """The policy at ``obs (…, N, obs_dim)``: a :class:`MaskedCategorical` (``mask
        (…, N, n_actions)``) or a :class:`TanhGaussian` in the action box (mask unused)."""
        if self.discrete:
            return MaskedCategorical.create(self.actor.apply(actor_params, obs), mask)
        mean, log_std = self.actor.apply(actor_params, obs)
        assert isinstance(self.action_space, Box)
        return TanhGaussian.for_box(mean, log_std, self.action_space)

    # -- contract ------------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> ReinforceState:
        """Fresh networks and optimiser and ``num_envs`` reset environments."""
        k_actor, k_critic, k_env, k_loop = jax.random.split(key, 4)
        params = {"actor": self.actor.init(k_actor)}
        if self.critic is not None:
            params["critic"] = self.critic.init(k_critic)
        return ReinforceState(
            params=params,
            opt_state=self.optimizer.init(params),
            loop=self.collector.start(k_env, k_loop, env_params),
            updates=jnp.int32(0),
            env_params=env_params,
        )

    def policy_params(self, state: ReinforceState) -> Any:
        """The policy network's parameters (the baseline is not needed to act)."""
        return state.params["actor"]

    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        """Greedy (most probable allowed action / squashed mean) or sampling policy."""

        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            dist = self.distribution(policy_params, obs, mask)
            if self.discrete:
                return (dist.greedy() if deterministic else dist.sample(key)), carry
            return (dist.mode() if deterministic else dist.sample(key)), carry

        return act

    # -- pieces --------------------------------------------------------------------------------
    def sampler(self, actor_params: Any) -> Sampler:
        """The collector's sampling policy; for continuous actions the pre-squash draw ``u``
        ``(E, N, d)`` is recorded as the step's extras (exact log-probabilities)."""

        def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
            dist = self.distribution(actor_params, ts.obs, ts.action_mask)
            if self.discrete:
                return dist.sample(key), (), carry
            u = dist.sample_pre_squash(key)
            return dist.squash(u), u, carry

        return sample

    def collect(self, state: ReinforceState) -> tuple[ReinforceState, Transition]:
        """Step every environment ``rollout_length`` times with the sampling policy."""
        loop, rollout = self.collector.collect(
            state.loop,
            self.sampler(state.params["actor"]),
            state.env_params,
            self.config.rollout_length,
        )
        return dataclasses.replace(state, loop=loop), rollout

    def kept(self, rollout: Transition) -> Array:
        """``(T, E, N) float32`` weights of the agent-steps in the loss: alive agents, and
        with ``incomplete="drop"`` only steps whose episode ended inside the window."""
        weight = rollout.alive
        if self.config.incomplete == "drop":
            weight = weight & episode_complete(rollout.done)[..., None]
        return weight.astype(jnp.float32)

    def loss(self, params: Any, rollout: Transition) -> tuple[Array, dict[str, Array]]:
        """Total loss ``policy + value_coef · value − entropy_coef · entropy`` and its terms
        (the returns and the baseline are held constant in the policy term)."""
        cfg = self.config
        returns = monte_carlo_returns(rollout.rewards, rollout.done, cfg.gamma)  # (T, E, N)
        weight = self.kept(rollout)
        value_loss = jnp.float32(0.0)
        if self.critic is not None:
            values = self.critic.apply(params["critic"], rollout.obs)
            value_loss = masked_average(jnp.square(returns - values), weight)
            advantages = returns - values  # held constant by policy_gradient_loss
        elif cfg.baseline == "batch_mean":
            advantages = returns - batch_mean_baseline(returns, weight)
        else:
            advantages = returns
        if cfg.normalize_advantages:
            advantages = standardize(advantages, weight > 0)
        dist = self.distribution(params["actor"], rollout.obs, rollout.action_mask)
        if self.discrete:
            log_prob, entropy = dist.log_prob(rollout.actions), dist.entropy()
        else:
            log_prob, entropy = dist.log_prob_pre_squash(rollout.extras), dist.gaussian_entropy()
        policy_loss = policy_gradient_loss(log_prob, advantages, weight)
        entropy = entropy_bonus(entropy, weight)
        total = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
        terms = {
            "policy_loss": policy_loss,
            "value_loss": value_loss,
            "entropy": entropy,
            "mean_return": masked_average(returns, weight),
            "used_fraction": jnp.sum(weight) / jnp.maximum(jnp.sum(rollout.alive), 1),
        }
        return total, terms

    def update(self, state: ReinforceState) -> tuple[ReinforceState, Metrics]:
        """One rollout and one gradient step."""
        state, rollout = self.collect(state)
        grads, terms = jax.grad(self.loss, has_aux=True)(state.params, rollout)
        updates, opt_state = self.optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        bad = (
            forbidden_taken(rollout.actions, rollout.action_mask, rollout.alive)
            if self.discrete
            else jnp.int32(0)
        )
        loop, episode_metrics = state.loop.take_metrics()
        state = dataclasses.replace(
            state, params=params, opt_state=opt_state, loop=loop, updates=state.updates + 1
        )
        learner = ReinforceMetrics(
            policy_loss=terms["policy_loss"],
            value_loss=terms["value_loss"],
            entropy=terms["entropy"],
            mean_return=terms["mean_return"],
            used_fraction=terms["used_fraction"].astype(jnp.float32),
            grad_norm=global_norm(grads),
            forbidden_actions=bad,
            env_steps=state.loop.env_steps,
        )
        return state, Metrics(episode_metrics, learner)


# the known answers' settings (tests/algos/test_reinforce.py trains the same ones)
CORRIDOR_CONFIG: dict[str, Any] = {
    "num_envs": 16,
    "rollout_length": 32,
    "hidden_sizes": (32,),
    "learning_rate": 3e-3,
}
# a window of two whole 10-step episodes: no return is truncated
POINT_GOAL_CONFIG: dict[str, Any] = {**CORRIDOR_CONFIG, "rollout_length": 20}

register_algorithm(
    Reinforce,
    "REINFORCE: Monte-Carlo policy gradient (discrete masked or squashed-Gaussian actions), "
    "optional batch-mean or learned baseline, per-agent or shared networks",
    known_answers=(
        # the team corridor's optimum is 0.7 per agent and returns move in steps of 0.1, so
        # 0.69 means optimal (envs/toy/corridor.py); the first entry sets check_algorithm's task
        KnownAnswer(
            env_id="corridor-v0",
            preset="team",
            config=CORRIDOR_CONFIG,
            updates=200,
            threshold=0.69,
        ),
        # point-to-goal on the check's evaluation keys: the optimum scores −3.04, standing still
        # −11.71, a policy at half the optimal speed −6.08; −4.8 = 80 % of the gap from standing
        # still to the optimum closed (fixed before REINFORCE first ran on it)
        KnownAnswer(
            env_id="point-goal-v0",
            preset="single",
            config=POINT_GOAL_CONFIG,
            updates=200,
            threshold=-4.8,
        ),
    ),
)

"""MA-POCA (Cohen et al. 2021; Unity ML-Agents ``trainers/poca/``) for discrete and continuous
actions.

A shared (or per-agent) actor and one attention critic
(:class:`~spacemarl.algos.common.critics.AttentionCritic`) used twice:

- the group value ``V_t = critic(obs of every alive agent)``, one number per team and step;
- agent ``j``'s counterfactual baseline ``b_j,t = critic(obs_j; obs + action of every other
  alive agent)`` — the value of the step with ``j``'s own action left out.

Credit (:func:`group_lambda_returns`): every agent's reward is its own plus its team-mates'
(``team_reward="sum"``, ML-Agents' ``add_groupmate_rewards``; the environments have no separate
group reward), and the λ-return of agent ``j``

    R_t = r_t + γ [(1 − λ) V_{t+1} + λ R_{t+1}]

ends, when ``j`` leaves the team at step ``t`` (``alive`` True, ``final_alive`` False) while
the episode goes on, with the full bootstrap ``r_t + γ V_{t+1}`` from the value of the agents
still alive. So an agent that died keeps receiving the credit for what its team goes on to earn.
The bootstrap is zeroed only when the group is done without a time-out (the episode
terminated, or nobody is left alive); a time-out bootstraps from ``final_obs``. There are no
absorbing states: a dead agent's rows are masked out of the attention and out of every loss.

Update (one per rollout): advantages ``A_j = R_j − b_j`` standardised over alive agents; PPO's
clipped surrogate; V and every ``b_j`` regressed to ``R_j`` with the clipped squared loss;
total ``L_π + 0.5 (L_V + 0.5 L_b) − β H``; one Adam over actor and critic; ``num_epochs``
passes in ``num_minibatches`` shuffled minibatches of whole team-steps; the learning rate, the
clip ε and the entropy β decay linearly over ``decay_updates`` updates to ML-Agents' floors
(1e-10, 0.1, 1e-5).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, cast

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
from spacemarl.algos.common.critics import AttentionCritic, action_features
from spacemarl.algos.common.distributions import MaskedCategorical, TanhGaussian, forbidden_taken
from spacemarl.algos.common.minibatch import flatten_steps, scan_minibatches
from spacemarl.algos.common.networks import ACTIVATIONS, GaussianActor, OrthoMLP
from spacemarl.algos.common.normalize import standardize
from spacemarl.algos.common.optim import global_norm, linear_decay, make_optimizer
from spacemarl.algos.common.policy_gradient import (
    clipped_surrogate_loss,
    clipped_value_loss,
    entropy_bonus,
    ratio_diagnostics,
)
from spacemarl.algos.common.returns import gae
from spacemarl.algos.common.team import TeamNetwork
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep

Array = jax.Array

TEAM_REWARDS = ("sum", "own", "mean")
SCHEDULES = ("linear", "constant")


@dataclass(frozen=True)
class MAPOCAConfig:
    """Settings of MA-POCA (defaults: ML-Agents' POCA trainer and SPEC's ALGORITHM DETAILS;
    a sample is one team at one step, so the buffer and batch count team-steps)."""

    num_envs: int = param(16, "environments stepped in parallel", low=1, high=1_000_000)
    rollout_length: int = param(
        640, "steps per environment between updates (buffer = num_envs × this)", low=1
    )
    num_epochs: int = param(3, "passes over each rollout", low=1, high=1_000)
    num_minibatches: int = param(
        10, "minibatches per pass (batch = buffer / this; must divide the buffer)", low=1
    )
    learning_rate: float = param(3e-4, "initial Adam learning rate", low=0.0, low_open=True)
    final_learning_rate: float = param(
        1e-10, "learning rate after decay_updates (linear schedule)", low=0.0
    )
    clip_eps: float = param(
        0.2, "initial clip ε of the policy ratio and of the value and baseline", low=0.0
    )
    final_clip_eps: float = param(0.1, "clip ε after decay_updates (linear schedule)", low=0.0)
    entropy_coef: float = param(5e-3, "initial entropy weight β", low=0.0)
    final_entropy_coef: float = param(1e-5, "β after decay_updates (linear schedule)", low=0.0)
    schedule: str = param(
        "linear", "decay of learning rate, ε and β (constant: no decay)", choices=SCHEDULES
    )
    decay_updates: int = param(
        1000, "updates over which learning rate, ε and β decay (ML-Agents: max_steps)", low=1
    )
    gamma: float = param(0.99, "discount factor γ", low=0.0, high=1.0)
    gae_lambda: float = param(0.95, "λ of the λ-returns", low=0.0, high=1.0)
    max_grad_norm: float = param(
        math.inf, "global gradient-norm clip (inf: none, as ML-Agents)", low=0.0, low_open=True
    )
    team_reward: str = param(
        "sum",
        "each agent's reward: own + team-mates' (sum), own only, or the team mean",
        choices=TEAM_REWARDS,
    )
    normalize_advantages: bool = param(True, "standardise advantages over alive agents")
    hidden_sizes: tuple[int, ...] = param((256, 256), "actor hidden widths", low=1)
    activation: str = param(
        "relu", "hidden activation of actor and critic", choices=tuple(ACTIVATIONS)
    )
    critic_embed_dim: int = param(
        256, "critic entity embedding width (divisible by critic_heads)", low=1
    )
    critic_heads: int = param(4, "attention heads of the critic", low=1, high=1024)
    critic_hidden_sizes: tuple[int, ...] = param(
        (256, 256), "critic MLP widths after the attention", low=1
    )
    agent_count_input: bool = param(True, "feed the critic the number of alive agents")
    share_parameters: bool = param(True, "one actor for all agents (else one per agent)")
    agent_ids: bool = param(False, "append a one-hot agent id to the actor's observation")
    init_log_std: float = param(0.0, "initial log-std of continuous actions", low=-5.0, high=2.0)

    def __post_init__(self) -> None:
        validate_config(self)
        if self.critic_embed_dim % self.critic_heads:
            raise ValueError(
                f"MAPOCAConfig.critic_heads = {self.critic_heads} must divide "
                f"critic_embed_dim = {self.critic_embed_dim}"
            )
        for start, end in (
            ("learning_rate", "final_learning_rate"),
            ("clip_eps", "final_clip_eps"),
            ("entropy_coef", "final_entropy_coef"),
        ):
            if getattr(self, end) > getattr(self, start):
                raise ValueError(
                    f"MAPOCAConfig.{end} = {getattr(self, end)!r} must not exceed "
                    f"{start} = {getattr(self, start)!r} (the schedule decays)"
                )
        buffer = self.num_envs * self.rollout_length
        if buffer % self.num_minibatches:
            raise ValueError(
                f"MAPOCAConfig.num_minibatches = {self.num_minibatches} must divide the buffer "
                f"num_envs × rollout_length = {buffer}"
            )


# -- credit -------------------------------------------------------------------------------------


def team_rewards(rewards: Array, alive: Array, mode: str = "sum") -> Array:
    """``(…, N)`` the reward each agent learns from.

    Args:
        rewards: ``(…, N)`` the environment's per-agent rewards of a step.
        alive: ``(…, N) bool`` the agents that acted on the step (only their rewards count).
        mode: ``sum``: own + every alive team-mate's (ML-Agents); ``own``; ``mean``: the alive
            agents' mean (for environments that pay every agent the same team reward).
    """
    if mode == "own":
        return rewards
    kept = jnp.where(alive, rewards, 0.0)
    total = jnp.sum(kept, axis=-1, keepdims=True)
    if mode == "mean":
        total = total / jnp.maximum(jnp.sum(alive, axis=-1, keepdims=True), 1)
    elif mode != "sum":
        raise ValueError(f"team_rewards: mode = {mode!r}; expected one of {TEAM_REWARDS}")
    return jnp.broadcast_to(total, rewards.shape)


def group_lambda_returns(
    rewards: Array,
    values: Array,
    next_values: Array,
    terminated: Array,
    truncated: Array,
    final_alive: Array,
    gamma: float | Array,
    lam: float | Array,
) -> Array:
    """``(T, …, N)`` MA-POCA's λ-returns of every agent.

    ``R_t = r_t + γ [(1 − λ) V(final_t) + λ R_{t+1}]`` where agent ``j`` goes on to step
    ``t + 1``; where its part of the rollout ends at ``t`` — the episode ended, or ``j`` left
    the team (``alive`` True, ``final_alive`` False), or the rollout ends — the bootstrap is
    full, ``R_t = r_t + γ V(final_t)``, and it is zero only when the group is done without a
    time-out: the episode terminated, or nobody is alive after the step (an empty team's value
    is never trained). Expressed with :func:`~spacemarl.algos.common.returns.gae`'s
    ``terminated`` (no bootstrap) / ``done`` (no continuation) split, per agent.

    Args:
        rewards: ``(T, …, N)`` each agent's reward (:func:`team_rewards`).
        values: ``(T, …)`` the group value of the alive agents acted on.
        next_values: ``(T, …)`` the group value of the agents alive after the step
            (``final_obs``, ``final_alive``: before an auto-reset).
        terminated, truncated: ``(T, …) bool``.
        final_alive: ``(T, …, N) bool`` the agents alive after the step (before an
            auto-reset); the rows of agents that did not act are the caller's to mask.
        gamma, lam: discount and λ.
    """
    no_bootstrap = jnp.logical_or(terminated, ~jnp.any(final_alive, axis=-1))  # (T, …)
    episode_done = jnp.logical_or(terminated, truncated)  # (T, …)
    ends = jnp.logical_or(episode_done[..., None], ~final_alive)  # (T, …, N)
    stop = jnp.broadcast_to(no_bootstrap[..., None], rewards.shape)
    group_value = jnp.broadcast_to(values[..., None], rewards.shape)
    group_next = jnp.broadcast_to(next_values[..., None], rewards.shape)
    return gae(rewards, group_value, group_next, stop, ends, gamma, lam)[1]


# -- the learner --------------------------------------------------------------------------------


@struct.dataclass
class MAPOCAState:
    """Training state of MA-POCA (everything a resumed run needs).

    Attributes:
        params: ``{"actor": …, "critic": …}``; opt_state: the one Adam's state.
        loop: the environments, their last time steps, episode statistics, collection key and
            team-transition count (:class:`EnvLoop`).
        key: ``(2,) uint32`` the learner's own key (minibatch shuffles).
        updates: ``() int32`` updates done (drives the decay of lr, ε and β).
        env_params: the environment's parameters.
    """

    params: Any
    opt_state: Any
    loop: EnvLoop
    key: Array
    updates: Array
    env_params: Any


@struct.dataclass
class MAPOCAMetrics:
    """MA-POCA's own per-update diagnostics (``Metrics.learner``), means over the update's
    minibatches.

    Attributes:
        policy_loss, value_loss, baseline_loss, entropy: ``()`` the loss terms (means over
            alive agent-steps).
        approx_kl, clip_fraction: ``()`` ratio diagnostics of the policy update.
        grad_norm: ``()`` global gradient norm before any clip.
        learning_rate, clip_eps, entropy_coef: ``()`` this update's decayed coefficients.
        mean_return: ``()`` mean λ-return of the alive agent-steps of the rollout.
        forbidden_actions: ``() int32`` masked actions taken while acting (always 0).
        env_steps: ``() int32`` team transitions collected so far (all environments).
    """

    policy_loss: Array
    value_loss: Array
    baseline_loss: Array
    entropy: Array
    approx_kl: Array
    clip_fraction: Array
    grad_norm: Array
    learning_rate: Array
    clip_eps: Array
    entropy_coef: Array
    mean_return: Array
    forbidden_actions: Array
    env_steps: Array


@struct.dataclass
class MAPOCABatch:
    """One rollout ready for minibatching: ``B`` team-steps, held constant by the update.

    Attributes:
        obs: ``(B, N, obs_dim)``; alive: ``(B, N) bool``; action_mask: ``(B, N, n_actions)``.
        actions: ``(B, N)`` int or ``(B, N, A)``; raw_actions: the same, pre-squash for
            continuous actions; log_prob: ``(B, N)`` under the acting policy.
        old_value: ``(B,)`` group value; old_baseline: ``(B, N)``; returns, advantages:
            ``(B, N)`` λ-returns and (standardised) advantages.
    """

    obs: Array
    alive: Array
    action_mask: Array
    actions: Array
    raw_actions: Array
    log_prob: Array
    old_value: Array
    old_baseline: Array
    returns: Array
    advantages: Array


class MAPOCA(Algorithm[MAPOCAState]):
    """MA-POCA under the learner protocol (:class:`~spacemarl.algos.api.Algorithm`).

    Args:
        env: any environment with a ``Discrete`` (masked) or bounded ``Box`` action space and
            flat observations.
        config: :class:`MAPOCAConfig`.
    """

    name = "mapoca"
    config_class = MAPOCAConfig
    requires = Requirements(actions=("discrete", "continuous"), bounded_actions=True)
    config: MAPOCAConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: MAPOCAConfig | None = None) -> None:
        super().__init__(env, config)
        cfg = self.config
        params = env.default_params()
        self.action_space = env.action_spec(params)
        self.obs_dim = int(env.observation_spec(params).shape[0])
        self.discrete = isinstance(self.action_space, Discrete)
        actor: Any
        if self.discrete:
            assert isinstance(self.action_space, Discrete)
            self.action_dim = int(self.action_space.n)
            actor = OrthoMLP(
                tuple(cfg.hidden_sizes), self.action_dim, cfg.activation, final_gain=0.01
            )
        else:
            assert isinstance(self.action_space, Box)
            self.action_dim = int(self.action_space.shape[0])
            actor = GaussianActor(
                tuple(cfg.hidden_sizes),
                self.action_dim,
                cfg.activation,
                init_log_std=cfg.init_log_std,
            )
        n = env.num_agents
        self.actor = TeamNetwork(
            actor, n, self.obs_dim, cfg.share_parameters, cfg.agent_ids and cfg.share_parameters
        )
        self.critic = AttentionCritic(
            embed_dim=cfg.critic_embed_dim,
            num_heads=cfg.critic_heads,
            hidden_sizes=tuple(cfg.critic_hidden_sizes),
            activation=cfg.activation,
            max_agents=n if cfg.agent_count_input else 0,
        )
        steps = cfg.num_epochs * cfg.num_minibatches
        constant = cfg.schedule == "constant"
        self.optimizer = make_optimizer(
            "adam",
            cfg.learning_rate,
            cfg.max_grad_norm,
            lr_schedule=cfg.schedule,
            decay_steps=None if constant else cfg.decay_updates * steps,
            final_lr_fraction=cfg.final_learning_rate / cfg.learning_rate,
        )
        # the critic reads the agents' observations, not the global state
        self.collector = Collector(env, cfg.num_envs, record_global_state=False)

    # -- pieces ------------------------------------------------------------------------------
    def _distribution(self, actor_params: Any, obs: Array, mask: Array) -> Any:
        out = self.actor.apply(actor_params, obs)
        if self.discrete:
            return MaskedCategorical.create(out, mask)
        assert isinstance(self.action_space, Box)
        mean, log_std = out
        return TanhGaussian.for_box(mean, log_std, self.action_space)

    def _log_prob_entropy(self, dist: Any, actions: Array, raw: Array) -> tuple[Array, Array]:
        if self.discrete:
            return dist.log_prob(actions), dist.entropy()
        # the exact density from the pre-squash draw; the Gaussian's entropy as the bonus
        # (the squashed one has no closed form)
        return dist.log_prob_pre_squash(raw), dist.gaussian_entropy()

    def obs_actions(self, obs: Array, actions: Array) -> Array:
        """``(…, N, obs_dim + action features)``: each agent's observation and action (one-hot
        for discrete actions), the baseline's entities."""
        features = action_features(actions, self.action_dim if self.discrete else None)
        return jnp.concatenate([obs, features], axis=-1)

    def values(self, critic_params: Any, obs: Array, alive: Array) -> Array:
        """``(…)`` group values ``V`` of ``obs (…, N, obs_dim)`` over ``alive (…, N)``."""
        return cast(Array, self.critic.apply(critic_params, obs, alive))

    def baselines(self, critic_params: Any, obs: Array, actions: Array, alive: Array) -> Array:
        """``(…, N)`` counterfactual baselines ``b_j`` of ``obs (…, N, obs_dim)``, team
        ``actions (…, N[, A])`` and ``alive (…, N)``."""
        return self.critic.baselines(critic_params, obs, self.obs_actions(obs, actions), alive)

    def value_and_baselines(
        self, critic_params: Any, obs: Array, actions: Array, alive: Array
    ) -> tuple[Array, Array]:
        """``(…)`` ``V`` and ``(…, N)`` every ``b_j`` in one pass of the critic."""
        return self.critic.value_and_baselines(
            critic_params, obs, self.obs_actions(obs, actions), alive
        )

    def coefficients(self, updates: Array) -> tuple[Array, Array, Array]:
        """``()`` learning rate, clip ε and entropy β after ``updates`` updates."""
        cfg = self.config
        if cfg.schedule == "constant":
            return (
                jnp.float32(cfg.learning_rate),
                jnp.float32(cfg.clip_eps),
                jnp.float32(cfg.entropy_coef),
            )
        total = cfg.decay_updates
        return (
            linear_decay(cfg.learning_rate, cfg.final_learning_rate, updates, total),
            linear_decay(cfg.clip_eps, cfg.final_clip_eps, updates, total),
            linear_decay(cfg.entropy_coef, cfg.final_entropy_coef, updates, total),
        )

    def sampler(self, actor_params: Any) -> Sampler:
        """The collector's policy: samples of the actor for all environments; records the
        log-probabilities and the raw draws (pre-squash for continuous actions)."""

        def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
            dist = self._distribution(actor_params, ts.obs, ts.action_mask)
            if self.discrete:
                actions = dist.sample(key)
                raw = actions
            else:
                raw = dist.sample_pre_squash(key)
                actions = dist.squash(raw)
            log_prob, _ = self._log_prob_entropy(dist, actions, raw)
            return actions, (log_prob, raw), carry

        return sample

    def _init_params(self, key: Array) -> Any:
        k_actor, k_critic = jax.random.split(key)
        n = self.env.num_agents
        obs = jnp.zeros((n, self.obs_dim), jnp.float32)
        width = self.obs_dim + self.action_dim
        alive = jnp.ones((n,), bool)
        # both encoders are created by one call with both entity groups
        critic = self.critic.init(
            k_critic, obs[:1], alive[:1], jnp.zeros((max(n - 1, 1), width)), alive[: max(n - 1, 1)]
        )
        return {"actor": self.actor.init(k_actor), "critic": critic}

    def prepare(self, params: Any, rollout: Transition) -> MAPOCABatch:
        """Values, baselines, λ-returns and advantages of a rollout under ``params`` (held
        constant), flattened to team-steps."""
        cfg = self.config
        log_prob, raw = rollout.extras
        critic = params["critic"]
        values, baselines = self.value_and_baselines(
            critic, rollout.obs, rollout.actions, rollout.alive
        )  # (T, E), (T, E, N)
        next_values = self.values(critic, rollout.final_obs, rollout.final_alive)
        rewards = team_rewards(rollout.rewards, rollout.alive, cfg.team_reward)
        returns = group_lambda_returns(
            rewards,
            values,
            next_values,
            rollout.terminated,
            rollout.truncated,
            rollout.final_alive,
            cfg.gamma,
            cfg.gae_lambda,
        )
        advantages = returns - baselines
        if cfg.normalize_advantages:
            advantages = standardize(advantages, rollout.alive)
        batch = MAPOCABatch(
            obs=rollout.obs,
            alive=rollout.alive,
            action_mask=rollout.action_mask,
            actions=rollout.actions,
            raw_actions=raw,
            log_prob=log_prob,
            old_value=values,
            old_baseline=baselines,
            returns=returns,
            advantages=advantages,
        )
        return jax.tree_util.tree_map(jax.lax.stop_gradient, flatten_steps(batch))

    def loss(
        self, params: Any, batch: MAPOCABatch, clip_eps: Array, entropy_coef: Array
    ) -> tuple[Array, tuple[Array, ...]]:
        """``L_π + 0.5 (L_V + 0.5 L_b) − β H`` of one minibatch, and its terms.

        ``L_V`` and ``L_b`` are ML-Agents' clipped squared errors ``mean(max((R − V)²,
        (R − V_clip)²))`` (twice the shared ``½ x²`` form), averaged over alive agent-steps.
        """
        alive = batch.alive
        dist = self._distribution(params["actor"], batch.obs, batch.action_mask)
        log_prob, entropy = self._log_prob_entropy(dist, batch.actions, batch.raw_actions)
        values, baselines = self.value_and_baselines(
            params["critic"], batch.obs, batch.actions, alive
        )  # (B,), (B, N)
        shape = batch.returns.shape
        policy_loss = clipped_surrogate_loss(
            log_prob, batch.log_prob, batch.advantages, clip_eps, alive
        )
        value_loss = 2.0 * clipped_value_loss(
            jnp.broadcast_to(values[..., None], shape),
            jnp.broadcast_to(batch.old_value[..., None], shape),
            batch.returns,
            clip_eps,
            alive,
            huber_delta=None,
        )
        baseline_loss = 2.0 * clipped_value_loss(
            baselines, batch.old_baseline, batch.returns, clip_eps, alive, huber_delta=None
        )
        mean_entropy = entropy_bonus(entropy, alive)
        total = policy_loss + 0.5 * (value_loss + 0.5 * baseline_loss) - entropy_coef * mean_entropy
        kl, clipped = ratio_diagnostics(log_prob, batch.log_prob, clip_eps, alive)
        return total, (policy_loss, value_loss, baseline_loss, mean_entropy, kl, clipped)

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> MAPOCAState:
        """Fresh actor and critic, one Adam, ``num_envs`` reset environments."""
        k_net, k_env, k_loop, k_learn = jax.random.split(key, 4)
        params = self._init_params(k_net)
        return MAPOCAState(
            params=params,
            opt_state=self.optimizer.init(params),
            loop=self.collector.start(k_env, k_loop, env_params),
            key=k_learn,
            updates=jnp.int32(0),
            env_params=env_params,
        )

    def update(self, state: MAPOCAState) -> tuple[MAPOCAState, Metrics]:
        """One rollout, then ``num_epochs`` × ``num_minibatches`` gradient steps."""
        cfg = self.config
        loop, rollout = self.collector.collect(
            state.loop, self.sampler(state.params["actor"]), state.env_params, cfg.rollout_length
        )
        batch = self.prepare(state.params, rollout)
        learning_rate, clip_eps, entropy_coef = self.coefficients(state.updates)
        key, k_shuffle = jax.random.split(state.key)

        def step(carry: tuple[Any, Any], minibatch: MAPOCABatch) -> tuple[tuple[Any, Any], Any]:
            params, opt_state = carry
            grads, terms = jax.grad(self.loss, has_aux=True)(
                params, minibatch, clip_eps, entropy_coef
            )
            updates, opt_state = self.optimizer.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), (*terms, global_norm(grads))

        (params, opt_state), outs = scan_minibatches(
            step,
            (state.params, state.opt_state),
            k_shuffle,
            batch,
            cfg.num_epochs,
            cfg.num_minibatches,
        )
        means = [jnp.mean(o) for o in outs]
        loop, episode_metrics = loop.take_metrics()
        bad = (
            forbidden_taken(rollout.actions, rollout.action_mask, rollout.alive)
            if (self.discrete)
            else jnp.int32(0)
        )
        learner = MAPOCAMetrics(
            policy_loss=means[0],
            value_loss=means[1],
            baseline_loss=means[2],
            entropy=means[3],
            approx_kl=means[4],
            clip_fraction=means[5],
            grad_norm=means[6],
            learning_rate=learning_rate,
            clip_eps=clip_eps,
            entropy_coef=entropy_coef,
            mean_return=jnp.sum(batch.returns * batch.alive) / jnp.maximum(jnp.sum(batch.alive), 1),
            forbidden_actions=bad,
            env_steps=loop.env_steps,
        )
        state = dataclasses.replace(
            state,
            params=params,
            opt_state=opt_state,
            loop=loop,
            key=key,
            updates=state.updates + 1,
        )
        return state, Metrics(episode_metrics, learner)

    def policy_params(self, state: MAPOCAState) -> Any:
        """The actor's parameters (the critic is needed only to train)."""
        return state.params["actor"]

    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        """Greedy over the allowed actions / the squashed mean (``deterministic``), or samples
        of the actor as in training."""

        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            dist = self._distribution(policy_params, obs, mask)
            if self.discrete:
                return (dist.greedy() if deterministic else dist.sample(key)), carry
            return (dist.mode() if deterministic else dist.sample(key)), carry

        return act


# The known answers. Thresholds are fixed from the tasks, not from the learner's scores:
# - matrix-game-v0 with the coordination payoff diag(10, 5, 8) (the same task as MADDPG's):
#   three pure equilibria; the optimum (0, 0) is also the best reply to a uniform partner, so a
#   policy gradient can reach it (on the climbing and penalty presets every policy-gradient
#   learner started uniform is drawn to the safe actions: docs/algos/mapoca.md). The next best
#   joint action pays 8, so 9.99 is the optimum. Every agent is paid the team payoff, so the
#   agents learn from the team mean (``team_reward="mean"``) rather than N times it.
# - point-goal-v0 "team": on the check's evaluation episodes the optimal policy returns −2.594
#   per agent and standing still −11.084; −4.29 closes 80 % of that gap.
COORDINATION_PAYOFF = ((10.0, 0.0, 0.0), (0.0, 5.0, 0.0), (0.0, 0.0, 8.0))
SMALL_NETWORKS: dict[str, Any] = {
    "hidden_sizes": (32,),
    "critic_embed_dim": 16,
    "critic_heads": 4,
    "critic_hidden_sizes": (32,),
}
MATRIX_GAME_CONFIG: dict[str, Any] = {
    **SMALL_NETWORKS,
    "num_envs": 16,
    "rollout_length": 8,
    "num_minibatches": 2,
    "decay_updates": 100,
    "team_reward": "mean",
}
POINT_GOAL_CONFIG: dict[str, Any] = {
    **SMALL_NETWORKS,
    "num_envs": 16,
    "rollout_length": 10,
    "num_minibatches": 2,
    "decay_updates": 200,
    "learning_rate": 3e-3,
}

register_algorithm(
    MAPOCA,
    "MA-POCA: attention critic over the alive agents, counterfactual baselines, posthumous "
    "credit, PPO clip (discrete masked or squashed-Gaussian actions)",
    known_answers=(
        KnownAnswer(
            env_id="matrix-game-v0",
            preset="climbing",
            overrides={"payoff": [list(row) for row in COORDINATION_PAYOFF]},
            config=MATRIX_GAME_CONFIG,
            updates=100,
            threshold=9.99,
        ),
        KnownAnswer(
            env_id="point-goal-v0",
            preset="team",
            config=POINT_GOAL_CONFIG,
            updates=200,
            threshold=-4.29,
        ),
    ),
)

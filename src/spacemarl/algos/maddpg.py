"""MADDPG (Lowe et al. 2017) with MATD3 (Ackermann et al. 2019) as options of one learner.

Every agent ``i`` has a deterministic actor ``μ_i(o_i)`` and a centralised critic
``Q_i(x_i, a_1, …, a_N)`` over its row ``x_i`` of the environment's agent-specific global state
and the joint action (:class:`~spacemarl.algos.common.critics.CentralCritic`; one critic per
agent by default, or one shared critic with an agent id). One update collects
``steps_per_update`` vectorised steps with exploration through the shared
:class:`~spacemarl.algos.common.collector.Collector`, adds each team step once to the replay
(one slot holds the whole team's transition, which the centralised critic needs together), and
takes ``gradient_steps`` gradient steps once ``learning_starts`` transitions are stored:

- critic: ``y_i = r_i + γ (1 − terminated) Q'_i(x'_i, μ'_1(o'_1), …, μ'_N(o'_N))`` from the
  target networks, regressed by every alive agent's critic. A time-out is not a termination:
  it bootstraps from the reached state (``final_obs``, ``final_global_state``,
  ``final_action_mask`` of the ending episode, never the next episode's first state);
- actor: ``μ_i`` ascends ``Q_i`` with its own action from the policy and the other agents'
  actions from the buffer, plus ``logit_regularization · mean(raw outputs²)``;
- soft (Polyak) target updates with rate ``tau`` (:mod:`~spacemarl.algos.common.targets`).

Actions. Continuous (a bounded ``Box``): the actor's outputs are squashed by ``tanh`` into the
box; exploration adds Gaussian noise (in units of the box's half-width, annealed linearly from
``exploration_std_start`` to ``exploration_std_end``) and clips to the box. Discrete: the actor
outputs logits; acting samples the masked categorical (the argmax of a Gumbel-softmax sample),
and the losses use the Gumbel-softmax relaxation
(:func:`~spacemarl.algos.common.distributions.gumbel_softmax`, temperature 1; the reference's
soft sample, or straight-through with ``gumbel_hard``). Forbidden actions are masked in the
logits everywhere (the reached state's mask for the target actions), so they get probability 0.
The critic sees discrete actions as one-hots and continuous ones scaled to ``[−1, 1]``.

MATD3 (``twin_critics``, ``policy_delay``, ``target_noise``): two critics per agent with the
minimum of their targets, the actors and all targets updated every ``policy_delay`` critic
steps, and clipped Gaussian noise on the target actors' continuous actions (target policy
smoothing; for discrete actions the Gumbel-softmax sample already smooths the target). The
``matd3`` registry name is the same learner with those three on.

Defaults follow the reference implementations (SPEC, ALGORITHM DETAILS): Adam lr 1e-2, γ 0.95,
batch 1024, replay 1e6, 2 × 64 ReLU, gradient-norm clip 0.5, τ 0.01, an update every 100
environment steps once the buffer holds 1024 × 25 transitions. ``docs/algos/maddpg.md`` lists
every field and its source.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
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
from spacemarl.algos.common.collector import Collector, EnvLoop, Sampler
from spacemarl.algos.common.config import validate_config
from spacemarl.algos.common.critics import CentralCritic, action_features, critic_inputs
from spacemarl.algos.common.distributions import (
    MaskedCategorical,
    forbidden_taken,
    gumbel_softmax,
    logit_penalty,
    masked_argmax,
)
from spacemarl.algos.common.minibatch import flatten_steps
from spacemarl.algos.common.networks import OrthoMLP
from spacemarl.algos.common.optim import global_norm, make_optimizer
from spacemarl.algos.common.replay import (
    ReplayBuffer,
    buffer_capacity,
    check_memory,
    memory_bytes,
    replay_add,
    replay_init,
    replay_sample,
)
from spacemarl.algos.common.targets import soft_update
from spacemarl.algos.common.team import TeamNetwork
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep

Array = jax.Array
INF = math.inf


@dataclass(frozen=True)
class MADDPGConfig:
    """Settings of MADDPG / MATD3 (defaults: MADDPG's reference implementation, Lowe et al.
    2017; see ``docs/algos/maddpg.md``)."""

    num_envs: int = param(1, "environments stepped in parallel", low=1, high=1_000_000)
    steps_per_update: int = param(
        100, "vectorised environment steps per update (reference: an update every 100)", low=1
    )
    gradient_steps: int = param(1, "gradient steps per update", low=1, high=10_000)
    total_updates: int = param(
        15_000,
        "planned updates; sizes the buffer to min(capacity, updates × steps × envs)",
        low=1,
    )
    buffer_capacity: int = param(1_000_000, "replay capacity in team transitions", low=1)
    batch_size: int = param(1024, "team transitions per gradient step", low=1, high=10_000_000)
    learning_starts: int = param(
        25_600, "team transitions stored before the first gradient step (1024 × 25)", low=1
    )
    actor_learning_rate: float = param(1e-2, "actors' Adam learning rate", low=0.0, low_open=True)
    critic_learning_rate: float = param(1e-2, "critics' Adam learning rate", low=0.0, low_open=True)
    gamma: float = param(0.95, "discount factor", low=0.0, high=1.0)
    tau: float = param(
        0.01,
        "Polyak rate of the target networks per target update",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    max_grad_norm: float = param(
        0.5,
        "global gradient-norm clip of actors and critics (inf: none)",
        low=0.0,
        low_open=True,
        high=INF,
    )
    actor_hidden_sizes: tuple[int, ...] = param((64, 64), "actor hidden widths", low=1)
    critic_hidden_sizes: tuple[int, ...] = param((64, 64), "critic hidden widths", low=1)
    activation: str = param("relu", "hidden activation", choices=("relu", "tanh", "sigmoid"))
    share_actor_parameters: bool = param(
        False, "one actor for all agents (else one per agent, the reference's)"
    )
    share_critic_parameters: bool = param(
        False, "one critic for all agents (else one per agent, the reference's)"
    )
    agent_ids: bool = param(True, "append a one-hot agent id to the inputs of shared networks")
    gumbel_temperature: float = param(
        1.0, "Gumbel-softmax temperature (discrete actions)", low=0.0, low_open=True
    )
    gumbel_hard: bool = param(
        False, "straight-through Gumbel-softmax (one-hot forward) instead of the soft sample"
    )
    logit_regularization: float = param(
        1e-3, "weight of mean(actor outputs²) in the actor loss", low=0.0
    )
    exploration_std_start: float = param(
        0.3, "continuous actions: exploration noise std (× half-width) at the start", low=0.0
    )
    exploration_std_end: float = param(
        0.05, "continuous actions: exploration noise std after the decay", low=0.0
    )
    exploration_decay_updates: int = param(
        10_000, "updates over which the exploration std decays linearly", low=1
    )
    twin_critics: bool = param(False, "MATD3: two critics per agent, minimum target")
    policy_delay: int = param(
        1, "MATD3: critic steps per actor and target update (1: MADDPG)", low=1, high=1_000
    )
    target_noise: float = param(
        0.0, "MATD3: std of the noise on target actions (× half-width; 0: none)", low=0.0
    )
    target_noise_clip: float = param(
        0.5, "MATD3: the target-action noise is clipped to ± this", low=0.0
    )

    def __post_init__(self) -> None:
        validate_config(self)
        if self.exploration_std_end > self.exploration_std_start:
            raise ValueError(
                f"{type(self).__name__}.exploration_std_end = {self.exploration_std_end} must "
                f"not exceed exploration_std_start = {self.exploration_std_start}"
            )


@dataclass(frozen=True)
class MATD3Config(MADDPGConfig):
    """MADDPG's settings with MATD3's three changes on (Ackermann et al. 2019; Fujimoto et al.
    2018's TD3 values): twin critics, actor and target updates every 2 critic steps, target
    noise σ 0.2 clipped at 0.5."""

    twin_critics: bool = param(True, "MATD3: two critics per agent, minimum target")
    policy_delay: int = param(
        2, "MATD3: critic steps per actor and target update (1: MADDPG)", low=1, high=1_000
    )
    target_noise: float = param(
        0.2, "MATD3: std of the noise on target actions (× half-width; 0: none)", low=0.0
    )


@struct.dataclass
class ReplayItem:
    """One team step as stored in the replay (one slot per vectorised step and environment).

    Attributes:
        obs: ``(N, obs_dim) float32`` observations acted on.
        action_mask: ``(N, n_actions) bool`` their masks (``(N, 1)`` for continuous actions).
        global_state: ``(N, state_dim) float32`` the critic's rows of the state acted on.
        actions: ``(N,) int32`` discrete or ``(N, action_dim) float32`` continuous actions.
        rewards: ``(N,) float32``.
        next_obs: ``(N, obs_dim)`` observations reached (``final_obs``: before an auto-reset).
        next_action_mask: ``(N, n_actions) bool`` the reached state's masks.
        next_global_state: ``(N, state_dim)`` the reached state's rows.
        terminated: ``() bool`` no bootstrap past this step (a time-out is not one).
        alive: ``(N,) bool`` agents that acted.
    """

    obs: Array
    action_mask: Array
    global_state: Array
    actions: Array
    rewards: Array
    next_obs: Array
    next_action_mask: Array
    next_global_state: Array
    terminated: Array
    alive: Array


@struct.dataclass
class MADDPGState:
    """Training state of MADDPG / MATD3 (everything a resumed run needs).

    Attributes:
        actor_params, target_actor_params: actors (one set, or N stacked).
        critic_params, target_critic_params: critics stacked on a leading axis of 1 or 2
            (twin critics), each one set or N stacked.
        actor_opt_state, critic_opt_state: Adam states.
        buffer: the replay of :class:`ReplayItem`.
        loop: the environments, their last time steps, the episode statistics and the
            collection key (:class:`~spacemarl.algos.common.collector.EnvLoop`).
        key: the learner's PRNG key (batches, Gumbel and target noise).
        updates: ``() int32`` updates run.
        gradient_steps: ``() int32`` critic steps taken (drives the policy delay).
        env_params: the environment's parameters.
    """

    actor_params: Any
    target_actor_params: Any
    critic_params: Any
    target_critic_params: Any
    actor_opt_state: Any
    critic_opt_state: Any
    buffer: ReplayBuffer
    loop: EnvLoop
    key: Array
    updates: Array
    gradient_steps: Array
    env_params: Any


@struct.dataclass
class MADDPGMetrics:
    """MADDPG's own per-update diagnostics (``Metrics.learner``; stacked by ``run``).

    Attributes:
        critic_loss: ``()`` mean squared TD error over the update's critic steps (summed
            over twin critics; 0 before learning starts).
        actor_loss: ``()`` ``−mean Q_i`` plus the regulariser, mean over the update's actor
            steps (0 when none ran: before learning starts or between delayed steps).
        q_mean: ``()`` mean Q of the replayed actions (first critic).
        critic_grad_norm, actor_grad_norm: ``()`` global gradient norms before clipping.
        exploration_std: ``()`` the continuous exploration std used while acting.
        forbidden_actions: ``() int32`` masked actions taken while acting (always 0).
        buffer_size: ``() int32`` transitions stored.
        gradient_steps: ``() int32`` critic steps taken so far.
        env_steps: ``() int32`` team transitions collected so far (all environments).
    """

    critic_loss: Array
    actor_loss: Array
    q_mean: Array
    critic_grad_norm: Array
    actor_grad_norm: Array
    exploration_std: Array
    forbidden_actions: Array
    buffer_size: Array
    gradient_steps: Array
    env_steps: Array


class MADDPG(Algorithm[MADDPGState]):
    """MADDPG (and, through its config, MATD3) under the learner protocol.

    Args:
        env: an environment with a ``Discrete`` or a bounded ``Box`` action spec, a flat
            ``Box`` observation and a ``global_state``.
        config: :class:`MADDPGConfig`.
    """

    name = "maddpg"
    config_class = MADDPGConfig
    requires = Requirements(bounded_actions=True, global_state=True)
    config: MADDPGConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: MADDPGConfig | None = None) -> None:
        super().__init__(env, config)
        cfg = self.config
        params = env.default_params()
        spec = env.action_spec(params)
        obs_spec = env.observation_spec(params)
        self.obs_dim = int(obs_spec.shape[0])
        self.discrete = isinstance(spec, Discrete)
        self.centre: np.ndarray = np.zeros((0,), np.float32)
        self.half_width: np.ndarray = np.zeros((0,), np.float32)
        self.action_shape: tuple[int, ...] = ()
        if isinstance(spec, Discrete):
            self.n_actions = int(spec.n)
            self.action_dim = self.n_actions  # one-hot width the critic sees
        elif isinstance(spec, Box):
            self.n_actions = 1
            self.action_dim = int(np.prod(spec.shape))
            low = np.broadcast_to(np.asarray(spec.low, np.float32), spec.shape).reshape(-1)
            high = np.broadcast_to(np.asarray(spec.high, np.float32), spec.shape).reshape(-1)
            self.centre, self.half_width = (high + low) / 2, (high - low) / 2
            self.action_shape = tuple(spec.shape)
        else:  # Requirements refuse other spaces first; kept for a clear error
            raise TypeError(f"{self.name} needs a Discrete or Box action spec, got {spec!r}")
        n = env.num_agents
        self.state_dim = int(
            jax.eval_shape(
                lambda k: env.global_state(env.reset(k, params)[0], params),
                jax.random.PRNGKey(0),
            ).shape[-1]
        )
        shared = cfg.share_actor_parameters
        # policy heads start small (final gain 0.01): near-uniform logits, actions near centre
        self.actor = TeamNetwork(
            OrthoMLP(
                tuple(cfg.actor_hidden_sizes), self.action_dim, cfg.activation, final_gain=0.01
            ),
            n,
            self.obs_dim,
            shared,
            cfg.agent_ids and shared,
        )
        self.critic = CentralCritic(
            num_agents=n,
            state_dim=self.state_dim,
            action_dim=self.action_dim,
            hidden_sizes=tuple(cfg.critic_hidden_sizes),
            activation=cfg.activation,
            share_parameters=cfg.share_critic_parameters,
            agent_ids=cfg.agent_ids,
        )
        self.num_critics = 2 if cfg.twin_critics else 1
        self.actor_optimizer = make_optimizer("adam", cfg.actor_learning_rate, cfg.max_grad_norm)
        self.critic_optimizer = make_optimizer("adam", cfg.critic_learning_rate, cfg.max_grad_norm)
        self.collector = Collector(env, cfg.num_envs, record_global_state=True)
        total = cfg.total_updates * cfg.steps_per_update * cfg.num_envs
        self.capacity = max(buffer_capacity(cfg.buffer_capacity, total), self.items_per_update)

    @property
    def items_per_update(self) -> int:
        """Team transitions one update adds to the replay (``steps_per_update × num_envs``)."""
        return self.config.steps_per_update * self.config.num_envs

    # -- memory ------------------------------------------------------------------------------
    def _example_item(self) -> ReplayItem:
        n = self.env.num_agents
        if self.discrete:
            actions = jnp.zeros((n,), jnp.int32)
        else:
            actions = jnp.zeros((n, *self.action_shape), jnp.float32)
        obs = jnp.zeros((n, self.obs_dim), jnp.float32)
        mask = jnp.zeros((n, self.n_actions), bool)
        state = jnp.zeros((n, self.state_dim), jnp.float32)
        return ReplayItem(
            obs=obs,
            action_mask=mask,
            global_state=state,
            actions=actions,
            rewards=jnp.zeros((n,), jnp.float32),
            next_obs=obs,
            next_action_mask=mask,
            next_global_state=state,
            terminated=jnp.asarray(False),
            alive=jnp.zeros((n,), bool),
        )

    def memory_bytes(self, n_seeds: int = 1) -> int:
        """Bytes of the replay buffers of ``n_seeds`` runs (the dominant cost)."""
        return memory_bytes(self._example_item(), self.capacity) * n_seeds

    def check_memory(self, n_seeds: int = 1, available: int | None = None) -> None:
        """Raise ``MemoryError`` with the estimate if ``n_seeds`` buffers would not fit."""
        check_memory(
            self.memory_bytes(n_seeds),
            f"{self.name} replay ({n_seeds} seed(s) × {self.capacity} transitions)",
            available,
        )

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> MADDPGState:
        """Fresh actors and critics (targets = online), an empty replay, reset environments."""
        self.check_memory(1)
        k_actor, k_critic, k_env, k_loop, k_state = jax.random.split(key, 5)
        actor_params = self.actor.init(k_actor)
        critic_params = jax.vmap(self.critic.init)(jax.random.split(k_critic, self.num_critics))
        return MADDPGState(
            actor_params=actor_params,
            target_actor_params=actor_params,
            critic_params=critic_params,
            target_critic_params=critic_params,
            actor_opt_state=self.actor_optimizer.init(actor_params),
            critic_opt_state=self.critic_optimizer.init(critic_params),
            buffer=replay_init(self._example_item(), self.capacity),
            loop=self.collector.start(k_env, k_loop, env_params),
            key=k_state,
            updates=jnp.int32(0),
            gradient_steps=jnp.int32(0),
            env_params=env_params,
        )

    def policy_params(self, state: MADDPGState) -> Any:
        """The actors' parameters."""
        return state.actor_params

    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        """The greedy policy (``deterministic``: the masked argmax of the logits, or the
        squashed action) or the exploring one (a masked categorical sample, or Gaussian noise
        at ``exploration_std_end``)."""
        std = jnp.float32(self.config.exploration_std_end)

        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            raw = self.actor.apply(policy_params, obs)
            if deterministic:
                return self.greedy_actions(raw, mask), carry
            return self.explore_actions(raw, mask, key, std), carry

        return act

    # -- acting ------------------------------------------------------------------------------
    def to_env_actions(self, unit: Array) -> Array:
        """Continuous actions of features ``unit (…, N, action_dim)`` in ``[−1, 1]``: the box's
        ``centre + half_width · unit`` in the action spec's shape."""
        out = jnp.asarray(self.centre) + jnp.asarray(self.half_width) * unit
        return jnp.reshape(out, (*unit.shape[:-1], *self.action_shape))

    def greedy_actions(self, raw: Array, mask: Array) -> Array:
        """``(…, N)`` masked argmax, or ``(…, N, *action_shape)`` squashed, of ``raw`` outputs."""
        if self.discrete:
            return masked_argmax(raw, mask)
        return self.to_env_actions(jnp.tanh(raw))

    def explore_actions(self, raw: Array, mask: Array, key: Array, std: Array) -> Array:
        """Exploring actions of ``raw (…, N, out)``: a masked categorical sample (the argmax of
        a Gumbel-softmax sample), or ``tanh(raw) + std · N(0, 1)`` clipped to the box."""
        if self.discrete:
            return MaskedCategorical.create(raw, mask).sample(key)
        noise = std * jax.random.normal(key, raw.shape, jnp.float32)
        return self.to_env_actions(jnp.clip(jnp.tanh(raw) + noise, -1.0, 1.0))

    def exploration_std(self, updates: Array) -> Array:
        """``()`` the continuous exploration std after ``updates`` updates (linear decay)."""
        cfg = self.config
        frac = jnp.minimum(updates.astype(jnp.float32) / cfg.exploration_decay_updates, 1.0)
        return cfg.exploration_std_start + frac * (
            cfg.exploration_std_end - cfg.exploration_std_start
        )

    def sampler(self, actor_params: Any, std: Array) -> Sampler:
        """The collector's sampling policy: exploring actions for every environment at once."""

        def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
            raw = self.actor.apply(actor_params, ts.obs)
            return self.explore_actions(raw, ts.action_mask, key, std), (), carry

        return sample

    # -- critic features ---------------------------------------------------------------------
    def replay_features(self, actions: Array) -> Array:
        """``(…, N, action_dim)`` critic features of stored actions: one-hots, or continuous
        actions scaled to ``[−1, 1]``."""
        if self.discrete:
            return action_features(actions, self.n_actions)
        flat = jnp.reshape(actions, (*actions.shape[: actions.ndim - len(self.action_shape)], -1))
        unit = (flat - jnp.asarray(self.centre)) / jnp.asarray(self.half_width)
        return action_features(unit)

    def policy_features(self, raw: Array, mask: Array, key: Array, noise_std: float = 0.0) -> Array:
        """Differentiable critic features of the actors' actions from ``raw (…, N, out)``: a
        Gumbel-softmax sample of the masked logits, or ``tanh(raw)`` (with clipped Gaussian
        noise of ``noise_std`` for MATD3's target smoothing)."""
        cfg = self.config
        if self.discrete:
            return gumbel_softmax(key, raw, mask, cfg.gumbel_temperature, cfg.gumbel_hard)
        unit = jnp.tanh(raw)
        if noise_std > 0.0:
            noise = noise_std * jax.random.normal(key, raw.shape, jnp.float32)
            noise = jnp.clip(noise, -cfg.target_noise_clip, cfg.target_noise_clip)
            unit = jnp.clip(unit + noise, -1.0, 1.0)
        return unit

    def q_values(self, critic_params: Any, global_state: Array, joint: Array) -> Array:
        """``(K, …, N)`` every critic's ``Q_i(x_i, a_1..a_N)`` for one joint action per team
        (``global_state (…, N, S)``, ``joint (…, N, action_dim)``)."""
        return jax.vmap(self.critic.apply, in_axes=(0, None, None))(
            critic_params, global_state, joint
        )

    def own_action_q(
        self, critic_params: Any, global_state: Array, replayed: Array, own: Array
    ) -> Array:
        """``(B, N)`` ``Q_i`` of the first critic with agent ``i``'s action replaced by
        ``own[:, i]`` and the others' from the replay (``(B, N, action_dim)`` each)."""
        n = self.env.num_agents
        eye = jnp.eye(n, dtype=bool)[None, :, :, None]  # (1, i, j, 1)
        joint = jnp.where(eye, own[:, None], replayed[:, None])  # (B, i, j, A): i's view
        rows = jnp.broadcast_to(global_state[:, None], (*joint.shape[:3], self.state_dim))
        inputs = critic_inputs(rows, joint)  # (B, i, r, S + N·A): row r with i's joint action
        diagonal = jnp.moveaxis(jnp.diagonal(inputs, axis1=1, axis2=2), -1, 1)  # (B, N, W)
        first = jax.tree_util.tree_map(lambda x: x[0], critic_params)
        return self.critic.network.apply(first, diagonal)

    # -- losses ------------------------------------------------------------------------------
    def critic_loss(
        self, critic_params: Any, target: Array, batch: ReplayItem
    ) -> tuple[Array, Array]:
        """Squared TD error of every critic, averaged over alive agents and summed over the
        critics, and the first critic's mean Q. ``target (B, N)`` is held constant."""
        q = self.q_values(critic_params, batch.global_state, self.replay_features(batch.actions))
        weight = batch.alive.astype(jnp.float32)
        count = jnp.maximum(jnp.sum(weight), 1.0)
        per_critic = jnp.sum(jnp.square(q - target[None]) * weight, axis=(1, 2)) / count
        return jnp.sum(per_critic), jnp.sum(q[0] * weight) / count

    def td_target(self, state: MADDPGState, batch: ReplayItem, key: Array) -> Array:
        """``(B, N)`` ``r_i + γ (1 − terminated) min_k Q'_k,i(x', μ'(o'))`` from the targets."""
        cfg = self.config
        raw = self.actor.apply(state.target_actor_params, batch.next_obs)
        features = self.policy_features(raw, batch.next_action_mask, key, cfg.target_noise)
        q_next = self.q_values(state.target_critic_params, batch.next_global_state, features)
        not_term = 1.0 - batch.terminated.astype(jnp.float32)[:, None]
        return jax.lax.stop_gradient(batch.rewards + cfg.gamma * not_term * jnp.min(q_next, 0))

    def actor_loss(
        self, actor_params: Any, critic_params: Any, batch: ReplayItem, key: Array
    ) -> Array:
        """``−mean Q_i(x, a_{−i} replayed, μ_i(o_i))`` over alive agents, plus
        ``logit_regularization · mean(raw²)``."""
        raw = self.actor.apply(actor_params, batch.obs)
        own = self.policy_features(raw, batch.action_mask, key)
        replayed = self.replay_features(batch.actions)
        q = self.own_action_q(critic_params, batch.global_state, replayed, own)
        weight = batch.alive.astype(jnp.float32)
        mean_q = jnp.sum(q * weight) / jnp.maximum(jnp.sum(weight), 1.0)
        return -mean_q + self.config.logit_regularization * logit_penalty(raw)

    # -- update ------------------------------------------------------------------------------
    def gradient_step(self, state: MADDPGState) -> tuple[MADDPGState, tuple[Array, ...]]:
        """One critic step; every ``policy_delay``-th also an actor step and target update."""
        cfg = self.config
        key, k_batch, k_target, k_actor = jax.random.split(state.key, 4)
        batch = replay_sample(state.buffer, k_batch, cfg.batch_size)
        target = self.td_target(state, batch, k_target)
        (c_loss, q_mean), c_grads = jax.value_and_grad(self.critic_loss, has_aux=True)(
            state.critic_params, target, batch
        )
        c_updates, c_opt = self.critic_optimizer.update(
            c_grads, state.critic_opt_state, state.critic_params
        )
        critic_params = optax.apply_updates(state.critic_params, c_updates)
        steps = state.gradient_steps + 1

        def actor_and_targets(s: MADDPGState) -> tuple[Any, Any, Any, Any, Array, Array]:
            a_loss, a_grads = jax.value_and_grad(self.actor_loss)(
                s.actor_params, critic_params, batch, k_actor
            )
            a_updates, a_opt = self.actor_optimizer.update(
                a_grads, s.actor_opt_state, s.actor_params
            )
            actor_params = optax.apply_updates(s.actor_params, a_updates)
            return (
                actor_params,
                a_opt,
                soft_update(actor_params, s.target_actor_params, cfg.tau),
                soft_update(critic_params, s.target_critic_params, cfg.tau),
                a_loss,
                global_norm(a_grads),
            )

        def hold(s: MADDPGState) -> tuple[Any, Any, Any, Any, Array, Array]:
            zero = jnp.float32(0.0)
            return (
                s.actor_params,
                s.actor_opt_state,
                s.target_actor_params,
                s.target_critic_params,
                zero,
                zero,
            )

        actor_step = steps % cfg.policy_delay == 0
        actor_params, a_opt, target_actor, target_critic, a_loss, a_norm = jax.lax.cond(
            actor_step, actor_and_targets, hold, state
        )
        state = dataclasses.replace(
            state,
            actor_params=actor_params,
            target_actor_params=target_actor,
            critic_params=critic_params,
            target_critic_params=target_critic,
            actor_opt_state=a_opt,
            critic_opt_state=c_opt,
            key=key,
            gradient_steps=steps,
        )
        ran = jnp.asarray(True)
        return state, (c_loss, a_loss, q_mean, global_norm(c_grads), a_norm, ran, actor_step)

    def learn(self, state: MADDPGState) -> tuple[MADDPGState, tuple[Array, ...]]:
        """``gradient_steps`` gradient steps if ``learning_starts`` transitions are stored;
        the diagnostics are means over the steps that ran (critic) and over those that also
        updated the actors (actor)."""
        zero = jnp.float32(0.0)
        skipped = (zero, zero, zero, zero, zero, jnp.asarray(False), jnp.asarray(False))

        def step(s: MADDPGState, _: None) -> tuple[MADDPGState, tuple[Array, ...]]:
            return jax.lax.cond(
                s.buffer.size >= self.config.learning_starts,
                self.gradient_step,
                lambda x: (x, skipped),
                s,
            )

        state, outs = jax.lax.scan(step, state, None, length=self.config.gradient_steps)
        c_loss, a_loss, q_mean, c_norm, a_norm, critic_ran, actor_ran = outs

        def mean_where(x: Array, ran: Array) -> Array:
            w = ran.astype(jnp.float32)
            return jnp.sum(x * w) / jnp.maximum(jnp.sum(w), 1.0)

        return state, (
            mean_where(c_loss, critic_ran),
            mean_where(a_loss, actor_ran),
            mean_where(q_mean, critic_ran),
            mean_where(c_norm, critic_ran),
            mean_where(a_norm, actor_ran),
        )

    def update(self, state: MADDPGState) -> tuple[MADDPGState, Metrics]:
        """Collect ``steps_per_update`` vectorised steps into the replay, then learn."""
        std = self.exploration_std(state.updates)
        loop, rollout = self.collector.collect(
            state.loop,
            self.sampler(state.actor_params, std),
            state.env_params,
            self.config.steps_per_update,
        )
        items = ReplayItem(
            obs=rollout.obs,
            action_mask=rollout.action_mask,
            global_state=rollout.global_state,
            actions=rollout.actions,
            rewards=rollout.rewards,
            next_obs=rollout.final_obs,
            next_action_mask=rollout.final_action_mask,
            next_global_state=rollout.final_global_state,
            terminated=rollout.terminated,
            alive=rollout.alive,
        )
        if self.discrete:
            bad = forbidden_taken(rollout.actions, rollout.action_mask, rollout.alive)
        else:
            bad = jnp.int32(0)
        state = dataclasses.replace(
            state, loop=loop, buffer=replay_add(state.buffer, flatten_steps(items))
        )
        state, (c_loss, a_loss, q_mean, c_norm, a_norm) = self.learn(state)
        loop, episode_metrics = state.loop.take_metrics()
        state = dataclasses.replace(state, loop=loop, updates=state.updates + 1)
        learner = MADDPGMetrics(
            critic_loss=c_loss,
            actor_loss=a_loss,
            q_mean=q_mean,
            critic_grad_norm=c_norm,
            actor_grad_norm=a_norm,
            exploration_std=std,
            forbidden_actions=bad,
            buffer_size=state.buffer.size,
            gradient_steps=state.gradient_steps,
            env_steps=state.loop.env_steps,
        )
        return state, Metrics(episode_metrics, learner)


class MATD3(MADDPG):
    """MATD3: :class:`MADDPG` with :class:`MATD3Config`'s defaults (twin critics with the
    minimum target, delayed actor and target updates, clipped target-action noise)."""

    name = "matd3"
    config_class = MATD3Config


# The known answers. Thresholds are fixed from the tasks, not from the learner's scores:
# - point-goal-v0 "team": on the fixed evaluation episodes the optimal policy returns −2.594
#   per agent and standing still −11.084; the threshold −3.45 is 90 % of the way from
#   standing still to the optimum (random actions: −10.58).
# - matrix-game-v0 with the coordination payoff diag(10, 5, 8): three pure equilibria, the
#   optimal one (0, 0) also the best reply to a uniform partner, so a centralised critic with
#   the actors' Gumbel-softmax gradient should reach it; the next best joint action pays 8,
#   so the threshold 9.99 is the optimum (a learner stuck at another equilibrium fails).
COORDINATION_PAYOFF = ((10.0, 0.0, 0.0), (0.0, 5.0, 0.0), (0.0, 0.0, 8.0))
POINT_GOAL_CONFIG: dict[str, Any] = {
    "num_envs": 16,
    "steps_per_update": 1,
    "total_updates": 1_000,
    "buffer_capacity": 16_000,
    "batch_size": 256,
    "learning_starts": 512,
    "actor_learning_rate": 1e-3,
    "critic_learning_rate": 1e-3,
    "exploration_decay_updates": 600,
}
MATRIX_GAME_CONFIG: dict[str, Any] = {
    "num_envs": 16,
    "steps_per_update": 1,
    "total_updates": 300,
    "buffer_capacity": 4_800,
    "batch_size": 128,
    "learning_starts": 512,
    "actor_learning_rate": 1e-3,
    "critic_learning_rate": 1e-2,
}


def _known_answers() -> tuple[KnownAnswer, ...]:
    # the matrix game first: check_algorithm runs every protocol check on the first answer's
    # task, and its "vmap == alone" comparison (rtol 1e-4) holds there over a chunk of 75
    # updates, while on point-goal's closed continuous loop the ulp-level differences between
    # a batched and an unbatched matmul grow to ~5e-4 by update 250 (one chunk of its 1 000)
    return (
        KnownAnswer(
            env_id="matrix-game-v0",
            preset="climbing",
            overrides={"payoff": [list(row) for row in COORDINATION_PAYOFF]},
            config=MATRIX_GAME_CONFIG,
            updates=300,
            threshold=9.99,
        ),
        KnownAnswer(
            env_id="point-goal-v0",
            preset="team",
            config=POINT_GOAL_CONFIG,
            updates=1_000,
            threshold=-3.45,
        ),
    )


register_algorithm(
    MADDPG,
    "MADDPG: deterministic actors, centralised critics over global state and joint action, "
    "Gumbel-softmax for discrete actions, soft targets",
    known_answers=_known_answers(),
)
register_algorithm(
    MATD3,
    "MATD3: MADDPG with twin critics (minimum target), delayed actor/target updates and "
    "clipped target-action noise",
    known_answers=_known_answers(),
)

"""DQN and independent Q-learning (IQL) for any environment with discrete actions.

Every agent learns its own Q-function from the team transitions in one replay buffer (or, with
``share_parameters``, all agents train one network that sees a one-hot agent id). Acting is
ε-greedy over the allowed actions only; the bootstrap target maximises over the next state's
allowed actions only (masked max), optionally with the Double-DQN decoupling. ``num_envs``
environments are stepped together inside ``lax.scan``.

Defaults follow seed 001's Table 3.1 (SPEC §6): replay 1e6, batch 512, ε 1.0 × 0.999 per update
to 0.15, γ 0.99, Adam lr 1e-3, hard target update every 10 updates, 2 × 256 ReLU. The seed's
interpretations are listed in ``docs/seed-fidelity.md``.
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
from spacemarl.algos.common.config import validate_config
from spacemarl.algos.common.distributions import (
    MaskedCategorical,
    forbidden_taken,
    masked_argmax,
    masked_max,
)
from spacemarl.algos.common.networks import MLP
from spacemarl.algos.common.replay import (
    ReplayBuffer,
    buffer_capacity,
    check_memory,
    memory_bytes,
    replay_add,
    replay_init,
    replay_sample,
)
from spacemarl.algos.common.targets import target_update
from spacemarl.algos.common.team import TeamNetwork, discrete_dims
from spacemarl.algos.common.vec_env import EpisodeTracker, reset_envs, step_envs
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param
from spacemarl.core.types import TimeStep

Array = jax.Array
INF = math.inf


@dataclass(frozen=True)
class DQNConfig:
    """Settings of DQN / IQL (defaults: seed 001, Table 3.1)."""

    num_envs: int = param(1, "environments stepped in parallel", low=1, high=1_000_000)
    steps_per_update: int = param(
        1, "vectorised environment steps per update (seed: one update per step)", low=1
    )
    total_updates: int = param(
        400_000,
        "planned updates; sizes the buffer to min(capacity, updates × steps × envs)",
        low=1,
    )
    buffer_capacity: int = param(1_000_000, "replay capacity in team transitions", low=1)
    batch_size: int = param(512, "transitions per gradient step", low=1, high=10_000_000)
    learning_starts: int = param(512, "transitions stored before the first gradient step", low=1)
    learning_rate: float = param(1e-3, "Adam learning rate", low=0.0, low_open=True)
    gamma: float = param(0.99, "discount factor", low=0.0, high=1.0)
    epsilon_start: float = param(1.0, "initial exploration rate", low=0.0, high=1.0)
    epsilon_end: float = param(0.15, "final (minimum) exploration rate", low=0.0, high=1.0)
    epsilon_schedule: str = param(
        "exponential",
        "ε decay per gradient step: exponential (ε·decay, the seed's) or linear",
        choices=("exponential", "linear"),
    )
    epsilon_decay: float = param(
        0.999,
        "exponential schedule: ε multiplier per gradient step",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    epsilon_decay_updates: int = param(
        10_000, "linear schedule: gradient steps from epsilon_start to epsilon_end", low=1
    )
    target_update: str = param(
        "hard", "target network update: hard copy or soft (Polyak)", choices=("hard", "soft")
    )
    target_update_period: int = param(10, "hard updates: gradient steps between copies", low=1)
    target_tau: float = param(
        0.005, "soft updates: Polyak rate per gradient step", low=0.0, high=1.0, low_open=True
    )
    double_dqn: bool = param(False, "Double DQN: online argmax, target value")
    loss: str = param("mse", "TD loss: mse or huber (δ = 1)", choices=("mse", "huber"))
    max_grad_norm: float = param(
        INF, "global gradient-norm clip (inf: none, the seed's)", low=0.0, low_open=True
    )
    hidden_sizes: tuple[int, ...] = param((256, 256), "Q-network hidden widths", low=1)
    activation: str = param("relu", "hidden activation", choices=("relu", "tanh", "sigmoid"))
    share_parameters: bool = param(
        False, "one Q-network for all agents (else one per agent: independent learners)"
    )
    agent_ids: bool = param(True, "append a one-hot agent id to observations when sharing")

    def __post_init__(self) -> None:
        validate_config(self)
        if self.epsilon_end > self.epsilon_start:
            raise ValueError(
                f"DQNConfig.epsilon_end = {self.epsilon_end} must not exceed "
                f"epsilon_start = {self.epsilon_start}"
            )


@struct.dataclass
class Transition:
    """One team transition as stored in the buffer.

    Attributes:
        obs: ``(num_agents, obs_dim) float32`` observations acted on.
        actions: ``(num_agents,) int32``.
        rewards: ``(num_agents,) float32``.
        next_obs: ``(num_agents, obs_dim)`` the reached observation (``final_obs``).
        next_mask: ``(num_agents, n_actions) bool`` the reached state's action mask
            (``final_action_mask``: the ending episode's, also after an auto-reset).
        terminated: ``() bool`` no bootstrap past this transition.
        alive: ``(num_agents,) bool`` agents that acted.
    """

    obs: Array
    actions: Array
    rewards: Array
    next_obs: Array
    next_mask: Array
    terminated: Array
    alive: Array


@struct.dataclass
class DQNState:
    """Training state of DQN (everything a resumed run needs).

    Attributes:
        params, target_params: online and target Q-network parameters.
        opt_state: Adam state.
        buffer: the replay buffer of :class:`Transition`.
        env_state: ``(num_envs, …)`` environment states.
        timestep: ``(num_envs, …)`` last time steps (obs and masks to act on).
        episodes: running episode statistics.
        key: PRNG key.
        updates: ``() int32`` updates run.
        gradient_steps: ``() int32`` gradient steps taken (drives ε and target copies).
        env_steps: ``() int32`` team transitions collected.
        env_params: the environment's parameters.
    """

    params: Any
    target_params: Any
    opt_state: Any
    buffer: ReplayBuffer
    env_state: Any
    timestep: TimeStep
    episodes: EpisodeTracker
    key: Array
    updates: Array
    gradient_steps: Array
    env_steps: Array
    env_params: Any


@struct.dataclass
class DQNMetrics:
    """DQN's own per-update diagnostics (``Metrics.learner``; stacked by ``run``).

    Attributes:
        loss: ``()`` TD loss of this update's gradient step (0 before learning starts).
        q_mean: ``()`` mean Q of the taken actions in the batch.
        epsilon: ``()`` exploration rate used while acting in this update.
        forbidden_actions: ``() int32`` masked actions taken while acting (always 0).
        buffer_size: ``() int32`` transitions stored.
        gradient_steps: ``() int32`` gradient steps taken so far.
        env_steps: ``() int32`` team transitions collected so far (all environments).
    """

    loss: Array
    q_mean: Array
    epsilon: Array
    forbidden_actions: Array
    buffer_size: Array
    gradient_steps: Array
    env_steps: Array


class DQN(Algorithm[DQNState]):
    """DQN / IQL under the learner protocol (:class:`~spacemarl.algos.api.Algorithm`).

    Args:
        env: any environment with a ``Discrete`` action spec and a flat ``Box`` observation.
        config: :class:`DQNConfig`.
    """

    name = "dqn"
    config_class = DQNConfig
    requires = Requirements(actions=("discrete",))
    config: DQNConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: DQNConfig | None = None) -> None:
        super().__init__(env, config)
        self.n_actions, self.obs_dim = discrete_dims(env, "DQN")
        cfg = self.config
        self.network = TeamNetwork(
            MLP(tuple(cfg.hidden_sizes), self.n_actions, cfg.activation),
            env.num_agents,
            self.obs_dim,
            cfg.share_parameters,
            cfg.agent_ids and cfg.share_parameters,
        )
        chain = [optax.clip_by_global_norm(cfg.max_grad_norm)] if cfg.max_grad_norm < INF else []
        self.optimizer = optax.chain(*chain, optax.adam(cfg.learning_rate))
        total = cfg.total_updates * cfg.steps_per_update * cfg.num_envs
        self.capacity = max(buffer_capacity(cfg.buffer_capacity, total), cfg.num_envs)

    # -- memory ------------------------------------------------------------------------------
    def _example_transition(self) -> Transition:
        n = self.env.num_agents
        return Transition(
            obs=jnp.zeros((n, self.obs_dim), jnp.float32),
            actions=jnp.zeros((n,), jnp.int32),
            rewards=jnp.zeros((n,), jnp.float32),
            next_obs=jnp.zeros((n, self.obs_dim), jnp.float32),
            next_mask=jnp.zeros((n, self.n_actions), bool),
            terminated=jnp.asarray(False),
            alive=jnp.zeros((n,), bool),
        )

    def memory_bytes(self, n_seeds: int = 1) -> int:
        """Bytes of the replay buffers of ``n_seeds`` runs (the dominant cost)."""
        return memory_bytes(self._example_transition(), self.capacity) * n_seeds

    def check_memory(self, n_seeds: int = 1, available: int | None = None) -> None:
        """Raise ``MemoryError`` with the estimate if ``n_seeds`` buffers would not fit."""
        check_memory(
            self.memory_bytes(n_seeds),
            f"DQN replay ({n_seeds} seed(s) × {self.capacity} transitions)",
            available,
        )

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> DQNState:
        """Fresh networks (target = online), an empty buffer and ``num_envs`` reset envs."""
        self.check_memory(1)
        cfg = self.config
        k_net, k_env, k_state = jax.random.split(key, 3)
        params = self.network.init(k_net)
        env_state, timestep = reset_envs(self.env, k_env, env_params, cfg.num_envs)
        return DQNState(
            params=params,
            target_params=params,
            opt_state=self.optimizer.init(params),
            buffer=replay_init(self._example_transition(), self.capacity),
            env_state=env_state,
            timestep=timestep,
            episodes=EpisodeTracker.create(timestep),
            key=k_state,
            updates=jnp.int32(0),
            gradient_steps=jnp.int32(0),
            env_steps=jnp.int32(0),
            env_params=env_params,
        )

    def policy_params(self, state: DQNState) -> Any:
        """The online Q-network parameters."""
        return state.params

    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        """Greedy masked policy (``deterministic``) or ε-greedy at ``epsilon_end`` over the
        allowed actions (the exploration training ends with)."""
        epsilon = jnp.float32(self.config.epsilon_end)

        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            if deterministic:
                return masked_argmax(self.network.apply(policy_params, obs), mask), carry
            return self.act(policy_params, obs, mask, key, epsilon), carry

        return act

    # -- pieces ------------------------------------------------------------------------------
    def epsilon(self, gradient_steps: Array) -> Array:
        """``()`` exploration rate after ``gradient_steps`` gradient steps."""
        cfg = self.config
        steps = gradient_steps.astype(jnp.float32)
        if cfg.epsilon_schedule == "exponential":
            eps = cfg.epsilon_start * jnp.power(cfg.epsilon_decay, steps)
        else:
            frac = jnp.minimum(steps / cfg.epsilon_decay_updates, 1.0)
            eps = cfg.epsilon_start + frac * (cfg.epsilon_end - cfg.epsilon_start)
        return jnp.maximum(eps, cfg.epsilon_end)

    def act(self, params: Any, obs: Array, mask: Array, key: Array, epsilon: Array) -> Array:
        """ε-greedy over allowed actions: ``obs (…, N, D)``, ``mask (…, N, A)`` → ``(…, N)``."""
        q = self.network.apply(params, obs)
        greedy = masked_argmax(q, mask)
        k_random, k_explore = jax.random.split(key)
        random = MaskedCategorical.create(jnp.zeros_like(q), mask).sample(k_random)
        explore = jax.random.uniform(k_explore, greedy.shape) < epsilon
        return jnp.where(explore, random, greedy)

    def td_loss(self, params: Any, target_params: Any, batch: Transition) -> tuple[Array, Array]:
        """Mean TD loss over alive agents of ``batch`` (leaves ``(B, …)``) and the mean Q."""
        cfg = self.config
        q = self.network.apply(params, batch.obs)  # (B, N, A)
        q_taken = jnp.take_along_axis(q, batch.actions[..., None], -1)[..., 0]
        q_next = self.network.apply(target_params, batch.next_obs)
        if cfg.double_dqn:
            best = masked_argmax(self.network.apply(params, batch.next_obs), batch.next_mask)
            next_value = jnp.take_along_axis(q_next, best[..., None], -1)[..., 0]
        else:
            next_value = masked_max(q_next, batch.next_mask)
        not_term = 1.0 - batch.terminated.astype(jnp.float32)[:, None]
        target = jax.lax.stop_gradient(batch.rewards + cfg.gamma * not_term * next_value)
        td = q_taken - target
        per = td**2 if cfg.loss == "mse" else optax.huber_loss(td, delta=1.0)
        weight = batch.alive.astype(jnp.float32)
        loss = jnp.sum(per * weight) / jnp.maximum(jnp.sum(weight), 1.0)
        return loss, jnp.sum(q_taken * weight) / jnp.maximum(jnp.sum(weight), 1.0)

    def collect(self, state: DQNState, epsilon: Array) -> tuple[DQNState, Array]:
        """Step every environment ``steps_per_update`` times, storing the transitions."""

        def body(carry: DQNState, _: None) -> tuple[DQNState, Array]:
            s = carry
            key, k_act, k_env = jax.random.split(s.key, 3)
            ts = s.timestep
            actions = self.act(s.params, ts.obs, ts.action_mask, k_act, epsilon)
            env_state, nxt = step_envs(self.env, k_env, s.env_state, actions, s.env_params)
            items = Transition(
                obs=ts.obs,
                actions=actions,
                rewards=nxt.reward,
                next_obs=nxt.final_obs,
                next_mask=nxt.final_action_mask,
                terminated=nxt.terminated,
                alive=ts.alive,
            )
            bad = forbidden_taken(actions, ts.action_mask, ts.alive)
            s = dataclasses.replace(
                s,
                buffer=replay_add(s.buffer, items),
                env_state=env_state,
                timestep=nxt,
                episodes=s.episodes.update(nxt),
                key=key,
                env_steps=s.env_steps + actions.shape[0],
            )
            return s, bad

        state, bad = jax.lax.scan(body, state, None, length=self.config.steps_per_update)
        return state, jnp.sum(bad)

    def learn(self, state: DQNState) -> tuple[DQNState, Array, Array]:
        """One gradient step and target update if the buffer holds ``learning_starts`` items."""
        cfg = self.config
        key, k_sample = jax.random.split(state.key)

        def step(s: DQNState) -> tuple[Any, Any, Any, Array, Array, Array]:
            batch = replay_sample(s.buffer, k_sample, cfg.batch_size)
            (loss, q_mean), grads = jax.value_and_grad(self.td_loss, has_aux=True)(
                s.params, s.target_params, batch
            )
            updates, opt_state = self.optimizer.update(grads, s.opt_state, s.params)
            params = optax.apply_updates(s.params, updates)
            g = s.gradient_steps + 1
            target = target_update(
                params,
                s.target_params,
                g,
                mode=cfg.target_update,
                period=cfg.target_update_period,
                tau=cfg.target_tau,
            )
            return params, target, opt_state, g, loss, q_mean

        def skip(s: DQNState) -> tuple[Any, Any, Any, Array, Array, Array]:
            zero = jnp.float32(0.0)
            return s.params, s.target_params, s.opt_state, s.gradient_steps, zero, zero

        params, target, opt_state, g, loss, q_mean = jax.lax.cond(
            state.buffer.size >= cfg.learning_starts, step, skip, state
        )
        state = dataclasses.replace(
            state,
            params=params,
            target_params=target,
            opt_state=opt_state,
            gradient_steps=g,
            key=key,
        )
        return state, loss, q_mean

    def update(self, state: DQNState) -> tuple[DQNState, Metrics]:
        """One update: collect ``steps_per_update`` vectorised steps, then one gradient step."""
        epsilon = self.epsilon(state.gradient_steps)
        state, bad = self.collect(state, epsilon)
        state, loss, q_mean = self.learn(state)
        episodes, episode_metrics = state.episodes.metrics()
        state = dataclasses.replace(state, episodes=episodes, updates=state.updates + 1)
        learner = DQNMetrics(
            loss=loss,
            q_mean=q_mean,
            epsilon=epsilon,
            forbidden_actions=bad,
            buffer_size=state.buffer.size,
            gradient_steps=state.gradient_steps,
            env_steps=state.env_steps,
        )
        return state, Metrics(episode_metrics, learner)


register_algorithm(
    DQN,
    "DQN / independent Q-learning (discrete, masked ε-greedy and masked max), replay + target",
    known_answers=(
        # tests/algos/test_dqn.py: greedy return exactly the optimum 0.7 per agent on the team
        # corridor (docs: envs/toy/corridor.py)
        KnownAnswer(
            env_id="corridor-v0",
            preset="team",
            config={
                "num_envs": 8,
                "total_updates": 600,
                "buffer_capacity": 5_000,
                "batch_size": 64,
                "learning_starts": 64,
                "epsilon_schedule": "linear",
                "epsilon_decay_updates": 300,
                "epsilon_end": 0.05,
                "target_update_period": 50,
                "double_dqn": True,
                "hidden_sizes": (32,),
            },
            updates=600,
            threshold=0.69,
        ),
    ),
)

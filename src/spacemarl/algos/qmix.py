"""VDN and QMIX: per-agent Q-networks mixed into one team value, trained on replayed sequences.

One learner with the mixer as an option (SPEC §6, ALGORITHM DETAILS; Rashid et al. 2018,
Sunehag et al. 2018), registered twice: ``"qmix"`` (the monotonic hyper-network mixer of
:class:`~spacemarl.algos.common.mixers.QMixer` on the environment's ``team_state``) and
``"vdn"`` (the sum, :func:`~spacemarl.algos.common.mixers.vdn_mix`).

- **Agents**: one Q-network per agent or one shared (``share_parameters``, with a one-hot
  agent id), a GRU (:class:`~spacemarl.algos.common.recurrent.RecurrentNetwork`: dense →
  GRU → linear, the reference's ``RNNAgent``) or an MLP; the input is the observation and, with
  ``last_action``, the one-hot of the agent's previous action (zeros at an episode's start).
  Acting is ε-greedy over the allowed actions; ε falls linearly over team transitions.
- **Target**: ``y = r + γ (1 − terminated) Q_tot⁻(s', argmax_a' Q_a(o'_a, a'))`` — the argmax
  of the online agents over the reached state's allowed actions (``final_action_mask``; double
  Q) valued by the target agents and mixer at the reached team state (``final_team_state``).
  A time-out bootstraps from that reached state; only a termination cuts the bootstrap.
  ``r`` is the team reward: the mean (or sum) of the agents' rewards. Dead agents' utilities
  are 0 in the mixer.
- **Sequence replay**: EOS episodes run 8,000–24,000 steps, so whole-episode replay (the
  reference's) is out. The buffer keeps the last ``buffer_capacity / num_envs`` steps of every
  environment in time order (:func:`~spacemarl.algos.common.replay.sequence_sample`), and a
  gradient step replays ``batch_size`` windows of ``sequence_length`` consecutive steps. A
  window starts from the hidden state the actor had at its first step (stored beside the step,
  R2D2's "stored state"); its first ``burn_in`` steps only rebuild the hidden state under the
  current weights and carry no loss; episode ends inside a window reset it. The reached state's
  value of step ``t`` is one more GRU step from the hidden state after ``t`` on
  ``(final_obs_t, a_t)``, so a window's last step and steps that end an episode bootstrap
  exactly like the others.
- hard target updates every ``target_update_period`` gradient steps; gradient-norm clip;
  Adam or RMSprop.

Defaults follow the reference implementation (pymarl): GRU 64, lr 5e-4, clip 10, γ 0.99,
ε 1 → 0.05 over 50k steps, 32 sequences per batch, mixer embedding 32, hyper-networks 64.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, cast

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
from spacemarl.algos.common.collector import Collector, EnvLoop, Transition
from spacemarl.algos.common.config import validate_config
from spacemarl.algos.common.distributions import (
    MaskedCategorical,
    forbidden_taken,
    masked_argmax,
    masked_max,
)
from spacemarl.algos.common.mixers import QMixer, vdn_mix
from spacemarl.algos.common.networks import MLP
from spacemarl.algos.common.optim import global_norm, make_optimizer
from spacemarl.algos.common.recurrent import (
    RecurrentNetwork,
    RecurrentTeamNetwork,
    episode_starts,
    unroll,
)
from spacemarl.algos.common.replay import (
    ReplayBuffer,
    buffer_capacity,
    check_memory,
    memory_bytes,
    replay_add,
    replay_init,
    sequence_sample,
)
from spacemarl.algos.common.targets import hard_update
from spacemarl.algos.common.team import TeamNetwork, discrete_dims
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param
from spacemarl.core.types import TimeStep

Array = jax.Array
INF = math.inf


@dataclass(frozen=True)
class QMIXConfig:
    """Settings of QMIX / VDN (defaults: the reference implementation, pymarl)."""

    mixer: str = param(
        "qmix", "team value: qmix (monotonic hyper-network) or vdn (sum)", choices=("qmix", "vdn")
    )
    num_envs: int = param(8, "environments stepped in parallel", low=1, high=1_000_000)
    steps_per_update: int = param(
        8, "vectorised environment steps collected per update (one gradient step each)", low=1
    )
    total_updates: int = param(
        100_000,
        "planned updates; sizes the buffer to min(capacity, updates × steps × envs)",
        low=1,
    )
    buffer_capacity: int = param(
        100_000,
        "replay capacity in team transitions (kept per environment, in time order)",
        low=1,
    )
    batch_size: int = param(32, "replayed windows per gradient step", low=1, high=1_000_000)
    sequence_length: int = param(
        32, "steps per replayed window (the loss covers the steps after the burn-in)", low=1
    )
    burn_in: int = param(
        8, "first steps of a window that only rebuild the GRU state (no loss)", low=0
    )
    learning_starts: int = param(
        1_000, "team transitions stored before the first gradient step", low=1
    )
    optimizer: str = param("adam", "optimiser", choices=("adam", "rmsprop"))
    learning_rate: float = param(5e-4, "learning rate", low=0.0, low_open=True)
    max_grad_norm: float = param(
        10.0, "global gradient-norm clip (inf: none)", low=0.0, low_open=True, high=INF
    )
    gamma: float = param(0.99, "discount factor", low=0.0, high=1.0)
    epsilon_start: float = param(1.0, "initial exploration rate", low=0.0, high=1.0)
    epsilon_end: float = param(0.05, "final exploration rate", low=0.0, high=1.0)
    epsilon_anneal_steps: int = param(
        50_000, "team transitions over which ε falls linearly to epsilon_end", low=1
    )
    target_update_period: int = param(
        200, "gradient steps between hard copies into the target networks", low=1
    )
    double_q: bool = param(True, "double Q: online argmax, target value")
    loss: str = param("mse", "TD loss on Q_tot: mse or huber (δ = 1)", choices=("mse", "huber"))
    agent_network: str = param("gru", "agent Q-network: gru or mlp", choices=("gru", "mlp"))
    hidden_sizes: tuple[int, ...] = param(
        (64,), "dense widths (before the GRU, or the MLP's hidden layers)", low=1
    )
    gru_size: int = param(64, "GRU width", low=1, high=100_000)
    activation: str = param("relu", "dense activation", choices=("relu", "tanh"))
    share_parameters: bool = param(True, "one agent network for all agents (else one each)")
    agent_ids: bool = param(True, "append a one-hot agent id when sharing parameters")
    last_action: bool = param(True, "append the one-hot of the agent's previous action")
    team_reward: str = param(
        "mean", "team reward from the agents' rewards: mean or sum", choices=("mean", "sum")
    )
    mixing_embed_dim: int = param(32, "QMIX mixing-layer width", low=1, high=100_000)
    hypernet_hidden: int = param(64, "QMIX hyper-network hidden width", low=1, high=100_000)

    def __post_init__(self) -> None:
        validate_config(self)
        name = type(self).__name__
        if self.epsilon_end > self.epsilon_start:
            raise ValueError(
                f"{name}.epsilon_end = {self.epsilon_end} must not exceed "
                f"epsilon_start = {self.epsilon_start}"
            )
        if self.burn_in >= self.sequence_length:
            raise ValueError(
                f"{name}.burn_in = {self.burn_in} must be below sequence_length = "
                f"{self.sequence_length} (a window needs at least one step with a loss)"
            )


@dataclass(frozen=True)
class VDNConfig(QMIXConfig):
    """Settings of VDN: :class:`QMIXConfig` with the sum as the mixer."""

    mixer: str = param(
        "vdn", "team value: vdn (sum) or qmix (monotonic hyper-network)", choices=("vdn", "qmix")
    )


@struct.dataclass
class QCarry:
    """An agent team's recurrent carry while acting.

    Attributes:
        hidden: ``(…, N, gru_size) float32`` GRU state (``()`` for the MLP).
        last_action: ``(…, N) int32`` each agent's previous action, −1 at an episode's start
            (its one-hot is zeros).
    """

    hidden: Any
    last_action: Array


@struct.dataclass
class SequenceStep:
    """One stored row of the sequence buffer: a step of every environment (leaves ``(E, …)``).

    Attributes:
        obs: ``(E, N, obs_dim)`` observations acted on; ``carry``: the actor's carry before the
            step (the hidden state a replayed window starts from; the last action input).
        actions: ``(E, N) int32``; ``reward``: ``(E,)`` team reward.
        terminated, done: ``(E,) bool`` no bootstrap; the episode ended (a reset follows).
        alive, final_alive: ``(E, N) bool`` agents that acted; agents alive in the reached state.
        final_obs, final_action_mask: the reached state's observations and masks (before any
            auto-reset).
        team_state, final_team_state: ``(E, team_dim)`` the mixer's state inputs.
    """

    obs: Array
    carry: QCarry
    actions: Array
    reward: Array
    terminated: Array
    done: Array
    alive: Array
    final_alive: Array
    final_obs: Array
    final_action_mask: Array
    team_state: Array
    final_team_state: Array


@struct.dataclass
class QMIXState:
    """Training state of QMIX / VDN.

    Attributes:
        params, target_params: ``{"agent": …, "mixer": …}`` online and target networks.
        opt_state: the optimiser's state.
        buffer: the sequence buffer of :class:`SequenceStep` rows.
        loop: the collector's environments, carries and key.
        key: the learner's key (window sampling).
        updates, gradient_steps: ``() int32`` counters (target copies follow gradient steps).
        env_params: the environment's parameters.
    """

    params: Any
    target_params: Any
    opt_state: Any
    buffer: ReplayBuffer
    loop: EnvLoop
    key: Array
    updates: Array
    gradient_steps: Array
    env_params: Any


@struct.dataclass
class QMIXMetrics:
    """QMIX / VDN diagnostics per update (``Metrics.learner``).

    Attributes:
        loss: ``()`` TD loss of the gradient step (0 before learning starts).
        q_tot: ``()`` mean ``Q_tot`` of the replayed steps with a loss.
        target: ``()`` mean TD target of those steps.
        grad_norm: ``()`` gradient norm before clipping.
        epsilon: ``()`` exploration rate used while acting.
        forbidden_actions: ``() int32`` masked actions taken while acting (always 0).
        buffer_size: ``() int32`` team transitions stored.
        gradient_steps, env_steps: ``() int32`` totals so far.
    """

    loss: Array
    q_tot: Array
    target: Array
    grad_norm: Array
    epsilon: Array
    forbidden_actions: Array
    buffer_size: Array
    gradient_steps: Array
    env_steps: Array


class QMIX(Algorithm[QMIXState]):
    """QMIX / VDN under the learner protocol (see the module docstring).

    Args:
        env: a discrete-action environment with flat observations and a ``team_state``.
        config: :class:`QMIXConfig` (``mixer`` picks QMIX or VDN).
    """

    name = "qmix"
    config_class = QMIXConfig
    requires = Requirements(actions=("discrete",), team_state=True)
    config: QMIXConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: QMIXConfig | None = None) -> None:
        super().__init__(env, config)
        cfg = self.config
        self.n_actions, self.obs_dim = discrete_dims(env, self.name)
        n = env.num_agents
        self.input_dim = self.obs_dim + (self.n_actions if cfg.last_action else 0)
        ids = cfg.agent_ids and cfg.share_parameters
        self.recurrent = cfg.agent_network == "gru"
        self.agents: TeamNetwork | RecurrentTeamNetwork
        if self.recurrent:
            module = RecurrentNetwork(
                tuple(cfg.hidden_sizes), cfg.gru_size, nn.Dense(self.n_actions), cfg.activation
            )
            self.agents = RecurrentTeamNetwork(
                module, n, self.input_dim, cfg.gru_size, cfg.share_parameters, ids
            )
        else:
            mlp = MLP(tuple(cfg.hidden_sizes), self.n_actions, cfg.activation)
            self.agents = TeamNetwork(mlp, n, self.input_dim, cfg.share_parameters, ids)
        self.mixer = QMixer(n, cfg.mixing_embed_dim, cfg.hypernet_hidden)
        params = env.default_params()
        self.team_dim = int(
            jax.eval_shape(
                lambda k: env.team_state(env.reset(k, params)[1].global_state, params),
                jax.random.PRNGKey(0),
            ).shape[0]
        )
        self.optimizer = make_optimizer(cfg.optimizer, cfg.learning_rate, cfg.max_grad_norm)
        self.collector = Collector(
            env, cfg.num_envs, record_global_state=False, record_team_state=True
        )
        total = cfg.total_updates * cfg.steps_per_update * cfg.num_envs
        transitions = buffer_capacity(cfg.buffer_capacity, total)
        # rows are steps of all environments; a window must fit
        self.rows = max(-(-transitions // cfg.num_envs), cfg.sequence_length)

    # -- networks ----------------------------------------------------------------------------
    def init_carry(self) -> QCarry:
        """One team's carry at an episode's start: zero GRU state, no previous action."""
        n = self.env.num_agents
        hidden: Any = jnp.zeros((n, self.config.gru_size), jnp.float32) if self.recurrent else ()
        return QCarry(hidden=hidden, last_action=jnp.full((n,), -1, jnp.int32))

    def _inputs(self, obs: Array, last_action: Array) -> Array:
        if not self.config.last_action:
            return obs
        return jnp.concatenate([obs, jax.nn.one_hot(last_action, self.n_actions)], axis=-1)

    def agent_q(
        self, agent_params: Any, hidden: Any, obs: Array, last_action: Array
    ) -> tuple[Array, Any]:
        """Utilities ``(…, N, n_actions)`` of ``obs (…, N, obs_dim)`` after ``last_action
        (…, N)``, and the new hidden state (``()`` for the MLP); no reset inside."""
        x = self._inputs(obs, last_action)
        if isinstance(self.agents, RecurrentTeamNetwork):
            hidden, q = self.agents.apply(agent_params, hidden, x)
            return q, hidden
        return self.agents.apply(agent_params, x), ()

    def mix(self, mixer_params: Any, q: Array, team_state: Array) -> Array:
        """``Q_tot (…)`` of agent utilities ``q (…, N)`` at ``team_state (…, team_dim)``."""
        if self.config.mixer == "vdn":
            return vdn_mix(q, team_state)
        return cast(Array, self.mixer.apply(mixer_params, q, team_state))

    def init_params(self, key: Array) -> dict[str, Any]:
        """Fresh ``{"agent": …, "mixer": …}`` (VDN's mixer has no parameters: ``{}``)."""
        k_agent, k_mixer = jax.random.split(key)
        mixer: Any = {}
        if self.config.mixer == "qmix":
            n = self.env.num_agents
            mixer = self.mixer.init(
                k_mixer, jnp.zeros((n,), jnp.float32), jnp.zeros((self.team_dim,), jnp.float32)
            )
        return {"agent": self.agents.init(k_agent), "mixer": mixer}

    # -- memory ------------------------------------------------------------------------------
    def _example_row(self) -> SequenceStep:
        e, n, a = self.config.num_envs, self.env.num_agents, self.n_actions
        carry = jax.tree_util.tree_map(
            lambda x: jnp.zeros((e, *x.shape), x.dtype), self.init_carry()
        )
        obs = jnp.zeros((e, n, self.obs_dim), jnp.float32)
        state = jnp.zeros((e, self.team_dim), jnp.float32)
        return SequenceStep(
            obs=obs,
            carry=carry,
            actions=jnp.zeros((e, n), jnp.int32),
            reward=jnp.zeros((e,), jnp.float32),
            terminated=jnp.zeros((e,), bool),
            done=jnp.zeros((e,), bool),
            alive=jnp.zeros((e, n), bool),
            final_alive=jnp.zeros((e, n), bool),
            final_obs=obs,
            final_action_mask=jnp.zeros((e, n, a), bool),
            team_state=state,
            final_team_state=state,
        )

    def memory_bytes(self, n_seeds: int = 1) -> int:
        """Bytes of the sequence buffers of ``n_seeds`` runs (the dominant cost)."""
        return memory_bytes(self._example_row(), self.rows) * n_seeds

    def check_memory(self, n_seeds: int = 1, available: int | None = None) -> None:
        """Raise ``MemoryError`` with the estimate if ``n_seeds`` buffers would not fit."""
        check_memory(
            self.memory_bytes(n_seeds),
            f"{self.name} replay ({n_seeds} seed(s) × {self.rows} steps × "
            f"{self.config.num_envs} environments)",
            available,
        )

    # -- contract ----------------------------------------------------------------------------
    def init(self, key: Array, env_params: Any) -> QMIXState:
        """Fresh networks (targets = online), an empty buffer and ``num_envs`` reset envs."""
        self.check_memory(1)
        k_net, k_reset, k_loop, k_state = jax.random.split(key, 4)
        params = self.init_params(k_net)
        return QMIXState(
            params=params,
            target_params=params,
            opt_state=self.optimizer.init(params),
            buffer=replay_init(self._example_row(), self.rows),
            loop=self.collector.start(k_reset, k_loop, env_params, self.init_carry()),
            key=k_state,
            updates=jnp.int32(0),
            gradient_steps=jnp.int32(0),
            env_params=env_params,
        )

    def policy_params(self, state: QMIXState) -> Any:
        """The online agent networks (the mixer is needed only for training)."""
        return state.params["agent"]

    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        """Greedy over the allowed actions (``deterministic``) or ε-greedy at
        ``epsilon_end``; the carry is a :class:`QCarry` (start from :meth:`init_carry`)."""
        epsilon = jnp.float32(self.config.epsilon_end)

        def act(obs: Array, key: Array, mask: Array, carry: QCarry) -> tuple[Array, QCarry]:
            q, hidden = self.agent_q(policy_params, carry.hidden, obs, carry.last_action)
            if deterministic:
                actions = masked_argmax(q, mask).astype(jnp.int32)
            else:
                actions = self.explore(q, mask, key, epsilon)
            return actions, QCarry(hidden=hidden, last_action=actions)

        return act

    # -- pieces ------------------------------------------------------------------------------
    def epsilon(self, env_steps: Array) -> Array:
        """``()`` exploration rate after ``env_steps`` team transitions (linear, then flat)."""
        cfg = self.config
        frac = jnp.minimum(env_steps.astype(jnp.float32) / cfg.epsilon_anneal_steps, 1.0)
        return jnp.float32(cfg.epsilon_start) + frac * (cfg.epsilon_end - cfg.epsilon_start)

    @staticmethod
    def explore(q: Array, mask: Array, key: Array, epsilon: Array) -> Array:
        """ε-greedy over the allowed actions: ``q (…, N, A)``, ``mask`` → ``(…, N) int32``."""
        greedy = masked_argmax(q, mask)
        k_random, k_explore = jax.random.split(key)
        random = MaskedCategorical.create(jnp.zeros_like(q), mask).sample(k_random)
        explore = jax.random.uniform(k_explore, greedy.shape) < epsilon
        return jnp.where(explore, random, greedy).astype(jnp.int32)

    def _sampler(self, agent_params: Any, epsilon: Array) -> Any:
        def sample(ts: TimeStep, key: Array, carry: QCarry) -> tuple[Array, QCarry, QCarry]:
            q, hidden = self.agent_q(agent_params, carry.hidden, ts.obs, carry.last_action)
            actions = self.explore(q, ts.action_mask, key, epsilon)
            # extras: the carry acted from, stored so a replayed window starts where the actor was
            return actions, carry, QCarry(hidden=hidden, last_action=actions)

        return sample

    def _rows(self, tr: Transition) -> SequenceStep:
        rewards = tr.rewards
        reward = jnp.mean(rewards, -1) if self.config.team_reward == "mean" else rewards.sum(-1)
        return SequenceStep(
            obs=tr.obs,
            carry=tr.extras,
            actions=tr.actions.astype(jnp.int32),
            reward=reward.astype(jnp.float32),
            terminated=tr.terminated,
            done=tr.done,
            alive=tr.alive,
            final_alive=tr.final_alive,
            final_obs=tr.final_obs,
            final_action_mask=tr.final_action_mask,
            team_state=tr.team_state,
            final_team_state=tr.final_team_state,
        )

    def _utilities(self, agent_params: Any, w: SequenceStep) -> tuple[Array, Array]:
        """Utilities of the acted-on and the reached states of time-major windows ``w``
        (leaves ``(L, B, …)``): ``(L, B, N, A)`` each."""
        if not self.recurrent:
            q, _ = self.agent_q(agent_params, (), w.obs, w.carry.last_action)
            q_next, _ = self.agent_q(agent_params, (), w.final_obs, w.actions)
            return q, q_next
        agents = self.agents
        assert isinstance(agents, RecurrentTeamNetwork)
        x = self._inputs(w.obs, w.carry.last_action)

        def step(h: Array, xt: Array, reset: Array) -> tuple[Array, tuple[Array, Array]]:
            h, q = agents.apply(agent_params, h, xt, reset)
            return h, (h, q)

        resets = episode_starts(w.done)  # (L, B): the actor's carry was reset there too
        _, (after, q) = unroll(step, w.carry.hidden[0], x, resets)
        # the reached state: one more step from the hidden state after step t, on (o'_t, a_t)
        _, q_next = agents.apply(agent_params, after, self._inputs(w.final_obs, w.actions))
        return q, q_next

    def td_loss(
        self, params: Any, target_params: Any, windows: SequenceStep
    ) -> tuple[Array, tuple[Array, Array]]:
        """TD loss of ``Q_tot`` over the windows' steps after the burn-in, and the mean
        ``Q_tot`` and target. ``windows`` leaves are ``(B, L, …)``."""
        cfg = self.config
        w = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), windows)  # (L, B, …)
        q, q_next_online = self._utilities(params["agent"], w)
        _, q_next_target = self._utilities(target_params["agent"], w)
        taken = jnp.take_along_axis(q, w.actions[..., None], -1)[..., 0]
        taken = taken * w.alive.astype(jnp.float32)
        if cfg.double_q:
            best = masked_argmax(q_next_online, w.final_action_mask)
            next_q = jnp.take_along_axis(q_next_target, best[..., None], -1)[..., 0]
        else:
            next_q = masked_max(q_next_target, w.final_action_mask)
        next_q = next_q * w.final_alive.astype(jnp.float32)
        q_tot = self.mix(params["mixer"], taken, w.team_state)
        next_tot = self.mix(target_params["mixer"], next_q, w.final_team_state)
        not_term = 1.0 - w.terminated.astype(jnp.float32)
        target = jax.lax.stop_gradient(w.reward + cfg.gamma * not_term * next_tot)
        td = q_tot - target
        per = td**2 if cfg.loss == "mse" else optax.huber_loss(td, delta=1.0)
        scored = per[cfg.burn_in :]
        loss = jnp.mean(scored)
        return loss, (jnp.mean(q_tot[cfg.burn_in :]), jnp.mean(target[cfg.burn_in :]))

    def learn(self, state: QMIXState) -> tuple[QMIXState, QMIXMetrics]:
        """One gradient step on replayed windows once ``learning_starts`` transitions (and one
        window) are stored; a hard target copy every ``target_update_period`` steps."""
        cfg = self.config
        key, k_sample = jax.random.split(state.key)
        stored = state.buffer.size * cfg.num_envs
        ready = (stored >= cfg.learning_starts) & (state.buffer.size >= cfg.sequence_length)

        def step(s: QMIXState) -> tuple[Any, Any, Any, Array, Array, Array, Array, Array]:
            windows, _ = sequence_sample(s.buffer, k_sample, cfg.batch_size, cfg.sequence_length)
            (loss, (q_tot, target)), grads = jax.value_and_grad(self.td_loss, has_aux=True)(
                s.params, s.target_params, windows
            )
            updates, opt_state = self.optimizer.update(grads, s.opt_state, s.params)
            params = optax.apply_updates(s.params, updates)
            g = s.gradient_steps + 1
            target_params = hard_update(params, s.target_params, g, cfg.target_update_period)
            return params, target_params, opt_state, g, loss, q_tot, target, global_norm(grads)

        def skip(s: QMIXState) -> tuple[Any, Any, Any, Array, Array, Array, Array, Array]:
            zero = jnp.float32(0.0)
            return (
                s.params,
                s.target_params,
                s.opt_state,
                s.gradient_steps,
                zero,
                zero,
                zero,
                zero,
            )

        params, target_params, opt_state, g, loss, q_tot, target, norm = jax.lax.cond(
            ready, step, skip, state
        )
        state = dataclasses.replace(
            state,
            params=params,
            target_params=target_params,
            opt_state=opt_state,
            gradient_steps=g,
            key=key,
        )
        zero_i = jnp.int32(0)  # acting figures: filled in by ``update``
        metrics = QMIXMetrics(
            loss=loss,
            q_tot=q_tot,
            target=target,
            grad_norm=norm,
            epsilon=jnp.float32(0.0),
            forbidden_actions=zero_i,
            buffer_size=stored,
            gradient_steps=g,
            env_steps=zero_i,
        )
        return state, metrics

    def update(self, state: QMIXState) -> tuple[QMIXState, Metrics]:
        """One update: ``steps_per_update`` ε-greedy steps of every environment into the
        buffer, then one gradient step."""
        cfg = self.config
        epsilon = self.epsilon(state.loop.env_steps)
        sample = self._sampler(state.params["agent"], epsilon)
        loop, tr = self.collector.collect(
            state.loop, sample, state.env_params, cfg.steps_per_update
        )
        bad = forbidden_taken(tr.actions, tr.action_mask, tr.alive)
        loop, episode_metrics = loop.take_metrics()
        buffer = replay_add(state.buffer, self._rows(tr))
        state = dataclasses.replace(state, loop=loop, buffer=buffer)
        state, learner = self.learn(state)
        state = dataclasses.replace(state, updates=state.updates + 1)
        learner = dataclasses.replace(
            learner,
            epsilon=epsilon,
            forbidden_actions=bad,
            env_steps=loop.env_steps,
        )
        return state, Metrics(episode_metrics, learner)


class VDN(QMIX):
    """VDN: :class:`QMIX` with the sum as the mixer (:class:`VDNConfig`)."""

    name = "vdn"
    config_class = VDNConfig


# -- known answers ---------------------------------------------------------------------------
# The two-step game (QMIX paper, Table 2): uniform exploration throughout (ε = 1, the data of
# the paper's comparison), MLP agents, one window step. QMIX's greedy policy scores the
# optimum 8; any other deterministic policy scores at most 7 (state 2A), so 7.5 separates them.
# VDN's additive fit of state 2B peaks at 6.5 < 7 and it scores 7: tests/algos/test_qmix.py.
TWO_STEP_CONFIG: dict[str, Any] = {
    "agent_network": "mlp",
    "hidden_sizes": (32,),
    "num_envs": 8,
    "steps_per_update": 2,
    "total_updates": 400,
    "buffer_capacity": 2_000,
    "batch_size": 64,
    "sequence_length": 1,
    "burn_in": 0,
    "learning_starts": 64,
    "learning_rate": 5e-3,
    "epsilon_start": 1.0,
    "epsilon_end": 1.0,
    "target_update_period": 25,
}
# The team corridor (two agents, own lanes, team reward the mean): optimum 0.7 per agent, the
# threshold of DQN's and A2C's known answers. A mixer sized for the 4-number team state
# (embedding 8, hyper-networks 16): with the reference's 32/64 QMIX reached 0.7 on 2 of 3
# seeds in 1,500 updates and on none in 600 (docs/algos/qmix.md); VDN ignores both fields.
CORRIDOR_CONFIG: dict[str, Any] = {
    "agent_network": "mlp",
    "hidden_sizes": (32,),
    "num_envs": 8,
    "steps_per_update": 1,
    "total_updates": 600,
    "buffer_capacity": 5_000,
    "batch_size": 64,
    "sequence_length": 1,
    "burn_in": 0,
    "learning_starts": 64,
    "learning_rate": 5e-3,
    "epsilon_anneal_steps": 2_400,
    "target_update_period": 50,
    "mixing_embed_dim": 8,
    "hypernet_hidden": 16,
}

register_algorithm(
    QMIX,
    "QMIX: per-agent Q (GRU/MLP) mixed monotonically by hyper-networks of the team state; "
    "double Q, masked targets, chunked sequence replay",
    known_answers=(
        KnownAnswer(env_id="two-step-v0", updates=400, threshold=7.5, config=TWO_STEP_CONFIG),
        KnownAnswer(
            env_id="corridor-v0",
            preset="team",
            updates=600,
            threshold=0.69,
            config=CORRIDOR_CONFIG,
        ),
    ),
)
register_algorithm(
    VDN,
    "VDN: per-agent Q (GRU/MLP) summed into the team value; double Q, masked targets, "
    "chunked sequence replay",
    known_answers=(
        KnownAnswer(
            env_id="corridor-v0",
            preset="team",
            updates=600,
            threshold=0.69,
            config=CORRIDOR_CONFIG,
        ),
    ),
)

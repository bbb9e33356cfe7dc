"""PPO for teams: one implementation, registered as ``ippo`` and ``mappo``.

The two names differ only in the critic (Yu et al. 2022, "The Surprising Effectiveness of PPO in
Cooperative Multi-Agent Games"):

- ``ippo``: a critic on each agent's own observation (independent PPO);
- ``mappo``: a centralised critic on each agent's row of ``TimeStep.global_state`` (the
  agent-specific global state), used only in training — the actors act on observations alone.

Both share :class:`PPOConfig` and everything else: ``num_envs`` environments stepped for
``rollout_length`` steps by the collector; GAE (λ) whose time-outs bootstrap from
``final_obs`` / ``final_global_state``; an agent that dies on a step is terminated there (its
bootstrap is zeroed, as in MAPPO's runner); advantages standardised over alive agent-steps;
``num_epochs`` passes in ``num_minibatches`` shuffled minibatches; the clipped surrogate, the
clipped Huber value loss ``max(huber(R − V), huber(R − V_clip))`` and an entropy bonus, each
averaged over alive agents only (:mod:`~spacemarl.algos.common.policy_gradient`); value
normalisation (the critic regresses running-standardised λ-returns, and its output is
denormalised to a value); death masking of the critic's input; orthogonal initialisation with
final actor gain 0.01; separate Adam optimisers for actor and critic with a global-norm clip
each (MAPPO's layout) and optional linear learning-rate decay. Discrete actions sample a
masked categorical, continuous ones a tanh-squashed Gaussian scaled to the action box (its
pre-squash sample is recorded, so the log-density is exact). Policies are MLPs or GRUs
(``policy="gru"``: the recurrent carry travels with the collector; training re-runs the GRU
over each environment's whole rollout from the carry it started with, resetting where episodes
start; minibatches are then whole environments). The critic is an MLP in both cases.

Defaults and their sources are listed in ``docs/algos/ppo.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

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
from spacemarl.algos.common.critics import CentralCritic, death_mask
from spacemarl.algos.common.distributions import MaskedCategorical, TanhGaussian, forbidden_taken
from spacemarl.algos.common.minibatch import flatten_steps, scan_minibatches
from spacemarl.algos.common.networks import GaussianActor, OrthoMLP, ValueMLP
from spacemarl.algos.common.normalize import RunningMeanStd, standardize
from spacemarl.algos.common.optim import global_norm, make_optimizer
from spacemarl.algos.common.policy_gradient import (
    clipped_surrogate_loss,
    clipped_value_loss,
    entropy_bonus,
    ratio_diagnostics,
)
from spacemarl.algos.common.recurrent import (
    RecurrentNetwork,
    RecurrentTeamNetwork,
    episode_starts,
    unroll,
)
from spacemarl.algos.common.returns import gae
from spacemarl.algos.common.team import TeamNetwork
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep

Array = jax.Array
INF = math.inf


@dataclass(frozen=True)
class PPOConfig:
    """Settings of PPO / IPPO / MAPPO (sources of the defaults: ``docs/algos/ppo.md``)."""

    num_envs: int = param(16, "environments stepped in parallel", low=1, high=1_000_000)
    rollout_length: int = param(128, "steps per environment between updates", low=1)
    num_epochs: int = param(5, "passes over each rollout", low=1, high=1000)
    num_minibatches: int = param(
        1,
        "minibatches per epoch (gru: must divide num_envs; else num_envs · rollout_length)",
        low=1,
    )
    learning_rate: float = param(
        5e-4, "Adam learning rate (actor and critic)", low=0.0, low_open=True
    )
    lr_schedule: str = param(
        "constant",
        "learning-rate schedule: constant or linear to 0",
        choices=("constant", "linear"),
    )
    total_updates: int = param(
        10_000, "planned updates (the linear schedule reaches 0 after them)", low=1
    )
    optimizer: str = param("adam", "optimiser", choices=("adam", "rmsprop"))
    max_grad_norm: float = param(
        10.0, "global gradient-norm clip of actor and of critic (inf: none)", low=0.0, low_open=True
    )
    gamma: float = param(0.99, "discount factor", low=0.0, high=1.0)
    gae_lambda: float = param(0.95, "GAE λ", low=0.0, high=1.0)
    clip_eps: float = param(0.2, "surrogate clip ε", low=0.0, low_open=True)
    value_clip_eps: float = param(
        0.2,
        "value clip ε, in the critic's (normalised) scale (inf: no clip)",
        low=0.0,
        low_open=True,
    )
    value_loss: str = param(
        "huber", "value error: huber (δ = huber_delta) or mse (½ x²)", choices=("huber", "mse")
    )
    huber_delta: float = param(10.0, "Huber δ of the value loss", low=0.0, low_open=True)
    value_coef: float = param(1.0, "weight of the value loss", low=0.0)
    entropy_coef: float = param(0.01, "weight of the entropy bonus", low=0.0)
    normalize_values: bool = param(True, "value normalisation (running mean/var of returns)")
    normalize_advantages: bool = param(True, "standardise advantages over alive agent-steps")
    death_masking: bool = param(True, "zero a dead agent's critic input (its agent id stays)")
    policy: str = param("mlp", "actor network: mlp or gru", choices=("mlp", "gru"))
    hidden_sizes: tuple[int, ...] = param(
        (64, 64), "actor hidden widths (gru: before the GRU)", low=1
    )
    gru_size: int = param(64, "GRU width (policy gru)", low=1, high=65_536)
    critic_hidden_sizes: tuple[int, ...] = param((64, 64), "critic hidden widths", low=1)
    activation: str = param("relu", "hidden activation", choices=("relu", "tanh", "sigmoid"))
    init_log_std: float = param(
        0.0, "continuous actions: initial log-std of the pre-squash Gaussian", low=-5.0, high=2.0
    )
    share_parameters: bool = param(
        True, "one actor and one critic for all agents (else one of each per agent)"
    )
    agent_ids: bool = param(True, "append a one-hot agent id to inputs when sharing")

    def __post_init__(self) -> None:
        validate_config(self)
        if self.policy == "gru" and self.num_envs % self.num_minibatches:
            raise ValueError(
                f"PPOConfig.num_minibatches = {self.num_minibatches} must divide num_envs = "
                f"{self.num_envs} with policy 'gru' (minibatches are whole environments)"
            )
        samples = self.num_envs * self.rollout_length
        if self.policy == "mlp" and samples % self.num_minibatches:
            raise ValueError(
                f"PPOConfig.num_minibatches = {self.num_minibatches} must divide num_envs · "
                f"rollout_length = {samples}"
            )


@struct.dataclass
class PPOState:
    """Training state of PPO (everything a resumed run needs).

    Attributes:
        actor, critic: parameters; actor_opt, critic_opt: their optimiser states.
        value_norm: running statistics of the λ-returns (value normalisation), ``()`` shape.
        loop: the environments, their time steps, episode statistics, the policy's carry
            (``(E, N, H)`` for a GRU) and the collection key (:class:`EnvLoop`).
        key: ``(2,) uint32`` the learner's key (minibatch shuffles).
        updates: ``() int32``.
        env_params: the environment's parameters.
    """

    actor: Any
    critic: Any
    actor_opt: Any
    critic_opt: Any
    value_norm: RunningMeanStd
    loop: EnvLoop
    key: Array
    updates: Array
    env_params: Any


@struct.dataclass
class PPOExtras:
    """What the sampler records per step (leaves ``(E, N, …)``; ``(T, E, N, …)`` in a rollout).

    Attributes:
        log_prob: log π_old(a | o).
        value: the critic's output (the normalised scale under value normalisation).
        pre_squash: continuous actions' pre-squash Gaussian sample ``(…, d)``; ``()`` when
            discrete.
    """

    log_prob: Array
    value: Array
    pre_squash: Any = ()


@struct.dataclass
class PPOBatch:
    """One update's training samples: leaves ``(B, N, …)`` (MLP: ``B = T·E`` steps) or
    ``(E, T, N, …)`` (GRU: whole environments).

    Attributes:
        obs, action_mask, alive: as acted on.
        actions: discrete actions, or continuous pre-squash samples.
        old_log_prob, old_values: the rollout's log-probabilities and critic outputs.
        advantages: (standardised) GAE advantages; targets: the critic's regression targets.
        critic_input: the critic's (death-masked) input rows.
        resets: ``(E, T) bool`` GRU resets (episode starts); ``()`` for MLP policies.
        carry: ``(E, N, H)`` the GRU carry the rollout started from; ``()`` for MLP.
    """

    obs: Array
    action_mask: Array
    alive: Array
    actions: Array
    old_log_prob: Array
    old_values: Array
    advantages: Array
    targets: Array
    critic_input: Array
    resets: Any = ()
    carry: Any = ()


@struct.dataclass
class PPOMetrics:
    """PPO's own per-update diagnostics (``Metrics.learner``), means over its gradient steps.

    Attributes:
        policy_loss, value_loss, entropy: ``()`` the loss terms (over alive agent-steps).
        approx_kl: ``()`` KL(π_old ‖ π) estimate; clip_fraction: ``()`` share of clipped ratios.
        grad_norm: ``()`` global norm of actor and critic gradients before clipping.
        value_mean, value_std: ``()`` the value normaliser's statistics after the update.
        forbidden_actions: ``() int32`` masked actions taken while acting (always 0).
        env_steps: ``() int32`` team transitions collected so far (all environments).
    """

    policy_loss: Array
    value_loss: Array
    entropy: Array
    approx_kl: Array
    clip_fraction: Array
    grad_norm: Array
    value_mean: Array
    value_std: Array
    forbidden_actions: Array
    env_steps: Array


class PPO(Algorithm[PPOState]):
    """PPO under the learner protocol; :attr:`critic_kind` picks IPPO or MAPPO.

    Args:
        env: any environment with a flat observation and ``Discrete`` or bounded ``Box``
            actions (MAPPO: with ``global_state`` rows ``(N, state_dim)``).
        config: :class:`PPOConfig`.
    """

    name = "ippo"
    config_class = PPOConfig
    requires = Requirements(bounded_actions=True)
    critic_kind: ClassVar[str] = "local"
    config: PPOConfig

    def __init__(self, env: MultiAgentEnv[Any, Any], config: PPOConfig | None = None) -> None:
        super().__init__(env, config)
        cfg = self.config
        params = env.default_params()
        self.action_space = env.action_spec(params)
        self.discrete = isinstance(self.action_space, Discrete)
        obs_dim = int(env.observation_spec(params).shape[0])
        n = env.num_agents
        if isinstance(self.action_space, Discrete):
            head: nn.Module = OrthoMLP((), self.action_space.n, final_gain=0.01)
            mlp_actor: nn.Module = OrthoMLP(
                tuple(cfg.hidden_sizes), self.action_space.n, cfg.activation, final_gain=0.01
            )
        elif isinstance(self.action_space, Box) and len(self.action_space.shape) == 1:
            dim = int(self.action_space.shape[0])
            head = GaussianActor((), dim, init_log_std=cfg.init_log_std)
            mlp_actor = GaussianActor(
                tuple(cfg.hidden_sizes), dim, cfg.activation, init_log_std=cfg.init_log_std
            )
        else:
            raise ValueError(
                f"{self.name} on {env.name}: needs Discrete or flat Box actions, got "
                f"{self.action_space!r}"
            )
        ids = cfg.agent_ids and cfg.share_parameters  # per-agent weights need no id
        self.actor: TeamNetwork | RecurrentTeamNetwork
        if cfg.policy == "gru":
            module = RecurrentNetwork(tuple(cfg.hidden_sizes), cfg.gru_size, head, cfg.activation)
            self.actor = RecurrentTeamNetwork(
                module, n, obs_dim, cfg.gru_size, cfg.share_parameters, ids
            )
        else:
            self.actor = TeamNetwork(mlp_actor, n, obs_dim, cfg.share_parameters, ids)
        self.critic: TeamNetwork | CentralCritic
        if self.critic_kind == "central":
            state_dim = int(
                jax.eval_shape(
                    lambda k: env.global_state(env.reset(k, params)[0], params),
                    jax.random.PRNGKey(0),
                ).shape[-1]
            )
            self.critic = CentralCritic(
                n,
                state_dim,
                hidden_sizes=tuple(cfg.critic_hidden_sizes),
                activation=cfg.activation,
                share_parameters=cfg.share_parameters,
                agent_ids=cfg.agent_ids,
            )
        else:
            self.critic = TeamNetwork(
                ValueMLP(tuple(cfg.critic_hidden_sizes), cfg.activation),
                n,
                obs_dim,
                cfg.share_parameters,
                ids,
            )
        steps_per_update = cfg.num_epochs * cfg.num_minibatches
        self.optimizer = make_optimizer(
            cfg.optimizer,
            cfg.learning_rate,
            cfg.max_grad_norm,
            cfg.lr_schedule,
            decay_steps=cfg.total_updates * steps_per_update,
        )
        self.collector = Collector(
            env, cfg.num_envs, record_global_state=self.critic_kind == "central"
        )

    # -- contract ----------------------------------------------------------------------------
    def init_carry(self) -> Any:
        """``(N, gru_size)`` zeros for a GRU policy; ``()`` for an MLP."""
        if isinstance(self.actor, RecurrentTeamNetwork):
            return self.actor.initial_carry()
        return ()

    def init(self, key: Array, env_params: Any) -> PPOState:
        """Fresh actor, critic, optimisers and value statistics; ``num_envs`` reset
        environments."""
        k_actor, k_critic, k_env, k_loop, k_learn = jax.random.split(key, 5)
        actor = self.actor.init(k_actor)
        critic = self.critic.init(k_critic)
        return PPOState(
            actor=actor,
            critic=critic,
            actor_opt=self.optimizer.init(actor),
            critic_opt=self.optimizer.init(critic),
            value_norm=RunningMeanStd.create(),
            loop=self.collector.start(k_env, k_loop, env_params, self.init_carry()),
            key=k_learn,
            updates=jnp.int32(0),
            env_params=env_params,
        )

    def policy_params(self, state: PPOState) -> Any:
        """The actor's parameters."""
        return state.actor

    def make_policy(self, policy_params: Any, deterministic: bool = True) -> Act:
        """Greedy / mode (``deterministic``) or sampling policy of the actor; the carry is the
        GRU state ``(N, gru_size)`` (``()`` for an MLP)."""

        def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
            carry, out = self._actor_step(policy_params, carry, obs, None)
            if isinstance(self.action_space, Discrete):
                dist = MaskedCategorical.create(out, mask)
                return (dist.greedy() if deterministic else dist.sample(key)), carry
            gauss = self._gaussian(out)
            return (gauss.mode() if deterministic else gauss.sample(key)), carry

        return act

    # -- pieces ------------------------------------------------------------------------------
    def _actor_step(
        self, params: Any, carry: Any, obs: Array, reset: Array | None
    ) -> tuple[Any, Any]:
        """``(carry, outputs)`` of the actor on ``obs (…, N, D)``: logits or (mean, log_std)."""
        if isinstance(self.actor, RecurrentTeamNetwork):
            return self.actor.apply(params, carry, obs, reset)
        return carry, self.actor.apply(params, obs)

    def _gaussian(self, out: tuple[Array, Array]) -> TanhGaussian:
        assert isinstance(self.action_space, Box)
        return TanhGaussian.for_box(out[0], out[1], self.action_space)

    def _critic_input(self, obs: Array, global_state: Any, alive: Array) -> Array:
        """The critic's rows ``(…, N, ·)``: observations (IPPO) or global-state rows (MAPPO),
        dead agents' rows zeroed under death masking."""
        x = global_state if self.critic_kind == "central" else obs
        return death_mask(x, alive) if self.config.death_masking else x

    def _log_prob_entropy(self, out: Any, mask: Array, actions: Array) -> tuple[Array, Array]:
        if isinstance(self.action_space, Discrete):
            dist = MaskedCategorical.create(out, mask)
            return dist.log_prob(actions), dist.entropy()
        gauss = self._gaussian(out)
        # the pre-squash Gaussian's entropy: the squashed one has no closed form
        return gauss.log_prob_pre_squash(actions), gauss.gaussian_entropy()

    def sampler(self, actor: Any, critic: Any) -> Sampler:
        """The collector's policy: samples the actor (masked or squashed), records the
        log-probabilities and the critic's outputs (and pre-squash samples)."""

        def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
            carry, out = self._actor_step(actor, carry, ts.obs, None)
            value = self.critic.apply(critic, self._critic_input(ts.obs, ts.global_state, ts.alive))
            if isinstance(self.action_space, Discrete):
                dist = MaskedCategorical.create(out, ts.action_mask)
                actions = dist.sample(key)
                return actions, PPOExtras(dist.log_prob(actions), value), carry
            gauss = self._gaussian(out)
            u = gauss.sample_pre_squash(key)
            extras = PPOExtras(gauss.log_prob_pre_squash(u), value, u)
            return gauss.squash(u), extras, carry

        return sample

    def memory_bytes(self, n_seeds: int = 1) -> int:
        """Bytes of one rollout's storage for ``n_seeds`` runs (PPO keeps no replay)."""

        def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
            # parameters made inside the (shape-only) trace: flax cannot apply shape structs
            actor, critic = self.actor.init(key), self.critic.init(key)
            return self.sampler(actor, critic)(ts, key, carry)

        return self.collector.rollout_bytes(
            sample,
            self.env.default_params(),
            self.config.rollout_length,
            self.init_carry(),
            n_seeds=n_seeds,
        )

    def prepare(
        self, state: PPOState, rollout: Transition, carry0: Any
    ) -> tuple[RunningMeanStd, PPOBatch]:
        """Advantages, returns, the updated value statistics and the training batch.

        An agent alive at a step and dead after it (``final_alive`` False) is terminated there:
        its bootstrap is zeroed and its advantage does not run on into steps it did not act in.
        """
        cfg = self.config
        extras: PPOExtras = rollout.extras
        norm = state.value_norm
        final_input = self._critic_input(
            rollout.final_obs, rollout.final_global_state, rollout.final_alive
        )
        next_raw = self.critic.apply(state.critic, final_input)
        values, next_values = extras.value, next_raw
        if cfg.normalize_values:
            values, next_values = norm.denormalize(values), norm.denormalize(next_values)
        died = rollout.alive & ~rollout.final_alive
        terminated = rollout.terminated[..., None] | died
        done = rollout.done[..., None] | died
        advantages, returns = gae(
            rollout.rewards, values, next_values, terminated, done, cfg.gamma, cfg.gae_lambda
        )
        targets = returns
        if cfg.normalize_values:
            norm = norm.update(returns, rollout.alive)
            targets = norm.normalize(returns)
        if cfg.normalize_advantages:
            advantages = standardize(advantages, rollout.alive)
        actions = rollout.actions if self.discrete else extras.pre_squash
        batch = PPOBatch(
            obs=rollout.obs,
            action_mask=rollout.action_mask,
            alive=rollout.alive,
            actions=actions,
            old_log_prob=extras.log_prob,
            old_values=extras.value,
            advantages=advantages,
            targets=targets,
            critic_input=self._critic_input(rollout.obs, rollout.global_state, rollout.alive),
        )
        if isinstance(self.actor, RecurrentTeamNetwork):
            # whole environments: (T, E, …) → (E, T, …), with each one's starting carry
            resets = episode_starts(rollout.done)
            batch = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), batch)
            batch = dataclasses.replace(batch, resets=jnp.swapaxes(resets, 0, 1), carry=carry0)
        else:
            batch = flatten_steps(batch)
        return norm, batch

    def loss(self, params: dict[str, Any], batch: PPOBatch) -> tuple[Array, tuple[Array, ...]]:
        """Total loss ``L_clip + value_coef · L_V − entropy_coef · H`` on one minibatch, and
        ``(policy_loss, value_loss, entropy, approx_kl, clip_fraction)``."""
        cfg = self.config
        if isinstance(self.actor, RecurrentTeamNetwork):
            # re-run the GRU over the minibatch's environments, time-major
            def step(c: Any, x: Array, r: Array) -> tuple[Any, Any]:
                return self._actor_step(params["actor"], c, x, r)

            _, out = unroll(step, batch.carry, jnp.swapaxes(batch.obs, 0, 1), batch.resets.T)
            out = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), out)
        else:
            _, out = self._actor_step(params["actor"], (), batch.obs, None)
        log_prob, entropy = self._log_prob_entropy(out, batch.action_mask, batch.actions)
        alive = batch.alive
        policy_loss = clipped_surrogate_loss(
            log_prob, batch.old_log_prob, batch.advantages, cfg.clip_eps, alive
        )
        values = self.critic.apply(params["critic"], batch.critic_input)
        value_loss = clipped_value_loss(
            values,
            batch.old_values,
            batch.targets,
            cfg.value_clip_eps,
            alive,
            cfg.huber_delta if cfg.value_loss == "huber" else None,
        )
        ent = entropy_bonus(entropy, alive)
        kl, clip_fraction = ratio_diagnostics(log_prob, batch.old_log_prob, cfg.clip_eps, alive)
        total = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * ent
        return total, (policy_loss, value_loss, ent, kl, clip_fraction)

    def update(self, state: PPOState) -> tuple[PPOState, Metrics]:
        """One rollout, then ``num_epochs`` × ``num_minibatches`` gradient steps."""
        cfg = self.config
        carry0 = state.loop.carry
        loop, rollout = self.collector.collect(
            state.loop,
            self.sampler(state.actor, state.critic),
            state.env_params,
            cfg.rollout_length,
        )
        norm, batch = self.prepare(state, rollout, carry0)
        key, k_shuffle = jax.random.split(state.key)

        def step(carry: tuple[Any, ...], mb: PPOBatch) -> tuple[tuple[Any, ...], Any]:
            actor, critic, actor_opt, critic_opt = carry
            grads, terms = jax.grad(self.loss, has_aux=True)({"actor": actor, "critic": critic}, mb)
            a_upd, actor_opt = self.optimizer.update(grads["actor"], actor_opt, actor)
            c_upd, critic_opt = self.optimizer.update(grads["critic"], critic_opt, critic)
            actor = optax.apply_updates(actor, a_upd)
            critic = optax.apply_updates(critic, c_upd)
            return (actor, critic, actor_opt, critic_opt), (*terms, global_norm(grads))

        (actor, critic, actor_opt, critic_opt), outs = scan_minibatches(
            step,
            (state.actor, state.critic, state.actor_opt, state.critic_opt),
            k_shuffle,
            batch,
            cfg.num_epochs,
            cfg.num_minibatches,
        )
        means = [jnp.mean(x) for x in outs]
        forbidden = (
            forbidden_taken(rollout.actions, rollout.action_mask, rollout.alive)
            if self.discrete
            else jnp.int32(0)
        )
        loop, episode_metrics = loop.take_metrics()
        state = dataclasses.replace(
            state,
            actor=actor,
            critic=critic,
            actor_opt=actor_opt,
            critic_opt=critic_opt,
            value_norm=norm,
            loop=loop,
            key=key,
            updates=state.updates + 1,
        )
        learner = PPOMetrics(
            policy_loss=means[0],
            value_loss=means[1],
            entropy=means[2],
            approx_kl=means[3],
            clip_fraction=means[4],
            grad_norm=means[5],
            value_mean=norm.mean,
            value_std=norm.std,
            forbidden_actions=forbidden,
            env_steps=loop.env_steps,
        )
        return state, Metrics(episode_metrics, learner)


class MAPPO(PPO):
    """MAPPO: :class:`PPO` with a centralised critic on the agent-specific global state."""

    name = "mappo"
    requires = Requirements(bounded_actions=True, global_state=True)
    critic_kind = "central"


# Known answers (thresholds fixed from each task's optimum before PPO first ran on it):
# - matrix-game-v0 with the coordination payoff diag(10, 5, 8) (the task MADDPG and MA-POCA
#   solve): three pure equilibria, the optimum (0, 0) also the best reply to a uniform partner,
#   so a policy gradient can reach it; the next best joint action pays 8, so 9.99 is the optimum.
#   On the climbing and penalty presets a policy-gradient learner started uniform is drawn to
#   the safe actions (measured: IPPO and MAPPO settle on (1, 1) = 7 in the climbing game;
#   docs/algos/ppo.md).
# - point-goal-v0 "team": on the check's evaluation episodes the optimal policy returns −2.594
#   per agent and standing still −11.084; −4.29 closes 80 % of that gap.
COORDINATION_PAYOFF = ((10.0, 0.0, 0.0), (0.0, 5.0, 0.0), (0.0, 0.0, 8.0))
SMALL_NETWORKS: dict[str, Any] = {"hidden_sizes": (32,), "critic_hidden_sizes": (32,)}
MATRIX_GAME_CONFIG: dict[str, Any] = {
    **SMALL_NETWORKS,
    "num_envs": 16,
    "rollout_length": 8,
    "num_minibatches": 2,
}
POINT_GOAL_CONFIG: dict[str, Any] = {"num_envs": 16, "rollout_length": 10}
KNOWN_ANSWERS: tuple[KnownAnswer, ...] = (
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
)

register_algorithm(
    PPO,
    "IPPO: PPO with a critic on each agent's observation (clipped surrogate, GAE, value "
    "normalisation, discrete or continuous, MLP or GRU)",
    known_answers=KNOWN_ANSWERS,
)
register_algorithm(
    MAPPO,
    "MAPPO: PPO with a centralised critic on the agent-specific global state (death masking, "
    "value normalisation, discrete or continuous, MLP or GRU)",
    known_answers=KNOWN_ANSWERS,
)

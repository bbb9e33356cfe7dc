"""One rollout collector for every learner that steps environments: on-policy and off-policy.

A learner keeps an :class:`EnvLoop` — ``num_envs`` environments, the time steps they will act
on next, the episode tracker, the policy's recurrent carry and the collector's own PRNG key —
inside its training state, and calls :meth:`Collector.collect` with a :data:`Sampler` to
advance all of them ``length`` steps in one ``lax.scan``. The result is a :class:`Transition`
whose leaves are time-major ``(T, E, N, …)`` (``T`` steps, ``E`` environments, ``N`` agents):

- an on-policy learner (A2C, PPO/MAPPO, MA-POCA) computes returns over the time axis and
  minibatches over the flattened ``T × E`` axis (:mod:`~spacemarl.algos.common.minibatch`);
- an off-policy learner (DQN, MADDPG) merges ``T × E`` into one item axis
  (:func:`~spacemarl.algos.common.minibatch.flatten_steps`) and adds the items to its replay.

Which time step a field comes from: ``obs``, ``action_mask``, ``alive``, ``global_state`` (and
``team_state``) describe the state **acted on**; ``rewards``, ``terminated``, ``truncated`` and
the ``final_*`` fields describe the transition and the state it **reached**, before the
auto-reset. So ``final_obs``/``final_alive``/``final_action_mask``/``final_global_state`` of a
step that ended an episode belong to the ending episode — a time-out bootstraps from them, and
an agent that died on the step (``alive`` True, ``final_alive`` False) can be credited from its
team-mates' value (MA-POCA) — while the next step's ``obs`` starts the new episode.

Randomness: each step splits the loop's key into ``(key, k_act, k_env)``; ``k_act`` goes to the
sampler, ``k_env`` to :func:`~spacemarl.algos.common.vec_env.step_envs`. The collection stream
is therefore independent of the learner's own keys (minibatch shuffles, exploration noise drawn
outside the sampler), and the same loop key gives the same rollout.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from spacemarl.algos.api import Act, EpisodeMetrics
from spacemarl.algos.common.vec_env import EpisodeTracker, reset_envs, step_envs
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int
from spacemarl.core.types import TimeStep

Array = jax.Array

# sample(timestep, key, carry) -> (actions, extras, carry): the time step's leaves are
# (E, …) (one row per environment), actions (E, N, …); ``extras`` is any pytree the learner
# wants recorded per step (log-probabilities, values, …; () for none); the carry (E, …) is the
# policy's recurrent state.
Sampler = Callable[[TimeStep, Array, Any], tuple[Array, Any, Any]]


def act_sampler(act: Act) -> Sampler:
    """The :data:`Sampler` of a team policy ``act(obs, key, mask, carry)`` (one team).

    The policy is ``vmap``-ed over the environments, each with its own key split from the
    step's; nothing extra is recorded (``extras`` is ``()``).
    """

    def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
        keys = jax.random.split(key, ts.reward.shape[0])
        actions, carry = jax.vmap(act)(ts.obs, keys, ts.action_mask, carry)
        return actions, (), carry

    return sample


@struct.dataclass
class EnvLoop:
    """The environments a learner steps, as part of its training state.

    Attributes:
        env_state: the environments' states, leaves ``(E, …)``.
        timestep: the time steps to act on next, leaves ``(E, …)``.
        episodes: running episode statistics (:class:`EpisodeTracker`).
        carry: the policy's recurrent state, leaves ``(E, …)`` (``()`` for feed-forward).
        initial_carry: one team's initial carry, restored where an episode ends.
        key: ``(2,) uint32`` the collector's PRNG key (acting and stepping).
        env_steps: ``() int32`` team transitions collected so far (all environments).
    """

    env_state: Any
    timestep: TimeStep
    episodes: EpisodeTracker
    carry: Any
    initial_carry: Any
    key: Array
    env_steps: Array

    def take_metrics(self) -> tuple[EnvLoop, EpisodeMetrics]:
        """The standard episode metrics of the episodes finished since the last call, and the
        loop with a fresh window (call once per update)."""
        episodes, metrics = self.episodes.metrics()
        return dataclasses.replace(self, episodes=episodes), metrics


@struct.dataclass
class Transition:
    """What one rollout records, time-major: leaves ``(T, E, N, …)`` (``(T, E)`` per team).

    Attributes:
        obs: ``(T, E, N, *obs_shape)`` observations acted on.
        action_mask: ``(T, E, N, n_actions) bool`` their action masks.
        alive: ``(T, E, N) bool`` agents that acted.
        actions: ``(T, E, N, *action_shape)`` the actions taken.
        rewards: ``(T, E, N) float32`` rewards of the transitions.
        terminated: ``(T, E) bool`` the task ended (nothing to bootstrap).
        truncated: ``(T, E) bool`` the time limit ended the episode (bootstrap from ``final_*``).
        final_obs: ``(T, E, N, *obs_shape)`` observations reached, before any auto-reset.
        final_alive: ``(T, E, N) bool`` the alive set reached (False: died on this step).
        final_action_mask: ``(T, E, N, n_actions) bool`` the masks reached.
        extras: the sampler's per-step pytree, leaves ``(T, E, …)`` (``()`` if none).
        global_state, final_global_state: ``(T, E, N, state_dim)`` ``env.global_state`` of
            the state acted on and of the state reached; ``None`` unless recorded.
        team_state, final_team_state: ``(T, E, team_dim)`` ``env.team_state`` of the same two
            states (mixers); ``None`` unless recorded.
    """

    obs: Array
    action_mask: Array
    alive: Array
    actions: Array
    rewards: Array
    terminated: Array
    truncated: Array
    final_obs: Array
    final_alive: Array
    final_action_mask: Array
    extras: Any = ()
    global_state: Any = None
    final_global_state: Any = None
    team_state: Any = None
    final_team_state: Any = None

    @property
    def done(self) -> Array:
        """``(T, E) bool``: the episode ended at this step (terminated or truncated)."""
        return self.terminated | self.truncated


def _reset_where(done: Array, initial: Any, carry: Any) -> Any:
    """``carry`` (leaves ``(E, …)``) with the rows of ended episodes set to ``initial``."""

    def pick(init: Array, leaf: Array) -> Array:
        flag = jnp.reshape(done, (-1,) + (1,) * (leaf.ndim - 1))
        return jnp.where(flag, jnp.asarray(init, leaf.dtype), leaf)

    return jax.tree_util.tree_map(pick, initial, carry)


def tree_nbytes(tree: Any) -> int:
    """Bytes of every leaf of ``tree`` (arrays or ``jax.ShapeDtypeStruct``)."""
    return sum(
        int(np.prod(leaf.shape, dtype=np.int64)) * np.dtype(leaf.dtype).itemsize
        for leaf in jax.tree_util.tree_leaves(tree)
    )


@dataclass(frozen=True)
class Collector:
    """Steps ``num_envs`` copies of ``env`` with a :data:`Sampler` and records transitions.

    Attributes:
        env: the environment (any ``MultiAgentEnv``).
        num_envs: environments stepped together (``E``).
        record_global_state: record ``global_state`` / ``final_global_state`` (centralised
            critics); off saves ``2 · T · E · N · state_dim`` floats per rollout.
        record_team_state: record ``team_state`` / ``final_team_state`` (mixers).
    """

    env: MultiAgentEnv[Any, Any]
    num_envs: int
    record_global_state: bool = True
    record_team_state: bool = False

    def __post_init__(self) -> None:
        check_int("Collector", "num_envs", self.num_envs, 1, 1_000_000_000)

    def start(self, reset_key: Array, key: Array, env_params: Any, carry: Any = ()) -> EnvLoop:
        """Reset the environments and start a loop.

        Args:
            reset_key: key of the ``num_envs`` resets (:func:`reset_envs`).
            key: the collector's own stream for acting and stepping.
            env_params: the environment's parameters.
            carry: one team's initial policy carry (``()`` for feed-forward policies); it is
                broadcast to every environment and restored where an episode ends.
        """
        env_state, timestep = reset_envs(self.env, reset_key, env_params, self.num_envs)
        batched = jax.tree_util.tree_map(
            lambda x: jnp.broadcast_to(x, (self.num_envs, *jnp.shape(x))), carry
        )
        return EnvLoop(
            env_state=env_state,
            timestep=timestep,
            episodes=EpisodeTracker.create(timestep),
            carry=batched,
            initial_carry=carry,
            key=key,
            env_steps=jnp.int32(0),
        )

    def _team_state(self, global_state: Array, env_params: Any) -> Array:
        return jax.vmap(self.env.team_state, in_axes=(0, None))(global_state, env_params)

    def collect(
        self, loop: EnvLoop, sample: Sampler, env_params: Any, length: int
    ) -> tuple[EnvLoop, Transition]:
        """Advance every environment ``length`` steps (static) and record the transitions.

        Args:
            loop: the loop from :meth:`start` or the previous ``collect``.
            sample: ``sample(timestep, key, carry) -> (actions, extras, carry)``.
            env_params: the environment's parameters.
            length: steps per environment (``T``).

        Returns:
            The advanced loop (episode statistics updated, carries of ended episodes reset)
            and the :class:`Transition` with leaves ``(T, E, …)``.
        """
        check_int("Collector.collect", "length", length, 1, 1_000_000_000)

        def body(lp: EnvLoop, _: None) -> tuple[EnvLoop, Transition]:
            key, k_act, k_env = jax.random.split(lp.key, 3)
            ts = lp.timestep
            actions, extras, carry = sample(ts, k_act, lp.carry)
            env_state, nxt = step_envs(self.env, k_env, lp.env_state, actions, env_params)
            record = Transition(
                obs=ts.obs,
                action_mask=ts.action_mask,
                alive=ts.alive,
                actions=actions,
                rewards=nxt.reward,
                terminated=nxt.terminated,
                truncated=nxt.truncated,
                final_obs=nxt.final_obs,
                final_alive=nxt.final_alive,
                final_action_mask=nxt.final_action_mask,
                extras=extras,
                global_state=ts.global_state if self.record_global_state else None,
                final_global_state=nxt.final_global_state if self.record_global_state else None,
                team_state=(
                    self._team_state(ts.global_state, env_params)
                    if self.record_team_state
                    else None
                ),
                final_team_state=(
                    self._team_state(nxt.final_global_state, env_params)
                    if self.record_team_state
                    else None
                ),
            )
            lp = dataclasses.replace(
                lp,
                env_state=env_state,
                timestep=nxt,
                episodes=lp.episodes.update(nxt),
                carry=_reset_where(nxt.done, lp.initial_carry, carry),
                key=key,
                env_steps=lp.env_steps + self.num_envs,
            )
            return lp, record

        return jax.lax.scan(body, loop, None, length=length)

    def rollout_bytes(
        self, sample: Sampler, env_params: Any, length: int, carry: Any = (), n_seeds: int = 1
    ) -> int:
        """Bytes of the :class:`Transition` of one ``collect`` of ``length`` steps, for
        ``n_seeds`` runs (from shapes alone: nothing is computed)."""
        key = jax.random.PRNGKey(0)

        def rollout() -> Transition:
            loop = self.start(key, key, env_params, carry)
            return self.collect(loop, sample, env_params, length)[1]

        return tree_nbytes(jax.eval_shape(rollout)) * int(n_seeds)

"""Episode rollouts shared by the learners (pure JAX, jit/vmap safe)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.algos.api import Act
from spacemarl.algos.common.distributions import forbidden_taken
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Discrete

Array = jax.Array
TeamPolicy = Callable[[Array, Array], Array]  # (obs (N, obs_dim), key) -> actions (N, …)


@struct.dataclass
class EpisodeResult:
    """One episode's totals.

    Attributes:
        returns: ``(num_agents,)`` undiscounted sum of rewards until the episode ended.
        length: ``() int32`` steps until it ended.
        info: the environment's metrics at the episode's last step.
        forbidden: ``() int32`` actions the mask forbade that alive agents took (discrete
            action spaces; always 0 for continuous ones).
    """

    returns: Array
    length: Array
    info: Any
    forbidden: Array


# (state, time step, key, carry) -> (team actions, carry): a policy that may read the true
# state (heuristics) and carry a recurrent state
StateActor = Callable[[Any, Any, Array, Any], tuple[Array, Any]]


def observation_actor(act: Act) -> StateActor:
    """The :data:`StateActor` of a learner's policy: it sees the observations and the mask."""
    return lambda state, ts, key, carry: act(ts.obs, key, ts.action_mask, carry)


def stateless_actor(act: Callable[[Any, Any, Array], Array]) -> StateActor:
    """The :data:`StateActor` of a scripted ``act(state, ts, key) -> actions`` (no carry)."""
    return lambda state, ts, key, carry: (act(state, ts, key), carry)


def team_act(policy: TeamPolicy) -> Act:
    """An :data:`~spacemarl.algos.api.Act` of a feed-forward ``(obs, key) -> actions``."""
    return lambda obs, key, mask, carry: (policy(obs, key), carry)


def play_episode(
    env: MultiAgentEnv[Any, Any], params: Any, act: StateActor, key: Array, carry: Any = ()
) -> EpisodeResult:
    """Play one episode of at most ``env.max_steps`` steps with ``act(state, ts, key, carry)``.

    The scan runs ``max_steps`` steps of ``step_once`` with the keys ``env.step`` would use (so
    the episode is the one ``env.step`` plays), without computing the auto-reset nobody reads;
    rewards and forbidden actions after an early termination are masked out, and ``info`` is
    the ending step's. ``carry`` is the policy's initial recurrent state (``()`` if none).
    """
    discrete = isinstance(env.action_spec(params), Discrete)
    key_reset, key_run = jax.random.split(key)
    state, ts = env.reset(key_reset, params)
    zeros = jnp.zeros((env.num_agents,), jnp.float32)

    def body(loop: Any, k: Array) -> tuple[Any, None]:
        state, ts, policy_carry, returns, length, bad, done, info = loop
        k_act, k_step = jax.random.split(k)
        actions, policy_carry = act(state, ts, k_act, policy_carry)
        live = ~done
        if discrete:
            bad = bad + jnp.where(live, forbidden_taken(actions, ts.action_mask, ts.alive), 0)
        state, ts_next = env.step_once(step_key(k_step), state, actions, params)
        returns = returns + jnp.where(live, ts_next.reward, 0.0)
        length = length + live.astype(jnp.int32)
        info = jax.tree_util.tree_map(
            lambda new, old: jnp.where(live, new, old), ts_next.info, info
        )
        # the time limit, or an environment's own truncation (``early_truncation``)
        ended = ts_next.done | (state.time >= env.max_steps)
        return (state, ts_next, policy_carry, returns, length, bad, done | ended, info), None

    start = (state, ts, carry, zeros, jnp.int32(0), jnp.int32(0), jnp.asarray(False), ts.info)
    (_, _, _, returns, length, bad, _, info), _ = jax.lax.scan(
        body, start, jax.random.split(key_run, env.max_steps)
    )
    return EpisodeResult(returns=returns, length=length, info=info, forbidden=bad)


def run_episode(
    env: MultiAgentEnv[Any, Any], params: Any, policy: TeamPolicy, key: Array
) -> EpisodeResult:
    """:func:`play_episode` with a policy of the observations ``(obs, key) -> actions``."""
    return play_episode(env, params, observation_actor(team_act(policy)), key)


def step_key(key: Array) -> Array:
    """The key ``MultiAgentEnv.step`` hands to ``step_env`` when called with ``key``."""
    return jax.random.split(key)[0]


def record_episode(
    env: MultiAgentEnv[Any, Any], params: Any, act: Act, key: Array, carry: Any = ()
) -> tuple[Any, Any]:
    """States ``(max_steps + 1, …)`` and time steps ``(max_steps, …)`` of one episode.

    Uses ``step_once`` (no auto-reset) with the keys of :func:`run_episode`, so it records the
    episode that function scores, and the last states are those of the ending episode; steps
    after an early termination repeat the environment's own continuation.
    """
    key_reset, key_run = jax.random.split(key)
    state, ts = env.reset(key_reset, params)

    def body(loop: Any, k: Array) -> tuple[Any, Any]:
        state, ts, policy_carry = loop
        k_act, k_step = jax.random.split(k)
        actions, policy_carry = act(ts.obs, k_act, ts.action_mask, policy_carry)
        state, ts = env.step_once(step_key(k_step), state, actions, params)
        return (state, ts, policy_carry), (state, ts)

    _, (states, steps) = jax.lax.scan(
        body, (state, ts, carry), jax.random.split(key_run, env.max_steps)
    )
    states = jax.tree_util.tree_map(lambda s0, s: jnp.concatenate([s0[None], s]), state, states)
    return states, steps

"""Greedy evaluation episodes for policies that respect action masks."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.algos.common.distributions import forbidden_taken
from spacemarl.core.env import MultiAgentEnv

Array = jax.Array
# (obs (N, obs_dim), key, action_mask (N, n_actions) | None) -> actions (N,)
MaskedPolicy = Callable[[Array, Array, Array | None], Array]


@struct.dataclass
class EvalResult:
    """Totals of evaluation episodes (leading axis: one per key).

    Attributes:
        returns: ``(E, n_agents)`` undiscounted returns.
        lengths: ``(E,) int32`` episode lengths.
        forbidden_actions: ``(E,) int32`` actions taken that the mask forbade.
    """

    returns: Array
    lengths: Array
    forbidden_actions: Array


def evaluate(
    env: MultiAgentEnv[Any, Any], params: Any, policy: MaskedPolicy, keys: Array
) -> EvalResult:
    """Play one episode per key ``(E, 2)`` with ``policy``, which sees each step's mask.

    Each episode runs at most ``env.max_steps`` steps; steps after its end are not counted.
    """

    def one(key: Array) -> tuple[Array, Array, Array]:
        key_reset, key_run = jax.random.split(key)
        state, ts = env.reset(key_reset, params)

        def body(carry: Any, k: Array) -> tuple[Any, None]:
            state, ts, returns, length, bad, done = carry
            k_act, k_step = jax.random.split(k)
            actions = policy(ts.obs, k_act, ts.action_mask)
            live = ~done
            bad = bad + jnp.where(live, forbidden_taken(actions, ts.action_mask, ts.alive), 0)
            state, nxt = env.step(k_step, state, actions, params)
            returns = returns + jnp.where(live, nxt.reward, 0.0)
            length = length + live.astype(jnp.int32)
            return (state, nxt, returns, length, bad, done | nxt.done), None

        zeros = jnp.zeros((env.num_agents,), jnp.float32)
        carry = (state, ts, zeros, jnp.int32(0), jnp.int32(0), jnp.asarray(False))
        (_, _, returns, length, bad, _), _ = jax.lax.scan(
            body, carry, jax.random.split(key_run, env.max_steps)
        )
        return returns, length, bad

    returns, lengths, bad = jax.vmap(one)(keys)
    return EvalResult(returns=returns, lengths=lengths, forbidden_actions=bad)

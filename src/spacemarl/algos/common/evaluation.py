"""Greedy evaluation episodes for policies that respect action masks."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
from flax import struct

from spacemarl.algos.common.rollout import EpisodeResult, play_episode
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

    Each episode runs at most ``env.max_steps`` steps (:func:`play_episode`); steps after its
    end are not counted.
    """

    def one(key: Array) -> EpisodeResult:
        return play_episode(env, params, lambda s, ts, k: policy(ts.obs, k, ts.action_mask), key)

    result = jax.vmap(one)(keys)
    return EvalResult(
        returns=result.returns, lengths=result.length, forbidden_actions=result.forbidden
    )

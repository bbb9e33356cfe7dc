"""Evaluation episodes of any learner's policy on fixed keys."""

from __future__ import annotations

from typing import Any

import jax
from flax import struct

from spacemarl.algos.api import Act
from spacemarl.algos.common.rollout import EpisodeResult, observation_actor, play_episode
from spacemarl.core.env import MultiAgentEnv

Array = jax.Array


@struct.dataclass
class EvalResult:
    """Totals of evaluation episodes (leading axis: one per key).

    Attributes:
        returns: ``(E, num_agents)`` undiscounted returns.
        lengths: ``(E,) int32`` episode lengths.
        forbidden_actions: ``(E,) int32`` actions taken that the mask forbade.
        info: the environment's final info of each episode (leaves ``(E, …)``).
    """

    returns: Array
    lengths: Array
    forbidden_actions: Array
    info: Any


def evaluate(
    env: MultiAgentEnv[Any, Any], params: Any, act: Act, keys: Array, carry: Any = ()
) -> EvalResult:
    """Play one episode per key ``(E, 2)`` with ``act(obs, key, mask, carry)``.

    Each episode runs at most ``env.max_steps`` steps (:func:`play_episode`) from the policy's
    initial ``carry``; steps after its end are not counted.
    """

    def one(key: Array) -> EpisodeResult:
        return play_episode(env, params, observation_actor(act), key, carry)

    result = jax.vmap(one)(keys)
    return EvalResult(
        returns=result.returns,
        lengths=result.length,
        forbidden_actions=result.forbidden,
        info=result.info,
    )

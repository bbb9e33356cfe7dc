"""Scripted baselines for the EOS constellation: a station-aware heuristic and random actions."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from spacemarl.envs.eos.env import (
    CAPTURE,
    DOWNLINK,
    NOOP,
    TRANSFER_LEFT,
    TRANSFER_RIGHT,
    EOSEnv,
    EOSParams,
    EOSState,
)

Array = jax.Array


def heuristic_policy(env: EOSEnv, state: EOSState, params: EOSParams) -> Array:
    """Actions ``(N,) int32`` from the true state, in order of preference.

    1. Downlink inside the station window when holding data.
    2. Capture a target this satellite can sense while memory allows — keeping the last image
       of free memory unless a teammate is sure to stay unstarved this step (so the team never
       starves itself).
    3. A satellite whose orbit misses the station passes its data to the neighbour towards
       the station satellite (``gs_segment`` in the ``parallel`` layout) when that one has room.
    4. Otherwise noop. Every choice respects the satellite's action mask.
    """
    n = env.num_agents
    mask = jnp.asarray(env.mask)
    stored = state.stored
    free = params.memory_capacity - stored
    here = state.targets[state.position] & env.senses(state, params)
    cost = state.target_cost[state.position]
    window = env.in_window(state.position, params)
    alive = state.alive

    downlink = mask[:, DOWNLINK] & window & (stored > 0)
    # a teammate with room for its largest capture plus one image cannot starve this step
    safe = alive & (free >= params.image_cost_max + params.image_cost)
    others_safe = (jnp.sum(safe) - safe.astype(jnp.int32)) > 0
    keeps_reserve = (free - cost >= params.image_cost) | others_safe
    capture = mask[:, CAPTURE] & here & (free >= cost) & keeps_reserve

    index = jnp.arange(n)
    misses = ~env.reaches_station(params)
    big = jnp.full((1,), -1, free.dtype)
    free_left = jnp.concatenate([big, free[:-1]])  # free memory of satellite i − 1
    free_right = jnp.concatenate([free[1:], big])
    alive_left = jnp.concatenate([jnp.zeros((1,), bool), alive[:-1]])
    alive_right = jnp.concatenate([alive[1:], jnp.zeros((1,), bool)])
    holds = misses & (stored > 0)
    left = holds & (index > params.gs_segment) & mask[:, TRANSFER_LEFT]
    left = left & alive_left & (free_left > 0)
    right = holds & (index < params.gs_segment) & mask[:, TRANSFER_RIGHT]
    right = right & alive_right & (free_right > 0)

    action = jnp.where(right, TRANSFER_RIGHT, NOOP)
    action = jnp.where(left, TRANSFER_LEFT, action)
    action = jnp.where(capture, CAPTURE, action)
    action = jnp.where(downlink, DOWNLINK, action)
    return action.astype(jnp.int32)


def random_policy(env: EOSEnv, key: Array) -> Array:
    """Uniform random actions ``(N,) int32`` over each satellite's allowed actions."""
    logits = jnp.where(jnp.asarray(env.mask), 0.0, -jnp.inf)
    return jax.random.categorical(key, logits, axis=-1).astype(jnp.int32)

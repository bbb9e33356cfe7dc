"""Scripted baselines for the rover domain: a greedy POI-assignment heuristic and random actions."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from spacemarl.envs.rover.env import RoverEnv, RoverParams, RoverState
from spacemarl.envs.rover.objective import metric_distance

Array = jax.Array


def assign_pois(env: RoverEnv, state: RoverState, params: RoverParams) -> Array:
    """Greedy assignment ``(N,) int32``: rover by rover, the unclaimed POI of highest V / δ.

    Once every POI is claimed, the remaining rovers share the best POIs again.
    """
    diff = state.poi_positions[None, :, :] - state.positions[:, None, :]
    d2 = jnp.sum(diff * diff, axis=-1)  # (N, M)
    score = state.poi_values[None, :] / metric_distance(d2, params.delta_min, env.distance_metric)

    def pick(claimed: Array, i: Array) -> tuple[Array, Array]:
        free = jnp.where(jnp.all(claimed), jnp.zeros_like(claimed), claimed)
        j = jnp.argmax(jnp.where(free, -jnp.inf, score[i]))
        return claimed.at[j].set(True), j

    _, targets = jax.lax.scan(pick, jnp.zeros((env.n_pois,), bool), jnp.arange(env.num_agents))
    return targets.astype(jnp.int32)


def heuristic_policy(env: RoverEnv, state: RoverState, params: RoverParams) -> Array:
    """Actions ``(N, 2)`` driving each rover straight at its assigned POI (stopping on it)."""
    targets = assign_pois(env, state, params)
    delta = state.poi_positions[targets] - state.positions  # (N, 2)
    cos, sin = jnp.cos(state.headings), jnp.sin(state.headings)
    forward = cos * delta[:, 0] + sin * delta[:, 1]
    lateral = -sin * delta[:, 0] + cos * delta[:, 1]
    distance = jnp.sqrt(forward**2 + lateral**2)
    norm = jnp.maximum(jnp.maximum(jnp.abs(forward), jnp.abs(lateral)), 1e-9)
    # a unit action (largest component 1) along the target direction; on arrival the exact
    # displacement (lateral, forward) / step_scale, so that the rover stops on the POI
    scale = jnp.where(distance > 0, jnp.minimum(1.0 / norm, 1.0 / params.step_scale), 0.0)
    return jnp.clip(jnp.stack([lateral * scale, forward * scale], axis=-1), -1.0, 1.0)


def random_policy(env: RoverEnv, key: Array) -> Array:
    """Uniform random actions ``(N, 2)`` in ``[−1, 1]²``."""
    return jax.random.uniform(key, (env.num_agents, 2), minval=-1.0, maxval=1.0)

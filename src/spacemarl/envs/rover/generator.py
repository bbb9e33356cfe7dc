"""Start states of the rover domain: rover poses, failures and (for random layouts) POIs."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.core.faults import sample_faults

Array = jax.Array


def sample_start(
    key: Array, params: Any, n_rovers: int, n_pois: int, max_steps: int, poi_layout: str
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Sample an episode's start.

    Rovers are uniform in the start disc (``params.start_radius`` around
    ``(start_x, start_y)``) with uniform headings; their faults (dead from the start, failure
    at a uniform step in 1..T) come from :func:`spacemarl.core.faults.sample_faults`. POIs are
    the params' fixed layout or, for ``random``, uniform over the world with values uniform in
    ``[poi_value_low, poi_value_high]``.

    Returns:
        positions ``(N, 2)``, headings ``(N,)``, alive ``(N,) bool``, fail_step ``(N,) int32``
        (T + 1 for a rover that never fails), poi_positions ``(M, 2)``, poi_values ``(M,)``.
    """
    # slots 4 and 5 fed the fault draws before they moved to core.faults (which splits its own
    # key); they stay so that every other draw keeps its key
    k_r, k_a, k_h, k_faults, _, _, k_poi, k_val = jax.random.split(key, 8)
    radius = params.start_radius * jnp.sqrt(jax.random.uniform(k_r, (n_rovers,)))
    angle = jax.random.uniform(k_a, (n_rovers,), minval=0.0, maxval=2 * jnp.pi)
    centre = jnp.stack([params.start_x, params.start_y]).astype(jnp.float32)
    positions = centre + jnp.stack([radius * jnp.cos(angle), radius * jnp.sin(angle)], -1)
    upper = jnp.stack([params.world_width, params.world_height])
    positions = jnp.clip(positions, 0.0, upper).astype(jnp.float32)
    headings = jax.random.uniform(k_h, (n_rovers,), minval=-jnp.pi, maxval=jnp.pi)
    alive, fail_step = sample_faults(k_faults, params, n_rovers, max_steps)
    if poi_layout == "random":
        poi_positions = jax.random.uniform(k_poi, (n_pois, 2)) * upper
        poi_values = jax.random.uniform(
            k_val, (n_pois,), minval=params.poi_value_low, maxval=params.poi_value_high
        )
    else:
        poi_positions = jnp.asarray(params.poi_positions, jnp.float32)
        poi_values = jnp.asarray(params.poi_values, jnp.float32)
    return (
        positions,
        headings.astype(jnp.float32),
        alive,
        fail_step,
        poi_positions.astype(jnp.float32),
        poi_values.astype(jnp.float32),
    )

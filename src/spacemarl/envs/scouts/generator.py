"""Start states of the scouts: the resource field and the satellite prior (SPEC §3).

A cluster's centre is uniform in the disc of radius ``cluster_spread`` around the map centre.
Its shape is a sum of ``3..5`` anisotropic Gaussian lobes: lobe centres uniform in the disc of
radius ``D / 4`` around the cluster centre, per-axis standard deviations ``D / 6 × U(0.6, 1.4)``
rotated by a uniform angle, weights ``U(0.5, 1)``, where ``D = 4 × cluster_size`` is the mean
diameter in cells. The lobes are summed in log space, so even a cluster much smaller than a
cell keeps its peak cell; the cluster is then scaled to its peak (a peak value ``U(0.5, 1)``
per cluster) and cut to 0 below :data:`CUT` of the peak. Clusters add where they overlap.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array

MAX_LOBES = 5
MIN_LOBES = 3
CUT = 0.05  # concentration below 5 % of a cluster's peak is 0


def disc_points(u_radius: Array, u_angle: Array, radius: Any, centre: Any) -> Array:
    """``(…, 2) float32`` points uniform in the disc of ``radius`` around ``centre (2,)``,
    from uniform draws ``u_radius`` and ``u_angle`` in ``[0, 1)`` (of the same shape ``…``)."""
    r = radius * jnp.sqrt(u_radius)
    angle = 2 * jnp.pi * u_angle
    offset = r[..., None] * jnp.stack([jnp.cos(angle), jnp.sin(angle)], -1)
    return (jnp.asarray(centre) + offset).astype(jnp.float32)


def uniform_disc(key: Array, n: int, radius: Any, centre: Any) -> Array:
    """``(n, 2) float32`` points uniform in the disc of ``radius`` around ``centre (2,)``."""
    u = jax.random.uniform(key, (2, n))
    return disc_points(u[0], u[1], radius, centre)


def cell_centres(grid_size: int) -> np.ndarray:
    """``(G·G, 2) float32`` cell centres ``(i + ½, j + ½)`` in the flat order of a ``[x, y]``
    grid."""
    g = np.arange(grid_size, dtype=np.float32) + 0.5
    return np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)


def cluster_field(
    centres: Array,
    lobe_offsets: Array,
    lobe_sigmas: Array,
    lobe_angles: Array,
    lobe_weights: Array,
    peaks: Array,
    grid_size: int,
) -> Array:
    """``(C, G, G) float32`` each cluster's concentration from its lobes.

    Args:
        centres: ``(C, 2)`` cluster centres.
        lobe_offsets: ``(C, L, 2)`` lobe centres relative to the cluster centre.
        lobe_sigmas: ``(C, L, 2)`` standard deviations along the lobe's own axes (> 0).
        lobe_angles: ``(C, L)`` rotation of each lobe's first axis, radians.
        lobe_weights: ``(C, L)`` lobe weights (0 switches a lobe off).
        peaks: ``(C,)`` each cluster's peak concentration.
        grid_size: G.
    """
    cells = jnp.asarray(cell_centres(grid_size))  # (P, 2)
    rel = cells[None, None] - (centres[:, None] + lobe_offsets)[:, :, None]  # (C, L, P, 2)
    cos, sin = jnp.cos(lobe_angles)[..., None], jnp.sin(lobe_angles)[..., None]
    u = rel[..., 0] * cos + rel[..., 1] * sin
    v = -rel[..., 0] * sin + rel[..., 1] * cos
    q = (u / lobe_sigmas[..., 0:1]) ** 2 + (v / lobe_sigmas[..., 1:2]) ** 2  # (C, L, P)
    log_w = jnp.where(lobe_weights > 0, jnp.log(jnp.maximum(lobe_weights, 1e-30)), -jnp.inf)
    e = log_w[..., None] - 0.5 * q  # (C, L, P) log of each lobe's value
    # shift each cluster by its largest lobe value before exp: the peak cell then sums to at
    # least 1 (no underflow, even for a lobe far narrower than a cell)
    shift = jnp.max(e, axis=(1, 2), keepdims=True)
    total = jnp.sum(jnp.exp(e - shift), axis=1)  # (C, P)
    rel_c = total / jnp.max(total, axis=-1, keepdims=True)  # peak cell: 1
    rel_c = jnp.where(rel_c >= CUT, rel_c, 0.0)
    return (peaks[:, None] * rel_c).reshape(-1, grid_size, grid_size).astype(jnp.float32)


def sample_field(key: Array, params: Any, n_clusters: int, grid_size: int) -> tuple[Array, Array]:
    """Draw the resource field.

    Args:
        key: PRNG key.
        params: :class:`~spacemarl.envs.scouts.env.ScoutsParams` (``cluster_size``,
            ``cluster_spread``).
        n_clusters: real clusters C.
        grid_size: G.

    Returns:
        ``(concentration (G, G) float32 indexed [x, y], centres (C, 2) float32)``.
    """
    # one draw for every number of the field (one random kernel compiles much faster than
    # seven): per cluster, columns [centre r, centre angle, lobe count, peak], then per lobe
    # [offset r, offset angle, sigma u, sigma v, angle, weight]
    c, lobes = n_clusters, MAX_LOBES
    u = jax.random.uniform(key, (c, 4 + 6 * lobes))
    per_lobe = u[:, 4:].reshape(c, lobes, 6)
    half = grid_size / 2
    centres = disc_points(u[:, 0], u[:, 1], params.cluster_spread, jnp.array([half, half]))
    diameter = 4.0 * params.cluster_size
    n_lobes = MIN_LOBES + jnp.floor(u[:, 2] * (MAX_LOBES - MIN_LOBES + 1))
    peaks = 0.5 + 0.5 * u[:, 3]
    offsets = disc_points(per_lobe[..., 0], per_lobe[..., 1], diameter / 4, jnp.zeros(2))
    sigmas = diameter / 6 * (0.6 + 0.8 * per_lobe[..., 2:4])
    angles = jnp.pi * per_lobe[..., 4]
    weights = 0.5 + 0.5 * per_lobe[..., 5]
    weights = jnp.where(jnp.arange(lobes)[None] < n_lobes[:, None], weights, 0.0)
    fields = cluster_field(centres, offsets, sigmas, angles, weights, peaks, grid_size)
    return jnp.sum(fields, axis=0), centres


def sample_prior(
    key: Array, centres: Array, params: Any, n_fake: int, grid_size: int
) -> tuple[Array, Array]:
    """Draw the satellite prior: the real centres with position noise, then fake groups.

    Args:
        key: PRNG key.
        centres: ``(C, 2)`` the real cluster centres.
        params: ``ScoutsParams`` (``prior_noise``, ``cluster_spread``).
        n_fake: fake groups F, drawn as real centres are (uniform in the spread disc).
        grid_size: G.

    Returns:
        ``(suspected (C + F, 2) float32, real (C + F,) bool)``, real sites first; positions are
        clipped to the map.
    """
    k_noise, k_fake = jax.random.split(key)
    noisy = centres + params.prior_noise * jax.random.normal(k_noise, centres.shape)
    half = grid_size / 2
    fake = uniform_disc(k_fake, n_fake, params.cluster_spread, jnp.array([half, half]))
    suspected = jnp.clip(jnp.concatenate([noisy, fake]), 0.0, grid_size - 1e-3)
    real = jnp.arange(centres.shape[0] + n_fake) < centres.shape[0]
    return suspected.astype(jnp.float32), real

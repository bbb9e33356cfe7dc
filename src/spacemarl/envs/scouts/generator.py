"""Start states of the scouts: the resource field and the satellite prior (SPEC §3).

A cluster's centre is uniform in the disc of radius ``cluster_spread`` around the map centre.
Its shape is a sum of ``3..5`` anisotropic Gaussian lobes: lobe centres uniform in the disc of
radius ``D / 4`` around the cluster centre, per-axis standard deviations ``D / 6 × U(0.6, 1.4)``
rotated by a uniform angle, weights ``U(0.5, 1)``, where ``D = 4 × cluster_size`` is the mean
diameter in cells. The lobes are summed in log space, so even a cluster much smaller than a
cell keeps its peak cell; the cluster is then scaled to its peak (a peak value ``U(0.5, 1)``
per cluster) and cut to 0 below :data:`CUT` of the peak. Clusters add where they overlap.

Only the cells near a cluster can lie above its cut, so each cluster is evaluated on a square
window of ``field_window(max_size)`` cells around its centre (:func:`cluster_reach` bounds how far
from the centre a cell above the cut can be) instead of on the whole grid: the values are
exactly those of the whole-grid evaluation, at a fraction of the cost (the auto-reset draws a
field on every step of every environment).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

Array = jax.Array

MAX_LOBES = 5
MIN_LOBES = 3
CUT = 0.05  # concentration below 5 % of a cluster's peak is 0
# lobe shape bounds (sample_field): offsets within D / 4, sigmas D / 6 × [0.6, 1.4]
OFFSET_FRACTION = 1 / 4
SIGMA_FRACTION = (1 / 6 * 0.6, 1 / 6 * 1.4)


def cluster_reach(max_size: float) -> float:
    """How far (in cells, per axis) from its centre a cluster of size ≤ ``max_size`` can have a
    cell above its cut.

    With ``D = 4 × size``, a lobe ``l`` centred at ``m_l`` (within ``D / 4`` of the cluster
    centre ``c``) has ``q_l(p) ≥ |p − m_l|² / σ_max²`` and, at the cell ``p_c`` nearest ``c``
    (within ``√½`` of it: ``c`` lies on the map), ``q_l(p_c) ≤ (D / 4 + √½)² / σ_min²``. A cell
    ``p`` is above the cut only if some lobe has ``w_l e^{−q_l(p)/2} ≥ (CUT / L) w_l
    e^{−q_l(p_c)/2}`` (else the ``L ≤ 5`` lobes sum to less than ``CUT`` × the cluster's peak,
    which is at least each lobe's value at ``p_c``), i.e. ``q_l(p) ≤ 2 ln(L / CUT) +
    q_l(p_c)``. So ``|p − c| ≤ D / 4 + σ_max √(2 ln(L / CUT) + (D / 4 + √½)² / σ_min²)``,
    increasing in the size; 0.01 is added against rounding.
    """
    diameter = 4.0 * max_size
    offset = OFFSET_FRACTION * diameter
    sigma_min, sigma_max = (f * diameter for f in SIGMA_FRACTION)
    q_near = (offset + math.sqrt(0.5)) ** 2 / sigma_min**2
    return offset + sigma_max * math.sqrt(2 * math.log(MAX_LOBES / CUT) + q_near) + 0.01


def field_window(max_size: float) -> int:
    """Side in cells of the window that holds every cell of a cluster of size ≤ ``max_size``
    above its cut: the cells whose centre lies within :func:`cluster_reach` per axis."""
    return math.floor(2 * cluster_reach(max_size)) + 1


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
    max_size: float | None = None,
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
        max_size: the largest cluster size the lobes may come from (their shapes must follow
            :func:`sample_field`'s bounds): each cluster is then evaluated on a window of
            :func:`field_window` cells around its centre, every other cell being below its cut.
            ``None`` (or a window as large as the map): every cell is evaluated.
    """
    g = grid_size
    window = g if max_size is None else min(field_window(max_size), g)
    if max_size is not None and window < g:
        # the window's first cell: the lowest cell whose centre is within reach of the centre
        # (moved back inside the map; the window then still holds every cell within reach)
        reach = cluster_reach(max_size)
        origin = jnp.clip(jnp.ceil(centres - reach - 0.5).astype(jnp.int32), 0, g - window)
        offsets = jnp.arange(window, dtype=jnp.int32)
        axes = (origin[:, :, None] + offsets).astype(jnp.float32) + 0.5  # (C, 2, W)
        xs = jnp.broadcast_to(axes[:, 0, :, None], (centres.shape[0], window, window))
        ys = jnp.broadcast_to(axes[:, 1, None, :], (centres.shape[0], window, window))
        cells = jnp.stack([xs, ys], -1).reshape(centres.shape[0], 1, -1, 2)  # (C, 1, W², 2)
    else:
        origin = jnp.zeros((centres.shape[0], 2), jnp.int32)
        cells = jnp.asarray(cell_centres(g))[None, None]  # (1, 1, P, 2)
    values = _lobe_sum(cells, centres, lobe_offsets, lobe_sigmas, lobe_angles, lobe_weights)
    values = (peaks[:, None] * values).reshape(-1, window, window).astype(jnp.float32)
    if window == g:
        return values

    def place(block: Array, start: Array) -> Array:
        return lax.dynamic_update_slice(jnp.zeros((g, g), jnp.float32), block, (start[0], start[1]))

    return jax.vmap(place)(values, origin)


def _lobe_sum(
    cells: Array,
    centres: Array,
    lobe_offsets: Array,
    lobe_sigmas: Array,
    lobe_angles: Array,
    lobe_weights: Array,
) -> Array:
    """``(C, P)`` each cluster's value relative to its peak, cut, at ``cells (C or 1, 1, P, 2)``
    (the peak cell must be among them)."""
    rel = cells - (centres[:, None] + lobe_offsets)[:, :, None]  # (C, L, P, 2)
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
    return jnp.where(rel_c >= CUT, rel_c, 0.0)


def sample_field(
    key: Array, params: Any, n_clusters: int, grid_size: int, max_size: float | None = None
) -> tuple[Array, Array]:
    """Draw the resource field.

    Args:
        key: PRNG key.
        params: :class:`~spacemarl.envs.scouts.env.ScoutsParams` (``cluster_size``,
            ``cluster_spread``).
        n_clusters: real clusters C.
        grid_size: G.
        max_size: a bound on ``params.cluster_size`` (known when the program is built): the
            clusters are then evaluated on windows (:func:`cluster_field`); the same values.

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
    fields = cluster_field(centres, offsets, sigmas, angles, weights, peaks, grid_size, max_size)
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

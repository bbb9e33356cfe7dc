"""Start states and target (re)population of the Earth-observation constellation (seed 001).

Targets live on a flat array of orbit cells ``(n_segments · L,)``; cell ``c`` is position
``c mod L`` of segment ``c // L``. Coverage is kept per segment: each segment holds between
``min_coverage · L`` and ``max_coverage · L`` targets, never inside the ground-station window.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.core.faults import sample_faults

Array = jax.Array

NEVER = jnp.iinfo(jnp.int32).max  # expiry step of a target that never expires
ALL_SENSORS = 255  # a satellite bitmask holding every sensor type (8 at most)


def station_cells(params: Any, n_segments: int, segment_length: int) -> Array:
    """``(n_segments · L,) bool``: the cells inside the ground-station window.

    The window is ``gs_window`` positions of segment ``gs_segment`` centred on ``gs_offset``
    (offsets ``gs_offset − gs_window // 2`` up to, not including, ``+ gs_window``).
    """
    cell = jnp.arange(n_segments * segment_length)
    lo = params.gs_offset - params.gs_window // 2
    offset = cell % segment_length
    return (
        (cell // segment_length == params.gs_segment)
        & (offset >= lo)
        & (offset < lo + params.gs_window)
    )


def coverage_counts(params: Any, eligible: Array, segment_length: int) -> tuple[Array, Array]:
    """Lowest and highest target count per segment, ``(n_segments,) int32`` each.

    ``ceil(min_coverage · L)`` and ``floor(max_coverage · L)``, both capped by the number of
    eligible cells of the segment (``eligible: (n_segments, L) bool``).
    """
    room = jnp.sum(eligible, axis=-1).astype(jnp.int32)
    low = jnp.ceil(params.min_coverage * segment_length - 1e-6).astype(jnp.int32)
    high = jnp.floor(params.max_coverage * segment_length + 1e-6).astype(jnp.int32)
    high = jnp.maximum(high, low)
    return jnp.minimum(low, room), jnp.minimum(high, room)


def draw_attributes(key: Array, params: Any, n_cells: int, time: Array) -> tuple[Array, ...]:
    """Attributes of targets appearing at step ``time`` on every cell (the caller keeps the new).

    Returns ``cost (C,) int32`` (uniform in ``[image_cost, image_cost_max]``), ``priority (C,)
    float32`` (uniform in ``[1, priority_high]``), ``sensor (C,) int32`` (uniform in
    ``[0, sensor_types)``) and ``expiry (C,) int32`` (``time + target_lifetime``, or never when
    the lifetime is 0). One uniform draw ``(3, C)`` feeds all three, made only when one of
    these knobs is on.
    """
    knobs = (
        (params.image_cost_max > params.image_cost)
        | (params.priority_high > 1.0)
        | (params.sensor_types > 1)
    )
    # u = 0 gives exactly the defaults; the draw runs only when a knob is on
    u = jax.lax.cond(
        knobs,
        lambda: jax.random.uniform(key, (3, n_cells)),
        lambda: jnp.zeros((3, n_cells), jnp.float32),
    )
    span = params.image_cost_max - params.image_cost + 1
    cost = params.image_cost + jnp.minimum(jnp.floor(u[0] * span), span - 1)
    priority = 1.0 + u[1] * (params.priority_high - 1.0)
    types = params.sensor_types
    sensor = jnp.minimum(jnp.floor(u[2] * types), types - 1)
    lifetime = jnp.asarray(params.target_lifetime, jnp.int32)
    expiry = jnp.where(lifetime > 0, time + lifetime, NEVER)
    return (
        cost.astype(jnp.int32),
        priority.astype(jnp.float32),
        sensor.astype(jnp.int32),
        jnp.full((n_cells,), expiry, jnp.int32),
    )


def fill_targets(
    key: Array, targets: Array, eligible: Array, wanted: Array, refill: Array
) -> Array:
    """Add targets at random empty eligible cells until each refilled segment holds ``wanted``.

    Args:
        key: PRNG key.
        targets: ``(n_segments, L) bool`` current targets.
        eligible: ``(n_segments, L) bool`` cells that may hold a target.
        wanted: ``(n_segments,) int32`` target count after filling (at least the current one).
        refill: ``(n_segments,) bool`` segments to fill; the others are returned unchanged.

    Returns:
        ``(n_segments, L) bool``: existing targets are kept, new ones are the empty eligible
        cells of lowest random score.
    """
    length = targets.shape[-1]
    # integer scores, unique thanks to the cell index in the low bits (an int sort is much
    # cheaper than a float sort on CPU); existing targets rank first, ineligible cells last
    shift = max(1, (length - 1).bit_length())
    bits = jax.random.bits(key, targets.shape, jnp.uint32) >> (shift + 1)
    score = ((bits << shift) | jnp.arange(length, dtype=jnp.uint32)).astype(jnp.int32)
    score = jnp.where(targets, -1, jnp.where(eligible, score, jnp.iinfo(jnp.int32).max))
    ordered = jnp.sort(score, axis=-1)
    index = jnp.clip(wanted - 1, 0, length - 1)
    threshold = jnp.take_along_axis(ordered, index[:, None], axis=-1)
    filled = (score <= threshold) & eligible & (wanted[:, None] > 0)
    return jnp.where(refill[:, None], filled | targets, targets)


def sample_start(
    key: Array,
    params: Any,
    n_satellites: int,
    n_segments: int,
    segment_length: int,
    max_steps: int,
) -> dict[str, Array]:
    """Sample an episode's start.

    Satellite ``i`` starts at position 0 of segment ``i`` (both layouts), with empty memory. Each
    segment gets a target count uniform in its coverage range, placed uniformly on the cells
    outside the ground-station window. The satellites' faults (dead from the start, failure at a
    uniform step in ``1..max_steps``) come from :func:`spacemarl.core.faults.sample_faults`.

    Returns:
        A dict of the state's fields: ``position (N,) int32``, ``stored (N,) int32``,
        ``targets (C,) bool``, ``target_cost``/``target_sensor``/``target_expiry (C,) int32``,
        ``target_priority (C,) float32``, ``alive (N,) bool``, ``fail_step (N,) int32``.
    """
    # slots 4 and 5 fed the fault draws before they moved to core.faults (which splits its own
    # key); they stay so that every other draw keeps its key
    k_count, k_place, k_attr, k_faults, _, _ = jax.random.split(key, 6)
    shape = (n_segments, segment_length)
    eligible = ~station_cells(params, n_segments, segment_length).reshape(shape)
    low, high = coverage_counts(params, eligible, segment_length)
    wanted = jax.random.randint(k_count, (n_segments,), low, high + 1)
    targets = fill_targets(
        k_place, jnp.zeros(shape, bool), eligible, wanted, jnp.ones((n_segments,), bool)
    )
    cost, priority, sensor, expiry = draw_attributes(
        k_attr, params, n_segments * segment_length, jnp.int32(0)
    )
    faults = sample_faults(k_faults, params, n_satellites, max_steps)
    return {
        "position": (jnp.arange(n_satellites) * segment_length).astype(jnp.int32),
        "stored": jnp.zeros((n_satellites,), jnp.int32),
        "targets": targets.reshape(-1),
        "target_cost": cost,
        "target_priority": priority,
        "target_sensor": sensor,
        "target_expiry": expiry,
        "alive": faults.alive,
        "fail_step": faults.fail_step,
    }

"""A fixed-size circular replay buffer as a pytree, and the memory estimate that guards it.

The buffer holds any pytree of items; every leaf has a leading ``capacity`` axis. ``add`` writes
a batch of items at the write position, wrapping around; ``sample`` draws uniformly from the
items written so far. Both are pure and jittable, so the buffer lives inside the training state
(and therefore inside checkpoints).
"""

from __future__ import annotations

import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

Array = jax.Array


@struct.dataclass
class ReplayBuffer:
    """Circular storage of items.

    Attributes:
        data: pytree whose leaves are ``(capacity, …)``.
        position: ``() int32`` the next slot to write.
        size: ``() int32`` items stored (≤ capacity).
    """

    data: Any
    position: Array
    size: Array

    @property
    def capacity(self) -> int:
        """Number of slots (static: the leading axis of the leaves)."""
        return int(jax.tree_util.tree_leaves(self.data)[0].shape[0])


def buffer_capacity(capacity: int, total_items: int) -> int:
    """Slots to allocate: ``min(capacity, total_items)`` (a run never needs more than it adds)."""
    return max(1, min(int(capacity), int(total_items)))


def replay_init(example: Any, capacity: int) -> ReplayBuffer:
    """An empty buffer for items shaped like ``example`` (one item, no leading axis)."""
    if capacity < 1:
        raise ValueError(f"replay_init: capacity = {capacity} must be ≥ 1")
    data = jax.tree_util.tree_map(
        lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype), example
    )
    return ReplayBuffer(data=data, position=jnp.int32(0), size=jnp.int32(0))


def replay_add(buffer: ReplayBuffer, items: Any) -> ReplayBuffer:
    """Write ``items`` (leaves ``(B, …)``, ``B ≤ capacity``) at the write position, wrapping."""
    batch = int(jax.tree_util.tree_leaves(items)[0].shape[0])
    capacity = buffer.capacity
    if batch > capacity:
        raise ValueError(f"replay_add: {batch} items do not fit a buffer of {capacity}")
    slots = (buffer.position + jnp.arange(batch, dtype=jnp.int32)) % capacity
    data = jax.tree_util.tree_map(lambda d, x: d.at[slots].set(x), buffer.data, items)
    return ReplayBuffer(
        data=data,
        position=(buffer.position + batch) % capacity,
        size=jnp.minimum(buffer.size + batch, capacity),
    )


def replay_sample(buffer: ReplayBuffer, key: Array, batch_size: int) -> Any:
    """``batch_size`` items drawn uniformly with replacement from the stored ones.

    Returns the pytree of ``data`` with leaves ``(batch_size, …)``. An empty buffer returns
    slot 0 (zeros); callers sample only once enough items are stored.
    """
    high = jnp.maximum(buffer.size, 1)
    idx = jax.random.randint(key, (batch_size,), 0, high, dtype=jnp.int32)
    return jax.tree_util.tree_map(lambda d: d[idx], buffer.data)


def memory_bytes(example: Any, capacity: int) -> int:
    """Bytes that a buffer of ``capacity`` items shaped like ``example`` occupies."""
    per_item = sum(
        int(np.prod(jnp.shape(x), dtype=np.int64)) * jnp.asarray(x).dtype.itemsize
        for x in jax.tree_util.tree_leaves(example)
    )
    return per_item * int(capacity)


def available_memory_bytes() -> int:
    """Memory a run may use: the default device's limit if it reports one, else physical RAM."""
    try:
        stats = jax.devices()[0].memory_stats()
    except Exception:  # backends without memory statistics
        stats = None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"])
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def format_bytes(n: float) -> str:
    """``n`` bytes as a short human-readable figure (``1.5 GiB``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} TiB"


def check_memory(required: int, what: str, available: int | None = None) -> None:
    """Raise ``MemoryError`` with both figures if ``required`` bytes exceed ``available``.

    ``available`` defaults to :func:`available_memory_bytes`. Call it before compiling.
    """
    limit = available_memory_bytes() if available is None else int(available)
    if required > limit:
        raise MemoryError(
            f"{what} needs about {format_bytes(required)} but only {format_bytes(limit)} is "
            "available; lower the buffer capacity, the number of environments or the seeds"
        )


# -- sequence replay -----------------------------------------------------------------------------
# A sequence buffer is a :class:`ReplayBuffer` whose rows are time steps of ``E`` environments
# stepped in lockstep: leaves ``(capacity, E, …)``, written with :func:`replay_add` from a
# collector's time-major rollout ``(T, E, …)``. Consecutive rows are consecutive steps of each
# environment, so a window of rows is a sequence (episode ends inside it are marked by the
# stored ``done`` flags; a recurrent learner resets its hidden state there).


def sequence_starts(buffer: ReplayBuffer, length: int) -> Array:
    """``()`` int32: how many windows of ``length`` consecutive stored rows exist (0 while
    fewer than ``length`` rows are stored)."""
    return jnp.maximum(buffer.size - length + 1, 0)


def sequence_sample(
    buffer: ReplayBuffer, key: Array, batch_size: int, length: int
) -> tuple[Any, Array]:
    """``batch_size`` windows of ``length`` consecutive steps of one environment each.

    A window's start is drawn uniformly among the rows whose ``length``-long continuation lies
    within the stored rows in time order (it never wraps past the write position, where the
    newest row follows the oldest), and its environment uniformly among the ``E``.

    Returns:
        The windows, leaves ``(batch_size, length, …)`` (the environment axis dropped), and
        ``(batch_size, 2) int32`` the ``(start row in time order, environment)`` of each. With
        fewer than ``length`` rows stored every window starts at the oldest row (callers sample
        only once enough are stored).
    """
    if length < 1 or length > buffer.capacity:
        raise ValueError(
            f"sequence_sample: length = {length} must be in [1, capacity = {buffer.capacity}]"
        )
    leaves = jax.tree_util.tree_leaves(buffer.data)
    if not leaves or leaves[0].ndim < 2:
        raise ValueError("sequence_sample: the buffer's leaves must be (capacity, E, …)")
    num_envs = int(leaves[0].shape[1])
    k_start, k_env = jax.random.split(key)
    starts = jax.random.randint(
        k_start, (batch_size,), 0, jnp.maximum(sequence_starts(buffer, length), 1), jnp.int32
    )
    envs = jax.random.randint(k_env, (batch_size,), 0, num_envs, jnp.int32)
    capacity = buffer.capacity
    oldest = jnp.where(buffer.size < capacity, 0, buffer.position)
    rows = (oldest + starts[:, None] + jnp.arange(length, dtype=jnp.int32)[None, :]) % capacity
    windows = jax.tree_util.tree_map(lambda d: d[rows, envs[:, None]], buffer.data)
    return windows, jnp.stack([starts, envs], axis=-1)

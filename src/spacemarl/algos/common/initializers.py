"""Weight initialisers that never call LAPACK (safe under ``vmap`` on any CPU).

:func:`orthogonal` is the orthogonal initialiser of Saxe et al. (the PPO/MAPPO habit), the same
distribution as ``jax.nn.initializers.orthogonal``, computed by Gram–Schmidt with one
re-orthogonalisation pass in plain JAX instead of ``jnp.linalg.qr``.

Why not ``jnp.linalg.qr``: under ``vmap`` (seeds, agents) it becomes jaxlib's batched LAPACK
QR kernel, which splits its batch over XLA's intra-op CPU thread pool and blocks the calling
pool thread until the parts finish. When as many QR kernels run at once as the pool has threads
— two independent weight matrices on a 2-core machine — every pool thread waits for work that
no thread is left to run, and the process hangs at 0 % CPU (seen with jaxlib 0.10.2: the
MAPPO / MA-POCA / MADDPG inits of several seeds on EOS never returned). Gram–Schmidt is
matrix–vector products only, so it runs wherever a matmul does.

Gram–Schmidt gives the QR factor whose ``R`` has a positive diagonal, which is exactly what
the sign correction of ``jax.nn.initializers.orthogonal`` makes of Householder's ``Q``: the two
agree to float rounding for the same key (tested).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp

Array = jax.Array


def orthonormal_columns(a: Array) -> Array:
    """``(n, m)`` with ``n ≥ m``: the ``Q`` of ``a = QR`` with ``diag(R) > 0`` (``Qᵀ Q = I``).

    Classical Gram–Schmidt, each column projected out twice ("twice is enough"), so the
    columns are orthonormal to float precision for the well-conditioned Gaussian matrices an
    initialiser draws.
    """
    n, m = a.shape
    if n < m:
        raise ValueError(f"orthonormal_columns needs rows ≥ columns, got shape {a.shape}")
    columns = jnp.arange(m)

    def body(j: Array, q: Array) -> Array:
        v = a[:, j]
        earlier = (columns < j).astype(a.dtype)  # the columns already made orthonormal
        for _ in range(2):
            v = v - q @ ((q.T @ v) * earlier)
        return q.at[:, j].set(v / jnp.linalg.norm(v))

    return jax.lax.fori_loop(0, m, body, jnp.zeros_like(a))


def orthogonal(scale: float = 1.0, column_axis: int = -1) -> Any:
    """An orthogonal initialiser ``init(key, shape, dtype) -> Array`` (flax's signature).

    The same draw and layout as ``jax.nn.initializers.orthogonal(scale, column_axis)``: a
    standard-normal ``(max(r, c), min(r, c))`` matrix (``c = shape[column_axis]``, ``r`` the
    product of the other dimensions), its orthonormal factor (transposed when ``r < c``), laid
    out with the columns on ``column_axis``, times ``scale``.
    """

    def init(key: Array, shape: Sequence[int], dtype: Any = jnp.float32) -> Array:
        shape = tuple(int(d) for d in shape)
        if len(shape) < 2:
            raise ValueError(f"orthogonal initialiser needs at least 2 dimensions, got {shape}")
        if 0 in shape:
            return jnp.zeros(shape, dtype)
        axis = column_axis % len(shape)
        n_cols = shape[axis]
        n_rows = math.prod(shape) // n_cols
        z = jax.random.normal(key, (max(n_rows, n_cols), min(n_rows, n_cols)), dtype)
        q = orthonormal_columns(z)
        if n_rows < n_cols:
            q = q.T
        rest = tuple(d for i, d in enumerate(shape) if i != axis)
        q = jnp.moveaxis(jnp.reshape(q, (*rest, n_cols)), -1, axis)
        return jnp.asarray(scale, dtype) * q

    return init

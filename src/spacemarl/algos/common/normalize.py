"""Running mean / variance statistics (value and observation normalisation) and masked
standardisation (advantages over alive agents).

:class:`RunningMeanStd` keeps the mean, the population variance and the (weighted) count of
everything it has seen. A batch is merged with the parallel form of Welford's algorithm (Chan,
Golub & LeVeque 1979): for two sets with counts ``n_a``, ``n_b``, means ``μ_a``, ``μ_b`` and
variances ``σ²_a``, ``σ²_b``, with ``δ = μ_b − μ_a`` and ``n = n_a + n_b``,

    μ  = μ_a + δ · n_b / n
    σ² = (n_a σ²_a + n_b σ²_b + δ² · n_a n_b / n) / n

which is exact (up to rounding) whatever the split, never subtracts two large sums, and for
``n_b = 1`` is Welford's one-sample update. The same merge combines statistics kept apart (per
seed, per device). MAPPO's value normalisation (Yu et al. 2022) regresses the critic on
normalised returns and denormalises its output; the ``mask`` of :meth:`RunningMeanStd.update`
leaves dead agents' steps out.

The count is ``float32``: past about 1.6e7 samples its increments round, which only perturbs the
relative weight of new batches by a part in 1e7.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array


def _weights(x: Array, mask: Array | None, event_ndim: int) -> Array:
    """``(batch dims…, 1…)`` float weights of the samples of ``x`` (1 without a mask)."""
    batch_shape = x.shape[: x.ndim - event_ndim]
    w = (
        jnp.ones(batch_shape, jnp.float32)
        if mask is None
        else jnp.broadcast_to(jnp.asarray(mask, jnp.float32), batch_shape)
    )
    return jnp.reshape(w, batch_shape + (1,) * event_ndim)


@struct.dataclass
class RunningMeanStd:
    """Mean and population variance of every sample seen, per feature.

    Attributes:
        mean: ``(*shape,) float32``.
        var: ``(*shape,) float32`` population variance (1 before any sample, so that
            :meth:`normalize` is the identity at first).
        count: ``() float32`` total weight seen (0 at first).
    """

    mean: Array
    var: Array
    count: Array

    @classmethod
    def create(cls, shape: tuple[int, ...] = ()) -> RunningMeanStd:
        """Empty statistics for samples of ``shape`` (``()`` for scalar values)."""
        return cls(
            mean=jnp.zeros(shape, jnp.float32),
            var=jnp.ones(shape, jnp.float32),
            count=jnp.float32(0.0),
        )

    @property
    def std(self) -> Array:
        """``(*shape,)`` standard deviation."""
        return jnp.sqrt(self.var)

    def merge(self, mean: Array, var: Array, count: Array) -> RunningMeanStd:
        """These statistics merged with another set's ``mean``, ``var`` (population) and
        ``count`` (parallel Welford; a set with count 0 changes nothing)."""
        total = self.count + count
        safe = jnp.maximum(total, 1e-12)
        delta = mean - self.mean
        new_mean = self.mean + delta * (count / safe)
        m2 = self.var * self.count + var * count + jnp.square(delta) * (self.count * count / safe)
        new_var = m2 / safe
        empty = total <= 0.0
        return dataclasses.replace(
            self,
            mean=jnp.where(empty, self.mean, new_mean),
            var=jnp.where(empty, self.var, new_var),
            count=total,
        )

    def combine(self, other: RunningMeanStd) -> RunningMeanStd:
        """Statistics of the union of the samples behind ``self`` and ``other``."""
        return self.merge(other.mean, other.var, other.count)

    def update(self, x: Array, mask: Array | None = None) -> RunningMeanStd:
        """Add the samples of ``x (…, *shape)``; every leading axis is a batch axis.

        ``mask`` (broadcastable to the batch axes by NumPy rules; bool or float weights) leaves
        out samples with weight 0 (dead agents); a batch of total weight 0 changes nothing.
        """
        event_ndim = self.mean.ndim
        if x.ndim < event_ndim or x.shape[x.ndim - event_ndim :] != self.mean.shape:
            raise ValueError(
                f"RunningMeanStd.update: samples of shape {x.shape} do not end in the "
                f"statistics' shape {self.mean.shape}"
            )
        x = jnp.asarray(x, jnp.float32)
        w = _weights(x, mask, event_ndim)
        axes = tuple(range(x.ndim - event_ndim))
        count = jnp.sum(w)
        safe = jnp.maximum(count, 1e-12)
        mean = jnp.sum(x * w, axis=axes) / safe
        var = jnp.sum(jnp.square(x - mean) * w, axis=axes) / safe
        return self.merge(mean, var, count)

    def normalize(self, x: Array, clip: float | None = None, eps: float = 1e-8) -> Array:
        """``(x − mean) / sqrt(var + eps)``, optionally clipped to ``[−clip, clip]``."""
        z = (x - self.mean) / jnp.sqrt(self.var + eps)
        return z if clip is None else jnp.clip(z, -clip, clip)

    def denormalize(self, z: Array, eps: float = 1e-8) -> Array:
        """The inverse of :meth:`normalize` (without clipping): ``z · sqrt(var + eps) + mean``."""
        return z * jnp.sqrt(self.var + eps) + self.mean


def masked_mean_std(x: Array, mask: Array | None = None) -> tuple[Array, Array]:
    """``()`` mean and population standard deviation of ``x`` over the entries ``mask``
    keeps (all if ``None``; an all-False mask gives 0 and 0)."""
    w = jnp.ones(x.shape, jnp.float32) if mask is None else jnp.broadcast_to(mask, x.shape)
    w = w.astype(jnp.float32)
    count = jnp.maximum(jnp.sum(w), 1.0)
    mean = jnp.sum(x * w) / count
    std = jnp.sqrt(jnp.sum(jnp.square(x - mean) * w) / count)
    return mean, std


def standardize(x: Array, mask: Array | None = None, eps: float = 1e-8) -> Array:
    """``(x − mean) / (std + eps)`` with the mean and std over the entries ``mask`` keeps
    (advantage normalisation that excludes dead agents)."""
    mean, std = masked_mean_std(x, mask)
    return (x - mean) / (std + eps)

"""Jittable action and observation specs: ``Discrete``, ``Box`` and ``MultiDiscrete``.

A spec describes one agent's value; stacked team arrays have shape ``(n_agents, *spec.shape)``.
``sample`` and ``contains`` are pure JAX (jit/vmap safe); ``validate`` runs on concrete values
and raises a ``ValueError`` that says what is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array
FLOAT32 = jnp.dtype(jnp.float32)


@dataclass(frozen=True)
class Discrete:
    """A choice in ``{0, …, n − 1}``; the value is an int32 scalar."""

    n: int

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of one value: ``()``."""
        return ()

    @property
    def dtype(self) -> jnp.dtype:
        """Dtype of one value: int32."""
        return jnp.dtype(jnp.int32)

    def sample(self, key: Array, mask: Array | None = None) -> Array:
        """Uniform sample; ``mask: (n,) bool`` restricts it to the allowed actions."""
        if mask is None:
            return jax.random.randint(key, (), 0, self.n, dtype=jnp.int32)
        logits = jnp.where(mask, 0.0, -jnp.inf)
        return jax.random.categorical(key, logits).astype(jnp.int32)

    def contains(self, x: Array) -> Array:
        """``() bool``: ``x`` is an integer scalar in range."""
        x = jnp.asarray(x)
        if x.shape != () or not jnp.issubdtype(x.dtype, jnp.integer):
            return jnp.asarray(False)
        return (x >= 0) & (x < self.n)

    def validate(self, x: object, name: str = "value") -> None:
        """Raise ``ValueError`` if ``x`` is not an integer in ``[0, n)``."""
        arr = np.asarray(x)
        if arr.shape != ():
            raise ValueError(f"{name}: expected a scalar action, got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{name}: expected an integer action, got dtype {arr.dtype}")
        if not 0 <= int(arr) < self.n:
            raise ValueError(f"{name}: action {int(arr)} is outside Discrete({self.n})")


@dataclass(frozen=True)
class MultiDiscrete:
    """A vector of independent choices, component ``c`` in ``{0, …, nvec[c] − 1}``."""

    nvec: tuple[int, ...]

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of one value: ``(len(nvec),)``."""
        return (len(self.nvec),)

    @property
    def dtype(self) -> jnp.dtype:
        """Dtype of one value: int32."""
        return jnp.dtype(jnp.int32)

    def sample(self, key: Array, mask: Array | None = None) -> Array:
        """Uniform sample of every component; ``(len(nvec),) int32``."""
        del mask
        nvec = jnp.asarray(self.nvec)
        return jnp.floor(jax.random.uniform(key, nvec.shape) * nvec).astype(jnp.int32)

    def contains(self, x: Array) -> Array:
        """``() bool``: ``x`` has the right shape, an integer dtype and every component in range."""
        x = jnp.asarray(x)
        if x.shape != self.shape or not jnp.issubdtype(x.dtype, jnp.integer):
            return jnp.asarray(False)
        return jnp.all((x >= 0) & (x < jnp.asarray(self.nvec)))

    def validate(self, x: object, name: str = "value") -> None:
        """Raise ``ValueError`` if ``x`` is not a valid vector of choices."""
        arr = np.asarray(x)
        if arr.shape != self.shape:
            raise ValueError(f"{name}: expected shape {self.shape}, got {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{name}: expected integers, got dtype {arr.dtype}")
        bad = (arr < 0) | (arr >= np.asarray(self.nvec))
        if bad.any():
            raise ValueError(
                f"{name}: components {np.flatnonzero(bad).tolist()} out of range {self.nvec}"
            )


@dataclass(frozen=True)
class Box:
    """A real vector in ``[low, high]`` element-wise (bounds may be ``±inf``)."""

    low: float
    high: float
    shape: tuple[int, ...]
    dtype: jnp.dtype = FLOAT32

    def sample(self, key: Array, mask: Array | None = None) -> Array:
        """Uniform sample for finite bounds, standard normal clipped to the bounds otherwise."""
        del mask
        if np.isfinite(self.low) and np.isfinite(self.high):
            return jax.random.uniform(key, self.shape, self.dtype, self.low, self.high)
        return jnp.clip(jax.random.normal(key, self.shape, self.dtype), self.low, self.high)

    def contains(self, x: Array) -> Array:
        """``() bool``: right shape, finite and inside the bounds."""
        x = jnp.asarray(x)
        if x.shape != self.shape:
            return jnp.asarray(False)
        return jnp.all(jnp.isfinite(x) & (x >= self.low) & (x <= self.high))

    def validate(self, x: object, name: str = "value") -> None:
        """Raise ``ValueError`` for a wrong shape or dtype, NaN/inf, or a value out of bounds."""
        arr = np.asarray(x)
        if arr.shape != self.shape:
            raise ValueError(f"{name}: expected shape {self.shape}, got {arr.shape}")
        if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{name}: expected a real-valued array, got dtype {arr.dtype}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains NaN or inf: {arr.tolist()}")
        if np.any(arr < self.low) or np.any(arr > self.high):
            raise ValueError(f"{name}: {arr.tolist()} is outside [{self.low}, {self.high}]")


Space = Discrete | MultiDiscrete | Box

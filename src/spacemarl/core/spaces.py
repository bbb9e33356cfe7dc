"""Jittable action and observation specs: ``Discrete``, ``Box`` and ``MultiDiscrete``, and the
entity layout of an observation (``ObservationEntities``).

A spec describes one agent's value; stacked team arrays have shape ``(num_agents, *spec.shape)``.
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


Bound = float | np.ndarray
"""A ``Box`` bound: one float for every entry, or a read-only array of the space's shape."""


def _as_bound(value: object, shape: tuple[int, ...], name: str) -> Bound:
    """``value`` as a float (scalar) or a read-only float64 array broadcast to ``shape``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"Box.{name} = {value!r} is not a real number or array") from err
    if np.any(np.isnan(arr)):
        raise ValueError(f"Box.{name} holds NaN: {arr.tolist()}")
    if arr.ndim == 0:
        return float(arr)
    try:
        full = np.array(np.broadcast_to(arr, shape))
    except ValueError as err:
        raise ValueError(
            f"Box.{name} has shape {arr.shape}, which does not broadcast to the space's shape "
            f"{shape}"
        ) from err
    full.flags.writeable = False  # the Box is frozen: so are its bounds
    return full


def _entries(index: np.ndarray) -> list[int] | list[tuple[int, ...]]:
    """Positions ``(k, ndim)`` as flat ints for 1-D spaces, tuples otherwise (for messages)."""
    if index.shape[1] == 1:
        return [int(i) for i in index[:, 0]]
    return [tuple(int(j) for j in i) for i in index]


@dataclass(frozen=True, eq=False)
class Box:
    """A real array of ``shape`` inside ``[low, high]`` element-wise (bounds may be ``±inf``).

    ``low`` and ``high`` are each a scalar (one bound for every entry) or an array that
    broadcasts to ``shape`` (per-dimension bounds, e.g. ``low=[0, -1]`` for ``shape=(2,)``).
    A scalar stays a ``float``; an array is stored broadcast to ``shape``, read-only. The bounds
    are checked when the space is built: no NaN, ``low <= high`` everywhere, ``low < inf`` and
    ``high > -inf``, shapes that broadcast; a bad bound raises ``ValueError`` naming it.
    """

    low: Bound
    high: Bound
    shape: tuple[int, ...]
    dtype: jnp.dtype = FLOAT32

    def __post_init__(self) -> None:
        shape = tuple(int(d) for d in self.shape)
        if any(d < 0 for d in shape):
            raise ValueError(f"Box.shape = {shape} has a negative dimension")
        low = _as_bound(self.low, shape, "low")
        high = _as_bound(self.high, shape, "high")
        # frozen dataclass: normalised fields are set once, here
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        lo, hi = np.broadcast_to(low, shape), np.broadcast_to(high, shape)
        for what, bad in (
            ("low > high", lo > hi),
            ("low = +inf", lo == np.inf),
            ("high = -inf", hi == -np.inf),
        ):
            if np.any(bad):
                where = _entries(np.argwhere(bad)) if shape else []
                at = f" at entries {where[:5]}" if np.ndim(low) or np.ndim(high) else ""
                raise ValueError(f"Box bounds are empty ({what}){at}: low {low}, high {high}")

    # -- per-dimension views ---------------------------------------------------------------
    @property
    def low_array(self) -> np.ndarray:
        """``low`` broadcast to ``shape`` (float64, read-only)."""
        return np.broadcast_to(np.float64(self.low), self.shape)

    @property
    def high_array(self) -> np.ndarray:
        """``high`` broadcast to ``shape`` (float64, read-only)."""
        return np.broadcast_to(np.float64(self.high), self.shape)

    @property
    def per_dimension(self) -> bool:
        """True when a bound was given as an array (it may differ between entries)."""
        return isinstance(self.low, np.ndarray) or isinstance(self.high, np.ndarray)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Box):
            return NotImplemented
        return (
            self.shape == other.shape
            and jnp.dtype(self.dtype) == jnp.dtype(other.dtype)
            and bool(np.array_equal(self.low_array, other.low_array))
            and bool(np.array_equal(self.high_array, other.high_array))
        )

    def __hash__(self) -> int:
        # + 0.0 maps −0.0 to 0.0, so equal boxes hash alike
        return hash(
            (
                self.shape,
                str(jnp.dtype(self.dtype)),
                (self.low_array + 0.0).tobytes(),
                (self.high_array + 0.0).tobytes(),
            )
        )

    # -- the space -------------------------------------------------------------------------
    def sample(self, key: Array, mask: Array | None = None) -> Array:
        """A value of ``shape``: uniform in each entry with finite bounds; an entry with an
        infinite bound is a standard normal clipped to its bounds."""
        del mask
        finite = np.isfinite(self.low_array) & np.isfinite(self.high_array)
        if finite.all():
            return jax.random.uniform(key, self.shape, self.dtype, self.low, self.high)
        if not finite.any():
            normal = jax.random.normal(key, self.shape, self.dtype)
            return jnp.clip(normal, self.low, self.high).astype(self.dtype)
        # mixed bounds: one draw of each kind, each entry takes the one its bounds call for
        key_uniform, key_normal = jax.random.split(key)
        low_finite = np.where(finite, self.low_array, 0.0)
        high_finite = np.where(finite, self.high_array, 1.0)
        uniform = jax.random.uniform(key_uniform, self.shape, self.dtype, low_finite, high_finite)
        normal = jnp.clip(
            jax.random.normal(key_normal, self.shape, self.dtype), self.low, self.high
        )
        return jnp.where(finite, uniform, normal).astype(self.dtype)

    def contains(self, x: Array) -> Array:
        """``() bool``: right shape, finite and every entry inside its bounds."""
        x = jnp.asarray(x)
        if x.shape != self.shape:
            return jnp.asarray(False)
        return jnp.all(jnp.isfinite(x) & (x >= self.low) & (x <= self.high))

    def validate(self, x: object, name: str = "value") -> None:
        """Raise ``ValueError`` for a wrong shape or dtype, NaN/inf, or an entry out of bounds
        (naming the entries, their values and their bounds)."""
        arr = np.asarray(x)
        if arr.shape != self.shape:
            raise ValueError(f"{name}: expected shape {self.shape}, got {arr.shape}")
        if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{name}: expected a real-valued array, got dtype {arr.dtype}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains NaN or inf: {arr.tolist()}")
        low, high = self.low_array, self.high_array
        bad = (arr < low) | (arr > high)
        if not np.any(bad):
            return
        if not self.per_dimension:
            raise ValueError(f"{name}: {arr.tolist()} is outside [{self.low}, {self.high}]")
        index = np.argwhere(bad)
        shown = [
            f"entry {e}: {arr[tuple(i)]:g} not in [{low[tuple(i)]:g}, {high[tuple(i)]:g}]"
            for e, i in zip(_entries(index), index, strict=True)
        ][:5]
        raise ValueError(f"{name}: outside the per-dimension bounds ({'; '.join(shown)})")


@dataclass(frozen=True)
class ObservationEntities:
    """How one agent's flat observation ``(obs_dim,)`` splits into its own features and a set of
    entity rows (teammates, targets …), for attention over a variable set of entities.

    The observation is the agent's own features with one contiguous block of ``n_entities``
    rows of ``entity_dim`` features each (row-major, entity ``k`` at
    ``entity_start + k · entity_dim``) placed at ``entity_start`` among them::

        obs = [own[:entity_start] | entity_0 | … | entity_{n−1} | own[entity_start:]]

    so ``obs_dim = self_dim + n_entities · entity_dim``. ``entity_start`` defaults to
    ``self_dim``: own features first, then the entities (a wrapper that appends features, such
    as agent ids, keeps the start and widens ``self_dim``).

    Attributes:
        self_dim: number of the agent's own features (≥ 0).
        n_entities: number of entity rows (≥ 1).
        entity_dim: features per entity (≥ 1).
        presence_index: the column of an entity row holding its presence flag (1.0 the entity
            is there, 0.0 it is absent: a failed teammate, an empty slot), or ``None`` when every
            entity is always present.
        entity_start: where the entity block starts in the observation (default ``self_dim``).
    """

    self_dim: int
    n_entities: int
    entity_dim: int
    presence_index: int | None = None
    entity_start: int | None = None

    def __post_init__(self) -> None:
        for name, low in (("self_dim", 0), ("n_entities", 1), ("entity_dim", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise ValueError(
                    f"ObservationEntities.{name} = {value!r} must be an integer >= {low}"
                )
        index = self.presence_index
        if index is not None and not 0 <= index < self.entity_dim:
            raise ValueError(
                f"ObservationEntities.presence_index = {index!r} is not a column of an entity "
                f"row; allowed None or [0, {self.entity_dim - 1}]"
            )
        start = self.entity_start
        if start is not None and not 0 <= start <= self.self_dim:
            raise ValueError(
                f"ObservationEntities.entity_start = {start!r} is out of range; allowed "
                f"[0, {self.self_dim}] (the own features around the block)"
            )

    @property
    def start(self) -> int:
        """Index of the first entity feature in the observation."""
        return self.self_dim if self.entity_start is None else self.entity_start

    @property
    def obs_dim(self) -> int:
        """Observation width the layout describes: ``self_dim + n_entities · entity_dim``."""
        return self.self_dim + self.n_entities * self.entity_dim

    def split(self, obs: Array) -> tuple[Array, Array, Array]:
        """Split observations ``(…, obs_dim)`` into their parts.

        Returns:
            ``own (…, self_dim)``, ``entities (…, n_entities, entity_dim)`` and
            ``present (…, n_entities) bool`` (all True without a presence flag).
        """
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"ObservationEntities.split: observations have {obs.shape[-1]} features; the "
                f"layout describes {self.obs_dim} (self_dim {self.self_dim} + n_entities "
                f"{self.n_entities} × entity_dim {self.entity_dim})"
            )
        stop = self.start + self.n_entities * self.entity_dim
        own = jnp.concatenate([obs[..., : self.start], obs[..., stop:]], axis=-1)
        block = obs[..., self.start : stop]
        entities = block.reshape(*block.shape[:-1], self.n_entities, self.entity_dim)
        if self.presence_index is None:
            present = jnp.ones(entities.shape[:-1], bool)
        else:
            present = entities[..., self.presence_index] > 0.5
        return own, entities, present


Space = Discrete | MultiDiscrete | Box

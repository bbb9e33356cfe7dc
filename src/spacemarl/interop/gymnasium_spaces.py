"""Conversion of spacemarl specs (``Discrete``, ``Box``, ``MultiDiscrete``) to Gymnasium spaces."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from spacemarl.core.spaces import Box, Discrete, MultiDiscrete


def to_gymnasium(space: Any, seed: int | None = None) -> gymnasium.spaces.Space[Any]:
    """The Gymnasium space equivalent to one agent's spacemarl ``space``.

    * ``Discrete(n)`` → ``gymnasium.spaces.Discrete(n, dtype=int32)``;
    * ``MultiDiscrete(nvec)`` → ``gymnasium.spaces.MultiDiscrete(nvec, dtype=int32)``;
    * ``Box(low, high, shape)`` → ``gymnasium.spaces.Box(low, high, shape, dtype)`` (float32 by
      default; infinite bounds are kept).

    Args:
        space: a spacemarl space.
        seed: if given, the returned space is seeded with it (``space.seed(seed)``); it can be
            re-seeded later either way.

    Returns:
        A new Gymnasium space object (one per call, so that each agent's space is seeded on its
        own).

    Raises:
        TypeError: ``space`` is not a spacemarl space.
    """
    result: gymnasium.spaces.Space[Any]
    if isinstance(space, Discrete):
        result = gymnasium.spaces.Discrete(int(space.n), dtype=np.int32)
    elif isinstance(space, MultiDiscrete):
        result = gymnasium.spaces.MultiDiscrete(
            np.asarray(space.nvec, dtype=np.int64), dtype=np.int32
        )
    elif isinstance(space, Box):
        dtype = np.dtype(space.dtype)
        if not np.issubdtype(dtype, np.floating):
            raise TypeError(f"to_gymnasium: Box dtype {dtype} is not a floating-point dtype")
        result = gymnasium.spaces.Box(
            low=_bound(space.low), high=_bound(space.high), shape=tuple(space.shape), dtype=dtype
        )
    else:
        raise TypeError(
            f"to_gymnasium: expected a spacemarl Discrete, Box or MultiDiscrete, got {space!r}"
        )
    if seed is not None:
        result.seed(seed)
    return result


def _bound(value: Any) -> Any:
    """A Box bound as a Python float when scalar (so Gymnasium broadcasts it), else an array."""
    arr = np.asarray(value, dtype=np.float64)
    return float(arr) if arr.ndim == 0 else arr

"""Conversion of spacemarl specs (``Discrete``, ``Box``, ``MultiDiscrete``) to Gymnasium spaces."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np

from spacemarl.core.spaces import Box, Discrete, MultiDiscrete


def to_gymnasium(space: Any, seed: int | None = None) -> gymnasium.spaces.Space[Any]:
    """The Gymnasium space equivalent to one agent's spacemarl ``space``.

    * ``Discrete(n)`` → ``gymnasium.spaces.Discrete(n, dtype=int32)``;
    * ``MultiDiscrete(nvec)`` → ``gymnasium.spaces.MultiDiscrete(nvec, dtype=int32)``;
    * ``Box(low, high, shape)`` → ``gymnasium.spaces.Box(low, high, shape, dtype)`` (float32 by
      default; infinite bounds are kept; per-dimension bounds become arrays of the space's
      shape).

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
            low=_bound(space.low, dtype),
            high=_bound(space.high, dtype),
            shape=tuple(space.shape),
            dtype=dtype,
        )
    else:
        raise TypeError(
            f"to_gymnasium: expected a spacemarl Discrete, Box or MultiDiscrete, got {space!r}"
        )
    if seed is not None:
        result.seed(seed)
    return result


def _bound(value: Any, dtype: np.dtype[Any]) -> Any:
    """A Box bound as a Python float when scalar (so Gymnasium broadcasts it), else the
    per-dimension array (already of the space's shape) in the space's dtype."""
    arr = np.asarray(value, dtype=np.float64)
    return float(arr) if arr.ndim == 0 else arr.astype(dtype)


class MaskedDiscrete(gymnasium.spaces.Discrete):
    """A Gymnasium ``Discrete`` whose plain ``sample()`` draws among the allowed actions only.

    ``current_mask()`` returns the agent's action mask ``(n,) bool`` of the latest reset or step
    (or None before the first reset); a ``sample()`` with no ``mask``/``probability`` argument
    uses it, so generic tools that sample ``action_space(agent)`` (PettingZoo's own tests, random
    baselines) never pick a masked action. ``contains`` still accepts every action of the space:
    the mask belongs to the state, not to the space.
    """

    def __init__(
        self,
        n: int,
        current_mask: Callable[[], np.ndarray | None],
        seed: int | None = None,
    ) -> None:
        # the same int32 dtype as to_gymnasium (the stubs only admit int64 in a subclass)
        super().__init__(n, seed=seed, dtype=np.int32)  # type: ignore[arg-type]
        self._current_mask = current_mask

    def sample(self, mask: Any = None, probability: Any = None) -> Any:
        """A uniformly random allowed action (see the class docstring).

        ``mask`` may be ``np.int8`` (Gymnasium's type) or ``bool`` (``(n,)``, as spacemarl's
        masks are); a bool mask is converted, anything else goes to Gymnasium's checks.
        """
        if mask is None and probability is None:
            allowed = self._current_mask()
            if allowed is not None and bool(np.any(allowed)):
                mask = np.asarray(allowed, dtype=np.int8)
        elif isinstance(mask, np.ndarray) and mask.dtype == np.bool_:
            mask = mask.astype(np.int8)
        return super().sample(mask=mask, probability=probability)

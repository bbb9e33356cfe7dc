"""Target-network updates: hard copies every N steps and soft (Polyak) averaging."""

from __future__ import annotations

from typing import Any, TypeVar

import jax
import jax.numpy as jnp

Array = jax.Array
T = TypeVar("T")


def soft_update(online: T, target: T, tau: float | Array) -> T:
    """Polyak averaging: ``target ← τ · online + (1 − τ) · target`` leaf by leaf (τ = 1: copy)."""
    return jax.tree_util.tree_map(lambda o, t: tau * o + (1.0 - tau) * t, online, target)


def hard_update(online: T, target: T, step: Array, period: int) -> T:
    """Copy ``online`` into ``target`` when ``step`` (``() int``, 1-based) is a multiple of
    ``period``; otherwise keep ``target``."""
    copy = (step % period) == 0
    return jax.tree_util.tree_map(lambda o, t: jnp.where(copy, o, t), online, target)


def target_update(
    online: Any, target: Any, step: Array, *, mode: str, period: int, tau: float
) -> Any:
    """``hard`` (copy every ``period`` steps) or ``soft`` (Polyak with ``tau`` every step)."""
    if mode == "hard":
        return hard_update(online, target, step, period)
    if mode == "soft":
        return soft_update(online, target, tau)
    raise ValueError(f"target_update: mode = {mode!r}; expected 'hard' or 'soft'")

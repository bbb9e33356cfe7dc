"""Masked categorical distributions and masked maxima over discrete actions (pure JAX).

Forbidden actions get the logit :data:`MASKED_LOGIT`, a large finite negative number rather
than ``-inf``: their probability is exactly 0 after the softmax, and ``0 · log p`` terms stay
finite (``-inf`` would give ``0 · -inf = NaN`` in the entropy and in gradients).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array

MASKED_LOGIT = -1e9


def mask_logits(logits: Array, mask: Array | None) -> Array:
    """``logits (…, n)`` with forbidden entries (``mask (…, n) bool`` False) set to MASKED_LOGIT."""
    if mask is None:
        return logits
    return jnp.where(mask, logits, MASKED_LOGIT)


@struct.dataclass
class MaskedCategorical:
    """A categorical distribution over ``n`` actions restricted to ``mask``.

    Attributes:
        logits: ``(…, n) float32`` unnormalised log-probabilities.
        mask: ``(…, n) bool``, True where an action is allowed. A row with no allowed action
            behaves as uniform over all actions (it only occurs for agents that cannot act).
    """

    logits: Array
    mask: Array

    @classmethod
    def create(cls, logits: Array, mask: Array | None = None) -> MaskedCategorical:
        """Build from ``logits (…, n)`` and an optional ``mask (…, n) bool``."""
        full = jnp.ones(logits.shape, bool) if mask is None else mask
        # a row with nothing allowed (a dead agent) stays a valid distribution
        full = jnp.where(jnp.any(full, axis=-1, keepdims=True), full, True)
        return cls(logits=logits, mask=full)

    @property
    def masked_logits(self) -> Array:
        """``(…, n)`` logits with forbidden actions at MASKED_LOGIT."""
        return mask_logits(self.logits, self.mask)

    @property
    def log_probs(self) -> Array:
        """``(…, n)`` log-probabilities (MASKED_LOGIT-scale negatives where forbidden)."""
        return jax.nn.log_softmax(self.masked_logits, axis=-1)

    @property
    def probs(self) -> Array:
        """``(…, n)`` probabilities, exactly 0 where forbidden."""
        return jax.nn.softmax(self.masked_logits, axis=-1)

    def sample(self, key: Array) -> Array:
        """``(…) int32`` actions drawn from the allowed ones."""
        return jax.random.categorical(key, self.masked_logits, axis=-1).astype(jnp.int32)

    def log_prob(self, actions: Array) -> Array:
        """``(…) float32`` log-probability of ``actions (…) int``."""
        return jnp.take_along_axis(self.log_probs, actions[..., None].astype(jnp.int32), -1)[..., 0]

    def entropy(self) -> Array:
        """``(…) float32`` entropy over the allowed actions (forbidden ones contribute 0)."""
        p = self.probs
        return -jnp.sum(jnp.where(self.mask, p * self.log_probs, 0.0), axis=-1)

    def greedy(self) -> Array:
        """``(…) int32`` most probable allowed action (lowest index on ties)."""
        return jnp.argmax(self.masked_logits, axis=-1).astype(jnp.int32)


def masked_argmax(values: Array, mask: Array | None) -> Array:
    """``(…) int32`` index of the largest allowed entry of ``values (…, n)``."""
    return jnp.argmax(mask_logits(values, mask), axis=-1).astype(jnp.int32)


def masked_max(values: Array, mask: Array | None) -> Array:
    """``(…)`` largest allowed entry of ``values (…, n)``; 0 where no action is allowed."""
    if mask is None:
        return jnp.max(values, axis=-1)
    best = jnp.max(mask_logits(values, mask), axis=-1)
    return jnp.where(jnp.any(mask, axis=-1), best, 0.0)


def forbidden_taken(actions: Array, mask: Array, alive: Array | None = None) -> Array:
    """``() int32`` number of ``actions (…)`` that ``mask (…, n)`` forbids (alive agents only)."""
    allowed = jnp.take_along_axis(mask, actions[..., None].astype(jnp.int32), -1)[..., 0]
    bad = ~allowed if alive is None else ~allowed & alive
    return jnp.sum(bad).astype(jnp.int32)

"""Residual self-attention over a variable set of agents (MA-POCA's RSA block), in JAX.

A team of at most ``N`` agents is a fixed ``(…, N, D)`` array with an ``alive (…, N) bool``
mask instead of a ragged list, so shapes stay static under ``jit``/``vmap``. The block follows
Unity ML-Agents' ``ResidualSelfAttention`` (Cohen et al. 2021, used by MA-POCA):

    h   = LayerNorm(x)
    q, k, v = h W_q + b_q, h W_k, h W_v + b_v          (``num_heads`` heads of D / num_heads)
    a   = softmax over alive keys (q kᵀ / √(D / num_heads)) v
    out = LayerNorm(a W_o + h)                          (the residual joins the normalised input)

and returns one ``(…, N, D)`` row per agent, so it is permutation-equivariant: permuting the
agents (and the mask) permutes the output rows. :func:`masked_mean` then pools the alive rows
into one permutation-invariant ``(…, D)`` vector.

Masking: a dead agent's row is set to 0 before anything reads it (so any padding — even NaN —
cannot leak), its key gets the logit ``MASKED_LOGIT`` (a large finite negative number, so the
softmax gives it weight exactly 0 and, with no agent alive, stays finite), and its output row is
0. Alive agents' outputs therefore do not depend on dead agents' inputs at all, one alive agent
attends to itself only, and a team with no agent alive gives zeros, not NaN.
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from spacemarl.algos.common.distributions import MASKED_LOGIT

Array = jax.Array


def masked_mean(x: Array, mask: Array) -> Array:
    """``(…, D)`` mean of the rows of ``x (…, N, D)`` that ``mask (…, N) bool`` keeps
    (zeros where no row is kept)."""
    w = mask.astype(x.dtype)[..., None]
    total = jnp.sum(jnp.where(w > 0, x, 0.0), axis=-2)
    return total / jnp.maximum(jnp.sum(w, axis=-2), 1.0)


class ResidualSelfAttention(nn.Module):
    """Multi-head residual self-attention over the alive rows of ``x (…, N, D)``.

    Attributes:
        num_heads: attention heads; must divide ``D`` (MA-POCA: 4).
    """

    num_heads: int = 4

    @nn.compact
    def __call__(self, x: Array, mask: Array) -> Array:
        """``x (…, N, D)``, ``mask (…, N) bool`` → ``(…, N, D)``, zero rows where masked."""
        d = x.shape[-1]
        if mask.shape != x.shape[:-1]:
            raise ValueError(
                f"ResidualSelfAttention: mask shape {mask.shape} must be x's {x.shape[:-1]}"
            )
        if self.num_heads < 1 or d % self.num_heads:
            raise ValueError(
                f"ResidualSelfAttention.num_heads = {self.num_heads} must be ≥ 1 and divide the "
                f"embedding width {d}"
            )
        head = d // self.num_heads
        keep = mask[..., None]
        x = jnp.where(keep, x, 0.0)
        h = nn.LayerNorm(name="embedding_norm")(x)

        def heads(name: str, use_bias: bool = True) -> Array:
            y = nn.Dense(d, use_bias=use_bias, name=name)(h)
            return jnp.reshape(y, (*y.shape[:-1], self.num_heads, head))  # (…, N, H, d_h)

        # no key bias: it adds q·b to every logit of a query alike, which the softmax cancels, so
        # its gradient is zero up to rounding and Adam would turn that rounding into steps of
        # the learning rate's size (a parameter that drifts with the float noise of the batch)
        q, k, v = heads("query"), heads("key", use_bias=False), heads("value")
        logits = jnp.einsum("...qhc,...khc->...hqk", q, k) / jnp.sqrt(jnp.float32(head))
        key_alive = mask[..., None, None, :]  # (…, 1, 1, N): broadcast over heads and queries
        weights = jax.nn.softmax(jnp.where(key_alive, logits, MASKED_LOGIT), axis=-1)
        attended = jnp.einsum("...hqk,...khc->...qhc", weights, v)
        attended = jnp.reshape(attended, (*attended.shape[:-2], d))
        out = nn.LayerNorm(name="residual_norm")(nn.Dense(d, name="out")(attended) + h)
        return jnp.where(keep, out, 0.0)

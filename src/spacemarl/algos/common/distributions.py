"""Masked categorical distributions and masked maxima over discrete actions, and the
tanh-squashed Gaussian for bounded continuous actions (pure JAX).

Forbidden actions get the logit :data:`MASKED_LOGIT`, a large finite negative number rather
than ``-inf``: their probability is exactly 0 after the softmax, and ``0 · log p`` terms stay
finite (``-inf`` would give ``0 · -inf = NaN`` in the entropy and in gradients).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from spacemarl.core.spaces import Box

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


# -- continuous actions ----------------------------------------------------------------------

LOG_2 = 0.6931471805599453
LOG_SQRT_2PI = 0.9189385332046727  # log √(2π)


def log_one_minus_tanh_sq(u: Array) -> Array:
    """``log(1 − tanh²(u))`` in a form that is finite for every finite ``u``.

    ``1 − tanh²(u) = sech²(u) = 4 / (e^u + e^−u)²``, so the log is
    ``2 · (log 2 − u − softplus(−2u))``; the naive form is ``log(0) = −inf`` in float32 once
    ``|u|`` exceeds about 9.
    """
    return 2.0 * (LOG_2 - u - jax.nn.softplus(-2.0 * u))


@struct.dataclass
class TanhGaussian:
    """A diagonal Gaussian squashed by ``tanh`` and scaled to the box ``[low, high]``.

    A pre-squash sample ``u ~ N(mean, exp(log_std)²)`` becomes the action
    ``a = centre + half_width · tanh(u)`` with ``centre = (high + low) / 2`` and
    ``half_width = (high − low) / 2`` (per dimension). Its density is, by the change of
    variables, ``log p(a) = Σ_d [log N(u_d; mean_d, std_d) − log half_width_d −
    log(1 − tanh² u_d)]`` (the SAC correction, Haarnoja et al. 2018, Appendix C, computed with
    :func:`log_one_minus_tanh_sq`).

    Attributes:
        mean: ``(…, d) float32`` mean of the pre-squash Gaussian.
        log_std: ``(…, d) float32`` its log standard deviation (the network bounds it).
        low, high: ``(…, d) float32`` the finite action bounds, broadcast to ``mean``.
    """

    mean: Array
    log_std: Array
    low: Array
    high: Array

    @classmethod
    def create(
        cls,
        mean: Array,
        log_std: Array,
        low: Array | float = -1.0,
        high: Array | float = 1.0,
    ) -> TanhGaussian:
        """Build from ``mean (…, d)``, ``log_std`` (broadcast) and per-dimension bounds.

        ``low``/``high`` broadcast to ``mean`` (a scalar, ``(d,)`` or the full shape). Concrete
        bounds must be finite with ``low < high`` (``ValueError`` otherwise).
        """
        mean = jnp.asarray(mean, jnp.float32)
        log_std = jnp.broadcast_to(jnp.asarray(log_std, jnp.float32), mean.shape)
        lo = jnp.broadcast_to(jnp.asarray(low, jnp.float32), mean.shape)
        hi = jnp.broadcast_to(jnp.asarray(high, jnp.float32), mean.shape)
        if not isinstance(lo, jax.core.Tracer) and not isinstance(hi, jax.core.Tracer):
            lo_np, hi_np = np.asarray(lo), np.asarray(hi)
            if not (np.all(np.isfinite(lo_np)) and np.all(np.isfinite(hi_np))):
                raise ValueError(
                    f"TanhGaussian: action bounds must be finite, got low {np.unique(lo_np)} "
                    f"and high {np.unique(hi_np)}"
                )
            if np.any(lo_np >= hi_np):
                raise ValueError(
                    f"TanhGaussian: need low < high in every dimension, got low "
                    f"{np.unique(lo_np)} and high {np.unique(hi_np)}"
                )
        return cls(mean=mean, log_std=log_std, low=lo, high=hi)

    @classmethod
    def for_box(cls, mean: Array, log_std: Array, space: Box) -> TanhGaussian:
        """Bounded by a ``Box`` space's ``low``/``high`` (scalars or per-dimension arrays)."""
        low = jnp.asarray(np.broadcast_to(np.asarray(space.low, np.float32), space.shape))
        high = jnp.asarray(np.broadcast_to(np.asarray(space.high, np.float32), space.shape))
        return cls.create(mean, log_std, low, high)

    @property
    def centre(self) -> Array:
        """``(…, d)`` the middle of the box."""
        return (self.high + self.low) / 2.0

    @property
    def half_width(self) -> Array:
        """``(…, d)`` half the box's width."""
        return (self.high - self.low) / 2.0

    @property
    def std(self) -> Array:
        """``(…, d)`` standard deviation of the pre-squash Gaussian."""
        return jnp.exp(self.log_std)

    def squash(self, u: Array) -> Array:
        """``(…, d)`` actions of pre-squash values ``u``: ``centre + half_width · tanh(u)``."""
        return self.centre + self.half_width * jnp.tanh(u)

    def sample_pre_squash(self, key: Array) -> Array:
        """``(…, d)`` pre-squash draws ``u = mean + std · ε``, ``ε ~ N(0, I)``
        (reparameterised: differentiable in ``mean`` and ``log_std``)."""
        eps = jax.random.normal(key, self.mean.shape, jnp.float32)
        return self.mean + self.std * eps

    def sample(self, key: Array) -> Array:
        """``(…, d)`` actions inside ``[low, high]`` (reparameterised)."""
        return self.squash(self.sample_pre_squash(key))

    def log_prob_pre_squash(self, u: Array) -> Array:
        """``(…)`` log-density of the action ``squash(u)``, from its pre-squash value ``u``.

        Exact for every finite ``u`` (no ``atanh``); prefer it whenever ``u`` is at hand.
        """
        z = (u - self.mean) / self.std
        gaussian = -0.5 * jnp.square(z) - self.log_std - LOG_SQRT_2PI
        correction = jnp.log(self.half_width) + log_one_minus_tanh_sq(u)
        return jnp.sum(gaussian - correction, axis=-1)

    def sample_and_log_prob(self, key: Array) -> tuple[Array, Array]:
        """``(…, d)`` actions and their ``(…)`` log-densities (one draw)."""
        u = self.sample_pre_squash(key)
        return self.squash(u), self.log_prob_pre_squash(u)

    def log_prob(self, actions: Array, eps: float = 1e-6) -> Array:
        """``(…)`` log-density of ``actions (…, d)`` (e.g. replayed from a buffer).

        Inverts the squash with ``atanh``, clipping ``tanh(u)`` to ``[−1 + eps, 1 − eps]``: an
        action on the bound itself has no finite pre-image, and float32 rounds ``tanh(u)`` to
        ±1 for ``|u| ≳ 9``, so there the result is the density at ``|tanh u| = 1 − eps``.
        """
        y = jnp.clip((actions - self.centre) / self.half_width, -1.0 + eps, 1.0 - eps)
        return self.log_prob_pre_squash(jnp.arctanh(y))

    def entropy(self, key: Array) -> Array:
        """``(…)`` one-sample estimate of the entropy: ``−log p(a)`` at ``a`` drawn with ``key``.

        The squashed distribution has no closed-form entropy; this estimate is unbiased and
        differentiable (reparameterised), as SAC uses it.
        """
        return -self.sample_and_log_prob(key)[1]

    def gaussian_entropy(self) -> Array:
        """``(…)`` entropy of the pre-squash Gaussian, ``Σ_d (½ + log √(2π) + log std_d)``.

        A closed-form regulariser: the squashed entropy is this plus
        ``Σ_d E[log half_width_d + log(1 − tanh² u_d)]``, so this plus ``Σ_d log half_width_d``
        bounds it from above (``1 − tanh² ≤ 1``).
        """
        return jnp.sum(0.5 + LOG_SQRT_2PI + self.log_std, axis=-1)

    def mode(self) -> Array:
        """``(…, d)`` the deterministic action ``squash(mean)`` (the greedy policy)."""
        return self.squash(self.mean)


# -- relaxed discrete actions (MADDPG / MATD3) -------------------------------------------------


def gumbel_noise(key: Array, shape: tuple[int, ...]) -> Array:
    """``shape`` float32 draws of the standard Gumbel distribution, ``−log(−log U)``.

    ``U`` is kept inside ``[tiny, 1)`` so neither log meets 0 (a ``U`` of exactly 0 would give
    ``+inf`` noise and a NaN softmax).
    """
    u = jax.random.uniform(key, shape, jnp.float32, minval=jnp.finfo(jnp.float32).tiny)
    return -jnp.log(-jnp.log(u))


def gumbel_softmax(
    key: Array,
    logits: Array,
    mask: Array | None = None,
    temperature: float | Array = 1.0,
    hard: bool = False,
) -> Array:
    """A relaxed one-hot sample of the masked categorical ``logits (…, n)`` (Jang et al. 2017;
    Maddison et al. 2017): ``softmax((masked_logits + g) / temperature)``, ``g`` Gumbel.

    Its ``argmax`` is an exact sample of :class:`MaskedCategorical` (whatever the temperature),
    forbidden actions get probability exactly 0, and the soft sample is differentiable in the
    logits (MADDPG's actor gradient; the reference executes and trains on this soft sample).
    With ``hard`` the forward value is the one-hot of the argmax and the gradient is the soft
    sample's (straight-through: ``one_hot + (soft − stop_gradient(soft))``, the bracket exactly 0
    in the forward pass, so the one-hot is exact).

    Args:
        key: PRNG key.
        logits: ``(…, n) float32``.
        mask: ``(…, n) bool`` allowed actions (None: all); a row with none allowed is treated
            as all allowed (a dead agent), as in :class:`MaskedCategorical`.
        temperature: ``> 0``; lower is closer to one-hot.
        hard: straight-through one-hot forward value.

    Returns:
        ``(…, n) float32`` rows on the probability simplex (exact one-hots with ``hard``).
    """
    masked = MaskedCategorical.create(logits, mask).masked_logits
    soft = jax.nn.softmax((masked + gumbel_noise(key, logits.shape)) / temperature, axis=-1)
    if not hard:
        return soft
    one_hot = jax.nn.one_hot(jnp.argmax(soft, axis=-1), logits.shape[-1], dtype=soft.dtype)
    return one_hot + (soft - jax.lax.stop_gradient(soft))


def logit_penalty(logits: Array) -> Array:
    """``()`` ``mean(logits²)``: MADDPG's regulariser on the actor's raw outputs (weighted 1e-3
    in the reference), which keeps the Gumbel-softmax away from saturated one-hots."""
    return jnp.mean(jnp.square(logits))

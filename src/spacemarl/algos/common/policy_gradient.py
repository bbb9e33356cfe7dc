"""Loss terms shared by the policy-gradient learners (PPO/IPPO/MAPPO, MA-POCA, REINFORCE).

Every term is a masked mean over agent-steps: ``mask`` (bool, or float weights; broadcast to the
term's shape by NumPy rules) leaves dead agents out, so a team whose members die early is not
diluted by the zero rows of the dead (MAPPO's "losses averaged over alive agents only", Yu et al.
2022). A mask with total weight 0 gives 0 (and a zero gradient), never NaN.

- :func:`clipped_surrogate_loss`: PPO's clipped objective (Schulman et al. 2017), to minimise,
  ``−mean(min(ρ A, clip(ρ, 1 − ε, 1 + ε) A))`` with ``ρ = exp(log π − log π_old)``.
- :func:`clipped_value_loss`: ``mean(max(ℓ(R − V), ℓ(R − V_clip)))`` with
  ``V_clip = V_old + clip(V − V_old, −ε_V, ε_V)`` and ``ℓ`` the Huber loss (MAPPO, δ = 10) or
  ``½ x²`` (PPO's squared error, ``huber_delta=None``); ``ε_V = inf`` turns the clip off.
- :func:`policy_gradient_loss`: the plain ``−mean(log π · A)`` (REINFORCE, A2C).
- :func:`entropy_bonus`: the masked mean entropy (subtract ``β ·`` it from the loss).
- :func:`ratio_diagnostics`: approximate KL ``mean((ρ − 1) − log ρ)`` (Schulman's k3 estimator:
  unbiased and ≥ 0) and the clipped fraction ``mean(|ρ − 1| > ε)``.
- :func:`coefficient_schedule`: a coefficient (clip ε, entropy β) held constant or decayed
  linearly over the run (:func:`~spacemarl.algos.common.optim.linear_decay`; the learning rate's
  own decay lives in the optimiser, :func:`~spacemarl.algos.common.optim.make_optimizer`).

Shapes: every per-sample argument has the same shape ``(…)`` (e.g. ``(B, N)``: samples ×
agents); the losses are ``()`` float32.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from spacemarl.algos.common.optim import linear_decay
from spacemarl.core.params import check_choice

Array = jax.Array

COEFFICIENT_SCHEDULES = ("constant", "linear")


def masked_average(x: Array, mask: Array | None = None) -> Array:
    """``()`` mean of ``x (…)`` weighted by ``mask`` (bool or float, broadcast to ``x``; all
    entries if ``None``); 0 when the weights sum to 0."""
    x = jnp.asarray(x, jnp.float32)
    if mask is None:
        return jnp.mean(x)
    w = jnp.broadcast_to(jnp.asarray(mask, jnp.float32), x.shape)
    total = jnp.sum(w)
    # where() on the denominator, not the quotient: the gradient stays finite at total 0
    return jnp.sum(x * w) / jnp.where(total > 0, total, 1.0)


def clipped_surrogate_loss(
    log_prob: Array,
    old_log_prob: Array,
    advantages: Array,
    clip_eps: float | Array,
    mask: Array | None = None,
) -> Array:
    """PPO's clipped surrogate, as a loss to minimise.

    ``−mean_mask(min(ρ A, clip(ρ, 1 − ε, 1 + ε) A))``, ``ρ = exp(log_prob − old_log_prob)``.

    Args:
        log_prob: ``(…)`` log π(a|o) under the parameters being optimised.
        old_log_prob: ``(…)`` the same under the acting (rollout) policy; held constant.
        advantages: ``(…)`` advantage estimates (normalised or not); held constant.
        clip_eps: ε ≥ 0.
        mask: ``(…)`` alive agent-steps (``None``: all).

    Returns:
        ``()`` the loss.
    """
    ratio = jnp.exp(log_prob - jax.lax.stop_gradient(old_log_prob))
    advantages = jax.lax.stop_gradient(advantages)
    unclipped = ratio * advantages
    clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantages
    return -masked_average(jnp.minimum(unclipped, clipped), mask)


def policy_gradient_loss(log_prob: Array, advantages: Array, mask: Array | None = None) -> Array:
    """``()`` the vanilla policy-gradient loss ``−mean_mask(log_prob · A)`` (``A`` held
    constant): REINFORCE with returns or a baselined advantage, A2C."""
    return -masked_average(log_prob * jax.lax.stop_gradient(advantages), mask)


def huber(x: Array, delta: float) -> Array:
    """Elementwise Huber loss of errors ``x (…)``: ``½ x²`` for ``|x| ≤ δ``, else
    ``δ (|x| − ½ δ)`` (value and slope continuous at ``|x| = δ``)."""
    abs_x = jnp.abs(x)
    quadratic = jnp.minimum(abs_x, delta)
    return 0.5 * quadratic**2 + delta * (abs_x - quadratic)


def clipped_value_loss(
    values: Array,
    old_values: Array,
    returns: Array,
    clip_eps: float | Array,
    mask: Array | None = None,
    huber_delta: float | None = 10.0,
) -> Array:
    """The clipped value loss ``mean_mask(max(ℓ(R − V), ℓ(R − V_clip)))``.

    ``V_clip = V_old + clip(V − V_old, −ε, ε)``: a value may not move more than ε from the
    rollout's prediction without losing its gradient (PPO2's value clip; MAPPO's form with
    ``ℓ`` = Huber). Work in whatever scale the critic predicts (normalised returns under value
    normalisation).

    Args:
        values: ``(…)`` predictions under the parameters being optimised.
        old_values: ``(…)`` the rollout's predictions; held constant.
        returns: ``(…)`` regression targets; held constant.
        clip_eps: ε > 0; ``inf`` gives the unclipped loss ``mean(ℓ(R − V))``.
        mask: ``(…)`` alive agent-steps (``None``: all).
        huber_delta: δ of the Huber loss; ``None`` for ``½ x²``.

    Returns:
        ``()`` the loss.
    """
    old_values = jax.lax.stop_gradient(old_values)
    returns = jax.lax.stop_gradient(returns)
    clipped = old_values + jnp.clip(values - old_values, -clip_eps, clip_eps)

    def error(x: Array) -> Array:
        return 0.5 * jnp.square(x) if huber_delta is None else huber(x, huber_delta)

    return masked_average(jnp.maximum(error(returns - values), error(returns - clipped)), mask)


def entropy_bonus(entropy: Array, mask: Array | None = None) -> Array:
    """``()`` masked mean of per-sample entropies ``(…)``; a loss subtracts ``β ·`` it."""
    return masked_average(entropy, mask)


def ratio_diagnostics(
    log_prob: Array, old_log_prob: Array, clip_eps: float | Array, mask: Array | None = None
) -> tuple[Array, Array]:
    """``()`` approximate KL(π_old ‖ π) ``mean((ρ − 1) − log ρ)`` and ``()`` the fraction of
    samples whose ratio the clip cuts (``|ρ − 1| > ε``), both over ``mask``; no gradient."""
    log_ratio = jax.lax.stop_gradient(log_prob - old_log_prob)
    ratio = jnp.exp(log_ratio)
    approx_kl = masked_average((ratio - 1.0) - log_ratio, mask)
    clip_fraction = masked_average((jnp.abs(ratio - 1.0) > clip_eps).astype(jnp.float32), mask)
    return approx_kl, clip_fraction


def coefficient_schedule(
    start: float,
    step: Array | int,
    total_steps: int,
    schedule: str = "constant",
    final_fraction: float = 0.0,
) -> Array:
    """``()`` float32 coefficient at ``step``: ``start`` (``constant``), or (``linear``) from
    ``start`` at step 0 to ``start · final_fraction`` at ``total_steps``, then held.

    ``total_steps`` counts whatever ``step`` counts (updates for a per-update coefficient).
    """
    check_choice("coefficient_schedule", "schedule", schedule, COEFFICIENT_SCHEDULES)
    if schedule == "constant":
        return jnp.float32(start)
    if not 0.0 <= final_fraction <= 1.0:
        raise ValueError(
            f"coefficient_schedule: final_fraction = {final_fraction!r} must be in [0, 1]"
        )
    return linear_decay(start, start * final_fraction, step, total_steps)

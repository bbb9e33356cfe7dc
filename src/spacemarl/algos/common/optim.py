"""``make_optimizer``: the optax optimiser of a learner's config fields, and linear schedules.

Every gradient learner names the same few fields in its config — ``optimizer``,
``learning_rate``, ``max_grad_norm`` and, where it decays, ``lr_schedule`` — and builds its
optimiser here, so that Adam's and RMSprop's settings, the clip and the schedule mean the same
thing in every learner:

- ``adam``: ``optax.adam(lr)`` (β₁ 0.9, β₂ 0.999, ε 1e-8);
- ``rmsprop``: ``optax.rmsprop(lr, decay=0.99, eps=1e-5)`` (the A2C and PyMARL settings; optax
  adds ε inside the square root, PyTorch outside);
- ``max_grad_norm``: ``optax.clip_by_global_norm`` first; ``inf`` means no clip;
- ``lr_schedule``: ``constant``, or ``linear`` from ``learning_rate`` to
  ``learning_rate · final_lr_fraction`` over ``decay_steps`` optimiser steps, then constant.

A schedule counts **optimiser steps** (calls of ``update``): a PPO update of ``K`` epochs ×
``M`` minibatches is ``K · M`` of them, so pass ``decay_steps = updates · K · M``.
:func:`linear_decay` is the same ramp for other annealed coefficients (MA-POCA's clip ε and
entropy β), evaluated at any step.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import optax

from spacemarl.core.params import check_choice

Array = jax.Array

OPTIMIZERS = ("adam", "rmsprop")
SCHEDULES = ("constant", "linear")


def linear_decay(start: float, end: float, step: Array | int, total_steps: int) -> Array:
    """``()`` float32: ``start`` at step 0, ``end`` from ``total_steps`` on, linear between."""
    if total_steps < 1:
        raise ValueError(f"linear_decay: total_steps = {total_steps} must be ≥ 1")
    frac = jnp.clip(jnp.asarray(step, jnp.float32) / float(total_steps), 0.0, 1.0)
    return jnp.float32(start) + (jnp.float32(end) - jnp.float32(start)) * frac


def learning_rate_schedule(
    learning_rate: float,
    lr_schedule: str = "constant",
    decay_steps: int | None = None,
    final_lr_fraction: float = 0.0,
) -> optax.Schedule | float:
    """The learning rate (a float) or an optax schedule of the optimiser step count.

    ``linear`` needs ``decay_steps`` ≥ 1 and goes from ``learning_rate`` to
    ``learning_rate · final_lr_fraction``.
    """
    check_choice("make_optimizer", "lr_schedule", lr_schedule, SCHEDULES)
    if not learning_rate > 0 or not math.isfinite(learning_rate):
        raise ValueError(f"make_optimizer: learning_rate = {learning_rate!r} must be > 0")
    if lr_schedule == "constant":
        return learning_rate
    if decay_steps is None or int(decay_steps) < 1:
        raise ValueError(
            f"make_optimizer: lr_schedule 'linear' needs decay_steps ≥ 1 (the optimiser steps "
            f"of the whole run), got {decay_steps!r}"
        )
    if not 0.0 <= final_lr_fraction <= 1.0:
        raise ValueError(
            f"make_optimizer: final_lr_fraction = {final_lr_fraction!r} must be in [0, 1]"
        )
    return optax.linear_schedule(
        init_value=learning_rate,
        end_value=learning_rate * final_lr_fraction,
        transition_steps=int(decay_steps),
    )


def make_optimizer(
    optimizer: str,
    learning_rate: float,
    max_grad_norm: float = math.inf,
    lr_schedule: str = "constant",
    decay_steps: int | None = None,
    final_lr_fraction: float = 0.0,
) -> optax.GradientTransformation:
    """The optimiser of a learner's config fields (see the module docstring).

    Args:
        optimizer: ``adam`` or ``rmsprop``.
        learning_rate: the (initial) learning rate, > 0.
        max_grad_norm: global gradient-norm clip, > 0; ``inf`` for none.
        lr_schedule: ``constant`` or ``linear``.
        decay_steps: optimiser steps of the linear decay (required for ``linear``).
        final_lr_fraction: the decayed learning rate as a fraction of the initial one.

    Returns:
        ``optax.GradientTransformation``: the clip (if any), then the optimiser.
    """
    check_choice("make_optimizer", "optimizer", optimizer, OPTIMIZERS)
    if not max_grad_norm > 0:
        raise ValueError(
            f"make_optimizer: max_grad_norm = {max_grad_norm!r} must be > 0 (inf: no clip)"
        )
    lr = learning_rate_schedule(learning_rate, lr_schedule, decay_steps, final_lr_fraction)
    base = optax.adam(lr) if optimizer == "adam" else optax.rmsprop(lr, decay=0.99, eps=1e-5)
    if math.isinf(max_grad_norm):
        return optax.chain(base)
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), base)


def global_norm(tree: Any) -> Array:
    """``()`` Euclidean norm of all leaves of ``tree`` together (the quantity clipped)."""
    return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree_util.tree_leaves(tree)))

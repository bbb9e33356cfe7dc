"""Minibatch and epoch iteration over a rollout (pure JAX: static shapes, ``lax.scan``).

On-policy learners (PPO/MAPPO, MA-POCA) take several passes ("epochs") over one rollout, each
in shuffled minibatches. A rollout of :class:`~spacemarl.algos.common.collector.Transition`
is time-major ``(T, E, N, …)``; :func:`flatten_steps` merges ``T × E`` into one sample axis, so a
sample is one team at one step (the agents stay together: a centralised critic or an attention
block needs the whole team). Every epoch draws its own permutation from its own key
(``jax.random.split(key, num_epochs)``), every sample appears in exactly one minibatch per
epoch, and the whole loop is one ``lax.scan`` over epochs with a ``lax.scan`` over minibatches
inside — jittable, vmappable over seeds.

A recurrent learner keeps whole sequences together: move the environment axis first
(``(E, T, …)``) and minibatch over axis 0 without flattening.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import jax
import jax.numpy as jnp

from spacemarl.core.params import check_int

Array = jax.Array
C = TypeVar("C")


def flatten_steps(tree: Any, n_axes: int = 2) -> Any:
    """Merge the ``n_axes`` leading axes of every leaf into one: ``(T, E, …) → (T·E, …)``.

    Row ``t · E + e`` is step ``t`` of environment ``e`` (C order), for replay buffers and
    minibatching alike.
    """
    check_int("flatten_steps", "n_axes", n_axes, 1, 64)

    def merge(x: Array) -> Array:
        if x.ndim < n_axes:
            raise ValueError(
                f"flatten_steps: a leaf of shape {x.shape} has fewer than n_axes = {n_axes} axes"
            )
        return jnp.reshape(x, (-1, *x.shape[n_axes:]))

    return jax.tree_util.tree_map(merge, tree)


def batch_size(tree: Any) -> int:
    """The common leading size of every leaf of ``tree``; ``ValueError`` if they differ."""
    sizes = {int(jnp.shape(x)[0]) for x in jax.tree_util.tree_leaves(tree)}
    if len(sizes) != 1:
        raise ValueError(f"batch_size: leaves have different leading sizes {sorted(sizes)}")
    return sizes.pop()


def _check_split(tree: Any, num_minibatches: int, owner: str) -> int:
    """``B``, after checking that it splits into ``num_minibatches`` equal parts."""
    size = batch_size(tree)
    check_int(owner, "num_minibatches", num_minibatches, 1, size)
    if size % num_minibatches:
        raise ValueError(
            f"{owner}: the batch of {size} samples does not split into num_minibatches = "
            f"{num_minibatches} equal parts; choose a divisor of {size}"
        )
    return size


def minibatches(key: Array, tree: Any, num_minibatches: int) -> Any:
    """One epoch: shuffle axis 0 with ``key`` and cut it into ``num_minibatches`` equal parts.

    Args:
        key: PRNG key of this epoch's permutation.
        tree: pytree with leaves ``(B, …)``; ``B`` must be a multiple of ``num_minibatches``.
        num_minibatches: ``M``.

    Returns:
        The pytree with leaves ``(M, B / M, …)``: minibatch ``m`` holds the samples
        ``permutation[m · B/M : (m + 1) · B/M]``.
    """
    size = _check_split(tree, num_minibatches, "minibatches")
    order = jax.random.permutation(key, size)
    return jax.tree_util.tree_map(
        lambda x: jnp.reshape(x[order], (num_minibatches, size // num_minibatches, *x.shape[1:])),
        tree,
    )


def epoch_minibatches(key: Array, tree: Any, num_epochs: int, num_minibatches: int) -> Any:
    """``num_epochs`` shuffles of ``tree`` (leaves ``(B, …)``): leaves ``(K, M, B / M, …)``.

    Epoch ``k`` uses ``jax.random.split(key, num_epochs)[k]`` (see :func:`minibatches`).
    """
    check_int("epoch_minibatches", "num_epochs", num_epochs, 1, 1_000_000)
    keys = jax.random.split(key, num_epochs)
    return jax.vmap(lambda k: minibatches(k, tree, num_minibatches))(keys)


def scan_minibatches(
    step: Callable[[C, Any], tuple[C, Any]],
    carry: C,
    key: Array,
    tree: Any,
    num_epochs: int,
    num_minibatches: int,
) -> tuple[C, Any]:
    """Run ``step(carry, minibatch) -> (carry, out)`` over every minibatch of every epoch.

    The minibatches are those of :func:`epoch_minibatches` (leaves ``(B / M, …)`` each), in
    order: epoch 0's ``M`` minibatches, then epoch 1's, … The shuffles are drawn one epoch at a
    time inside the scan, so only one epoch's copy of the data is held at once.

    Returns:
        The final carry and the ``out`` of every step, stacked ``(K, M, …)``.
    """
    check_int("scan_minibatches", "num_epochs", num_epochs, 1, 1_000_000)
    _check_split(tree, num_minibatches, "scan_minibatches")  # before tracing the scan

    def epoch(c: C, k: Array) -> tuple[C, Any]:
        return jax.lax.scan(step, c, minibatches(k, tree, num_minibatches))

    return jax.lax.scan(epoch, carry, jax.random.split(key, num_epochs))

"""A run's memory, estimated from shapes before anything is compiled or allocated.

Every learner gets the same estimate, computed without running anything:

- **state**: the bytes of the training state of every seed — populations, networks, optimiser
  moments, replay buffers, environment states — from ``jax.eval_shape(vmap(algo.init))``; a
  learner that knows better reports its own figure through an optional
  ``memory_bytes(n_seeds) -> int`` method (e.g. DQN's replay buffers), and the larger of the two
  is used;
- **working**: the largest array one chunk of every seed creates (rollouts × seeds, a
  generation's team episodes, a minibatch's activations, the stacked metrics), read from the
  chunk's jaxpr (tracing, not compiling) — a lower bound of what XLA must hold at once besides
  the input state;
- **metrics**: one chunk's per-update metrics of every seed.

A chunk holds its input state while it builds its output state (the jitted call does not
donate its input), so a run needs at least ``state + max(state, working) + metrics`` bytes.
:func:`check_run_memory` refuses a run above the memory the device reports (``bytes_limit``),
else the machine's RAM, with every figure in the message — in seconds, where the allocation
itself could take minutes, swap, or hang. ``train`` checks the state part before ``init``
allocates anything and the whole figure when a chunk size is first traced, before it compiles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import numpy as np

from spacemarl.algos.api import Algorithm
from spacemarl.algos.common.replay import available_memory_bytes, format_bytes


def tree_bytes(tree: Any) -> int:
    """Bytes of every array leaf of ``tree`` (arrays or ``ShapeDtypeStruct`` s)."""
    return int(
        sum(
            int(np.prod(leaf.shape, dtype=np.int64)) * np.dtype(leaf.dtype).itemsize
            for leaf in jax.tree_util.tree_leaves(tree)
            if hasattr(leaf, "shape") and hasattr(leaf, "dtype")
        )
    )


def _aval_bytes(var: Any) -> int:
    aval = getattr(var, "aval", None)
    shape, dtype = getattr(aval, "shape", None), getattr(aval, "dtype", None)
    if shape is None or dtype is None:
        return 0
    try:
        itemsize = np.dtype(dtype).itemsize
    except TypeError:  # extended dtypes (typed PRNG keys): count their base words
        itemsize = 8
    return int(np.prod(shape, dtype=np.int64)) * itemsize


def _sub_jaxprs(value: Any) -> list[Any]:
    """The jaxprs nested in an equation parameter (scan/while bodies, cond branches, calls)."""
    if isinstance(value, jax.extend.core.ClosedJaxpr):
        return [value.jaxpr]
    if isinstance(value, jax.extend.core.Jaxpr):
        return [value]
    if isinstance(value, tuple | list):
        return [j for item in value for j in _sub_jaxprs(item)]
    return []


def largest_intermediate(jaxpr: Any) -> int:
    """Bytes of the largest value any equation of ``jaxpr`` (or of a nested jaxpr) produces."""
    best = 0
    stack = [jaxpr]
    while stack:
        current = stack.pop()
        for eqn in current.eqns:
            for var in eqn.outvars:
                best = max(best, _aval_bytes(var))
            for value in eqn.params.values():
                stack.extend(_sub_jaxprs(value))
    return best


@dataclass(frozen=True)
class MemoryEstimate:
    """The memory of one run (bytes), every seed together.

    Attributes:
        seeds: the seeds trained at once.
        state: the training state of every seed (the larger of its shapes and the learner's
            own ``memory_bytes``).
        working: the largest intermediate array of one chunk of every seed (0 until the
            chunk has been traced).
        metrics: one chunk's per-update metrics of every seed.
    """

    seeds: int
    state: int
    working: int = 0
    metrics: int = 0

    @property
    def total(self) -> int:
        """``state + max(state, working) + metrics``: while a chunk runs its input state is
        held, and beside it the output state or the chunk's largest array, whichever is larger
        (a lower bound: a run above it cannot fit)."""
        return self.state + max(self.state, self.working) + self.metrics

    def describe(self) -> str:
        """The figures in words, for messages."""
        text = (
            f"at least {format_bytes(self.total)} for {self.seeds} seed(s): the training state "
            f"{format_bytes(self.state)} (held as a chunk's input beside its output)"
        )
        if self.working == 0 and self.metrics == 0:
            return text + "; the chunk is not traced yet"
        return (
            f"{text}, the largest array of a chunk {format_bytes(self.working)}, a chunk's "
            f"metrics {format_bytes(self.metrics)}"
        )


def state_bytes(algo: Algorithm[Any], state_shapes: Any, seeds: int) -> int:
    """Bytes of the training state: its shapes, or the learner's ``memory_bytes(seeds)``
    where it reports more."""
    figure = tree_bytes(state_shapes)
    own = getattr(algo, "memory_bytes", None)
    if callable(own):
        figure = max(figure, int(own(seeds)))
    return figure


def estimate_memory(algo: Algorithm[Any], params: Any, keys: Any, chunk: int) -> MemoryEstimate:
    """Estimate the memory of training ``algo`` from ``keys (seeds, 2)`` in chunks of ``chunk``.

    Only traces (``eval_shape``, ``make_jaxpr``): nothing is compiled or allocated. The
    pipeline reads the same figures from the traces it makes anyway (``train``), so there it
    costs nothing.
    """
    seeds = int(np.shape(keys)[0])
    state = jax.eval_shape(jax.vmap(algo.init, in_axes=(0, None)), keys, params)
    closed, shapes = jax.make_jaxpr(jax.vmap(lambda s: algo.run(s, int(chunk))), return_shape=True)(
        state
    )
    return MemoryEstimate(
        seeds=seeds,
        state=state_bytes(algo, state, seeds),
        working=largest_intermediate(closed.jaxpr),
        metrics=tree_bytes(shapes[1]),
    )


def check_run_memory(
    estimate: MemoryEstimate, what: str, available: int | None = None
) -> MemoryEstimate:
    """Raise ``MemoryError`` with every figure if ``estimate`` exceeds ``available`` bytes.

    ``available`` defaults to the device's ``bytes_limit``, else the machine's RAM
    (:func:`~spacemarl.algos.common.replay.available_memory_bytes`).
    """
    limit = available_memory_bytes() if available is None else int(available)
    if estimate.total > limit:
        raise MemoryError(
            f"{what} needs {estimate.describe()}; only {format_bytes(limit)} is available. "
            "Lower the seeds, the population or network sizes, the number of environments, the "
            "buffer capacity or the chunk"
        )
    return estimate

"""The thin Python driver that runs a jitted ``run`` in chunks with a progress bar.

After every chunk it checks, before the chunk is handed on (so before any checkpoint of it is
written), that the metrics and the training state are finite: a floating metric or state leaf
that is NaN, or infinite where the initial state was finite (an infinite communication radius
held in the state is a setting, not a failure), stops the run with ``FloatingPointError``
naming the leaf. An allocation the device cannot serve (``RESOURCE_EXHAUSTED``) surfaces as a
``MemoryError`` naming the chunk, never as a hang.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

Array = jax.Array
ChunkFn = Callable[[Any, int], tuple[Any, Any]]
Callback = Callable[[int, Any, Any], None]


def check_finite(metrics: Any, where: str) -> None:
    """Raise ``FloatingPointError`` naming the metric if any floating metric is NaN or inf."""
    flat = jax.tree_util.tree_flatten_with_path(metrics)[0]
    for path, leaf in flat:
        arr = np.asarray(leaf)
        if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
            name = jax.tree_util.keystr(path)
            raise FloatingPointError(
                f"{where}: metric {name} became NaN or inf; run stopped (the state of this "
                "chunk is dropped: the last checkpoint written is the last good one)"
            )


def _floating_leaves(tree: Any) -> tuple[list[str], list[Any]]:
    """Names (``keystr`` paths) and values of the floating-point leaves of ``tree``."""
    flat = jax.tree_util.tree_flatten_with_path(tree)[0]
    kept = [(p, x) for p, x in flat if jnp.issubdtype(jnp.result_type(x), jnp.inexact)]
    return [jax.tree_util.keystr(p) for p, _ in kept], [x for _, x in kept]


@jax.jit
def _nan_inf_flags(leaves: list[Any]) -> tuple[Array, Array]:
    """Per leaf: whether it holds a NaN and whether it holds an infinity (``(L,) bool`` each);
    one small jitted reduction on the device, so the state never travels to the host."""
    if not leaves:
        return jnp.zeros((0,), bool), jnp.zeros((0,), bool)
    nan = jnp.stack([jnp.any(jnp.isnan(x)) for x in leaves])
    inf = jnp.stack([jnp.any(jnp.isinf(x)) for x in leaves])
    return nan, inf


class StateGuard:
    """Checks a training state for NaN, and for infinities where the initial state had none.

    Args:
        initial: the state the run starts from (its infinite leaves are settings, e.g. an
            environment parameter ``communication_radius = inf`` held in the state).
    """

    def __init__(self, initial: Any) -> None:
        names, leaves = _floating_leaves(initial)
        nan, inf = (np.asarray(a) for a in _nan_inf_flags(leaves))
        self.names = names
        self.infinite_before = inf
        if nan.any():
            first = names[int(np.argmax(nan))]
            raise FloatingPointError(
                f"the initial training state holds NaN at {first}; check the config and the "
                "environment parameters"
            )

    def check(self, state: Any, where: str) -> None:
        """Raise ``FloatingPointError`` naming the first leaf of ``state`` that went bad."""
        names, leaves = _floating_leaves(state)
        nan, inf = (np.asarray(a) for a in _nan_inf_flags(leaves))
        # another structure than the initial state's: judge NaN only
        bad = nan if names != self.names else nan | (inf & ~self.infinite_before)
        if bad.any():
            first = names[int(np.argmax(bad))]
            kind = "NaN" if nan[int(np.argmax(bad))] else "inf"
            raise FloatingPointError(
                f"{where}: training state {first} became {kind}; run stopped (the state of this "
                "chunk is dropped: the last checkpoint written is the last good one)"
            )


def _is_out_of_memory(error: BaseException) -> bool:
    text = str(error)
    return "RESOURCE_EXHAUSTED" in text or "Out of memory" in text


def run_chunked(
    run: ChunkFn,
    state: Any,
    total: int,
    chunk: int,
    *,
    description: str = "training",
    progress: bool = True,
    on_chunk: Callback | None = None,
    update_axis: int = 0,
    start: int = 0,
    max_chunks: int | None = None,
    check_state: bool = True,
    memory_note: str = "",
) -> tuple[Any, Any]:
    """Call ``run(state, n)`` until ``total`` updates are done, ``chunk`` at a time.

    Args:
        run: jitted ``(state, n) -> (state, metrics stacked over n updates)`` (``n`` static).
        state: the training state (possibly batched over seeds).
        total: number of updates.
        chunk: updates per call (the last call may be shorter).
        description: progress-bar label.
        progress: draw a progress bar on stderr.
        on_chunk: ``on_chunk(done, state, metrics_of_chunk)`` after each chunk (logging,
            checkpoints, evaluation).
        update_axis: the axis along which ``run`` stacks updates (1 when vmapped over seeds).
        start: updates already done (a resumed run); the loop runs ``total − start`` more.
        max_chunks: stop after this many chunks in this call (``None``: run to ``total``).
        check_state: check the state after every chunk (:class:`StateGuard`), not only the
            metrics.
        memory_note: appended to the ``MemoryError`` of a failed allocation (e.g. the run's
            memory estimate).

    Returns:
        The final state and the metrics of all updates concatenated along ``update_axis``.

    Raises:
        FloatingPointError: a metric or a state leaf became NaN or inf (named).
        MemoryError: the device could not allocate a chunk's buffers.
    """
    if total < 0 or chunk < 1:
        raise ValueError(f"run_chunked: total = {total} must be ≥ 0 and chunk = {chunk} ≥ 1")
    if not 0 <= start <= total:
        raise ValueError(f"run_chunked: start = {start} must lie in [0, total = {total}]")
    guard = StateGuard(state) if check_state else None
    collected: list[Any] = []
    done = start
    bar_args = {"total": total, "initial": start, "desc": description, "unit": "upd"}
    with tqdm(**bar_args, disable=not progress, leave=True) as bar:
        while done < total and (max_chunks is None or len(collected) < max_chunks):
            n = min(chunk, total - done)
            chunk_number = done // chunk + 1  # every chunk but the last is full
            where = f"{description}: chunk {chunk_number} (updates {done + 1}–{done + n})"
            try:
                state, metrics = run(state, n)
                metrics = jax.device_get(metrics)
            except jax.errors.JaxRuntimeError as error:
                if not _is_out_of_memory(error):
                    raise
                raise MemoryError(
                    f"{where}: the device could not allocate the chunk's buffers ({error})"
                    + (f"; {memory_note}" if memory_note else "")
                ) from None
            # before on_chunk: a NaN chunk never overwrites the last good checkpoint
            check_finite(metrics, where)
            if guard is not None:
                guard.check(state, where)
            done += n
            collected.append(metrics)
            if on_chunk is not None:
                on_chunk(done, state, metrics)
            bar.update(n)
    if not collected:
        return state, None
    merged = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=update_axis), *collected)
    return state, merged

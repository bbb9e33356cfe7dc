"""The thin Python driver that runs a jitted ``run`` in chunks with a progress bar."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from tqdm.auto import tqdm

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

    Returns:
        The final state and the metrics of all updates concatenated along ``update_axis``.
    """
    if total < 0 or chunk < 1:
        raise ValueError(f"run_chunked: total = {total} must be ≥ 0 and chunk = {chunk} ≥ 1")
    if not 0 <= start <= total:
        raise ValueError(f"run_chunked: start = {start} must lie in [0, total = {total}]")
    collected: list[Any] = []
    done = start
    bar_args = {"total": total, "initial": start, "desc": description, "unit": "upd"}
    with tqdm(**bar_args, disable=not progress, leave=True) as bar:
        while done < total and (max_chunks is None or len(collected) < max_chunks):
            n = min(chunk, total - done)
            state, metrics = run(state, n)
            metrics = jax.device_get(metrics)
            # before on_chunk: a NaN chunk never overwrites the last good checkpoint
            chunk_number = done // chunk + 1  # every chunk but the last is full
            where = f"{description}: chunk {chunk_number} (updates {done + 1}–{done + n})"
            check_finite(metrics, where)
            done += n
            collected.append(metrics)
            if on_chunk is not None:
                on_chunk(done, state, metrics)
            bar.update(n)
    if not collected:
        return state, None
    merged = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=update_axis), *collected)
    return state, merged

"""Training any learner from a :class:`RunSpec`: chunked, vmapped over seeds, resumable.

``train(spec)`` builds the environment and the learner, initialises every seed's training
state (vmapped) and runs ``spec.updates`` updates as ``jit(vmap(algo.run))`` calls of
``spec.chunk`` updates each (one compilation per chunk size: at most two), with a progress bar.
With a ``run_dir`` it keeps there, atomically rewritten:

- ``spec.json`` — the spec (written before anything trains, so a folder names its run);
- ``metrics.json`` — the learning curves so far (:func:`~spacemarl.pipeline.curves.
  learning_curves`) and the updates done, after every chunk;
- ``checkpoint.msgpack`` — the whole training state of every seed (networks, optimiser or
  populations, environment states, replay, keys, counters) and the per-update metrics so far,
  as flax msgpack (never pickle), every ``checkpoint_every`` chunks and after the last.

``resume=True`` continues from the checkpoint and is bit-identical to an uninterrupted run
(the same chunks with the same keys), also after the process was killed. A chunk whose metrics
or state turn NaN or inf stops the run before anything of it is written, so the checkpoint on
disk is the last good one. A folder whose ``spec.json`` describes another run is refused.

Before anything is allocated or compiled the run's memory is estimated
(:mod:`spacemarl.pipeline.memory`) and a run that cannot fit is refused with the figures; the
output folder is checked before anything compiles. A checkpoint carries the SHA-256 of its
content and is verified when read: the checksum, every leaf's shape and dtype against what
``init`` builds for the spec, the updates done within the spec's budget and on a chunk
boundary, the environment parameters it holds equal to the spec's, no NaN (nor an infinity
where ``init`` builds finite values) — each refusal names the file and the field.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from spacemarl.algos.api import Algorithm, Metrics
from spacemarl.algos.common.driver import StateGuard, run_chunked
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int
from spacemarl.pipeline.curves import learning_curves
from spacemarl.pipeline.memory import (
    MemoryEstimate,
    check_run_memory,
    largest_intermediate,
    state_bytes,
    tree_bytes,
)
from spacemarl.pipeline.spec import RunSpec, build
from spacemarl.storage import (
    check_writable_dir,
    read_checked_pytree,
    read_json,
    save_checked_pytree,
    write_json_atomic,
)

CHECKPOINT = "checkpoint.msgpack"
SPEC_FILE = "spec.json"
METRICS_FILE = "metrics.json"
METRICS_FORMAT = "spacemarl.metrics/1"


@dataclass
class TrainResult:
    """A finished (or partly finished) run.

    Attributes:
        spec: the run.
        env, params, algo: its environment, parameters and learner.
        state: the training state of every seed (leaves ``(seeds, …)``).
        metrics: the per-update :class:`~spacemarl.algos.api.Metrics` of the updates done,
            NumPy leaves ``(seeds, updates_done, …)``.
        done: updates done (``spec.updates`` unless stopped by ``max_chunks``).
    """

    spec: RunSpec
    env: MultiAgentEnv[Any, Any]
    params: Any
    algo: Algorithm[Any]
    state: Any
    metrics: Metrics
    done: int

    def policies(self) -> Any:
        """Every seed's ``policy_params`` (leaves ``(seeds, …)``): what is saved and evaluated."""
        return jax.vmap(self.algo.policy_params)(self.state)

    def curves(self) -> dict[str, Any]:
        """The learning curves, averaged over blocks of ``spec.log_every`` updates."""
        return learning_curves(self.metrics, self.spec.log_every)


def init_states(spec: RunSpec, algo: Algorithm[Any], params: Any) -> Any:
    """The initial training state of every seed of ``spec`` (leaves ``(seeds, …)``)."""
    return jax.jit(jax.vmap(algo.init, in_axes=(0, None)))(spec.seed_keys(), params)


class ChunkRunner:
    """``jit(vmap(algo.run(·, n)))``, compiled once per chunk size ``n``.

    Args:
        algo: the learner.
        on_trace: called with the traced chunk (``jax.stages.Traced``) and ``n`` when a chunk
            size is first traced — before it compiles (the memory check); the call then reuses
            that trace.
    """

    def __init__(self, algo: Algorithm[Any], on_trace: Any = None) -> None:
        self.algo = algo
        self.on_trace = on_trace
        self.compiled: dict[int, Any] = {}

    def __call__(self, state: Any, n: int) -> tuple[Any, Metrics]:
        """Run ``n`` updates of every seed; metrics leaves ``(seeds, n, …)``."""
        if n not in self.compiled:
            algo = self.algo
            jitted = jax.jit(jax.vmap(lambda s: algo.run(s, n)))
            if self.on_trace is not None:
                self.on_trace(jitted.trace(state), n)  # jit reuses this trace when called
            self.compiled[n] = jitted
        return self.compiled[n](state)


def initial_state(
    spec: RunSpec, algo: Algorithm[Any], params: Any, available: int | None = None
) -> tuple[Any, MemoryEstimate]:
    """The initial state of every seed, after checking that the state fits in memory.

    The state's shapes come from the trace ``jit`` makes anyway, so the check is free; it runs
    before ``init`` allocates anything. Returns the state and the estimate so far.
    """
    init = jax.jit(jax.vmap(algo.init, in_axes=(0, None)))
    keys = spec.seed_keys()
    traced = init.trace(keys, params)
    estimate = MemoryEstimate(spec.seeds, state_bytes(algo, traced.out_info, spec.seeds))
    check_run_memory(estimate, spec.label(), available)
    return init(keys, params), estimate


def metrics_template(algo: Algorithm[Any], state: Any, updates: int) -> Metrics:
    """Zeros shaped like ``updates`` updates of metrics of the batched ``state``."""
    seeds = jax.tree_util.tree_leaves(state)[0].shape[0]
    single = jax.tree_util.tree_map(lambda x: x[0], state)
    shapes = jax.eval_shape(lambda s: algo.update(s)[1], single)
    return jax.tree_util.tree_map(lambda s: np.zeros((seeds, updates, *s.shape), s.dtype), shapes)


def _concat(history: list[Any]) -> Any:
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=1), *history)


def _check_folder(run_dir: Path, spec: RunSpec, resume: bool) -> bool:
    """Refuse a folder of another run; True when it holds a checkpoint to resume."""
    stored = run_dir / SPEC_FILE
    checkpoint = run_dir / CHECKPOINT
    if stored.exists():
        saved, asked = read_json(stored), spec.to_json()
        if saved != asked:
            differ = sorted(k for k in set(saved) | set(asked) if saved.get(k) != asked.get(k))
            shown = "; ".join(
                f"{k}: stored {saved.get(k)!r}, asked {asked.get(k)!r}" for k in differ
            )
            raise ValueError(f"{run_dir}: the folder belongs to another training spec ({shown})")
    if checkpoint.exists() and not resume:
        raise FileExistsError(
            f"{run_dir} holds a checkpoint of this run; pass resume=True (--resume) to continue "
            "it, or choose another folder"
        )
    return checkpoint.exists()


def _env_params_fields(template: Any, restored: Any, params: Any) -> list[tuple[str, Any, Any]]:
    """``(field, stored, expected)`` of every environment-parameter leaf held in the state."""
    kind = type(params)

    def is_params(x: Any) -> bool:
        return isinstance(x, kind)

    out = []
    flat_t = jax.tree_util.tree_flatten_with_path(template, is_leaf=is_params)[0]
    flat_r = jax.tree_util.tree_leaves(restored, is_leaf=is_params)
    for (where, want), got in zip(flat_t, flat_r, strict=True):
        if not is_params(want):
            continue
        inner_t = jax.tree_util.tree_flatten_with_path(want)[0]
        inner_r = jax.tree_util.tree_leaves(got)
        for (field, w), g in zip(inner_t, inner_r, strict=True):
            name = f"{jax.tree_util.keystr(where)}{jax.tree_util.keystr(field)}"
            out.append((name, g, w))
    return out


def load_checkpoint(
    path: str | Path,
    algo: Algorithm[Any],
    state_template: Any,
    spec: RunSpec | None = None,
    params: Any = None,
) -> tuple[Any, Metrics | None, int]:
    """Read and verify a checkpoint written by :func:`train`: ``(state, metrics, updates done)``.

    Verified, each refusal a ``ValueError`` naming the file and the field: the SHA-256 written
    with it; every leaf's shape and dtype against ``state_template`` (the batched initial state
    of the same spec); with ``spec``, the updates done within ``[1, spec.updates]`` and on a
    chunk boundary; with ``params``, every environment parameter held in the state equal to
    the spec's; no NaN in the state or the metrics, and no infinity where the initial state is
    finite.
    """
    raw = read_checked_pytree(path)
    if not isinstance(raw, dict) or not {"state", "metrics", "done"} <= set(raw):
        raise ValueError(f"{path}: not a training checkpoint (keys state, metrics, done expected)")
    done_raw = np.asarray(raw["done"])
    if done_raw.shape != () or not np.issubdtype(done_raw.dtype, np.integer):
        raise ValueError(f"{path}: checkpoint field done = {raw['done']!r} is not an integer")
    done = int(done_raw)
    if spec is not None:
        if not 1 <= done <= spec.updates:
            raise ValueError(
                f"{path}: checkpoint field done = {done} is outside this run's budget "
                f"[1, updates = {spec.updates}]"
            )
        if done != spec.updates and done % spec.chunk:
            raise ValueError(
                f"{path}: checkpoint field done = {done} is not on a chunk boundary "
                f"(chunk = {spec.chunk}) nor the end of the run ({spec.updates})"
            )
    template = {
        "state": state_template,
        "metrics": metrics_template(algo, state_template, done),
        "done": np.int64(0),
    }
    try:
        restored = serialization.from_state_dict(template, raw)
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(
            f"{path}: the checkpoint does not fit this run's state ({error})"
        ) from None
    flat_t = jax.tree_util.tree_flatten_with_path(template)[0]
    flat_r = jax.tree_util.tree_leaves(restored)
    for (where, want), got in zip(flat_t, flat_r, strict=True):
        if np.shape(got) != np.shape(want) or np.asarray(got).dtype != np.asarray(want).dtype:
            raise ValueError(
                f"{path}: checkpoint leaf {jax.tree_util.keystr(where)} has shape "
                f"{np.shape(got)} {np.asarray(got).dtype}; this run expects {np.shape(want)} "
                f"{np.asarray(want).dtype}"
            )
    if params is not None:
        for name, got, want in _env_params_fields(state_template, restored["state"], params):
            if not np.array_equal(np.asarray(got), np.asarray(want)):
                shown = np.asarray(got).ravel()[:4].tolist()
                expected = np.asarray(want).ravel()[:4].tolist()
                raise ValueError(
                    f"{path}: checkpoint environment parameter {name} = {shown} differs from "
                    f"the spec's {expected}; a checkpoint never replaces the spec's environment"
                )
    try:
        StateGuard(state_template).check(restored["state"], f"{path}: checkpoint")
        StateGuard(template["metrics"]).check(restored["metrics"], f"{path}: checkpoint metrics")
    except FloatingPointError as error:
        raise ValueError(f"{str(error).split('; run stopped')[0]}: refused") from None
    state = jax.tree_util.tree_map(jax.numpy.asarray, restored["state"])
    metrics = jax.tree_util.tree_map(np.asarray, restored["metrics"]) if done else None
    return state, metrics, done


def write_metrics(run_dir: Path, spec: RunSpec, metrics: Metrics, done: int) -> Path:
    """Rewrite ``metrics.json``: the curves of the ``done`` updates so far."""
    return write_json_atomic(
        run_dir / METRICS_FILE,
        {
            "format": METRICS_FORMAT,
            "done": done,
            "updates": spec.updates,
            "curves": learning_curves(metrics, spec.log_every),
        },
    )


def train(
    spec: RunSpec,
    run_dir: str | Path | None = None,
    *,
    progress: bool = True,
    resume: bool = False,
    checkpoint_every: int = 1,
    max_chunks: int | None = None,
    description: str | None = None,
    available_memory: int | None = None,
    on_metrics: Callable[[Path, int], None] | None = None,
) -> TrainResult:
    """Train ``spec``'s learner on its environment, every seed vmapped in one jitted call.

    Args:
        spec: the run.
        run_dir: where ``spec.json``, ``metrics.json`` and ``checkpoint.msgpack`` are kept
            (``None``: nothing is written, nothing can be resumed).
        progress: draw a progress bar (updates).
        resume: continue from ``run_dir``'s checkpoint if it has one (else start afresh).
        checkpoint_every: write the checkpoint every this many chunks (and after the last
            chunk of this call).
        max_chunks: run at most this many chunks in this call (the rest on a later resume).
        description: the progress bar's label (default ``spec.label()``).
        available_memory: bytes the run may use (default: the device's limit, else the
            machine's RAM); a run estimated above it is refused before anything is allocated.
        on_metrics: called as ``on_metrics(run_dir, done)`` after each chunk's
            ``metrics.json`` is written (e.g. live TensorBoard scalars); needs ``run_dir``.

    Returns:
        The :class:`TrainResult` (``done < spec.updates`` only when ``max_chunks`` stopped it).

    Raises:
        ValueError: ``run_dir`` belongs to another spec, cannot be written, holds a checkpoint
            that fails verification (named), or ``resume`` without ``run_dir``.
        FileExistsError: ``run_dir`` holds a checkpoint and ``resume`` is False.
        FloatingPointError: a metric or a state leaf turned NaN or inf (names it; the
            checkpoint on disk is the last good one).
        MemoryError: the run cannot fit in memory (with the estimate), or an allocation failed.
    """
    check_int("train", "checkpoint_every", checkpoint_every, 1)
    if max_chunks is not None:
        check_int("train", "max_chunks", max_chunks, 1)
    if resume and run_dir is None:
        raise ValueError("train: resume=True needs a run_dir holding the checkpoint")
    if on_metrics is not None and run_dir is None:
        raise ValueError("train: on_metrics needs a run_dir (it reads the metrics written there)")
    folder = Path(run_dir) if run_dir is not None else None
    if folder is not None:
        check_writable_dir(folder, "run folder")  # before anything compiles
    # before anything is built: a folder of another run is refused as such
    has_checkpoint = folder is not None and _check_folder(folder, spec, resume)
    env, params, algo = build(spec)
    state, estimate = initial_state(spec, algo, params, available_memory)
    done = 0
    history: list[Any] = []
    if folder is not None:
        if has_checkpoint:
            state, metrics, done = load_checkpoint(
                folder / CHECKPOINT, algo, state, spec=spec, params=params
            )
            if metrics is not None:
                history.append(metrics)
        # the spec first: a checkpoint or metrics file always has its spec beside it
        write_json_atomic(folder / SPEC_FILE, spec.to_json())
    chunks = [0]

    def on_chunk(finished: int, s: Any, chunk_metrics: Any) -> None:
        history.append(chunk_metrics)
        chunks[0] += 1
        if folder is None:
            return
        merged = _concat(history)
        history[:] = [merged]
        write_metrics(folder, spec, merged, finished)
        if on_metrics is not None:
            on_metrics(folder, finished)
        last = finished >= spec.updates or chunks[0] == max_chunks
        if last or chunks[0] % checkpoint_every == 0:
            save_checked_pytree(
                folder / CHECKPOINT, {"state": s, "metrics": merged, "done": finished}
            )

    estimates = [estimate]

    def check_chunk_memory(traced: Any, n: int) -> None:
        # the whole figure, from the chunk's own trace, before it compiles
        estimates[0] = dataclasses.replace(
            estimates[0],
            working=max(estimates[0].working, largest_intermediate(traced.jaxpr.jaxpr)),
            metrics=max(estimates[0].metrics, tree_bytes(traced.out_info[1])),
        )
        check_run_memory(estimates[0], f"{spec.label()} (chunks of {n} updates)", available_memory)

    state, _ = run_chunked(
        ChunkRunner(algo, on_trace=check_chunk_memory),
        state,
        spec.updates,
        spec.chunk,
        description=description or spec.label(),
        progress=progress,
        on_chunk=on_chunk,
        update_axis=1,
        start=done,
        max_chunks=max_chunks,
        memory_note=f"estimated {estimates[0].describe()}",
    )
    metrics = _concat(history) if history else metrics_template(algo, state, 0)
    updates_done = int(np.shape(metrics.episodes.finished)[1])
    return TrainResult(spec, env, params, algo, state, metrics, updates_done)


def read_metrics(run_dir: str | Path) -> dict[str, Any]:
    """The ``metrics.json`` of a run folder (curves so far, updates done)."""
    data = read_json(Path(run_dir) / METRICS_FILE)
    if data.get("format") != METRICS_FORMAT:
        raise ValueError(f"{run_dir}: {METRICS_FILE} is not a {METRICS_FORMAT} file")
    return dict(data)


def read_spec(run_dir: str | Path) -> RunSpec:
    """The :class:`RunSpec` stored in a run folder's ``spec.json``."""
    path = Path(run_dir) / SPEC_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {SPEC_FILE} — is this a spacemarl run folder?")
    return RunSpec.from_json(json.loads(path.read_text()))

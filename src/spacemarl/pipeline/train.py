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
turn NaN or inf stops the run before anything of it is written, so the checkpoint on disk is
the last good one. A folder whose ``spec.json`` describes another run is refused.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from spacemarl.algos.api import Algorithm, Metrics
from spacemarl.algos.common.driver import run_chunked
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int
from spacemarl.pipeline.curves import learning_curves
from spacemarl.pipeline.spec import RunSpec, build
from spacemarl.storage import read_json, save_pytree, write_json_atomic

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
    """``jit(vmap(algo.run(·, n)))``, compiled once per chunk size ``n``."""

    def __init__(self, algo: Algorithm[Any]) -> None:
        self.algo = algo
        self.compiled: dict[int, Any] = {}

    def __call__(self, state: Any, n: int) -> tuple[Any, Metrics]:
        """Run ``n`` updates of every seed; metrics leaves ``(seeds, n, …)``."""
        if n not in self.compiled:
            algo = self.algo
            self.compiled[n] = jax.jit(jax.vmap(lambda s: algo.run(s, n)))
        return self.compiled[n](state)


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


def load_checkpoint(
    path: str | Path, algo: Algorithm[Any], state_template: Any
) -> tuple[Any, Metrics | None, int]:
    """Read a checkpoint written by :func:`train`: ``(state, metrics so far, updates done)``.

    Every leaf is checked against the shapes and dtypes of ``state_template`` (the batched
    initial state of the same spec), so a file of another learner setting is refused.
    """
    raw = serialization.msgpack_restore(Path(path).read_bytes())
    done = int(raw["done"])
    template = {
        "state": state_template,
        "metrics": metrics_template(algo, state_template, done),
        "done": np.int64(0),
    }
    restored = serialization.from_state_dict(template, raw)
    flat_t = jax.tree_util.tree_flatten_with_path(template)[0]
    flat_r = jax.tree_util.tree_leaves(restored)
    for (where, want), got in zip(flat_t, flat_r, strict=True):
        if np.shape(got) != np.shape(want) or np.asarray(got).dtype != np.asarray(want).dtype:
            raise ValueError(
                f"{path}: checkpoint leaf {jax.tree_util.keystr(where)} has shape "
                f"{np.shape(got)} {np.asarray(got).dtype}; this run expects {np.shape(want)} "
                f"{np.asarray(want).dtype}"
            )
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

    Returns:
        The :class:`TrainResult` (``done < spec.updates`` only when ``max_chunks`` stopped it).

    Raises:
        ValueError: ``run_dir`` belongs to another spec, or ``resume`` without ``run_dir``.
        FileExistsError: ``run_dir`` holds a checkpoint and ``resume`` is False.
        FloatingPointError: a metric turned NaN or inf (names it; the checkpoint on disk is
            the last good one).
    """
    check_int("train", "checkpoint_every", checkpoint_every, 1)
    if max_chunks is not None:
        check_int("train", "max_chunks", max_chunks, 1)
    if resume and run_dir is None:
        raise ValueError("train: resume=True needs a run_dir holding the checkpoint")
    folder = Path(run_dir) if run_dir is not None else None
    # before anything is built: a folder of another run is refused as such
    has_checkpoint = folder is not None and _check_folder(folder, spec, resume)
    env, params, algo = build(spec)
    state = init_states(spec, algo, params)
    done = 0
    history: list[Any] = []
    if folder is not None:
        if has_checkpoint:
            state, metrics, done = load_checkpoint(folder / CHECKPOINT, algo, state)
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
        last = finished >= spec.updates or chunks[0] == max_chunks
        if last or chunks[0] % checkpoint_every == 0:
            save_pytree(folder / CHECKPOINT, {"state": s, "metrics": merged, "done": finished})

    state, _ = run_chunked(
        ChunkRunner(algo),
        state,
        spec.updates,
        spec.chunk,
        description=description or spec.label(),
        progress=progress,
        on_chunk=on_chunk,
        update_axis=1,
        start=done,
        max_chunks=max_chunks,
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

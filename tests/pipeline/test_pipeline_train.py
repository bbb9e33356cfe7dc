"""train(spec) for any learner: chunked, vmapped, checkpointed, resumed bit-identically."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pipeline.tiny import assert_trees_equal, corridor_a2c
from spacemarl.algos.a2c import A2C
from spacemarl.pipeline import CHECKPOINT, build, read_spec, train
from spacemarl.pipeline.train import METRICS_FILE, SPEC_FILE, ChunkRunner, read_metrics
from spacemarl.storage import read_checked_pytree


def _done(path: Path) -> int:
    return int(read_checked_pytree(path)["done"])


def test_interrupted_and_resumed_run_is_bit_identical(tmp_path: Path) -> None:
    spec = corridor_a2c()
    whole = train(spec, progress=False)
    assert whole.done == 6
    assert np.asarray(whole.metrics.episodes.returns).shape == (2, 6, 2)  # seeds, updates, agents
    assert np.asarray(whole.metrics.learner.policy_loss).shape == (2, 6)
    assert np.asarray(whole.state.updates).tolist() == [6, 6]

    first = train(spec, tmp_path, progress=False, max_chunks=1)
    assert first.done == 4 and _done(tmp_path / CHECKPOINT) == 4
    assert read_spec(tmp_path) == spec
    progress = read_metrics(tmp_path)
    assert (progress["done"], progress["updates"]) == (4, 6)
    assert progress["curves"]["updates"] == [2, 4]
    resumed = train(spec, tmp_path, progress=False, resume=True)
    assert resumed.done == 6 and _done(tmp_path / CHECKPOINT) == 6
    assert_trees_equal(resumed.state, whole.state)
    assert_trees_equal(resumed.metrics, whole.metrics)
    assert read_metrics(tmp_path)["curves"] == whole.curves()
    # resuming a finished run trains nothing and returns the same result
    again = train(spec, tmp_path, progress=False, resume=True)
    assert_trees_equal(again.state, whole.state)
    assert_trees_equal(again.metrics, whole.metrics)


def test_seeds_vmapped_equal_each_seed_alone() -> None:
    spec = corridor_a2c(updates=3, chunk=3)
    result = train(spec, progress=False)
    _, params, algo = build(spec)
    for i, key in enumerate(spec.seed_keys()):
        alone, metrics = jax.jit(lambda k: algo.run(algo.init(k, params), 3))(key)
        batched = jax.tree_util.tree_map(lambda x, i=i: x[i], result.state)
        leaves = zip(
            jax.tree_util.tree_leaves(alone), jax.tree_util.tree_leaves(batched), strict=True
        )
        for a, b in leaves:
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(
            np.asarray(metrics.learner.value_loss),
            np.asarray(result.metrics.learner.value_loss)[i],
            rtol=1e-5,
        )


def test_one_compilation_per_chunk_size() -> None:
    spec = corridor_a2c(updates=10, chunk=4)  # chunks 4, 4, 2
    _, params, algo = build(spec)
    runner = ChunkRunner(algo)
    from spacemarl.pipeline.train import init_states

    state = init_states(spec, algo, params)
    for n in (4, 4, 2):
        state, _ = runner(state, n)
    assert sorted(runner.compiled) == [2, 4]


def test_checkpoint_every_and_files(tmp_path: Path) -> None:
    spec = corridor_a2c(updates=12, chunk=2)
    train(spec, tmp_path, progress=False, checkpoint_every=4, max_chunks=3)
    # chunk 3 is this call's last: checkpointed although 3 % 4 != 0
    assert _done(tmp_path / CHECKPOINT) == 6
    assert json.loads((tmp_path / SPEC_FILE).read_text()) == spec.to_json()
    assert json.loads((tmp_path / METRICS_FILE).read_text())["done"] == 6
    raw = read_checked_pytree(tmp_path / CHECKPOINT)
    assert set(raw) == {"state", "metrics", "done"}
    assert np.asarray(raw["state"]["updates"]).tolist() == [6, 6]


def test_folders_of_another_run_are_refused(tmp_path: Path) -> None:
    spec = corridor_a2c()
    train(spec, tmp_path, progress=False, max_chunks=1)
    with pytest.raises(ValueError, match="belongs to another training spec"):
        train(dataclasses.replace(spec, seed=1), tmp_path, progress=False, resume=True)
    with pytest.raises(ValueError, match="belongs to another training spec"):
        train(spec.replace(config={"learning_rate": 1e-2}), tmp_path, resume=True)
    with pytest.raises(FileExistsError, match="resume=True"):
        train(spec, tmp_path, progress=False)
    with pytest.raises(ValueError, match="needs a run_dir"):
        train(spec, progress=False, resume=True)


def test_a_nan_metric_stops_the_run_and_keeps_the_last_good_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = corridor_a2c(updates=8, chunk=2)
    whole = train(spec, progress=False)
    honest = A2C.update

    def poisoned(self: A2C, state: Any) -> Any:
        # the value loss turns NaN from update 5 on, i.e. in chunk 3
        new_state, metrics = honest(self, state)
        bad = jnp.where(new_state.updates >= 5, jnp.nan, metrics.learner.value_loss)
        return new_state, metrics.replace(learner=metrics.learner.replace(value_loss=bad))

    monkeypatch.setattr(A2C, "update", poisoned)
    with pytest.raises(FloatingPointError) as caught:
        train(spec, tmp_path, progress=False)
    message = str(caught.value)
    assert "value_loss" in message and "chunk 3" in message and "updates 5–6" in message
    assert _done(tmp_path / CHECKPOINT) == 4  # chunk 2's checkpoint, not the NaN chunk's
    assert read_metrics(tmp_path)["done"] == 4

    monkeypatch.setattr(A2C, "update", honest)
    resumed = train(spec, tmp_path, progress=False, resume=True)
    assert_trees_equal(resumed.state, whole.state)
    assert_trees_equal(resumed.metrics, whole.metrics)

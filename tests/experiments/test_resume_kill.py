"""A SIGKILLed ``spacemarl train`` resumes bit-identical; a NaN keeps the last good checkpoint."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization

from spacemarl.algos.ccea import CCEA, CCEAConfig
from spacemarl.experiments.training import (
    CHECKPOINT,
    TrainSpec,
    evaluate_teams,
    load_policies,
    train,
)

GENERATIONS = 50  # one generation per chunk: the run outlasts the few ms it takes to kill it
SPEC = TrainSpec(
    env_id="rover-v0",
    preset="paper-fig4",
    overrides={"max_steps": 10, "reward": "difference"},
    config=CCEAConfig(population_size=4, eval_episodes=1),
    seeds=2,
    generations=GENERATIONS,
    chunk=1,
    seed=3,
)
TRAIN_ARGS = [
    "train",
    "--preset",
    "paper-fig4",
    "--reward",
    "difference",
    "--set",
    "max_steps=10",
    "--population-size",
    "4",
    "--eval-episodes",
    "1",
    "--seeds",
    "2",
    "--generations",
    str(GENERATIONS),
    "--chunk",
    "1",
    "--seed",
    "3",
    "--checkpoint-every",
    "1",
    "--no-progress",
]


def _spacemarl(*args: str) -> list[str]:
    return [sys.executable, "-m", "spacemarl.cli.main", *args]


def _checkpoint_done(path: Path) -> int:
    return int(serialization.msgpack_restore(path.read_bytes())["done"])


def test_sigkilled_train_resumes_bit_identical(tmp_path: Path) -> None:
    out, log = tmp_path / "runs", tmp_path / "first.log"
    with log.open("wb") as stderr:
        process = subprocess.Popen(
            _spacemarl(*TRAIN_ARGS, "--out", str(out)), stdout=subprocess.DEVNULL, stderr=stderr
        )
    deadline = time.monotonic() + 240
    checkpoint = None
    try:
        while time.monotonic() < deadline and process.poll() is None:
            found = list(out.glob(f"*/checkpoints/{CHECKPOINT}"))
            if found:
                checkpoint = found[0]
                break
            time.sleep(0.005)
        assert process.poll() is None, f"train ended before it was killed: {log.read_text()}"
        assert checkpoint is not None, "no checkpoint appeared within the deadline"
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.kill()
        process.wait()
    assert process.returncode == -signal.SIGKILL
    run_dir = checkpoint.parents[1]
    killed_at = _checkpoint_done(checkpoint)
    assert 1 <= killed_at < GENERATIONS  # killed mid-run, after at least one checkpoint
    assert not (run_dir / "metrics.json").exists()

    resumed = subprocess.run(
        _spacemarl(*TRAIN_ARGS, "--resume", str(run_dir)),
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert _checkpoint_done(checkpoint) == GENERATIONS

    whole = train(SPEC, progress=False)  # the uninterrupted run, same seed
    loaded = load_policies(run_dir / "policies" / "difference.json")
    assert loaded.spec == SPEC
    np.testing.assert_array_equal(np.asarray(loaded.teams), np.asarray(whole.champion_teams()))
    metrics = json.loads((run_dir / "metrics.json").read_text())
    curve = np.asarray(whole.metrics.champion_objective)
    assert metrics["champion_G_per_generation"] == curve.tolist()
    finals = evaluate_teams(whole.algo, whole.params, whole.champion_teams())
    assert metrics["final_G"] == finals.tolist()
    print(f"killed after {killed_at} of {GENERATIONS} generations")


def test_nan_metric_stops_the_run_and_keeps_the_last_good_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = TrainSpec(
        env_id="rover-v0",
        preset="paper-fig4",
        overrides={"max_steps": 10, "reward": "global"},
        config=CCEAConfig(population_size=4, eval_episodes=1),
        seeds=2,
        generations=8,
        chunk=2,
    )
    whole = train(spec, progress=False)
    honest_run = CCEA._run

    def poisoned(self: CCEA, state, n):  # type: ignore[no-untyped-def]
        # the champion objective turns NaN from generation 5 on, i.e. in chunk 3
        new_state, metrics = honest_run(self, state, n)
        generation = state.generation + jnp.arange(1, n + 1)
        bad = jnp.where(generation >= 5, jnp.nan, metrics.champion_objective)
        return new_state, metrics.replace(champion_objective=bad)

    monkeypatch.setattr(CCEA, "_run", poisoned)
    with pytest.raises(FloatingPointError) as caught:
        train(spec, progress=False, checkpoint_dir=tmp_path, checkpoint_every=1)
    message = str(caught.value)
    assert "champion_objective" in message and "chunk 3" in message
    assert "NaN or inf" in message and "updates 5–6" in message

    ckpt = tmp_path / CHECKPOINT
    raw = serialization.msgpack_restore(ckpt.read_bytes())
    assert int(raw["done"]) == 4  # the checkpoint of chunk 2, not of the NaN chunk
    for leaf in jax.tree_util.tree_leaves(raw["metrics"]):
        arr = np.asarray(leaf)
        assert arr.shape[:2] == (2, 4)
        assert not np.issubdtype(arr.dtype, np.floating) or np.isfinite(arr).all()

    monkeypatch.setattr(CCEA, "_run", honest_run)
    resumed = train(spec, progress=False, checkpoint_dir=tmp_path, resume=True)
    for a, b in zip(
        jax.tree_util.tree_leaves(resumed.state),
        jax.tree_util.tree_leaves(whole.state),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(
        np.asarray(resumed.metrics.champion_objective), np.asarray(whole.metrics.champion_objective)
    )

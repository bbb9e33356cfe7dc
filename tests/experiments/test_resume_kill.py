"""A SIGKILLed ``spacemarl train`` resumes bit-identical, for CCEA (populations) and DQN (replay,
target network, ε schedule): the whole training state is in the checkpoint."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

from spacemarl.pipeline import CHECKPOINT, evaluate_policies, load_policies, read_spec, train
from spacemarl.storage import read_checked_pytree, read_json

UPDATES = 60  # one update per chunk: the run outlasts the few ms it takes to kill it
COMMON = ["--seeds", "2", "--updates", str(UPDATES), "--chunk", "1", "--seed", "3"]
COMMON += ["--eval-episodes", "2", "--checkpoint-every", "1", "--no-progress"]
RUNS = {
    "ccea": [
        *("--algo", "ccea", "--env", "rover-v0", "--preset", "paper-fig4"),
        *("--reward", "difference", "--set", "max_steps=10", "--set", "n_rovers=3"),
        *("--population-size", "4", "--ccea-eval-episodes", "1"),
    ],
    "dqn": [
        *("--algo", "dqn", "--env", "corridor-v0", "--preset", "team"),
        *("--num-envs", "2", "--batch-size", "8", "--learning-starts", "8"),
        *("--buffer-capacity", "64", "--hidden-sizes", "8", "--total-updates", str(UPDATES)),
        *("--epsilon-schedule", "linear", "--epsilon-decay-updates", "30"),
    ],
}


def _spacemarl(*args: str) -> list[str]:
    return [sys.executable, "-m", "spacemarl.cli.main", *args]


def _checkpoint_done(path: Path) -> int:
    return int(read_checked_pytree(path)["done"])


@pytest.mark.parametrize("algo", sorted(RUNS))
def test_sigkilled_train_resumes_bit_identical(algo: str, tmp_path: Path) -> None:
    out, log = tmp_path / "runs", tmp_path / "first.log"
    args = ["train", *RUNS[algo], *COMMON]
    with log.open("wb") as stderr:
        process = subprocess.Popen(
            _spacemarl(*args, "--out", str(out)), stdout=subprocess.DEVNULL, stderr=stderr
        )
    deadline = time.monotonic() + 300
    checkpoint = None
    try:
        while time.monotonic() < deadline and process.poll() is None:
            found = list(out.glob(f"*/{CHECKPOINT}"))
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
    run_dir = checkpoint.parent
    killed_at = _checkpoint_done(checkpoint)
    assert 1 <= killed_at < UPDATES  # killed mid-run, after at least one checkpoint
    assert not (run_dir / "policies").exists()

    resumed = subprocess.run(
        _spacemarl("train", "--resume", str(run_dir), "--no-progress"),
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert _checkpoint_done(checkpoint) == UPDATES

    spec = read_spec(run_dir)
    assert spec.algo == algo and spec.seed == 3 and spec.updates == UPDATES
    whole = train(spec, progress=False)  # the uninterrupted run, same seeds
    loaded = load_policies(run_dir / "policies" / f"{algo}.json")
    for a, b in zip(
        jax.tree_util.tree_leaves(loaded.policies),
        jax.tree_util.tree_leaves(whole.policies()),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert read_json(run_dir / "metrics.json")["curves"] == whole.curves()
    direct = evaluate_policies(
        whole.algo, whole.params, whole.policies(), eval_seed=spec.eval_seed, episodes=2
    )
    assert read_json(run_dir / "evaluation.json")["greedy"] == direct.summary()
    print(f"{algo}: killed after {killed_at} of {UPDATES} updates")

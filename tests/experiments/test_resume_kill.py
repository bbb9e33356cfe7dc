"""A SIGKILLed ``spacemarl train`` resumes bit-identical, for CCEA (populations) and DQN (replay,
target network, ε schedule): the whole training state is in the checkpoint. A SIGKILLed
``spacemarl reproduce … --size smoke`` and ``spacemarl study`` resume with ``--resume`` into the
same folder: no cell lost, duplicated or changed."""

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


# -- issue 16 case 4: a SIGKILLed reproduction or study resumes with no cell lost, duplicated
# or changed ----------------------------------------------------------------------------------
TIMING = ("train_seconds", "seconds")
STUDY_YAML = """
name: kill-study
env: rover-v0
preset: paper-fig4
grid:
  communication_radius: [3, 10, 40]
overrides: {max_steps: 8, n_rovers: 2}
algorithm: ccea
config: {population_size: 4, eval_episodes: 1}
seeds: 2
updates: 4
chunk: 1
eval_episodes: 1
"""


def _kill_after_first_cell(command: list[str], results_glob: str, out: Path) -> Path:
    """Start ``command``, SIGKILL it once its first cell's result is written, return the run
    folder."""
    log = out.parent / f"{out.name}.log"
    with log.open("wb") as stderr:
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr)
    deadline = time.monotonic() + 600
    try:
        while time.monotonic() < deadline and process.poll() is None:
            if list(out.glob(results_glob)):
                break
            time.sleep(0.01)
        assert process.poll() is None, f"it ended before it was killed: {log.read_text()[-2000:]}"
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.kill()
        process.wait()
    assert process.returncode == -signal.SIGKILL
    (result,) = list(out.glob(results_glob))[:1]
    return result.parents[1]


def _without_timing(result: dict) -> dict:
    return {k: v for k, v in result.items() if k not in TIMING}


def _check_resumed(run_dir: Path, before: dict[str, bytes], n_cells: int) -> dict:
    files = sorted(p.name for p in (run_dir / "results").iterdir() if p.name.endswith(".json"))
    cells = [f for f in files if f not in ("summary.csv", "final_scores.csv")]
    assert len(cells) == n_cells, files  # none lost, none twice
    assert not [p for p in (run_dir / "results").iterdir() if p.suffix == ".tmp"]
    for name, data in before.items():  # finished before the kill: loaded, not rerun
        assert (run_dir / "results" / name).read_bytes() == data
    return {name: read_json(run_dir / "results" / name) for name in cells}


def _same_as_a_fresh_run(stored: dict, tmp_path: Path) -> None:
    """A cell that ran after the resume equals the same cell run alone in a fresh folder."""
    from spacemarl.runner.grid import cell_from_json, execute_cell

    cell = cell_from_json(stored["cell"])
    fresh = execute_cell(tmp_path / "fresh", cell)
    assert _without_timing(fresh) == _without_timing(stored["result"])


def test_sigkilled_reproduce_smoke_resumes_every_cell(tmp_path: Path) -> None:
    out = tmp_path / "runs"
    command = _spacemarl("reproduce", "rover-coupling", "--size", "smoke", "--no-progress")
    run_dir = _kill_after_first_cell([*command, "--out", str(out)], "*/*/results/*.json", out)
    before = {p.name: p.read_bytes() for p in (run_dir / "results").glob("*.json")}
    assert 1 <= len(before) < 3
    resumed = subprocess.run(
        [*command, "--resume", str(run_dir)], capture_output=True, text=True, timeout=600
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert len(list((out / "rover-coupling").iterdir())) == 1  # the same folder, no new one
    results = _check_resumed(run_dir, before, 3)
    report = (run_dir / "report.md").read_text()
    assert f"{3 - len(before)} run now" in report and f"{len(before)} finished earlier" in report
    config = read_json(run_dir / "config.json")
    assert len(config["earlier_provenance"]) == 1
    later = sorted(set(results) - set(before))
    _same_as_a_fresh_run(results[later[-1]], tmp_path)


def test_sigkilled_study_resumes_every_cell(tmp_path: Path) -> None:
    spec = tmp_path / "kill-study.yaml"
    spec.write_text(STUDY_YAML)
    out = tmp_path / "runs"
    command = _spacemarl("study", str(spec), "--no-progress")
    run_dir = _kill_after_first_cell([*command, "--out", str(out)], "*/*/results/*.json", out)
    before = {p.name: p.read_bytes() for p in (run_dir / "results").glob("*.json")}
    assert 1 <= len(before) < 3
    resumed = subprocess.run(
        [*command, "--resume", str(run_dir)], capture_output=True, text=True, timeout=600
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    results = _check_resumed(run_dir, before, 3)
    rows = (run_dir / "results" / "summary.csv").read_text().splitlines()
    assert len(rows) == 1 + 3
    later = sorted(set(results) - set(before))
    _same_as_a_fresh_run(results[later[-1]], tmp_path)

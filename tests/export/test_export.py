"""``spacemarl export``: marl-eval JSON (checked against marl-eval's documented schema and its
processing), CSV and TensorBoard scalars, from run folders with hand-written values.

marl-eval (PyPI ``id-marl-eval`` 0.0.4) pins ``pandas==1.4.4``, which has no build for this
Python, so its loader cannot run here; ``check_marl_eval_schema`` mirrors what its
``DiagnoseData`` checks and ``data_process_pipeline`` reads.
"""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacemarl.cli.main import main
from spacemarl.export import CSV_COLUMNS, export, find_runs, to_csv, to_marl_eval


def write_run(folder: Path, algo: str = "a2c", evaluation: bool = True, steps: bool = True) -> Path:
    """A two-seed, three-point run folder in spacemarl's formats (values chosen by hand)."""
    folder.mkdir(parents=True)
    spec: dict[str, Any] = {"format": "spacemarl.run-spec/1", "env_id": "corridor-v0", "algo": algo}
    spec.update({"preset": None, "overrides": {}, "config": {}, "seeds": 2, "updates": 30})
    (folder / "spec.json").write_text(json.dumps(spec))
    learner: dict[str, Any] = {"policy_loss": [[0.5, 0.4, 0.3], [0.6, 0.5, 0.4]]}
    if steps:
        learner["env_steps"] = [[80.0, 160.0, 240.0], [80.0, 160.0, 240.0]]
    metrics = {
        "format": "spacemarl.metrics/1",
        "done": 30,
        "updates": 30,
        "curves": {
            "log_every": 10,
            "updates": [10, 20, 30],
            "episodes": {
                "returns": [[0.1, 0.4, 0.7], [0.2, 0.5, 0.6]],
                "lengths": [[9.0, 5.0, 3.0], [8.0, 4.0, 3.0]],
                "finished": [[4, 6, 8], [4, 6, 8]],
                "info": {"at_goal": [[0.0, 0.5, 1.0], [0.25, 0.75, 1.0]]},
            },
            "learner": learner,
        },
    }
    (folder / "metrics.json").write_text(json.dumps(metrics))
    if evaluation:
        greedy = {"return": [0.7, 0.65], "length": [3.0, 3.5], "info": {"at_goal": [1.0, 0.5]}}
        (folder / "evaluation.json").write_text(json.dumps({"policy": algo, "greedy": greedy}))
    return folder


def check_marl_eval_schema(data: dict[str, Any]) -> None:
    """marl-eval's layout: env → task → algorithm → seed_<i> → step_<k> / absolute_metrics;
    every step holds step_count and the same metrics as lists of numbers; keys are lower-case
    (its pipeline lower-cases them); algorithm names have no commas."""
    for env, tasks in data.items():
        for task, algos in tasks.items():
            for algo, seeds in algos.items():
                assert "," not in algo
                for key in (env, task, algo):
                    assert key == key.lower()
                metric_sets = set()
                for seed, steps in seeds.items():
                    assert re.fullmatch(r"seed_\d+", seed), seed
                    assert "absolute_metrics" in steps
                    names = sorted(k for k in steps if k != "absolute_metrics")
                    assert names == [f"step_{k}" for k in range(len(names))]
                    counts = [steps[n]["step_count"] for n in names]
                    assert counts == sorted(counts) and all(isinstance(c, int) for c in counts)
                    for n in names:
                        metrics = {k: v for k, v in steps[n].items() if k != "step_count"}
                        metric_sets.add(tuple(sorted(metrics)))
                        for name, value in metrics.items():
                            if name == "elapsed_time":
                                continue
                            assert isinstance(value, list) and value, (n, name)
                            float(np.mean(value))  # what marl-eval's pipeline computes
                    for name, value in steps["absolute_metrics"].items():
                        assert isinstance(value, list) and value, name
                assert len(metric_sets) == 1, "every step has the same metrics"


def test_marl_eval_values(tmp_path: Path) -> None:
    data = to_marl_eval(find_runs(write_run(tmp_path / "run")))
    check_marl_eval_schema(data)
    seeds = data["corridor-v0"]["default"]["a2c"]
    assert sorted(seeds) == ["seed_0", "seed_1"]
    assert seeds["seed_1"]["step_2"] == {
        "step_count": 240,
        "elapsed_time": 0.0,
        "episode_return": [0.6],
        "episode_length": [3.0],
        "at_goal": [1.0],
    }
    assert seeds["seed_0"]["step_0"]["step_count"] == 80
    assert seeds["seed_1"]["absolute_metrics"] == {
        "episode_return": [0.65],
        "episode_length": [3.5],
        "at_goal": [0.5],
    }


def test_step_count_falls_back_to_updates_without_env_steps(tmp_path: Path) -> None:
    data = to_marl_eval(find_runs(write_run(tmp_path / "run", steps=False, evaluation=False)))
    check_marl_eval_schema(data)
    seed = data["corridor-v0"]["default"]["a2c"]["seed_0"]
    assert [seed[f"step_{k}"]["step_count"] for k in range(3)] == [10, 20, 30]
    assert seed["absolute_metrics"] == {}


def test_cells_of_a_reproduction_file_under_their_names(tmp_path: Path) -> None:
    root = tmp_path / "repro"
    write_run(root / "cells" / "global", algo="ccea", evaluation=False)
    write_run(root / "cells" / "difference", algo="ccea")
    # a reproduction keeps each cell's evaluation in results/<cell>.json
    evaluation = {"return": [0.5, 0.25], "length": [30.0, 30.0], "info": {"objective": [1.5, 2.0]}}
    (root / "results").mkdir()
    stored = {"format": "spacemarl.cell-result/1", "cell": {}, "result": {"evaluation": evaluation}}
    (root / "results" / "global.json").write_text(json.dumps(stored))
    data = to_marl_eval(find_runs(root))
    check_marl_eval_schema(data)
    assert sorted(data["corridor-v0"]["default"]) == ["difference", "global"]
    assert data["corridor-v0"]["default"]["global"]["seed_1"]["absolute_metrics"] == {
        "episode_return": [0.25],
        "episode_length": [30.0],
        "objective": [2.0],
    }
    with pytest.raises(FileNotFoundError, match="neither a run folder"):
        find_runs(tmp_path)


def test_csv_rows(tmp_path: Path) -> None:
    text = to_csv(find_runs(write_run(tmp_path / "run")))
    rows = list(csv.DictReader(io.StringIO(text)))
    assert tuple(rows[0]) == CSV_COLUMNS
    # 2 seeds x (3 points x 3 curve metrics + 3 evaluation metrics)
    assert len(rows) == 2 * (3 * 3 + 3)
    row = next(
        r
        for r in rows
        if r["seed"] == "1"
        and r["point"] == "1"
        and r["metric"] == "at_goal"
        and r["source"] == "curve"
    )
    assert (row["update"], row["step_count"], float(row["value"])) == ("20", "160", 0.75)
    evaluation = [r for r in rows if r["source"] == "evaluation" and r["seed"] == "0"]
    assert {r["metric"]: float(r["value"]) for r in evaluation} == {
        "episode_return": 0.7,
        "episode_length": 3.0,
        "at_goal": 1.0,
    }


def test_tensorboard_scalars(tmp_path: Path) -> None:
    from tensorboard_events import read_scalars

    out = export(write_run(tmp_path / "run"), "tensorboard", tmp_path / "tb")
    scalars = read_scalars(out / "a2c" / "seed_1")
    assert scalars["curve/episode_return"] == [(80, 0.2), (160, 0.5), (240, 0.6)]
    assert scalars["evaluation/at_goal"] == [(240, 0.5)]


def test_cli_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = write_run(tmp_path / "run")
    assert main(["export", str(run), "--format", "marl-eval"]) == 0
    written = run / "export" / "metrics.json"
    assert f"wrote {written}" in capsys.readouterr().out
    check_marl_eval_schema(json.loads(written.read_text()))
    assert main(["export", str(run), "--format", "csv", "--out", str(tmp_path / "m.csv")]) == 0
    assert (tmp_path / "m.csv").read_text().startswith(",".join(CSV_COLUMNS))
    assert main(["export", str(tmp_path / "nothing"), "--format", "csv"]) != 0


def test_tensorboard_during_training_writes_each_whole_block_once(tmp_path: Path) -> None:
    """Live scalars (``train --tensorboard``): a block cut by a chunk boundary waits for the next
    chunk, a killed and resumed run appends where it stopped, and the scalars equal the final
    ``metrics.json`` curves at the learner's env-step counts."""
    from tensorboard_events import read_scalars

    from spacemarl.export import TrainingTensorBoard
    from spacemarl.pipeline import RunSpec, train

    config = {"num_envs": 2, "trunk_sizes": (8,), "trunk_activations": ("tanh",)}
    spec = RunSpec(
        env_id="corridor-v0",
        preset="team",
        algo="a2c",
        config=config,
        seeds=2,
        updates=6,
        chunk=2,
        log_every=3,
    )
    run_dir = tmp_path / "run"
    calls: list[int] = []

    def first(folder: Path, done: int) -> None:
        calls.append(done)
        TrainingTensorBoard(folder / "tensorboard")(folder, done)

    # stopped after two chunks (updates 1–4): the block ending at 3 is whole, 4 is cut
    train(spec, run_dir, progress=False, max_chunks=2, on_metrics=first)
    assert calls == [2, 4]
    tb = run_dir / "tensorboard"
    first_curves = json.loads((run_dir / "metrics.json").read_text())["curves"]
    assert first_curves["updates"] == [3, 4]
    partial = read_scalars(tb / "a2c" / "seed_0")["curve/episode_return"]
    assert [step for step, _ in partial] == [round(first_curves["learner"]["env_steps"][0][0])]
    # a new process resumes: a fresh logger continues from the marker
    train(spec, run_dir, progress=False, resume=True, on_metrics=TrainingTensorBoard(tb))
    metrics = json.loads((run_dir / "metrics.json").read_text())["curves"]
    assert metrics["updates"] == [3, 6]
    for s in range(2):
        scalars = read_scalars(tb / "a2c" / f"seed_{s}")
        steps = np.rint(metrics["learner"]["env_steps"][s]).astype(int).tolist()
        expected = [round(float(np.float32(v)), 6) for v in metrics["episodes"]["returns"][s]]
        assert scalars["curve/episode_return"] == list(zip(steps, expected, strict=True))


def test_cli_train_tensorboard(tmp_path: Path) -> None:
    args = ["train", "--algo", "a2c", "--env", "corridor-v0", "--preset", "team"]
    args += ["--num-envs", "2", "--trunk-sizes", "8", "--trunk-activations", "tanh"]
    args += ["--seeds", "1", "--updates", "4", "--chunk", "2", "--eval-episodes", "1"]
    assert main([*args, "--no-progress", "--tensorboard", "--out", str(tmp_path)]) == 0
    (run_dir,) = tmp_path.iterdir()
    from tensorboard_events import read_scalars

    scalars = read_scalars(run_dir / "tensorboard" / "a2c" / "seed_0")
    curves = json.loads((run_dir / "metrics.json").read_text())["curves"]
    assert len(scalars["curve/episode_return"]) == len(curves["updates"]) >= 2

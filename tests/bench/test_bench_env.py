"""spacemarl.bench.env: the result's shape and consistency (no timing thresholds)."""

from __future__ import annotations

import argparse
import json
import math

import pytest

from spacemarl.bench import common
from spacemarl.bench import env as bench
from spacemarl.cli.main import main as spacemarl_main

ROW_KEYS = {
    "batch",
    "env_steps_per_s",
    "agent_steps_per_s",
    "all_env_steps_per_s",
    "rollout_s",
    "warmup_s",
    "num_agents",
    "baseline_rss_mb",
    "peak_rss_mb",
}
MACHINE_KEYS = {
    "cpu_model",
    "cpu_cores",
    "jax_version",
    "backend",
    "devices",
    "python_version",
    "platform",
}


def _check_row(row: dict, batch: int, num_agents: int, repeats: int) -> None:
    assert set(row) >= ROW_KEYS, set(row)
    assert row["batch"] == batch
    assert row["num_agents"] == num_agents
    for name in ("env_steps_per_s", "agent_steps_per_s", "rollout_s", "warmup_s", "peak_rss_mb"):
        assert math.isfinite(row[name]) and row[name] > 0, (name, row[name])
    assert len(row["all_env_steps_per_s"]) == repeats
    assert row["agent_steps_per_s"] == pytest.approx(row["env_steps_per_s"] * num_agents)
    assert row["peak_rss_mb"] >= row["baseline_rss_mb"] > 0


@pytest.fixture(scope="module")
def in_process_result() -> dict:
    return bench.bench_env(
        "rover-v0",
        preset="coupled",
        batches=(1, 4),
        steps=5,
        repeats=1,
        overrides={"n_rovers": 4, "coupling": 2},
        fresh_process=False,
    )


def test_bench_env_in_process(in_process_result: dict) -> None:
    result = in_process_result
    assert result["kind"] == bench.RESULT_KIND
    assert result["env_id"] == "rover-v0" and result["preset"] == "coupled"
    assert result["num_agents"] == 4
    assert result["steps"] == 5 and result["repeats"] == 1 and result["fresh_process"] is False
    assert set(result["machine"]) >= MACHINE_KEYS
    assert [row["batch"] for row in result["results"]] == [1, 4]
    for row, batch in zip(result["results"], (1, 4), strict=True):
        _check_row(row, batch, num_agents=4, repeats=1)
    json.dumps(result)  # JSON-serialisable as it is


def test_format_table_and_save(in_process_result: dict, tmp_path) -> None:
    table = bench.format_table(in_process_result)
    lines = table.splitlines()
    assert any(line.startswith("| 1 |") for line in lines)
    assert any(line.startswith("| 4 |") for line in lines)
    assert "rover-v0" in table and in_process_result["machine"]["cpu_model"] in table
    path = common.save_result(in_process_result, tmp_path)
    assert path.parent == tmp_path and path.suffix == ".json"
    assert json.loads(path.read_text())["results"][0]["batch"] == 1
    assert common.save_result(in_process_result, tmp_path) != path  # a second save, a new name


def test_fresh_process_worker() -> None:
    row = bench.run_worker(
        {
            "env_id": "rover-v0",
            "preset": "coupled",
            "batch": 2,
            "steps": 3,
            "repeats": 1,
            "overrides": {"n_rovers": 3, "coupling": 1, "observation_radius": math.inf},
            "seed": 1,
        },
        timeout=300,
    )
    assert "error" not in row, row
    _check_row(row, batch=2, num_agents=3, repeats=1)


def test_worker_failure_is_reported() -> None:
    row = bench.run_worker(
        {"env_id": "rover-v0", "batch": 1, "overrides": {"no_such_field": 1}}, timeout=300
    )
    assert row["batch"] == 1 and "no_such_field" in row["error"]


def test_cli_parsing() -> None:
    assert common.parse_positive_ints("1,64") == (1, 64)
    with pytest.raises(argparse.ArgumentTypeError, match="positive"):
        common.parse_positive_ints("1,0")
    assert common.parse_setting("n_rovers=5") == ("n_rovers", 5)
    assert common.parse_setting("reward=global") == ("reward", "global")
    assert common.parse_setting("observation_radius=inf") == ("observation_radius", math.inf)
    with pytest.raises(argparse.ArgumentTypeError, match="NAME=VALUE"):
        common.parse_setting("n_rovers")
    assert common.to_jsonable({"r": math.inf, "a": [1.0, math.inf]}) == {
        "r": "inf",
        "a": [1.0, "inf"],
    }
    assert common.from_jsonable({"r": "inf", "a": [1.0, "-inf"]}) == {
        "r": math.inf,
        "a": [1.0, -math.inf],
    }


def test_command_line(tmp_path) -> None:
    args = ["bench", "env", "corridor-v0", "--batches", "1,3", "--steps", "2", "--repeats", "1"]
    assert spacemarl_main([*args, "--in-process", "--results", str(tmp_path)]) == 0
    saved = json.loads(next(tmp_path.glob("bench_corridor-v0_*.json")).read_text())
    assert saved["kind"] == bench.RESULT_KIND and saved["fresh_process"] is False
    assert [row["batch"] for row in saved["results"]] == [1, 3]
    assert spacemarl_main(["bench", "env", "no-such-v0", "--no-save", "--in-process"]) == 2

"""The learner benchmarks run at a tiny size and report consistent figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spacemarl import bench_ccea


def test_episode_benchmark_reports_rates_and_the_lab_ratio() -> None:
    result = bench_ccea.bench_episodes(batches=(1, 4), max_steps=5, repeats=1)
    assert [row["batch"] for row in result["rows"]] == [1, 4]
    for row in result["rows"]:
        assert row["episodes_per_s"] == pytest.approx(row["batch"] / row["seconds"])
        assert row["ratio_to_lab"] == pytest.approx(row["episodes_per_s"] / 200.0)
    assert result["setting"] == {"preset": "random", "n_rovers": 3, "max_steps": 5}


def test_ccea_benchmark_splits_the_generation_time(tmp_path: Path) -> None:
    result = bench_ccea.bench_ccea(population=2, seeds=1, generations=1, repeats=1)
    seconds = result["seconds"]
    assert result["generations_per_s"] == pytest.approx(1.0 / seconds["generations"])
    assert result["episodes_per_s"] == pytest.approx((2 + 4) / seconds["generations"])
    split = result["time_split"]
    assert split["env"] == pytest.approx(seconds["env"] / seconds["generations"])
    assert all(value >= 0.0 for value in split.values())
    args = ["--population", "2", "--seeds", "1", "--generations", "1", "--repeats", "1"]
    assert bench_ccea.main([*args, "--batches", "1", "--results", str(tmp_path)]) == 0
    saved = json.loads(next(tmp_path.glob("bench_ccea_*.json")).read_text())
    assert saved["kind"] == "spacemarl.bench_learner"
    assert saved["ccea"]["setting"]["population"] == 2

"""spacemarl.bench.ccea at tiny sizes: consistent figures and honest lab-code references."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from spacemarl.bench import ccea
from spacemarl.cli.main import main as spacemarl_main


def test_lab_references_are_labelled_constants() -> None:
    # the published figure: about 5 ms per 20-step 3-rover episode
    assert ccea.LAB_PUBLISHED.episodes_per_s == pytest.approx(1 / 0.005)
    assert "published" in ccea.LAB_PUBLISHED.source and "not measured" in ccea.LAB_PUBLISHED.source
    # BENCHMARKS.md: ~37 episodes/s at 50 steps, 3 rovers, 2 POIs, CCEA with D, population 40
    assert ccea.LAB_MEASURED.episodes_per_s == 37.0
    assert "not re-run" in ccea.LAB_MEASURED.source
    assert ccea.LAB_SETTING["overrides"] == {"n_rovers": 3, "n_pois": 2, "max_steps": 50}
    assert ccea.LAB_SETTING["reward"] == "difference" and ccea.LAB_SETTING["population"] == 40


def test_episode_benchmark_reports_rates_and_the_published_ratio() -> None:
    result = ccea.bench_episodes(batches=(1, 4), max_steps=5, repeats=1)
    assert [row["batch"] for row in result["rows"]] == [1, 4]
    for row in result["rows"]:
        assert math.isfinite(row["episodes_per_s"]) and row["episodes_per_s"] > 0
        assert row["episodes_per_s"] == pytest.approx(row["batch"] / row["seconds"])
        assert row["ratio_to_lab_published"] == pytest.approx(row["episodes_per_s"] / 200.0)
    assert result["setting"] == {"preset": "random", "n_rovers": 3, "max_steps": 5}
    assert result["lab_published"]["episodes_per_s"] == 200.0


def test_ccea_benchmark_counts_episodes_and_splits_the_generation_time() -> None:
    result = ccea.bench_ccea(population=2, seeds=2, generations=1, repeats=1, eval_episodes=3)
    # one generation: 2 teams x 1 episode each + 3 champion evaluation episodes, per seed
    assert result["episodes_per_generation"] == pytest.approx(2 + 3)
    assert result["env_steps_per_generation"] == pytest.approx(5 * result["setting"]["max_steps"])
    seconds = result["seconds"]
    assert result["generations_per_s"] == pytest.approx(2 / seconds["generations"])
    assert result["episodes_per_s"] == pytest.approx(2 * 5 / seconds["generations"])
    split = result["time_split"]
    assert split["env"] == pytest.approx(seconds["env"] / seconds["generations"])
    assert all(math.isfinite(v) and v >= 0.0 for v in split.values())
    json.dumps(result)


def test_command_line_runs_the_lab_setting_and_reports_its_ratio(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["bench", "ccea", "--population", "2", "--seeds", "1", "--generations", "1"]
    args += ["--repeats", "1", "--batches", "1", "--results", str(tmp_path)]
    assert spacemarl_main(args) == 0
    saved = json.loads(next(tmp_path.glob("bench_ccea_*.json")).read_text())
    lab = saved["lab_setting"]
    s = lab["setting"]
    assert (s["n_rovers"], s["max_steps"], s["population"], s["reward"], s["seeds"]) == (
        3,
        50,
        40,
        "difference",
        1,
    )
    assert s["overrides"]["n_pois"] == 2 and s["generations_timed"] == 1
    assert lab["ratio_to_lab_measured"] == pytest.approx(lab["episodes_per_s"] / 37.0)
    assert lab["lab_measured"]["episodes_per_s"] == 37.0 and lab["time_split"] is None
    assert saved["ccea"]["setting"]["population"] == 2
    assert saved["episodes"]["rows"][0]["batch"] == 1
    report = capsys.readouterr().out
    assert "the ratio to quote" in report
    assert f"{lab['ratio_to_lab_measured']:.0f}× the lab code's 37 episodes/s" in report
    assert ccea.LAB_MEASURED.source in report and ccea.LAB_PUBLISHED.source in report

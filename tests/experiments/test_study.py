"""``spacemarl study``: spec parsing and validation, a 2-cell smoke study, skipping on rerun."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacemarl.cli.main import main
from spacemarl.experiments.study import StudySpecError, load_spec, parse_spec, run_study

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "studies" / "rover-comm-radius.yaml"
TINY_YAML = """
name: tiny-radius
env: rover-v0
preset: paper-fig4
grid:
  communication_radius: [3, 40]
overrides: {max_steps: 10}
rewards: [difference]
algorithm: ccea
seeds: 2
generations: 2
population: 4
chunk: 2
eval_episodes: 1
"""


def _spec(**changes: Any) -> dict[str, Any]:
    base: dict[str, Any] = {"name": "t", "preset": "paper-fig4", "rewards": ["global"]}
    return {**base, **changes}


def test_example_spec_parses_and_sizes_apply() -> None:
    spec = load_spec(EXAMPLE)
    assert spec.name == "rover-comm-radius" and spec.presets == ("paper-fig4",)
    assert spec.grid == {"communication_radius": [2, 5, 10, 20, 80]}
    assert len(spec.cells()) == 5 * 2
    smoke = spec.at_size("smoke")
    assert (smoke.seeds, smoke.generations, smoke.population) == (2, 4, 6)
    assert spec.at_size("medium") == spec  # no medium entry: the settings as written
    cell, labels = spec.cells()[0]
    assert cell.key == "paper-fig4-communication_radius=2-global"
    assert labels == {"preset": "paper-fig4", "communication_radius": 2, "reward": "global"}
    assert cell.kwargs["spec"]["overrides"] == {
        "max_steps": 30,
        "communication_radius": 2,
        "reward": "global",
    }


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"generation": 3}, "unknown key 'generation'"),
        ({"seeds": 0}, "seeds = 0 is out of range"),
        ({"seeds": "many"}, "seeds = 'many' must be an integer"),
        ({"env": "nope-v0"}, "env = 'nope-v0' is not registered"),
        ({"preset": "moon"}, "preset 'moon' is not a preset of rover-v0"),
        ({"grid": {"comm_radius": [1, 2]}}, "grid.comm_radius.*unknown setting 'comm_radius'"),
        ({"grid": {"communication_radius": [5, -1]}}, r"grid.communication_radius\[1\] = -1"),
        ({"grid": {"communication_radius": 5}}, "grid.communication_radius must be a non-empty"),
        ({"rewards": ["great"]}, "great"),
        ({"algorithm": "ppo"}, "algorithm = 'ppo' is not supported"),
        ({"sizes": {"huge": {"seeds": 3}}}, "unknown size sizes.'huge'"),
        ({"sizes": {"quick": {"gens": 3}}}, "unknown key sizes.quick.'gens'"),
        ({"ccea": {"mutation_prob": 2.0}}, "mutation_prob"),
        ({"ccea": {"mutaton_prob": 0.1}}, "unknown key ccea.'mutaton_prob'"),
        ({"overrides": {"reward": "global"}}, "give reward structures under 'rewards'"),
        ({"name": "a b"}, "name = 'a b' must be a file-safe name"),
    ],
)
def test_bad_specs_name_the_key_or_value(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(StudySpecError, match=message):
        parse_spec(_spec(**changes), "test.yaml")


def test_spec_files_yaml_python_and_errors(tmp_path: Path) -> None:
    (tmp_path / "s.yaml").write_text(TINY_YAML)
    (tmp_path / "s.py").write_text("STUDY = {'name': 'py-study', 'preset': 'random'}\n")
    (tmp_path / "bad.yaml").write_text("name: [unclosed\n")
    (tmp_path / "none.py").write_text("X = 1\n")
    assert load_spec(tmp_path / "s.yaml").grid == {"communication_radius": [3, 40]}
    assert load_spec(tmp_path / "s.py").presets == ("random",)
    with pytest.raises(StudySpecError, match="not valid YAML"):
        load_spec(tmp_path / "bad.yaml")
    with pytest.raises(StudySpecError, match="must define a dict named STUDY"):
        load_spec(tmp_path / "none.py")
    with pytest.raises(FileNotFoundError):
        load_spec(tmp_path / "missing.yaml")


def test_two_cell_study_writes_the_report_and_skips_on_rerun(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec_file = tmp_path / "tiny.yaml"
    spec_file.write_text(TINY_YAML)
    argv = ["study", str(spec_file), "--out", str(tmp_path / "runs"), "--no-progress"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    run_dir = next((tmp_path / "runs" / "tiny-radius").iterdir())
    assert f"report: {run_dir / 'report.md'}" in out

    report = (run_dir / "report.md").read_text()
    assert report.startswith("# Study tiny-radius")
    assert report.index("## Provenance") < report.index("## Setting")
    assert "git commit" in report and "lock file sha256" in report
    assert "figures/final_G.png" in report
    assert "figures/final_G_vs_communication_radius_paper-fig4.png" in report
    for name in ("final_G.png", "final_G_vs_communication_radius_paper-fig4.png"):
        assert (run_dir / "figures" / name).stat().st_size > 1000
    config = json.loads((run_dir / "config.json").read_text())
    assert config["name"] == "tiny-radius" and "git_commit" in config["provenance"]
    assert len(config["cells"]) == 2

    keys = [
        "paper-fig4-communication_radius=3-difference",
        "paper-fig4-communication_radius=40-difference",
    ]
    assert sorted(p.stem for p in (run_dir / "results").glob("*.json")) == keys
    with (run_dir / "results" / "summary.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["cell"] for r in rows] == keys
    assert [r["communication_radius"] for r in rows] == ["3", "40"]
    finals = {}
    for key in keys:
        assert (run_dir / "cells" / key / "policies" / f"{key}.msgpack").exists()
        result = json.loads((run_dir / "results" / f"{key}.json").read_text())["result"]
        finals[key] = np.asarray(result["final"])
        assert finals[key].shape == (2,) and np.isfinite(finals[key]).all()
    row = rows[0]
    assert float(row["final_G_mean"]) == pytest.approx(finals[keys[0]].mean(), abs=1e-6)

    # rerun into the same folder: nothing is trained again, the same numbers come back
    stamps = {k: (run_dir / "results" / f"{k}.json").stat().st_mtime_ns for k in keys}
    again = run_study(spec_file, resume=run_dir, backend="pool", progress=False, command=["test"])
    assert again.run_dir == run_dir
    assert {k: (run_dir / "results" / f"{k}.json").stat().st_mtime_ns for k in keys} == stamps
    for key in keys:
        np.testing.assert_array_equal(np.asarray(again.results[key]["final"]), finals[key])
    assert "command: `test`" in (run_dir / "report.md").read_text()
    with pytest.raises(ValueError, match="another study"):
        other = tmp_path / "other.yaml"
        other.write_text(TINY_YAML.replace("tiny-radius", "other-name"))
        run_study(other, resume=run_dir, progress=False)

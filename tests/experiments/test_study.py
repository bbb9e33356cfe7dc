"""``spacemarl study``: spec parsing and validation for any learner and environment, the example
specs at the smoke size (CCEA on rover-v0, A2C on eos-v0), skipping finished cells on rerun."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacemarl.cli.main import main
from spacemarl.experiments.study import StudySpecError, load_spec, parse_spec, run_study
from spacemarl.pipeline import RunSpec, load_policies

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "studies"
ROVER = EXAMPLES / "rover-comm-radius.yaml"
EOS = EXAMPLES / "eos-coverage-a2c.yaml"
TINY_YAML = """
name: tiny-radius
env: rover-v0
preset: paper-fig4
grid:
  communication_radius: [3, 40]
overrides: {max_steps: 10, n_rovers: 3}
rewards: [difference]
algorithm: ccea
config: {population_size: 4, eval_episodes: 1}
seeds: 2
updates: 2
chunk: 2
eval_episodes: 1
"""


def _spec(**changes: Any) -> dict[str, Any]:
    base: dict[str, Any] = {"name": "t", "preset": "paper-fig4", "rewards": ["global"]}
    return {**base, **changes}


def test_example_specs_parse_and_sizes_apply() -> None:
    spec = load_spec(ROVER)
    assert spec.name == "rover-comm-radius" and spec.presets == ("paper-fig4",)
    assert spec.grid == {"communication_radius": [2, 5, 10, 20, 80]}
    assert spec.algorithm == "ccea" and spec.score == "objective"
    assert len(spec.cells()) == 5 * 2
    smoke = spec.at_size("smoke")
    assert (smoke.seeds, smoke.updates, smoke.chunk, smoke.eval_episodes) == (2, 4, 2, 2)
    assert smoke.config == {"population_size": 6, "eval_episodes": 2}
    assert spec.at_size("medium") == spec  # no medium entry: the settings as written
    cell, labels = spec.cells()[0]
    assert cell.key == "paper-fig4-communication_radius=2-global"
    assert labels == {"preset": "paper-fig4", "communication_radius": 2, "reward": "global"}
    run = RunSpec.from_json(cell.kwargs["spec"])
    assert run.algo == "ccea" and run.updates == 600 and run.eval_episodes == 8
    assert run.overrides == {"max_steps": 30, "communication_radius": 2, "reward": "global"}
    assert run.config["population_size"] == 40 and run.config["mutation_prob"] == 0.1

    eos = load_spec(EOS)
    assert eos.algorithm == "a2c" and eos.rewards == () and eos.score == "captured_total"
    keys = [cell.key for cell, _ in eos.cells()]
    assert keys == ["single-coverage=75", "single-coverage=12.5-25", "single-coverage=25-50"]
    smoke_eos = eos.at_size("smoke")
    # a size's config is merged over the spec's
    assert smoke_eos.config["learning_rate"] == 0.001 and smoke_eos.config["num_envs"] == 4


def test_grid_over_learner_settings() -> None:
    data = {"name": "lr", "env": "corridor-v0", "preset": "team", "algorithm": "a2c"}
    spec = parse_spec({**data, "grid": {"config.learning_rate": [0.01, 0.001]}}, "t.yaml")
    (a, _), (b, _) = spec.cells()
    assert a.key == "team-config.learning_rate=0.01"
    assert RunSpec.from_json(a.kwargs["spec"]).config["learning_rate"] == 0.01
    assert RunSpec.from_json(b.kwargs["spec"]).config["learning_rate"] == 0.001
    assert RunSpec.from_json(b.kwargs["spec"]).overrides == {}


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"generation": 3}, "unknown key 'generation'"),
        ({"generations": 3}, "'generations' is from the CCEA-only spec; it is now 'updates'"),
        ({"population": 3}, "now 'config.population_size'"),
        ({"ccea": {}}, "it is now 'config'"),
        ({"seeds": 0}, "seeds = 0 is out of range"),
        ({"seeds": "many"}, "seeds = 'many' must be an integer"),
        ({"env": "nope-v0"}, "env = 'nope-v0' is not registered"),
        ({"preset": "moon"}, "preset 'moon' is not a preset of rover-v0"),
        ({"grid": {"comm_radius": [1, 2]}}, "grid.comm_radius.*unknown setting 'comm_radius'"),
        ({"grid": {"communication_radius": [5, -1]}}, r"grid.communication_radius\[1\] = -1"),
        ({"grid": {"communication_radius": 5}}, "grid.communication_radius must be a non-empty"),
        ({"grid": {"config.mutation_prob": [0.1, 2.0]}}, r"grid.config.mutation_prob\[1\]"),
        ({"rewards": ["great"]}, "great"),
        ({"algorithm": "ppo9"}, "algorithm = 'ppo9' is not a registered learner"),
        ({"algorithm": "a2c"}, "a2c on rover"),
        ({"sizes": {"huge": {"seeds": 3}}}, "unknown size sizes.'huge'"),
        ({"sizes": {"quick": {"gens": 3}}}, "unknown key sizes.quick.'gens'"),
        ({"sizes": {"quick": {"config": {"mutation_prob": 5}}}}, "sizes.quick.config"),
        ({"config": {"mutation_prob": 2.0}}, "mutation_prob"),
        ({"config": {"mutaton_prob": 0.1}}, r"unknown config field\(s\) \['mutaton_prob'\]"),
        ({"overrides": {"reward": "global"}}, "the reward axis is given under 'rewards'"),
        ({"score": "captures"}, "score = 'captures' is neither 'return' nor an info field"),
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
    assert f"report: {run_dir / 'report.md'}" in out and "objective IQM" in out

    report = (run_dir / "report.md").read_text()
    assert report.startswith("# Study tiny-radius")
    assert report.index("## Provenance") < report.index("## Setting")
    assert "git commit" in report and "lock file sha256" in report
    assert "learner `ccea`" in report and "score: `objective`" in report
    assert "figures/final_objective.png" in report
    assert "figures/final_objective_vs_communication_radius_paper-fig4.png" in report
    for name in ("final_objective.png", "final_objective_vs_communication_radius_paper-fig4.png"):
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
    assert {r["score"] for r in rows} == {"objective"}
    finals = {}
    for key in keys:
        policy = run_dir / "cells" / key / "policies" / f"{key}.json"
        result = json.loads((run_dir / "results" / f"{key}.json").read_text())["result"]
        finals[key] = np.asarray(result["evaluation"]["info"]["objective"])
        assert finals[key].shape == (2,) and np.isfinite(finals[key]).all()
        # the saved policies evaluate to the cell's numbers
        np.testing.assert_array_equal(
            load_policies(policy).evaluate().score("objective"), finals[key]
        )
    assert float(rows[0]["mean"]) == pytest.approx(finals[keys[0]].mean(), abs=1e-6)
    with (run_dir / "results" / "final_scores.csv").open() as handle:
        per_seed = list(csv.DictReader(handle))
    assert len(per_seed) == 4 and float(per_seed[1]["objective"]) == pytest.approx(
        finals[keys[0]][1], abs=1e-6
    )

    # rerun into the same folder: nothing is trained again, the same numbers come back
    stamps = {k: (run_dir / "results" / f"{k}.json").stat().st_mtime_ns for k in keys}
    again = run_study(spec_file, resume=run_dir, backend="pool", progress=False, command=["test"])
    assert again.run_dir == run_dir and again.score == "objective"
    assert {k: (run_dir / "results" / f"{k}.json").stat().st_mtime_ns for k in keys} == stamps
    for key in keys:
        np.testing.assert_array_equal(
            np.asarray(again.results[key]["evaluation"]["info"]["objective"]), finals[key]
        )
    assert "command: `test`" in (run_dir / "report.md").read_text()
    with pytest.raises(ValueError, match="another study"):
        other = tmp_path / "other.yaml"
        other.write_text(TINY_YAML.replace("tiny-radius", "other-name"))
        run_study(other, resume=run_dir, progress=False)


@pytest.mark.parametrize("example", [ROVER, EOS], ids=["ccea-rover", "a2c-eos"])
def test_example_studies_run_at_the_smoke_size(example: Path, tmp_path: Path) -> None:
    spec = load_spec(example).at_size("smoke")
    outcome = run_study(example, size="smoke", out_root=tmp_path, progress=False, command=["t"])
    assert outcome.score == spec.score
    assert [row["cell"] for row in outcome.summary] == [cell.key for cell, _ in spec.cells()]
    for cell, _ in spec.cells():
        result = outcome.results[cell.key]
        assert result["algorithm"] == spec.algorithm
        scores = np.asarray(result["evaluation"]["info"][spec.score])
        assert scores.shape == (2,) and np.isfinite(scores).all()
        assert np.asarray(result["curves"]["episodes"]["returns"]).shape[0] == 2
    assert (outcome.run_dir / "report.md").is_file()


def test_resume_at_another_size_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    # issue 16 case 7: the refusal came after config.json had been rewritten
    spec = load_spec(ROVER)
    folder = tmp_path / "earlier"
    folder.mkdir()
    smoke = spec.at_size("smoke")
    stored = {
        "name": spec.name,
        "size": "smoke",
        "spec": {},
        "cells": [cell.to_json() for cell, _ in smoke.cells()],
        "provenance": {"command": ["earlier"]},
    }
    (folder / "config.json").write_text(json.dumps(stored))
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(ValueError, match=r"at size 'smoke' with other cells; continue it with"):
        run_study(ROVER, size="quick", resume=folder, progress=False)
    with pytest.raises(
        ValueError, match=r"belongs to another study \('rover-comm-radius', not 'other'\)"
    ):
        run_study(parse_spec({**_spec(), "name": "other"}), resume=folder, progress=False)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before

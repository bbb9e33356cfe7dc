"""The rover-coupling reproduction: the pipeline at the smoke size, the claims at the quick size."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from spacemarl.experiments import REPRODUCTIONS, rover_coupling
from spacemarl.experiments.training import evaluate_teams, load_policies


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> rover_coupling.Outcome:
    return rover_coupling.run(
        "smoke", tmp_path_factory.mktemp("runs"), progress=False, command=["test"]
    )


def test_smoke_run_writes_the_report_folder(smoke_run: rover_coupling.Outcome) -> None:
    run_dir = smoke_run.run_dir
    assert run_dir.parent.name == "rover-coupling"
    for name in (
        "config.json",
        "report.md",
        "results/final.csv",
        "results/curves.csv",
        "results/claims.json",
        "results/coupled-dpp.json",
        "cells/coupled-global/curves.npz",
        "figures/learning_curves.png",
        "figures/final_G.png",
        "policies/coupled-dpp.msgpack",
        "policies/coupled-difference.json",
    ):
        assert (run_dir / name).stat().st_size > 0, name
    report = (run_dir / "report.md").read_text()
    assert report.index("## Provenance") < report.index("## Claims")
    assert "the document reports" in report and "166 %" in report and "4×" in report
    size = rover_coupling.SIZES["smoke"]
    with (run_dir / "results" / "curves.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(rover_coupling.REWARDS) * size.seeds * size.generations
    claims = json.loads((run_dir / "results" / "claims.json").read_text())
    assert [c["claim"] for c in claims] == [
        "D++ > D",
        "D++ > G",
        "D++ converges faster than G",
        "D++ converges faster than D",
    ]
    for row in claims:
        assert {"claim", "mean_difference", "ci_low", "ci_high", "holds"} <= set(row)
        assert row["ci_low"] <= row["mean_difference"] <= row["ci_high"]


def test_saved_policies_reload_to_the_reported_values(smoke_run: rover_coupling.Outcome) -> None:
    loaded = load_policies(smoke_run.run_dir / "policies" / "coupled-dpp.json")
    assert loaded.env.coupling == 3 and loaded.env.reward == "dpp"
    finals = evaluate_teams(loaded.algo, loaded.params, loaded.teams)
    np.testing.assert_allclose(finals, smoke_run.finals["dpp"], rtol=1e-5)


def test_rerun_in_the_same_folder_skips_finished_cells(smoke_run: rover_coupling.Outcome) -> None:
    cells = smoke_run.run_dir / "results" / "coupled-global.json"
    before = cells.stat().st_mtime_ns
    again = rover_coupling.run(
        "smoke", "/nonexistent", progress=False, command=["test"], run_dir=smoke_run.run_dir
    )
    assert cells.stat().st_mtime_ns == before  # loaded, not retrained
    for reward in rover_coupling.REWARDS:
        np.testing.assert_array_equal(again.finals[reward], smoke_run.finals[reward])


def test_generations_to_reach() -> None:
    curves = np.array([[0.0, 0.5, 1.0, 0.8], [0.2, 0.2, 0.2, 0.2], [1.0, 0.0, 0.0, 0.0]])
    # first generation (1-based) with a value >= 0.9; never -> generations + 1
    np.testing.assert_array_equal(rover_coupling.generations_to_reach(curves, 0.9), [3, 5, 1])
    per_seed = rover_coupling.generations_to_reach(curves, np.array([0.4, 0.2, 2.0]))
    np.testing.assert_array_equal(per_seed, [2, 1, 5])
    # 4 generations -> window 1 (no smoothing): 90 % of each seed's last value
    level = rover_coupling.convergence_level({"global": curves})
    np.testing.assert_allclose(level, [0.72, 0.18, 0.0])
    # 20 generations -> window 2: the last value is the mean of the last two
    ramp = np.tile(np.arange(20.0), (2, 1))
    assert rover_coupling.smoothing_window(20) == 2
    np.testing.assert_allclose(rover_coupling.smoothed(ramp)[0, 1:], np.arange(19.0) + 0.5)
    np.testing.assert_allclose(rover_coupling.convergence_level({"global": ramp}), 0.9 * 18.5)


def test_registry_lists_the_reproduction() -> None:
    assert REPRODUCTIONS["rover-coupling"] is rover_coupling
    with pytest.raises(ValueError, match="size"):
        rover_coupling.run("huge", "/nonexistent")


@pytest.mark.claim
def test_quick_claims(tmp_path: Path) -> None:
    outcome = rover_coupling.run("quick", tmp_path, progress=False, command=["test"])
    claims = {c["claim"]: c for c in outcome.claims}
    assert outcome.finals["dpp"].shape[0] >= 6
    # At the quick size D++ beat D and G in final G by ~+0.86 (paired 95 % intervals well above
    # 0) and reached 90 % of the level at which G ends within a few generations, G itself
    # needing tens (docs/reproductions/rover-coupling.md).
    for name in ("D++ > D", "D++ > G", "D++ converges faster than G"):
        assert claims[name]["ci_low"] > 0, claims[name]

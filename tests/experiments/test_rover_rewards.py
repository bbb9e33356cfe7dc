"""The rover-rewards reproduction: the pipeline at the smoke size, the claim at the quick size."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from spacemarl.experiments import REPRODUCTIONS, rover_rewards
from spacemarl.experiments.training import evaluate_teams, find_policies, load_policies


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> rover_rewards.Outcome:
    return rover_rewards.run(
        "smoke", tmp_path_factory.mktemp("runs"), progress=False, command=["test"]
    )


def test_smoke_run_writes_the_report_folder(smoke_run: rover_rewards.Outcome) -> None:
    run_dir = smoke_run.run_dir
    for name in (
        "config.json",
        "report.md",
        "results/final_paper-fig4.csv",
        "results/curves_random.csv",
        "results/claims.json",
        "figures/learning_curves_paper-fig4.png",
        "figures/final_G_random.png",
        "figures/best_team.gif",
        "figures/final_G_vs_radius_paper-fig4.png",
        "figures/final_G_vs_team_size_random.png",
        "results/radius_sweep_paper-fig4.csv",
        "results/team_sweep_random.csv",
        "results/paper-fig4-difference_po-rc=2.json",
        "results/random-local-n=2.json",
        "cells/paper-fig4-difference/policies/paper-fig4-difference.msgpack",
        "cells/random-global/policies/random-global.json",
    ):
        assert (run_dir / name).stat().st_size > 0, name
    report = (run_dir / "report.md").read_text()
    assert report.index("## Provenance") < report.index("## Claims")
    assert "the document reports" in report and "git commit" in report and "JAX" in report
    size = rover_rewards.SIZES["smoke"]
    with (run_dir / "results" / "curves_random.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(rover_rewards.REWARDS) * size.seeds * size.generations
    claims = json.loads((run_dir / "results" / "claims.json").read_text())
    assert [(c["preset"], c["claim"]) for c in claims] == [
        *((p, c) for p in size.presets for c in ("D > G", "G > P", "D > P")),
        ("paper-fig4", "D > G at r_c = 2"),
        ("random", "D > G with 2 rovers"),
        ("random", "D > G with 8 rovers"),
        ("random", "(D/G − 1) grows 2 → 8 rovers"),
    ]
    # the 8-rover point of the team sweep is the main `random` cell, trained once
    assert not (run_dir / "results" / "random-global-n=8.json").exists()
    assert len(list((run_dir / "results").glob("*-*.json"))) == 6 + 5 + 3
    assert "## Communication-radius sweep" in report and "## Team-size sweep" in report


def test_rerun_into_the_same_folder_skips_finished_cells(
    smoke_run: rover_rewards.Outcome,
) -> None:
    from spacemarl.runner import run_grid

    size = rover_rewards.SIZES["smoke"]
    results = run_grid(rover_rewards.grid(size), smoke_run.run_dir, progress=False)
    for reward, finals in smoke_run.finals["random"].items():
        np.testing.assert_array_equal(results[f"random-{reward}"]["final"], finals)


def test_saved_policies_reload_to_the_reported_values(smoke_run: rover_rewards.Outcome) -> None:
    path = smoke_run.run_dir / "cells" / "random-difference" / "policies" / "random-difference.json"
    assert path in find_policies(smoke_run.run_dir)
    loaded = load_policies(path)
    finals = evaluate_teams(loaded.algo, loaded.params, loaded.teams)
    np.testing.assert_allclose(finals, smoke_run.finals["random"]["difference"], rtol=1e-5)


def test_registry_lists_the_reproduction() -> None:
    assert REPRODUCTIONS["rover-rewards"] is rover_rewards
    with pytest.raises(ValueError, match="size"):
        rover_rewards.run("huge", "/nonexistent")
    with pytest.raises(ValueError, match="backend = 'threads'"):
        rover_rewards.run("smoke", "/nonexistent", backend="threads")


@pytest.mark.claim
def test_quick_claim_difference_beats_global(tmp_path: Path) -> None:
    # D > G held in every quick run on both presets (paired 95 % interval above 0). D > P on
    # `random` held in one quick run and not in another that differed only in float summation
    # order, so it is reported in the claims table, not asserted (see docs/seed-fidelity.md).
    outcome = rover_rewards.run("quick", tmp_path, progress=False, command=["test"], gif=False)
    claims = {(c["preset"], c["claim"]): c for c in outcome.claims}
    assert outcome.finals["random"]["difference"].shape[0] >= 8
    for preset in ("paper-fig4", "random"):
        assert claims[(preset, "D > G")]["ci_low"] > 0, claims[(preset, "D > G")]

    # the sweeps' claims that held at the medium size, at quick budgets (the main cells above
    # are reused from the same folder): D stays above G at a small communication radius and
    # with a smaller team. G's radius trend and the growth of D's relative advantage did not
    # hold at medium (docs/reproductions/rover-rewards.md) and are reported, not asserted.
    from spacemarl.experiments.rover_sweeps import analyse_radius, analyse_team
    from spacemarl.runner import run_grid

    size = dataclasses.replace(
        rover_rewards.SIZES["quick"], radii=(1.0, float("inf")), team_sizes=(4, 8)
    )
    results = run_grid(rover_rewards.grid(size), outcome.run_dir, progress=False)
    _, radius, _ = analyse_radius(results, size.radius_preset, size.radii, outcome.run_dir)
    _, team, _ = analyse_team(results, size.team_preset, size.team_sizes, outcome.run_dir)
    swept = {c["claim"]: c for c in radius + team}
    for claim in ("D > G at r_c = 1", "D > G with 4 rovers", "D > G with 8 rovers"):
        assert swept[claim]["ci_low"] > 0, swept[claim]

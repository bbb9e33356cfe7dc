"""The rover-rewards reproduction: the pipeline at the smoke size, the claim at the quick size."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from spacemarl.experiments import REPRODUCTIONS, rover_rewards
from spacemarl.experiments.training import evaluate_teams, load_policies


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
        "policies/paper-fig4-difference.msgpack",
        "policies/random-global.json",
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
        (p, c) for p in size.presets for c in ("D > G", "G > P", "D > P")
    ]


def test_saved_policies_reload_to_the_reported_values(smoke_run: rover_rewards.Outcome) -> None:
    loaded = load_policies(smoke_run.run_dir / "policies" / "random-difference.json")
    finals = evaluate_teams(loaded.algo, loaded.params, loaded.teams)
    np.testing.assert_allclose(finals, smoke_run.finals["random"]["difference"], rtol=1e-5)


def test_registry_lists_the_reproduction() -> None:
    assert REPRODUCTIONS["rover-rewards"] is rover_rewards
    with pytest.raises(ValueError, match="size"):
        rover_rewards.run("huge", "/nonexistent")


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

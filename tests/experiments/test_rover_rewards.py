"""The rover-rewards reproduction: the pipeline at the smoke size, the claim at the quick size."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from spacemarl.analysis.claims import find_claim, read_claims
from spacemarl.experiments import REPRODUCTIONS, rover_rewards
from spacemarl.experiments.framework import ReproductionOutcome, run_reproduction
from spacemarl.experiments.rover_sweeps import final_g
from spacemarl.pipeline.policies import find_policies, load_policies

REPRODUCTION = rover_rewards.REPRODUCTION


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> ReproductionOutcome:
    return run_reproduction(
        REPRODUCTION, "smoke", tmp_path_factory.mktemp("runs"), progress=False, command=["test"]
    )


def test_smoke_run_writes_the_report_folder(smoke_run: ReproductionOutcome) -> None:
    run_dir = smoke_run.run_dir
    for name in (
        "config.json",
        "report.md",
        "claims.json",
        "claims.csv",
        "results/final_paper-fig4.csv",
        "results/curves_random.csv",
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
        "cells/random-global-annealing/policies/random-global-annealing.json",
        "figures/learning_curves_random_annealing.png",
    ):
        assert (run_dir / name).stat().st_size > 0, name
    report = (run_dir / "report.md").read_text()
    assert report.index("## Provenance") < report.index("## Setting") < report.index("## Claims")
    assert "the document reports" in report and "git commit" in report and "JAX" in report
    assert "![best team (" in report and "## Communication-radius sweep" in report
    assert "## Team-size sweep" in report
    size = rover_rewards.SIZES["smoke"]
    with (run_dir / "results" / "curves_random.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    # one curve point per generation's worth of training episodes, for both learners
    assert len(rows) == 2 * len(rover_rewards.REWARDS) * size.seeds * size.generations
    episodes = sorted({int(r["training_episodes"]) for r in rows if r["learner"] == "annealing"})
    assert episodes == [size.population * g for g in range(1, size.generations + 1)]
    claims = read_claims(run_dir / "claims.json")
    assert claims == smoke_run.claims
    main = [
        (p, learner, c)
        for p in size.presets
        for learner in ("ccea", "annealing")
        for c in ("D > G", "G > P", "D > P")
    ]
    assert [(c.labels["preset"], c.labels["learner"], c.statement) for c in claims] == [
        *main,
        ("paper-fig4", "ccea", "D > G at r_c = 2"),
        ("random", "ccea", "D > G with 2 rovers"),
        ("random", "ccea", "D > G with 8 rovers"),
        ("random", "ccea", "(D/G − 1) grows 2 → 8 rovers"),
    ]
    # the claims the quick claim test asserts are marked, where this size has them; no
    # simulated-annealing claim is asserted
    assert [
        (c.labels["preset"], c.labels["learner"], c.statement) for c in claims if c.asserted
    ] == [
        ("paper-fig4", "ccea", "D > G"),
        ("random", "ccea", "D > G"),
        ("random", "ccea", "D > G with 8 rovers"),
    ]
    # the 8-rover point of the team sweep is the main `random` cell, trained once
    assert not (run_dir / "results" / "random-global-n=8.json").exists()
    assert len(list((run_dir / "results").glob("*-*.json"))) == 12 + 5 + 3
    # D > G is the seed-paired difference of the two cells' final G
    finals = {r: final_g(smoke_run.results[f"random-{r}"]) for r in ("difference", "global")}
    claim = find_claim(claims, "D > G", preset="random", learner="ccea")
    assert claim.per_seed == pytest.approx(finals["difference"] - finals["global"])
    assert claim.estimate == pytest.approx(np.mean(finals["difference"] - finals["global"]))


def test_rerun_into_the_same_folder_skips_finished_cells(
    smoke_run: ReproductionOutcome,
) -> None:
    again = run_reproduction(REPRODUCTION, "smoke", run_dir=smoke_run.run_dir, progress=False)
    assert again.cells_run == [] and len(again.cells_skipped) == 12 + 5 + 3
    assert again.claims == smoke_run.claims
    for reward in rover_rewards.REWARDS:
        key = f"random-{reward}-annealing"
        np.testing.assert_array_equal(final_g(again.results[key]), final_g(smoke_run.results[key]))


@pytest.mark.parametrize("key", ["random-difference", "paper-fig4-local-annealing"])
def test_saved_policies_reload_to_the_reported_values(
    smoke_run: ReproductionOutcome, key: str
) -> None:
    path = smoke_run.run_dir / "cells" / key / "policies" / f"{key}.json"
    assert path in find_policies(smoke_run.run_dir)
    finals = load_policies(path).evaluate().score("objective")
    np.testing.assert_allclose(finals, final_g(smoke_run.results[key]), rtol=1e-5)


def test_registry_lists_the_reproduction() -> None:
    assert REPRODUCTIONS["rover-rewards"] is REPRODUCTION
    assert REPRODUCTION.name == "rover-rewards"
    with pytest.raises(ValueError, match="size"):
        run_reproduction(REPRODUCTION, "huge", "/nonexistent")
    with pytest.raises(ValueError, match="backend = 'threads'"):
        run_reproduction(REPRODUCTION, "smoke", "/nonexistent", backend="threads")


# The claims the quick claim test asserts, chosen before it first ran. D > G held in every quick
# run on both presets (paired 95 % interval above 0). D > P on `random` held in one quick run
# and not in another that differed only in float summation order, so it is reported in the
# claims table, not asserted (see docs/seed-fidelity.md). The sweep claims are those that held
# at the medium size, here at quick budgets (the main cells are shared): D stays above G at a
# small communication radius and with a smaller team. G's radius trend and the growth of D's
# relative advantage did not hold at medium (docs/reproductions/rover-rewards.md) and are
# reported, not asserted.
ASSERTED_AT_QUICK = {
    ("paper-fig4", "D > G"),
    ("random", "D > G"),
    ("paper-fig4", "D > G at r_c = 1"),
    ("random", "D > G with 4 rovers"),
    ("random", "D > G with 8 rovers"),
}


@pytest.mark.claim
def test_quick_claim_difference_beats_global(tmp_path: Path) -> None:
    # CCEA only: no simulated-annealing claim is asserted, so its cells would only cost time
    quick = dataclasses.replace(
        rover_rewards.SIZES["quick"],
        radii=(1.0, float("inf")),
        team_sizes=(4, 8),
        learners=("ccea",),
        gif=False,
    )
    outcome = run_reproduction(
        REPRODUCTION.with_size("quick", quick), "quick", tmp_path, progress=False, command=["test"]
    )
    assert {(c.labels["preset"], c.statement) for c in outcome.claims if c.asserted} == (
        ASSERTED_AT_QUICK
    )
    assert len(final_g(outcome.results["random-difference"])) >= 8
    for preset, statement in sorted(ASSERTED_AT_QUICK):
        claim = find_claim(outcome.claims, statement, preset=preset, learner="ccea")
        assert claim.holds, claim

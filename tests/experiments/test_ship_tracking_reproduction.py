"""The ship-tracking reproduction: its cells, its claims on made-up results (estimates and
verdicts by hand) and on a subset of them, the scripted cell against the environment's own
policies, the whole pipeline at the smoke size, and the asserted claims at the quick size."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacemarl.analysis.claims import find_claim
from spacemarl.experiments import REPRODUCTIONS
from spacemarl.experiments import ship_tracking as st
from spacemarl.experiments.framework import run_reproduction
from spacemarl.pipeline.cell import RUN_CELL
from spacemarl.pipeline.spec import RunSpec

REPRODUCTION = st.REPRODUCTION


def test_registered_and_cells_pair_seeds_and_episodes() -> None:
    assert REPRODUCTIONS["ship-tracking"] is REPRODUCTION
    size = st.SIZES["smoke"]
    cells = st.grid(size)
    names = st.learners(size)
    assert {"maddpg", "matd3"} <= set(names)
    learned = [c for c in cells if c.fn == RUN_CELL]
    scripted = [c for c in cells if c.fn == st.SCRIPTED_CELL]
    # smoke: exp. 1 without communication, every method once
    assert len(learned) == len(names) and len(scripted) == 3
    quick = st.grid(st.SIZES["quick"])
    # random and oracle once per experiment, the heuristic per experiment × channel
    assert len(quick) == 2 * 2 * len(names) + 2 * (2 + 2)
    assert {c.key for c in scripted} == {"exp1-random", "exp1-oracle", "exp1-comm-off-heuristic"}
    assert len({c.key for c in cells}) == len(cells)
    for cell in learned:
        spec = RunSpec.from_json(cell.kwargs["spec"])
        assert (spec.env_id, spec.seeds, spec.seed) == (st.ENV_ID, size.seeds, 0)
        assert (spec.eval_seed, spec.eval_episodes) == (st.EVAL_SEED, size.eval_episodes)
        assert spec.preset in st.EXPERIMENTS and set(spec.overrides) == {"communication"}
        if spec.algo in st.OFF_POLICY:
            assert spec.updates == size.updates == spec.config["total_updates"]
        else:  # the same team env-steps: 4 × 2 × 5 = 40 = 1 × 2 × 20
            assert spec.updates * 2 * spec.config["rollout_length"] == st.team_steps(size) == 40
    for cell in scripted:
        assert (cell.kwargs["eval_seed"], cell.kwargs["episodes"]) == (
            st.EVAL_SEED,
            size.eval_episodes,
        )
    assert [c.to_json() for c in st.grid(size)] == [c.to_json() for c in cells]
    assert st.SIZES["quick"].eval_episodes == st.SIZES["medium"].eval_episodes == 100
    for name in ("quick", "medium", "full"):
        st.on_policy_updates(st.SIZES[name])  # every size's budget divides into MAPPO updates
    # medium is the quick config run longer, its replay the quick run's whole replay
    medium, quick_size = st.SIZES["medium"], st.SIZES["quick"]
    assert {**medium.maddpg, "buffer_capacity": None} == {
        **quick_size.maddpg,
        "buffer_capacity": None,
    }
    assert medium.maddpg["buffer_capacity"] == st.team_steps(quick_size) == 48_000


def made_up(size: st.Size) -> dict[str, dict[str, Any]]:
    """Results with hand-picked coverages: learners per seed, scripted per episode."""
    results: dict[str, dict[str, Any]] = {}
    per_seed = {"maddpg": [0.70, 0.80], "matd3": [0.92, 0.96], "mappo": [0.40, 0.50]}
    for e in size.experiments:
        for c in size.communication:
            for a in st.learners(size):
                values = per_seed[a]
                results[st.learned_key(e, c, a)] = {"evaluation": {"info": {"coverage": values}}}
        episodes = {"random": [0.4, 0.6, 0.5, 0.5], "oracle": [1.0] * 4}
        for p, values in episodes.items():
            results[st.scripted_key(e, p)] = {"coverage_per_episode": values}
        for c in size.communication:
            heuristic = [0.8 if c else 0.7] * 4
            results[st.scripted_key(e, "heuristic", c)] = {"coverage_per_episode": heuristic}
    return results


def test_claims_on_made_up_results(tmp_path: Path) -> None:
    size = dataclasses.replace(
        st.SIZES["smoke"], experiments=st.EXPERIMENTS, communication=st.COMMUNICATION
    )
    (tmp_path / "figures").mkdir()
    (tmp_path / "results").mkdir()
    analysis = st.analyse(made_up(size), size, tmp_path)
    labels = {"experiment": "exp1", "communication": "off"}
    beats = find_claim(analysis.claims, st.BEATS_RANDOM, **labels)
    # MADDPG 0.70, 0.80 against random's mean 0.5 on the same episodes: +0.25 on average
    assert beats.estimate == pytest.approx(0.25) and beats.verdict == "holds"
    assert beats.asserted
    level = find_claim(
        analysis.claims,
        "MADDPG tracks the ship at least as often as the document's MADDPG",
        **labels,
    )
    # IQM of two seeds is their mean, 0.75; the interval [0.70, 0.80] is above 0.635
    assert level.estimate == pytest.approx(0.75) and level.verdict == "holds"
    exp2 = find_claim(
        analysis.claims,
        "MADDPG tracks the ship at least as often as the document's MADDPG",
        experiment="exp2",
        communication="off",
    )
    assert exp2.verdict == "does not hold"  # 0.70 is not above 0.73
    goal = find_claim(analysis.claims, "MATD3 reaches our goal of 90% coverage", **labels)
    assert goal.estimate == pytest.approx(0.94) and goal.verdict == "holds"
    share = find_claim(analysis.claims, "MADDPG reaches 90% of the oracle's coverage", **labels)
    assert share.estimate == pytest.approx(0.75) and share.verdict == "does not hold"
    random = find_claim(
        analysis.claims, "random camera motion covers 50.1%", experiment="exp1", communication="any"
    )
    # mean over the episodes 0.5; resampling the four episodes spans 0.501
    assert random.estimate == pytest.approx(0.5) and random.kind == "sanity check"
    assert random.verdict == "holds"
    random2 = find_claim(
        analysis.claims, "random camera motion covers 60.4%", experiment="exp2", communication="any"
    )
    assert random2.kind == "reproduction" and random2.verdict == "does not hold"
    asserted = {(c.labels["experiment"], c.statement) for c in analysis.claims if c.asserted}
    assert asserted == {("exp1", st.BEATS_RANDOM), ("exp2", st.BEATS_RANDOM)}
    assert len(analysis.figures) == 4 and all(p.exists() for p in analysis.figures.values())
    table = "\n".join(analysis.sections[1].lines)
    assert "0.750 [0.700, 0.800]" in table and "0.635" in table
    assert "| exp1 | on | heuristic | 0.800 [0.800, 0.800] |" in table


def claim_rows(claims: list[Any]) -> set[tuple[str, str, str]]:
    """``(statement, experiment, communication)`` of every claim."""
    return {(c.statement, c.labels["experiment"], c.labels["communication"]) for c in claims}


def test_claims_of_a_cells_subset_are_not_run_and_the_rest_measured(tmp_path: Path) -> None:
    size = dataclasses.replace(
        st.SIZES["smoke"], experiments=st.EXPERIMENTS, communication=st.COMMUNICATION
    )
    for folder in ("figures", "results"):
        (tmp_path / folder).mkdir()
    full = st.analyse(made_up(size), size, tmp_path)
    left_out = {"exp2-random", "exp1-oracle", "exp1-comm-on-matd3", "exp2-comm-on-heuristic"}
    part = {k: v for k, v in made_up(size).items() if k not in left_out}
    analysis = st.analyse(part, size, tmp_path)
    # the same claims table rows whichever cells ran
    assert claim_rows(list(analysis.claims)) == claim_rows(list(full.claims))
    off2 = {"experiment": "exp2", "communication": "off"}
    beats = find_claim(analysis.claims, st.BEATS_RANDOM, **off2)
    assert beats.verdict == "not run" and "exp2-random" in beats.note and beats.asserted
    # the goal needs the learner's cell alone: measured (IQM of 0.70, 0.80)
    goal = find_claim(analysis.claims, "MADDPG reaches our goal of 90% coverage", **off2)
    assert goal.estimate == pytest.approx(0.75) and goal.verdict == "does not hold"
    random2 = find_claim(
        analysis.claims, "random camera motion covers 60.4%", experiment="exp2", communication="any"
    )
    assert random2.verdict == "not run"
    # exp. 1 without the oracle: the shares are not run, the paired claim is measured
    off1 = {"experiment": "exp1", "communication": "off"}
    share = find_claim(analysis.claims, "MADDPG reaches 90% of the oracle's coverage", **off1)
    assert share.verdict == "not run" and "exp1-oracle" in share.note
    assert find_claim(analysis.claims, st.BEATS_RANDOM, **off1).estimate == pytest.approx(0.25)
    on1 = {"experiment": "exp1", "communication": "on"}
    matd3 = [c for c in analysis.claims if c.statement.startswith("MATD3") and c.labels == on1]
    assert len(matd3) == 3 and all(c.verdict == "not run" for c in matd3)
    maddpg = find_claim(analysis.claims, "MADDPG reaches our goal of 90% coverage", **on1)
    assert maddpg.verdict == "does not hold"
    # a finished claim keeps its full-run numbers
    for claim in analysis.claims:
        if claim.verdict != "not run":
            same = find_claim(full.claims, claim.statement, **claim.labels)
            assert (claim.estimate, claim.ci_low, claim.ci_high) == (
                same.estimate,
                same.ci_low,
                same.ci_high,
            )
    table = "\n".join(analysis.sections[1].lines)
    assert "| exp2 | any | random |" not in table and "| exp2 | any | oracle |" in table
    assert "| exp1 | on | matd3 |" not in table and "| exp2 | on | heuristic |" not in table
    # no oracle in exp. 1: no share of it
    assert "| exp1 | off | maddpg | 0.750 [0.700, 0.800] | 2 seeds | — | 0.635 |" in table


def test_scripted_cell_is_the_environments_policy_on_the_fixed_episodes(tmp_path: Path) -> None:
    oracle = st.scripted_cell(tmp_path, "exp1", "oracle", st.EVAL_SEED, 8)
    random = st.scripted_cell(tmp_path, "exp1", "random", st.EVAL_SEED, 8)
    again = st.scripted_cell(tmp_path, "exp1", "random", st.EVAL_SEED, 8)
    heard = st.scripted_cell(tmp_path, "exp1", "heuristic", st.EVAL_SEED, 8, communication=True)
    assert random == again  # the random policy's keys come from the fixed episodes
    assert heard["communication"] and not random["communication"]
    for result in (oracle, random, heard):
        per_episode = np.asarray(result["coverage_per_episode"])
        assert per_episode.shape == (8,) and np.all((per_episode >= 0) & (per_episode <= 1))
        # the per-episode coverages average to the summary's coverage; 50 steps: k / 50
        assert np.mean(per_episode) == pytest.approx(result["evaluation"]["info"]["coverage"][0])
        np.testing.assert_allclose(per_episode * 50, np.round(per_episode * 50), atol=1e-4)
    assert np.mean(oracle["coverage_per_episode"]) > np.mean(random["coverage_per_episode"])
    with pytest.raises(ValueError, match="unknown policy 'greedy'"):
        st.scripted_cell(tmp_path, "exp1", "greedy", st.EVAL_SEED, 8)


def test_smoke_run(tmp_path: Path) -> None:
    outcome = run_reproduction(REPRODUCTION, "smoke", tmp_path, progress=False, command=["test"])
    size = st.SIZES["smoke"]
    assert set(outcome.cells_run) == {c.key for c in st.grid(size)}
    # the settings smoke does not run keep their claims, as not run (the asserted ones too)
    skipped = find_claim(outcome.claims, st.BEATS_RANDOM, experiment="exp2", communication="off")
    assert skipped.verdict == "not run" and skipped.asserted
    assert (
        find_claim(
            outcome.claims,
            "random camera motion covers 60.4%",
            experiment="exp2",
            communication="any",
        ).verdict
        == "not run"
    )
    report = outcome.report.read_text()
    assert "## Coverage" in report and "## Claims" in report
    assert (outcome.run_dir / "results" / "coverage.csv").exists()
    beats = find_claim(outcome.claims, st.BEATS_RANDOM, experiment="exp1", communication="off")
    maddpg = np.asarray(
        outcome.results["exp1-comm-off-maddpg"]["evaluation"]["info"]["coverage"], np.float64
    )
    random = np.mean(outcome.results["exp1-random"]["coverage_per_episode"])
    assert beats.estimate == pytest.approx(float(np.mean(maddpg - random)))


# -- the claims at the quick size -----------------------------------------------------------------
# st.ASSERTED, chosen before this test first ran: MADDPG covers more than random camera motion
# on exp. 1 and exp. 2 without communication (the document's one comparison, in its setting).
# Only the cells those claims need run — both experiments' MADDPG cell without communication
# and random tilting — the same cells as in `spacemarl reproduce ship-tracking --size quick`.
CLAIM_CELLS = ["exp?-comm-off-maddpg", "exp?-random"]


@pytest.mark.claim
def test_quick_maddpg_covers_more_than_random(tmp_path: Path) -> None:
    quick = st.SIZES["quick"]
    outcome = run_reproduction(
        REPRODUCTION,
        "quick",
        tmp_path,
        progress=False,
        command=["pytest", "claim"],
        cells=CLAIM_CELLS,
    )
    for claim in outcome.claims:
        if claim.verdict != "not run":
            print(f"{claim.statement:<68} {claim.labels} {claim.verdict:<14} {claim.estimate}")
    print(f"report: {outcome.report}")
    assert set(outcome.cells_run) == {
        "exp1-comm-off-maddpg",
        "exp2-comm-off-maddpg",
        "exp1-random",
        "exp2-random",
    }
    asserted = {
        (c.labels["experiment"], c.labels["communication"] == "on", c.statement)
        for c in outcome.claims
        if c.asserted
    }
    assert asserted == st.ASSERTED
    for experiment, comm, statement in sorted(st.ASSERTED):
        claim = find_claim(
            outcome.claims, statement, experiment=experiment, communication=st.comm_label(comm)
        )
        assert claim.n_seeds == quick.seeds
        assert claim.holds, claim

"""The eos reproduction: its cells, its claims on made-up results, the pipeline at the smoke
size, and the claim at the quick size."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Any

import jax
import numpy as np
import pytest

from spacemarl.analysis.claims import Claim, find_claim, read_claims
from spacemarl.experiments import REPRODUCTIONS, eos
from spacemarl.experiments.framework import ReproductionOutcome, run_reproduction
from spacemarl.pipeline import RunSpec, build, evaluate_policies, load_policies
from spacemarl.pipeline.cell import RUN_CELL
from spacemarl.pipeline.train import init_states

REPRODUCTION = eos.REPRODUCTION
SMOKE_KEYS = [
    "single-12.5-25-dqn",
    "single-12.5-25-a2c",
    "indirect-partial-r1-a2c",
    "indirect-partial-r2-a2c",
    "direct-3-heterogeneous-a2c",
    "direct-3-heterogeneous-mappo",
    "direct-3-heterogeneous-mapoca",
]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> ReproductionOutcome:
    return run_reproduction(
        REPRODUCTION, "smoke", tmp_path_factory.mktemp("runs"), progress=False, command=["test"]
    )


# -- cells ----------------------------------------------------------------------------------------
def test_cells_are_pipeline_runs_with_paired_seeds_and_shared_evaluation_keys() -> None:
    size = eos.SIZES["smoke"]
    cells = eos.grid(size)
    assert [c.key for c in cells] == SMOKE_KEYS  # the key scheme of earlier run folders
    assert {c.fn for c in cells} == {RUN_CELL}
    assert all(c.kwargs["heuristic"] for c in cells)
    specs = {c.key: RunSpec.from_json(c.kwargs["spec"]) for c in cells}
    for spec in specs.values():
        assert (spec.env_id, spec.seeds, spec.seed) == ("eos-v0", size.seeds, 0)
        assert (spec.eval_seed, spec.eval_episodes) == (eos.EVAL_SEED, size.eval_episodes)
        assert spec.log_every == max(1, spec.updates // size.points)
    dqn, a2c = specs["single-12.5-25-dqn"], specs["single-12.5-25-a2c"]
    assert (dqn.algo, dqn.overrides) == ("dqn", {"coverage": "12.5-25"})
    # DQN's replay is sized from the run's own budget; the small networks of the size
    assert dqn.config["total_updates"] == size.dqn_updates == dqn.updates
    assert dqn.config["hidden_sizes"] == [8] and a2c.config["trunk_sizes"] == [8]
    assert specs["indirect-partial-r2-a2c"].overrides == {"reward": "r2"}
    assert specs["direct-3-heterogeneous-a2c"].preset == "direct-3-heterogeneous"
    # the same size always gives the same cells (a rerun recognises finished ones)
    assert [c.to_json() for c in eos.grid(size)] == [c.to_json() for c in cells]
    quick = eos.SIZES["quick"]
    assert quick.seeds >= 5
    assert [c.key for c in eos.grid(quick)] == [
        "single-12.5-25-dqn",
        "single-12.5-25-a2c",
        "indirect-partial-r1-a2c",
        "indirect-partial-r2-a2c",
        "indirect-partial-r3-a2c",
        "direct-3-homogeneous-a2c",
        "direct-3-homogeneous-mappo",
        "direct-3-homogeneous-mapoca",
        "direct-3-heterogeneous-a2c",
        "direct-3-heterogeneous-mappo",
        "direct-3-heterogeneous-mapoca",
    ]


@pytest.mark.parametrize("size_name", ["smoke", "quick", "medium", "full"])
def test_direct_learners_share_seeds_evaluation_and_budget(size_name: str) -> None:
    size = eos.SIZES[size_name]
    specs = {s.key: eos.run_spec(size, s) for s in eos.settings(size) if s.part == "direct"}
    a2c_budget = size.multi_updates * eos.a2c_steps_per_update(size)
    for preset in size.direct:
        a2c = specs[f"{preset}-a2c"]
        for algo in ("mappo", "mapoca"):
            spec = specs[f"{preset}-{algo}"]
            assert (spec.algo, spec.preset, spec.overrides) == (algo, preset, {})
            same = ("seeds", "seed", "eval_seed", "eval_episodes", "env_id")
            assert [getattr(spec, f) for f in same] == [getattr(a2c, f) for f in same]
            config = spec.config
            # the A2C cells' environments, the same team env-steps per seed
            assert config["num_envs"] == a2c.config.get("num_envs", 16)
            assert spec.updates * config["num_envs"] * config["rollout_length"] == a2c_budget
            if algo == "mapoca":  # lr, ε and β decay over the run, as ML-Agents' max_steps
                assert config["decay_updates"] == spec.updates
    if size_name in ("quick", "medium"):
        # networks of the A2C cells' width (64 → 64) where the configs allow
        mappo = specs["direct-3-heterogeneous-mappo"].config
        mapoca = specs["direct-3-heterogeneous-mapoca"].config
        assert mappo["hidden_sizes"] == mappo["critic_hidden_sizes"] == [64, 64]
        assert mapoca["hidden_sizes"] == mapoca["critic_hidden_sizes"] == [64, 64]
        assert mapoca["critic_embed_dim"] == 64
    assert eos.batch_schedule(size)[2] == a2c_budget


def test_a_budget_that_is_no_whole_number_of_updates_is_refused() -> None:
    size = dataclasses.replace(eos.SIZES["quick"], batch_rollout=7)  # 96 000 / (32 × 7)
    with pytest.raises(ValueError, match="batch_rollout = 7"):
        eos.batch_schedule(size)


def test_capture_cap_is_twenty_times_the_team_memory() -> None:
    size = eos.SIZES["smoke"]
    caps = {
        s.key: eos.capture_cap(eos.run_spec(size, s))
        for s in eos.settings(dataclasses.replace(size, direct=eos.DIRECT))
    }
    assert caps["single-12.5-25-a2c"] == 200
    assert caps["indirect-partial-r1-a2c"] == 400
    assert caps["direct-2-heterogeneous-a2c"] == 400
    assert caps["direct-3-homogeneous-a2c"] == 600


# -- the analysis on made-up results ------------------------------------------------------------
SEEDS = 5
POINTS = 10


def _fake(
    setting: eos.Setting,
    eval_captured: list[float],
    captured: list[float] | None = None,
    transferred: list[float] | None = None,
    finished: list[int] | None = None,
    per_satellite: list[list[float]] | None = None,
) -> dict[str, Any]:
    """A run_cell result of ``setting`` with the same curve in every seed."""
    zeros = [0.0] * POINTS

    def rows(values: list[float] | None) -> list[list[float]]:
        return [list(values or zeros)] * SEEDS

    spec = eos.run_spec(dataclasses.replace(eos.SIZES["smoke"], seeds=SEEDS), setting)
    info = {name: rows(None) for name in eos.INFO_COLUMNS}
    info.update({eos.CAPTURED: rows(captured), eos.TRANSFERRED: rows(transferred)})
    evaluated = {eos.CAPTURED: eval_captured, eos.TRANSFERRED: [0.0] * SEEDS}
    evaluation: dict[str, Any] = {
        "return": [0.0] * SEEDS,
        "info": {**evaluated, eos.DOWNLINKED: [0.0] * SEEDS},
    }
    if per_satellite is not None:
        evaluation["info_per_agent"] = {"captured": per_satellite}
    return {
        "spec": spec.to_json(),
        "seconds": 1.0,
        "evaluation": evaluation,
        "heuristic": {
            "return": [0.0],
            "info": {eos.CAPTURED: [0.0], eos.TRANSFERRED: [0.0], eos.DOWNLINKED: [0.0]},
        },
        "curves": {
            "updates": list(range(1, POINTS + 1)),
            "episodes": {
                "returns": rows(None),
                "lengths": rows(None),
                "finished": [list(finished or [1] * POINTS)] * SEEDS,
                "info": info,
            },
        },
    }


def _results() -> dict[str, dict[str, Any]]:
    single = {"coverage": "12.5-25"}
    indirect = {
        r: eos.Setting("indirect", "a2c", "indirect-partial", {"reward": r})
        for r in ("r1", "r2", "r3")
    }
    flat, rising = [40.0] * POINTS, [40.0 * t for t in range(POINTS)]
    return {
        "single-12.5-25-a2c": _fake(
            eos.Setting("single", "a2c", "single", single), [200.0] * SEEDS, [200.0] * POINTS
        ),
        # DQN learned (0 → 30 captures per training episode) and is greedy at the cap in 4 seeds
        "single-12.5-25-dqn": _fake(
            eos.Setting("single", "dqn", "single", single),
            [200.0, 200.0, 150.0, 200.0, 200.0],
            [0.0] + [30.0] * (POINTS - 1),
        ),
        "indirect-partial-r1-a2c": _fake(indirect["r1"], [0.0] * SEEDS, flat),
        "indirect-partial-r2-a2c": _fake(indirect["r2"], [0.0] * SEEDS, rising),
        "indirect-partial-r3-a2c": _fake(indirect["r3"], [0.0] * SEEDS, flat),
        "direct-3-homogeneous-a2c": _fake(
            eos.Setting("direct", "a2c", "direct-3-homogeneous"),
            [300.0] * SEEDS,
            [0.0] + [300.0] * (POINTS - 1),
            [80.0] + [0.0] * (POINTS - 1),
        ),
        "direct-3-heterogeneous-a2c": _fake(
            eos.Setting("direct", "a2c", "direct-3-heterogeneous"),
            [55.0] * SEEDS,
            [120.0] + [55.0] * (POINTS - 1),
            [2.0] * POINTS,
        ),
    }


def _claim(claims: list[Claim], statement: str) -> Claim:
    (claim,) = [c for c in claims if c.statement == statement]
    return claim


def test_claims_follow_the_stated_rules() -> None:
    claims = eos.claims_of(_results())
    assert len(claims) == 13 and all(c.kind == "reproduction" for c in claims)
    cap = _claim(claims, "A2C reaches the cap")
    assert cap.holds and cap.estimate == 200.0 and cap.rule.threshold == pytest.approx(190.0)
    assert [c.statement for c in claims if c.asserted] == ["A2C reaches the cap"]
    training = _claim(claims, "A2C > DQN in training")
    assert training.holds and training.estimate == pytest.approx(200.0 - 30.0)
    assert _claim(claims, "DQN stalls in training").holds  # 30 per episode, below 190
    # DQN's greedy policy at the cap in 4 of 5 seeds: differences 0, 0, 50, 0, 0
    greedy = _claim(claims, "A2C > DQN greedy")
    assert greedy.estimate == pytest.approx(10.0) and not greedy.holds
    assert greedy.verdict == "does not hold"
    assert not _claim(claims, "DQN greedy below the cap (poor Q-function)").holds
    partial = find_claim(claims, "R2 learns fastest", scenario="indirect-partial")
    # AUC: R2 mean 180 / 400 = 0.45, R1 = R3 = 40 / 400 = 0.1
    assert partial.holds and partial.estimate == pytest.approx(0.35)
    assert find_claim(claims, "R2 learns fastest", scenario="indirect-full").verdict == "not run"
    fall = _claim(claims, "3 homogeneous: transfers fall")
    assert fall.holds and fall.estimate == pytest.approx(80.0)  # first − last point
    stop = _claim(claims, "3 homogeneous stop transferring")
    assert stop.holds and stop.estimate == 0.0
    assert _claim(claims, "3 homogeneous stay below 600").holds
    band = _claim(claims, "3 heterogeneous: 50–60 captures")
    assert band.holds and band.estimate == pytest.approx(55.0)  # moved 65 ≥ 60: learned
    lazy = _claim(claims, "3 heterogeneous: few transfers")
    assert lazy.holds and lazy.estimate == pytest.approx(2 / 55)


def test_a_holds_of_an_untrained_team_is_uninformative() -> None:
    results = _results()
    # the teams' captures do not move from the start: every "below" / "band" claim that
    # holds says nothing about training
    results["direct-3-homogeneous-a2c"] = _fake(
        eos.Setting("direct", "a2c", "direct-3-homogeneous"),
        [51.0] * SEEDS,
        [51.0] * POINTS,
        [80.0] + [0.0] * (POINTS - 1),
    )
    results["direct-3-heterogeneous-a2c"] = _fake(
        eos.Setting("direct", "a2c", "direct-3-heterogeneous"),
        [55.0] * SEEDS,
        [62.0] + [55.0] * (POINTS - 1),  # moved 7 < 60 = 10 % of the cap
        [2.0] * POINTS,
    )
    results["single-12.5-25-dqn"] = _fake(
        eos.Setting("single", "dqn", "single", {"coverage": "12.5-25"}),
        [20.0] * SEEDS,
        [25.0] * POINTS,
    )
    claims = eos.claims_of(results)
    for statement in (
        "3 homogeneous stay below 600",
        "3 heterogeneous: 50–60 captures",
        "3 heterogeneous: few transfers",
        "DQN stalls in training",
        "DQN greedy below the cap (poor Q-function)",
    ):
        claim = _claim(claims, statement)
        assert claim.verdict == "uninformative", claim
        assert "an untrained team meets this rule too" in claim.note
    assert "moved by 7.0" in _claim(claims, "3 heterogeneous: 50–60 captures").note
    below = _claim(claims, "3 homogeneous stay below 600")
    assert below.estimate == 51.0 and below.ci_high == 51.0  # the numbers stay reported
    # claims about a change or a learner that did learn are untouched
    assert _claim(claims, "3 homogeneous: transfers fall").holds
    assert _claim(claims, "A2C > DQN in training").holds


def test_the_same_rules_reject_the_opposite_outcomes() -> None:
    results = _results()
    results["single-12.5-25-a2c"] = _fake(
        eos.Setting("single", "a2c", "single", {"coverage": "12.5-25"}),
        [150.0, 200.0, 120.0, 200.0, 180.0],
        [200.0] * POINTS,
    )
    results["direct-3-heterogeneous-a2c"] = _fake(
        eos.Setting("direct", "a2c", "direct-3-heterogeneous"),
        [55.0] * SEEDS,
        [0.0] + [120.0] * (POINTS - 1),
        [40.0] * POINTS,
    )
    claims = eos.claims_of(results)
    for statement in (
        "A2C reaches the cap",
        "3 heterogeneous: 50–60 captures",
        "3 heterogeneous: few transfers",
    ):
        assert _claim(claims, statement).verdict == "does not hold", statement


def test_initial_levels_ignore_the_points_before_the_first_finished_episode() -> None:
    # no episode finished in the first two blocks: the pipeline reports 0 there, which no
    # episode measured; the initial level reads the first measured value (80) instead
    result = _fake(
        eos.Setting("direct", "a2c", "direct-3-homogeneous"),
        [0.0] * SEEDS,
        transferred=[0.0, 0.0] + [80.0] * (POINTS - 2),
        finished=[0, 0] + [3] * (POINTS - 2),
    )
    np.testing.assert_array_equal(eos.curve(result, eos.TRANSFERRED)[0], [80.0] * POINTS)
    np.testing.assert_array_equal(eos.training_episodes(result), np.cumsum([0, 0] + [3] * 8))
    claims = eos.homogeneous_claims({"direct-3-homogeneous-a2c": result})
    assert _claim(claims, "3 homogeneous: transfers fall").estimate == 0.0


def test_direct_table_gives_each_satellites_share_and_the_paired_difference() -> None:
    heterogeneous = "direct-3-heterogeneous"
    results = _results()
    # MAPPO: greedy captures 10 more than A2C (55) in every seed; satellite 0 takes 3/4
    results[f"{heterogeneous}-mappo"] = _fake(
        eos.Setting("direct", "mappo", heterogeneous),
        [65.0] * SEEDS,
        [60.0] * POINTS,
        per_satellite=[[30.0, 10.0, 0.0]] * (SEEDS - 1) + [[0.0, 0.0, 0.0]],
    )
    shares = eos.capture_shares(results[f"{heterogeneous}-mappo"])
    assert shares is not None and shares.shape == (SEEDS, 3)
    np.testing.assert_allclose(shares[0], [0.75, 0.25, 0.0])
    assert np.all(np.isnan(shares[-1]))  # a seed without captures has no shares
    assert eos.capture_shares(results[f"{heterogeneous}-a2c"]) is None  # no per-agent counts
    rows = {(r[0], r[1]): r for r in eos.direct_rows(results)}
    assert set(rows) == {
        ("direct-3-homogeneous", "A2C"),
        ("direct-3-homogeneous", "heuristic"),
        (heterogeneous, "A2C"),
        (heterogeneous, "MAPPO"),
        (heterogeneous, "heuristic"),
    }
    mappo = rows[(heterogeneous, "MAPPO")]
    assert mappo[3].startswith("65.0 [65.0, 65.0]")  # IQM [CI] of the greedy captures
    assert mappo[4] == "+10.0 [+10.0, +10.0]"  # paired with A2C's 55 seed by seed
    assert mappo[7] == "0.75 / 0.25 / 0.00"  # the mean over the seeds that captured
    assert rows[(heterogeneous, "A2C")][4] == "—" and rows[(heterogeneous, "A2C")][7] == "—"
    # the budget column reads the cell's last curve point (made up here: 10 updates)
    assert mappo[2] == f"{eos.team_env_steps(results[f'{heterogeneous}-mappo'])[-1]:.0f}"
    section = eos._direct_section(results)
    assert section is not None and "MA-POCA" in section.title
    assert eos._direct_section({}) is None
    # no claim is about the new learners: the claims are the same 13
    assert len(eos.claims_of(results)) == 13


def test_missing_cells_are_not_run() -> None:
    claims = eos.claims_of({})
    assert len(claims) == 13
    assert {c.verdict for c in claims} == {"not run"}
    assert [c.statement for c in claims if c.asserted] == ["A2C reaches the cap"]


# -- the pipeline at the smoke size -------------------------------------------------------------
def test_smoke_run_writes_the_report_folder(smoke_run: ReproductionOutcome) -> None:
    run_dir = smoke_run.run_dir
    size = eos.SIZES["smoke"]
    names = ["config.json", "report.md", "claims.json", "claims.csv", "results/curves.csv"]
    names += ["results/evaluation.csv", "figures/indirect-partial_rewards.png"]
    names += ["figures/direct-3-heterogeneous-a2c_transferred.png"]
    for key in SMOKE_KEYS:
        names += [f"results/{key}.json", f"figures/{key}_captured.png"]
        names += [f"cells/{key}/policies/{key}.msgpack", f"cells/{key}/policies/{key}.json"]
    for name in names:
        assert (run_dir / name).stat().st_size > 0, name
    assert not list(run_dir.glob("cells/*/checkpoint.msgpack"))  # removed after each cell
    assert sorted(smoke_run.cells_run) == sorted(SMOKE_KEYS)

    report = (run_dir / "report.md").read_text()
    order = ["## Provenance", "## Setting", "## Cells", "## Claims", "## Figures"]
    assert [report.index(h) for h in order] == sorted(report.index(h) for h in order)
    assert "the document reports" in report and "git commit" in report
    assert read_claims(run_dir / "claims.json") == smoke_run.claims
    assert len(smoke_run.claims) == 13
    with (run_dir / "results" / "curves.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    points = [len(smoke_run.results[key]["curves"]["updates"]) for key in SMOKE_KEYS]
    assert len(rows) == size.seeds * sum(points)
    # MAPPO and MA-POCA: one update of 4 envs × 40 steps, the A2C cell's 8 × 4 × 5
    assert points == [size.points] * 5 + [1, 1]
    with (run_dir / "results" / "evaluation.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(SMOKE_KEYS) * (size.seeds + 1)

    result = smoke_run.results["single-12.5-25-a2c"]
    assert np.shape(result["curves"]["episodes"]["info"][eos.CAPTURED]) == (
        size.seeds,
        size.points,
    )
    assert np.shape(result["evaluation"]["info"][eos.CAPTURED]) == (size.seeds,)
    # the heuristic, on the same evaluation keys, keeps a reserve and never starves
    assert result["heuristic"]["info"][eos.CAPTURED] == [200.0]
    assert result["heuristic"]["info"]["starved"] == [0.0]
    # 8 updates × 4 environments × 5 steps, on the x-axis of the reward figure
    assert eos.team_env_steps(result)[-1] == size.single_updates * 4 * 5
    claim = find_claim(smoke_run.claims, "A2C reaches the cap")
    assert claim.per_seed == tuple(result["evaluation"]["info"][eos.CAPTURED])


def test_smoke_run_trains_mappo_and_mapoca_beside_a2c(smoke_run: ReproductionOutcome) -> None:
    size = eos.SIZES["smoke"]
    budget = size.multi_updates * 4 * 5
    for algo in ("a2c", "mappo", "mapoca"):
        result = smoke_run.results[f"direct-3-heterogeneous-{algo}"]
        assert result["algorithm"] == algo
        assert eos.team_env_steps(result)[-1] == budget
        # every satellite's greedy captures; their sum is the team's total, seed by seed
        per_satellite = np.asarray(result["evaluation"]["info_per_agent"]["captured"])
        assert per_satellite.shape == (size.seeds, 3)
        np.testing.assert_allclose(
            per_satellite.sum(axis=1), result["evaluation"]["info"][eos.CAPTURED], rtol=1e-6
        )
        # EOS's per-agent info fields average over the satellites in "info"
        np.testing.assert_allclose(
            per_satellite.mean(axis=1), result["evaluation"]["info"]["captured"], rtol=1e-6
        )
    report = (smoke_run.run_dir / "report.md").read_text()
    assert "## Direct cooperation: A2C, MAPPO and MA-POCA" in report
    for name in ("| direct-3-heterogeneous | MAPPO |", "| direct-3-heterogeneous | MA-POCA |"):
        assert name in report
    with (smoke_run.run_dir / "results" / "evaluation.csv").open() as handle:
        rows = [r for r in csv.DictReader(handle) if r["cell"].endswith("-mapoca")]
    assert len(rows) == size.seeds + 1 and all(
        len(r["captured_per_satellite"].split()) == 3 for r in rows
    )


def test_saved_policies_reload_to_the_reported_evaluation(smoke_run: ReproductionOutcome) -> None:
    key = "single-12.5-25-a2c"
    result = smoke_run.results[key]
    loaded = load_policies(smoke_run.run_dir / "cells" / key / result["policies"])
    spec = RunSpec.from_json(result["spec"])
    assert loaded.spec == spec
    evaluation = evaluate_policies(
        loaded.algo,
        loaded.params,
        loaded.policies,
        eval_seed=spec.eval_seed,
        episodes=spec.eval_episodes,
    ).summary()
    assert evaluation["info"] == result["evaluation"]["info"]
    # the saved parameters are the trained ones, not a fresh initialisation
    _, params, algo = build(spec)
    fresh = jax.vmap(algo.policy_params)(init_states(spec, algo, params))
    changed = jax.tree_util.tree_map(
        lambda a, b: bool(np.any(np.asarray(a) != np.asarray(b))), fresh, loaded.policies
    )
    assert any(jax.tree_util.tree_leaves(changed))


def test_registry_lists_the_reproduction(tmp_path: Path) -> None:
    assert REPRODUCTIONS["eos"] is REPRODUCTION
    with pytest.raises(ValueError, match="size"):
        run_reproduction(REPRODUCTION, "huge", tmp_path, progress=False)


# -- the claim at the quick size ------------------------------------------------------------------
# The claim the claim test asserts, chosen before it first ran (it is the one the test asserted
# before the reproduction moved onto the framework). The test runs only the quick size's
# single-agent A2C cell — the same RunSpec as in `spacemarl reproduce eos --quick` — so that it
# fits the claim-test budget; every other claim is reported only (docs/reproductions/eos.md).
ASSERTED = {("single 12.5–25 %", "A2C reaches the cap")}


@pytest.mark.claim
def test_quick_a2c_reaches_the_single_agent_cap(tmp_path: Path) -> None:
    quick = eos.SIZES["quick"]
    variant = dataclasses.replace(quick, single_algos=("a2c",), observations=(), direct=())
    reproduction = REPRODUCTION.with_size("quick", variant)
    assert [c.to_json() for c in eos.grid(variant)] == [
        c.to_json() for c in eos.grid(quick) if c.key == "single-12.5-25-a2c"
    ]
    outcome = run_reproduction(
        reproduction, "quick", tmp_path, progress=False, command=["pytest", "claim"]
    )
    for claim in outcome.claims:
        print(f"{claim.statement:<44} {claim.verdict:<14} {claim.estimate}", claim.note)
    print(f"report: {outcome.report}")
    assert {(c.labels["scenario"], c.statement) for c in outcome.claims if c.asserted} == ASSERTED
    for scenario, statement in ASSERTED:
        claim = find_claim(outcome.claims, statement, scenario=scenario)
        assert claim.holds, claim
        assert claim.n_seeds == quick.seeds

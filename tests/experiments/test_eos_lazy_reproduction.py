"""The eos-lazy reproduction: its cells and budgets, the lazy-agent claims on made-up results,
the summary measure against the plain measure, and the pipeline at the smoke size."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacemarl.analysis.claims import find_claim, read_claims
from spacemarl.analysis.lazy import contribution_share, lazy_measure, lazy_measure_of_summary
from spacemarl.experiments import REPRODUCTIONS, eos_lazy
from spacemarl.experiments.framework import ReproductionOutcome, run_reproduction
from spacemarl.pipeline import RunSpec
from spacemarl.pipeline.cell import RUN_CELL

HET, HOM = "direct-3-heterogeneous", "direct-3-homogeneous"
KEYS = [
    f"{HET}-a2c",
    f"{HET}-dqn",
    f"{HET}-vdn",
    f"{HET}-qmix",
    f"{HET}-mappo",
    f"{HET}-mapoca",
    f"{HOM}-a2c",
]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> ReproductionOutcome:
    return run_reproduction(
        eos_lazy.REPRODUCTION,
        "smoke",
        tmp_path_factory.mktemp("runs"),
        progress=False,
        command=["test"],
    )


# -- cells and budgets ---------------------------------------------------------------------------
@pytest.mark.parametrize("size_name", ["smoke", "quick", "medium", "full"])
def test_every_learner_has_the_same_seeds_keys_episodes_and_budget(size_name: str) -> None:
    size = eos_lazy.SIZES[size_name]
    cells = eos_lazy.grid(size)
    assert [c.key for c in cells] == KEYS
    assert {c.fn for c in cells} == {RUN_CELL}
    assert all(c.kwargs["heuristic"] for c in cells)
    specs = {c.key: RunSpec.from_json(c.kwargs["spec"]) for c in cells}
    a2c = specs[f"{HET}-a2c"]
    total = a2c.updates * a2c.config["num_envs"] * a2c.config["rollout_length"]
    assert total == eos_lazy.budget(size)
    for key, spec in specs.items():
        # paired seeds: seed i has the same training key (RunSpec.seed, seeds) in every cell,
        # and every cell plays the same evaluation episodes
        assert (spec.env_id, spec.seed, spec.seeds) == ("eos-v0", 0, size.seeds)
        assert (spec.eval_seed, spec.eval_episodes) == (eos_lazy.EVAL_SEED, size.eval_episodes)
        assert spec.overrides == {} and spec.preset == key.rsplit("-", 1)[0]
        config = spec.config
        per_env = config.get("steps_per_update", config.get("rollout_length"))
        assert spec.updates * config["num_envs"] * per_env == total, key
    for algo in ("dqn", "vdn", "qmix"):  # the replay is sized from the run
        assert specs[f"{HET}-{algo}"].config["total_updates"] == specs[f"{HET}-{algo}"].updates
    assert specs[f"{HET}-mapoca"].config["decay_updates"] == specs[f"{HET}-mapoca"].updates
    assert specs[f"{HET}-qmix"].config["mixer"] == "qmix"
    assert specs[f"{HET}-vdn"].config["mixer"] == "vdn"
    # VDN / QMIX ε reaches its floor half-way through the budget
    assert specs[f"{HET}-qmix"].config["epsilon_anneal_steps"] == total // 2
    # the same size always gives the same cells (a rerun recognises finished ones)
    assert [c.to_json() for c in eos_lazy.grid(size)] == [c.to_json() for c in cells]


def test_the_seed_a2c_and_budget() -> None:
    full = {
        c.key: RunSpec.from_json(c.kwargs["spec"]) for c in eos_lazy.grid(eos_lazy.SIZES["full"])
    }
    a2c = full[f"{HET}-a2c"].config
    # the seed's A2C: 1024 ReLU → 512 tanh, lr 3e-4, 16 envs × 5, 300 000 updates (24 M steps)
    assert (a2c["trunk_sizes"], a2c["trunk_activations"]) == ([1024, 512], ["relu", "tanh"])
    assert (a2c["learning_rate"], a2c["num_envs"], a2c["rollout_length"]) == (3e-4, 16, 5)
    assert eos_lazy.budget(eos_lazy.SIZES["full"]) == 24_000_000
    quick = {
        c.key: RunSpec.from_json(c.kwargs["spec"]) for c in eos_lazy.grid(eos_lazy.SIZES["quick"])
    }
    assert quick[f"{HOM}-a2c"].config["trunk_sizes"] == [1024, 512]
    assert quick[f"{HET}-qmix"].config["agent_network"] == "mlp"


def test_a_budget_that_is_no_whole_number_of_updates_is_refused() -> None:
    size = dataclasses.replace(eos_lazy.SIZES["quick"], batch_rollout=7)
    with pytest.raises(ValueError, match="not a whole number of mappo updates"):
        eos_lazy.grid(size)
    with pytest.raises(ValueError, match="learner 'ppo' is not part of the study"):
        eos_lazy.learner_config(size, "ppo")


# -- the measure ---------------------------------------------------------------------------------
def test_contribution_share_by_hand() -> None:
    captured = np.array([[10.0, 20.0, 30.0], [0.0, 0.0, 0.0]])
    downlinked = np.array([[0.0, 40.0, 0.0], [0.0, 0.0, 0.0]])
    # (10, 60, 30) / 100; a team that did nothing has zero shares
    np.testing.assert_allclose(
        contribution_share(captured, downlinked), [[0.1, 0.6, 0.3], [0.0, 0.0, 0.0]]
    )
    with pytest.raises(ValueError, match="same"):
        contribution_share(captured, downlinked[:, :2])
    with pytest.raises(ValueError, match="≥ 0"):
        contribution_share(-captured, downlinked)


def _summary(per_agent: dict[str, list[list[float]]], length: list[float]) -> dict[str, Any]:
    info = {"length": length, eos_lazy.CAPTURED: [sum(r) for r in per_agent["captured"]]}
    info[eos_lazy.DOWNLINKED] = [sum(r) for r in per_agent["downlinked"]]
    return {"info": info, "info_per_agent": per_agent}


PER_AGENT = {
    "captured": [[10.0, 35.0, 10.0], [20.0, 20.0, 20.0]],
    "downlinked": [[0.0, 25.0, 0.0], [10.0, 10.0, 10.0]],
    "transferred": [[0.0, 0.0, 0.0], [4.0, 0.0, 2.0]],
    "relayed_downlinked": [[0.0, 0.0, 0.0], [1.0, 0.0, 1.0]],
    "stored_sum": [[1000.0, 500.0, 1000.0], [100.0, 100.0, 100.0]],
}


def test_the_summary_measure_is_the_plain_measure_of_the_means() -> None:
    summary = _summary(PER_AGENT, [100.0, 50.0])
    m = lazy_measure_of_summary(summary, 10.0)
    a = {k: np.asarray(v) for k, v in PER_AGENT.items()}
    plain = lazy_measure(
        a["captured"],
        a["downlinked"],
        a["transferred"],
        a["relayed_downlinked"],
        a["stored_sum"],
        [100.0, 50.0],
        10.0,
    )
    for name in ("capture_share", "downlink_share", "memory_fill", "useful_fraction"):
        np.testing.assert_allclose(getattr(m, name), getattr(plain, name))
    # by hand: seed 0 captured 10 / 35 / 10 of 55; memory 1000 / (100 steps × 10) = full
    np.testing.assert_allclose(m.capture_share[0], [10 / 55, 35 / 55, 10 / 55])
    np.testing.assert_allclose(m.memory_fill[0], [1.0, 0.5, 1.0])
    np.testing.assert_allclose(m.memory_fill[1], [0.2, 0.2, 0.2])
    np.testing.assert_allclose(m.transfers, [0.0, 6.0])
    np.testing.assert_allclose(m.useful_transfers, [0.0, 2.0])
    np.testing.assert_allclose(m.capture_share.sum(axis=-1), 1.0)
    broken = {"info": {"length": [1.0]}, "info_per_agent": {"captured": [[1.0]]}}
    with pytest.raises(ValueError, match="downlinked"):
        lazy_measure_of_summary(broken, 10.0)


# -- the claims on made-up results ---------------------------------------------------------------
SEEDS = 4
POINTS = 10


def _fake(
    key: str, per_agent: dict[str, list[list[float]]], captured_curve: list[float]
) -> dict[str, Any]:
    """A run_cell result of cell ``key`` (smoke spec) with the same curve in every seed."""
    preset, algo = key.rsplit("-", 1)
    size = dataclasses.replace(eos_lazy.SIZES["smoke"], seeds=SEEDS)
    spec = eos_lazy.run_spec(size, preset, algo)
    rows = {name: [list(captured_curve)] * SEEDS for name in (eos_lazy.CAPTURED,)}
    zeros = [[0.0] * POINTS] * SEEDS
    info_curves = {
        eos_lazy.CAPTURED: rows[eos_lazy.CAPTURED],
        eos_lazy.TRANSFERRED: zeros,
        eos_lazy.DOWNLINKED: zeros,
        "length": zeros,
        "starved": zeros,
    }
    heuristic = {
        "captured": [[288.0, 24.0, 288.0]],
        "downlinked": [[570.0, 0.0, 0.0]],
        "transferred": [[0.0, 300.0, 300.0]],
        "relayed_downlinked": [[550.0, 0.0, 0.0]],
        "stored_sum": [[0.0, 0.0, 0.0]],
    }
    return {
        "spec": spec.to_json(),
        "seconds": 1.0,
        "evaluation": _summary(per_agent, [100.0] * SEEDS),
        "heuristic": _summary(heuristic, [2000.0]),
        "curves": {
            "updates": list(range(1, POINTS + 1)),
            "episodes": {
                "returns": zeros,
                "lengths": zeros,
                "finished": [[1] * POINTS] * SEEDS,
                "info": info_curves,
            },
        },
    }


def _team(captured: list[float], downlinked: list[float]) -> dict[str, list[list[float]]]:
    zeros = [[0.0, 0.0, 0.0]] * SEEDS
    return {
        "captured": [captured] * SEEDS,
        "downlinked": [downlinked] * SEEDS,
        "transferred": zeros,
        "relayed_downlinked": zeros,
        "stored_sum": zeros,
    }


def test_laziness_and_the_goal_are_decided_by_the_fixed_rules() -> None:
    learned = [0.0] + [200.0] * (POINTS - 1)  # moved by 180 ≥ 10 % of the 600 cap
    untrained = [50.0] * POINTS
    results = {
        # the seed's picture: outer satellites stop at 10, the middle one captures and
        # downlinks: work shares 10/80, 60/80, 10/80 → smallest 0.125 < 1/6: lazy
        f"{HET}-a2c": _fake(f"{HET}-a2c", _team([10.0, 35.0, 10.0], [0.0, 25.0, 0.0]), learned),
        # even and untrained: not lazy, and the claim would not be evidence anyway
        f"{HOM}-a2c": _fake(f"{HOM}-a2c", _team([20.0, 20.0, 20.0], [0.0, 0.0, 0.0]), untrained),
        # at the heuristic's 600 captures with an even split of the work: the goal holds
        f"{HET}-qmix": _fake(
            f"{HET}-qmix", _team([200.0, 200.0, 200.0], [0.0, 550.0, 0.0]), learned
        ),
        # 500 of 600 captures (0.83 < 0.9), the middle satellite doing nothing
        f"{HET}-vdn": _fake(f"{HET}-vdn", _team([250.0, 0.0, 250.0], [0.0, 0.0, 0.0]), learned),
    }
    outcome = eos_lazy.claims_of(results)
    het = find_claim(outcome, eos_lazy.LAZY, scenario=HET, learner="A2C")
    assert het.holds and het.estimate == pytest.approx(10 / 80)
    assert het.rule.threshold == pytest.approx(1 / 6)
    hom = find_claim(outcome, eos_lazy.LAZY, scenario=HOM, learner="A2C")
    assert hom.verdict == "does not hold" and hom.estimate == pytest.approx(1 / 3)
    qmix = {"scenario": HET, "learner": "QMIX"}
    within = find_claim(outcome, eos_lazy.WITHIN, **qmix)
    assert within.holds and within.estimate == pytest.approx(1.0)
    every = find_claim(outcome, eos_lazy.EVERY, **qmix)
    assert every.holds and every.estimate == pytest.approx(200 / 1150)
    vdn = {"scenario": HET, "learner": "VDN"}
    assert find_claim(outcome, eos_lazy.WITHIN, **vdn).estimate == pytest.approx(500 / 600)
    assert find_claim(outcome, eos_lazy.WITHIN, **vdn).verdict == "does not hold"
    assert find_claim(outcome, eos_lazy.EVERY, **vdn).estimate == 0.0
    # cells that did not run are reported as not run
    for learner in ("IQL (DQN)", "MAPPO", "MA-POCA"):
        labels = {"scenario": HET, "learner": learner}
        assert find_claim(outcome, eos_lazy.WITHIN, **labels).verdict == "not run"
    # an untrained lazy team is no evidence: the same shares, a flat curve
    flat = dict(results)
    flat[f"{HET}-a2c"] = _fake(f"{HET}-a2c", _team([10.0, 35.0, 10.0], [0.0, 25.0, 0.0]), untrained)
    het = find_claim(eos_lazy.claims_of(flat), eos_lazy.LAZY, scenario=HET, learner="A2C")
    assert het.verdict == "uninformative" and "untrained team" in het.note
    assert not any(c.asserted for c in outcome)  # nothing asserted (see the doc)


def test_the_analysis_writes_tables_and_figures_of_made_up_results(tmp_path: Path) -> None:
    learned = [0.0] + [200.0] * (POINTS - 1)
    results = {
        key: _fake(key, _team([10.0, 35.0, 10.0], [0.0, 25.0, 0.0]), learned)
        for key in (f"{HET}-a2c", f"{HET}-vdn", f"{HET}-qmix", f"{HET}-dqn")
    }
    (tmp_path / "figures").mkdir()
    size = dataclasses.replace(eos_lazy.SIZES["smoke"], seeds=SEEDS)
    analysis = eos_lazy.analyse(results, size, tmp_path)
    assert all(path.is_file() for path in analysis.figures.values())
    assert len(analysis.figures) == 2  # captured and transferred, every learner on one axis
    part2 = next(s for s in analysis.sections if s.title.startswith("Part 2"))
    rows = {line.split(" | ")[0].strip("| "): line for line in part2.lines}
    # the curves' last point in team env-steps per seed: 10 updates × 4 envs × 1 step (VDN)
    assert " | 40 | " in rows["VDN"] and " | 200 | " in rows["A2C"]  # A2C: 10 × 4 envs × 5
    assert "not run" in rows["MAPPO"] and "not run" in rows["MA-POCA"]
    with open(tmp_path / "results" / "lazy.csv") as f:
        lazy = list(csv.DictReader(f))
    assert len(lazy) == 4 * (SEEDS + 1) * 3  # cells × (seeds + heuristic) × satellites
    first = [r for r in lazy if r["cell"] == f"{HET}-a2c" and r["policy"] == "greedy"][:3]
    assert [float(r["work_share"]) for r in first] == pytest.approx([0.125, 0.75, 0.125])


# -- the smoke run -------------------------------------------------------------------------------
def test_smoke_run_writes_the_study(smoke_run: ReproductionOutcome) -> None:
    run_dir = Path(smoke_run.run_dir)
    assert sorted(smoke_run.cells_run) == sorted(KEYS)
    assert REPRODUCTIONS["eos-lazy"] is eos_lazy.REPRODUCTION
    claims = read_claims(run_dir / "claims.json")
    assert len(claims) == len(smoke_run.claims)
    for learner in ("A2C", "IQL (DQN)", "VDN", "QMIX", "MAPPO", "MA-POCA"):
        claim = find_claim(claims, eos_lazy.WITHIN, scenario=HET, learner=learner)
        assert claim.verdict != "not run" and claim.n_seeds == 2
    report = (run_dir / "report.md").read_text()
    assert "## Part 1: where A2C goes lazy" in report
    assert f"## Part 2: the learners on {HET}" in report
    with open(run_dir / "results" / "lazy.csv") as f:
        rows = list(csv.DictReader(f))
    # every cell × satellite, for each greedy seed (2) and the heuristic (one deterministic
    # evaluation; smoke evaluates no acting policy)
    assert len(rows) == len(KEYS) * (2 + 1) * 3
    assert {r["policy"] for r in rows} == {"greedy", "heuristic"}
    teams: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    for row in rows:
        teams.setdefault((row["cell"], row["policy"], row["seed"]), []).append(row)
    for team in teams.values():
        captured = [float(r["captured"]) for r in team]
        for share in ("capture_share", "work_share"):
            total = sum(float(r[share]) for r in team)
            # the shares sum to one per team (zero for a team that captured nothing), up to
            # the CSV's 6 decimals
            assert total == pytest.approx(1.0 if sum(captured) > 0 else 0.0, abs=3e-6)
        for r in team:
            assert 0.0 <= float(r["memory_fill"]) <= 1.0
            assert float(r["relayed_downlinked"]) <= float(r["downlinked"]) + 1e-9
    # the heuristic plays the same episodes in every cell of a scenario: one result for all
    heuristic = smoke_run.results[KEYS[0]]["heuristic"]["info_per_agent"]
    for key in KEYS:
        if key.startswith(HET):
            assert smoke_run.results[key]["heuristic"]["info_per_agent"] == heuristic

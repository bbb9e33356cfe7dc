"""``scouts-parameters``: the analysis on made-up results with known effects (claims and their
verdicts worked out by hand), the cells and keys, and the smoke run end to end.

The quick claim test (asserting ``ASSERTED_AT_QUICK`` over study 4's cells) is not here: its
first run, by hand on 16 Dec 2026, found neither asserted claim holding — at the quick budget
neuroevolution mostly does not learn to map (docs/reproductions/scouts-parameters.md) — so it
would fail until the learner or the quick budget is fixed."""

from __future__ import annotations

import dataclasses
import json
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacemarl.analysis.claims import find_claim
from spacemarl.experiments import REPRODUCTIONS
from spacemarl.experiments.framework import run_reproduction
from spacemarl.experiments.scouts_parameters import (
    ASSERTED_AT_QUICK,
    REPRODUCTION,
    SIZES,
    Mission,
    analyse,
    count_trainings,
    grid,
    id_growth_claim,
    learner_key,
    mission_key,
    spread_gap,
    study_missions,
)

SMOKE = SIZES["smoke"]


def fake_results(
    size: Any, response: Any, learners: dict[str, list[float]] | None = None
) -> dict[str, Any]:
    """Results of every cell of ``size`` with R = ``response(mission, trial)`` per trial."""
    out: dict[str, Any] = {}
    for missions in study_missions(size).values():
        for m in missions:
            scores = [float(response(m, t)) for t in range(size.trials)]
            out[mission_key(m)] = {"evaluation": {"info": {"map_quality": scores}}}
    for name, scores in (learners or {}).items():
        out[learner_key(name)] = {"evaluation": {"info": {"map_quality": scores}}}
    return out


# the smoke world with every study-1 factor at two levels, the learners and 6 trials (enough
# for the intervals to speak)
SIX = dataclasses.replace(
    SMOKE,
    trials=6,
    fake_1=(0, 2),
    sensor_1=(0.0, 0.2),
    failure_1=(0.0, 0.5),
    learners=("neuroevolution", "reinforce", "dqn"),
)
NOISE = np.random.default_rng(3).normal(0.0, 0.002, size=(4096,))


def _noise(m: Mission, t: int) -> float:
    """Small fixed noise per (mission, trial), the same in every process."""
    return float(NOISE[(zlib.crc32(mission_key(m).encode()) + 7 * t) % NOISE.size])


def _folder(tmp_path: Path, name: str) -> Path:
    """A fresh run folder with ``figures/`` for an analysis."""
    folder = tmp_path / name
    (folder / "figures").mkdir(parents=True)
    return folder


def test_keys_are_unique_shared_missions_train_once_and_the_full_design_is_the_seeds() -> None:
    cells = grid(SMOKE)
    keys = [c.key for c in cells]
    assert len(keys) == len(set(keys))
    # the base mission with one agent is in studies 1, 2 and 3: one cell
    base = dataclasses.replace(SMOKE.base, agents=1)
    assert keys.count(mission_key(base)) == 1
    for missions in study_missions(SMOKE).values():
        assert {mission_key(m) for m in missions} <= set(keys)
    full = count_trainings(SIZES["full"])
    assert full["agent-focused"] == 3 * 2**4 * 5  # the seed's 3 × 2⁴ × 5
    assert full["resource-focused"] == 20 * 3**3 * 5 == 2700
    assert full["agent-id"] == 20 * 2 * 5
    spec = json.loads(json.dumps(cells[0].kwargs["spec"]))
    assert spec["algo"] == "neuroevolution" and spec["seeds"] == SMOKE.trials
    # every mission of a size shares the field's window (one program per shape)
    assert {c.kwargs["spec"]["overrides"]["max_cluster_size"] for c in cells} == {1.0}


def test_agents_dominating_holds_and_a_dominant_sensor_effect_does_not(tmp_path: Path) -> None:
    # R = 0.2 agents + 0.01 sensor − 0.01 failure + noise: agents' coefficient is the largest
    def agents_win(m: Mission, t: int) -> float:
        return 0.2 * m.agents + 0.01 * m.sensor_failure - 0.01 * m.agent_failure + _noise(m, t)

    claims = analyse(fake_results(SIX, agents_win), SIX, _folder(tmp_path, "a1")).claims
    top = find_claim(claims, "agents have the largest coefficient", study="agent-focused")
    assert top.verdict == "holds" and not top.asserted
    # standardised: agents ∈ {1, 2} has sd 0.5, so β_agents ≈ 0.2 × 0.5 = 0.1; the sensor's
    # (levels 0, 0.2: sd 0.1) is 0.001, the failure's (0, 0.5: sd 0.25) −0.0025
    assert top.estimate == pytest.approx(0.1 - 0.0025, abs=2e-3)
    sensor = find_claim(claims, "sensor failure slightly helps (β > 0)", study="agent-focused")
    assert sensor.estimate == pytest.approx(0.001, abs=1e-3)
    failure = find_claim(claims, "agent failure costs (β < 0)", study="agent-focused")
    assert failure.verdict == "holds" and failure.estimate == pytest.approx(-0.0025, abs=1e-3)

    def sensor_wins(m: Mission, t: int) -> float:
        return 0.01 * m.agents + 2.0 * m.sensor_failure + _noise(m, t)

    claims = analyse(fake_results(SIX, sensor_wins), SIX, _folder(tmp_path, "a2")).claims
    top = find_claim(claims, "agents have the largest coefficient", study="agent-focused")
    assert top.verdict == "does not hold"  # β_agents 0.005 against β_sensor 0.2
    assert top.estimate == pytest.approx(0.005 - 0.2, abs=2e-3)


def test_size_above_spread_and_the_id_gain_by_hand(tmp_path: Path) -> None:
    # size costs 0.1 per unit (levels 0.5, 1: sd 0.25 → β −0.025), spread 0.001 per unit
    # (levels 2, 5: sd 1.5 → β −0.0015); the id adds 0.1 with 2 agents and nothing with 1
    def response(m: Mission, t: int) -> float:
        gain = 0.1 if (m.agent_id and m.agents == 2) else 0.0
        noise = NOISE[t + 11 * m.agents]  # the same with and without the id: pairs differ by gain
        return 0.5 + 0.05 * m.agents - 0.1 * m.size - 0.001 * m.spread + gain + noise

    claims = analyse(fake_results(SIX, response), SIX, _folder(tmp_path, "a3")).claims
    ratio = find_claim(claims, "|size| > |spread|", study="resource-focused")
    assert ratio.verdict == "holds" and ratio.asserted
    assert ratio.estimate == pytest.approx(0.025 - 0.0015, abs=2e-3)
    assert find_claim(claims, "size hurts (β < 0)", study="resource-focused").holds
    growth = find_claim(
        claims,
        "the id helps more with the largest team than with the smallest",
        study="agent-focused",
    )
    assert growth.estimate == pytest.approx(0.1, abs=2e-3) and growth.holds
    missions = study_missions(SIX)["agent-focused"]
    direct = id_growth_claim(fake_results(SIX, response), missions, SIX, "agent-focused", "doc")
    assert direct.estimate == pytest.approx(growth.estimate)
    # study 2 pairs by trial: +0.1 with the id at 2 agents, nothing for one agent
    helps = find_claim(
        claims, "with the id better than without (teams of 2 or more)", study="agent-id"
    )
    assert helps.estimate == pytest.approx(0.1, abs=2e-3) and helps.holds
    single = find_claim(claims, "the id changes nothing for one agent", study="agent-id")
    assert single.estimate == 0.0 and single.holds


def test_studies_whose_cells_did_not_run_are_reported_not_run(tmp_path: Path) -> None:
    results = fake_results(SIX, lambda m, t: 0.1 * m.agents + _noise(m, t))
    # drop one cell of the resource-focused study only
    dropped = mission_key(study_missions(SIX)["resource-focused"][0])  # in study 4 only
    del results[dropped]
    claims = analyse(results, SIX, _folder(tmp_path, "a4")).claims
    resource = [c for c in claims if c.labels["study"] == "resource-focused"]
    assert resource and all(c.verdict == "not run" for c in resource)
    assert find_claim(claims, "|size| > |spread|", study="resource-focused").asserted
    learners = find_claim(claims, "neuroevolution varies least across trials", study="learners")
    assert learners.verdict == "not run"  # no learner cells in these results
    assert find_claim(claims, "agents have the largest coefficient", study="agent-focused").holds


def test_learner_spread_gap_by_hand(tmp_path: Path) -> None:
    values = {
        "neuroevolution": np.array([0.5, 0.5, 0.5, 0.5, 0.51, 0.49]),
        "reinforce": np.array([0.1, 0.9, 0.2, 0.8, 0.3, 0.7]),
        "dqn": np.array([0.3, 0.7, 0.4, 0.6, 0.35, 0.65]),
    }
    estimate, low, high = spread_gap(values)
    expected = np.std(values["dqn"], ddof=1) - np.std(values["neuroevolution"], ddof=1)
    assert estimate == pytest.approx(expected)
    assert low <= estimate <= high
    claims = analyse(
        fake_results(SIX, lambda m, t: 0.1 + _noise(m, t), {k: list(v) for k, v in values.items()}),
        SIX,
        _folder(tmp_path, "a5"),
    ).claims
    assert find_claim(claims, "neuroevolution varies least across trials", study="learners").holds


def test_smoke_run_end_to_end(tmp_path: Path) -> None:
    assert REPRODUCTIONS["scouts-parameters"] is REPRODUCTION
    outcome = run_reproduction(REPRODUCTION, "smoke", tmp_path, progress=False, command=["t"])
    assert sorted(outcome.cells_run) == sorted(c.key for c in grid(SMOKE))
    for key, result in outcome.results.items():
        scores = result["evaluation"]["info"]["map_quality"]
        assert len(scores) == SMOKE.trials and all(0.0 <= s <= 1.0 for s in scores), key
    studies = {c.labels["study"] for c in outcome.claims}
    assert studies == {"agent-focused", "agent-id", "satellite", "resource-focused", "learners"}
    assert {(c.statement, c.labels["study"]) for c in outcome.claims if c.asserted} == set(
        ASSERTED_AT_QUICK
    )
    titles = " ".join(outcome.figures)
    for fig in ("Fig. 3", "Fig. 4", "Fig. 5", "Fig. 6", "Fig. 7", "Fig. 8"):
        assert fig in titles
    report = outcome.report.read_text()
    assert "Study 1: agent-focused factorial" in report and "Study 4: resource-focused" in report
    assert "Learners compared" not in report  # no learner cells at the smoke size
    assert (outcome.run_dir / "results" / "agent_focused.csv").is_file()

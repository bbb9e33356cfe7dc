"""The rover-rewards sweeps: cell keys, deduplication and the claims on made-up results."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from spacemarl.experiments import rover_rewards
from spacemarl.experiments.rover_sweeps import (
    analyse_radius,
    analyse_team,
    cell_key,
    radius_overrides,
    relative_gain_growth,
    team_overrides,
)

INF = math.inf
SEEDS = 6


def _result(values: np.ndarray) -> dict[str, object]:
    # the part of a pipeline cell's result the sweeps read: final G per seed
    return {"evaluation": {"info": {"objective": values.tolist()}}}


def test_keys_name_only_what_differs_from_the_preset() -> None:
    assert cell_key("paper-fig4", "global", radius_overrides(INF)) == "paper-fig4-global"
    assert cell_key("paper-fig4", "local", radius_overrides(2.5)) == "paper-fig4-local-rc=2.5"
    assert team_overrides("random", 8) == {}  # the preset's own team size
    assert cell_key("random", "difference", team_overrides("random", 16)) == (
        "random-difference-n=16"
    )
    # CCEA's keys carry no learner (the keys of earlier run folders); other learners' do
    assert cell_key("random", "local", {}, "annealing") == "random-local-annealing"


def test_grid_trains_every_spec_once() -> None:
    size = rover_rewards.SIZES["medium"]
    cells = rover_rewards.grid(size)
    keys = [c.key for c in cells]
    assert len(keys) == len(set(keys))
    # main 2 presets × 2 learners × 3 rewards; radius: 2 finite radii × 4 rewards + D(PO) at
    # ∞; team: sizes 4 and 16 × 3 rewards (8 is the main `random` cell)
    assert len(cells) == 12 + (2 * 4 + 1) + 2 * 3
    specs = {c.key: c.kwargs["spec"] for c in cells}
    # the same seeds, evaluation episodes and training episodes for both learners
    ccea, annealing = specs["random-global"], specs["random-global-annealing"]
    assert (ccea["algo"], annealing["algo"]) == ("ccea", "annealing")
    assert ccea["updates"] * ccea["config"]["population_size"] == 2 * annealing["updates"]
    for field in ("seeds", "seed", "eval_seed", "eval_episodes", "overrides"):
        assert ccea[field] == annealing[field], field
    assert ccea["config"]["eval_episodes"] == annealing["config"]["eval_episodes"] == 4
    assert specs["paper-fig4-global-rc=1"]["overrides"] == {
        "communication_radius": 1.0,
        "reward": "global",
    }
    assert specs["random-local-n=16"]["overrides"] == {"n_rovers": 16, "reward": "local"}
    assert {s["seeds"] for s in specs.values()} == {size.seeds}


def test_radius_claims_follow_the_made_up_numbers(tmp_path: Path) -> None:
    radii = (1.0, 4.0, INF)
    base = np.linspace(0.0, 0.5, SEEDS)  # per-seed offsets, shared: pairs are exact
    # G: 10 at ∞, 6 at the middle radius, 7 at the smallest; D: 12, 11.5, 11; P: 5 everywhere
    levels = {
        "global": (7.0, 6.0, 10.0),
        "local": (5.0, 5.0, 5.0),
        "difference": (11.0, 11.5, 12.0),
        "difference_po": (10.0, 11.0, 12.0),
    }
    results = {
        cell_key("paper-fig4", reward, radius_overrides(r)): _result(level + base)
        for reward, values in levels.items()
        for r, level in zip(radii, values, strict=True)
    }
    (tmp_path / "figures").mkdir()
    (tmp_path / "results").mkdir()
    figures, claims, section = analyse_radius(
        results, "paper-fig4", radii, tmp_path, labels={"learner": "ccea"}
    )
    by_claim = {c.statement: c for c in claims}
    assert set(by_claim) == {
        "D > G at r_c = 1",
        "D > G at r_c = 4",
        "G(∞) > G(4)",
        "G(1) > G(4)",
        "G's drop ∞→4 > D's drop ∞→1",
        "P(∞) = P(1)",
    }
    # the per-seed offsets cancel in every difference: each interval is a point
    expected = {
        "D > G at r_c = 1": 4.0,  # 11 − 7
        "D > G at r_c = 4": 5.5,  # 11.5 − 6
        "G(∞) > G(4)": 4.0,  # 10 − 6
        "G(1) > G(4)": 1.0,  # 7 − 6
        "G's drop ∞→4 > D's drop ∞→1": 3.0,  # (10 − 6) − (12 − 11)
        "P(∞) = P(1)": 0.0,  # 5 − 5
    }
    for statement, value in expected.items():
        claim = by_claim[statement]
        assert (claim.estimate, claim.ci_low, claim.ci_high) == pytest.approx((value,) * 3)
        assert claim.labels == {"preset": "paper-fig4", "learner": "ccea"}
    assert by_claim["P(∞) = P(1)"].rule.test == "contains"
    assert all(c.holds for c in claims)  # P is exactly flat: its interval [0, 0] contains 0
    assert figures[next(iter(figures))].stat().st_size > 0
    assert section.title == "Communication-radius sweep (`paper-fig4`)"
    assert any(line.startswith("| 4 |") for line in section.lines)
    assert (tmp_path / "results" / "radius_sweep_paper-fig4.csv").read_text().count("\n") == (
        1 + 4 * 3 * SEEDS
    )


def test_team_claims_and_the_growth_of_the_relative_gain(tmp_path: Path) -> None:
    sizes = (4, 16)
    noise = np.linspace(-0.1, 0.1, SEEDS)
    levels = {"global": (10.0, 10.0), "local": (8.0, 8.0), "difference": (12.0, 20.0)}
    results = {
        cell_key("random", reward, team_overrides("random", n)): _result(level + noise)
        for reward, values in levels.items()
        for n, level in zip(sizes, values, strict=True)
    }
    (tmp_path / "figures").mkdir()
    (tmp_path / "results").mkdir()
    _, claims, section = analyse_team(results, "random", sizes, tmp_path)
    by_claim = {c.statement: c for c in claims}
    assert by_claim["D > G with 4 rovers"].estimate == pytest.approx(2.0)
    assert by_claim["D > G with 16 rovers"].estimate == pytest.approx(10.0)
    # relative improvement of the means: 100 · (20 − 10) / 10
    assert by_claim["D > G with 16 rovers"].relative_pct == pytest.approx(100.0)
    growth = by_claim["(D/G − 1) grows 4 → 16 rovers"]
    assert growth.estimate == pytest.approx(1.0 - 0.2)  # (20/10 − 1) − (12/10 − 1)
    assert growth.holds and growth.n_seeds == SEEDS
    assert any(line.startswith("| 16 | 10.00 | 8.00 | 20.00 | +10.00") for line in section.lines)


def test_relative_gain_growth_is_not_claimed_without_growth() -> None:
    rng = np.random.default_rng(0)
    g = 10.0 + rng.normal(0.0, 1.0, (2, 10))
    d = 1.5 * g  # the same relative gain at both sizes
    estimate, low, high = relative_gain_growth(d[0], g[0], d[1], g[1])
    assert estimate == pytest.approx(0.0, abs=1e-12)
    assert low <= 0.0 <= high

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
    return {"final": values.tolist()}


def test_keys_name_only_what_differs_from_the_preset() -> None:
    assert cell_key("paper-fig4", "global", radius_overrides(INF)) == "paper-fig4-global"
    assert cell_key("paper-fig4", "local", radius_overrides(2.5)) == "paper-fig4-local-rc=2.5"
    assert team_overrides("random", 8) == {}  # the preset's own team size
    assert cell_key("random", "difference", team_overrides("random", 16)) == (
        "random-difference-n=16"
    )


def test_grid_trains_every_spec_once() -> None:
    size = rover_rewards.SIZES["medium"]
    cells = rover_rewards.grid(size)
    keys = [c.key for c in cells]
    assert len(keys) == len(set(keys))
    # main 2 presets × 3 rewards; radius: 2 finite radii × 4 rewards + D(PO) at ∞;
    # team: sizes 4 and 16 × 3 rewards (8 is the main `random` cell)
    assert len(cells) == 6 + (2 * 4 + 1) + 2 * 3
    specs = {c.key: c.kwargs["spec"] for c in cells}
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
    figures, claims, lines = analyse_radius(results, "paper-fig4", radii, tmp_path)
    by_claim = {c["claim"]: c for c in claims}
    assert set(by_claim) == {
        "D > G at r_c = 1",
        "D > G at r_c = 4",
        "G(∞) > G(4)",
        "G(1) > G(4)",
        "G's drop ∞→4 > D's drop ∞→1",
        "P(∞) = P(1)",
    }
    assert by_claim["D > G at r_c = 1"]["mean_difference"] == pytest.approx(4.0)
    assert by_claim["D > G at r_c = 4"]["mean_difference"] == pytest.approx(5.5)
    assert by_claim["G(∞) > G(4)"]["mean_difference"] == pytest.approx(4.0)
    assert by_claim["G(1) > G(4)"]["mean_difference"] == pytest.approx(1.0)
    assert by_claim["G's drop ∞→4 > D's drop ∞→1"]["mean_difference"] == pytest.approx(3.0)
    assert all(c["holds"] for c in claims)  # P is exactly flat: its interval is [0, 0]
    assert figures[next(iter(figures))].stat().st_size > 0
    assert any("| 4 |" in line for line in lines)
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
    _, claims, _ = analyse_team(results, "random", sizes, tmp_path)
    by_claim = {c["claim"]: c for c in claims}
    assert by_claim["D > G with 4 rovers"]["mean_difference"] == pytest.approx(2.0)
    assert by_claim["D > G with 16 rovers"]["mean_difference"] == pytest.approx(10.0)
    growth = by_claim["(D/G − 1) grows 4 → 16 rovers"]
    assert growth["mean_difference"] == pytest.approx(1.0 - 0.2)  # (20/10 − 1) − (12/10 − 1)
    assert growth["holds"]


def test_relative_gain_growth_is_not_claimed_without_growth() -> None:
    rng = np.random.default_rng(0)
    g = 10.0 + rng.normal(0.0, 1.0, (2, 10))
    d = 1.5 * g  # the same relative gain at both sizes
    estimate, low, high = relative_gain_growth(d[0], g[0], d[1], g[1])
    assert estimate == pytest.approx(0.0, abs=1e-12)
    assert low <= 0.0 <= high

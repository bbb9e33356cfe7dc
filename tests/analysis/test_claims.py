"""The Claim type and the one claims table, on made-up numbers whose verdicts are worked by hand."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from spacemarl.analysis.claims import (
    Claim,
    Rule,
    check_unique,
    claims_csv,
    claims_markdown,
    find_claim,
    measured_text,
    read_claims,
    verdict_summary,
    write_claims,
)

# Seed i of A and of B share their keys; A − B is exactly 2 on every seed.
A = np.array([3.0, 4.0, 5.0, 6.0])
B = np.array([1.0, 2.0, 3.0, 4.0])


def test_a_constant_paired_difference_has_a_point_interval() -> None:
    claim = Claim.paired(A, B, "A > B", "A beats B (Fig. 1)", quantity="final G")
    # every bootstrap resample of four differences equal to 2 has mean 2: the interval is [2, 2]
    assert (claim.estimate, claim.ci_low, claim.ci_high) == (2.0, 2.0, 2.0)
    assert claim.verdict == "holds" and claim.holds
    assert claim.per_seed == (2.0, 2.0, 2.0, 2.0) and claim.n_seeds == 4
    # IQM of 4 values cuts one from each end: A → mean(4, 5) = 4.5, B → mean(2, 3) = 2.5
    assert claim.compared == (4.5, 2.5)
    # relative improvement of the means: 100 · (4.5 − 2.5) / 2.5 = 80 %
    assert claim.relative_pct == pytest.approx(80.0)
    assert claim.kind == "reproduction" and not claim.asserted
    assert "paired difference by seed (mean)" in claim.statistic
    # the same interval against other thresholds: 2 > 2 is false, [2, 2] contains 2
    assert Claim.paired(A, B, "A > B + 2", "d", quantity="G", rule=Rule.above(2.0)).verdict == (
        "does not hold"
    )
    assert Claim.paired(A, B, "A = B + 2", "d", quantity="G", rule=Rule.contains(2.0)).holds


def test_a_difference_that_changes_sign_does_not_hold() -> None:
    a = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    b = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0])
    claim = Claim.paired(a, b, "a > b", "a beats b", quantity="G")
    # differences ±1, four of each: mean 0, and the resampled means spread on both sides of 0
    assert claim.estimate == 0.0
    assert claim.ci_low is not None and claim.ci_high is not None
    assert claim.ci_low < 0.0 < claim.ci_high
    assert claim.verdict == "does not hold"
    assert Claim.paired(a, b, "a = b", "a equals b", quantity="G", rule=Rule.contains()).holds
    # the reverse direction does not hold either: its interval is the mirror image
    assert Claim.paired(b, a, "b > a", "b beats a", quantity="G").verdict == "does not hold"


def test_a_level_below_a_cap() -> None:
    values = np.array([590.0, 591.0, 593.0, 594.0, 596.0, 597.0, 598.0, 599.0])
    below = Claim.level(
        values, "captures < 600", "never reaches 600", quantity="captures", rule=Rule.below(600.0)
    )
    # IQM of 8 values: the middle 4 (593, 594, 596, 597) → 595
    assert below.estimate == pytest.approx(595.0)
    # every resample's IQM lies within [min, max] = [590, 599]: the interval is below 600 …
    assert below.ci_high is not None and below.ci_high <= 599.0
    assert below.verdict == "holds"
    # … and can never lie below 590
    below_590 = Claim.level(
        values, "captures < 590", "d", quantity="captures", rule=Rule.below(590.0)
    )
    assert below_590.verdict == "does not hold"
    assert "IQM over seeds" in below.statistic and below.compared is None


def test_uninformative_claims_say_why() -> None:
    one_seed = Claim.paired([3.0], [1.0], "A > B", "A beats B", quantity="G")
    assert one_seed.verdict == "uninformative" and "1 seed" in one_seed.note
    untrained = Claim.level(
        [51.0, 52.0, 50.0],
        "captures < 600",
        "never reaches 600",
        quantity="captures",
        rule=Rule.below(600.0),
        uninformative="an untrained team also stays below 600",
    )
    # the rule alone would say "holds"; the reason overrides it
    assert untrained.verdict == "uninformative"
    assert untrained.note == "an untrained team also stays below 600"
    assert not untrained.holds


def test_not_run_has_no_numbers_and_round_trips() -> None:
    claim = Claim.not_run(
        "G(∞) > G(4)", "G loses performance", rule=Rule.above(), labels={"preset": "paper-fig4"}
    )
    assert claim.verdict == "not run" and claim.estimate is None and claim.n_seeds == 0
    assert measured_text(claim) == "—"
    back = Claim.from_json(json.loads(json.dumps(claim.to_json())))
    assert back == claim


def test_a_verdict_that_contradicts_its_rule_is_refused() -> None:
    with pytest.raises(ValueError, match="contradicts its rule"):
        Claim("A > B", "d", "mean", 0.5, -1.0, 2.0, Rule.above(), "holds", n_seeds=4)
    with pytest.raises(ValueError, match=r"ci_low = 3\.0 is above ci_high = 2\.0"):
        Claim("A > B", "d", "mean", 2.5, 3.0, 2.0, Rule.above(), "holds", n_seeds=4)
    with pytest.raises(ValueError, match="needs a note"):
        Claim("A > B", "d", "mean", 2.5, 1.0, 3.0, Rule.above(), "uninformative", n_seeds=4)
    with pytest.raises(ValueError, match="not run has no numbers"):
        Claim("A > B", "d", "", 1.0, 0.0, 2.0, Rule.above(), "not run", n_seeds=0, note="x")
    with pytest.raises(ValueError, match="kind = 'identity'"):
        Claim.paired(A, B, "A > B", "d", quantity="G", kind="identity")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"Rule\.test = 'over'"):
        Rule("over")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"Rule\.threshold = inf"):
        Rule.below(float("inf"))


def test_from_interval_keeps_the_callers_numbers() -> None:
    claim = Claim.from_interval(
        "(D/G − 1) grows 4 → 16",
        "D's advantage grows",
        statistic="growth of D/G − 1",
        estimate=0.8,
        ci_low=0.1,
        ci_high=1.5,
        rule=Rule.above(),
        n_seeds=10,
        relative_pct=float("nan"),
        kind="reproduction",
    )
    assert (claim.estimate, claim.ci_low, claim.ci_high, claim.verdict) == (0.8, 0.1, 1.5, "holds")
    assert claim.relative_pct is None  # NaN (no meaningful baseline) is stored as absent
    assert measured_text(claim) == "0.800 [0.100, 1.500]"


def _table_claims() -> list[Claim]:
    return [
        Claim.paired(
            A,
            B,
            "D > G",
            "D > T(G) (Fig. 11)",
            quantity="final G",
            labels={"preset": "random", "learner": "ccea"},
            asserted=True,
        ),
        Claim.paired(
            B,
            A,
            "G > D",
            "T(G) > D",
            quantity="final G",
            labels={"preset": "random", "learner": "annealing"},
        ),
        Claim.from_interval(
            "F(G) = 1",
            "G is factored |by construction|",
            statistic="F",
            estimate=1.0,
            ci_low=1.0,
            ci_high=1.0,
            rule=Rule.contains(1.0),
            n_seeds=16,
            kind="sanity check",
        ),
        Claim.not_run(
            "G(1) > G(4)", "G recovers", rule=Rule.above(), labels={"preset": "paper-fig4"}
        ),
    ]


def test_the_markdown_table_has_one_row_per_claim_and_labels_first() -> None:
    lines = claims_markdown(_table_claims())
    header = lines[0]
    assert header.startswith("| preset | learner | claim | the document reports |")
    rows = lines[2:6]
    assert rows[0].startswith("| random | ccea | D > G |")
    # +2 on every seed; IQMs 4.5 vs 2.5; +80 %
    assert "| +2.000 [+2.000, +2.000] (4.500 vs 2.500, +80 %) |" in rows[0]
    assert "| holds |" in rows[0] and "| asserted |" in rows[0]
    assert "| does not hold |" in rows[1] and "| reported only |" in rows[1]
    # a "|" in a cell is escaped, so the row keeps its column count
    assert "G is factored \\|by construction\\|" in rows[2]
    assert rows[2].replace("\\|", "").count("|") == header.count("|")
    assert "| not run: not measured at this size |" in rows[3] and rows[3].startswith(
        "| paper-fig4 |  |"
    )
    assert lines[-1] == "4 claims: 2 hold, 1 does not hold, 1 not run (1 sanity check)"


def test_verdict_summary_counts() -> None:
    claims = _table_claims()
    assert verdict_summary(claims[:1]) == "1 claim: 1 holds"
    assert verdict_summary([]) == "0 claims: "


def test_json_and_csv_round_trip(tmp_path: Path) -> None:
    claims = _table_claims()
    json_path, csv_path = write_claims(tmp_path, claims)
    assert (json_path.name, csv_path.name) == ("claims.json", "claims.csv")
    assert read_claims(json_path) == claims
    rows = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    assert [r["statement"] for r in rows] == ["D > G", "G > D", "F(G) = 1", "G(1) > G(4)"]
    assert rows[0]["preset"] == "random" and rows[0]["learner"] == "ccea"
    assert float(rows[0]["estimate"]) == 2.0 and rows[0]["per_seed"] == "2.0;2.0;2.0;2.0"
    assert rows[3]["estimate"] == "" and rows[3]["verdict"] == "not run"
    assert claims_csv(claims) == csv_path.read_text()
    (tmp_path / "other.json").write_text("[]")
    with pytest.raises(ValueError, match="not a claims file"):
        read_claims(tmp_path / "other.json")


def test_find_and_uniqueness() -> None:
    claims = _table_claims()
    assert find_claim(claims, "D > G", preset="random").labels["learner"] == "ccea"
    with pytest.raises(KeyError, match="0 claims match 'D > G'"):
        find_claim(claims, "D > G", preset="paper-fig4")
    with pytest.raises(ValueError, match="'D > G' with labels"):
        check_unique([claims[0], claims[0]])

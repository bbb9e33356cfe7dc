"""run_reproduction on a toy reproduction whose cells square numbers (no training, seconds)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from runner.cells import calls  # tests/runner/cells.py: cells that count their invocations
from spacemarl.analysis.claims import Claim, Rule, find_claim, read_claims
from spacemarl.experiments.framework import (
    Analysis,
    Reproduction,
    ResultsByKey,
    Section,
    run_reproduction,
)
from spacemarl.runner import Cell


@dataclass(frozen=True)
class ToySize:
    xs: tuple[int, ...]
    calls_dir: str


def toy_cells(size: ToySize) -> list[Cell]:
    return [
        Cell(
            f"x={x}", "runner.cells:square", {"x": x, "calls_dir": size.calls_dir, "key": f"x={x}"}
        )
        for x in size.xs
    ]


def toy_analyse(results: ResultsByKey, size: ToySize, run_dir: Path) -> Analysis:
    squares = np.array([results[f"x={x}"]["square"] for x in size.xs], np.float64)
    xs = np.array(size.xs, np.float64)
    figure = run_dir / "figures" / "squares.png"
    figure.write_bytes(b"\x89PNG not really")
    claims = [
        # x² − x ≥ 0 for integers, and > 0 from x = 2 on
        Claim.paired(
            squares,
            xs,
            "x² > x",
            "squares grow faster",
            quantity="value",
            labels={"set": "toy"},
            asserted=True,
        ),
        Claim.level(
            squares,
            "x² < 100",
            "squares stay small",
            quantity="x²",
            rule=Rule.below(100.0),
            labels={"set": "toy"},
        ),
        Claim.not_run("x³ > x²", "cubes grow faster still", rule=Rule.above()),
    ]
    section = Section("Squares", [f"- {x}² = {s:g}" for x, s in zip(size.xs, squares, strict=True)])
    return Analysis(claims, {"squares": figure}, [section])


def toy(
    tmp_path: Path, analyse: Callable[[ResultsByKey, ToySize, Path], Analysis] = toy_analyse
) -> Reproduction[ToySize]:
    calls_dir = str(tmp_path / "calls")
    return Reproduction(
        name="toy",
        title="squares",
        sizes={"smoke": ToySize((2, 3), calls_dir), "quick": ToySize((2, 3, 4), calls_dir)},
        cells=toy_cells,
        analyse=analyse,
    )


def test_a_run_writes_the_report_folder(tmp_path: Path) -> None:
    outcome = run_reproduction(
        toy(tmp_path),
        "quick",
        tmp_path / "runs",
        progress=False,
        command=["spacemarl", "reproduce", "toy"],
    )
    run_dir = outcome.run_dir
    assert run_dir.parent == tmp_path / "runs" / "toy"
    assert outcome.cells_run == ["x=2", "x=3", "x=4"] and outcome.cells_skipped == []
    assert outcome.results["x=4"]["square"] == 16
    report = outcome.report.read_text()
    order = [
        "# toy — squares (quick)",
        "## Provenance",
        "## Run",
        "## Squares",
        "## Claims",
        "## Figures",
        "## Files",
    ]
    positions = [report.index(h) for h in order]
    assert positions == sorted(positions)
    assert "`spacemarl reproduce toy`" in report and "- 4² = 16" in report
    assert "3 cells on backend `inprocess`: 3 run now" in report
    assert "![squares](figures/squares.png)" in report
    # squares 4, 9, 16 against 2, 3, 4: differences 2, 6, 12 (mean 20/3); IQMs 29/3 and 3
    claims = read_claims(run_dir / "claims.json")
    assert claims == outcome.claims
    paired = find_claim(claims, "x² > x", set="toy")
    assert paired.estimate == pytest.approx(20.0 / 3.0) and paired.holds
    assert paired.compared == pytest.approx((29.0 / 3.0, 3.0))
    # every resample's IQM lies in [4, 16], below 100
    assert find_claim(claims, "x² < 100").holds
    assert find_claim(claims, "x³ > x²").verdict == "not run"
    assert "| toy | x² > x | squares grow faster |" in report
    assert "3 claims: 2 hold, 1 not run" in report
    assert (run_dir / "claims.csv").read_text().startswith("set,statement,")
    config = json.loads((run_dir / "config.json").read_text())
    assert config["name"] == "toy" and config["size"] == "quick"
    assert config["settings"] == {"xs": [2, 3, 4], "calls_dir": str(tmp_path / "calls")}
    assert [c["key"] for c in config["cells"]] == ["x=2", "x=3", "x=4"]
    assert config["provenance"]["command"] == "spacemarl reproduce toy"


def test_a_rerun_into_the_same_folder_skips_finished_cells(tmp_path: Path) -> None:
    repro = toy(tmp_path)
    first = run_reproduction(repro, "quick", tmp_path / "runs", progress=False)
    (first.run_dir / "results" / "x=3.json").unlink()  # as if the run had died during x=3
    again = run_reproduction(repro, "quick", run_dir=first.run_dir, progress=False)
    assert again.run_dir == first.run_dir
    assert again.cells_skipped == ["x=2", "x=4"] and again.cells_run == ["x=3"]
    assert [calls(tmp_path / "calls", k) for k in ("x=2", "x=3", "x=4")] == [1, 2, 1]
    assert again.claims == first.claims
    report = again.report.read_text()
    assert "1 run now" in report and "2 finished earlier and loaded" in report
    config = json.loads((first.run_dir / "config.json").read_text())
    assert len(config["earlier_provenance"]) == 1


def test_a_folder_of_another_size_is_not_continued(tmp_path: Path) -> None:
    repro = toy(tmp_path)
    first = run_reproduction(repro, "smoke", tmp_path / "runs", progress=False)
    with pytest.raises(ValueError, match="holds a run of 'toy' at size 'smoke'"):
        run_reproduction(repro, "quick", run_dir=first.run_dir, progress=False)


def test_bad_size_and_backend_are_refused_before_anything_runs(tmp_path: Path) -> None:
    repro = toy(tmp_path)
    with pytest.raises(ValueError, match=r"toy: size = 'huge' is not allowed"):
        run_reproduction(repro, "huge", tmp_path / "runs")
    with pytest.raises(ValueError, match=r"toy: backend = 'threads' is not allowed"):
        run_reproduction(repro, "smoke", tmp_path / "runs", backend="threads")
    assert not (tmp_path / "runs").exists() and not (tmp_path / "calls").exists()


def test_with_size_replaces_one_size(tmp_path: Path) -> None:
    repro = toy(tmp_path).with_size("quick", ToySize((5,), str(tmp_path / "calls")))
    outcome = run_reproduction(repro, "quick", tmp_path / "runs", progress=False)
    assert list(outcome.results) == ["x=5"]
    assert repro.sizes["smoke"].xs == (2, 3)


def test_an_analysis_must_return_unique_claims_and_real_figures(tmp_path: Path) -> None:
    def repeated(results: ResultsByKey, size: ToySize, run_dir: Path) -> Analysis:
        claim = Claim.not_run("a", "b", rule=Rule.above())
        return Analysis([claim, claim])

    def missing(results: ResultsByKey, size: ToySize, run_dir: Path) -> Analysis:
        return Analysis([], {"nothing": run_dir / "figures" / "none.png"})

    with pytest.raises(ValueError, match="'a' with labels"):
        run_reproduction(toy(tmp_path, repeated), "smoke", tmp_path / "runs", progress=False)
    with pytest.raises(ValueError, match="figure 'nothing'"):
        run_reproduction(toy(tmp_path, missing), "smoke", tmp_path / "runs", progress=False)


def tolerant_analyse(results: ResultsByKey, size: ToySize, run_dir: Path) -> Analysis:
    """Claims over the finished cells only; a claim whose cells did not run says so."""
    keys = [f"x={x}" for x in size.xs]
    done = [k for k in keys if k in results]
    squares = np.array([results[k]["square"] for k in done], np.float64)
    claim = (
        Claim.level(squares, "x² < 100", "squares", quantity="x²", rule=Rule.below(100.0))
        if len(done) == len(keys)
        else Claim.not_run("x² < 100", "squares", rule=Rule.below(100.0))
    )
    return Analysis([claim], {}, [Section("Done", [", ".join(done)])])


def test_a_cells_selection_runs_only_its_cells_and_resume_runs_the_rest(tmp_path: Path) -> None:
    repro = toy(tmp_path, tolerant_analyse)
    part = run_reproduction(repro, "quick", tmp_path / "runs", progress=False, cells=["x=[24]"])
    assert part.cells_run == ["x=2", "x=4"] and part.cells_not_run == ["x=3"]
    assert calls(tmp_path / "calls", "x=3") == 0
    assert sorted(part.results) == ["x=2", "x=4"]
    assert part.claims[0].verdict == "not run"
    report = part.report.read_text()
    assert "**1 cells not run**" in report and ": x=3" in report
    config = json.loads((part.run_dir / "config.json").read_text())
    assert [c["key"] for c in config["cells"]] == ["x=2", "x=3", "x=4"]  # the whole size
    # a second selection into the same folder loads what was finished and runs only x=3
    rest = run_reproduction(repro, "quick", run_dir=part.run_dir, progress=False, cells=["x=3"])
    assert rest.cells_run == ["x=3"] and rest.cells_skipped == ["x=2", "x=4"]
    assert rest.cells_not_run == [] and rest.claims[0].holds
    assert [calls(tmp_path / "calls", k) for k in ("x=2", "x=3", "x=4")] == [1, 1, 1]
    assert "cells not run" not in rest.report.read_text()


def test_a_bad_cells_selection_is_refused_before_anything_runs(tmp_path: Path) -> None:
    repro = toy(tmp_path, tolerant_analyse)
    with pytest.raises(ValueError, match=r"pattern 'y=\*' matches none of this size's cells: x=2"):
        run_reproduction(repro, "quick", tmp_path / "runs", cells=["x=2", "y=*"])
    with pytest.raises(ValueError, match="expected a non-empty list"):
        run_reproduction(repro, "quick", tmp_path / "runs", cells=[])
    with pytest.raises(ValueError, match="expected a non-empty list"):
        run_reproduction(repro, "quick", tmp_path / "runs", cells="x=2")  # type: ignore[arg-type]
    assert not (tmp_path / "runs").exists() and not (tmp_path / "calls").exists()


def test_an_analysis_that_needs_a_left_out_cell_says_how_to_finish(tmp_path: Path) -> None:
    repro = toy(tmp_path)  # toy_analyse reads every cell
    with pytest.raises(ValueError, match=r"needs cell 'x=3' that this call did not run.*--resume"):
        run_reproduction(repro, "quick", tmp_path / "runs", progress=False, cells=["x=2"])
    (run_dir,) = (tmp_path / "runs" / "toy").iterdir()
    assert (run_dir / "results" / "x=2.json").is_file()  # the finished cell is kept
    whole = run_reproduction(repro, "quick", run_dir=run_dir, progress=False)
    assert whole.cells_run == ["x=3", "x=4"] and whole.cells_skipped == ["x=2"]

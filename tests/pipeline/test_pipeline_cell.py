"""The runner cell of any RunSpec: trains, evaluates, saves, returns the documented JSON."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from test_policies import ROVER_CCEA

from pipeline.tiny import corridor_a2c
from spacemarl.algos.ccea import CCEAMetrics
from spacemarl.pipeline import CHECKPOINT, load_policies, train
from spacemarl.pipeline.cell import RUN_CELL, run_cell, spec_cell
from spacemarl.runner import run_grid


def test_a_ccea_cell_through_the_runner(tmp_path: Path) -> None:
    cell = spec_cell("rover-d", ROVER_CCEA, heuristic=True)
    assert cell.fn == RUN_CELL and cell.kwargs["spec"] == ROVER_CCEA.to_json()
    result = run_grid([cell], tmp_path, progress=False)["rover-d"]
    json.dumps(result)  # plain JSON
    assert result["format"] == "spacemarl.run-result/1" and result["algorithm"] == "ccea"
    assert result["spec"] == ROVER_CCEA.to_json()
    evaluation = result["evaluation"]
    assert evaluation["deterministic"] and evaluation["episodes"] == 2
    assert set(evaluation["info"]) == {"objective", "pois_observed", "credit"}
    assert np.asarray(evaluation["return_per_agent"]).shape == (2, 3)
    # the reproductions' quantities: the final G and CCEA's champion curve
    whole = train(ROVER_CCEA, progress=False)
    champion = np.asarray(whole.metrics.learner.champion_objective, np.float64)
    curves = result["curves"]
    assert curves["updates"] == [1, 2] and curves["log_every"] == 1
    np.testing.assert_array_equal(curves["learner"]["champion_objective"], champion)
    np.testing.assert_array_equal(evaluation["info"]["objective"], champion[:, -1])
    # every diagnostic of CCEA's metrics, one curve each
    assert set(curves["learner"]) == {f.name for f in dataclasses.fields(CCEAMetrics)}
    # one finished episode per team (population 4) and generation
    assert curves["episodes"]["finished"] == [[4, 4], [4, 4]]
    assert np.asarray(curves["episodes"]["info"]["objective"]).shape == (2, 2)
    assert result["heuristic"]["episodes"] == 2 and len(result["heuristic"]["return"]) == 1
    cell_dir = tmp_path / "cells" / "rover-d"
    assert result["policies"] == "policies/rover-d.json"
    assert not (cell_dir / CHECKPOINT).exists()  # removed once the policies are saved
    loaded = load_policies(cell_dir / result["policies"])
    assert loaded.evaluate().summary() == evaluation


def test_cell_options_stochastic_name_and_a_rerun_resumes(tmp_path: Path) -> None:
    spec = corridor_a2c(updates=4, chunk=2)
    first = run_cell(tmp_path, spec.to_json(), name="a2c", stochastic=True, keep_checkpoint=True)
    assert first["policies"] == "policies/a2c.json"
    assert first["evaluation_stochastic"]["deterministic"] is False
    assert "heuristic" not in first
    assert np.asarray(first["curves"]["episodes"]["returns"]).shape == (2, 2)
    assert (tmp_path / CHECKPOINT).exists()
    again = run_cell(tmp_path, spec.to_json(), name="a2c", stochastic=True)
    for key in ("evaluation", "evaluation_stochastic", "curves"):
        assert again[key] == first[key]
    with pytest.raises(ValueError, match="registers no heuristic"):
        run_cell(tmp_path / "other", spec.to_json(), heuristic=True)

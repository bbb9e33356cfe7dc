"""spacemarl.bench.ccea at tiny sizes: consistent figures and honest lab-code references."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.bench import ccea
from spacemarl.cli.main import main as spacemarl_main
from spacemarl.core.registry import make
from spacemarl.core.spaces import Box


def test_lab_references_are_labelled_constants() -> None:
    # the published figure: about 5 ms per 20-step 3-rover episode
    assert ccea.LAB_PUBLISHED.episodes_per_s == pytest.approx(1 / 0.005)
    assert "published" in ccea.LAB_PUBLISHED.source and "not measured" in ccea.LAB_PUBLISHED.source
    # BENCHMARKS.md: ~37 episodes/s at 50 steps, 3 rovers, 2 POIs, CCEA with D, population 40
    assert ccea.LAB_MEASURED.episodes_per_s == 37.0
    assert "not re-run" in ccea.LAB_MEASURED.source
    assert ccea.LAB_SETTING["overrides"] == {"n_rovers": 3, "n_pois": 2, "max_steps": 50}
    assert ccea.LAB_SETTING["reward"] == "difference" and ccea.LAB_SETTING["population"] == 40


def test_random_teams_and_constant_actions() -> None:
    template = {"w": jax.ShapeDtypeStruct((3, 5), jnp.float32)}
    drawn = ccea.random_policy_params(template, jax.random.PRNGKey(0), 4)
    assert drawn["w"].shape == (4, 3, 5) and drawn["w"].dtype == jnp.float32
    assert len({float(x) for x in drawn["w"][:, 0, 0]}) == 4  # a different team per episode
    env, params = make("rover-v0", "random", n_rovers=3)
    actions, carry = ccea.constant_act(env, params)(None, None, None, ())
    spec = env.action_spec(params)
    assert isinstance(spec, Box)
    np.testing.assert_allclose(actions, np.full((3, *spec.shape), (spec.low + spec.high) / 2))
    assert carry == ()


def test_command_line_reports_consistent_figures_and_the_ratio_to_quote(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["bench", "ccea", "--population", "2", "--seeds", "2", "--generations", "1"]
    args += ["--repeats", "1", "--batches", "1,4", "--results", str(tmp_path)]
    assert spacemarl_main(args) == 0
    saved = json.loads(next(tmp_path.glob("bench_ccea_*.json")).read_text())

    # the lab code's measured setting, run by our CCEA, divided by the 37 episodes/s constant
    lab = saved["lab_setting"]
    s = lab["setting"]
    assert (s["n_rovers"], s["max_steps"], s["population"], s["reward"], s["seeds"]) == (
        3,
        50,
        40,
        "difference",
        1,
    )
    assert s["overrides"]["n_pois"] == 2 and s["generations_timed"] == 1
    assert lab["ratio_to_lab_measured"] == pytest.approx(lab["episodes_per_s"] / 37.0)
    assert lab["lab_measured"]["episodes_per_s"] == 37.0 and lab["time_split"] is None
    # 40 teams x 1 episode + the champion's 8 evaluation episodes (CCEA's defaults)
    assert lab["episodes_per_generation"] == pytest.approx(40 + 8)

    # episodes of random teams against the published 200 episodes/s
    episodes = saved["episodes"]
    assert [row["batch"] for row in episodes["rows"]] == [1, 4]
    assert episodes["setting"] == {"preset": "random", "n_rovers": 3, "max_steps": 20}
    for row in episodes["rows"]:
        assert math.isfinite(row["episodes_per_s"]) and row["episodes_per_s"] > 0
        assert row["episodes_per_s"] == pytest.approx(row["batch"] / row["seconds"])
        assert row["ratio_to_lab_published"] == pytest.approx(row["episodes_per_s"] / 200.0)

    # CCEA on paper-fig4: 2 teams x 1 episode + 4 evaluation episodes per seed and generation
    c = saved["ccea"]
    assert c["episodes_per_generation"] == pytest.approx(2 + 4)
    assert c["env_steps_per_generation"] == pytest.approx(6 * c["setting"]["max_steps"])
    seconds = c["seconds"]
    assert c["generations_per_s"] == pytest.approx(2 / seconds["generations"])
    assert c["episodes_per_s"] == pytest.approx(2 * 6 / seconds["generations"])
    split = c["time_split"]
    assert split["env"] == pytest.approx(seconds["env"] / seconds["generations"])
    assert all(math.isfinite(v) and v >= 0.0 for v in split.values())

    report = capsys.readouterr().out
    assert "the ratio to quote" in report
    assert f"{lab['ratio_to_lab_measured']:.0f}× the lab code's 37 episodes/s" in report
    assert ccea.LAB_MEASURED.source in report and ccea.LAB_PUBLISHED.source in report

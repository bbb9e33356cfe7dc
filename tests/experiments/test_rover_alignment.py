"""The rover-alignment reproduction: open-loop perturbations, the smoke pipeline, quick claims."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.envs.rover import make_rover
from spacemarl.experiments import REPRODUCTIONS, rover_alignment


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> rover_alignment.Outcome:
    return rover_alignment.run(
        "smoke", tmp_path_factory.mktemp("runs"), progress=False, command=["test"]
    )


def test_perturbation_is_open_loop() -> None:
    env, params = make_rover("paper-fig4", max_steps=6)
    key = jax.random.PRNGKey(0)
    positions = jax.random.uniform(key, (7, 8, 2)) * 40.0
    headings = jax.random.uniform(jax.random.fold_in(key, 1), (7, 8)) * 6.0 - 3.0
    alive = jnp.ones((7, 8), bool)
    actions = jax.random.uniform(jax.random.fold_in(key, 2), (6, 8, 2), minval=-1, maxval=1)
    changed = jnp.arange(8) == 3
    moved = rover_alignment.perturbed_positions(
        env, params, positions, headings, alive, changed, jnp.int32(2), actions
    )
    moved = np.asarray(moved)
    # the other rovers replay their recorded trajectories, rover 3 up to the perturbed step
    np.testing.assert_array_equal(moved[:, ~np.asarray(changed)], positions[:, ~changed])
    np.testing.assert_array_equal(moved[:3, 3], positions[:3, 3])
    # from there rover 3 follows the motion model from its recorded pose at step 2
    pos, head = positions[2], headings[2]
    for t in range(3, 7):
        pos, head = env.move(pos, head, actions[t - 1], alive[t], params)
        np.testing.assert_allclose(moved[t, 3], pos[3], rtol=1e-6)
    # perturbing after the last step changes nothing
    same = rover_alignment.perturbed_positions(
        env, params, positions, headings, alive, changed, jnp.int32(6), actions
    )
    np.testing.assert_array_equal(np.asarray(same), positions)


def test_smoke_run_writes_the_report_folder(smoke_run: rover_alignment.Outcome) -> None:
    run_dir = smoke_run.run_dir
    assert run_dir.parent.name == "rover-alignment"
    for name in (
        "config.json",
        "report.md",
        "results/samples.csv",
        "results/summary.json",
        "results/claims.json",
        "results/alignment-paper-fig4-difference_po.json",
        "results/train-paper-fig4-difference.json",
        "cells/alignment-paper-fig4-local/samples.npz",
        "figures/fig9_state_space.png",
        "figures/fig10_plane.png",
        "policies/paper-fig4-global.msgpack",
        "policies/paper-fig4-difference.json",
    ):
        assert (run_dir / name).stat().st_size > 0, name
    report = (run_dir / "report.md").read_text()
    assert report.index("## Provenance") < report.index("## Claims")
    assert "the document reports" in report and "median sensitivity" in report
    size = rover_alignment.SIZES["smoke"]
    n_samples = (size.seeds * len(rover_alignment.TRAIN_REWARDS) + size.untrained_teams) * (
        size.samples_per_team
    )
    summary = json.loads((run_dir / "results" / "summary.json").read_text())
    assert set(summary) == set(rover_alignment.REWARDS)
    for reward, row in summary.items():
        assert row["samples"] == n_samples, reward
        pairs = row["pairs_left_out"] + row["pairs_counted"]
        assert pairs == n_samples * size.perturbations, reward
    claims = json.loads((run_dir / "results" / "claims.json").read_text())
    for row in claims:
        assert {"claim", "mean_difference", "ci_low", "ci_high", "holds"} <= set(row)
    by_claim = {c["claim"]: c for c in claims}
    # exact properties hold at any size: G and D are factored
    assert by_claim["F(G) = 1"]["holds"] and by_claim["F(D) = 1"]["holds"]


def test_every_reward_sees_the_same_states(smoke_run: rover_alignment.Outcome) -> None:
    cells = smoke_run.run_dir / "cells"
    stored = [
        np.load(cells / f"alignment-paper-fig4-{r}" / "samples.npz") for r in ("local", "global")
    ]
    np.testing.assert_array_equal(stored[0]["features"], stored[1]["features"])
    np.testing.assert_array_equal(stored[0]["agent"], stored[1]["agent"])


def test_registry_lists_the_reproduction() -> None:
    assert REPRODUCTIONS["rover-alignment"] is rover_alignment
    with pytest.raises(ValueError, match="size"):
        rover_alignment.run("huge", "/nonexistent")


@pytest.mark.claim
def test_quick_claims(tmp_path: Path) -> None:
    outcome = rover_alignment.run("quick", tmp_path, progress=False, command=["test"])
    # Every statement held at the quick size with wide margins (F(D) − F(D(PO)), the smallest,
    # +0.073 [+0.056, +0.091]; docs/reproductions/rover-alignment.md), so all are asserted.
    assert len(outcome.claims) == 11
    for row in outcome.claims:
        assert row["holds"], row

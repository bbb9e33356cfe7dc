"""The rover-alignment reproduction: open-loop perturbations, fixed states per team, the team
bootstrap and the claims on made-up samples, the smoke pipeline, the quick claims."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.api import make_algorithm
from spacemarl.analysis.claims import find_claim, read_claims
from spacemarl.credit.alignment import AlignmentResult, summarize
from spacemarl.envs.rover import make_rover
from spacemarl.experiments import REPRODUCTIONS, rover_alignment
from spacemarl.experiments.framework import ReproductionOutcome, run_reproduction

REPRODUCTION = rover_alignment.REPRODUCTION
SANITY = {"F(G) = 1", "F(D) = 1", "L(P) > L(D)", "L(P) > L(G)"}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> ReproductionOutcome:
    return run_reproduction(
        REPRODUCTION, "smoke", tmp_path_factory.mktemp("runs"), progress=False, command=["test"]
    )


def test_perturbation_is_open_loop() -> None:
    env, params = make_rover("paper-fig4", max_steps=6)
    key = jax.random.PRNGKey(0)
    positions = jax.random.uniform(key, (7, 8, 2)) * 40.0
    headings = jax.random.uniform(jax.random.fold_in(key, 1), (7, 8)) * 6.0 - 3.0
    alive = jnp.ones((7, 8), bool)
    actions = jax.random.uniform(jax.random.fold_in(key, 2), (6, 8, 2), minval=-1, maxval=1)
    changed = jnp.arange(8) == 3
    moved = np.asarray(
        rover_alignment.perturbed_positions(
            env, params, positions, headings, alive, changed, jnp.int32(2), actions
        )
    )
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


def test_a_teams_states_do_not_depend_on_the_cell() -> None:
    """Team b sampled alone (as team 1 of the run) gets the states it gets beside team a."""
    env, params = make_rover("paper-fig4", max_steps=5)
    algo = make_algorithm("ccea", env)
    teams = rover_alignment.untrained_teams(algo, params, 2, seed=0)

    def sample(teams: jax.Array, first_team: int) -> dict[str, np.ndarray]:
        return rover_alignment.estimate_states(
            env,
            params,
            algo,
            teams,
            first_team=first_team,
            samples_per_team=2,
            perturbations=1,
            batch=2,
            communication_radius=10.0,
            tolerance=1e-5,
            seed=0,
        )

    both, alone = sample(teams, 0), sample(teams[1:], 1)
    np.testing.assert_array_equal(both["team"], [0, 0, 1, 1])
    np.testing.assert_array_equal(alone["team"], [1, 1])
    for name in ("aligned", "counted", "left_out", "self_change", "others_change"):
        assert both[name].shape == (len(rover_alignment.REWARDS), 4)
        np.testing.assert_array_equal(alone[name], both[name][:, 2:], err_msg=name)
    np.testing.assert_array_equal(alone["features"], both["features"][2:])
    # the untrained teams are CCEA's initial distribution: init_std × N(0, 1)
    assert teams.shape == (2, 8, algo.policy_template(params).shape[1])
    np.testing.assert_allclose(float(jnp.std(teams)), algo.config.init_std, rtol=0.1)


def test_central_region_is_the_middle_third_of_both_sensors() -> None:
    poi = np.arange(9.0)  # middle third (quantiles 2.67 .. 5.33): samples 3, 4, 5
    rover = np.array([0.0, 3.0, 6.0, 1.0, 4.0, 7.0, 2.0, 5.0, 8.0])  # middle: samples 1, 4, 7
    mask, bounds = rover_alignment.central_region({"poi_sensor": poi, "rover_sensor": rover})
    np.testing.assert_array_equal(np.flatnonzero(mask), [4])
    np.testing.assert_allclose(bounds["poi_sensor"], (8 / 3, 16 / 3))
    x = np.array([0.0, 13.4, 20.0, 26.6, 40.0])
    np.testing.assert_array_equal(
        rover_alignment.middle_third_x({"x": x}, 40.0), [False, True, True, True, False]
    )


def test_team_bootstrap_resamples_teams_within_their_source() -> None:
    team = np.repeat(np.arange(4), 3)
    source = np.repeat(["global", "global", "untrained", "untrained"], 3)
    resamples = rover_alignment.TeamResamples.of(team, source, n_boot=200)
    assert resamples.n_teams == 4
    for index in resamples.draws:
        # every draw: two teams of each source, each with all three of its states
        assert index.size == 12 and np.sum(source[index] == "global") == 6
        counts = np.bincount(team[index], minlength=4)
        assert set(counts.tolist()) <= {0, 3, 6}
    # states vary within every team, teams do not: resampling teams gives no spread at all
    values = np.tile([0.0, 1.0, 2.0], 4)
    point, low, high, per_team = resamples.interval(lambda i: float(values[i].mean()))
    assert (point, low, high) == (1.0, 1.0, 1.0) and per_team == [1.0] * 4
    # teams that differ spread the interval; the per-team values are each team's own
    values = np.repeat([0.0, 1.0, 2.0, 3.0], 3)
    point, low, high, per_team = resamples.interval(lambda i: float(values[i].mean()))
    assert point == 1.5 and low < 1.5 < high and per_team == [0.0, 1.0, 2.0, 3.0]
    # within-source resampling: the G-trained teams' mean stays in [0, 1], the untrained
    # teams' in [2, 3], so the pooled mean stays in [1, 2] (resampling all four teams together
    # would reach 0 and 3)
    assert low >= 1.0 and high <= 2.0


def _made_up_samples(p_misaligned_in_centre: bool) -> rover_alignment.Samples:
    """4 teams × 6 states; states 0-2 of each team are central, 3-5 not. One own pair each."""
    n_teams, per_team = 4, 6
    s = n_teams * per_team
    central = np.tile([True, True, True, False, False, False], n_teams)
    ones = np.ones(s, np.int32)
    zeros = np.zeros(s, np.int32)

    def result(aligned: np.ndarray, self_change: float, others_change: float) -> AlignmentResult:
        return summarize(aligned, ones, zeros, np.full(s, self_change), np.full(s, others_change))

    # P: aligned outside the centre; in the centre aligned on 1 of 3 states (or all)
    p_aligned = np.where(central, np.tile([1, 0, 0, 1, 1, 1], n_teams), 1)
    if not p_misaligned_in_centre:
        p_aligned = ones
    results = {
        "local": result(p_aligned.astype(np.int32), 1.0, 0.0),  # L = ∞
        "global": result(ones, 0.01, 1.0),  # L = 0.01
        "difference": result(ones, 1.0, 0.01),  # L = 100
        "difference_po": result(np.tile([1, 1, 1, 1, 1, 0], n_teams), 1.0, 0.1),  # L = 10
    }
    features = {
        "poi_sensor": np.tile([2.0, 2.0, 2.0, 0.0, 5.0, 0.0], n_teams),
        "rover_sensor": np.tile([2.0, 2.0, 2.0, 5.0, 0.0, 0.0], n_teams),
        "x": np.tile([20.0, 20.0, 20.0, 1.0, 39.0, 1.0], n_teams),
        "y": np.zeros(s),
        "step": np.zeros(s),
    }
    return rover_alignment.Samples(
        results=results,
        features=features,
        team=np.repeat(np.arange(n_teams), per_team),
        source=np.repeat(["global", "difference", "untrained", "untrained"], per_team),
        tolerance=1e-5,
    )


def test_claims_on_made_up_samples() -> None:
    samples = _made_up_samples(p_misaligned_in_centre=True)
    mask, _ = rover_alignment.central_region(samples.features)
    np.testing.assert_array_equal(mask, np.tile([True, True, True, False, False, False], 4))
    claims = rover_alignment.claims_for(samples, world_width=40.0)
    assert len(claims) == 12
    assert {c.statement for c in claims if c.kind == "sanity check"} == SANITY
    assert {c.statement for c in claims if c.asserted} == rover_alignment.ASSERTED
    identity = find_claim(claims, "F(G) = 1")
    assert identity.holds and identity.estimate == identity.ci_low == identity.ci_high == 1.0
    # in the centre P is aligned on 1 of 3 pairs of every team: F(D) − F(P) = 1 − 1/3 exactly,
    # with no spread over teams (every team is alike)
    centre = find_claim(claims, "F(D) > F(P), central region")
    assert centre.kind == "reproduction" and centre.holds and centre.n_seeds == 4
    assert centre.estimate == pytest.approx(2 / 3) and centre.ci_low == pytest.approx(2 / 3)
    assert centre.compared == pytest.approx((1.0, 1 / 3))
    assert find_claim(claims, "F(P) < ½, central region").holds  # 1/3 < ½
    overall = find_claim(claims, "F(G) > F(P)")  # 4 of 6 pairs of P aligned
    assert overall.estimate == pytest.approx(1 - 4 / 6)
    bridges = find_claim(claims, "F(D(PO)) > F(P), middle third of x")  # x = 20: states 0-2
    assert bridges.estimate == pytest.approx(1 - 1 / 3)
    drop = find_claim(claims, "F(D) > F(D(PO))")
    assert drop.estimate == pytest.approx(1 / 6) and drop.holds
    # P's L is ∞ (capped at 10^6); D's 100, G's 0.01: differences of the median log10 L
    assert find_claim(claims, "L(P) > L(D)").estimate == pytest.approx(6.0 - 2.0)
    assert find_claim(claims, "L(D) > L(G)").estimate == pytest.approx(2.0 + 2.0)
    assert find_claim(claims, "L(D(PO)) > L(G)").estimate == pytest.approx(1.0 + 2.0)
    # P aligned everywhere: the centre claims no longer hold; one misaligned G pair breaks F(G)
    aligned = rover_alignment.claims_for(_made_up_samples(False), world_width=40.0)
    assert find_claim(aligned, "F(D) > F(P), central region").verdict == "does not hold"
    assert find_claim(aligned, "F(P) < ½, central region").verdict == "does not hold"
    broken = _made_up_samples(True)
    g = broken.results["global"]
    misaligned = np.array(g.aligned)
    misaligned[0] = 0
    broken.results["global"] = summarize(
        misaligned, g.counted, g.left_out, g.self_change, g.others_change
    )
    assert find_claim(rover_alignment.claims_for(broken, 40.0), "F(G) = 1").verdict == (
        "does not hold"
    )


def test_smoke_run_writes_the_report_folder(smoke_run: ReproductionOutcome) -> None:
    run_dir = smoke_run.run_dir
    assert run_dir.parent.name == "rover-alignment"
    for name in (
        "config.json",
        "report.md",
        "claims.json",
        "claims.csv",
        "results/samples.csv",
        "results/summary.json",
        "results/states-paper-fig4-global.json",
        "results/states-paper-fig4-untrained.json",
        "cells/states-paper-fig4-difference/samples.npz",
        "cells/states-paper-fig4-global/policies/paper-fig4-global.msgpack",
        "cells/states-paper-fig4-difference/policies/paper-fig4-difference.json",
        "figures/fig9_state_space.png",
        "figures/fig10_plane.png",
    ):
        assert (run_dir / name).stat().st_size > 0, name
    assert not (run_dir / "cells" / "states-paper-fig4-global" / "checkpoint.msgpack").exists()
    report = (run_dir / "report.md").read_text()
    assert report.index("## Provenance") < report.index("## Claims")
    assert "the document reports" in report and "median sensitivity" in report
    assert "central region of the Fig. 9 plane" in report
    size = rover_alignment.SIZES["smoke"]
    n_teams = size.seeds * len(rover_alignment.TRAIN_REWARDS) + size.untrained_teams
    summary = json.loads((run_dir / "results" / "summary.json").read_text())
    assert set(summary) == set(rover_alignment.REWARDS)
    for reward, row in summary.items():
        assert row["samples"] == n_teams * size.samples_per_team, reward
        pairs = row["pairs_left_out"] + row["pairs_counted"]
        assert pairs == n_teams * size.samples_per_team * size.perturbations, reward
        assert row["trained"]["samples"] == 2 * size.seeds * size.samples_per_team
    claims = read_claims(run_dir / "claims.json")
    assert {c.statement for c in claims if c.kind == "sanity check"} == SANITY
    for claim in claims:
        assert claim.n_seeds == n_teams, claim.statement  # teams are the independent unit
    # exact properties hold at any size: G and D are factored
    assert find_claim(claims, "F(G) = 1").holds and find_claim(claims, "F(D) = 1").holds


def test_every_reward_sees_the_same_states(smoke_run: ReproductionOutcome) -> None:
    cells = smoke_run.run_dir / "cells"
    with np.load(cells / "states-paper-fig4-untrained" / "samples.npz") as stored:
        assert tuple(stored["rewards"]) == rover_alignment.REWARDS
        # one state set per cell, every reward's pairs counted on it
        counted = stored["counted"] + stored["left_out"]
        np.testing.assert_array_equal(counted, rover_alignment.SIZES["smoke"].perturbations)
        first = int(stored["team"][0])
    size = rover_alignment.SIZES["smoke"]
    assert first == 2 * size.seeds  # after the G- and D-trained teams


def test_registry_lists_the_reproduction() -> None:
    assert REPRODUCTIONS["rover-alignment"] is REPRODUCTION
    with pytest.raises(ValueError, match="size"):
        run_reproduction(REPRODUCTION, "huge", "/nonexistent")


@pytest.mark.claim
def test_quick_claims(tmp_path: Path) -> None:
    outcome = run_reproduction(REPRODUCTION, "quick", tmp_path, progress=False, command=["test"])
    # Every statement the test asserted before the move, chosen then (all held at the quick
    # size, F(D) − F(D(PO)) the smallest margin; docs/reproductions/rover-alignment.md): F(G) = 1,
    # F(D) = 1 and P's infinite sensitivity now as the sanity checks they are, P's misalignment
    # in the central region of Fig. 9, every interval over teams.
    assert {c.statement for c in outcome.claims if c.asserted} == rover_alignment.ASSERTED
    assert len(rover_alignment.ASSERTED) == 11
    for statement in rover_alignment.ASSERTED:
        claim = find_claim(outcome.claims, statement)
        assert claim.holds, claim
    assert {c.statement for c in outcome.claims if c.kind == "sanity check"} == SANITY

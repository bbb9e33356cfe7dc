"""Alignment and sensitivity estimator: exact properties of G, D and P, and a NumPy hand check.

The hand-made case uses dyadic coordinates (multiples of 1/8) so squared distances are exact in
float32; the NumPy side is written from SPEC's definitions with the plain reference
``reference_rover`` and does not import the estimator.
"""

from __future__ import annotations

from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reference_rover as ref
from spacemarl.algos.ccea import CCEA, CCEAConfig
from spacemarl.credit import alignment
from spacemarl.credit.structures import episodic_credit
from spacemarl.envs.rover import RoverEnv, make_rover
from spacemarl.experiments.rover_alignment import sample_state

TOL = alignment.DEFAULT_TOLERANCE


# -- the per-agent rewards agree with the credit layer ----------------------------------------
@pytest.mark.parametrize("coupling", [1, 2])
@pytest.mark.parametrize("structure", ["global", "local", "difference", "difference_po", "dpp"])
def test_structure_reward_equals_episodic_credit(structure: str, coupling: int) -> None:
    env = RoverEnv(n_rovers=4, n_pois=3, max_steps=5, coupling=coupling, reward="global")
    rng = np.random.default_rng(coupling)
    params = env.make_params(
        poi_positions=rng.uniform(0, 10, (3, 2)),
        poi_values=rng.uniform(1, 5, 3),
        communication_radius=4.0,
        observation_radius=6.0,
    )
    positions = jnp.asarray(rng.uniform(0, 10, (5, 4, 2)), jnp.float32)
    summary = env.summary(
        positions, jnp.ones((5, 4), bool), params.poi_positions, params.poi_values, params
    )
    reward = alignment.env_reward(env, structure)
    per_agent = jax.vmap(lambda i: reward(summary, i))(jnp.arange(4))
    expected = episodic_credit(
        structure, env.objective, summary, 4, env.participation, env.local_objective
    )
    np.testing.assert_allclose(per_agent, expected, rtol=1e-6, atol=1e-6)


# -- zero changes ----------------------------------------------------------------------------
def test_summarize_handles_zero_changes() -> None:
    # samples: (a) 2 of 3 aligned; (b) every pair left out; (c) others' change 0 -> L = inf;
    # (d) both changes 0 -> L undefined; (e) own change 0, others' not -> L = 0
    result = alignment.summarize(
        aligned=np.array([2, 0, 1, 0, 0]),
        counted=np.array([3, 0, 1, 0, 2]),
        left_out=np.array([0, 3, 2, 3, 1]),
        self_change=np.array([1.0, 2.0, 0.5, 0.0, 0.0]),
        others_change=np.array([4.0, 1.0, 0.0, 0.0, 3.0]),
    )
    fraction, sensitivity = np.asarray(result.alignment), np.asarray(result.sensitivity)
    np.testing.assert_allclose(fraction[[0, 2, 4]], [2 / 3, 1.0, 0.0], rtol=1e-6)
    assert np.isnan(fraction[1]) and np.isnan(fraction[3])
    np.testing.assert_allclose(sensitivity[[0, 1, 4]], [0.25, 2.0, 0.0])
    assert np.isposinf(sensitivity[2]) and np.isnan(sensitivity[3])
    assert float(result.mean_alignment) == pytest.approx(3 / 6)  # pooled over counted pairs
    assert int(result.pairs_left_out) == 9 and int(result.pairs_counted) == 6
    assert int(result.undefined_sensitivity) == 1 and int(result.infinite_sensitivity) == 1
    # the median over the defined values [0.25, 2, inf, 0] -> (0.25 + 2) / 2
    assert float(result.median_sensitivity) == pytest.approx(1.125)


# -- a hand-made case against plain NumPy ----------------------------------------------------
POIS = np.array([[2.0, 2.0], [6.0, 2.0]])
VALUES = np.array([1.0, 2.0])
# 3 rovers, T = 2 steps; rover 0 is the perturbed agent
# rovers 0 and 1 tie on POI 0 (δ = 1); rover 2 is POI 1's best observer at δ = 2.25
BASE = np.array([[[2.0, 3.0], [3.0, 2.0], [6.0, 4.0]], [[2.0, 2.5], [2.5, 2.0], [6.0, 3.5]]])


def _with(base: np.ndarray, rover: int, trajectory: list[list[float]]) -> np.ndarray:
    out = base.copy()
    out[:, rover] = np.asarray(trajectory)
    return out


OWN = [
    _with(BASE, 0, [[2.0, 3.0], [6.0, 2.5]]),  # rover 0 also reaches POI 1 at δ = 1: G rises
    _with(BASE, 0, [[8.0, 8.0], [8.0, 7.0]]),  # far away: P falls, G unchanged (rover 1)
    BASE.copy(),  # no change at all: left out for every reward
]
OTHERS = [
    _with(BASE, 1, [[2.0, 2.125], [3.0, 3.0]]),
    _with(_with(BASE, 1, [[9.0, 9.0], [9.0, 9.0]]), 2, [[6.0, 2.0], [6.0, 2.0]]),
    _with(BASE, 2, [[0.0, 0.0], [0.0, 0.0]]),
]


def _numpy_estimate(structure: str) -> dict[str, float]:
    fn = {"global": lambda sc, i: ref.G(sc), "local": ref.P, "difference": ref.D}[structure]

    def scenario(positions: np.ndarray) -> ref.Scenario:
        return ref.Scenario(positions, np.ones((2, 3), bool), POIS, VALUES)

    base = scenario(BASE)
    g0, big_g0 = fn(base, 0), ref.G(base)
    aligned = counted = left_out = 0
    own_changes, other_changes = [], []
    for positions in OWN:
        sc = scenario(positions)
        d_reward, d_objective = g0 - fn(sc, 0), big_g0 - ref.G(sc)
        s_reward = 0 if abs(d_reward) < TOL else np.sign(d_reward)
        s_objective = 0 if abs(d_objective) < TOL else np.sign(d_objective)
        if s_reward == 0 and s_objective == 0:
            left_out += 1
            continue
        counted += 1
        aligned += int(s_reward == s_objective)
        own_changes.append(abs(d_reward))
    own_changes += [0.0] * left_out  # left-out pairs changed nothing
    for positions in OTHERS:
        other_changes.append(abs(g0 - fn(scenario(positions), 0)))
    own, other = float(np.mean(own_changes)), float(np.mean(other_changes))
    if other < TOL:
        sensitivity = np.nan if own < TOL else np.inf
    else:
        sensitivity = 0.0 if own < TOL else own / other
    return {
        "aligned": aligned,
        "counted": counted,
        "left_out": left_out,
        "self_change": own,
        "others_change": other,
        "sensitivity": sensitivity,
    }


@pytest.mark.parametrize("structure", ["global", "local", "difference"])
def test_hand_made_case_matches_numpy(structure: str) -> None:
    env = RoverEnv(n_rovers=3, n_pois=2, max_steps=2, reward="global")
    params = env.make_params(poi_positions=POIS, poi_values=VALUES)
    alive = jnp.ones((2, 3), bool)

    def summary(positions: np.ndarray):
        return env.summary(
            jnp.asarray(positions, jnp.float32),
            alive,
            params.poi_positions,
            params.poi_values,
            params,
        )

    def stack(items: list[np.ndarray]):
        return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[summary(p) for p in items])

    base = jax.tree_util.tree_map(lambda x: x[None], summary(BASE))
    own = jax.tree_util.tree_map(lambda x: x[None], stack(OWN))
    others = jax.tree_util.tree_map(lambda x: x[None], stack(OTHERS))
    estimate = jax.jit(
        lambda b, o, p: alignment.estimate_alignment(
            alignment.env_reward(env, structure),
            alignment.env_objective(env),
            b,
            o,
            p,
            jnp.zeros((1,), jnp.int32),
        )
    )(base, own, others)
    expected = _numpy_estimate(structure)
    assert int(estimate.aligned[0]) == expected["aligned"]
    assert int(estimate.counted[0]) == expected["counted"]
    assert int(estimate.left_out[0]) == expected["left_out"] >= 1
    np.testing.assert_allclose(estimate.self_change[0], expected["self_change"], rtol=1e-5)
    np.testing.assert_allclose(estimate.others_change[0], expected["others_change"], rtol=1e-5)
    np.testing.assert_allclose(estimate.sensitivity[0], expected["sensitivity"], rtol=1e-5)
    if structure == "difference":
        # D: reaching POI 1 raises D and G; walking away changes neither (left out)
        assert expected["aligned"] == expected["counted"] == 1 and expected["left_out"] == 2
        assert 0 < expected["sensitivity"] < np.inf
    if structure == "local":
        # reaching POI 1 raises P and G (aligned); walking away lowers P but not G (rover 1
        # still covers POI 0): misaligned; P ignores the others -> L = inf
        assert expected["aligned"] == 1 and expected["counted"] == 2 and expected["left_out"] == 1
        assert np.isposinf(float(estimate.sensitivity[0]))


# -- sampled pairs on a crowded layout ---------------------------------------------------------
@cache
def sampled(structure: str) -> alignment.AlignmentResult:
    """Alignment on 48 sampled states of a crowded layout (8 rovers, 4 POIs, random teams)."""
    env, params = make_rover(
        "paper-fig4",
        n_pois=4,
        max_steps=12,
        poi_positions=np.array([[18.0, 20.0], [22.0, 21.0], [20.0, 17.0], [21.0, 24.0]]),
        poi_values=np.array([1.0, 2.0, 1.0, 3.0]),
        communication_radius=3.0,
    )
    algo = CCEA(env, CCEAConfig(population_size=2))
    n_samples, n_teams = 48, 6
    teams = jax.random.normal(jax.random.PRNGKey(3), (n_teams, 8, algo.network.num_params))
    keys = jax.random.split(jax.random.PRNGKey(4), n_samples)

    @jax.jit
    def run(keys):
        team = teams[jnp.arange(n_samples) % n_teams]
        base, own, others, agent, _ = jax.vmap(
            lambda t, k: sample_state(env, params, params, algo, t, k, 4)
        )(team, keys)
        return alignment.estimate_alignment(
            alignment.env_reward(env, structure),
            alignment.env_objective(env),
            base,
            own,
            others,
            agent,
        )

    return run(keys)


def test_global_and_difference_are_exactly_aligned() -> None:
    for structure in ("global", "difference"):
        result = sampled(structure)
        assert int(result.pairs_counted) >= 20, structure  # the others often cover the POIs
        assert np.array_equal(np.asarray(result.aligned), np.asarray(result.counted)), structure
        assert float(result.mean_alignment) == 1.0


def test_local_reward_is_misaligned_on_a_crowded_layout() -> None:
    local = sampled("local")
    assert int(local.pairs_counted) > 100
    assert float(local.mean_alignment) < 0.95
    # the same states and own perturbations: P counts pairs G and D leave out
    assert int(local.pairs_left_out) <= int(sampled("global").pairs_left_out)


def test_local_reward_is_the_most_sensitive() -> None:
    local = sampled("local")
    moved = np.asarray(local.self_change) > TOL
    assert moved.sum() > 20
    # P ignores the others entirely (exactly: a state and its perturbations are evaluated in
    # one batch, so no rounding difference can appear as a change)
    assert np.all(np.asarray(local.others_change) == 0.0)
    assert np.all(np.isposinf(np.asarray(local.sensitivity)[moved]))
    assert np.isposinf(float(local.median_sensitivity))
    medians = {s: float(sampled(s).median_sensitivity) for s in ("global", "difference")}
    assert medians["global"] < medians["difference"] < float(local.median_sensitivity)


def test_partial_observability_difference_is_less_than_perfectly_aligned_or_equal() -> None:
    po = sampled("difference_po")
    assert 0.5 < float(po.mean_alignment) <= 1.0


def test_combine_and_select_match_one_estimate() -> None:
    whole = sampled("local")
    half = np.arange(whole.aligned.shape[0]) < 24
    parts = [alignment.select(whole, half), alignment.select(whole, ~half)]
    combined = alignment.combine(parts)
    for name in ("aligned", "counted", "left_out", "self_change", "others_change"):
        np.testing.assert_array_equal(getattr(combined, name), getattr(whole, name))
    assert float(combined.mean_alignment) == float(whole.mean_alignment)

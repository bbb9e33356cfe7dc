"""Rover credit (G, P, D, D(PO), D++) against the plain-NumPy reference of SPEC's equations.

Scenarios use dyadic coordinates (multiples of 1/8), so every squared distance and every sum of
a few δ's is exact in float32 and the float32 implementation and the float64 reference make the
same comparisons (radius edges, ties, the k smallest); only the final divisions round.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reference_rover as ref
from spacemarl import credit
from spacemarl.credit.structures import counterfactuals, credit_from_values
from spacemarl.envs.rover import RoverEnv, make_rover
from spacemarl.envs.rover.objective import (
    closed_form_copies_values,
    closed_form_credit,
    closed_form_dpp_values,
    closed_form_step_values,
    weighted_step_values,
)

STRUCTURES = ("global", "local", "difference", "difference_po", "dpp")
INF = math.inf
RTOL, ATOL = 1e-5, 1e-4


@dataclasses.dataclass(frozen=True)
class Config:
    n: int
    m: int
    t: int
    k: int
    metric: str = "squared"
    delta_min: float = 1.0

    def __str__(self) -> str:
        return f"N{self.n}-M{self.m}-T{self.t}-k{self.k}-{self.metric}"


CONFIGS = (
    Config(4, 3, 5, 1),
    Config(4, 3, 5, 1, "linear", 0.5),
    Config(4, 3, 5, 2),
    Config(5, 3, 4, 3),
    Config(2, 2, 3, 2),
    Config(3, 2, 4, 3, "linear", 1.0),
    Config(1, 2, 3, 1),
)


@cache
def compiled(cfg: Config):
    """One jitted function per shape: every structure's generic credit plus the closed form."""
    env = RoverEnv(
        n_rovers=cfg.n,
        n_pois=cfg.m,
        max_steps=cfg.t,
        coupling=cfg.k,
        distance_metric=cfg.metric,
        reward="global",
    )

    @jax.jit
    def run(positions, alive, poi_positions, poi_values, params):
        summary = env.summary(positions, alive, poi_positions, poi_values, params)
        out = {
            s: credit.episodic_credit(
                s, env.objective, summary, cfg.n, env.participation, env.local_objective
            )
            for s in STRUCTURES
        }
        g, d, p = closed_form_credit(summary, cfg.k)
        out["closed_g"], out["closed_d"], out["closed_p"] = g, d, p
        if cfg.n >= 2:
            values = closed_form_dpp_values(summary, cfg.k)
            out["closed_dpp"] = credit.credit_from_values("dpp", values, cfg.n)
        removed = 1 - jnp.eye(cfg.n, dtype=jnp.int32)
        out["g_full"] = env.objective(summary, jnp.ones((cfg.n,), jnp.int32))
        out["g_without"] = jax.vmap(lambda w: env.objective(summary, w))(removed)
        return out

    return env, run


def grid(rng: np.random.Generator, shape: tuple[int, ...], extent: float = 12.0) -> np.ndarray:
    """Dyadic coordinates: multiples of 1/8 in [0, extent]."""
    return rng.integers(0, int(extent * 8) + 1, shape) / 8.0


def make_scenario(cfg: Config, seed: int) -> dict:
    """A random episode with ties, radius edges and dead rovers depending on the seed."""
    rng = np.random.default_rng(seed)
    n, m, t = cfg.n, cfg.m, cfg.t
    positions = grid(rng, (t, n, 2))
    pois = grid(rng, (m, 2), 10.0) + 1.0
    values = rng.integers(1, 9, m) / 2.0
    kind = seed % 6
    alive = np.ones((t, n), bool)
    if kind in (1, 4):
        alive = rng.random((t, n)) > 0.25
    elif kind == 5:  # monotone failures: once dead, dead
        fail = rng.integers(1, t + 2, n)
        alive = np.arange(t)[:, None] < fail[None, :] - 1
    r_obs = (INF, 5.0, 2.5, 6.25)[seed % 4]
    r_c = (INF, 3.0, 0.0, 5.0, 1.25)[seed % 5]
    r_s = (INF, INF, 5.0)[seed % 3]
    if n >= 2 and kind in (0, 3):
        # exact ties: rover 1 follows rover 0's trajectory, or mirrors it about a POI
        if seed % 2 == 0:
            positions[:, 1] = positions[:, 0]
        else:
            positions[:, 1] = 2 * pois[0] - positions[:, 0]
    if kind in (2, 3) and math.isfinite(r_obs):
        # radius edges: a rover exactly r_obs from a POI (on an axis and on a 3-4-5 diagonal)
        positions[0, 0] = pois[0] + np.array([r_obs, 0.0])
        positions[t - 1, n - 1] = pois[m - 1] + np.array([3.0, 4.0]) * (r_obs / 5.0)
        if n >= 2 and math.isfinite(r_c) and r_c > 0:
            positions[1 % t, 1] = positions[1 % t, 0] + np.array([0.0, -r_c])
    if kind == 4 and n >= 2:
        alive[:, n - 1] = False  # one rover dead for the whole episode
    return {
        "positions": positions,
        "alive": alive,
        "pois": pois,
        "values": values,
        "r_obs": r_obs,
        "r_c": r_c,
        "r_s": r_s,
    }


def evaluate(cfg: Config, sc: dict) -> dict:
    env, run = compiled(cfg)
    params = env.make_params(
        observation_radius=sc["r_obs"],
        communication_radius=sc["r_c"],
        poi_sensing_radius=sc["r_s"],
        delta_min=cfg.delta_min,
        poi_positions=sc["pois"],
        poi_values=sc["values"],
    )
    out = run(
        jnp.asarray(sc["positions"], jnp.float32),
        jnp.asarray(sc["alive"]),
        jnp.asarray(sc["pois"], jnp.float32),
        jnp.asarray(sc["values"], jnp.float32),
        params,
    )
    return {key: np.asarray(v, np.float64) for key, v in out.items()}


def reference(cfg: Config, sc: dict) -> ref.Scenario:
    return ref.Scenario(
        sc["positions"],
        sc["alive"],
        sc["pois"],
        sc["values"],
        coupling=cfg.k,
        r_obs=sc["r_obs"],
        r_c=sc["r_c"],
        r_s=sc["r_s"],
        metric=cfg.metric,
        delta_min=cfg.delta_min,
    )


SEEDS = range(24)


# -- the reference against hand calculations ---------------------------------------------
def hand_scenario(k: int) -> ref.Scenario:
    """POI of value 4 at (5, 5); rover A at distance 1 (δ = 1), rover B at distance 2 (δ = 4)."""
    positions = np.array([[[5.0, 6.0], [7.0, 5.0]]])  # (T=1, N=2, 2)
    return ref.Scenario(positions, np.ones((1, 2), bool), [[5.0, 5.0]], [4.0], coupling=k)


def test_reference_hand_worked_loose():
    sc = hand_scenario(1)
    assert ref.G(sc) == pytest.approx(4.0)
    assert ref.credit(sc, "difference") == pytest.approx([3.0, 0.0])
    assert ref.credit(sc, "local") == pytest.approx([4.0, 1.0])
    assert ref.credit(sc, "dpp") == pytest.approx([3.0, 0.0])  # k = 1: a copy never beats D here
    lin = ref.Scenario(sc.positions, sc.alive, sc.poi_positions, sc.poi_values, metric="linear")
    assert ref.credit(lin, "difference") == pytest.approx([2.0, 0.0])  # 4/1 − 4/2


def test_reference_hand_worked_coupled():
    sc = hand_scenario(2)
    assert ref.G(sc) == pytest.approx(4.0 / 2.5)  # V / mean(1, 4)
    assert ref.credit(sc, "difference") == pytest.approx([1.6, 1.6])  # alone: not observed
    assert ref.credit(sc, "local") == pytest.approx([4.0, 1.0])  # k treated as 1
    # D++_A(1) = G(A, A, B) − G = 4/1 − 1.6 = 2.4 > D_A; D++_B(1) = G(A, B, B) − G = 0 ≤ D_B
    assert ref.D_pp_n(sc, 0, 1) == pytest.approx(2.4)
    assert ref.D_pp_n(sc, 1, 1) == pytest.approx(0.0)
    assert ref.credit(sc, "dpp") == pytest.approx([2.4, 1.6])


def test_reference_dead_rover_counts_nowhere():
    sc = hand_scenario(1)
    sc.alive[0, 0] = False
    assert ref.G(sc) == pytest.approx(1.0)
    assert ref.credit(sc, "difference") == pytest.approx([0.0, 1.0])
    assert ref.credit(sc, "local") == pytest.approx([0.0, 1.0])


def test_reference_loose_matches_spec_literal_form():
    for seed in range(30):
        cfg = CONFIGS[seed % 2]
        sc = reference(cfg, make_scenario(cfg, seed))
        assert ref.G(sc) == pytest.approx(ref.g_loose_literal(sc), rel=1e-12, abs=1e-12)


def padded_hand_case(cfg: Config) -> dict:
    """The hand scenario inside a bigger shape: rovers 2.. dead, extra POIs of value 0."""
    positions = np.full((cfg.t, cfg.n, 2), 11.0)
    positions[:, 0] = [5.0, 6.0]
    positions[:, 1] = [7.0, 5.0]
    alive = np.zeros((cfg.t, cfg.n), bool)
    alive[:, :2] = True
    pois = np.full((cfg.m, 2), 1.0)
    pois[0] = [5.0, 5.0]
    values = np.zeros(cfg.m)
    values[0] = 4.0
    return {
        "positions": positions,
        "alive": alive,
        "pois": pois,
        "values": values,
        "r_obs": INF,
        "r_c": INF,
        "r_s": INF,
    }


@pytest.mark.parametrize("k", [1, 2])
def test_hand_worked_against_spacemarl(k):
    cfg = CONFIGS[0] if k == 1 else CONFIGS[2]
    out = evaluate(cfg, padded_hand_case(cfg))
    if k == 1:
        want = {"local": [4, 1], "difference": [3, 0], "dpp": [3, 0]}
        g = 4.0
    else:
        # with N = 4, D++_A(N − 1) = (4 − 1.6)/3 = 0.8 ≤ D_A: SPEC's rule keeps D (though
        # D++_A(1) = 2.4); with N = 2 (the reference test above) it picks 2.4
        want = {"local": [4, 1], "difference": [1.6, 1.6], "dpp": [1.6, 1.6]}
        g = 1.6
    pad = [0.0] * (cfg.n - 2)
    np.testing.assert_allclose(out["global"], [g] * cfg.n, rtol=1e-6)
    for s, v in want.items():
        np.testing.assert_allclose(out[s], [*v, *pad], rtol=1e-6, atol=1e-7, err_msg=s)
    np.testing.assert_allclose(out["difference_po"], out["difference"], rtol=1e-6, atol=1e-7)


# -- spacemarl against the reference on random scenarios ---------------------------------
@pytest.mark.parametrize("cfg", CONFIGS, ids=str)
def test_credit_matches_reference_closed_form_and_identities(cfg):
    failures = []
    nonzero = dict.fromkeys(STRUCTURES, 0)
    for seed in SEEDS:
        sc = make_scenario(cfg, seed)
        got = evaluate(cfg, sc)
        rs = reference(cfg, sc)
        # every structure's generic credit against the reference
        wants = {s: ref.credit(rs, s) for s in STRUCTURES}
        for s, want in wants.items():
            nonzero[s] += int(np.any(np.abs(want) > 1e-9))
            if not np.allclose(got[s], want, rtol=RTOL, atol=ATOL):
                failures.append(f"seed {seed} {s}: spacemarl {got[s]} reference {want}")
        # the closed form (order statistics) against the generic and the reference
        g = ref.G(rs)
        np.testing.assert_allclose(got["closed_g"], g, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(got["g_full"], g, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(got["closed_g"], got["global"][0], rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(got["closed_d"], got["difference"], rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(got["closed_p"], got["local"], rtol=RTOL, atol=ATOL)
        if cfg.n >= 2:  # D++ from order statistics: the generic evaluation and the reference
            np.testing.assert_allclose(got["closed_dpp"], got["dpp"], rtol=RTOL, atol=ATOL)
            np.testing.assert_allclose(got["closed_dpp"], wants["dpp"], rtol=RTOL, atol=ATOL)
        # D_i = G(z) − G(z_−i), with G(z_−i) the objective with rover i's weight 0
        np.testing.assert_allclose(
            got["difference"], got["g_full"] - got["g_without"], rtol=RTOL, atol=ATOL
        )
        without = [ref.G_without(rs, i) for i in range(cfg.n)]
        np.testing.assert_allclose(got["g_without"], without, rtol=RTOL, atol=ATOL)
        # removing a rover never raises G, for any k
        assert np.all(got["difference"] >= -ATOL)
    assert not failures, "\n".join(failures)
    # the scenarios are not degenerate: every structure pays something in several of them
    for s in STRUCTURES:
        assert nonzero[s] >= 3, (s, nonzero[s])


def distinct_positions(rng: np.random.Generator, t: int, n: int) -> np.ndarray:
    cells = np.stack([rng.choice(97 * 97, n, replace=False) for _ in range(t)])
    return np.stack([cells // 97, cells % 97], -1) / 8.0


@pytest.mark.parametrize("cfg", [c for c in CONFIGS if c.k == 1], ids=str)
def test_difference_po_limits(cfg):
    """k = 1, r_s = ∞: D(PO) → P as r_c → 0 and → D as r_c → ∞ (and any r_c ≥ the diameter)."""
    for seed in range(12):
        rng = np.random.default_rng(1000 + seed)
        sc = make_scenario(cfg, seed)
        sc["positions"] = distinct_positions(rng, cfg.t, cfg.n)
        sc["r_s"] = INF
        small = evaluate(cfg, {**sc, "r_c": 0.0})
        np.testing.assert_allclose(small["difference_po"], small["local"], rtol=RTOL, atol=ATOL)
        for r_c in (INF, 20.0):  # 20 > the diagonal of the 12 × 12 square
            big = evaluate(cfg, {**sc, "r_c": r_c})
            np.testing.assert_allclose(
                big["difference_po"], big["difference"], rtol=RTOL, atol=ATOL
            )
        rs = reference(cfg, {**sc, "r_c": 0.0})
        np.testing.assert_allclose(ref.credit(rs, "difference_po"), ref.credit(rs, "local"))
        rs = reference(cfg, {**sc, "r_c": INF})
        np.testing.assert_allclose(ref.credit(rs, "difference_po"), ref.credit(rs, "difference"))


def test_po_differs_from_p_and_d_at_moderate_radius():
    """The limits above are not vacuous: at a moderate r_c D(PO) differs from both P and D."""
    cfg = CONFIGS[0]
    differs_p = differs_d = 0
    for seed in range(12):
        sc = make_scenario(cfg, seed)
        sc["r_c"], sc["r_s"], sc["r_obs"] = 3.0, INF, INF
        got = evaluate(cfg, sc)
        differs_p += not np.allclose(got["difference_po"], got["local"])
        differs_d += not np.allclose(got["difference_po"], got["difference"])
    assert differs_p > 0 and differs_d > 0


def test_coupling_needs_k_rovers_at_once():
    """Tight coupling counts rovers at one step: k rovers near a POI at different steps score 0."""
    cfg = CONFIGS[2]  # N = 4, k = 2
    positions = np.full((cfg.t, cfg.n, 2), 11.0)
    for t in range(3):
        positions[t, t] = [5.0, 5.0]  # one rover near the POI per step
    alive = np.ones((cfg.t, cfg.n), bool)
    alive[:, 3] = False
    positions[:, 3] = [5.0, 5.5]  # a dead rover sitting on the POI never helps
    values = np.zeros(cfg.m)
    values[0] = 3.0
    sc = {
        "positions": positions,
        "alive": alive,
        "pois": np.full((cfg.m, 2), [5.0, 5.5]),
        "values": values,
        "r_obs": 2.0,
        "r_c": INF,
        "r_s": INF,
    }
    got = evaluate(cfg, sc)
    np.testing.assert_allclose(got["global"], 0.0)
    np.testing.assert_allclose(got["difference"], 0.0)
    np.testing.assert_allclose(got["local"], [3.0, 3.0, 3.0, 0.0])  # k as 1, δ = δ_min² = 1
    # D++: one copy of a rover that is alone near the POI completes the pair → 3 > D = 0
    np.testing.assert_allclose(got["dpp"], [3.0, 3.0, 3.0, 0.0])
    positions[1, 0] = [5.0, 6.0]  # now two rovers at step 2 (both δ = max(0.25, 1) = 1)
    got = evaluate(cfg, {**sc, "positions": positions})
    np.testing.assert_allclose(got["global"], 3.0)
    np.testing.assert_allclose(got["difference"], [3.0, 3.0, 0.0, 0.0])


# -- per-step rewards from a real rollout -------------------------------------------------
ROLLOUT_CASES = {
    "paper-fig4": {"max_steps": 6, "communication_radius": 3.0, "failure_prob": 0.3},
    "coupled": {
        "max_steps": 8,
        "observation_radius": 10.0,
        "communication_radius": 6.0,
        "poi_sensing_radius": 7.0,
        "start_radius": 8.0,
        "failure_prob": 0.3,
    },
}


@cache
def rollout_fn(preset: str, structure: str):
    """A jitted rollout with ``step_env`` and fixed actions, plus the recorded episode's credit.

    Returns the per-step records, the episodic credit of the recorded trajectory and the
    running counterfactual values ``(T, C)`` (the objective over steps 1..t, obtained by
    marking every rover dead after step t).
    """
    env, params = make_rover(preset, reward=structure, **ROLLOUT_CASES[preset])
    n, t = env.num_agents, env.max_steps
    weights, viewer, local = counterfactuals(structure, n)

    def values_of(summary):
        w = jnp.asarray(weights)
        if structure == "difference_po":
            return jax.vmap(lambda w, v: env.objective(summary, w, env.participation(summary, v)))(
                w, jnp.asarray(viewer)
            )
        if local.all():
            return jax.vmap(lambda w: env.local_objective(summary, w))(w)
        return jax.vmap(lambda w: env.objective(summary, w))(w)

    @jax.jit
    def run(key, actions):
        state, _ = env.reset(key, params)

        def body(state, inp):
            step, a = inp
            state, ts = env.step_env(jax.random.fold_in(key, step), state, a, params)
            info = ts.info
            out = (
                state.positions,
                state.alive,
                ts.reward,
                info.credit,
                info.objective,
                info.pois_observed,
            )
            return state, out

        final, out = jax.lax.scan(body, state, (jnp.arange(t), actions))
        positions, alive = out[0], out[1]
        summary = env.summary(positions, alive, final.poi_positions, final.poi_values, params)
        episodic = credit.episodic_credit(
            structure, env.objective, summary, n, env.participation, env.local_objective
        )

        def running(s):
            prefix = alive & (jnp.arange(t) <= s)[:, None]
            return values_of(
                env.summary(positions, prefix, final.poi_positions, final.poi_values, params)
            )

        return final, out, episodic, jax.vmap(running)(jnp.arange(t))

    return env, params, run


@pytest.mark.parametrize("preset", list(ROLLOUT_CASES))
@pytest.mark.parametrize("structure", STRUCTURES)
def test_rollout_rewards_telescope_to_episodic_credit(preset, structure):
    env, params, run = rollout_fn(preset, structure)
    n, t = env.num_agents, env.max_steps
    some_failed = False
    for seed in range(2):
        rng = np.random.default_rng(seed)
        actions = jnp.asarray(rng.uniform(-1.5, 1.5, (t, n, 2)), jnp.float32)
        final, out, episodic, running = run(jax.random.PRNGKey(seed), actions)
        positions, alive, reward, info_credit, objective, observed = (np.asarray(x) for x in out)
        episodic = np.asarray(episodic)
        # Σ_t r_t = the episodic credit of the recorded trajectory = info.credit at the end
        np.testing.assert_allclose(reward.sum(0), episodic, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(info_credit[-1], episodic, rtol=RTOL, atol=ATOL)
        # the credit layer's per-step form from running values gives the same rewards
        from_running = credit.per_step_from_running(structure, running, n)
        np.testing.assert_allclose(np.asarray(from_running), reward, rtol=RTOL, atol=ATOL)
        # every step against the reference's running objective
        rs = ref.Scenario(
            positions,
            alive,
            np.asarray(final.poi_positions),
            np.asarray(final.poi_values),
            coupling=env.coupling,
            r_obs=float(params.observation_radius),
            r_c=float(params.communication_radius),
            r_s=float(params.poi_sensing_radius),
        )
        np.testing.assert_allclose(
            reward, ref.per_step_rewards(rs, structure), rtol=RTOL, atol=ATOL
        )
        g_running = [ref.G(rs.prefix(s + 1)) for s in range(t)]
        np.testing.assert_allclose(objective, g_running, rtol=RTOL, atol=ATOL)
        # pois_observed: POIs with a non-zero value in the episode so far
        m = len(rs.poi_values)
        for s in (t // 2, t - 1):
            per_poi = [
                ref.team_value(
                    rs.prefix(s + 1),
                    rs.prefix(s + 1).entries(),
                    targets=np.eye(m, dtype=bool)[j][None].repeat(s + 1, 0),
                )
                for j in range(m)
            ]
            assert observed[s] == sum(v > 0 for v in per_poi)
        some_failed |= not alive.all()
        if seed == 0:
            assert np.abs(episodic).max() > 0, "degenerate rollout: nobody scored"
    assert some_failed, "failure_prob 0.3 left every rover alive in both rollouts"


@pytest.mark.parametrize("structure", STRUCTURES)
def test_per_step_from_running_telescopes(structure):
    n = 4
    weights, _, _ = counterfactuals(structure, n)
    rng = np.random.default_rng(7)
    running = jnp.asarray(np.maximum.accumulate(rng.uniform(0, 5, (6, len(weights))), 0))
    rewards = np.asarray(credit.per_step_from_running(structure, running, n))
    assert rewards.shape == (6, n)
    cumulative = np.cumsum(rewards, 0)
    for t in range(6):
        want = np.asarray(credit_from_values(structure, running[t], n))
        np.testing.assert_allclose(cumulative[t], want, rtol=1e-5, atol=1e-5)
    first = np.asarray(credit_from_values(structure, running[0], n))
    np.testing.assert_allclose(rewards[0], first, rtol=1e-6)


def test_credit_from_values_layout():
    """Values ordered as ``counterfactuals`` lists them give the documented formulas."""
    n = 3
    weights, viewer, local = counterfactuals("dpp", n)
    assert weights.shape == (1 + n + n * (n - 1), n)
    np.testing.assert_array_equal(weights[0], [1, 1, 1])
    np.testing.assert_array_equal(weights[1:4], 1 - np.eye(n))
    np.testing.assert_array_equal(weights[4:6], [[2, 1, 1], [3, 1, 1]])
    assert (viewer == -1).all() and not local.any()
    # G = 10, G(z_−i) = 10, 7, 4 → D = 0, 3, 6; rover 0: G + 1 copy = 16, + 2 copies = 22
    vals = jnp.asarray([10.0, 10.0, 7.0, 4.0, 16.0, 22.0, 10.0, 10.0, 11.0, 30.0])
    np.testing.assert_allclose(np.asarray(credit_from_values("difference", vals[:4], n)), [0, 3, 6])
    # D++_0 = (6, 6) > 0 → 6; D++_1 = (0, 0) ≤ 3 → 3; D++_2 = (1, 10) → top 10 > 6, first > 6 is n=2
    np.testing.assert_allclose(np.asarray(credit_from_values("dpp", vals, n)), [6, 3, 10])
    w_po, v_po, _ = counterfactuals("difference_po", n)
    np.testing.assert_array_equal(v_po, [0, 1, 2, 0, 1, 2])
    np.testing.assert_array_equal(w_po[3:], 1 - np.eye(n))
    po = jnp.asarray([5.0, 6.0, 7.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(np.asarray(credit_from_values("difference_po", po, n)), [4, 4, 4])


def test_dpp_select_rule():
    d = jnp.asarray([1.0, 1.0, 1.0, 2.0])
    plus = jnp.asarray(
        [
            [0.5, 0.8, 0.9],  # top ≤ d → d
            [0.5, 3.0, 1.5],  # first exceeding d is n = 2
            [4.0, 2.0, 1.0],  # top = d exactly → d (not 4)
            [1.0, 2.5, 2.1],  # first exceeding is n = 2 (n = 3 also exceeds)
        ]
    )
    np.testing.assert_allclose(np.asarray(credit.dpp_select(d, plus)), [1.0, 3.0, 1.0, 2.5])


def test_check_structure_rejects_unknown():
    with pytest.raises(ValueError, match="'gee'"):
        credit.check_structure("gee")
    with pytest.raises(ValueError, match="difference_po"):
        credit.counterfactuals("nope", 3)


@pytest.mark.parametrize(("n", "m", "k"), [(2, 3, 1), (3, 4, 2), (4, 3, 3), (5, 4, 2), (5, 2, 5)])
def test_closed_form_copies_equal_the_weighted_evaluation(n, m, k):
    """Rover i with n extra copies, per step: order statistics vs the weighted objective, on
    random distances with exact ties, ineligible rovers and POIs below k observers."""
    rng = np.random.default_rng(100 * n + 10 * m + k)

    @jax.jit
    def both(delta, eligible, values):
        full, _, _ = closed_form_step_values(delta, eligible, values, k)
        closed = closed_form_copies_values(delta, eligible, values, k, full)
        rows = np.eye(n, dtype=np.int32)
        generic = jnp.stack(
            [
                jnp.stack(
                    [
                        weighted_step_values(
                            delta, eligible, values, jnp.asarray(1 + extra * rows[i]), k
                        )
                        for extra in range(1, n)
                    ]
                )
                for i in range(n)
            ]
        )
        return closed, generic, full

    helped = 0
    for trial in range(20):
        # small integers: many exact ties, every sum exact in float32
        delta = rng.integers(1, 6, (m, n)).astype(np.float32)
        eligible = rng.random((m, n)) > (0.2 if trial % 2 else 0.5)
        values = rng.integers(1, 9, m).astype(np.float32)
        closed, generic, full = both(jnp.asarray(delta), jnp.asarray(eligible), jnp.asarray(values))
        assert closed.shape == (n, n - 1, m)
        np.testing.assert_allclose(np.asarray(closed), np.asarray(generic), rtol=1e-6, atol=1e-6)
        helped += int(np.any(np.asarray(closed) > np.asarray(full)[None, None, :] + 1e-6))
        # copies never lower a POI's value; with k = 1 they never raise it
        assert np.all(np.asarray(closed) >= np.asarray(full)[None, None, :])
        if k == 1:
            assert np.array_equal(
                np.asarray(closed), np.broadcast_to(np.asarray(full), (n, n - 1, m))
            )
    if k > 1:
        assert helped >= 5  # the copies matter in many trials: the comparison is not vacuous


def test_closed_form_copies_hand_worked():
    """One POI of value 6, k = 3, δ = (1, 2, 4) with rover 2 not eligible: the team alone has
    two observers (value 0). Rover 0 + 1 copy: δ's 1, 1, 2 → 6·3/4 = 4.5; + 2 copies: 1, 1, 1 →
    6; rover 1 + 1 copy: 1, 2, 2 → 6·3/5 = 3.6, + 2: 2, 2, 1 → 3.6 (the best 3 of 1, 2, 2, 2);
    rover 2 (not eligible): 0."""
    delta = jnp.asarray([[1.0, 2.0, 4.0]])
    eligible = jnp.asarray([[True, True, False]])
    values = jnp.asarray([6.0])
    full, _, _ = closed_form_step_values(delta, eligible, values, 3)
    got = closed_form_copies_values(delta, eligible, values, 3, full)
    np.testing.assert_allclose(np.asarray(full), [0.0])
    np.testing.assert_allclose(np.asarray(got)[:, :, 0], [[4.5, 6.0], [3.6, 3.6], [0.0, 0.0]])

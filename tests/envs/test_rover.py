"""The rover environment: sensors, motion, faults, presets, conformance, baselines, rendering."""

from __future__ import annotations

import math
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reference_rover as ref
from spacemarl.core import check_env
from spacemarl.credit.structures import REWARD_STRUCTURES, counterfactuals
from spacemarl.envs.rover import (
    RoverEnv,
    RoverState,
    heuristic_policy,
    make_rover,
    random_policy,
)
from spacemarl.envs.rover.presets import paper_fig4_layout

INF = math.inf


def state_of(env, positions, headings, pois, values, alive=None) -> RoverState:
    """A hand-built state (only poses, alive flags and POIs matter for sensing and motion)."""
    positions = jnp.asarray(positions, jnp.float32)
    n, m = positions.shape[0], len(values)
    weights, _, _ = counterfactuals(env.reward, n)
    return RoverState(
        positions=positions,
        headings=jnp.asarray(headings, jnp.float32),
        alive=jnp.ones((n,), bool) if alive is None else jnp.asarray(alive),
        fail_step=jnp.full((n,), env.max_steps + 1, jnp.int32),
        poi_positions=jnp.asarray(pois, jnp.float32),
        poi_values=jnp.asarray(values, jnp.float32),
        best_objective=jnp.zeros((m,), jnp.float32),
        best=jnp.zeros((len(weights), m), jnp.float32),
        credit=jnp.zeros((n,), jnp.float32),
        time=jnp.int32(0),
    )


@cache
def sensing(metric: str = "squared", n: int = 2, m: int = 2):
    env = RoverEnv(n_rovers=n, n_pois=m, max_steps=5, reward="global", distance_metric=metric)
    return env, jax.jit(env.sense)


def params_for(env, **fields):
    m = env.n_pois
    base = {"poi_positions": np.ones((m, 2)), "poi_values": np.ones(m)}
    return env.make_params(**{**base, **fields})


# -- sensors --------------------------------------------------------------------------------
HAND_POIS = [[12.0, 10.0], [8.0, 10.0]]  # value 2 straight ahead of rover 0, value 3 behind
HAND_VALUES = [2.0, 3.0]
HAND_ROVERS = [[10.0, 10.0], [10.0, 13.0]]  # rover 1 straight to rover 0's left


def hand_reading(metric="squared", headings=(0.0, 0.0), **fields):
    env, sense = sensing(metric)
    state = state_of(env, HAND_ROVERS, headings, HAND_POIS, HAND_VALUES)
    return np.asarray(sense(state, params_for(env, **fields)))


def test_sensor_hand_worked():
    obs = hand_reading()
    # rover 0 (heading 0): POI of value 2 at distance 2 ahead → δ = 4, reading 0.5 in quadrant 0;
    # POI of value 3 straight behind → quadrant 2, 3/4; rover 1 straight left → quadrant 1, 1/9
    np.testing.assert_allclose(obs[0], [0, 1 / 9, 0, 0, 0.5, 0, 0.75, 0], rtol=1e-6)
    # rover 1 (heading 0): rover 0 straight right → quadrant 3; POIs at (±2, −3): δ = 13
    np.testing.assert_allclose(obs[1], [0, 0, 0, 1 / 9, 0, 0, 3 / 13, 2 / 13], rtol=1e-6)


def test_sensor_linear_metric_and_delta_min():
    obs = hand_reading("linear")
    np.testing.assert_allclose(obs[0], [0, 1 / 3, 0, 0, 1.0, 0, 1.5, 0], rtol=1e-6)
    obs = hand_reading(delta_min=3.0)  # δ = max(d², 9): everything within 3 reads V/9
    np.testing.assert_allclose(obs[0], [0, 1 / 9, 0, 0, 2 / 9, 0, 3 / 9, 0], rtol=1e-6)
    obs = hand_reading("linear", delta_min=2.5)
    np.testing.assert_allclose(obs[0], [0, 1 / 3, 0, 0, 2 / 2.5, 0, 3 / 2.5, 0], rtol=1e-6)


def test_sensor_radii_edges():
    # r_c exactly the rover distance (3) still senses it; just below does not
    assert hand_reading(communication_radius=3.0)[0, 1] == pytest.approx(1 / 9)
    assert hand_reading(communication_radius=2.875)[0, :4].sum() == 0.0
    assert hand_reading(communication_radius=0.0)[:, :4].sum() == 0.0
    # r_s = 2: both POIs exactly at distance 2 from rover 0 count, rover 1's (√13 away) do not
    obs = hand_reading(poi_sensing_radius=2.0)
    np.testing.assert_allclose(obs[0, 4:], [0.5, 0, 0.75, 0], rtol=1e-6)
    np.testing.assert_allclose(obs[1, 4:], 0.0)
    assert hand_reading(poi_sensing_radius=1.875)[:, 4:].sum() == 0.0


def test_sensor_quadrant_boundaries():
    """SPEC's rule on the axes: ahead → 0, left → 1, behind → 2, right → 3; on the rover → none."""
    env, sense = sensing("squared", 1, 5)
    pois = [[12.0, 10.0], [10.0, 12.0], [8.0, 10.0], [10.0, 8.0], [10.0, 10.0]]
    values = [1.0, 2.0, 4.0, 8.0, 16.0]
    obs = np.asarray(sense(state_of(env, [[10.0, 10.0]], [0.0], pois, values), params_for(env)))
    # each axis point at distance 2 (δ = 4); the POI on the rover belongs to no quadrant
    np.testing.assert_allclose(obs[0], [0, 0, 0, 0, 1 / 4, 2 / 4, 4 / 4, 8 / 4], rtol=1e-6)


def test_sensor_rotates_with_heading():
    """Heading π/2 (facing +y): diagonal points land in the body-frame quadrants."""
    env, sense = sensing("squared", 1, 4)
    pois = [[9.0, 11.0], [9.0, 9.0], [11.0, 9.0], [11.0, 11.0]]  # front-left, back-left, …
    values = [1.0, 2.0, 4.0, 8.0]
    state = state_of(env, [[10.0, 10.0]], [math.pi / 2], pois, values)
    obs = np.asarray(sense(state, params_for(env)))
    np.testing.assert_allclose(obs[0, 4:], [1 / 2, 2 / 2, 4 / 2, 8 / 2], rtol=1e-5)
    # heading π: the point ahead is (8, 10) (diagonals avoid float round-off on the axes)
    state = state_of(env, [[10.0, 10.0]], [math.pi], pois, values)
    obs = np.asarray(sense(state, params_for(env)))
    np.testing.assert_allclose(obs[0, 4:], [2 / 2, 4 / 2, 8 / 2, 1 / 2], rtol=1e-5)


def test_sensor_ignores_dead_rovers():
    env, sense = sensing()
    state = state_of(env, HAND_ROVERS, [0.0, 0.0], HAND_POIS, HAND_VALUES, alive=[True, False])
    obs = np.asarray(sense(state, params_for(env)))
    assert obs[0, :4].sum() == 0.0  # the dead rover 1 is not sensed
    np.testing.assert_allclose(obs[0, 4:], [0.5, 0, 0.75, 0], rtol=1e-6)


def test_more_sectors_split_the_turn_counter_clockwise():
    env = RoverEnv(n_rovers=1, n_pois=8, max_steps=5, reward="global", n_sectors=8)
    assert env.observation_spec(params_for(env)).shape == (16,)
    angles = np.deg2rad(22.5 + 45.0 * np.arange(8)) + 0.4  # heading 0.4: body-frame angles
    pois = 10.0 + 2.0 * np.stack([np.cos(angles), np.sin(angles)], -1)
    values = 2.0 ** np.arange(8)
    state = state_of(env, [[10.0, 10.0]], [0.4], pois, values)
    obs = np.asarray(jax.jit(env.sense)(state, params_for(env)))
    np.testing.assert_allclose(obs[0, 8:], values / 4.0, rtol=1e-5)
    np.testing.assert_allclose(obs[0, :8], 0.0)


@pytest.mark.parametrize("metric", ["squared", "linear"])
def test_sensor_matches_reference(metric):
    n, m = 5, 4
    env, sense = sensing(metric, n, m)
    rng = np.random.default_rng(11)
    for trial in range(20):
        pos = rng.uniform(0, 10, (n, 2))
        heads = rng.uniform(-math.pi, math.pi, n)
        alive = rng.random(n) > 0.2
        pois = rng.uniform(0, 10, (m, 2))
        values = rng.uniform(0.5, 5, m)
        r_c = (INF, 4.0, 2.0)[trial % 3]
        r_s = (INF, 5.0)[trial % 2]
        dmin = (1.0, 0.5)[trial % 2]
        params = params_for(env, communication_radius=r_c, poi_sensing_radius=r_s, delta_min=dmin)
        got = np.asarray(sense(state_of(env, pos, heads, pois, values, alive), params))
        f32 = lambda x: np.asarray(x, np.float32).astype(np.float64)  # noqa: E731
        want = ref.sense(
            f32(pos),
            f32(heads),
            alive,
            f32(pois),
            f32(values),
            r_c=r_c,
            r_s=r_s,
            metric=metric,
            delta_min=dmin,
        )
        np.testing.assert_allclose(got[alive], want[alive], rtol=1e-4, atol=1e-6)


# -- motion ---------------------------------------------------------------------------------
@cache
def mover(n: int = 1, bounded: bool = True):
    env = RoverEnv(n_rovers=n, n_pois=1, max_steps=5, reward="global", bounded=bounded)
    return env, jax.jit(env.move)


def move_one(pos, heading, action, alive=True, bounded=True, **fields):
    env, move = mover(1, bounded)
    p, h = move(
        jnp.asarray([pos], jnp.float32),
        jnp.asarray([heading], jnp.float32),
        jnp.asarray([action], jnp.float32),
        jnp.asarray([alive]),
        params_for(env, **fields),
    )
    return np.asarray(p[0], np.float64), float(h[0])


def test_motion_forward_along_heading():
    p, h = move_one([10.0, 10.0], math.pi / 2, [0.0, 1.0], step_scale=0.5)
    np.testing.assert_allclose(p, [10.0, 10.5], atol=1e-6)
    assert h == pytest.approx(math.pi / 2, abs=1e-6)
    p, h = move_one([10.0, 10.0], 0.0, [0.0, -1.0])  # backwards: heading flips to face it
    np.testing.assert_allclose(p, [9.0, 10.0], atol=1e-6)
    assert abs(h) == pytest.approx(math.pi, abs=1e-6)


def test_motion_lateral_turns():
    p, h = move_one([10.0, 10.0], 0.0, [1.0, 0.0])  # dx > 0 moves left and turns left
    np.testing.assert_allclose(p, [10.0, 11.0], atol=1e-6)
    assert h == pytest.approx(math.pi / 2, abs=1e-6)
    p, h = move_one([10.0, 10.0], 0.0, [-1.0, 0.0])
    np.testing.assert_allclose(p, [10.0, 9.0], atol=1e-6)
    assert h == pytest.approx(-math.pi / 2, abs=1e-6)
    p, h = move_one([10.0, 10.0], 0.0, [1.0, 1.0])
    np.testing.assert_allclose(p, [11.0, 11.0], atol=1e-6)
    assert h == pytest.approx(math.pi / 4, abs=1e-6)


def test_motion_clips_actions_and_walls():
    p, h = move_one([10.0, 10.0], 0.0, [3.0, -7.0])  # clipped to (1, −1): back-left
    np.testing.assert_allclose(p, [9.0, 11.0], atol=1e-6)
    assert h == pytest.approx(3 * math.pi / 4, abs=1e-6)
    p, h = move_one([39.5, 20.0], 0.0, [0.0, 1.0])
    np.testing.assert_allclose(p, [40.0, 20.0], atol=1e-6)
    assert h == pytest.approx(0.0, abs=1e-6)
    # heading π, forward 1 and lateral −1 → world displacement (−1, +1): x clipped at the wall
    p, _ = move_one([0.25, 0.5], math.pi, [-1.0, 1.0])
    np.testing.assert_allclose(p, [0.0, 1.5], atol=1e-6)
    p, _ = move_one([39.5, 20.0], 0.0, [0.0, 1.0], bounded=False)
    np.testing.assert_allclose(p, [40.5, 20.0], atol=1e-6)
    p, _ = move_one([30.0, 29.5], math.pi / 2, [0.0, 1.0], world_height=30.0)
    np.testing.assert_allclose(p, [30.0, 30.0], atol=1e-6)


def test_motion_zero_action_and_dead_rover_keep_pose():
    p, h = move_one([10.0, 10.0], 0.3, [0.0, 0.0])
    np.testing.assert_allclose(p, [10.0, 10.0])
    assert h == pytest.approx(0.3, abs=1e-7)
    p, h = move_one([10.0, 10.0], 0.3, [1.0, 1.0], alive=False)
    np.testing.assert_allclose(p, [10.0, 10.0])
    assert h == pytest.approx(0.3, abs=1e-7)


@pytest.mark.parametrize("bounded", [True, False])
def test_motion_matches_reference(bounded):
    n = 6
    env, move = mover(n, bounded)
    rng = np.random.default_rng(5)
    for _ in range(10):
        pos = rng.uniform(-1, 41, (n, 2)).astype(np.float32)
        heads = rng.uniform(-math.pi, math.pi, n).astype(np.float32)
        acts = rng.uniform(-1.6, 1.6, (n, 2)).astype(np.float32)
        acts[0] = 0.0
        alive = rng.random(n) > 0.2
        scale = float(rng.uniform(0.5, 3.0))
        p, h = move(
            jnp.asarray(pos),
            jnp.asarray(heads),
            jnp.asarray(acts),
            jnp.asarray(alive),
            params_for(env, step_scale=scale),
        )
        for i in range(n):
            wp, wh = ref.move(
                pos[i],
                float(heads[i]),
                acts[i],
                step_scale=scale,
                bounded=bounded,
                alive=bool(alive[i]),
            )
            np.testing.assert_allclose(np.asarray(p[i]), wp, atol=1e-4)
            np.testing.assert_allclose(
                [math.cos(h[i]), math.sin(h[i])], [math.cos(wh), math.sin(wh)], atol=1e-5
            )


# -- rollouts with faults, determinism, batching --------------------------------------------
T_SHORT = 6


@cache
def short_env():
    env, params = make_rover("paper-fig4", max_steps=T_SHORT)

    def rollout(params, key, actions):
        state, first = env.reset(key, params)

        def body(state, inp):
            step, a = inp
            state, ts = env.step_env(jax.random.fold_in(key, step), state, a, params)
            return state, (state, ts)

        _, (states, steps) = jax.lax.scan(body, state, (jnp.arange(T_SHORT), actions))
        return state, first, states, steps

    return env, params, rollout, jax.jit(rollout)


def fixed_actions(seed=0, n=8):
    return jnp.asarray(np.random.default_rng(seed).uniform(-1, 1, (T_SHORT, n, 2)), jnp.float32)


def with_fields(**fields):
    return make_rover("paper-fig4", max_steps=T_SHORT, **fields)[1]


def test_dead_at_start_everything_stops():
    _, _, _, run = short_env()
    start, first, states, steps = run(
        with_fields(dead_at_start_prob=1.0), jax.random.PRNGKey(1), fixed_actions()
    )
    assert not np.asarray(first.alive).any()
    assert not np.asarray(states.alive).any()
    np.testing.assert_array_equal(np.asarray(first.obs), 0.0)
    np.testing.assert_array_equal(np.asarray(steps.obs), 0.0)
    moved = np.asarray(states.positions) - np.asarray(start.positions)[None]
    np.testing.assert_array_equal(moved, 0.0)
    np.testing.assert_array_equal(
        np.asarray(states.headings), np.asarray(start.headings)[None].repeat(T_SHORT, 0)
    )
    np.testing.assert_array_equal(np.asarray(steps.info.objective), 0.0)
    np.testing.assert_array_equal(np.asarray(steps.reward), 0.0)
    np.testing.assert_array_equal(np.asarray(steps.info.credit), 0.0)


def test_sensor_dropout_and_noise():
    _, params, _, run = short_env()
    key, actions = jax.random.PRNGKey(2), fixed_actions(1)
    _, _, _, clean = run(params, key, actions)
    assert np.asarray(clean.obs).max() > 0
    _, first_d, states, dropped = run(with_fields(sensor_dropout=1.0), key, actions)
    assert np.asarray(states.alive).all()
    np.testing.assert_array_equal(np.asarray(first_d.obs), 0.0)
    np.testing.assert_array_equal(np.asarray(dropped.obs), 0.0)
    # dropout changes only what is sensed: the objective is the same
    np.testing.assert_allclose(np.asarray(dropped.info.objective), np.asarray(clean.info.objective))
    _, _, _, half = run(with_fields(sensor_dropout=0.5), key, actions)
    readings = np.asarray(clean.obs) > 0  # same positions: dropout does not change the dynamics
    kept = np.asarray(half.obs)[readings] > 0
    assert 0.35 < kept.mean() < 0.65
    np.testing.assert_array_equal(np.asarray(half.obs)[~readings], 0.0)
    np.testing.assert_allclose(
        np.asarray(half.obs)[readings][kept], np.asarray(clean.obs)[readings][kept]
    )
    _, _, _, noisy = run(with_fields(observation_noise=0.5), key, actions)
    noisy_obs = np.asarray(noisy.obs)
    assert noisy_obs.min() >= 0.0
    assert np.abs(noisy_obs - np.asarray(clean.obs)).mean() > 0.05


def test_failure_prob_one_kills_every_rover_at_its_step():
    _, _, _, run = short_env()
    start, first, states, steps = run(
        with_fields(failure_prob=1.0), jax.random.PRNGKey(3), fixed_actions(2)
    )
    fail = np.asarray(start.fail_step)
    assert ((fail >= 1) & (fail <= T_SHORT)).all()
    assert np.asarray(first.alive).all()  # failing later, not dead at the start
    alive = np.asarray(states.alive)
    t = np.arange(1, T_SHORT + 1)[:, None]
    np.testing.assert_array_equal(alive, t < fail[None, :])
    pos = np.concatenate([np.asarray(start.positions)[None], np.asarray(states.positions)])
    for s in range(T_SHORT):
        frozen = ~alive[s]
        np.testing.assert_array_equal(pos[s + 1][frozen], pos[s][frozen])
        assert np.all(np.any(pos[s + 1][~frozen] != pos[s][~frozen], axis=-1))
    np.testing.assert_array_equal(np.asarray(steps.obs)[~alive], 0.0)
    # no failures with failure_prob 0: fail_step is T + 1
    start, _, states, _ = run(
        with_fields(failure_prob=0.0), jax.random.PRNGKey(3), fixed_actions(2)
    )
    np.testing.assert_array_equal(np.asarray(start.fail_step), T_SHORT + 1)
    assert np.asarray(states.alive).all()


def test_failure_prob_half_fails_about_half():
    _, _, _, run = short_env()
    params = with_fields(failure_prob=0.5)
    keys = jax.random.split(jax.random.PRNGKey(4), 16)
    fails = [np.asarray(run(params, k, fixed_actions())[0].fail_step) <= T_SHORT for k in keys]
    assert 0.3 < np.mean(fails) < 0.7


def test_same_key_same_result_and_keys_differ():
    _, params, _, run = short_env()
    a = run(params, jax.random.PRNGKey(5), fixed_actions())
    b = run(params, jax.random.PRNGKey(5), fixed_actions())
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    c = run(params, jax.random.PRNGKey(6), fixed_actions())
    assert not np.allclose(np.asarray(a[0].positions), np.asarray(c[0].positions))


def test_batched_equals_unbatched():
    _, params, rollout, run = short_env()
    keys = jax.random.split(jax.random.PRNGKey(7), 3)
    actions = jnp.stack([fixed_actions(s) for s in range(3)])
    batched = jax.jit(jax.vmap(rollout, in_axes=(None, 0, 0)))(params, keys, actions)
    for b in range(3):
        one = run(params, keys[b], actions[b])
        for x, y in zip(
            jax.tree_util.tree_leaves(batched), jax.tree_util.tree_leaves(one), strict=True
        ):
            np.testing.assert_allclose(np.asarray(x)[b], np.asarray(y), rtol=1e-5, atol=1e-5)


def test_jit_equals_eager_rollout():
    env, params, _, run = short_env()
    key, actions = jax.random.PRNGKey(8), fixed_actions(3)
    _, _, states, steps = run(params, key, actions)
    state, _ = env.reset(key, params)
    for s in range(3):  # a few eager steps (each eager op compiles once)
        state, ts = env.step_env(jax.random.fold_in(key, s), state, actions[s], params)
        np.testing.assert_allclose(
            np.asarray(state.positions), np.asarray(states.positions[s]), rtol=1e-5, atol=1e-5
        )
        np.testing.assert_allclose(
            np.asarray(ts.obs), np.asarray(steps.obs[s]), rtol=1e-5, atol=1e-6
        )
        np.testing.assert_allclose(
            np.asarray(ts.reward), np.asarray(steps.reward[s]), rtol=1e-5, atol=1e-6
        )


def test_global_state_layout():
    env, params, _, run = short_env()
    start, *_ = run(params, jax.random.PRNGKey(9), fixed_actions())
    gs = np.asarray(env.global_state(start, params))
    n, m = env.num_agents, env.n_pois
    assert gs.shape == (n, 5 + 5 * n + 3 * m)
    pos = np.asarray(start.positions) / 40.0
    np.testing.assert_allclose(gs[:, :2], pos, rtol=1e-6)
    np.testing.assert_allclose(gs[:, 2], np.cos(np.asarray(start.headings)), atol=1e-6)
    np.testing.assert_allclose(gs[:, 4], 1.0)
    np.testing.assert_allclose(gs[0, 5:], gs[1, 5:])  # the shared part is the same for all


# -- presets ---------------------------------------------------------------------------------
def test_paper_fig4_preset():
    env, params = make_rover("paper-fig4")
    assert env.num_agents == 8 and env.n_pois == 13 and env.max_steps == 40
    assert env.coupling == 1 and env.poi_layout == "fixed" and env.distance_metric == "squared"
    pos, val = np.asarray(params.poi_positions), np.asarray(params.poi_values)
    assert pos.shape == (13, 2)
    small, big = val == 1.0, val == 10.0
    assert small.sum() == 12 and big.sum() == 1
    assert (pos[small, 0] <= 40 / 3).all() and (pos[big, 0] >= 80 / 3).all()
    assert ((pos >= 0) & (pos <= 40)).all()
    assert float(params.world_width) == float(params.world_height) == 40.0
    assert float(params.step_scale) == 1.0 and float(params.start_radius) == 2.0
    assert (float(params.start_x), float(params.start_y)) == (20.0, 20.0)
    for r in ("observation_radius", "communication_radius", "poi_sensing_radius"):
        assert math.isinf(float(getattr(params, r))), r
    # drawn once from the preset's seed: the same layout every time
    np.testing.assert_array_equal(pos, paper_fig4_layout()[0])
    np.testing.assert_array_equal(pos, np.asarray(make_rover("paper-fig4")[1].poi_positions))


def test_coupled_and_random_presets():
    env, params = make_rover("coupled")
    assert (env.num_agents, env.n_pois, env.coupling, env.max_steps) == (9, 6, 3, 30)
    assert float(params.observation_radius) == 4.0
    assert float(params.world_width) == float(params.world_height) == 30.0
    assert (
        (np.asarray(params.poi_positions) >= 0) & (np.asarray(params.poi_positions) <= 30)
    ).all()
    env, params = make_rover("random")
    assert env.poi_layout == "random"
    assert (float(params.poi_value_low), float(params.poi_value_high)) == (1.0, 10.0)


def test_reset_start_disc_and_random_layout():
    env, params = make_rover("random")
    reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    states, ts = reset(jax.random.split(jax.random.PRNGKey(0), 4), params)
    pos = np.asarray(states.positions)
    assert np.all(np.linalg.norm(pos - 20.0, axis=-1) <= 2.0 + 1e-5)
    heads = np.asarray(states.headings)
    assert np.all(np.abs(heads) <= math.pi) and heads.std() > 0.5
    pois, vals = np.asarray(states.poi_positions), np.asarray(states.poi_values)
    assert pois.shape == (4, 12, 2) and ((pois >= 0) & (pois <= 40)).all()
    assert ((vals >= 1) & (vals <= 10)).all()
    assert not np.allclose(pois[0], pois[1])  # redrawn each episode
    assert np.asarray(states.time).tolist() == [0, 0, 0, 0]
    np.testing.assert_array_equal(np.asarray(ts.reward), 0.0)
    assert np.asarray(ts.alive).all()


def test_make_rover_overrides_and_errors():
    env, params = make_rover("coupled", reward="dpp", observation_radius=6.0, n_rovers=5)
    assert env.reward == "dpp" and env.num_agents == 5 and float(params.observation_radius) == 6.0
    with pytest.raises(ValueError, match="unknown setting 'speed'"):
        make_rover("coupled", speed=2)
    with pytest.raises(ValueError, match="unknown preset 'nope'"):
        make_rover("nope")
    with pytest.raises(ValueError, match=r"poi_positions has shape \(13, 2\); expected \(5, 2\)"):
        make_rover("paper-fig4", n_pois=5)


# -- conformance ---------------------------------------------------------------------------
# every preset and every reward structure, at five check_env calls (each compiles a lot): the
# three presets as they are, and the two remaining structures on a shortened coupled preset
CHECK_CASES = [
    ("paper-fig4", {}),  # reward: difference (the default)
    ("random", {"reward": "global"}),
    ("coupled", {"reward": "dpp"}),
    ("coupled", {"reward": "local", "max_steps": 4, "failure_prob": 0.3}),
    ("coupled", {"reward": "difference_po", "max_steps": 4, "communication_radius": 8.0}),
]


def test_observation_is_flat():
    # sector densities are sums over rovers and POIs, not one row per entity
    env, params = make_rover("paper-fig4")
    assert env.observation_entities(params) is None


def test_check_cases_cover_every_preset_and_structure():
    from spacemarl.envs.rover import PRESETS

    assert {p for p, _ in CHECK_CASES} == set(PRESETS)
    assert {kw.get("reward", "difference") for _, kw in CHECK_CASES} == set(REWARD_STRUCTURES)


@pytest.mark.parametrize(("preset", "overrides"), CHECK_CASES, ids=lambda x: str(x))
def test_check_env(preset, overrides):
    env, params = make_rover(preset, **overrides)
    check_env(env, params, batch=2)


# -- baselines and rendering ----------------------------------------------------------------
def test_heuristic_beats_random_on_paper_fig4():
    env, params = make_rover("paper-fig4")

    def final_g(key, heuristic: bool):
        state, _ = env.reset(key, params)

        def body(state, k):
            a = heuristic_policy(env, state, params) if heuristic else random_policy(env, k)
            assert a.shape == (env.num_agents, 2)
            state, ts = env.step_env(k, state, a, params)
            return state, ts.info.objective

        _, g = jax.lax.scan(body, state, jax.random.split(key, env.max_steps))
        return g[-1]

    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    heuristic = np.asarray(jax.jit(jax.vmap(lambda k: final_g(k, True)))(keys))
    rand = np.asarray(jax.jit(jax.vmap(lambda k: final_g(k, False)))(keys))
    assert heuristic.mean() > rand.mean() + 5.0, (heuristic, rand)
    # the heuristic reaches the big POI (value 10 → at least 10 from it alone) on every key
    assert (heuristic > 10.0).all(), heuristic
    acts = np.asarray(random_policy(env, jax.random.PRNGKey(1)))
    assert acts.shape == (8, 2) and (np.abs(acts) <= 1).all() and acts.std() > 0.3


def test_heuristic_full_speed_then_stops_on_the_poi():
    env = RoverEnv(n_rovers=2, n_pois=1, max_steps=5, reward="global")
    params = params_for(env)
    state = state_of(env, [[10.0, 10.0], [2.0, 3.0]], [0.0, 1.0], [[10.3, 10.3]], [1.0])

    @jax.jit
    def act_and_move(state, params):
        a = heuristic_policy(env, state, params)
        return a, env.move(state.positions, state.headings, a, state.alive, params)

    a, (pos, _) = act_and_move(state, params)
    a, pos = np.asarray(a), np.asarray(pos)
    np.testing.assert_allclose(pos[0], [10.3, 10.3], atol=1e-5)  # arrives, no overshoot
    assert np.abs(a[1]).max() == pytest.approx(1.0)  # far away: a unit action
    towards = np.array([10.3, 10.3]) - np.array([2.0, 3.0])
    step = pos[1] - np.array([2.0, 3.0])
    assert np.linalg.norm(step) >= 1.0
    cross = towards[0] * step[1] - towards[1] * step[0]
    assert abs(cross) < 1e-4 * np.linalg.norm(towards)  # straight at it
    assert np.dot(towards, step) > 0


def test_render_rgb_frame():
    env, params, _, run = short_env()
    start, *_ = run(params, jax.random.PRNGKey(10), fixed_actions())
    frame = env.render(start, params)
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and min(frame.shape[:2]) > 50
    assert (frame.reshape(-1, 3) < 250).any(axis=-1).mean() > 0.01  # non-white pixels

"""Ship tracking (seed 004): hand-worked routing, footprints, coverage, tracks, observations,
faults, the calibration, policies, conformance and rendering."""

from __future__ import annotations

import dataclasses
from functools import cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers ship-tracking-v0)
from spacemarl.core import check_env, make, spec
from spacemarl.envs.ship_tracking import (
    DEFAULT_MAP,
    SCRIPTED_POLICIES,
    ShipTrackingEnv,
    ShipTrackingParams,
    ShipTrackingState,
    default_tracks,
    make_ship_tracking,
    parse_map,
    routing_table,
)
from spacemarl.envs.ship_tracking.calibrate import (
    CALIBRATION_SEED,
    ORACLE_FLOOR,
    RANDOM_BAND,
    SEED_RANDOM_COVERAGE,
    episode_coverage,
    mean_coverage,
)
from spacemarl.envs.ship_tracking.env import MINUS_X, MINUS_Y, PLUS_X, PLUS_Y, STAY
from spacemarl.envs.ship_tracking.maps import route, sea_distances

# a 4 × 3 strait: the only shortest sea path from R (0, 0) to P (3, 2) is
# (0, 0) → (1, 0) → (2, 1) → (3, 2): x must grow by one each move (3 moves for dx = 3), (1, 1)
# is land, and (2, 0) cannot reach (3, 2) in one move
STRAIT = ("R..#", "##.#", "...P")
STRAIT_PATH = [(0, 0), (1, 0), (2, 1), (3, 2)]
# an open sea with both ports on the west coast, for geometry tests
OPEN = ("#R" + "." * 16, "#P" + "." * 16, *(["." * 18] * 16))


@cache
def jitted(env: ShipTrackingEnv) -> tuple[Any, Any]:
    """``(reset, step_once)`` jitted once per environment object."""
    return jax.jit(env.reset), jax.jit(env.step_once)


def cells(env: ShipTrackingEnv, xy: list[tuple[int, int]]) -> list[int]:
    return [y * env.width + x for x, y in xy]


def fixed_constellation(env: ShipTrackingEnv, nadirs: list[tuple[int, int]], **fields: Any):
    """Parameters with satellites parked at ``nadirs`` (velocity 0)."""
    return env.make_params(
        track_start=np.array(nadirs, np.int32),
        track_velocity=np.zeros((len(nadirs), 2), np.int32),
        **fields,
    )


def with_ship(state: ShipTrackingState, env: ShipTrackingEnv, xy: tuple[int, int], target: int):
    return dataclasses.replace(
        state, ship=jnp.int32(xy[1] * env.width + xy[0]), target=jnp.int32(target)
    )


# -- maps and routing --------------------------------------------------------------------------
def test_default_map_is_18_by_18_with_the_red_port_first():
    ship_map = parse_map(DEFAULT_MAP)
    assert (ship_map.width, ship_map.height) == (18, 18)
    assert ship_map.ports.tolist() == [[4, 1], [15, 2], [10, 6], [2, 10], [13, 13], [3, 17]]
    assert ship_map.rows() == DEFAULT_MAP
    assert not ship_map.land[1, 4] and ship_map.land[1, 3]  # the red port is sea beside land


def test_shortest_path_between_two_ports_hand_worked():
    ship_map = parse_map(STRAIT)
    table = routing_table(ship_map)
    start, goal = ship_map.port_cells
    path = route(table, int(start), 1, int(goal))
    assert [(c % 4, c // 4) for c in path] == STRAIT_PATH
    back = route(table, int(goal), 0, int(start))
    assert [(c % 4, c // 4) for c in back] == STRAIT_PATH[::-1]
    # BFS distances by hand: (0, 2) → P is 3 along the bottom row; land is unreachable
    dist = sea_distances(ship_map, int(goal))
    assert dist[2 * 4 + 0] == 3 and dist[1 * 4 + 0] == -1


def test_default_route_is_a_shortest_8_neighbour_path():
    ship_map = parse_map(DEFAULT_MAP)
    table = routing_table(ship_map)
    cells_ = ship_map.port_cells
    path = route(table, int(cells_[1]), 5, int(cells_[5]))
    xy = np.array([(c % 18, c // 18) for c in path])
    steps = np.abs(np.diff(xy, axis=0))
    assert np.all(steps.max(axis=1) == 1)  # one 8-neighbour move per step
    assert not ship_map.land[xy[:, 1], xy[:, 0]].any()
    # (15, 2) → (3, 17): dy = 15 bounds the moves from below, and the sea allows it
    assert len(path) - 1 == 15 == sea_distances(ship_map, int(cells_[5]))[cells_[1]]


def test_the_ship_shuttles_along_the_path_in_the_environment():
    env, params = make_ship_tracking("exp1", map_layout=STRAIT, num_agents=2)
    reset, step = jitted(env)
    state, _ = reset(jax.random.PRNGKey(0), params)
    seen = [int(state.ship)]
    for t in range(7):
        state, _ = step(jax.random.PRNGKey(t), state, jnp.zeros(2, jnp.int32), params)
        seen.append(int(state.ship))
    there_and_back = STRAIT_PATH + STRAIT_PATH[::-1][1:] + [STRAIT_PATH[1]]
    assert seen == cells(env, there_and_back)


def test_random_ports_start_at_the_red_port_and_draw_a_uniform_other_port():
    env, params = make_ship_tracking("exp2")
    red = int(env.port_cells[0, 0])
    keys = jax.random.split(jax.random.PRNGKey(0), 5000)
    starts = jax.vmap(lambda k: env.reset(k, params)[0])(keys)
    assert np.all(np.asarray(starts.ship) == red)
    first = np.bincount(np.asarray(starts.target), minlength=6)
    assert first[0] == 0 and np.all(np.abs(first[1:] / 5000 - 0.2) < 0.03)
    # the ship sits at port 2: it leaves for any other port with probability 1/5 each
    at_port = dataclasses.replace(
        jax.tree_util.tree_map(lambda x: x[0], starts),
        ship=jnp.int32(env.port_cells[0, 2]),
        target=jnp.int32(2),
    )
    targets, _ = jax.vmap(lambda k: env.move_ship(k, at_port, params))(keys)
    counts = np.bincount(np.asarray(targets), minlength=6)
    assert counts[2] == 0 and np.all(np.abs(np.delete(counts, 2) / 5000 - 0.2) < 0.03)


def test_bad_maps_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="exactly one red port"):
        ShipTrackingEnv(map_layout=("P..#", "##.#", "...P"))
    with pytest.raises(ValueError, match="character 'x'"):
        ShipTrackingEnv(map_layout=("R.x#", "##.#", "...P"))
    with pytest.raises(ValueError, match="not reachable by sea"):
        ShipTrackingEnv(map_layout=("R.##", "####", "#..P"))


def test_random_maps_are_connected_and_drawn_per_episode():
    env, params = make_ship_tracking("exp2", map_layout="random", n_maps=5, map_seed=3)
    assert env.next_hop.shape == (5, 6, 18 * 18)
    for ship_map in env.maps:
        parse_map(ship_map.rows())  # every port reachable from the red one, beside land
    reset, _ = jitted(env)
    drawn = {int(reset(jax.random.PRNGKey(k), params)[0].map_index) for k in range(40)}
    assert drawn == set(range(5))


# -- satellites: tracks, tilt, footprints ----------------------------------------------------
def test_ground_tracks_wrap_around_and_are_staggered():
    start, velocity = default_tracks(4, 18, 18)
    assert start.tolist() == [[0, 4], [9, 4], [4, 13], [13, 13]]
    assert velocity.tolist() == [[1, 0]] * 4
    env = ShipTrackingEnv(map_layout=OPEN)
    params = env.make_params(
        track_start=np.array([[17, 4], [0, 0], [5, 17], [3, 3]]),
        track_velocity=np.array([[1, 0], [-1, -1], [0, 1], [1, 1]]),
    )
    assert np.asarray(env.nadirs(1, params)).tolist() == [[0, 4], [17, 17], [5, 0], [4, 4]]
    assert np.asarray(env.nadirs(18, params)).tolist() == [[17, 4], [0, 0], [5, 17], [3, 3]]
    assert np.asarray(env.nadirs(20, params)).tolist() == [[1, 4], [16, 16], [5, 1], [5, 5]]


def test_footprints_wrap_across_the_edge():
    env = ShipTrackingEnv(map_layout=OPEN, num_agents=1)
    params = fixed_constellation(env, [(17, 4)], footprint_half_width=1.0)
    centre = jnp.array([[17.0, 4.0]])
    inside = [(0, 4), (16, 3), (0, 5), (17, 4)]
    outside = [(1, 4), (15, 4), (0, 6), (8, 4)]
    for xy in inside:
        assert bool(env.in_footprint(jnp.array(xy), centre, params)[0]), xy
    for xy in outside:
        assert not bool(env.in_footprint(jnp.array(xy), centre, params)[0]), xy


def test_tilt_stops_at_the_limit_and_the_footprint_follows():
    env = ShipTrackingEnv(map_layout=OPEN, num_agents=1)
    params = fixed_constellation(env, [(8, 8)], tilt_limit=2.0, footprint_half_width=1.0)
    reset, step = jitted(env)
    state, _ = reset(jax.random.PRNGKey(0), params)
    for t, action in enumerate([PLUS_X, PLUS_X, PLUS_X, MINUS_Y, MINUS_Y, MINUS_Y, STAY]):
        state, _ = step(jax.random.PRNGKey(t), state, jnp.array([action]), params)
    assert np.asarray(state.tilt).tolist() == [[2.0, -2.0]]  # clipped at T = 2 on both axes
    centre = env.footprint_centres(state, params)
    assert np.asarray(centre).tolist() == [[10.0, 6.0]]
    # the footprint at the limit: cells within h = 1 of (10, 6); one further is outside
    for xy, seen in [
        ((11, 7), True),
        ((9, 5), True),
        ((11, 5), True),
        ((12, 6), False),
        ((10, 8), False),
        ((8, 8), False),
        ((7, 6), False),
    ]:
        assert bool(env.in_footprint(jnp.array(xy), centre, params)[0]) == seen, xy


def test_a_fractional_rim_is_seen_with_the_covered_share():
    env = ShipTrackingEnv(map_layout=OPEN, num_agents=1)
    params = fixed_constellation(env, [(8, 8)], footprint_half_width=2.65)
    centre = jnp.array([[8.0, 8.0]])
    share = lambda xy: float(env.footprint_share(jnp.array(xy), centre, params)[0])  # noqa: E731
    assert share((10, 6)) == 1.0  # within h on both axes
    assert share((11, 8)) == pytest.approx(0.65, abs=1e-6)  # 2.65 + 1 − 3
    assert share((11, 5)) == pytest.approx(0.65 * 0.65, abs=1e-6)
    assert share((12, 8)) == 0.0
    # the share is the probability the camera sees the rim cell
    state, _ = jitted(env)[0](jax.random.PRNGKey(0), params)
    state = with_ship(state, env, (11, 8), 0)
    keys = jax.random.split(jax.random.PRNGKey(1), 4000)
    looks = jax.vmap(
        lambda k: env._look(k, state.ship, env.nadirs(0, params), state.tilt, state.alive, params)
    )(keys)
    assert float(jnp.mean(looks)) == pytest.approx(0.65, abs=0.03)


def test_continuous_tilt_moves_both_axes_and_clips():
    env = ShipTrackingEnv(map_layout=OPEN, num_agents=2, action_type="continuous")
    params = fixed_constellation(env, [(8, 8), (3, 3)], tilt_limit=2.0, tilt_rate=1.5)
    reset, step = jitted(env)
    state, _ = reset(jax.random.PRNGKey(0), params)
    actions = jnp.array([[0.5, -1.0], [3.0, 0.2]], jnp.float32)  # 3.0 is clipped to 1
    state, _ = step(jax.random.PRNGKey(1), state, actions, params)
    np.testing.assert_allclose(np.asarray(state.tilt), [[0.75, -1.5], [1.5, 0.3]], atol=1e-6)
    state, _ = step(jax.random.PRNGKey(2), state, actions, params)
    np.testing.assert_allclose(np.asarray(state.tilt), [[1.5, -2.0], [2.0, 0.6]], atol=1e-6)


# -- a plain-NumPy reference of whole episodes ----------------------------------------------------
def reference_episode(rows, shuttle, start, velocity, limit, half, actions):
    """Exp. 1 from the equations, independent of the package: ports (red first, then row-major),
    8-neighbour BFS from each port, the next hop the first move in the order +x, −x, +y, −y,
    then diagonals at distance d − 1; tilt clipped per axis; footprints wrapped on the torus
    (integer h: no rim draws). Returns the ship's cells, the sightings and the coverage."""
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
    tilt_moves = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]])
    height, width = len(rows), len(rows[0])
    sea = {(x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c != "#"}
    ports = [(x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c == "R"]
    ports += [(x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c == "P"]

    def distances(goal):
        dist, frontier = {goal: 0}, [goal]
        while frontier:
            nxt = []
            for x, y in frontier:
                for dx, dy in moves:
                    cell = (x + dx, y + dy)
                    if cell in sea and cell not in dist:
                        dist[cell] = dist[(x, y)] + 1
                        nxt.append(cell)
            frontier = nxt
        return dist

    dist = [distances(p) for p in ports]
    ship, target = ports[shuttle[0]], shuttle[1]
    tilt = np.zeros((len(start), 2))
    ships, sightings, covered = [], [], 0
    for t in range(1, len(actions) + 1):
        tilt = np.clip(tilt + tilt_moves[actions[t - 1]], -limit, limit)
        if ship == ports[target]:
            target = shuttle[0] if target == shuttle[1] else shuttle[1]
        d = dist[target][ship]
        if d > 0:
            ship = next(
                (ship[0] + dx, ship[1] + dy)
                for dx, dy in moves
                if dist[target].get((ship[0] + dx, ship[1] + dy), -1) == d - 1
            )
        nadir = (np.asarray(start) + np.asarray(velocity) * t) % (width, height)
        offset = (np.asarray(ship) - nadir - tilt + (width / 2, height / 2)) % (width, height)
        sees = np.all(np.abs(offset - (width / 2, height / 2)) <= half, axis=-1)
        covered += bool(sees.any())
        ships.append(ship[1] * width + ship[0])
        sightings.append(sees)
    return ships, np.array(sightings), covered / len(actions)


@pytest.mark.parametrize("half", [1.0, 3.0])
def test_episodes_agree_with_the_numpy_reference(half):
    env, params = make_ship_tracking("exp1", footprint_half_width=half, tilt_limit=3.0)
    reset, step = jitted(env)
    rng = np.random.default_rng(int(half))
    for episode in range(3):
        actions = rng.integers(0, 5, (env.max_steps, 4))
        state, _ = reset(jax.random.PRNGKey(episode), params)
        ships, sightings = [], []
        for t in range(env.max_steps):
            state, ts = step(jax.random.PRNGKey(t), state, jnp.asarray(actions[t]), params)
            ships.append(int(state.ship))
            sightings.append(np.asarray(state.sees))
        want = reference_episode(
            DEFAULT_MAP,
            env.shuttle_ports,
            np.asarray(params.track_start),
            np.asarray(params.track_velocity),
            3.0,
            half,
            actions,
        )
        assert ships == want[0]
        np.testing.assert_array_equal(np.array(sightings), want[1])
        assert float(ts.info.coverage) == pytest.approx(want[2])


# -- reward and coverage ---------------------------------------------------------------------
def test_coverage_counts_once_when_two_satellites_see_the_ship():
    env = ShipTrackingEnv(map_layout=OPEN, num_agents=3)
    # satellites 0 and 1 over the same cell, satellite 2 far away
    base = dict(tilt_limit=2.0, footprint_half_width=2.0)
    params = fixed_constellation(env, [(3, 3), (3, 3), (14, 14)], **base)
    reset, step = jitted(env)
    state, _ = reset(jax.random.PRNGKey(0), params)
    state = with_ship(state, env, (2, 2), 1)  # heading for port 1 at (1, 1), its next cell
    stay = jnp.full((3,), STAY, jnp.int32)
    new, ts = step(jax.random.PRNGKey(1), state, stay, params)
    assert np.asarray(new.sees).tolist() == [True, True, False]
    assert np.asarray(ts.reward).tolist() == [1.0, 1.0, 1.0]  # +1 for the team, not +2
    assert int(ts.info.watchers) == 2 and int(ts.info.covered_steps) == 1
    assert float(ts.info.coverage) == 1.0
    # the redundancy cost charges the second watcher; the tilt cost each cell of tilt change
    costly = dataclasses.replace(params, redundancy_cost=0.25, tilt_cost=0.1)
    moves = jnp.array([MINUS_X, STAY, PLUS_Y], jnp.int32)  # 0 still sees (1, 1) from (2, 3)
    _, ts = step(jax.random.PRNGKey(1), state, moves, costly)
    assert float(ts.reward[0]) == pytest.approx(1.0 - 0.25 - 0.1 * 2)


def test_coverage_is_the_share_of_seen_steps_over_the_episode():
    env, params = make_ship_tracking("exp1")
    keys = jax.random.split(jax.random.PRNGKey(5), 3)
    reset, step = jitted(env)
    for key in keys:
        k_reset, k_run = jax.random.split(key)
        state, ts = reset(k_reset, params)
        seen = 0
        for t, k in enumerate(jax.random.split(k_run, env.max_steps)):
            k_act, k_step = jax.random.split(k)
            actions = SCRIPTED_POLICIES["random"](env, state, params, k_act)
            state, ts = step(k_step, state, actions, params)
            seen += int(jnp.any(state.sees))
            assert float(ts.info.coverage) == pytest.approx(seen / (t + 1))
        assert bool(ts.truncated) and not bool(ts.terminated)
    # the calibration's kernel agrees with the step-by-step count, key by key
    direct = episode_coverage(env, params, "random", keys)
    assert float(direct[-1]) == pytest.approx(seen / env.max_steps)


# -- observations, communication, global state -------------------------------------------------
def test_observation_by_hand():
    env = ShipTrackingEnv(map_layout=OPEN, num_agents=2, communication=True)
    params = fixed_constellation(env, [(4, 4), (12, 9)], tilt_limit=2.0, footprint_half_width=2.0)
    reset, step = jitted(env)
    state, _ = reset(jax.random.PRNGKey(0), params)
    state = with_ship(state, env, (5, 6), 0)  # heading for the red port (1, 0)
    state, ts = step(jax.random.PRNGKey(1), state, jnp.array([PLUS_Y, STAY]), params)
    # 6 moves to (1, 0); the first hop at distance 5, orthogonal moves first: (5, 5).
    # Satellite 0 looks at (4, 4) + (0, 1): the ship is 1 cell east of its centre, seen
    assert int(state.ship) == 5 * 18 + 5
    obs = np.asarray(ts.obs)
    nadir0, nadir1 = [4 / 18, 4 / 18], [12 / 18, 9 / 18]
    report = [1.0, 5 / 18, 5 / 18, 0.0]
    np.testing.assert_allclose(
        obs[0], [*nadir0, 0.0, 0.5, 1.0, 0.5, 0.0, *report, *nadir1, 1.0], atol=1e-6
    )
    np.testing.assert_allclose(
        obs[1], [*nadir1, 0.0, 0.0, 0.0, 0.0, 0.0, *report, *nadir0, 1.0], atol=1e-6
    )
    # two steps later, unseen: the report keeps the last sighting and ages
    far = dataclasses.replace(params, footprint_half_width=0.0)
    state = with_ship(state, env, (15, 15), 0)
    state, ts = step(jax.random.PRNGKey(2), state, jnp.array([STAY, STAY]), far)
    state, ts = step(jax.random.PRNGKey(3), state, jnp.array([STAY, STAY]), far)
    np.testing.assert_allclose(np.asarray(ts.obs)[1, 7:11], [1.0, 5 / 18, 5 / 18, 2 / 50])
    assert np.asarray(ts.obs)[0, 4] == 0.0  # not seen now
    layout = env.observation_entities(params)
    assert layout is not None and layout.obs_dim == obs.shape[1] == 14


def test_global_state_rows_share_the_team_part():
    env, params = make_ship_tracking("exp2")
    _, ts = jitted(env)[0](jax.random.PRNGKey(0), params)
    rows = np.asarray(ts.global_state)
    assert rows.shape == (4, 6 + 8 + 6 * 4)
    assert np.all(rows[:, 6:] == rows[0, 6:])
    np.testing.assert_allclose(rows[0, 6:8], [4 / 18, 1 / 18])  # the ship at the red port
    np.testing.assert_array_equal(np.asarray(env.team_state(ts.global_state, params)), rows[0, 6:])
    # each row starts with its own satellite's block, repeated in the shared part
    for i in range(4):
        np.testing.assert_array_equal(rows[i, :6], rows[i, 14 + 6 * i : 20 + 6 * i])


# -- faults --------------------------------------------------------------------------------------
def test_dead_satellites_see_nothing_and_observe_zeros():
    env, params = make_ship_tracking("exp1", dead_at_start_prob=1.0)
    coverage = episode_coverage(env, params, "oracle", jax.random.split(jax.random.PRNGKey(0), 4))
    assert np.all(np.asarray(coverage) == 0.0)
    _, ts = jitted(env)[0](jax.random.PRNGKey(0), params)
    assert not np.any(np.asarray(ts.alive)) and np.all(np.asarray(ts.obs) == 0.0)


def test_a_camera_that_drops_out_sees_nothing_but_still_observes():
    env, params = make_ship_tracking("exp1", camera_dropout=1.0)
    coverage = episode_coverage(env, params, "oracle", jax.random.split(jax.random.PRNGKey(0), 4))
    assert np.all(np.asarray(coverage) == 0.0)
    _, ts = jitted(env)[0](jax.random.PRNGKey(0), params)
    assert np.asarray(ts.alive).all() and np.asarray(ts.obs)[:, :2].any()
    half = dataclasses.replace(params, camera_dropout=0.5)
    keys = jax.random.split(jax.random.PRNGKey(0), 32)
    full = float(
        jnp.mean(
            episode_coverage(env, dataclasses.replace(params, camera_dropout=0.0), "oracle", keys)
        )
    )
    halved = float(jnp.mean(episode_coverage(env, half, "oracle", keys)))
    assert 0.3 < halved < full  # fewer sightings, though a second camera may still see it


def test_observation_noise_leaves_the_flags_exact():
    env, params = make_ship_tracking("exp1", observation_noise=0.3, sensor_dropout=0.3)
    _, ts = jitted(env)[0](jax.random.PRNGKey(0), params)
    obs = np.asarray(ts.obs)
    flags = obs[:, list(env.flag_columns())]
    assert set(np.unique(flags)) <= {0.0, 1.0}
    low, high = env.observation_bounds()
    assert np.all(obs >= low) and np.all(obs <= high)


# -- parameters --------------------------------------------------------------------------------
def test_bad_settings_name_the_field():
    with pytest.raises(ValueError, match=r"ShipTrackingParams\.tilt_limit"):
        make("ship-tracking-v0", tilt_limit=-1.0)
    with pytest.raises(ValueError, match=r"ShipTrackingParams\.camera_dropout"):
        make("ship-tracking-v0", camera_dropout=1.5)
    with pytest.raises(ValueError, match="track_start has shape"):
        make("ship-tracking-v0", track_start=np.zeros((3, 2), np.int32))
    with pytest.raises(ValueError, match="track_start x"):
        make("ship-tracking-v0", track_start=np.array([[18, 0]] * 4))
    with pytest.raises(ValueError, match=r"ShipTrackingEnv\.action_type"):
        make("ship-tracking-v0", action_type="hybrid")
    with pytest.raises(ValueError, match="unknown setting 'tilt'"):
        make("ship-tracking-v0", tilt=1.0)
    with pytest.raises(ValueError, match="shuttle_ports"):
        make("ship-tracking-v0", shuttle_ports=(2, 2))


def test_presets():
    env1, p1 = make_ship_tracking("exp1")
    env2, _ = make_ship_tracking("exp2")
    assert (env1.ship_route, env2.ship_route) == ("shuttle", "random")
    assert env1.num_agents == 4 and env1.max_steps == 50 and env1.shuttle_ports == (1, 5)
    assert isinstance(p1, ShipTrackingParams)
    assert float(p1.tilt_limit) == 2.0 and float(p1.footprint_half_width) == 2.65


# -- calibration and policies (fixed keys, pre-registered bands) --------------------------------
def test_calibrated_random_and_oracle_coverage_in_exp1():
    """SPEC §5: random tilting 50.1 % ± 2 points and the oracle ≥ 95 % in exp. 1, on the
    calibration's fixed keys (1000 episodes: the standard error is about 0.3 points)."""
    env, params = make_ship_tracking("exp1")
    random = mean_coverage(env, params, "random", 1000, CALIBRATION_SEED)
    assert abs(random - SEED_RANDOM_COVERAGE) <= RANDOM_BAND
    # the oracle on other keys than the calibration's, so the floor is not fitted to them
    oracle = mean_coverage(env, params, "oracle", 200, CALIBRATION_SEED + 1)
    assert oracle >= ORACLE_FLOOR


@pytest.mark.parametrize("preset", ["exp1", "exp2"])
def test_heuristic_sits_between_random_and_the_oracle(preset):
    env, params = make_ship_tracking(preset)
    keys = jax.random.split(jax.random.PRNGKey(7), 200)
    score = {n: float(jnp.mean(episode_coverage(env, params, n, keys))) for n in SCRIPTED_POLICIES}
    assert score["random"] + 0.05 < score["heuristic"] < score["oracle"]


def test_same_key_same_episode_and_batched_equals_unbatched():
    env, params = make_ship_tracking("exp2", action_type="continuous")
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    batched = np.asarray(episode_coverage(env, params, "random", keys))
    again = np.asarray(episode_coverage(env, params, "random", keys))
    one_by_one = [
        float(episode_coverage(env, params, "random", keys[i : i + 1])[0]) for i in range(3)
    ]
    np.testing.assert_array_equal(batched, again)
    np.testing.assert_allclose(batched, one_by_one)
    # eager (op by op) == jit for the step
    state, _ = env.reset(keys[0], params)
    actions = SCRIPTED_POLICIES["oracle"](env, state, params, keys[1])
    with jax.disable_jit():
        eager = env._step_impl(keys[2], state, actions, params)
    jitted_ = jax.jit(env._step_impl)(keys[2], state, actions, params)
    leaves = zip(jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted_), strict=True)
    for a, b in leaves:
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-6)


# -- conformance beyond the presets --------------------------------------------------------------
@pytest.mark.parametrize(
    "settings",
    [
        {"action_type": "continuous", "communication": True},
        {
            "communication": True,
            "failure_prob": 0.5,
            "observation_noise": 0.1,
            "camera_dropout": 0.2,
            "map_layout": "random",
            "n_maps": 3,
        },
    ],
    ids=["continuous-comm", "faults-random-maps"],
)
def test_check_env_variants(settings):
    env, params = make("ship-tracking-v0", "exp2", max_steps=8, **settings)
    check_env(env, params, batch=2)


# -- rendering ---------------------------------------------------------------------------------
def test_render_png_and_gif(tmp_path):
    from spacemarl.envs.ship_tracking.render import render_episode, save_png
    from spacemarl.pipeline.render import scripted_episode

    entry = spec("ship-tracking-v0")
    env, params = make("ship-tracking-v0", "exp1", max_steps=4)
    states = scripted_episode(entry, env, params, "heuristic", jax.random.PRNGKey(0))
    assert len(states) == 5
    assert entry.renderer is not None
    frame = entry.renderer(env, params, states)
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert np.asarray(env.render(states[-1], params)).shape == frame.shape
    png = save_png(env, params, states, tmp_path / "ship.png")
    gif = render_episode(env, params, states, tmp_path / "ship.gif")
    from PIL import Image

    assert Image.open(png).size == (frame.shape[1], frame.shape[0])
    assert getattr(Image.open(gif), "n_frames", 1) == 5

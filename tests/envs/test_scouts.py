"""scouts-v0: hand-worked cases of the field, the satellite prior, frontier cells, moves,
drilling, the reward and the observations; faults, ids, determinism, jit/vmap agreement,
policies and rendering. ``check_env`` runs over every preset in tests/envs/test_all_envs.py."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl
from spacemarl.core.registry import spec
from spacemarl.envs.scouts import (
    ScoutsEnv,
    binary_ids,
    cluster_field,
    frontier_cells,
    heuristic_policy,
    make_scouts,
    random_policy,
    sample_field,
    sample_prior,
)
from spacemarl.envs.scouts.env import DRILL, FRONTIER, MOVE_1, MOVE_2, MOVE_3

KEY = jax.random.PRNGKey(0)
# one hand-worked world: 8 × 8 cells, 2 scouts, 1 real site and 1 fake in the prior, 4 decisions
# of 4 ticks (so a move covers at most 4 cells at speed 1)
ENV = ScoutsEnv(num_agents=2, n_real=1, n_fake=1, grid_size=8, episode_ticks=16)
PARAMS = ENV.make_params(cluster_spread=2.0)


def hand_state(env: ScoutsEnv = ENV, params: Any = PARAMS, **fields: Any) -> Any:
    """A reset state with fields replaced by hand (arrays as float32 / bool / int32)."""
    state, _ = env.reset(KEY, params)
    cast = {k: jnp.asarray(v, getattr(state, k).dtype) for k, v in fields.items()}
    return dataclasses.replace(state, **cast)


def two_cell_field() -> np.ndarray:
    """Concentration 0.6 at cell (2, 3) and 0.2 at (5, 5) on the 8 × 8 grid; total 0.8."""
    conc = np.zeros((8, 8), np.float32)
    conc[2, 3], conc[5, 5] = 0.6, 0.2
    return conc


# -- the field --------------------------------------------------------------------------------
def test_one_lobe_cluster_matches_the_gaussian_and_its_cut() -> None:
    # an isotropic lobe (σ = 1) on the centre of cell (4, 4), peak 0.8: the cell-centre values
    # are 0.8 exp(−r²/2), cut to 0 where exp(−r²/2) < 5 % (r² > 2 ln 20 ≈ 5.99)
    field = cluster_field(
        centres=jnp.array([[4.5, 4.5]]),
        lobe_offsets=jnp.zeros((1, 1, 2)),
        lobe_sigmas=jnp.ones((1, 1, 2)),
        lobe_angles=jnp.zeros((1, 1)),
        lobe_weights=jnp.ones((1, 1)),
        peaks=jnp.array([0.8]),
        grid_size=9,
    )[0]
    i, j = np.meshgrid(np.arange(9), np.arange(9), indexing="ij")
    r2 = (i - 4.0) ** 2 + (j - 4.0) ** 2
    rel = np.exp(-r2 / 2)
    expected = np.where(rel >= 0.05, 0.8 * rel, 0.0)
    np.testing.assert_allclose(np.asarray(field), expected, rtol=1e-5, atol=1e-7)
    assert float(field[4, 4]) == pytest.approx(0.8)
    assert float(field[6, 5]) == pytest.approx(0.8 * math.exp(-2.5), rel=1e-5)  # r² = 5: kept
    assert float(field[7, 4]) == 0.0  # r² = 9: cut


def test_anisotropic_rotated_lobe() -> None:
    # σ = (2, 0.5) rotated by 90°: wide along y, narrow along x
    field = cluster_field(
        jnp.array([[4.5, 4.5]]),
        jnp.zeros((1, 1, 2)),
        jnp.array([[[2.0, 0.5]]]),
        jnp.array([[math.pi / 2]]),
        jnp.ones((1, 1)),
        jnp.array([1.0]),
        9,
    )[0]
    assert float(field[4, 6]) == pytest.approx(math.exp(-0.5 * (2 / 2) ** 2), rel=1e-5)
    assert float(field[5, 4]) == pytest.approx(math.exp(-0.5 * (1 / 0.5) ** 2), rel=1e-5)
    assert float(field[6, 4]) == 0.0  # 4σ along x: cut


def test_a_cluster_far_smaller_than_a_cell_keeps_its_peak_cell() -> None:
    _, params = make_scouts("seed", cluster_size=0.1)
    field, centres = sample_field(KEY, params, 5, 64)
    peaks = [float(field[int(x), int(y)]) for x, y in np.asarray(centres)]
    assert all(p > 0 for p in peaks)
    assert float(jnp.max(field)) <= 5.0  # five peaks of at most 1


def test_cluster_centres_lie_within_the_spread_and_size_sets_the_diameter() -> None:
    _, params = make_scouts("seed", cluster_size=2.0, cluster_spread=12.0)
    keys = jax.random.split(KEY, 64)
    fields, centres = jax.vmap(lambda k: sample_field(k, params, 1, 64))(keys)
    radius = np.linalg.norm(np.asarray(centres)[:, 0] - 32.0, axis=-1)
    assert radius.max() <= 12.0 + 1e-4
    # the area-equivalent diameter of a cluster's support, mean over draws, is near 4 × size
    # cells (8): within ±40 % (lobes are random; the cut is at 5 % of the peak)
    cells = np.sum(np.asarray(fields) > 0, axis=(1, 2))
    diameter = np.mean(np.sqrt(4 * cells / math.pi))
    assert 0.6 * 8 <= diameter <= 1.4 * 8, diameter


# -- the satellite prior -------------------------------------------------------------------
def test_prior_without_noise_is_the_true_centres_then_the_fakes() -> None:
    centres = jnp.array([[3.0, 4.0], [10.0, 12.0]])
    params = make_scouts("seed", prior_noise=0.0, cluster_spread=0.0)[1]
    suspected, real = sample_prior(KEY, centres, params, 3, 64)
    np.testing.assert_array_equal(np.asarray(suspected[:2]), np.asarray(centres))
    np.testing.assert_array_equal(np.asarray(real), [True, True, False, False, False])
    # spread 0: every fake group sits on the map centre
    np.testing.assert_allclose(np.asarray(suspected[2:]), np.full((3, 2), 32.0), atol=1e-6)


def test_prior_noise_has_the_stated_spread_and_fakes_fill_the_disc() -> None:
    centres = jnp.full((1, 2), 32.0)
    params = make_scouts("seed", prior_noise=2.0, cluster_spread=10.0)[1]
    keys = jax.random.split(KEY, 4000)
    suspected, _ = jax.vmap(lambda k: sample_prior(k, centres, params, 1, 64))(keys)
    noise = np.asarray(suspected[:, 0]) - 32.0
    assert np.abs(noise.mean(axis=0)).max() < 0.15  # 3 standard errors of 2 / √4000 ≈ 0.1
    np.testing.assert_allclose(noise.std(axis=0), 2.0, rtol=0.05)
    fake = np.linalg.norm(np.asarray(suspected[:, 1]) - 32.0, axis=-1)
    assert fake.max() <= 10.0 + 1e-4
    # uniform in the disc: half of them within 10 / √2
    assert np.mean(fake <= 10.0 / math.sqrt(2)) == pytest.approx(0.5, abs=0.03)


def test_reset_puts_the_prior_in_the_state() -> None:
    env, params = make_scouts("small", n_fake=4, prior_noise=0.0)
    state, _ = env.reset(KEY, params)
    assert state.suspected.shape == (6, 2)
    np.testing.assert_array_equal(np.asarray(state.suspected_real), [True] * 2 + [False] * 4)
    # without noise a real site is its cluster's centre: its cell holds resource
    for x, y in np.asarray(state.suspected[:2]):
        assert float(state.concentration[int(x), int(y)]) > 0


# -- frontier cells --------------------------------------------------------------------------
def test_frontier_cells_by_hand() -> None:
    conc = jnp.zeros((5, 5)).at[2, 2].set(1.0)
    checked = jnp.zeros((5, 5), bool).at[2, 2].set(True)
    expected = np.zeros((5, 5), bool)
    expected[[1, 3, 2, 2], [2, 2, 1, 3]] = True  # the four 4-neighbours, not the diagonals
    np.testing.assert_array_equal(np.asarray(frontier_cells(checked, conc)), expected)
    # a checked cell without resource makes no frontier
    empty = jnp.zeros((5, 5))
    assert not np.any(np.asarray(frontier_cells(checked, empty)))
    # at the corner, with a checked neighbour: only the other neighbour is frontier
    conc = jnp.zeros((5, 5)).at[0, 0].set(0.5)
    checked = jnp.zeros((5, 5), bool).at[0, 0].set(True).at[1, 0].set(True)
    expected = np.zeros((5, 5), bool)
    expected[0, 1] = True
    np.testing.assert_array_equal(np.asarray(frontier_cells(checked, conc)), expected)


# -- moves, masks and drilling ---------------------------------------------------------------
def test_a_move_covers_speed_times_ticks_and_faces_its_target() -> None:
    state = hand_state(
        pose=[[0.5, 1.5, 1.0], [6.5, 6.5, 0.0]],
        suspected=[[7.5, 1.5], [6.5, 2.5]],
        concentration=two_cell_field(),
    )
    # scout 0: nearest site (6.5, 2.5) is 6.08 away: it moves 4 along the line, heading to it;
    # scout 1: nearest site (6.5, 2.5) is 4 away: it arrives exactly
    new, ts = ENV.step(KEY, state, jnp.array([MOVE_1, MOVE_1]), PARAMS)
    gap = np.array([6.0, 1.0])
    np.testing.assert_allclose(
        np.asarray(new.pose[0, :2]), [0.5, 1.5] + 4 * gap / np.linalg.norm(gap), rtol=1e-5
    )
    assert float(new.pose[0, 2]) == pytest.approx(math.atan2(1.0, 6.0), rel=1e-5)
    np.testing.assert_allclose(np.asarray(new.pose[1]), [6.5, 2.5, -math.pi / 2], rtol=1e-5)
    # the second-nearest site of scout 0 was (7.5, 1.5)
    new2, _ = ENV.step(KEY, state, jnp.array([MOVE_2, DRILL]), PARAMS)
    np.testing.assert_allclose(np.asarray(new2.pose[0, :2]), [4.5, 1.5], rtol=1e-5)
    assert not np.any(np.asarray(ts.reward))  # sparse: nothing before the end


def test_masks_follow_the_targets_that_exist() -> None:
    conc = two_cell_field()
    # two suspected sites, no frontier: moves 1–2 and drill allowed, move 3 and frontier not
    state = hand_state(suspected=[[2.5, 3.5], [5.5, 5.5]], concentration=conc)
    mask = np.asarray(ENV.action_mask(state))
    np.testing.assert_array_equal(mask, [[True, True, False, False, True]] * 2)
    # drilling site 0's cell clears it (one site left) and, holding resource, makes a frontier
    checked = np.zeros((8, 8), bool)
    checked[2, 3] = True
    state = dataclasses.replace(state, checked=jnp.asarray(checked))
    mask = np.asarray(ENV.action_mask(state))
    np.testing.assert_array_equal(mask, [[True, False, False, True, True]] * 2)
    # a masked move is a no-op
    new, _ = ENV.step(KEY, state, jnp.array([MOVE_3, MOVE_2]), PARAMS)
    np.testing.assert_allclose(np.asarray(new.pose), np.asarray(state.pose), rtol=1e-6)


def test_frontier_move_goes_to_the_nearest_frontier_cell() -> None:
    checked = np.zeros((8, 8), bool)
    checked[2, 3] = True
    state = hand_state(
        pose=[[2.5, 6.5, 0.0], [0.2, 0.2, 0.0]],
        checked=checked,
        concentration=two_cell_field(),
        suspected=[[7.9, 7.9], [7.9, 7.8]],
    )
    new, _ = ENV.step(KEY, state, jnp.array([FRONTIER, FRONTIER]), PARAMS)
    # frontier: (1, 3), (3, 3), (2, 2), (2, 4); scout 0 at (2.5, 6.5) is nearest (2, 4)'s centre
    np.testing.assert_allclose(np.asarray(new.pose[0, :2]), [2.5, 4.5], rtol=1e-6)
    # scout 1 at (0.2, 0.2): nearest is (2, 2)'s centre, 3.25 away: reached
    np.testing.assert_allclose(np.asarray(new.pose[1, :2]), [2.5, 2.5], rtol=1e-6)


def test_drilling_checks_the_cell_and_dense_reward_pays_what_it_finds() -> None:
    env = ScoutsEnv(num_agents=2, n_real=1, n_fake=1, grid_size=8, episode_ticks=16, reward="dense")
    state = hand_state(env, pose=[[2.5, 3.5, 0.0], [2.7, 3.1, 0.0]], concentration=two_cell_field())
    # both scouts on cell (2, 3): one drills, the other moves: the cell is checked
    new, ts = env.step(KEY, state, jnp.array([MOVE_1, DRILL]), PARAMS)
    assert bool(new.checked[2, 3]) and int(jnp.sum(new.checked)) == 1
    np.testing.assert_allclose(np.asarray(ts.reward), [0.75, 0.75], rtol=1e-6)  # 0.6 / 0.8
    assert float(ts.info.found) == pytest.approx(0.6)
    assert float(ts.info.map_quality) == pytest.approx(0.75)
    assert int(ts.info.resource_cells_found) == 1 and int(ts.info.resource_cells) == 2
    np.testing.assert_allclose(np.asarray(env.team_map(new))[2, 3], 0.6, rtol=1e-6)
    assert float(env.team_map(new)[5, 5]) == -1.0
    # drilling the same cell again finds nothing new
    _, ts = env.step(KEY, new, jnp.array([DRILL, DRILL]), PARAMS)
    np.testing.assert_array_equal(np.asarray(ts.reward), [0.0, 0.0])
    # a dead scout does not drill
    dead = dataclasses.replace(state, alive=jnp.array([False, False]))
    new, ts = env.step(KEY, dead, jnp.array([DRILL, DRILL]), PARAMS)
    assert not np.any(np.asarray(new.checked)) and not np.any(np.asarray(ts.reward))


def test_sparse_reward_is_paid_once_at_the_end() -> None:
    state = hand_state(pose=[[2.5, 3.5, 0.0], [5.5, 5.5, 0.0]], concentration=two_cell_field())
    rewards = []
    actions = [jnp.array([DRILL, MOVE_1])] + [jnp.array([MOVE_1, MOVE_1])] * 3
    for a in actions:
        state, ts = ENV.step(KEY, state, a, PARAMS)
        rewards.append(np.asarray(ts.reward))
    # 4 decisions (16 ticks / 4): only the last pays R = 0.6 / 0.8 to every scout
    expected = np.array([[0, 0], [0, 0], [0, 0], [0.75, 0.75]])
    np.testing.assert_allclose(np.stack(rewards), expected, rtol=1e-6)
    assert bool(ts.truncated) and not bool(ts.terminated)


def test_finding_every_resource_cell_ends_the_episode_with_r_one() -> None:
    state = hand_state(pose=[[2.5, 3.5, 0.0], [5.5, 5.5, 0.0]], concentration=two_cell_field())
    _, ts = ENV.step(KEY, state, jnp.array([DRILL, DRILL]), PARAMS)
    assert bool(ts.terminated)
    np.testing.assert_allclose(np.asarray(ts.reward), [1.0, 1.0], rtol=1e-6)


def test_dense_rewards_sum_to_the_sparse_reward() -> None:
    sparse_env, params = make_scouts("small")
    dense_env, _ = make_scouts("small", reward="dense")
    totals = []
    for env in (sparse_env, dense_env):
        state, ts = env.reset(KEY, params)
        total = np.zeros(env.num_agents)
        for t in range(env.max_steps):
            state, ts = env.step(
                jax.random.fold_in(KEY, t), state, heuristic_policy(env, state, params), params
            )
            total += np.asarray(ts.reward)
            if bool(ts.terminated | ts.truncated):
                break
        totals.append((total, float(ts.info.map_quality)))
    (sparse, quality_s), (dense, quality_d) = totals
    assert quality_s == pytest.approx(quality_d) and quality_s > 0
    np.testing.assert_allclose(sparse, quality_s, rtol=1e-5)
    np.testing.assert_allclose(dense, sparse, rtol=1e-4)


# -- low-level control ---------------------------------------------------------------------
def test_low_level_thrust_turn_and_drill() -> None:
    env = ScoutsEnv(num_agents=2, grid_size=8, episode_ticks=16, control="low")
    params = env.make_params(cluster_spread=2.0, speed=0.5)
    assert env.max_steps == 16  # one tick per step
    state = hand_state(
        env, params, pose=[[2.5, 3.5, 0.0], [4.5, 4.5, 0.0]], concentration=two_cell_field()
    )
    actions = jnp.array([[1.0, 1.0, -1.0], [1.0, 0.0, 0.5]])
    new, _ = env.step(KEY, state, actions, params)
    # scout 0 turns by π/4 then moves 0.5 along it; scout 1 drills (no move)
    c = 0.5 * math.cos(math.pi / 4)
    np.testing.assert_allclose(np.asarray(new.pose[0]), [2.5 + c, 3.5 + c, math.pi / 4], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(new.pose[1]), [4.5, 4.5, 0.0], atol=1e-6)
    assert bool(new.checked[4, 4]) and int(jnp.sum(new.checked)) == 1
    # negative thrust does not reverse
    new, _ = env.step(KEY, state, jnp.array([[-1.0, 0.0, -1.0]] * 2), params)
    np.testing.assert_allclose(np.asarray(new.pose), np.asarray(state.pose), atol=1e-6)


# -- observations ----------------------------------------------------------------------------
def test_observation_features_by_hand() -> None:
    checked = np.zeros((8, 8), bool)
    checked[2, 3] = True
    state = hand_state(
        pose=[[2.5, 3.5, 0.0], [5.5, 7.5, 0.0]],
        suspected=[[2.5, 3.5], [6.5, 0.5]],
        checked=checked,
        concentration=two_cell_field(),
    )
    obs = np.asarray(ENV._timestep(KEY, state, jnp.zeros(2), PARAMS).obs)
    diag = 8 * math.sqrt(2)
    # scout 0: site 0 cleared (its cell is drilled): nearest is (6.5, 0.5), 5 away; no third;
    # the other scout is 5 away; own (2.5, 3.5) / 8; drilled; the nearest frontier cell
    # centre is 1 away
    np.testing.assert_allclose(
        obs[0], [5 / diag, 1, 1, 5 / diag, 2.5 / 8, 3.5 / 8, 1, 1 / diag], rtol=1e-5
    )
    # scout 1: site (6.5, 0.5) is √50 away; frontier (2, 4) is √(9 + 9) away
    np.testing.assert_allclose(
        obs[1],
        [math.sqrt(50) / diag, 1, 1, 5 / diag, 5.5 / 8, 7.5 / 8, 0, math.sqrt(18) / diag],
        rtol=1e-5,
    )
    assert ENV.observation_spec(PARAMS).contains(jnp.asarray(obs[0]))


def test_binary_ids_and_sensor_failure() -> None:
    np.testing.assert_array_equal(
        binary_ids(5), [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1]]
    )
    assert binary_ids(20).shape == (20, 5)  # 5 inputs at 20 scouts, not 20
    env, params = make_scouts("small", num_agents=5, agent_id=True, sensor_dropout=1.0)
    _, ts = env.reset(KEY, params)
    obs = np.asarray(ts.obs)
    assert obs.shape == (5, 8 + 3)
    np.testing.assert_array_equal(obs[:, :8], 0.0)  # every sensor returns 0
    np.testing.assert_array_equal(obs[:, 8:], binary_ids(5))  # the id is not a sensor
    # half the readings fail on average
    env, params = make_scouts("small", num_agents=5, sensor_dropout=0.5)
    noisy = jax.vmap(lambda k: env.reset(k, params)[1].obs)(jax.random.split(KEY, 200))
    clean = jax.vmap(lambda k: env.sense(env.reset(k, params)[0], params))(
        jax.random.split(KEY, 200)
    )
    zeroed = np.mean((np.asarray(noisy) == 0) & (np.asarray(clean) != 0)) / np.mean(
        np.asarray(clean) != 0
    )
    assert zeroed == pytest.approx(0.5, abs=0.03)


def test_agent_failure_dead_from_the_start() -> None:
    env, params = make_scouts("small", dead_at_start_prob=1.0)
    state, ts = env.reset(KEY, params)
    assert not np.any(np.asarray(ts.alive))
    np.testing.assert_array_equal(np.asarray(ts.obs), 0.0)
    for _ in range(3):
        state, ts = env.step(KEY, state, jnp.full((3,), DRILL), params)
    assert int(ts.info.cells_checked) == 0
    # at 15 % (the seed's study), about 15 % of scouts are dead
    env, params = make_scouts("small", num_agents=20, dead_at_start_prob=0.15)
    alive = jax.vmap(lambda k: env.reset(k, params)[1].alive)(jax.random.split(KEY, 200))
    assert 1 - float(np.mean(np.asarray(alive))) == pytest.approx(0.15, abs=0.02)


# -- determinism, jit, vmap ----------------------------------------------------------------
def _rollout(env: ScoutsEnv, params: Any, key: jax.Array, steps: int) -> Any:
    state, _ = env.reset(key, params)

    def body(carry: Any, k: jax.Array) -> Any:
        state = carry
        state, ts = env.step(k, state, heuristic_policy(env, state, params), params)
        return state, (ts.obs, ts.reward, ts.info.map_quality)

    return jax.lax.scan(body, state, jax.random.split(key, steps))[1]


def test_same_key_jit_eager_and_batched_agree() -> None:
    env, params = make_scouts("small")
    steps = 6
    eager = _rollout(env, params, KEY, steps)
    jitted = jax.jit(lambda k: _rollout(env, params, k, steps))(KEY)
    again = jax.jit(lambda k: _rollout(env, params, k, steps))(KEY)
    keys = jax.random.split(KEY, 3)
    batched = jax.jit(jax.vmap(lambda k: _rollout(env, params, k, steps)))(keys)
    for a, b, c in zip(eager, jitted, again, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(b), np.asarray(c))
    single = jax.jit(lambda k: _rollout(env, params, k, steps))(keys[1])
    for a, b in zip(single, batched, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b)[1], rtol=1e-5, atol=1e-6)
    other = jax.jit(lambda k: _rollout(env, params, k, steps))(keys[2])
    assert not np.array_equal(np.asarray(single[0]), np.asarray(other[0]))


# -- policies, parameters, rendering -------------------------------------------------------
def test_heuristic_beats_random() -> None:
    env, params = make_scouts("small")
    keys = jax.random.split(KEY, 16)

    def episode(key: jax.Array, heuristic: bool) -> jax.Array:
        def body(state: Any, k: jax.Array) -> Any:
            a = heuristic_policy(env, state, params) if heuristic else random_policy(env, k)
            state, ts = env.step_once(k, state, a, params)
            return state, ts.info.map_quality

        state, _ = env.reset(key, params)
        return jax.lax.scan(body, state, jax.random.split(key, env.max_steps))[1][-1]

    heur = np.asarray(jax.jit(jax.vmap(lambda k: episode(k, True)))(keys))
    rand = np.asarray(jax.jit(jax.vmap(lambda k: episode(k, False)))(keys))
    # pre-registered: the heuristic maps at least 0.1 more of the resource than random moves
    assert heur.mean() > rand.mean() + 0.1, (heur.mean(), rand.mean())


def test_registry_and_bad_parameters() -> None:
    env, _ = spacemarl.make("scouts-v0", "small")
    assert isinstance(env, ScoutsEnv) and env.grid_size == 16
    with pytest.raises(ValueError, match="cluster_spread"):
        spacemarl.make("scouts-v0", "seed", cluster_spread=40.0)
    with pytest.raises(ValueError, match="cluster_spread"):
        spacemarl.make("scouts-v0", "small", cluster_spread=9.0)  # grid 16: at most 8
    with pytest.raises(ValueError, match="control"):
        spacemarl.make("scouts-v0", "small", control="medium")
    with pytest.raises(ValueError, match="num_agents"):
        spacemarl.make("scouts-v0", "small", num_agents=0)
    with pytest.raises(ValueError, match="no_such"):
        spacemarl.make("scouts-v0", "small", no_such=1)


def test_render_draws_the_field_and_the_team_map() -> None:
    env, params = make_scouts("small-fake")
    state, _ = env.reset(KEY, params)
    states = [state]
    for t in range(3):
        state, _ = env.step(
            jax.random.fold_in(KEY, t), state, heuristic_policy(env, state, params), params
        )
        states.append(state)
    renderer = spec("scouts-v0").renderer
    assert renderer is not None
    for frame in (np.asarray(env.render(state, params)), np.asarray(renderer(env, params, states))):
        assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
        assert frame.std() > 10  # not a blank canvas


# -- the field's windows (a cheap reset) ------------------------------------------------------
@pytest.mark.parametrize(
    ("size", "spread"), [(0.1, 20.0), (0.5, 32.0), (1.0, 20.0), (2.0, 32.0), (4.0, 32.0)]
)
def test_windowed_field_equals_the_whole_grid_field(size: float, spread: float) -> None:
    # every cell outside a cluster's window is below its cut (generator.cluster_reach), so the
    # windowed field has the same support and the same values, to float32 rounding (XLA fuses
    # the two programs differently: at most an ulp or two apart)
    _, params = make_scouts("seed", cluster_size=size, cluster_spread=spread)
    keys = jax.random.split(KEY, 96)
    whole = jax.vmap(lambda k: sample_field(k, params, 5, 64)[0])(keys)
    window = jax.vmap(lambda k: sample_field(k, params, 5, 64, size)[0])(keys)
    np.testing.assert_array_equal(np.asarray(whole) > 0, np.asarray(window) > 0)
    np.testing.assert_allclose(np.asarray(window), np.asarray(whole), rtol=1e-6, atol=0)


def test_field_window_sizes_and_the_reach_bound() -> None:
    from spacemarl.envs.scouts.generator import cluster_reach, field_window

    # size 1: D = 4, offsets within 1, σ within [0.4, 0.933]; q at the nearest cell to the
    # centre ≤ (1 + √½)² / 0.16 = 18.2; reach = 1 + 0.933 √(2 ln 100 + 18.2) + 0.01 = 5.898
    assert cluster_reach(1.0) == pytest.approx(5.898, abs=1e-3)
    assert field_window(1.0) == 12 and field_window(2.0) == 21 and field_window(0.5) == 8
    assert cluster_reach(0.5) < cluster_reach(1.0) < cluster_reach(4.0)


def test_max_cluster_size_bounds_the_parameters_and_make_scouts_fits_it() -> None:
    env, params = make_scouts("seed", cluster_size=0.5)
    assert env.max_cluster_size == 0.5 and float(params.cluster_size) == 0.5
    with pytest.raises(ValueError, match=r"cluster_size = 2.0 exceeds .* max_cluster_size = 0.5"):
        env.make_params(cluster_size=2.0)
    assert make_scouts("seed", cluster_size=0.5, max_cluster_size=2.0)[0].max_cluster_size == 2.0
    assert make_scouts("seed")[0].max_cluster_size == 1.0
    with pytest.raises(ValueError, match="max_cluster_size = 5"):
        ScoutsEnv(max_cluster_size=5)
    # the defaults fit every environment: spread within the small map, size within the window
    small, _ = make_scouts("small", cluster_size=0.5)
    defaults = small.default_params()
    assert float(defaults.cluster_spread) == 8.0 and float(defaults.cluster_size) == 0.5


def test_reset_has_no_frontier_and_objective_is_the_map_quality() -> None:
    env, params = make_scouts("small")
    state, _ = env.reset(KEY, params)
    points, exists, distance = env.targets(state)  # the full search over an empty frontier
    fresh = env.targets(state, fresh=True)
    np.testing.assert_array_equal(np.asarray(fresh[0]), np.asarray(points))
    np.testing.assert_array_equal(np.asarray(fresh[1]), np.asarray(exists))
    np.testing.assert_array_equal(np.asarray(fresh[2]), np.asarray(distance))
    assert not bool(np.asarray(exists)[:, 3].any())
    state = dataclasses.replace(state, checked=state.concentration > 0)
    metrics = env.metrics(state)
    assert float(metrics.objective) == float(metrics.map_quality) == pytest.approx(1.0)

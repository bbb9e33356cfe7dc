"""The EOS constellation: hand-worked transitions, rewards, masks, presets, conformance."""

from __future__ import annotations

import dataclasses
import math
import warnings
from functools import cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

import spacemarl.envs  # noqa: F401  (registers eos-v0)
from spacemarl.core import check_env, make, registered
from spacemarl.envs.eos import (
    PRESETS,
    EOSEnv,
    EOSParams,
    EOSState,
    heuristic_policy,
    make_eos,
    random_policy,
)
from spacemarl.envs.eos.env import CAPTURE, DOWNLINK, NOOP, TRANSFER_LEFT, TRANSFER_RIGHT
from spacemarl.envs.eos.presets import preset_settings
from spacemarl.envs.eos.render import render_episode, render_frame, save_png
from spacemarl.interop import SpacemarlParallelEnv
from spacemarl.interop.gymnasium_spaces import MaskedDiscrete

REWARDS = ("r1", "r2", "r3", "r3_literal")


# -- helpers ---------------------------------------------------------------------------------------
@cache
def built(preset: str, **settings: Any) -> tuple[EOSEnv, Any, Any]:
    """``(env, jitted step_env, jitted step)`` of a preset, compiled once per test module."""
    env, _ = make_eos(preset, **settings)
    PRESET_OF[env] = preset
    return env, jax.jit(env.step_env), jax.jit(env.step)


PRESET_OF: dict[EOSEnv, str] = {}


def params_of(env: EOSEnv, **fields: Any) -> EOSParams:
    """The preset's parameters without refills unless asked (hand-built states hold few
    targets)."""
    preset = preset_settings(PRESET_OF[env])[1] if env in PRESET_OF else {}
    return env.make_params(**{**preset, "min_coverage": 0.0, "max_coverage": 0.0, **fields})


def state_of(
    env: EOSEnv,
    params: EOSParams,
    position: list[int],
    stored: list[int],
    targets: tuple[int, ...] = (),
    **fields: Any,
) -> EOSState:
    """A hand-built state: satellites at cells ``position`` holding ``stored``; targets at cells."""
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    grid = np.zeros(env.n_cells, bool)
    grid[list(targets)] = True
    return dataclasses.replace(
        state,
        position=jnp.asarray(position, jnp.int32),
        stored=jnp.asarray(stored, jnp.int32),
        targets=jnp.asarray(grid),
        target_cost=jnp.full((env.n_cells,), params.image_cost, jnp.int32),
        **{k: jnp.asarray(v) for k, v in fields.items()},
    )


def step_once(preset: str, state: EOSState, actions: list[int], params: EOSParams, **settings: Any):
    _, step_env, _ = built(preset, **settings)
    return step_env(jax.random.PRNGKey(1), state, jnp.asarray(actions, jnp.int32), params)


def sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


# -- capture, downlink, transfer -------------------------------------------------------------------
# free memory after the capture x: R1 pays 1; R2 −1 when x = 1; R3 1 − σ(2 · (2 − x));
# r3_literal 1 − 5 / (1 − e^(10 − x))
CAPTURE_CASES = {
    # stored before → x = 10 − stored − 1
    3: {
        "r1": 1.0,
        "r2": 1.0,
        "r3": 1 - sigmoid(2 * (2 - 6)),
        "r3_literal": 1 - 5 / (1 - math.e**4),
    },
    8: {
        "r1": 1.0,
        "r2": -1.0,
        "r3": 1 - sigmoid(2 * (2 - 1)),
        "r3_literal": 1 - 5 / (1 - math.e**9),
    },
    9: {
        "r1": 1.0,
        "r2": 1.0,
        "r3": 1 - sigmoid(2 * (2 - 0)),
        "r3_literal": 1 - 5 / (1 - math.e**10),
    },
}


@pytest.mark.parametrize("reward", REWARDS)
@pytest.mark.parametrize("stored", sorted(CAPTURE_CASES))
def test_capture_with_free_memory(reward: str, stored: int) -> None:
    env, _, _ = built("single", reward=reward)
    params = params_of(env)
    state = state_of(env, params, [5], [stored], targets=(5, 7))
    new, ts = step_once("single", state, [CAPTURE], params, reward=reward)
    assert int(new.stored[0]) == stored + 1
    assert np.flatnonzero(np.asarray(new.targets)).tolist() == [7]  # the captured target is gone
    assert int(new.position[0]) == 6
    assert ts.info.captured.tolist() == [1]
    assert int(ts.info.captured_total) == 1
    np.testing.assert_allclose(ts.reward, [CAPTURE_CASES[stored][reward]], rtol=1e-5)
    # R3 follows its text: the discount is negligible early and large near the limit
    assert CAPTURE_CASES[3]["r3"] > 0.999 and CAPTURE_CASES[9]["r3"] < 0.02
    assert bool(ts.terminated) == (stored == 9)  # the last image fills a lone satellite: starved
    assert not bool(ts.truncated)


@pytest.mark.parametrize("reward", REWARDS)
def test_capture_with_full_memory_does_nothing_and_starves(reward: str) -> None:
    env, _, _ = built("single", reward=reward)
    params = params_of(env)
    state = state_of(env, params, [5], [10], targets=(5,))
    new, ts = step_once("single", state, [CAPTURE], params, reward=reward)
    assert int(new.stored[0]) == 10
    assert bool(new.targets[5])  # the target stays
    assert ts.reward.tolist() == [0.0]
    assert ts.info.captured.tolist() == [0]
    assert bool(ts.terminated) and bool(ts.info.starved)  # a lone satellite with full memory


def test_capture_without_target_does_nothing() -> None:
    env, _, _ = built("single")
    params = params_of(env)
    new, ts = step_once("single", state_of(env, params, [5], [2], targets=(6,)), [CAPTURE], params)
    assert int(new.stored[0]) == 2
    assert ts.reward.tolist() == [0.0]


@pytest.mark.parametrize("reward", REWARDS)
def test_downlink_inside_and_outside_the_window(reward: str) -> None:
    env, _, _ = built("single", reward=reward)
    params = params_of(env)  # window: offsets 45..54 of segment 0
    for cell, sent in ((45, 7), (54, 7), (50, 7), (44, 0), (55, 0)):
        new, ts = step_once(
            "single", state_of(env, params, [cell], [7]), [DOWNLINK], params, reward=reward
        )
        assert int(new.stored[0]) == 7 - sent, cell
        assert ts.reward.tolist() == [float(sent)], cell  # N for N images, in every reward
        assert ts.info.downlinked.tolist() == [sent]


def test_transfer_limited_by_receiver_free_memory() -> None:
    env, _, _ = built("direct-2-heterogeneous")
    params = params_of(env)
    # sat 1 (segment 1) holds 6 and passes left to sat 0 which has 3 free: 3 move
    state = state_of(env, params, [10, 110], [7, 6])
    new, ts = step_once("direct-2-heterogeneous", state, [NOOP, TRANSFER_LEFT], params)
    assert new.stored.tolist() == [10, 3]
    assert ts.info.transferred.tolist() == [0, 3]
    assert int(ts.info.transferred_total) == 3
    assert ts.reward.tolist() == [0.0, 0.0]  # transfers pay nothing themselves
    # a receiver capturing in the same step has that much less room (captures come first)
    state = state_of(env, params, [10, 110], [7, 6], targets=(10,))
    new, ts = step_once("direct-2-heterogeneous", state, [CAPTURE, TRANSFER_LEFT], params)
    assert new.stored.tolist() == [10, 4]
    assert ts.info.transferred.tolist() == [0, 2]
    # everything moves when the receiver has room
    state = state_of(env, params, [10, 110], [1, 6])
    new, _ = step_once("direct-2-heterogeneous", state, [NOOP, TRANSFER_LEFT], params)
    assert new.stored.tolist() == [7, 0]


def test_two_senders_share_the_receiver_left_first() -> None:
    env, _, _ = built("direct-3-heterogeneous")
    params = params_of(env)
    state = state_of(env, params, [0, 100, 200], [4, 4, 5])  # sat 1 has 6 free
    new, ts = step_once(
        "direct-3-heterogeneous", state, [TRANSFER_RIGHT, NOOP, TRANSFER_LEFT], params
    )
    assert new.stored.tolist() == [0, 10, 3]
    assert ts.info.transferred.tolist() == [4, 0, 2]
    # a swap uses the snapshot: each receives min(sender's data, its own free memory)
    state = state_of(env, params, [0, 100, 200], [4, 9, 0])
    new, _ = step_once(
        "direct-3-heterogeneous", state, [TRANSFER_RIGHT, TRANSFER_LEFT, NOOP], params
    )
    assert new.stored.tolist() == [9, 4, 0]


def test_downlinks_and_transfers_use_the_snapshot() -> None:
    # sat 1 downlinks its 10 while sat 0 transfers to it: the snapshot had no room, nothing moves
    env, _, _ = built("direct-3-heterogeneous")
    params = params_of(env)
    state = state_of(env, params, [0, 150, 200], [4, 10, 0])
    new, ts = step_once("direct-3-heterogeneous", state, [TRANSFER_RIGHT, DOWNLINK, NOOP], params)
    assert new.stored.tolist() == [4, 0, 0]
    assert ts.reward.tolist() == [0.0, 10.0, 0.0]


# -- targets ---------------------------------------------------------------------------------------
def test_repopulation_below_the_minimum_fraction() -> None:
    env, _, _ = built("single")
    params = env.make_params()  # coverage 12.5–25 %: refill when fewer than 12.5 targets remain
    cells = (0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24)  # 13 targets
    for n_targets, refilled in ((13, True), (14, False)):
        chosen = cells if n_targets == 13 else (*cells, 26)
        state = state_of(env, params, [0], [0], targets=chosen)
        new, ts = step_once("single", state, [CAPTURE], params)
        grid = np.asarray(new.targets)
        remaining = set(chosen) - {0}
        assert remaining <= set(np.flatnonzero(grid).tolist())  # the others stay
        count = int(grid.sum())
        if refilled:
            assert 13 <= count <= 25
            assert not grid[45:55].any()  # never inside the ground-station window
        else:
            assert count == n_targets - 1
        np.testing.assert_allclose(float(ts.info.coverage), count / 100)


def test_reset_coverage_and_fixed_75() -> None:
    env, _, _ = built("direct-3-heterogeneous")
    states, _ = jax.vmap(env.reset, in_axes=(0, None))(
        jax.random.split(jax.random.PRNGKey(3), 64), env.make_params()
    )
    counts = np.asarray(states.targets).reshape(64, 3, 100).sum(-1)
    assert counts.min() >= 13 and counts.max() <= 25
    assert len(np.unique(counts)) > 5  # the count is drawn, not fixed
    window = np.asarray(states.targets).reshape(64, 3, 100)[:, 1, 45:55]
    assert not window.any()
    fixed = env.make_params(min_coverage=0.75, max_coverage=0.75)
    state, _ = env.reset(jax.random.PRNGKey(0), fixed)
    assert np.asarray(state.targets).reshape(3, 100).sum(-1).tolist() == [75, 75, 75]
    _, step_env, _ = built("direct-3-heterogeneous")
    new, _ = step_env(jax.random.PRNGKey(2), state, jnp.zeros(3, jnp.int32), fixed)
    # every capture is replaced at once: the count stays 75 (unless the capture was blocked)
    assert np.asarray(new.targets).reshape(3, 100).sum(-1).tolist() == [75, 75, 75]


# -- episode ends ----------------------------------------------------------------------------------
def test_capture_cap_truncates_and_auto_resets() -> None:
    env, _, step = built("single")
    params = params_of(env)
    state = state_of(env, params, [5], [0], targets=(5,), captured=np.array([199], np.int32))
    _, ts = step_once("single", state, [CAPTURE], params)
    assert bool(ts.truncated) and not bool(ts.terminated)  # 200 = 20 × 10: the cap
    assert int(ts.info.captured_total) == 200
    # 198 + 1 is not the cap
    below = dataclasses.replace(state, captured=jnp.asarray([198], jnp.int32))
    _, ts_below = step_once("single", below, [CAPTURE], params)
    assert not bool(ts_below.truncated)
    # the public step ends the episode there and starts a new one
    reset_state, ts_public = step(jax.random.PRNGKey(1), state, jnp.asarray([CAPTURE]), params)
    assert bool(ts_public.truncated) and int(reset_state.time) == 0
    assert int(ts_public.info.captured_total) == 200  # the metrics of the episode that ended
    assert int(reset_state.captured.sum()) == 0
    # the cap follows capture_cap_factor, and so does the default time limit
    env5, params5 = make_eos("single", capture_cap_factor=5.0)
    assert env5.max_steps == 4 * 5 * 100
    state5 = dataclasses.replace(state, captured=jnp.asarray([49], jnp.int32))
    _, ts5 = jax.jit(env5.step_env)(
        jax.random.PRNGKey(1),
        state5,
        jnp.asarray([CAPTURE]),
        params5.replace(min_coverage=0.0, max_coverage=0.0),
    )
    assert bool(ts5.truncated)


def test_max_steps_derived_from_the_cap() -> None:
    expected = {
        "single": 8000,  # 4 × 20 periods of L = 100
        "indirect-independent": 16000,  # single orbit of 2 L
        "indirect-partial": 16000,
        "indirect-full": 16000,
        "direct-2-heterogeneous": 8000,  # parallel: period L
        "direct-3-homogeneous": 24000,
        "direct-3-heterogeneous": 8000,
    }
    assert {p: make_eos(p)[0].max_steps for p in PRESETS} == expected
    assert make_eos("single", max_steps=77)[0].max_steps == 77


def test_starvation_needs_every_satellite_full() -> None:
    env, _, _ = built("indirect-independent")
    params = params_of(env)
    noop = [NOOP, NOOP]
    _, ts = step_once(
        "indirect-independent", state_of(env, params, [0, 100], [10, 9]), noop, params
    )
    assert not bool(ts.terminated)
    _, ts = step_once(
        "indirect-independent", state_of(env, params, [0, 100], [10, 10]), noop, params
    )
    assert bool(ts.terminated) and bool(ts.info.starved) and not bool(ts.truncated)
    # capturing the last free image starves the team
    state = state_of(env, params, [0, 100], [10, 9], targets=(100,))
    _, ts = step_once("indirect-independent", state, [NOOP, CAPTURE], params)
    assert bool(ts.terminated)
    assert ts.reward.tolist() == [0.0, 1.0]  # R2: 0 free left, not 1, so no penalty
    assert ts.info.captured.tolist() == [0, 1]


def test_dead_satellites_count_as_starved_and_do_nothing() -> None:
    env, _, _ = built("indirect-independent")
    params = params_of(env)
    state = state_of(env, params, [0, 100], [10, 0], targets=(100,), alive=np.array([True, False]))
    new, ts = step_once("indirect-independent", state, [NOOP, CAPTURE], params)
    assert int(new.stored[1]) == 0 and bool(new.targets[100])
    assert bool(ts.terminated)
    np.testing.assert_array_equal(ts.obs[1], 0.0)


# -- observations ----------------------------------------------------------------------------------
def test_observation_modes() -> None:
    for preset, want in (
        # sat 0 at cell 5 (target, 7 free); sat 1 at cell 148 (window, 2 free)
        ("indirect-independent", [[1, 7, 0], [-1, 2, 1]]),
        ("indirect-partial", [[1, 7, 0, 2], [-1, 2, 1, 7]]),
        ("indirect-full", [[1, 7, 0, -1, 2, 1], [-1, 2, 1, 1, 7, 0]]),
    ):
        env, _, _ = built(preset)
        params = params_of(env)
        state = state_of(env, params, [5, 148], [3, 8], targets=(5, 148))
        np.testing.assert_array_equal(env.sense(state, params), want)
    env = EOSEnv(2, observation="partial", normalised=True)
    params = params_of(env)
    state = state_of(env, params, [5, 148], [3, 8], targets=(5,))
    np.testing.assert_allclose(env.sense(state, params), [[1, 0.7, 0, 0.2], [-1, 0.2, 1, 0.7]])
    assert env.observation_spec(params).high == 1.0


def test_observation_entities_are_the_peers() -> None:
    # the hand-worked observations above, split into own (c, a, g) and one row per peer
    for preset, want_rows in (
        ("indirect-partial", [[[2]], [[7]]]),
        ("indirect-full", [[[-1, 2, 1]], [[1, 7, 0]]]),
    ):
        env, _, _ = built(preset)
        params = params_of(env)
        layout = env.observation_entities(params)
        assert layout is not None and layout.presence_index is None
        assert layout.obs_dim == env.observation_spec(params).shape[0]
        state = state_of(env, params, [5, 148], [3, 8], targets=(5, 148))
        own, rows, present = layout.split(env.sense(state, params))
        np.testing.assert_array_equal(own, [[1, 7, 0], [-1, 2, 1]])
        np.testing.assert_array_equal(rows, want_rows)
        assert np.asarray(present).all()
    # three satellites, partial: each sees the other two in index order
    env = EOSEnv(3, observation="partial", observe_target_details=True)
    layout = env.observation_entities(env.default_params())
    assert (layout.self_dim, layout.n_entities, layout.entity_dim) == (5, 2, 1)
    for flat in (EOSEnv(2, observation="independent"), EOSEnv(1, observation="full")):
        assert flat.observation_entities(flat.default_params()) is None


def test_global_state_layout() -> None:
    env, _, _ = built("direct-3-heterogeneous")
    params = params_of(env)
    state = state_of(env, params, [0, 150, 200], [4, 10, 0], targets=(0, 7))
    gs = np.asarray(env.global_state(state, params))
    assert gs.shape == (3, 5 + 12 + 300)
    np.testing.assert_allclose(gs[1, :5], [-1, 0.0, 1, 0.5, 1])
    np.testing.assert_allclose(gs[0, 5:17].reshape(3, 4)[:, 0], [0.6, 0.0, 1.0])
    assert gs[2, 17:].sum() == 2 and gs[2, 17] == 1 and gs[2, 24] == 1


# -- masks -----------------------------------------------------------------------------------------
EXPECTED_MASKS = {
    "single": [[1, 1, 0, 0, 1]],
    "indirect-full": [[1, 1, 0, 0, 1]] * 2,
    "direct-2-heterogeneous": [[1, 1, 0, 0, 1], [1, 0, 1, 0, 1]],
    "direct-3-homogeneous": [[1, 1, 0, 1, 1], [1, 1, 1, 1, 1], [1, 1, 1, 0, 1]],
    "direct-3-heterogeneous": [[1, 1, 0, 1, 1], [1, 1, 1, 1, 1], [1, 1, 1, 0, 1]],
}


@pytest.mark.parametrize("preset", sorted(EXPECTED_MASKS))
def test_action_masks(preset: str) -> None:
    env, params = make_eos(preset)
    _, ts = env.reset(jax.random.PRNGKey(0), params)
    assert ts.action_mask.astype(int).tolist() == EXPECTED_MASKS[preset]
    actions = jax.vmap(lambda k: random_policy(env, k))(
        jax.random.split(jax.random.PRNGKey(1), 500)
    )
    picked = np.zeros((env.num_agents, 5), bool)
    picked[np.arange(env.num_agents)[None, :].repeat(500, 0), np.asarray(actions)] = True
    assert picked.astype(int).tolist() == EXPECTED_MASKS[preset]  # all allowed, none masked


def test_masked_actions_are_noops() -> None:
    env, _, _ = built("direct-2-heterogeneous")
    params = params_of(env)
    # sat 0 stands in the window holding 5 and tries transfer-left (no left neighbour);
    # sat 1 holds 6 and tries downlink (not in its action set) and transfer-right (masked)
    state = state_of(env, params, [50, 150], [5, 6])
    noop, _ = step_once("direct-2-heterogeneous", state, [NOOP, NOOP], params)
    for actions in ([TRANSFER_LEFT, DOWNLINK], [TRANSFER_RIGHT, TRANSFER_RIGHT], [9, -3]):
        new, ts = step_once("direct-2-heterogeneous", state, actions, params)
        assert new.stored.tolist() == noop.stored.tolist() == [5, 6], actions
        assert ts.reward.tolist() == [0.0, 0.0]


# -- future-work knobs and faults ------------------------------------------------------------------
def test_weather_and_link_failures_block() -> None:
    env, _, _ = built("direct-2-heterogeneous")
    state_args = ([50, 110], [3, 6])
    for field, actions, want in (
        ("cloud_prob", [NOOP, CAPTURE], [3, 6]),
        ("downlink_failure_prob", [DOWNLINK, NOOP], [3, 6]),
        ("transfer_failure_prob", [NOOP, TRANSFER_LEFT], [3, 6]),
    ):
        for prob, happens in ((1.0, False), (0.0, True)):
            params = params_of(env, **{field: prob})
            state = state_of(env, params, *state_args, targets=(110,))
            new, _ = step_once("direct-2-heterogeneous", state, actions, params)
            assert (new.stored.tolist() != want) == happens, (field, prob)


def test_sensor_requirements_sizes_priorities_and_lifetimes() -> None:
    env, _, _ = built("indirect-independent")
    # sat 0 carries sensor type 0 only, sat 1 type 1 only; both targets need type 1
    params = params_of(env, sensor_types=2, satellite_sensors=np.array([1, 2]))
    sensor = np.ones(env.n_cells, np.int32)
    state = state_of(env, params, [5, 105], [0, 0], targets=(5, 105), target_sensor=sensor)
    assert env.sense(state, params)[:, 0].tolist() == [0.0, 1.0]  # c is 0 for the wrong sensor
    new, _ = step_once("indirect-independent", state, [CAPTURE, CAPTURE], params)
    assert new.stored.tolist() == [0, 1]
    # variable image sizes: a 3-unit image needs 3 free units; priorities scale the capture reward
    params = params_of(env, image_cost_max=4)
    cost = np.full(env.n_cells, 3, np.int32)
    prio = np.full(env.n_cells, 2.5, np.float32)
    state = dataclasses.replace(
        state_of(env, params, [5, 105], [8, 7], targets=(5, 105)),
        target_cost=jnp.asarray(cost),
        target_priority=jnp.asarray(prio),
    )
    assert env.sense(state, params)[:, 0].tolist() == [3.0, 3.0]
    new, ts = step_once("indirect-independent", state, [CAPTURE, CAPTURE], params)
    assert new.stored.tolist() == [8, 10]
    assert ts.reward.tolist() == [0.0, 2.5]  # R2: priority, no penalty (0 free, not 1)
    # time-sensitive targets vanish at their expiry
    params = params_of(env, target_lifetime=5)
    expiry = np.full(env.n_cells, 1, np.int32)
    state = state_of(env, params, [5, 105], [0, 0], targets=(5, 50), target_expiry=expiry)
    new, _ = step_once("indirect-independent", state, [NOOP, NOOP], params)
    assert not np.asarray(new.targets).any()
    # drawn attributes follow the knobs
    params = env.make_params(image_cost_max=3, priority_high=4.0, sensor_types=3, target_lifetime=7)
    start, _ = env.reset(jax.random.PRNGKey(5), params)
    on = np.asarray(start.targets)
    assert set(np.asarray(start.target_cost)[on].tolist()) == {1, 2, 3}
    assert set(np.asarray(start.target_sensor)[on].tolist()) == {0, 1, 2}
    prio = np.asarray(start.target_priority)[on]
    assert prio.min() >= 1.0 and prio.max() <= 4.0 and prio.std() > 0.3
    assert set(np.asarray(start.target_expiry)[on].tolist()) == {7}


def test_observation_faults() -> None:
    env, _, _ = built("indirect-full")
    base = params_of(env)
    state = state_of(env, base, [5, 148], [3, 8], targets=(5,))
    clean = np.asarray(env.sense(state, base))
    observe = jax.jit(env._observe)
    np.testing.assert_array_equal(observe(jax.random.PRNGKey(0), state, base), clean)
    dropped = observe(jax.random.PRNGKey(0), state, base.replace(sensor_dropout=1.0))
    np.testing.assert_array_equal(dropped, 0.0)
    noisy = np.asarray(observe(jax.random.PRNGKey(0), state, base.replace(observation_noise=0.5)))
    assert np.abs(noisy - clean).max() > 0.05
    assert noisy.min() >= -1.0 and noisy.max() <= 10.0


# -- parameters and constructor arguments ----------------------------------------------------------
BAD_PARAMS = [
    ("memory_capacity", 0),
    ("image_cost", 0),
    ("image_cost_max", 0),
    ("min_coverage", -0.1),
    ("max_coverage", 1.5),
    ("gs_segment", -1),
    ("gs_offset", -2),
    ("gs_window", 0),
    ("capture_cap_factor", 0.0),
    ("r3_midpoint", -0.5),
    ("r3_steepness", 0.0),
    ("priority_high", 0.5),
    ("target_lifetime", -1),
    ("sensor_types", 9),
    ("satellite_sensors", np.array([0])),
    ("downlink_failure_prob", 1.5),
    ("transfer_failure_prob", -0.1),
    ("cloud_prob", 2.0),
    ("sensor_dropout", -1.0),
    ("observation_noise", -0.1),
    ("dead_at_start_prob", 1.1),
    ("failure_prob", float("nan")),
]
# values inside a field's own range that clash with another field or the environment
BAD_COMBINATIONS = [
    ("image_cost", 11),  # more than M0
    ("image_cost_max", 11),
    ("max_coverage", 0.1),  # below min_coverage 0.125
    ("gs_segment", 1),  # one segment only
    ("gs_offset", 99),  # the window would leave the segment
    ("gs_window", 101),
    ("memory_capacity", 2.5),
    ("satellite_sensors", np.array([255, 255])),  # one satellite
]


def test_bad_params_cover_every_field() -> None:
    assert {name for name, _ in BAD_PARAMS} == {f.name for f in dataclasses.fields(EOSParams)}


@pytest.mark.parametrize(("field", "value"), BAD_PARAMS + BAD_COMBINATIONS, ids=lambda x: str(x))
def test_bad_param_names_the_field(field: str, value: Any) -> None:
    with pytest.raises(ValueError, match=rf"EOSParams\.{field}"):
        make_eos("single", **{field: value})


BAD_ARGS = [
    ("n_satellites", 0),
    ("layout", "ring"),
    ("n_segments", 1),  # parallel needs one segment per satellite
    ("segment_length", 1),
    ("observation", "global"),
    ("normalised", "yes"),
    ("reward", "r4"),
    ("shared_reward", 1.5),
    ("allowed_actions", "some"),
    ("observe_target_details", None),
    ("max_steps", 0),
]


def test_bad_args_cover_every_constructor_argument() -> None:
    import inspect

    args = set(inspect.signature(EOSEnv.__init__).parameters) - {"self"}
    assert {name for name, _ in BAD_ARGS} == args


@pytest.mark.parametrize(("arg", "value"), BAD_ARGS, ids=lambda x: str(x))
def test_bad_constructor_argument_names_it(arg: str, value: Any) -> None:
    with pytest.raises(ValueError, match=rf"EOSEnv\.{arg}"):
        make_eos("direct-2-heterogeneous", **{arg: value})


def test_make_eos_errors_and_coverage() -> None:
    with pytest.raises(ValueError, match="unknown setting 'radius'"):
        make_eos("single", radius=1.0)
    with pytest.raises(ValueError, match="unknown preset"):
        make_eos("triple")
    with pytest.raises(ValueError, match=r"EOSEnv\.allowed_actions\[1\]"):
        make_eos("indirect-full", allowed_actions=(("capture",), ("fly",)))
    with pytest.raises(ValueError, match="one per satellite"):
        make_eos("indirect-full", allowed_actions=(("capture",),))
    _, params = make_eos("single", coverage="25-50")
    assert (params.min_coverage, params.max_coverage) == (0.25, 0.5)
    with pytest.raises(ValueError, match="coverage"):
        make_eos("single", coverage="90")
    _, params = make_eos("direct-3-heterogeneous")
    assert (params.gs_segment, params.gs_offset, params.gs_window) == (1, 50, 10)
    assert make_eos("direct-2-heterogeneous")[1].gs_segment == 0
    assert make_eos("indirect-full")[1].gs_segment == 1  # the window is 145..154 of 200


def test_registered_and_make() -> None:
    entry = {e.env_id: e for e in registered()}["eos-v0"]
    assert entry.presets == PRESETS and entry.default_preset == "single"
    env, _ = make("eos-v0", "indirect-full", reward="r3")
    assert env.reward == "r3" and env.num_agents == 2


# -- conformance -----------------------------------------------------------------------------------
# every preset runs through check_env in tests/envs/test_all_envs.py (from the registry); here
# the shared fault model with every fault on: noisy observations stay inside the spec, also
# where its upper bound (priority_high = 2.3 over normalised memory) is not a float32 number
def test_check_env_with_faults() -> None:
    env, params = make_eos(
        "direct-3-heterogeneous",
        max_steps=24,
        segment_length=20,
        normalised=True,
        dead_at_start_prob=0.2,
        failure_prob=0.5,
        sensor_dropout=0.2,
        observation_noise=1.5,
        priority_high=2.3,
    )
    assert env.observation_spec(params).high == pytest.approx(2.3)
    check_env(env, params, batch=2)


def masked_adapter(env: EOSEnv, params: EOSParams, render_mode: str | None = None) -> Any:
    """The adapter as users get it: its discrete spaces sample only allowed actions."""
    adapter = SpacemarlParallelEnv(env, params, render_mode=render_mode)
    assert all(isinstance(adapter.action_space(a), MaskedDiscrete) for a in adapter.possible_agents)
    return adapter


@cache
def short(preset: str) -> tuple[EOSEnv, EOSParams]:
    return make_eos(preset, max_steps=40)


@pytest.mark.parametrize("preset", PRESETS)
def test_pettingzoo(preset: str) -> None:
    env, params = short(preset)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(masked_adapter(env, params), num_cycles=env.max_steps + 5)
    parallel_seed_test(lambda: masked_adapter(env, params))

    def env_fn(render_mode: str | None = None) -> Any:
        mode = render_mode if render_mode == "rgb_array" else None
        return parallel_to_aec(masked_adapter(env, params, render_mode=mode))

    render_test(env_fn)


def test_pettingzoo_infos_carry_metrics_and_masks() -> None:
    env, params = short("direct-2-heterogeneous")
    adapter = masked_adapter(env, params)
    _, infos = adapter.reset(seed=0)
    assert infos["eos_1"]["action_mask"].tolist() == [True, False, True, False, True]
    with pytest.raises(ValueError, match="eos_1: action 1 is masked out"):
        adapter.step({"eos_0": 4, "eos_1": 1})
    _, _, _, _, infos = adapter.step({"eos_0": 0, "eos_1": 0})
    assert set(infos["eos_0"]) >= {"captured", "downlinked", "transferred", "starved", "length"}
    assert infos["eos_0"]["length"] == 1


# -- baselines -------------------------------------------------------------------------------------
def episode_captures(preset: str, policy: str, n_episodes: int, horizon: int) -> np.ndarray:
    """Images captured per episode, ``(n_episodes,)``, within ``horizon`` steps (or to its end)."""
    env, params = make_eos(preset)

    def run(key: jax.Array) -> jax.Array:
        state, _ = env.reset(key, params)

        def body(carry: Any, k: jax.Array) -> Any:
            state, done, total = carry
            act = (
                heuristic_policy(env, state, params)
                if policy == "heuristic"
                else random_policy(env, k)
            )
            new, ts = env.step_env(k, state, act, params)
            total = jnp.where(done, total, ts.info.captured_total)
            done = done | ts.terminated | ts.truncated
            return (new, done, total), None

        (_, _, total), _ = jax.lax.scan(
            body, (state, jnp.asarray(False), jnp.int32(0)), jax.random.split(key, horizon)
        )
        return total

    keys = jax.random.split(jax.random.PRNGKey(42), n_episodes)
    return np.asarray(jax.jit(jax.vmap(run))(keys))


def test_heuristic_beats_random() -> None:
    # measured (16 episodes, 2000 steps): heuristic 600.1 (the cap, 600) vs random 157.0 (82–189)
    heuristic = episode_captures("direct-3-heterogeneous", "heuristic", 16, 2000)
    rand = episode_captures("direct-3-heterogeneous", "random", 16, 2000)
    assert heuristic.mean() > 2.0 * rand.mean()
    assert heuristic.min() > rand.max()
    assert heuristic.min() >= 600  # the relay reaches the capture cap 20 × 3 × 10


def test_heuristic_downlinks_at_station_and_relays() -> None:
    env, _, _ = built("direct-3-heterogeneous")
    params = params_of(env)
    # sat 1 in the window holding data; sats 0, 2 hold data, a target under sat 0
    state = state_of(env, params, [10, 150, 210], [4, 5, 10], targets=(10,))
    assert heuristic_policy(env, state, params).tolist() == [CAPTURE, DOWNLINK, TRANSFER_LEFT]
    # a lone satellite keeps its last free image (full memory would starve it)
    env1, _, _ = built("single")
    p1 = params_of(env1)
    assert heuristic_policy(env1, state_of(env1, p1, [5], [9], targets=(5,)), p1).tolist() == [NOOP]
    assert heuristic_policy(env1, state_of(env1, p1, [5], [8], targets=(5,)), p1).tolist() == [
        CAPTURE
    ]


# -- rendering -------------------------------------------------------------------------------------
def test_render_frame_png_and_gif(tmp_path: Any) -> None:
    env, params = make_eos("direct-3-heterogeneous")
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    frame = render_frame(env, params, state)
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    red = (frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)
    green = (frame[..., 1] > 120) & (frame[..., 0] < 90) & (frame[..., 2] < 90)
    assert red.sum() > 50 and green.sum() > 20  # targets and the ground station are drawn
    np.testing.assert_array_equal(env.render(state, params), frame)
    png = save_png(env, params, state, tmp_path / "f.png")
    gif = render_episode(env, params, [state, state], tmp_path / "e.gif")
    assert (tmp_path / "f.png").stat().st_size > 1000 and png.endswith("f.png")
    assert (tmp_path / "e.gif").stat().st_size > 1000 and gif.endswith("e.gif")
    env1, params1 = make_eos("single")
    assert (
        render_frame(env1, params1, env1.reset(jax.random.PRNGKey(0), params1)[0]).shape
        == frame.shape
    )

"""What the EOS constellation records for the lazy-agent measure: memory by origin, useful
transfers (units downlinked by a satellite that did not capture them) and memory in use."""

from __future__ import annotations

import dataclasses
from functools import cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import spacemarl.envs  # noqa: F401  (registers eos-v0)
from spacemarl.analysis.lazy import lazy_measure_of
from spacemarl.envs.eos import EOSEnv, EOSParams, EOSState, heuristic_policy, make_eos
from spacemarl.envs.eos.env import CAPTURE, DOWNLINK, NOOP, TRANSFER_LEFT, TRANSFER_RIGHT
from spacemarl.envs.eos.heuristics import random_policy
from spacemarl.envs.eos.presets import preset_settings

PRESET = "direct-3-heterogeneous"  # parallel orbits of 100 cells, GS on the middle one


@cache
def built(preset: str = PRESET) -> tuple[EOSEnv, EOSParams, Any]:
    """The preset without target refills (hand-built states) and its jitted ``step_env``."""
    env, _ = make_eos(preset)
    settings = preset_settings(preset)[1]
    params = env.make_params(**{**settings, "min_coverage": 0.0, "max_coverage": 0.0})
    return env, params, jax.jit(env.step_env)


def start(
    targets: tuple[int, ...] = (), stored: tuple[int, ...] = (0, 0, 0), held: Any = None
) -> tuple[EOSState, list[int]]:
    """A state with sat 1 two cells before the station window, sats 0 and 2 at the same
    offset of their orbits, and ``targets``; returns it and the three positions."""
    env, params, _ = built()
    lo = int(params.gs_offset) - int(params.gs_window) // 2
    position = [lo - 2, 100 + lo - 2, 200 + lo - 2]
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    grid = np.zeros(env.n_cells, bool)
    grid[list(targets)] = True
    held = np.diag(stored) if held is None else np.asarray(held)
    state = dataclasses.replace(
        state,
        position=jnp.asarray(position, jnp.int32),
        stored=jnp.asarray(stored, jnp.int32),
        held_by_origin=jnp.asarray(held, jnp.int32),
        targets=jnp.asarray(grid),
        target_cost=jnp.full((env.n_cells,), params.image_cost, jnp.int32),
    )
    return state, position


def play(state: EOSState, actions: list[list[int]]) -> tuple[EOSState, Any]:
    """Step ``state`` through the joint ``actions``; the last state and its time step."""
    _, params, step_env = built()
    ts = None
    for i, joint in enumerate(actions):
        state, ts = step_env(jax.random.PRNGKey(i), state, jnp.asarray(joint, jnp.int32), params)
    return state, ts


def test_a_relayed_unit_downlinked_by_the_receiver_is_useful() -> None:
    env, params, _ = built()
    state, position = start(targets=(0 + int(params.gs_offset) - 7,))
    # sat 0 captures at its first cell, passes right; sat 1 (now in the window) downlinks
    assert position[0] == int(params.gs_offset) - 7
    final, ts = play(
        state, [[CAPTURE, NOOP, NOOP], [TRANSFER_RIGHT, NOOP, NOOP], [NOOP, DOWNLINK, NOOP]]
    )
    assert bool(env.in_window(final.position - 1, params)[1])
    assert ts.info.captured.tolist() == [1, 0, 0]
    assert ts.info.transferred.tolist() == [1, 0, 0]
    assert ts.info.downlinked.tolist() == [0, 1, 0]
    assert ts.info.relayed_downlinked.tolist() == [0, 1, 0]
    assert int(ts.info.relayed_downlinked_total) == 1
    # memory in use after each step: [1, 0, 0], [0, 1, 0], [0, 0, 0]
    assert ts.info.stored_sum.tolist() == [1, 1, 0]
    assert np.asarray(final.held_by_origin).tolist() == [[0] * 3] * 3
    measure = lazy_measure_of(ts.info, float(params.memory_capacity))
    assert float(measure.useful_transfers) == 1.0
    assert float(measure.useful_fraction) == 1.0
    np.testing.assert_allclose(measure.capture_share, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(measure.downlink_share, [0.0, 1.0, 0.0])
    # 3 steps of 10 units each: sats 0 and 1 held one unit for one step
    np.testing.assert_allclose(measure.memory_fill, [1 / 30, 1 / 30, 0.0])


def test_a_unit_passed_back_and_forth_is_not_useful() -> None:
    _, params, _ = built()
    state, position = start(targets=(position_of_sat1 := 100 + int(params.gs_offset) - 7,))
    assert position[1] == position_of_sat1
    # sat 1 captures, passes to sat 0, which passes it back; sat 1 downlinks its own image
    _, ts = play(
        state,
        [
            [NOOP, CAPTURE, NOOP],
            [NOOP, TRANSFER_LEFT, NOOP],
            [TRANSFER_RIGHT, NOOP, NOOP],
            [NOOP, DOWNLINK, NOOP],
        ],
    )
    assert ts.info.transferred.tolist() == [1, 1, 0]
    assert ts.info.downlinked.tolist() == [0, 1, 0]
    assert ts.info.relayed_downlinked.tolist() == [0, 0, 0]
    measure = lazy_measure_of(ts.info, float(params.memory_capacity))
    assert float(measure.transfers) == 2.0
    assert float(measure.useful_transfers) == 0.0
    assert float(measure.useful_fraction) == 0.0
    # the same passes, but sat 0 keeps the unit and sat 1 downlinks nothing: nothing relayed
    _, ts = play(
        state, [[NOOP, CAPTURE, NOOP], [NOOP, TRANSFER_LEFT, NOOP], [NOOP, DOWNLINK, NOOP]]
    )
    assert ts.info.relayed_downlinked.tolist() == [0, 0, 0]
    assert ts.info.downlinked.tolist() == [0, 0, 0]


def test_a_sender_passes_what_it_received_before_its_own() -> None:
    # sat 1 holds 1 unit of sat 0's and 2 of its own; sat 2 has room for 1: the foreign one goes
    held = [[0, 0, 0], [1, 2, 0], [0, 0, 9]]
    state, _ = start(stored=(0, 3, 9), held=held)
    final, ts = play(state, [[NOOP, TRANSFER_RIGHT, NOOP]])
    assert final.stored.tolist() == [0, 2, 10]
    assert np.asarray(final.held_by_origin).tolist() == [[0, 0, 0], [0, 2, 0], [1, 0, 9]]
    # foreign origins leave in index order: of [1, 2, 1] two units to sat 0 are sat 0's own
    # unit (it comes home) and sat 2's
    state, _ = start(stored=(8, 4, 0), held=[[8, 0, 0], [1, 2, 1], [0, 0, 0]])
    final, _ = play(state, [[NOOP, TRANSFER_LEFT, NOOP]])
    assert np.asarray(final.held_by_origin).tolist() == [[9, 0, 1], [0, 2, 0], [0, 0, 0]]
    # sat 1 then downlinks its two own units: none of them relayed
    final, ts = play(final, [[NOOP, DOWNLINK, NOOP]])
    assert ts.info.relayed_downlinked.tolist() == [0, 0, 0]


def test_origins_stay_consistent_over_long_rollouts() -> None:
    """Over random and heuristic episodes (auto-reset included) the memory by origin adds up to
    the memory in use, relayed units never exceed the downlinked or the transferred ones, and
    ``stored_sum`` is the running sum of the memory in use."""
    for preset in ("direct-3-heterogeneous",):
        env, params = make_eos(preset, max_steps=500)  # time-outs, so auto-resets are crossed

        def body(carry: Any, key: jax.Array, env: EOSEnv = env, params: EOSParams = params):
            state, total = carry
            k_act, k_env, k_pick = jax.random.split(key, 3)
            actions = jnp.where(
                jax.random.uniform(k_pick) < 0.5,
                heuristic_policy(env, state, params),
                random_policy(env, k_act),
            )
            state, ts = env.step(k_env, state, actions, params)
            running = jnp.where(ts.done, 0, total + state.stored)
            return (state, running), (state, ts, total + state.stored)

        def roll(env: EOSEnv = env, params: EOSParams = params) -> Any:
            state, _ = env.reset(jax.random.PRNGKey(5), params)
            zeros = jnp.zeros((env.num_agents,), jnp.int32)
            keys = jax.random.split(jax.random.PRNGKey(6), 1500)
            return jax.lax.scan(body, (state, zeros), keys)[1]

        states, ts, running = jax.jit(roll)()
        held = np.asarray(states.held_by_origin)
        done = np.asarray(ts.done)
        assert done.any() and np.asarray(ts.info.transferred_total).max() > 0, preset
        live = ~done  # after an auto-reset the state is the new episode's
        np.testing.assert_array_equal(held.sum(-1)[live], np.asarray(states.stored)[live])
        assert (held >= 0).all()
        info = ts.info
        assert (np.asarray(info.relayed_downlinked) <= np.asarray(info.downlinked)).all()
        assert (
            np.asarray(info.relayed_downlinked_total) <= np.asarray(info.transferred_total)
        ).all()
        assert np.asarray(info.relayed_downlinked_total).max() > 0, preset
        # at an episode's last step the state is already the next episode's
        np.testing.assert_array_equal(np.asarray(info.stored_sum)[live], np.asarray(running)[live])

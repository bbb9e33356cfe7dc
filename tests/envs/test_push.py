"""push-v0: hand-worked physics, falls and the learner contract, the reward terms, faults,
determinism and batching, the heuristic against random, validation and rendering.

``check_env`` for every preset runs in tests/envs/test_all_envs.py and PettingZoo's tests in
tests/interop/test_pettingzoo_registry.py (both read the registry). Every environment here
is built once at module level so each compiles its step once.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl
from spacemarl.core import spec
from spacemarl.envs.push import (
    PushEnv,
    PushState,
    heuristic_policy,
    random_policy,
    shaping_reward,
)

R = 2.5  # robot radius of every preset
UP, DOWN, RIGHT, LEFT = math.pi / 2, -math.pi / 2, 0.0, math.pi

# two robots, one 10 × 2 target needing two (friction 1.5), goal strips at the bottom and top
GROUP = PushEnv(num_agents=2, n_targets=1, n_goals=2, max_steps=50, reward="group")
INDIVIDUAL = PushEnv(num_agents=2, n_targets=1, n_goals=2, max_steps=50, reward="individual")
REMOVE = PushEnv(num_agents=2, n_targets=1, n_goals=2, max_steps=50, respawn_targets=False)


def params_for(env: PushEnv, **fields: Any) -> Any:
    """The test world: a 10 × 2 target needing two robots, no shaping unless asked."""
    base = {"target_size": [[10.0, 2.0]], "target_friction": [1.5], "shaping_scale": 0.0}
    return env.make_params(**{**base, **fields})


@functools.cache
def jitted(env: PushEnv) -> Any:
    """``env.step_once`` compiled once per environment."""
    return jax.jit(env.step_once)


def place(env: PushEnv, params: Any, poses: Any, targets: Any, **fields: Any) -> PushState:
    """A reset state with the robots at ``poses (N, 3)`` (also their start poses unless
    ``start`` is given) and the targets at ``targets (M, 2)``."""
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    poses = jnp.asarray(poses, jnp.float32)
    values = {"pose": poses, "start": poses, "targets": jnp.asarray(targets, jnp.float32)}
    values.update({k: jnp.asarray(v) for k, v in fields.items()})
    return dataclasses.replace(state, **values)


def run(env: PushEnv, params: Any, state: PushState, actions: Any, steps: int = 1) -> Any:
    """``steps`` steps of the same ``actions (N, 2)``; returns the last state and time step."""
    step = jitted(env)
    actions = jnp.asarray(actions, jnp.float32)
    ts = None
    for t in range(steps):
        state, ts = step(jax.random.PRNGKey(100 + t), state, actions, params)
    return state, ts


# -- physics -----------------------------------------------------------------------------


def test_one_robot_cannot_move_a_target_needing_two() -> None:
    params = params_for(GROUP)
    # robot 0 just below the target's bottom face (y = 49), facing it; robot 1 far away
    state = place(GROUP, params, [[50.0, 46.4, UP], [10.0, 10.0, UP]], [[50.0, 50.0]])
    state, _ = run(GROUP, params, state, [[1.0, 0.0], [0.0, 0.0]], steps=5)
    np.testing.assert_array_equal(np.asarray(state.targets), [[50.0, 50.0]])
    # the robot is held at the face: centre one radius below y = 49
    np.testing.assert_allclose(np.asarray(state.pose[0, :2]), [50.0, 49.0 - R], atol=1e-5)


def test_two_robots_pushing_together_move_it_and_it_stops_without_momentum() -> None:
    params = params_for(GROUP)
    state = place(GROUP, params, [[47.0, 46.4, UP], [53.0, 46.4, UP]], [[50.0, 50.0]])
    state, _ = run(GROUP, params, state, [[1.0, 0.0], [1.0, 0.0]])
    # summed push 2 > friction 1.5: speed min(2 · 0.5, 1) · robot_speed = 1 along +y
    np.testing.assert_allclose(np.asarray(state.targets), [[50.0, 51.0]], atol=1e-5)
    # the robots drove their full step (46.4 → 47.4) and keep their 0.1 gap to the moved face
    np.testing.assert_allclose(np.asarray(state.pose[:, 1]), [47.4, 47.4], atol=1e-5)
    # no momentum: when the pushing stops, the target stays where it is
    state, _ = run(GROUP, params, state, [[0.0, 0.0], [0.0, 0.0]], steps=3)
    np.testing.assert_allclose(np.asarray(state.targets), [[50.0, 51.0]], atol=1e-5)


def test_target_speed_is_proportional_to_the_push_above_friction() -> None:
    params = params_for(GROUP, target_friction=[1.8])
    state = place(GROUP, params, [[47.0, 46.4, UP], [53.0, 46.4, UP]], [[50.0, 50.0]])
    state, _ = run(GROUP, params, state, [[1.0, 0.0], [1.0, 0.0]])
    # excess 2 − 1.8 = 0.2, mobility 2: speed 0.4
    np.testing.assert_allclose(np.asarray(state.targets), [[50.0, 50.4]], atol=1e-5)
    # one robot of a target with friction 0.5 pushing at half throttle: excess 0 → stays
    light = params_for(GROUP, target_friction=[0.5])
    state = place(GROUP, light, [[50.0, 46.4, UP], [10.0, 10.0, UP]], [[50.0, 50.0]])
    state, _ = run(GROUP, light, state, [[0.5, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(np.asarray(state.targets), [[50.0, 50.0]])


def test_walls_hold_robots_and_targets() -> None:
    params = params_for(GROUP, target_friction=[0.5])
    # robot 0 drives into the left wall; robot 1 pushes the target (x from 45 to 55) left
    state = place(GROUP, params, [[4.0, 80.0, LEFT], [57.4, 50.0, LEFT]], [[50.0, 50.0]])
    state, _ = run(GROUP, params, state, [[1.0, 0.0], [1.0, 0.0]], steps=60)
    assert float(state.pose[0, 0]) == pytest.approx(R, abs=1e-5)
    assert float(state.targets[0, 0]) == pytest.approx(5.0, abs=1e-5)  # half width from x = 0
    assert float(state.pose[1, 0]) == pytest.approx(10.0 + R, abs=1e-4)  # against its face


# -- falls and the learner contract ---------------------------------------------------------


def test_a_fall_respawns_only_that_robot_and_ends_its_trajectory() -> None:
    params = params_for(GROUP)
    start = jnp.array([[20.0, 20.0, UP], [80.0, 20.0, UP]])
    # robot 0 rams robot 1 head on at full speed (gap 0.5, approach 1 > fall_speed 0.75)
    state = place(
        GROUP, params, [[50.0, 80.0, RIGHT], [55.5, 80.0, UP]], [[50.0, 40.0]], start=start
    )
    state, ts = run(GROUP, params, state, [[1.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(np.asarray(state.pose[0]), np.asarray(start[0]), atol=1e-6)
    assert float(state.pose[1, 1]) == pytest.approx(80.0)  # robot 1 stays up, not reset
    assert float(state.pose[1, 0]) > 55.0
    np.testing.assert_array_equal(np.asarray(ts.alive), [False, True])
    np.testing.assert_array_equal(np.asarray(ts.final_alive), [False, True])
    assert int(ts.info.falls) == 1
    np.testing.assert_allclose(np.asarray(ts.reward), [-1.0, -1.0])  # the group's −1
    assert not bool(ts.done)
    # down for fall_downtime = 1 step, then it acts again from its start pose
    state, ts = run(GROUP, params, state, [[1.0, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(np.asarray(ts.alive), [True, True])
    np.testing.assert_allclose(np.asarray(state.pose[0]), np.asarray(start[0]), atol=1e-6)
    state, ts = run(GROUP, params, state, [[1.0, 0.0], [0.0, 0.0]])
    assert float(state.pose[0, 1]) == pytest.approx(21.0)  # it drives again


def test_a_slow_bump_is_no_fall_and_individual_rewards_charge_the_faller() -> None:
    params = params_for(INDIVIDUAL)
    poses = [[50.0, 80.0, RIGHT], [55.5, 80.0, UP]]
    state = place(INDIVIDUAL, params, poses, [[50.0, 40.0]])
    state, ts = run(INDIVIDUAL, params, state, [[0.7, 0.0], [0.0, 0.0]])
    assert int(ts.info.falls) == 0
    np.testing.assert_array_equal(np.asarray(ts.alive), [True, True])
    state = place(INDIVIDUAL, params, poses, [[50.0, 40.0]])
    state, ts = run(INDIVIDUAL, params, state, [[1.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(np.asarray(ts.reward), [-1.0, 0.0])


def test_longer_downtime_and_stumbles() -> None:
    params = params_for(GROUP, stumble_prob=1.0, fall_downtime=3)
    state = place(GROUP, params, [[30.0, 30.0, UP], [70.0, 30.0, UP]], [[50.0, 70.0]])
    state, ts = run(GROUP, params, state, [[1.0, 0.0], [1.0, 0.0]])
    assert int(ts.info.falls) == 2
    np.testing.assert_allclose(np.asarray(ts.reward), [-2.0, -2.0])  # −1 per fall, shared
    for _ in range(2):  # down for two more steps: no further falls
        state, ts = run(GROUP, params, state, [[1.0, 0.0], [1.0, 0.0]])
        np.testing.assert_array_equal(np.asarray(ts.alive), [False, False])
        assert int(ts.info.falls) == 2
    state, ts = run(GROUP, params, state, [[1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(np.asarray(ts.alive), [True, True])


# -- rewards -------------------------------------------------------------------------------


def test_shaping_reward_by_hand() -> None:
    # facing (cos 90° + 1) / 2 = 0.5; |v − v*| = 0.5 of 1: (1 − 0.25)² = 0.5625
    value = shaping_reward(
        jnp.array([[0.0, 1.0]]), jnp.array([[0.5, 0.0]]), jnp.array([[1.0, 0.0]]), 1.0
    )
    assert float(value[0]) == pytest.approx(0.5 * 0.5625)
    # facing the target and matching the goal velocity: 1; standing still: 0
    ones = shaping_reward(
        jnp.array([[1.0, 0.0]] * 2),
        jnp.array([[1.0, 0.0], [0.0, 0.0]]),
        jnp.array([[1.0, 0.0]] * 2),
        1.0,
    )
    np.testing.assert_allclose(np.asarray(ones), [1.0, 0.0], atol=1e-6)


def test_shaping_in_the_step_group_mean_and_individual() -> None:
    # robot 0 faces the target at (80, 50) and drives at half speed: 1 · 0.5625;
    # robot 1 stands still facing away: 0
    poses = [[50.0, 50.0, RIGHT], [50.0, 20.0, LEFT]]
    for env, want in ((GROUP, [0.28125, 0.28125]), (INDIVIDUAL, [0.5625, 0.0])):
        params = params_for(env, shaping_scale=1.0)
        state = place(env, params, poses, [[80.0, 50.0]])
        _, ts = run(env, params, state, [[0.5, 0.0], [0.0, 0.0]])
        np.testing.assert_allclose(np.asarray(ts.reward), want, atol=1e-5)


def test_delivery_pays_100_and_respawns_or_removes_the_target() -> None:
    # the target's bottom face at y = 5.1 (centre 6.1, half height 1): one push of 1 down
    # with friction 0.5 puts it over the bottom goal strip (y ≤ 5)
    for env in (GROUP, INDIVIDUAL, REMOVE):
        params = params_for(env, target_friction=[0.5])
        state = place(env, params, [[50.0, 10.5, DOWN], [90.0, 90.0, UP]], [[50.0, 6.1]])
        state, ts = run(env, params, state, [[1.0, 0.0], [0.0, 0.0]])
        np.testing.assert_allclose(np.asarray(ts.reward), [100.0, 100.0], atol=1e-5)
        assert int(ts.info.deliveries) == 1 and bool(ts.info.delivered)
        if env.respawn_targets:
            box = np.asarray(params.spawn_box)
            centre = np.asarray(state.targets[0])
            assert box[0] <= centre[0] <= box[2] and box[1] <= centre[1] <= box[3]
            assert bool(state.active[0]) and not bool(ts.terminated)
        else:
            assert not bool(state.active[0]) and bool(ts.terminated)
            assert int(ts.info.targets_left) == 0


def test_carry_attaches_on_contact_and_delivers_at_the_goal() -> None:
    env, params = spacemarl.make("push-v0", "carry-to-goal", max_steps=40)
    assert isinstance(env, PushEnv)
    goals = jnp.array([[80.0, 45.0, 90.0, 55.0]])
    state = place(env, params, [[50.0, 50.0, RIGHT]], [[53.8, 50.0]], goals=goals)
    state, ts = run(env, params, state, [[1.0, 0.0]])
    assert int(state.carrier[0]) == 0
    np.testing.assert_allclose(np.asarray(state.targets[0]), np.asarray(state.pose[0, :2]))
    state, ts = run(env, params, state, [[1.0, 0.0]], steps=30)  # centre from 50.8 past 78.5
    assert bool(ts.terminated) and int(ts.info.deliveries) == 1


# -- faults, determinism, batching ---------------------------------------------------------


def test_removed_robots_leave_the_contacts_and_observe_zeros() -> None:
    params = params_for(GROUP, dead_at_start_prob=1.0)
    state, ts = GROUP.reset(jax.random.PRNGKey(3), params)
    np.testing.assert_array_equal(np.asarray(ts.alive), [False, False])
    np.testing.assert_array_equal(np.asarray(ts.obs), 0.0)
    # a working robot drives through where a removed one stands
    params = params_for(GROUP)
    state = place(
        GROUP,
        params,
        [[50.0, 80.0, RIGHT], [55.5, 80.0, UP]],
        [[50.0, 40.0]],
        working=jnp.array([True, False]),
    )
    state, ts = run(GROUP, params, state, [[1.0, 0.0], [1.0, 0.0]], steps=3)
    assert int(ts.info.falls) == 0 and int(ts.info.robots_working) == 1
    assert float(state.pose[0, 0]) == pytest.approx(53.0)
    np.testing.assert_allclose(np.asarray(state.pose[1]), [55.5, 80.0, UP], atol=1e-6)


def _rollout(env: PushEnv, params: Any, key: jax.Array, steps: int) -> Any:
    state, ts = env.reset(key, params)

    def body(carry: Any, k: jax.Array) -> Any:
        state, _ = carry
        k_act, k_step = jax.random.split(k)
        actions = jnp.where(
            jax.random.uniform(k_act) < 0.5,
            heuristic_policy(env, state, params),
            random_policy(env, k_act),
        )
        state, ts = env.step(k_step, state, actions, params)
        return (state, ts), (state.pose, ts.obs, ts.reward, ts.info)

    return jax.lax.scan(body, (state, ts), jax.random.split(key, steps))[1]


def test_batched_equals_unbatched_and_same_key_same_trajectory() -> None:
    env, params = spacemarl.make("push-v0", "push-multi", max_steps=12)
    assert isinstance(env, PushEnv)
    roll = jax.jit(lambda k: _rollout(env, params, k, 16))
    keys = jax.random.split(jax.random.PRNGKey(7), 3)
    batched = jax.jit(jax.vmap(lambda k: _rollout(env, params, k, 16)))(keys)
    for b in range(3):
        one = roll(keys[b])
        for got, want in zip(
            jax.tree_util.tree_leaves(batched), jax.tree_util.tree_leaves(one), strict=True
        ):
            np.testing.assert_allclose(np.asarray(got[b]), np.asarray(want), atol=1e-5)
    again = roll(keys[0])
    for a, b in zip(
        jax.tree_util.tree_leaves(roll(keys[0])), jax.tree_util.tree_leaves(again), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    poses = np.asarray(batched[0])
    assert not np.allclose(poses[0], poses[1])  # different keys, different episodes


def test_jit_equals_eager() -> None:
    params = params_for(GROUP, shaping_scale=1.0, stumble_prob=0.3)
    state, _ = GROUP.reset(jax.random.PRNGKey(5), params)
    actions = jnp.array([[1.0, 0.3], [0.6, -1.0]])
    key = jax.random.PRNGKey(9)
    eager = GROUP.step_env(key, state, actions, params)
    compiled = jax.jit(GROUP.step_env)(key, state, actions, params)
    for a, b in zip(
        jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(compiled), strict=True
    ):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-5)


# -- policies, validation, rendering -------------------------------------------------------


def test_heuristic_delivers_the_heavy_bar_and_random_does_not() -> None:
    # pre-registered: the heavy bar needs both robots pushing together, which a uniform
    # random pair does not do; the heuristic must average at least one delivery per episode
    env, params = spacemarl.make("push-v0", "push-heavy-15", max_steps=250)
    assert isinstance(env, PushEnv)

    def episode(key: jax.Array, heuristic: bool) -> jax.Array:
        state, ts = env.reset(key, params)

        def body(carry: Any, k: jax.Array) -> Any:
            state, _ = carry
            k_act, k_step = jax.random.split(k)
            act = heuristic_policy(env, state, params) if heuristic else random_policy(env, k_act)
            state, ts = env.step_once(k_step, state, act, params)
            return (state, ts), ts.info.deliveries

        return jax.lax.scan(body, (state, ts), jax.random.split(key, 250))[1][-1]

    keys = jax.random.split(jax.random.PRNGKey(11), 8)
    smart = np.asarray(jax.jit(jax.vmap(lambda k: episode(k, True)))(keys))
    rand = np.asarray(jax.jit(jax.vmap(lambda k: episode(k, False)))(keys))
    assert smart.mean() >= 1.0, smart
    assert rand.mean() < smart.mean(), (rand, smart)


def test_bad_parameters_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"PushParams\.robot_radius"):
        spacemarl.make("push-v0", robot_radius=-1.0)
    with pytest.raises(ValueError, match=r"PushParams\.target_size has shape \(2, 2\)"):
        spacemarl.make("push-v0", target_size=[[1.0, 1.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match=r"PushEnv\.reward"):
        spacemarl.make("push-v0", reward="shared")
    with pytest.raises(ValueError, match="unknown setting 'mass'"):
        spacemarl.make("push-v0", mass=10.0)
    with pytest.raises(ValueError, match=r"PushParams\.spawn_box"):
        spacemarl.make("push-v0", spawn_box=[50.0, 10.0, 20.0, 90.0])


def test_presets_set_the_seed_tasks() -> None:
    needed = {}
    for preset in spec("push-v0").presets:
        env, params = spacemarl.make("push-v0", preset)
        needed[preset] = (env.num_agents, (np.floor(params.target_friction) + 1).tolist())
    assert needed["push-multi"] == (3, [1.0, 1.0, 2.0, 2.0, 3.0, 3.0])
    assert needed["push-heavy-10"] == (2, [1.0])
    assert needed["push-heavy-15"] == needed["push-heavy-20"] == (2, [2.0])
    assert needed["transport-like"] == (4, [3.0])
    # resizing falls back to arrays that fit
    env, params = spacemarl.make("push-v0", "push-heavy-15", num_agents=3)
    assert np.shape(params.start_poses) == (3, 3)


def test_render_frame_and_gif(tmp_path: Any) -> None:
    from spacemarl.style import save_gif

    env, params = spacemarl.make("push-v0", "push-multi")
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    renderer = spec("push-v0").renderer
    assert renderer is not None
    frame = renderer(env, params, [state, state])
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something is drawn
    path = save_gif([frame, env.render(state, params)], tmp_path / "push.gif", fps=4)
    assert (tmp_path / "push.gif").stat().st_size > 0 and path.endswith(".gif")

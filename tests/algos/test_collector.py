"""The rollout collector: hand-worked corridor and posthumous rollouts (which time step every
field comes from across an auto-reset), time-outs, deaths, recorded extras, carries reset at
episode ends, memory estimate, jit == eager, same key → same rollout, vmap over seeds."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.common.collector import (
    Collector,
    Transition,
    act_sampler,
    tree_nbytes,
)
from spacemarl.algos.common.distributions import MaskedCategorical
from spacemarl.core.registry import make
from spacemarl.core.types import TimeStep
from spacemarl.envs.toy.corridor import DASH, LEFT, RIGHT

Array = jax.Array
KEY = jax.random.PRNGKey(0)


def constant_sampler(action: int) -> Any:
    """Every agent of every environment plays ``action``; nothing recorded."""

    def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
        return jnp.full(ts.reward.shape, action, jnp.int32), (), carry

    return sample


def start(env_id: str, preset: str, num_envs: int = 1, **kw: Any) -> tuple[Any, Collector]:
    """The parameters of a registered environment and a collector recording everything."""
    env, params = make(env_id, preset, **kw)
    return params, Collector(env, num_envs, record_team_state=True)


def test_corridor_rollout_by_hand_across_an_auto_reset() -> None:
    # one agent walks right: cells 0 → 1 → 2 → 3 → 4 (the goal, step 4 terminates), then the
    # auto-reset puts it back on cell 0 and it walks on: 0 → 1 → 2
    params, collector = start("corridor-v0", "default", num_envs=2)
    loop = collector.start(KEY, KEY, params)
    loop, tr = jax.jit(collector.collect, static_argnums=(1, 3))(
        loop, constant_sampler(RIGHT), params, 7
    )
    cells = np.argmax(np.asarray(tr.obs[:, :, 0]), axis=-1)  # (T, E)
    reached = np.argmax(np.asarray(tr.final_obs[:, :, 0]), axis=-1)
    np.testing.assert_array_equal(cells[:, 0], [0, 1, 2, 3, 0, 1, 2])
    np.testing.assert_array_equal(reached[:, 0], [1, 2, 3, 4, 1, 2, 3])
    np.testing.assert_array_equal(cells[:, 0], cells[:, 1])  # the same deterministic episode
    np.testing.assert_array_equal(np.asarray(tr.terminated[:, 0]), [0, 0, 0, 1, 0, 0, 0])
    assert not np.any(np.asarray(tr.truncated))
    np.testing.assert_array_equal(np.asarray(tr.done), np.asarray(tr.terminated))
    # −0.1 per step before the goal, +1 on the step that reaches it: 1 − 0.1 = 0.9
    np.testing.assert_allclose(
        np.asarray(tr.rewards[:, 0, 0]), [-0.1, -0.1, -0.1, 0.9, -0.1, -0.1, -0.1], atol=1e-6
    )
    # the dash is forbidden on cell 2: acted on at t = 2 and t = 6, reached at t = 1 and t = 5
    dash_ok = np.asarray(tr.action_mask[:, 0, 0, DASH])
    final_dash_ok = np.asarray(tr.final_action_mask[:, 0, 0, DASH])
    np.testing.assert_array_equal(dash_ok, [1, 1, 0, 1, 1, 1, 0])
    np.testing.assert_array_equal(final_dash_ok, [1, 0, 1, 1, 1, 0, 1])
    np.testing.assert_array_equal(np.asarray(tr.actions), RIGHT)
    assert tr.actions.shape == (7, 2, 1) and tr.obs.shape == (7, 2, 1, 5)
    # global state: the position / goal cell (4) of the state acted on and of the state reached
    np.testing.assert_allclose(np.asarray(tr.global_state[:, 0, 0, 0]), cells[:, 0] / 4)
    np.testing.assert_allclose(np.asarray(tr.final_global_state[:, 0, 0, 0]), reached[:, 0] / 4)
    # the loop: 7 team transitions per environment, one finished episode each (return 0.6)
    assert int(loop.env_steps) == 14
    loop, metrics = loop.take_metrics()
    assert int(metrics.finished) == 2
    np.testing.assert_allclose(np.asarray(metrics.returns), [0.6], atol=1e-6)
    assert float(metrics.lengths) == 4.0
    assert int(loop.episodes.window_finished) == 0
    np.testing.assert_array_equal(np.asarray(loop.episodes.running_length), [3, 3])


def test_a_time_out_keeps_the_ending_episodes_final_fields() -> None:
    # standing still on cell 0 (left is a wall): truncated after max_steps = 3
    params, collector = start("corridor-v0", "default", max_steps=3)
    loop = collector.start(KEY, KEY, params)
    _, tr = collector.collect(loop, constant_sampler(LEFT), params, 4)
    np.testing.assert_array_equal(np.asarray(tr.truncated[:, 0]), [0, 0, 1, 0])
    np.testing.assert_array_equal(np.asarray(tr.terminated[:, 0]), [0, 0, 0, 0])
    np.testing.assert_array_equal(np.asarray(tr.done[:, 0]), [0, 0, 1, 0])
    np.testing.assert_array_equal(np.asarray(tr.final_obs[2, 0, 0]), [1, 0, 0, 0, 0])


def test_posthumous_deaths_final_alive_and_state_before_the_reset() -> None:
    # 2 agents, agent 0 the pioneer, horizon 3; both play the decision worth 1
    params, collector = start("posthumous-v0", "default")
    loop = collector.start(KEY, KEY, params)
    _, tr = collector.collect(loop, constant_sampler(1), params, 4)
    alive = np.asarray(tr.alive[:, 0])
    final_alive = np.asarray(tr.final_alive[:, 0])
    # t = 0: both act, the pioneer dies on the step; t = 1, 2: the survivor alone; the episode
    # terminates at t = 2 (its final_alive still the ending episode's); t = 3: a new episode
    np.testing.assert_array_equal(alive, [[1, 1], [0, 1], [0, 1], [1, 1]])
    np.testing.assert_array_equal(final_alive, [[0, 1], [0, 1], [0, 1], [0, 1]])
    np.testing.assert_array_equal(np.asarray(tr.terminated[:, 0]), [0, 0, 1, 0])
    # the team reward is paid after the pioneer's death, to the survivor only
    np.testing.assert_allclose(np.asarray(tr.rewards[:, 0]), [[0, 0], [0, 0], [0, 1], [0, 0]])
    # global state row: step one-hot (4), alive (2), decided, pending. At the terminal step the
    # reached state is the ending episode's (step 3, pioneer dead, decided, pending 1); the next
    # step acts on the fresh episode's (step 0, both alive)
    np.testing.assert_array_equal(
        np.asarray(tr.final_global_state[2, 0, 0]), [0, 0, 0, 1, 0, 1, 1, 1]
    )
    np.testing.assert_array_equal(np.asarray(tr.global_state[3, 0, 0]), [1, 0, 0, 0, 1, 1, 0, 0])
    # the team state is the one shared row
    np.testing.assert_array_equal(np.asarray(tr.team_state), np.asarray(tr.global_state[:, :, 0]))
    np.testing.assert_array_equal(
        np.asarray(tr.final_team_state), np.asarray(tr.final_global_state[:, :, 0])
    )


def logits_of(obs: Array) -> Array:
    """A fixed policy's logits for the corridor: (…, 5) one-hot → (…, 3)."""
    table = jnp.array(
        [[0.0, 1.0, 2.0], [0.5, 0.0, 1.0], [2.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]
    )
    return obs @ table


def test_extras_are_recorded_per_step() -> None:
    params, collector = start("corridor-v0", "team", num_envs=3)

    def sample(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
        dist = MaskedCategorical.create(logits_of(ts.obs), ts.action_mask)
        actions = dist.sample(key)
        return actions, {"log_prob": dist.log_prob(actions), "time": ts.obs[..., 0]}, carry

    loop = collector.start(KEY, jax.random.PRNGKey(1), params)
    _, tr = collector.collect(loop, sample, params, 6)
    assert tr.extras["log_prob"].shape == (6, 3, 2)
    want = MaskedCategorical.create(logits_of(tr.obs), tr.action_mask).log_prob(tr.actions)
    np.testing.assert_allclose(np.asarray(tr.extras["log_prob"]), np.asarray(want), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(tr.extras["time"]), np.asarray(tr.obs[..., 0]))
    # sampling respected the masks: no dash from cell 2
    dash = np.asarray(tr.actions) == DASH
    assert not np.any(dash & ~np.asarray(tr.action_mask[..., DASH]))


def test_the_carry_restarts_with_every_episode() -> None:
    # the carry counts steps since the episode began, from 10; point-goal truncates at 3 steps
    params, collector = start("point-goal-v0", "single", num_envs=2, max_steps=3)

    def sample(ts: TimeStep, key: Array, carry: Array) -> tuple[Array, Any, Any]:
        actions = jnp.zeros((*ts.reward.shape, 2), jnp.float32)
        return actions, carry, carry + 1

    loop = collector.start(KEY, KEY, params, carry=jnp.int32(10))
    loop, tr = collector.collect(loop, sample, params, 7)
    np.testing.assert_array_equal(np.asarray(tr.extras[:, 0]), [10, 11, 12, 10, 11, 12, 10])
    np.testing.assert_array_equal(np.asarray(tr.extras[:, 1]), [10, 11, 12, 10, 11, 12, 10])
    np.testing.assert_array_equal(np.asarray(loop.carry), [11, 11])
    assert int(loop.initial_carry) == 10


def test_act_sampler_gives_every_environment_its_own_key() -> None:
    params, collector = start("corridor-v0", "team", num_envs=8)

    def act(obs: Array, key: Array, mask: Array, carry: Any) -> tuple[Array, Any]:
        return MaskedCategorical.create(jnp.zeros(mask.shape), mask).sample(key), carry

    loop = collector.start(KEY, jax.random.PRNGKey(3), params)
    _, tr = collector.collect(loop, act_sampler(act), params, 5)
    assert tr.extras == ()
    first = np.asarray(tr.actions[0])  # (E, N) uniform draws on the first step
    assert len({tuple(row) for row in first}) > 1  # not one draw copied to all environments
    dash = np.asarray(tr.actions) == DASH
    assert not np.any(dash & ~np.asarray(tr.action_mask[..., DASH]))


def random_sampler(ts: TimeStep, key: Array, carry: Any) -> tuple[Array, Any, Any]:
    """Uniform over the allowed actions."""
    dist = MaskedCategorical.create(jnp.zeros(ts.action_mask.shape), ts.action_mask)
    return dist.sample(key), (), carry


def _assert_same(a: Any, b: Any, exact: bool = True) -> None:
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb, strict=True):
        x, y = np.asarray(x), np.asarray(y)
        if exact or not np.issubdtype(x.dtype, np.floating):
            np.testing.assert_array_equal(x, y)
        else:
            np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)


def test_jit_eager_same_key_and_vmap_over_seeds() -> None:
    params, collector = start("posthumous-v0", "team", num_envs=3)

    def rollout(key: Array) -> tuple[Any, Transition]:
        loop = collector.start(key, jax.random.fold_in(key, 1), params)
        return collector.collect(loop, random_sampler, params, 6)

    jitted = jax.jit(rollout)
    _assert_same(rollout(KEY), jitted(KEY), exact=False)
    _assert_same(jitted(KEY), jitted(KEY))
    keys = jax.random.split(KEY, 3)
    batched = jax.jit(jax.vmap(rollout))(keys)
    for i in range(3):
        _assert_same(jax.tree_util.tree_map(lambda x, i=i: x[i], batched), jitted(keys[i]), False)
    assert not np.array_equal(np.asarray(batched[1].actions[0]), np.asarray(batched[1].actions[1]))


def test_rollout_bytes_and_optional_fields() -> None:
    env, params = make("corridor-v0", "team")
    full = Collector(env, 4, record_team_state=True)
    slim = Collector(env, 4, record_global_state=False)
    loop = full.start(KEY, KEY, params)
    _, tr = full.collect(loop, random_sampler, params, 5)
    assert full.rollout_bytes(random_sampler, params, 5) == tree_nbytes(tr)
    _, tr_slim = slim.collect(slim.start(KEY, KEY, params), random_sampler, params, 5)
    assert tr_slim.global_state is None and tr_slim.team_state is None
    # per step and environment, 2 agents: obs + final_obs 2 × 2 × 5 float32 = 80 bytes, two
    # masks 2 × 2 × 3 bools = 12, alive + final_alive 4, int32 actions 8, float32 rewards 8,
    # terminated + truncated 2: 114 bytes. The global state adds two (2, 2) float32 arrays (32)
    # and the team state two (4,) float32 vectors (32)
    assert tree_nbytes(tr_slim) == 5 * 4 * 114
    assert tree_nbytes(tr) == 5 * 4 * (114 + 32 + 32)
    assert slim.rollout_bytes(random_sampler, params, 5, n_seeds=3) == 3 * 5 * 4 * 114


def test_bad_sizes_are_refused_by_name() -> None:
    env, params = make("corridor-v0", "default")
    with pytest.raises(ValueError, match=r"Collector.num_envs = 0"):
        Collector(env, 0)
    collector = Collector(env, 1)
    with pytest.raises(ValueError, match=r"Collector.collect.length = 0"):
        collector.collect(collector.start(KEY, KEY, params), random_sampler, params, 0)

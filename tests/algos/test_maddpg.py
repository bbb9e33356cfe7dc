"""MADDPG / MATD3: the per-agent Q with one's own action swapped in against a loop over agents,
the TD target by hand (termination, time-out bootstrap, twin minimum), the replay holding each
team step once with the reached (pre-reset) state at time-outs, soft and delayed target
updates, masked discrete actions, the exploration schedule and config errors. Learning is
checked by the known answers (point-goal-v0 and a coordination matrix game) that
tests/algos/test_conformance.py solves through check_algorithm for both names."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the toy environments)
from spacemarl.algos.api import algorithm_spec, make_config
from spacemarl.algos.common.replay import replay_sample
from spacemarl.algos.maddpg import MADDPG, MATD3, MADDPGConfig, MATD3Config, ReplayItem
from spacemarl.core.registry import make

KEY = jax.random.PRNGKey(0)

SMALL = {
    "num_envs": 2,
    "steps_per_update": 5,
    "total_updates": 20,
    "batch_size": 8,
    "learning_starts": 10,
    "actor_hidden_sizes": (8,),
    "critic_hidden_sizes": (8,),
}


def point_goal(cls: type[MADDPG] = MADDPG, **fields: object) -> MADDPG:
    env, _ = make("point-goal-v0", "team")
    return cls(env, make_config(cls.name, {**SMALL, **fields}))


def test_both_names_are_registered_with_their_defaults() -> None:
    assert algorithm_spec("maddpg").cls is MADDPG and algorithm_spec("matd3").cls is MATD3
    maddpg, matd3 = MADDPGConfig(), MATD3Config()
    assert (maddpg.twin_critics, maddpg.policy_delay, maddpg.target_noise) == (False, 1, 0.0)
    assert (matd3.twin_critics, matd3.policy_delay, matd3.target_noise) == (True, 2, 0.2)
    # the reference's settings (Lowe et al. 2017)
    assert (maddpg.actor_learning_rate, maddpg.gamma, maddpg.batch_size) == (1e-2, 0.95, 1024)
    assert (maddpg.tau, maddpg.max_grad_norm, maddpg.learning_starts) == (0.01, 0.5, 1024 * 25)
    assert maddpg.actor_hidden_sizes == (64, 64) and maddpg.steps_per_update == 100


def test_own_action_q_matches_a_loop_over_agents() -> None:
    algo = point_goal()
    state = algo.init(KEY, algo.env.default_params())
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(1), 3)
    b, n, s, a = 5, algo.env.num_agents, algo.state_dim, algo.action_dim
    gs = jax.random.normal(k1, (b, n, s))
    replayed = jax.random.uniform(k2, (b, n, a), minval=-1, maxval=1)
    own = jax.random.uniform(k3, (b, n, a), minval=-1, maxval=1)
    got = np.asarray(algo.own_action_q(state.critic_params, gs, replayed, own))
    first = jax.tree_util.tree_map(lambda x: x[0], state.critic_params)
    for i in range(n):
        joint = replayed.at[:, i].set(own[:, i])  # agent i's own action, the others replayed
        want = np.asarray(algo.critic.apply(first, gs, joint))[:, i]
        np.testing.assert_allclose(got[:, i], want, rtol=1e-5, atol=1e-6)


def batch_of(algo: MADDPG, terminated: list[bool]) -> ReplayItem:
    n, b = algo.env.num_agents, len(terminated)
    k = jax.random.split(jax.random.PRNGKey(2), 4)
    return ReplayItem(
        obs=jax.random.normal(k[0], (b, n, algo.obs_dim)),
        action_mask=jnp.ones((b, n, 1), bool),
        global_state=jax.random.normal(k[1], (b, n, algo.state_dim)),
        actions=jax.random.uniform(k[2], (b, n, 2), minval=-1, maxval=1),
        rewards=jnp.tile(jnp.array([[1.0], [-2.0]]), (1, n)),
        next_obs=jax.random.normal(k[3], (b, n, algo.obs_dim)),
        next_action_mask=jnp.ones((b, n, 1), bool),
        next_global_state=jax.random.normal(k[0], (b, n, algo.state_dim)),
        terminated=jnp.asarray(terminated),
        alive=jnp.ones((b, n), bool),
    )


@pytest.mark.parametrize("cls", [MADDPG, MATD3])
def test_td_target_by_hand(cls: type[MADDPG]) -> None:
    # no target noise so the target actions are the target actors' tanh outputs exactly
    algo = point_goal(cls, target_noise=0.0)
    state = algo.init(KEY, algo.env.default_params())
    batch = batch_of(algo, [True, False])  # row 0 terminated, row 1 a time-out / ongoing
    y = np.asarray(algo.td_target(state, batch, KEY))
    next_actions = jnp.tanh(algo.actor.apply(state.target_actor_params, batch.next_obs))
    q_next = np.asarray(
        algo.q_values(state.target_critic_params, batch.next_global_state, next_actions)
    )
    assert q_next.shape == (algo.num_critics, 2, 3)
    np.testing.assert_allclose(y[0], 1.0)  # r, no bootstrap past a termination
    np.testing.assert_allclose(y[1], -2.0 + 0.95 * q_next.min(0)[1], rtol=1e-5, atol=1e-6)
    if cls is MATD3:  # two differently initialised critics: the minimum is not the first
        assert algo.num_critics == 2 and not np.allclose(q_next[0], q_next[1])


def test_replay_holds_each_team_step_once_and_time_outs_keep_the_reached_state() -> None:
    # point-goal truncates at 10 steps: 10 steps per update end every episode in the last row
    algo = point_goal(steps_per_update=10, total_updates=3, learning_starts=1_000)
    params = algo.env.default_params()
    state = algo.init(KEY, params)
    run = jax.jit(algo.update)
    state, metrics = run(state)
    state, metrics = run(state)
    buf = state.buffer
    assert int(buf.size) == 2 * 10 * 2 == int(state.loop.env_steps)
    assert buf.capacity == 3 * 10 * 2  # min(capacity, updates × steps × envs)
    data = jax.tree_util.tree_map(np.asarray, buf.data)
    rows = np.arange(40).reshape(2, 10, 2)  # (update, t, env): row t · E + e per update
    # every step's next observation is the following step's observation …
    np.testing.assert_array_equal(data.next_obs[rows[:, :-1]], data.obs[rows[:, 1:]])
    # … except at the time-out: the reached state of the ending episode, not the new episode
    last, first = data.next_obs[rows[0, -1]], data.obs[rows[1, 0]]
    assert not np.allclose(last, first)
    assert not data.terminated.any()  # a time-out is not a termination: it bootstraps
    # the stored next global state is the reached one, consistent with the stored obs
    np.testing.assert_array_equal(
        data.next_global_state[rows[:, :-1]], data.global_state[rows[:, 1:]]
    )
    assert int(metrics.episodes.finished) == 2
    assert float(metrics.learner.critic_loss) == 0.0  # 40 < learning_starts: no step yet


def test_soft_targets_and_matd3_delays_actor_and_targets() -> None:
    for cls, delay in ((MADDPG, 1), (MATD3, 2)):
        algo = point_goal(cls, steps_per_update=5, learning_starts=10)
        state = algo.init(KEY, algo.env.default_params())
        update = jax.jit(algo.update)
        state, _ = update(state)  # 10 transitions stored, one gradient step taken
        before = state
        state, _ = update(before)
        assert int(before.gradient_steps) == 1 and int(state.gradient_steps) == 2
        leaves = jax.tree_util.tree_leaves
        moved = any(
            not np.array_equal(a, b)
            for a, b in zip(leaves(state.actor_params), leaves(before.actor_params), strict=True)
        )
        assert moved  # step 2 updates the actors for delay 1 and 2 alike
        for online, target, old in (
            (state.actor_params, state.target_actor_params, before.target_actor_params),
            (state.critic_params, state.target_critic_params, before.target_critic_params),
        ):
            for o, t, p in zip(leaves(online), leaves(target), leaves(old), strict=True):
                np.testing.assert_allclose(t, 0.01 * o + 0.99 * p, rtol=1e-5, atol=1e-7)
        # the first step: MADDPG moved actors and targets, MATD3 (delay 2) left them alone
        init = algo.init(KEY, algo.env.default_params())
        same_actor = all(
            np.array_equal(a, b)
            for a, b in zip(leaves(before.actor_params), leaves(init.actor_params), strict=True)
        )
        same_target = all(
            np.array_equal(a, b)
            for a, b in zip(
                leaves(before.target_critic_params), leaves(init.target_critic_params), strict=True
            )
        )
        assert same_actor == same_target == (delay == 2)


def test_masked_discrete_actions_are_never_taken_or_valued() -> None:
    env, params = make("matrix-game-v0", "climbing")
    algo = MADDPG(env, make_config("maddpg", SMALL))
    state = algo.init(KEY, params)
    mask = jnp.array([[True, False, True], [False, False, True]])
    raw = jnp.zeros((64, 2, 3))
    keys = jax.random.split(KEY, 64)
    explored = jax.vmap(lambda k, r: algo.explore_actions(r, mask, k, jnp.float32(0.0)))(keys, raw)
    assert not np.any(np.asarray(mask)[np.arange(2), np.asarray(explored)] == False)  # noqa: E712
    assert set(np.asarray(explored[:, 0]).tolist()) == {0, 2} and set(
        np.asarray(explored[:, 1]).tolist()
    ) == {2}
    features = algo.policy_features(raw[0], mask, KEY)
    np.testing.assert_array_equal(np.asarray(features)[~np.asarray(mask)], 0.0)
    assert np.asarray(
        algo.greedy_actions(jnp.array([[5.0, 9.0, 1.0], [9.0, 5.0, 1.0]]), mask)
    ).tolist() == [0, 2]
    act = algo.make_policy(algo.policy_params(state), deterministic=False)
    taken, _ = act(jnp.ones((2, 1)), KEY, mask, ())
    assert bool(mask[0, taken[0]]) and int(taken[1]) == 2


def test_continuous_exploration_is_annealed_and_stays_in_the_box() -> None:
    algo = point_goal(
        exploration_std_start=0.5, exploration_std_end=0.1, exploration_decay_updates=4
    )
    stds = [float(algo.exploration_std(jnp.int32(u))) for u in (0, 2, 4, 9)]
    np.testing.assert_allclose(stds, [0.5, 0.3, 0.1, 0.1], rtol=1e-6)
    raw = jnp.full((1000, 3, 2), 3.0)  # tanh(3) ≈ 0.995: near the bound, noise must be clipped
    actions = np.asarray(algo.explore_actions(raw, jnp.ones((3, 1), bool), KEY, jnp.float32(0.5)))
    assert actions.min() >= -1.0 and actions.max() <= 1.0 and np.any(actions == 1.0)
    greedy = np.asarray(algo.greedy_actions(raw[:1], None))  # type: ignore[arg-type]
    np.testing.assert_allclose(greedy, np.tanh(3.0), rtol=1e-6)


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"exploration_std_end = 0\.5 must not exceed"):
        MADDPGConfig(exploration_std_start=0.1, exploration_std_end=0.5)
    with pytest.raises(ValueError, match=r"MADDPGConfig\.tau"):
        MADDPGConfig(tau=0.0)
    with pytest.raises(ValueError, match=r"MATD3Config\.policy_delay"):
        MATD3Config(policy_delay=0)
    with pytest.raises(ValueError, match="unknown config field"):
        make_config("matd3", {"twin_critic": True})
    assert dataclasses.asdict(make_config("matd3", {"policy_delay": 3}))["policy_delay"] == 3


def test_replay_sample_covers_only_stored_rows() -> None:
    algo = point_goal(steps_per_update=5, learning_starts=1_000)
    state = algo.init(KEY, algo.env.default_params())
    state, _ = jax.jit(algo.update)(state)
    batch = replay_sample(state.buffer, KEY, 256)
    # 10 rows stored out of 40 slots: unwritten slots hold all-False alive flags
    assert bool(jnp.all(batch.alive))

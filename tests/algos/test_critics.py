"""Centralised critics: the joint-action input layout by hand, death masking, shared and
per-agent critics against their MLPs, the attention critic's invariances and its two uses."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.critics import (
    AttentionCritic,
    CentralCritic,
    action_features,
    critic_inputs,
    death_mask,
)
from spacemarl.algos.common.networks import ValueMLP

KEY = jax.random.PRNGKey(0)


def test_critic_inputs_by_hand() -> None:
    # 2 agents, state rows [s0], [s1]; discrete actions 2 and 0 of 3: one-hot (0,0,1), (1,0,0)
    gs = jnp.array([[10.0], [20.0]])
    features = action_features(jnp.array([2, 0]), 3)
    np.testing.assert_array_equal(np.asarray(features), [[0, 0, 1], [1, 0, 0]])
    rows = np.asarray(critic_inputs(gs, features))
    np.testing.assert_array_equal(rows, [[10, 0, 0, 1, 1, 0, 0], [20, 0, 0, 1, 1, 0, 0]])
    # continuous actions pass through; leading batch axes are kept
    cont = jnp.arange(12.0).reshape(3, 2, 2)  # (batch, N, A)
    batch_rows = critic_inputs(jnp.zeros((3, 2, 1)), action_features(cont))
    assert batch_rows.shape == (3, 2, 5)
    np.testing.assert_array_equal(np.asarray(batch_rows[1, 0, 1:]), [4, 5, 6, 7])
    np.testing.assert_array_equal(np.asarray(critic_inputs(gs)), np.asarray(gs))


def test_death_mask_zeroes_dead_rows() -> None:
    gs = jnp.arange(6.0).reshape(3, 2) + 1.0
    out = np.asarray(death_mask(gs, jnp.array([True, False, True])))
    np.testing.assert_array_equal(out, [[1, 2], [0, 0], [5, 6]])


def test_shared_critic_with_joint_actions_is_its_mlp_on_the_rows() -> None:
    critic = CentralCritic(num_agents=2, state_dim=3, action_dim=2, hidden_sizes=(8,))
    params = critic.init(KEY)
    gs = jax.random.normal(jax.random.PRNGKey(1), (4, 2, 3))  # (batch, N, S)
    acts = jax.random.uniform(jax.random.PRNGKey(2), (4, 2, 2))
    values = critic.apply(params, gs, acts)
    assert values.shape == (4, 2)
    # the MLP on [state row, a_0, a_1, one-hot agent id]
    ids = jnp.broadcast_to(jnp.eye(2), (4, 2, 2))
    inputs = jnp.concatenate([critic_inputs(gs, acts), ids], axis=-1)
    want = ValueMLP((8,), "relu").apply(params, inputs)
    np.testing.assert_allclose(np.asarray(values), np.asarray(want), rtol=1e-6)
    # agent 0's value changes with agent 1's action (a joint-action critic)
    moved = critic.apply(params, gs, acts.at[:, 1].add(1.0))
    assert not np.allclose(np.asarray(moved[:, 0]), np.asarray(values[:, 0]))


def test_per_agent_critics_have_their_own_weights() -> None:
    critic = CentralCritic(num_agents=3, state_dim=2, share_parameters=False, hidden_sizes=(8,))
    params = critic.init(KEY)
    kernel = jax.tree_util.tree_leaves(params)[1]
    assert kernel.shape[0] == 3  # stacked: one set per agent
    gs = jnp.broadcast_to(jnp.array([0.5, -1.0]), (3, 2))  # the same row for every agent
    values = np.asarray(critic.apply(params, gs))
    assert len(set(np.round(values, 6))) == 3  # same input, different critics
    for i in range(3):
        own = jax.tree_util.tree_map(lambda p, i=i: p[i], params)
        want = ValueMLP((8,), "relu").apply(own, gs[i])
        np.testing.assert_allclose(values[i], float(want), rtol=1e-6)


def test_central_critic_errors() -> None:
    critic = CentralCritic(num_agents=2, state_dim=3)
    with pytest.raises(ValueError, match=r"action_dim = 0, so joint_actions must be None"):
        critic.apply(critic.init(KEY), jnp.zeros((2, 3)), jnp.zeros((2, 1)))
    with pytest.raises(ValueError, match=r"CentralCritic.state_dim = 0"):
        CentralCritic(num_agents=2, state_dim=0)
    with pytest.raises(ValueError, match=r"CentralCritic.activation = 'gelu'"):
        CentralCritic(num_agents=2, state_dim=1, activation="gelu")
    with pytest.raises(ValueError, match=r"agree up to the last axis"):
        critic_inputs(jnp.zeros((2, 3)), jnp.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"n_actions = 3 is for integer actions"):
        action_features(jnp.zeros((2,)), 3)


def test_attention_critic_value_and_baseline() -> None:
    critic = AttentionCritic(embed_dim=8, num_heads=2, hidden_sizes=(16,))
    n, d_obs, d_act = 4, 3, 2
    obs = jax.random.normal(jax.random.PRNGKey(1), (n, d_obs))
    acts = jax.random.normal(jax.random.PRNGKey(2), (n, d_act))
    alive = jnp.array([True, True, False, True])
    obs_act = jnp.concatenate([obs, acts], axis=-1)
    # both encoders exist after an init with both groups
    params = critic.init(KEY, obs[:1], alive[:1], obs_act[1:], alive[1:])
    assert {"obs_encoder", "obs_action_encoder", "attention", "value"} <= set(params["params"])
    value = critic.apply(params, obs, alive)
    assert value.shape == ()
    # permutation-invariant, and blind to dead agents (even NaN padding)
    perm = jnp.array([2, 0, 3, 1])
    np.testing.assert_allclose(
        float(critic.apply(params, obs[perm], alive[perm])), float(value), atol=1e-5
    )
    padded = obs.at[2].set(jnp.nan)
    assert float(critic.apply(params, padded, alive)) == float(value)
    # agent 0's baseline: its own observation, the others' observations and actions
    baseline = critic.apply(params, obs[:1], alive[:1], obs_act[1:], alive[1:])
    assert np.isfinite(float(baseline))
    changed = critic.apply(params, obs[:1], alive[:1], obs_act[1:].at[0, -1].add(1.0), alive[1:])
    assert float(changed) != float(baseline)  # another agent's action moves the baseline
    dead_changed = critic.apply(params, obs[:1], alive[:1], obs_act[1:].at[1].add(5.0), alive[1:])
    assert float(dead_changed) == float(baseline)  # agent 2 is dead
    # batched over (T, E) and finite with nobody alive
    batch = critic.apply(
        params, jnp.broadcast_to(obs, (3, 2, n, d_obs)), jnp.zeros((3, 2, n), bool)
    )
    assert batch.shape == (3, 2) and np.all(np.isfinite(np.asarray(batch)))
    with pytest.raises(ValueError, match=r"obs_actions needs obs_actions_mask"):
        critic.apply(params, obs[:1], alive[:1], obs_act[1:])

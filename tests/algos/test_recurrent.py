"""The GRU pieces: the cell against a plain-NumPy GRU, the episode reset, the scan over time
against step-by-step calls, episode starts from ``done``, shared vs per-agent team networks."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.networks import OrthoMLP, ValueMLP
from spacemarl.algos.common.recurrent import (
    RecurrentNetwork,
    RecurrentTeamNetwork,
    ResetGRU,
    episode_starts,
    unroll,
)

H, D = 4, 3


def np_gru(params: dict, h: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Flax's GRUCell equations (Cho et al. 2014, with the reset gate on the hidden
    projection's output), in float64."""
    p = jax.tree_util.tree_map(lambda a: np.asarray(a, np.float64), params)

    def dense(name: str, v: np.ndarray, bias: bool) -> np.ndarray:
        out = v @ p[name]["kernel"]
        return out + p[name]["bias"] if bias else out

    sig = lambda z: 1 / (1 + np.exp(-z))  # noqa: E731
    r = sig(dense("ir", x, True) + dense("hr", h, False))
    z = sig(dense("iz", x, True) + dense("hz", h, False))
    n = np.tanh(dense("in", x, True) + r * dense("hn", h, True))
    return (1 - z) * n + z * h


def _gru() -> tuple[ResetGRU, Any]:
    gru = ResetGRU(H)
    params = gru.init(jax.random.PRNGKey(0), jnp.zeros((H,)), jnp.zeros((D,)))
    return gru, params


def test_gru_step_equals_numpy_reference() -> None:
    gru, params = _gru()
    rng = np.random.default_rng(1)
    h = rng.normal(size=(5, H)).astype(np.float32)
    x = rng.normal(size=(5, D)).astype(np.float32)
    new, out = gru.apply(params, jnp.asarray(h), jnp.asarray(x))
    want = np_gru(params["params"]["cell"], h.astype(np.float64), x.astype(np.float64))
    np.testing.assert_allclose(np.asarray(new), want, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(new), np.asarray(out))


def test_reset_zeroes_the_carry_before_the_step_row_by_row() -> None:
    gru, params = _gru()
    rng = np.random.default_rng(2)
    h = jnp.asarray(rng.normal(size=(3, H)), jnp.float32)
    x = jnp.asarray(rng.normal(size=(3, D)), jnp.float32)
    reset = jnp.array([True, False, True])
    got, _ = gru.apply(params, h, x, reset)
    fresh, _ = gru.apply(params, jnp.zeros((3, H)), x)
    kept, _ = gru.apply(params, h, x)
    np.testing.assert_array_equal(np.asarray(got[0]), np.asarray(fresh[0]))
    np.testing.assert_array_equal(np.asarray(got[2]), np.asarray(fresh[2]))
    np.testing.assert_array_equal(np.asarray(got[1]), np.asarray(kept[1]))
    # and the reset matters: the carried state differs from the fresh one
    assert not np.allclose(np.asarray(fresh[1]), np.asarray(kept[1]))
    with pytest.raises(ValueError, match="hidden_size"):
        gru.apply(params, jnp.zeros((3, H + 1)), x)


def test_episode_starts_from_done() -> None:
    done = jnp.array([[False, True], [True, False], [False, False], [True, True]])
    want = [[False, False], [False, True], [True, False], [False, False]]
    np.testing.assert_array_equal(np.asarray(episode_starts(done)), want)


def test_unroll_equals_step_by_step_and_a_reset_forgets_the_past() -> None:
    net = RecurrentNetwork((8,), H, ValueMLP(()))
    params = net.init(jax.random.PRNGKey(3), jnp.zeros((H,)), jnp.zeros((D,)), jnp.zeros((), bool))
    rng = np.random.default_rng(4)
    T, B = 6, 2
    xs = jnp.asarray(rng.normal(size=(T, B, D)), jnp.float32)
    done = jnp.zeros((T, B), bool).at[2, 0].set(True)  # env 0's episode ends at step 2
    resets = episode_starts(done)
    carry0 = jnp.asarray(rng.normal(size=(B, H)), jnp.float32)

    def step(c: jax.Array, x: jax.Array, r: jax.Array) -> Any:
        return net.apply(params, c, x, r)

    last, values = unroll(step, carry0, xs, resets)
    assert values.shape == (T, B)
    c, by_hand = carry0, []
    for t in range(T):
        c, v = step(c, xs[t], resets[t])
        by_hand.append(v)
    np.testing.assert_allclose(
        np.asarray(values), np.asarray(jnp.stack(by_hand)), rtol=1e-5, atol=1e-6
    )
    np.testing.assert_allclose(np.asarray(last), np.asarray(c), rtol=1e-5, atol=1e-6)
    # after the reset, env 0's values equal a fresh unroll of steps 3.. from zeros
    _, fresh = unroll(step, jnp.zeros((B, H)), xs[3:], jnp.zeros((T - 3, B), bool))
    np.testing.assert_allclose(
        np.asarray(values[3:, 0]), np.asarray(fresh[:, 0]), rtol=1e-5, atol=1e-6
    )
    assert not np.allclose(np.asarray(values[3:, 1]), np.asarray(fresh[:, 1]))
    # jit == eager
    jitted = jax.jit(lambda c0: unroll(step, c0, xs, resets))(carry0)[1]
    np.testing.assert_allclose(np.asarray(jitted), np.asarray(values), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("share", [True, False])
def test_team_network_shared_and_per_agent(share: bool) -> None:
    n_agents, n_actions = 3, 2
    net = RecurrentNetwork((8,), H, OrthoMLP((), n_actions, final_gain=0.01))
    team = RecurrentTeamNetwork(net, n_agents, D, H, share, agent_ids=share)
    params = team.init(jax.random.PRNGKey(5))
    leaves = jax.tree_util.tree_leaves(params)
    if not share:
        assert all(leaf.shape[0] == n_agents for leaf in leaves)
    rng = np.random.default_rng(6)
    obs = jnp.asarray(rng.normal(size=(7, n_agents, D)), jnp.float32)
    carry = team.initial_carry((7,))
    assert carry.shape == (7, n_agents, H)
    new, logits = team.apply(params, carry, obs)
    assert new.shape == (7, n_agents, H) and logits.shape == (7, n_agents, n_actions)
    # agent i's row is the module with agent i's parameters (per agent) or with the shared
    # parameters and id i (shared)
    for i in range(n_agents):
        p_i = params if share else jax.tree_util.tree_map(lambda leaf, i=i: leaf[i], params)
        x_i = obs[:, i]
        if share:
            x_i = jnp.concatenate([x_i, jnp.broadcast_to(jnp.eye(n_agents)[i], (7, n_agents))], -1)
        c_i, l_i = net.apply(p_i, carry[:, i], x_i, jnp.zeros((7,), bool))
        np.testing.assert_allclose(np.asarray(new[:, i]), np.asarray(c_i), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(logits[:, i]), np.asarray(l_i), rtol=1e-5, atol=1e-7)
    # one reset flag per team resets every agent of that team
    team_reset = jnp.array([True] + [False] * 6)
    got, _ = team.apply(params, new, obs, team_reset)
    from_zero, _ = team.apply(params, carry, obs)
    np.testing.assert_array_equal(np.asarray(got[0]), np.asarray(from_zero[0]))
    kept, _ = team.apply(params, new, obs)
    np.testing.assert_array_equal(np.asarray(got[1:]), np.asarray(kept[1:]))
    with pytest.raises(ValueError, match="num_agents, obs_dim"):
        team.apply(params, carry, obs[..., :-1])

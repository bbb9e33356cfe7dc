"""Orthogonally initialised MLPs: the kernels' orthogonality and gains, zero biases, the forward
pass against NumPy, a 0.01-gain policy head gives a near-uniform first policy, the Gaussian
actor's heads; the older networks keep their shapes."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.distributions import MaskedCategorical
from spacemarl.algos.common.networks import MLP, ActorCritic, GaussianActor, OrthoMLP, ValueMLP

KEY = jax.random.PRNGKey(0)


def _layers(params: dict) -> list[dict]:
    dense = params["params"]
    return [dense[f"Dense_{i}"] for i in range(len(dense))]


def test_kernels_are_orthogonal_with_their_gains_and_biases_zero() -> None:
    net = OrthoMLP((8, 4), 3, final_gain=0.01)
    params = net.init(KEY, jnp.zeros(5))
    kernels = [np.asarray(layer["kernel"], np.float64) for layer in _layers(params)]
    assert [k.shape for k in kernels] == [(5, 8), (8, 4), (4, 3)]
    # (5, 8): rows orthogonal, W Wᵀ = 2 I; (8, 4) and (4, 3): columns, Wᵀ W = gain² I
    np.testing.assert_allclose(kernels[0] @ kernels[0].T, 2.0 * np.eye(5), atol=1e-5)
    np.testing.assert_allclose(kernels[1].T @ kernels[1], 2.0 * np.eye(4), atol=1e-5)
    np.testing.assert_allclose(kernels[2].T @ kernels[2], 1e-4 * np.eye(3), atol=1e-9)
    for layer in _layers(params):
        np.testing.assert_array_equal(np.asarray(layer["bias"]), 0.0)


def test_forward_pass_against_numpy() -> None:
    net = OrthoMLP((6,), 2, activation="relu")
    params = net.init(KEY, jnp.zeros(4))
    params = jax.tree_util.tree_map(lambda p: p + 0.1, params)  # non-zero biases too
    x = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (3, 4)))
    (w0, b0), (w1, b1) = [(np.asarray(d["kernel"]), np.asarray(d["bias"])) for d in _layers(params)]
    want = np.maximum(x @ w0 + b0, 0.0) @ w1 + b1
    np.testing.assert_allclose(np.asarray(net.apply(params, jnp.asarray(x))), want, rtol=1e-5)
    # a leading team axis is just a batch axis
    team = jnp.stack([jnp.asarray(x)] * 2)
    assert net.apply(params, team).shape == (2, 3, 2)


def test_small_final_gain_gives_a_near_uniform_first_policy() -> None:
    net = OrthoMLP((32, 32), 5, final_gain=0.01)
    params = net.init(KEY, jnp.zeros(7))
    obs = jax.random.normal(jax.random.PRNGKey(2), (64, 7))
    entropy = MaskedCategorical.create(net.apply(params, obs)).entropy()
    assert float(jnp.min(entropy)) > math.log(5) - 1e-3
    loud = OrthoMLP((32, 32), 5, final_gain=1.0)
    loud_entropy = MaskedCategorical.create(loud.apply(loud.init(KEY, jnp.zeros(7)), obs)).entropy()
    assert float(jnp.mean(loud_entropy)) < float(jnp.mean(entropy)) - 0.01


def test_value_mlp_and_layer_norm() -> None:
    value = ValueMLP((16,))
    params = value.init(KEY, jnp.zeros(3))
    out = value.apply(params, jnp.ones((4, 2, 3)))
    assert out.shape == (4, 2)
    normed = OrthoMLP((16,), 1, layer_norm=True)
    names = set(normed.init(KEY, jnp.zeros(3))["params"])
    assert names == {"Dense_0", "Dense_1", "LayerNorm_0"}
    with pytest.raises(ValueError, match=r"OrthoMLP.activation = 'gelu' is not allowed"):
        OrthoMLP((4,), 1, activation="gelu").init(KEY, jnp.zeros(3))


def test_gaussian_actor_heads() -> None:
    actor = GaussianActor((16,), action_dim=2, init_log_std=-0.5)
    params = actor.init(KEY, jnp.zeros(4))
    obs = jax.random.normal(jax.random.PRNGKey(3), (10, 4))
    mean, log_std = actor.apply(params, obs)
    assert mean.shape == (10, 2) and log_std.shape == (10, 2)
    np.testing.assert_allclose(np.asarray(log_std), -0.5)
    assert float(jnp.max(jnp.abs(mean))) < 0.1  # gain 0.01: means start near the box centre
    np.testing.assert_allclose(np.asarray(params["params"]["log_std"]), [-0.5, -0.5])
    wide = GaussianActor((16,), action_dim=2, init_log_std=10.0)
    _, clipped = wide.apply(wide.init(KEY, jnp.zeros(4)), obs)
    np.testing.assert_allclose(np.asarray(clipped), 2.0)  # log_std_max
    state_std = GaussianActor((16,), action_dim=2, state_std=True)
    s_params = state_std.init(KEY, jnp.zeros(4))
    assert "log_std" not in s_params["params"]
    s_mean, s_log_std = state_std.apply(s_params, obs)
    assert s_mean.shape == s_log_std.shape == (10, 2)
    assert not np.allclose(np.asarray(s_log_std[0]), np.asarray(s_log_std[1]))


def test_existing_networks_keep_their_shapes() -> None:
    mlp = MLP((8,), 3)
    assert mlp.apply(mlp.init(KEY, jnp.zeros(4)), jnp.zeros((2, 4))).shape == (2, 3)
    ac = ActorCritic(3, (8,), ("tanh",))
    logits, value = ac.apply(ac.init(KEY, jnp.zeros(4)), jnp.zeros((2, 4)))
    assert logits.shape == (2, 3) and value.shape == (2,)

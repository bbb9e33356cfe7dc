"""Residual self-attention over alive agents: a NumPy reference of the block, permutation
equivariance, masked agents have no influence (even NaN padding), one or zero agents alive,
batched == unbatched, jit == eager; the masked mean."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.attention import ResidualSelfAttention, masked_mean

KEY = jax.random.PRNGKey(0)
N, D, HEADS = 5, 8, 4
BLOCK = ResidualSelfAttention(num_heads=HEADS)


def _params() -> Any:
    params = BLOCK.init(KEY, jnp.zeros((N, D)), jnp.ones(N, bool))
    # non-trivial LayerNorm scales/biases so the reference checks them too
    return jax.tree_util.tree_map(
        lambda p: p + 0.1 * jax.random.normal(jax.random.PRNGKey(7), p.shape), params
    )


def _x(seed: int = 1, n: int = N) -> jax.Array:
    return jax.random.normal(jax.random.PRNGKey(seed), (n, D))


def reference(params: Any, x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The block in float64 NumPy, from its docstring's equations, alive rows only."""
    p = jax.tree_util.tree_map(lambda a: np.asarray(a, np.float64), params)["params"]

    def layer_norm(v: np.ndarray, name: str) -> np.ndarray:
        mu, var = v.mean(-1, keepdims=True), v.var(-1, keepdims=True)
        return (v - mu) / np.sqrt(var + 1e-6) * p[name]["scale"] + p[name]["bias"]

    def dense(v: np.ndarray, name: str) -> np.ndarray:
        return v @ p[name]["kernel"] + p[name].get("bias", 0.0)  # the key has no bias

    alive = x[mask]
    h = layer_norm(alive, "embedding_norm")
    d_h = D // HEADS
    q, k, v = (dense(h, n).reshape(-1, HEADS, d_h) for n in ("query", "key", "value"))
    out = np.zeros_like(h)
    for head in range(HEADS):
        logits = q[:, head] @ k[:, head].T / np.sqrt(d_h)
        w = np.exp(logits - logits.max(-1, keepdims=True))
        w /= w.sum(-1, keepdims=True)
        out[:, head * d_h : (head + 1) * d_h] = w @ v[:, head]
    result = np.zeros_like(x, dtype=np.float64)
    result[mask] = layer_norm(dense(out, "out") + h, "residual_norm")
    return result


def test_block_matches_the_numpy_reference() -> None:
    params, x = _params(), _x()
    mask = np.array([True, False, True, True, False])
    got = np.asarray(BLOCK.apply(params, x, jnp.asarray(mask)))
    np.testing.assert_allclose(got, reference(params, np.asarray(x), mask), atol=1e-4)
    np.testing.assert_array_equal(got[~mask], 0.0)


def test_permutation_equivariance() -> None:
    params, x = _params(), _x()
    mask = jnp.array([True, True, False, True, True])
    perm = jnp.array([3, 0, 4, 2, 1])
    out = BLOCK.apply(params, x, mask)
    permuted = BLOCK.apply(params, x[perm], mask[perm])
    np.testing.assert_allclose(np.asarray(permuted), np.asarray(out[perm]), atol=1e-5)
    # the pooled team vector is permutation-invariant
    np.testing.assert_allclose(
        np.asarray(masked_mean(permuted, mask[perm])), np.asarray(masked_mean(out, mask)), atol=1e-5
    )


def test_masked_agents_do_not_influence_the_others() -> None:
    params, x = _params(), _x()
    mask = jnp.array([True, False, True, False, True])
    out = BLOCK.apply(params, x, mask)
    for padding in (1e6, np.nan, np.inf):
        other = x.at[1].set(padding).at[3].set(-padding)
        changed = BLOCK.apply(params, other, mask)
        np.testing.assert_array_equal(np.asarray(changed), np.asarray(out))
    # the same alive agents alone, in a smaller team, give the same rows
    alone = BLOCK.apply(params, x[jnp.array([0, 2, 4])], jnp.ones(3, bool))
    np.testing.assert_allclose(np.asarray(alone), np.asarray(out[jnp.array([0, 2, 4])]), atol=1e-5)


def test_one_and_zero_agents_alive() -> None:
    params, x = _params(), _x()
    one = jnp.array([False, False, True, False, False])
    out = np.asarray(BLOCK.apply(params, x, one))
    assert np.all(np.isfinite(out))
    # one agent attends to itself only: its row is the block applied to a team of one
    np.testing.assert_allclose(
        out[2], np.asarray(BLOCK.apply(params, x[2:3], jnp.ones(1, bool)))[0], atol=1e-5
    )
    np.testing.assert_allclose(out[2], reference(params, np.asarray(x), np.asarray(one))[2], 1e-4)
    none = np.asarray(BLOCK.apply(params, x, jnp.zeros(N, bool)))
    np.testing.assert_array_equal(none, 0.0)
    np.testing.assert_array_equal(np.asarray(masked_mean(jnp.asarray(none), jnp.zeros(N, bool))), 0)
    # gradients stay finite when nobody is alive
    grads = jax.grad(lambda p: jnp.sum(BLOCK.apply(p, x, jnp.zeros(N, bool))))(params)
    assert all(np.all(np.isfinite(np.asarray(g))) for g in jax.tree_util.tree_leaves(grads))


def test_batched_equals_unbatched_and_jit_equals_eager() -> None:
    params = _params()
    xs = jax.random.normal(jax.random.PRNGKey(4), (3, 2, N, D))  # (batch, env, N, D)
    masks = jax.random.bernoulli(jax.random.PRNGKey(5), 0.6, (3, 2, N))
    batched = jax.jit(BLOCK.apply)(params, xs, masks)
    for i in range(3):
        for j in range(2):
            single = BLOCK.apply(params, xs[i, j], masks[i, j])
            np.testing.assert_allclose(np.asarray(batched[i, j]), np.asarray(single), atol=1e-5)


def test_masked_mean_and_errors() -> None:
    x = jnp.array([[1.0, 2.0], [3.0, 4.0], [100.0, 100.0]])
    np.testing.assert_allclose(np.asarray(masked_mean(x, jnp.array([True, True, False]))), [2, 3])
    with pytest.raises(ValueError, match=r"num_heads = 3 must be ≥ 1 and divide"):
        ResidualSelfAttention(num_heads=3).init(KEY, jnp.zeros((N, D)), jnp.ones(N, bool))
    with pytest.raises(ValueError, match=r"mask shape \(4,\) must be x's \(5,\)"):
        BLOCK.init(KEY, jnp.zeros((N, D)), jnp.ones(4, bool))

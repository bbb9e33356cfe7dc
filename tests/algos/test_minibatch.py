"""Minibatch and epoch iteration: every sample once per epoch, per-epoch shuffles, the layout of
flattened rollouts, the scan driver, jit == eager, same key → same batches, clear errors."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.minibatch import (
    batch_size,
    epoch_minibatches,
    flatten_steps,
    minibatches,
    scan_minibatches,
)

Array = jax.Array
KEY = jax.random.PRNGKey(0)


def test_flatten_steps_row_order() -> None:
    # (T = 3, E = 2, N = 4): row t · E + e of the flat batch is step t of environment e
    x = jnp.arange(3 * 2 * 4).reshape(3, 2, 4)
    flat = flatten_steps({"x": x, "done": x[..., 0] > 5})
    assert flat["x"].shape == (6, 4) and flat["done"].shape == (6,)
    np.testing.assert_array_equal(np.asarray(flat["x"][3]), np.asarray(x[1, 1]))  # t 1, e 1
    np.testing.assert_array_equal(np.asarray(flat["x"][4]), [16, 17, 18, 19])  # t 2, e 0
    with pytest.raises(ValueError, match=r"fewer than n_axes = 2"):
        flatten_steps(jnp.zeros(3))


def test_every_sample_once_per_epoch_and_pairs_stay_together() -> None:
    data = {"i": jnp.arange(12), "twice": 2 * jnp.arange(12), "row": jnp.arange(24).reshape(12, 2)}
    mb = minibatches(KEY, data, 3)
    assert mb["i"].shape == (3, 4) and mb["row"].shape == (3, 4, 2)
    np.testing.assert_array_equal(np.sort(np.asarray(mb["i"]).reshape(-1)), np.arange(12))
    # the same permutation for every leaf: fields of one sample stay together
    np.testing.assert_array_equal(np.asarray(mb["twice"]), 2 * np.asarray(mb["i"]))
    np.testing.assert_array_equal(np.asarray(mb["row"][..., 0]), 2 * np.asarray(mb["i"]))
    # it is a shuffle (this key does not give the identity) and it is key-determined
    assert not np.array_equal(np.asarray(mb["i"]).reshape(-1), np.arange(12))
    np.testing.assert_array_equal(np.asarray(minibatches(KEY, data, 3)["i"]), np.asarray(mb["i"]))
    jitted = jax.jit(minibatches, static_argnums=2)(KEY, data, 3)
    np.testing.assert_array_equal(np.asarray(jitted["i"]), np.asarray(mb["i"]))
    # one minibatch is the whole (shuffled) batch
    whole = minibatches(KEY, data, 1)["i"]
    assert whole.shape == (1, 12)


def test_epochs_use_their_own_keys() -> None:
    data = jnp.arange(8)
    epochs = epoch_minibatches(KEY, data, 4, 2)  # (K = 4, M = 2, B / M = 4)
    assert epochs.shape == (4, 2, 4)
    keys = jax.random.split(KEY, 4)
    for k in range(4):
        np.testing.assert_array_equal(
            np.asarray(epochs[k]), np.asarray(minibatches(keys[k], data, 2))
        )
        np.testing.assert_array_equal(np.sort(np.asarray(epochs[k]).reshape(-1)), np.arange(8))
    orders = {tuple(np.asarray(epochs[k]).reshape(-1)) for k in range(4)}
    assert len(orders) > 1  # the epochs are not one shuffle repeated


def test_scan_minibatches_visits_every_minibatch_in_order() -> None:
    data = {"x": jnp.arange(1.0, 13.0)}  # 1 … 12, sum 78

    def step(carry: Array, batch: dict[str, Array]) -> tuple[Array, Any]:
        # the carry sums everything seen; the output is each minibatch's sum
        return carry + jnp.sum(batch["x"]), jnp.sum(batch["x"])

    total, sums = jax.jit(scan_minibatches, static_argnums=(0, 4, 5))(
        step, jnp.float32(0.0), KEY, data, 3, 4
    )
    assert float(total) == 3 * 78.0  # three epochs, each sample once per epoch
    assert sums.shape == (3, 4)
    np.testing.assert_allclose(np.asarray(sums).sum(axis=1), [78.0, 78.0, 78.0])
    expect = epoch_minibatches(KEY, data, 3, 4)["x"].sum(axis=-1)
    np.testing.assert_allclose(np.asarray(sums), np.asarray(expect))
    eager_total, eager_sums = scan_minibatches(step, jnp.float32(0.0), KEY, data, 3, 4)
    np.testing.assert_allclose(np.asarray(eager_sums), np.asarray(sums))
    assert float(eager_total) == float(total)


def test_scan_minibatches_inside_vmap_over_seeds() -> None:
    data = jnp.arange(6.0)

    def step(carry: Array, batch: Array) -> tuple[Array, Array]:
        return carry, batch[0]  # the first sample of each minibatch

    def firsts(key: Array) -> Array:
        return scan_minibatches(step, jnp.float32(0.0), key, data, 2, 3)[1]

    keys = jax.random.split(KEY, 4)
    batched = jax.vmap(firsts)(keys)
    for i in range(4):
        np.testing.assert_array_equal(np.asarray(batched[i]), np.asarray(firsts(keys[i])))


def test_sizes_that_do_not_split_are_refused() -> None:
    with pytest.raises(ValueError, match=r"batch of 10 samples does not split into "):
        minibatches(KEY, jnp.zeros(10), 3)
    with pytest.raises(ValueError, match=r"scan_minibatches: the batch of 10 samples"):
        scan_minibatches(lambda c, b: (c, None), 0.0, KEY, jnp.zeros(10), 2, 4)
    with pytest.raises(ValueError, match=r"minibatches.num_minibatches = 11"):
        minibatches(KEY, jnp.zeros(10), 11)
    with pytest.raises(ValueError, match=r"different leading sizes \[3, 4\]"):
        batch_size({"a": jnp.zeros(3), "b": jnp.zeros(4)})
    with pytest.raises(ValueError, match=r"epoch_minibatches.num_epochs = 0"):
        epoch_minibatches(KEY, jnp.zeros(4), 0, 2)

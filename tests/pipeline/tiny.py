"""Tiny run specs shared by the pipeline tests (seconds each on a laptop core)."""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from spacemarl.pipeline import RunSpec

TINY_A2C: dict[str, Any] = {
    "num_envs": 4,
    "rollout_length": 4,
    "trunk_sizes": (8,),
    "trunk_activations": ("tanh",),
    "learning_rate": 3e-3,
}


def corridor_a2c(**changes: Any) -> RunSpec:
    """A2C on the two-agent corridor: 2 seeds × 6 updates in chunks of 4 (so two chunk sizes)."""
    base: dict[str, Any] = {
        "env_id": "corridor-v0",
        "algo": "a2c",
        "preset": "team",
        "config": TINY_A2C,
        "seeds": 2,
        "updates": 6,
        "chunk": 4,
        "log_every": 2,
        "eval_episodes": 3,
    }
    return RunSpec(**{**base, **changes})


def assert_trees_equal(a: Any, b: Any) -> None:
    """Every leaf of ``a`` equals ``b``'s exactly (same structure)."""
    leaves_a, tree_a = jax.tree_util.tree_flatten(a)
    leaves_b, tree_b = jax.tree_util.tree_flatten(b)
    assert tree_a == tree_b
    for x, y in zip(leaves_a, leaves_b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))

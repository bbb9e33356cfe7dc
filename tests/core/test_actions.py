"""Issue 16 case 10: ``env.step`` checks action shapes and dtypes at trace time, and values on
request (``check_actions=True``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core.registry import make


@pytest.fixture(scope="module")
def rover() -> tuple[object, object, object]:
    env, params = make("rover-v0", "random", n_rovers=3, n_pois=2, max_steps=4)
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    return env, params, state


def test_wrong_shapes_are_refused_eagerly_and_under_jit(rover: tuple) -> None:
    env, params, state = rover
    key = jax.random.PRNGKey(1)
    # an (N, 3) action used to drop a column, (1, 2) to broadcast to every rover
    for shape in ((3, 3), (1, 2), (2,), (3,)):
        with pytest.raises(ValueError, match=rf"actions have shape \({shape[0]},"):
            env.step(key, state, jnp.zeros(shape, jnp.float32), params)
        with pytest.raises(ValueError, match=r"expected \(3, 2\)"):
            jax.jit(env.step)(key, state, jnp.zeros(shape, jnp.float32), params)
    with pytest.raises(TypeError, match=r"Box action space takes floating-point"):
        env.step(key, state, jnp.zeros((3, 2), jnp.int32), params)


def test_discrete_actions_must_be_integers() -> None:
    env, params = make("eos-v0")
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    n = env.num_agents
    # an EOS action of 0.9 used to be a capture
    with pytest.raises(TypeError, match=r"Discrete action space takes integer indices"):
        env.step(jax.random.PRNGKey(1), state, jnp.full((n,), 0.9), params)


def test_the_default_path_is_unchanged_and_documented_for_nan(rover: tuple) -> None:
    env, params, state = rover
    key = jax.random.PRNGKey(2)
    actions = jnp.asarray([[0.5, -0.5], [0.1, 0.2], [-1.0, 1.0]], jnp.float32)
    plain = env.step(key, state, actions, params)
    checked = env.step(key, state, actions, params, check_actions=True)
    for a, b in zip(
        jax.tree_util.tree_leaves(plain), jax.tree_util.tree_leaves(checked), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # documented: a NaN action makes that rover's position NaN (values are not checked)
    nan_state, _ = env.step(key, state, actions.at[1, 0].set(jnp.nan), params)
    positions = np.asarray(nan_state.positions)
    assert np.isnan(positions[1]).any() and np.isfinite(positions[[0, 2]]).all()


def test_check_actions_names_the_agent(rover: tuple) -> None:
    env, params, state = rover
    key = jax.random.PRNGKey(3)
    bad = jnp.zeros((3, 2), jnp.float32).at[2, 1].set(jnp.nan)
    with pytest.raises(ValueError, match=r"rover.step: action of agent 2"):
        env.step(key, state, bad, params, check_actions=True)
    stepped = jax.jit(lambda s, a: env.step(key, s, a, params, check_actions=True))
    out = stepped(state, jnp.zeros((3, 2), jnp.float32))  # valid: runs
    jax.block_until_ready(out)
    with pytest.raises(Exception, match=r"action of agent 2"):
        jax.block_until_ready(stepped(state, bad))

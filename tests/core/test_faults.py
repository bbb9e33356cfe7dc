"""The shared fault model (``spacemarl.core.faults``): sampling, "still alive", corrupted readings,
and the one declaration of its parameters that the rover and EOS share."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.core import FaultParams, corrupt_readings, sample_faults, still_alive
from spacemarl.core.faults import FAULT_FIELDS
from spacemarl.core.params import field_docs, validate_fields
from spacemarl.envs.eos import EOSParams, make_eos
from spacemarl.envs.rover import RoverParams, make_rover

T = 6


def faults(**fields: float) -> FaultParams:
    params = FaultParams(**fields)
    validate_fields(params)
    return params


# -- sampling ---------------------------------------------------------------------------------
def test_faults_off_leave_everyone_alive_whatever_the_key():
    for seed in range(5):
        alive, fail_step = sample_faults(jax.random.PRNGKey(seed), faults(), 4, T)
        np.testing.assert_array_equal(alive, True)
        np.testing.assert_array_equal(fail_step, T + 1)
        assert fail_step.dtype == jnp.int32 and alive.dtype == jnp.bool_


def test_dead_at_start_one_and_failure_prob_one():
    alive, fail_step = sample_faults(jax.random.PRNGKey(0), faults(dead_at_start_prob=1.0), 5, T)
    assert not np.asarray(alive).any()
    np.testing.assert_array_equal(fail_step, T + 1)  # dead is not "fails later"
    keys = jax.random.split(jax.random.PRNGKey(1), 200)
    alive, fail_step = jax.vmap(lambda k: sample_faults(k, faults(failure_prob=1.0), 5, T))(keys)
    assert np.asarray(alive).all()
    steps = np.asarray(fail_step).ravel()
    # every agent fails at a step uniform in 1..T: every step drawn, about 1/T each
    assert set(steps.tolist()) == set(range(1, T + 1))
    counts = np.bincount(steps, minlength=T + 1)[1:] / steps.size
    np.testing.assert_allclose(counts, 1 / T, atol=0.03)


def test_fault_probabilities_are_frequencies():
    params = faults(dead_at_start_prob=0.25, failure_prob=0.5)
    keys = jax.random.split(jax.random.PRNGKey(2), 400)
    alive, fail_step = jax.jit(jax.vmap(lambda k: sample_faults(k, params, 8, T)))(keys)
    assert np.mean(~np.asarray(alive)) == pytest.approx(0.25, abs=0.02)
    assert np.mean(np.asarray(fail_step) <= T) == pytest.approx(0.5, abs=0.02)
    # same key → same faults; eager == jit
    a = sample_faults(keys[3], params, 8, T)
    np.testing.assert_array_equal(a.alive, alive[3])
    np.testing.assert_array_equal(a.fail_step, fail_step[3])


def test_still_alive_hand_worked():
    alive = jnp.asarray([True, True, True, False])
    fail_step = jnp.asarray([2, 3, T + 1, T + 1], jnp.int32)
    # an agent is down from its failure step on; a dead one stays dead
    rows = [np.asarray(still_alive(alive, fail_step, jnp.int32(t))) for t in range(1, 5)]
    np.testing.assert_array_equal(
        rows,
        [
            [True, True, True, False],  # t = 1
            [False, True, True, False],  # t = 2: agent 0 fails
            [False, False, True, False],  # t = 3: agent 1 fails
            [False, False, True, False],
        ],
    )
    # failure is permanent: an agent already down stays down even "before" its step
    assert not bool(still_alive(jnp.asarray([False]), jnp.asarray([9]), jnp.int32(1))[0])


# -- corrupted readings ----------------------------------------------------------------------
READINGS = jnp.asarray([[0.0, 0.3, 2.0, 5.0], [1.0, 0.5, 0.25, 4.0], [2.0, 2.0, 2.0, 2.0]])
ALIVE = jnp.asarray([True, True, False])


def reference(key, readings, alive, dropout, noise, low, high):
    """The documented model in NumPy from the same two draws (dropout, then noise)."""
    key_drop, key_noise = jax.random.split(key)
    u = np.asarray(jax.random.uniform(key_drop, readings.shape))
    z = np.asarray(jax.random.normal(key_noise, readings.shape))
    x = np.asarray(readings)
    out = np.clip(np.where(u >= dropout, x + noise * z, 0.0), low, high)
    return np.where(np.asarray(alive)[:, None], out, 0.0).astype(np.float32)


def test_faults_off_pass_readings_through_exactly():
    out = corrupt_readings(jax.random.PRNGKey(0), READINGS, ALIVE, faults(), 0.0, 1.0)
    # no clip either: the bounds apply to corrupted readings only (5.0 > high stays)
    np.testing.assert_array_equal(out[:2], READINGS[:2])
    np.testing.assert_array_equal(out[2], 0.0)  # a dead agent observes zeros
    assert out.dtype == jnp.float32


def test_dropout_one_zeroes_everything_and_noise_is_clipped():
    out = corrupt_readings(jax.random.PRNGKey(1), READINGS, ALIVE, faults(sensor_dropout=1.0), 0, 9)
    np.testing.assert_array_equal(out, 0.0)
    key = jax.random.PRNGKey(2)
    noisy = corrupt_readings(key, READINGS, ALIVE, faults(observation_noise=2.0), -1.0, 3.0)
    want = reference(key, READINGS, ALIVE, 0.0, 2.0, -1.0, 3.0)
    np.testing.assert_allclose(noisy, want, rtol=1e-6, atol=1e-6)
    assert np.asarray(noisy).min() == -1.0 and np.asarray(noisy).max() == 3.0  # σ = 2 hits both


@pytest.mark.parametrize(("dropout", "noise"), [(0.5, 0.0), (0.3, 0.2), (0.0, 0.1)])
def test_corruption_matches_the_numpy_reference(dropout, noise):
    key = jax.random.PRNGKey(3)
    # per-dimension clip bounds broadcast over the agents
    low, high = np.array([0.0, 0.0, -1.0, 0.0]), np.array([math.inf, 1.0, 1.0, 4.5])
    params = faults(sensor_dropout=dropout, observation_noise=noise)
    out = jax.jit(corrupt_readings)(key, READINGS, ALIVE, params, low, high)
    want = reference(key, READINGS, ALIVE, dropout, noise, low, high)
    np.testing.assert_allclose(out, want, rtol=1e-6, atol=1e-6)


def test_corruption_vmaps_over_fault_parameters():
    """A study vmaps over the parameters: some cells with faults on, some off."""
    stacked = jax.tree_util.tree_map(
        lambda *x: jnp.asarray(x), faults(), faults(sensor_dropout=0.5), faults()
    )
    key = jax.random.PRNGKey(4)
    out = jax.vmap(lambda p: corrupt_readings(key, READINGS, ALIVE, p, 0.0, 9.0))(stacked)
    np.testing.assert_array_equal(out[0], out[2])
    np.testing.assert_array_equal(out[0][:2], READINGS[:2])
    want = reference(key, READINGS, ALIVE, 0.5, 0.0, 0.0, 9.0)
    np.testing.assert_array_equal(out[1], want)


# -- one declaration for every environment ---------------------------------------------------
@pytest.mark.parametrize("params_cls", [RoverParams, EOSParams])
def test_environments_inherit_the_fault_fields(params_cls):
    assert issubclass(params_cls, FaultParams)
    assert {f.name for f in dataclasses.fields(FaultParams)} == set(FAULT_FIELDS)
    ours, shared = field_docs(params_cls), field_docs(FaultParams)
    for name in FAULT_FIELDS:
        assert ours[name] == shared[name]  # doc, default and range from one place


@pytest.mark.parametrize(
    ("make", "owner"), [(make_rover, "RoverParams"), (make_eos, "EOSParams")], ids=["rover", "eos"]
)
def test_bad_fault_fields_are_refused_by_both_environments(make, owner):
    for name, value, allowed in [
        ("dead_at_start_prob", 1.5, r"\[0, 1\]"),
        ("failure_prob", -0.1, r"\[0, 1\]"),
        ("sensor_dropout", 2.0, r"\[0, 1\]"),
        ("observation_noise", -0.25, r"\[0, inf\)"),
    ]:
        with pytest.raises(ValueError, match=rf"{owner}\.{name} = {value} .*allowed {allowed}"):
            make(**{name: value})

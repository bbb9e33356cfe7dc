"""The fault model every environment shares: death at start, failure at a random step, sensor
dropout and observation noise.

An environment's ``Params`` inherit :class:`FaultParams` (the four fields, declared once, so
validation, ``--help`` and the docs read one declaration). Its generator calls
:func:`sample_faults` once per episode and keeps ``alive`` and ``fail_step`` in the state;
``step_env`` calls :func:`still_alive` with the new time; observations go through
:func:`corrupt_readings` with the clip bounds of the environment's observation spec.

With every probability and the noise at 0 (the defaults) the model changes nothing: every
agent is alive for the whole episode (whatever the draws) and readings pass through unchanged,
without any random draw and without rounding.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.core.params import param

Array = jax.Array


@struct.dataclass
class FaultParams:
    """The fault model's parameters; an environment's ``Params`` inherit them.

    Attributes:
        dead_at_start_prob: each agent is dead for the whole episode with this probability.
        failure_prob: independently, each agent fails at a step uniform in ``1..max_steps``
            with this probability; from that step on it is not alive.
        sensor_dropout: each observation entry is independently replaced by 0 with this
            probability.
        observation_noise: standard deviation of the Gaussian noise added to each entry that is
            not dropped; the noisy reading is then clipped to the observation's range.
    """

    dead_at_start_prob: float = param(
        0.0, "probability an agent is dead from the start", low=0.0, high=1.0
    )
    failure_prob: float = param(
        0.0, "probability an agent fails at a step uniform in 1..max_steps", low=0.0, high=1.0
    )
    sensor_dropout: float = param(
        0.0, "probability each observation entry is replaced by 0", low=0.0, high=1.0
    )
    observation_noise: float = param(
        0.0,
        "std of Gaussian noise on each observation entry (then clipped to the observation range)",
        low=0.0,
    )


FAULT_FIELDS: tuple[str, ...] = (
    "dead_at_start_prob",
    "failure_prob",
    "sensor_dropout",
    "observation_noise",
)
"""The names of :class:`FaultParams`' fields."""


class AgentFaults(NamedTuple):
    """One episode's drawn faults.

    Attributes:
        alive: ``(num_agents,) bool`` alive at the start (False: dead from the start).
        fail_step: ``(num_agents,) int32`` the step from which the agent is not alive;
            ``max_steps + 1`` for an agent that never fails.
    """

    alive: Array
    fail_step: Array


def sample_faults(key: Array, params: FaultParams, num_agents: int, max_steps: int) -> AgentFaults:
    """Draw one episode's faults for ``num_agents`` agents.

    Each agent is dead from the start with probability ``dead_at_start_prob``; independently
    it draws a failure step uniform in ``1..max_steps`` with probability ``failure_prob``
    (``max_steps + 1`` otherwise). With both probabilities 0 every agent is alive and never
    fails, whatever ``key``.

    Args:
        key: PRNG key (split into three: death, failure, failure step).
        params: the fault parameters.
        num_agents: team size N.
        max_steps: the episode's time limit T.

    Returns:
        ``AgentFaults(alive (N,) bool, fail_step (N,) int32)``.
    """
    key_dead, key_fail, key_when = jax.random.split(key, 3)
    alive = jax.random.uniform(key_dead, (num_agents,)) >= params.dead_at_start_prob
    fails = jax.random.uniform(key_fail, (num_agents,)) < params.failure_prob
    when = jax.random.randint(key_when, (num_agents,), 1, max_steps + 1)
    fail_step = jnp.where(fails, when, max_steps + 1).astype(jnp.int32)
    return AgentFaults(alive=alive, fail_step=fail_step)


def still_alive(alive: Array, fail_step: Array, time: Array) -> Array:
    """``(N,) bool``: agents alive after the step that brings the episode to ``time``.

    Args:
        alive: ``(N,) bool`` alive before the step (failure is permanent).
        fail_step: ``(N,) int32`` each agent's failure step.
        time: ``() int32`` the step count reached (the state's new ``time``).
    """
    return alive & (time < fail_step)


def corrupt_readings(
    key: Array, readings: Array, alive: Array, params: FaultParams, low: Any, high: Any
) -> Array:
    """Observations ``(N, *obs_shape) float32`` from noise-free ``readings`` of the same shape.

    Each entry is dropped (replaced by 0) with probability ``sensor_dropout``; otherwise it gets
    Gaussian noise of standard deviation ``observation_noise``, and the result is clipped to
    ``[low, high]`` (the environment's observation range: scalars or arrays broadcastable to
    the readings). An agent that is not alive observes all zeros. With both faults at 0 the
    readings pass through unchanged and nothing is drawn.

    Args:
        key: PRNG key (split into two: dropout, noise).
        readings: ``(N, *obs_shape)`` noise-free readings.
        alive: ``(N,) bool``.
        params: the fault parameters.
        low, high: the clip bounds of a corrupted reading.
    """

    def corrupt(reading: Array) -> Array:
        key_drop, key_noise = jax.random.split(key)
        keep = jax.random.uniform(key_drop, reading.shape) >= params.sensor_dropout
        noise = params.observation_noise * jax.random.normal(key_noise, reading.shape)
        return jnp.clip(jnp.where(keep, reading + noise, 0.0), low, high).astype(reading.dtype)

    # the identity branch keeps fault-free readings exact (no rounding by + 0 · noise)
    faulty = (params.sensor_dropout > 0) | (params.observation_noise > 0)
    readings = jax.lax.cond(faulty, corrupt, lambda r: r, readings)
    shown = jnp.reshape(alive, alive.shape + (1,) * (readings.ndim - alive.ndim))
    return jnp.where(shown, readings, 0.0).astype(jnp.float32)

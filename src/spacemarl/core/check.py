"""The conformance harness that every registered environment passes: ``check_env``."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Box, Discrete, MultiDiscrete, Space
from spacemarl.core.types import TimeStep

Array = jax.Array


class EnvCheckError(AssertionError):
    """An environment broke the contract; the message says which part."""


def _fail(msg: str) -> None:
    raise EnvCheckError(msg)


def sample_actions(env: MultiAgentEnv[Any, Any], key: Array, ts: TimeStep, params: Any) -> Array:
    """Uniform random team actions ``(n_agents, *action_shape)`` respecting ``ts.action_mask``."""
    spec = env.action_spec(params)
    keys = jax.random.split(key, env.num_agents)
    if isinstance(spec, Discrete):
        return jax.vmap(spec.sample)(keys, ts.action_mask)
    return jax.vmap(lambda k: spec.sample(k))(keys)


def _rollout(env: MultiAgentEnv[Any, Any], key: Array, params: Any, n_steps: int) -> Any:
    """Scan a random-action rollout; returns the stacked time steps ``(n_steps, …)``."""
    key_reset, key_run = jax.random.split(key)
    state, ts = env.reset(key_reset, params)

    def body(carry: tuple[Any, TimeStep], k: Array) -> tuple[tuple[Any, TimeStep], Any]:
        state, ts = carry
        k_act, k_step = jax.random.split(k)
        actions = sample_actions(env, k_act, ts, params)
        state, ts = env.step(k_step, state, actions, params)
        return (state, ts), (ts, state.time)

    _, out = jax.lax.scan(body, (state, ts), jax.random.split(key_run, n_steps))
    return out


def _check_timestep(env: MultiAgentEnv[Any, Any], ts: TimeStep, params: Any, where: str) -> None:
    n = env.num_agents
    obs_spec: Space = env.observation_spec(params)
    n_actions = env.n_actions(params)
    expected = {
        "obs": ((n, *obs_spec.shape), np.float32),
        "final_obs": ((n, *obs_spec.shape), np.float32),
        "reward": ((n,), np.float32),
        "terminated": ((), np.bool_),
        "truncated": ((), np.bool_),
        "alive": ((n,), np.bool_),
        "action_mask": ((n, n_actions), np.bool_),
        "final_action_mask": ((n, n_actions), np.bool_),
    }
    for name, (shape, dtype) in expected.items():
        value = np.asarray(getattr(ts, name))
        if value.shape != shape:
            _fail(f"{where}: {name} has shape {value.shape}, expected {shape}")
        if value.dtype != dtype:
            _fail(f"{where}: {name} has dtype {value.dtype}, expected {np.dtype(dtype)}")
    for name in ("obs", "final_obs", "reward"):
        if not np.all(np.isfinite(np.asarray(getattr(ts, name)))):
            _fail(f"{where}: {name} holds NaN or inf")
    for leaf in jax.tree_util.tree_leaves(ts.info):
        arr = np.asarray(leaf)
        if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
            _fail(f"{where}: info holds NaN or inf")
    if isinstance(obs_spec, Box):
        obs = np.asarray(ts.obs)
        if np.any(obs < obs_spec.low) or np.any(obs > obs_spec.high):
            _fail(f"{where}: obs outside the observation spec [{obs_spec.low}, {obs_spec.high}]")
    mask = np.asarray(ts.action_mask)
    alive = np.asarray(ts.alive)
    if np.any(alive & ~mask.any(axis=-1)):
        _fail(f"{where}: an alive agent has no allowed action")


def _trees_close(a: Any, b: Any, what: str, rtol: float = 1e-5, atol: float = 1e-5) -> None:
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    if len(la) != len(lb):
        _fail(f"{what}: different structures")
    for x, y in zip(la, lb, strict=True):
        x, y = np.asarray(x), np.asarray(y)
        if x.shape != y.shape:
            _fail(f"{what}: shapes {x.shape} vs {y.shape}")
        if np.issubdtype(x.dtype, np.floating):
            if not np.allclose(x, y, rtol=rtol, atol=atol, equal_nan=True):
                _fail(f"{what}: values differ (max |Δ| {np.max(np.abs(x - y)):.3g})")
        elif not np.array_equal(x, y):
            _fail(f"{what}: integer/boolean values differ")


def check_env(
    env: MultiAgentEnv[Any, Any],
    params: Any,
    *,
    seed: int = 0,
    n_steps: int | None = None,
    batch: int = 3,
) -> None:
    """Check that ``env`` with ``params`` honours the environment contract.

    Checks: reset/step run eagerly, under ``jit`` and under ``vmap``; shapes and dtypes match the
    specs; values are finite; the same key gives the same trajectory; batched == unbatched;
    jit == eager; auto-reset happens exactly at the time limit (``state.time`` restarts, ``obs``
    is the reset observation, ``final_obs`` the last one); masks and ``alive`` are consistent;
    ``global_state`` is ``(n_agents, d)`` and finite. Raises :class:`EnvCheckError` on failure.
    """
    key = jax.random.PRNGKey(seed)
    steps = n_steps if n_steps is not None else env.max_steps + 3
    spec = env.action_spec(params)
    if not isinstance(spec, Discrete | Box | MultiDiscrete):
        _fail(f"action_spec returned {spec!r}, not a spacemarl space")

    # eager reset / step
    state, ts = env.reset(key, params)
    _check_timestep(env, ts, params, "reset")
    if int(state.time) != 0:
        _fail(f"reset: state.time is {int(state.time)}, expected 0")
    gs = np.asarray(env.global_state(state, params))
    if gs.ndim != 2 or gs.shape[0] != env.num_agents or not np.all(np.isfinite(gs)):
        _fail(f"global_state has shape {gs.shape} or non-finite values")
    actions = sample_actions(env, jax.random.PRNGKey(seed + 1), ts, params)
    if not bool(jnp.all(jax.vmap(spec.contains)(actions))):
        _fail("sampled actions are not contained in action_spec")
    k_step = jax.random.PRNGKey(seed + 2)
    eager_state, eager_ts = env.step(k_step, state, actions, params)
    _check_timestep(env, eager_ts, params, "step")

    # jit == eager
    jit_reset = jax.jit(env.reset)
    jit_step = jax.jit(env.step)
    _trees_close(jit_reset(key, params), (state, ts), "jit reset vs eager reset")
    _trees_close(
        jit_step(k_step, state, actions, params), (eager_state, eager_ts), "jit step vs eager"
    )

    # same key → same trajectory; a full rollout with auto-reset
    rollout = jax.jit(lambda k: _rollout(env, k, params, steps))
    out1 = rollout(key)
    out2 = rollout(key)
    _trees_close(out1, out2, "same key, two rollouts")
    traj, times = out1
    for t in range(steps):
        _check_timestep(env, jax.tree_util.tree_map(lambda x, t=t: x[t], traj), params, f"step {t}")

    # auto-reset and truncation
    done = np.asarray(traj.terminated | traj.truncated)
    times = np.asarray(times)
    truncated = np.asarray(traj.truncated)
    terminated = np.asarray(traj.terminated)
    if np.any(truncated & terminated):
        _fail("a step is both terminated and truncated")
    expected_time = 0
    for t in range(steps):
        expected_time += 1
        if done[t]:
            if times[t] != 0:
                _fail(f"step {t}: the episode ended but state.time is {times[t]}, not 0")
            early = expected_time < env.max_steps and env.early_truncation
            if truncated[t] and expected_time != env.max_steps and not early:
                _fail(f"step {t}: truncated after {expected_time} steps, max_steps {env.max_steps}")
            expected_time = 0
        else:
            if times[t] != expected_time:
                _fail(f"step {t}: state.time {times[t]}, expected {expected_time}")
            if expected_time >= env.max_steps:
                _fail(f"step {t}: no truncation at max_steps {env.max_steps}")
            same = np.array_equal(np.asarray(traj.obs[t]), np.asarray(traj.final_obs[t]))
            if not same:
                _fail(f"step {t}: final_obs differs from obs although the episode goes on")
            same_mask = np.array_equal(
                np.asarray(traj.action_mask[t]), np.asarray(traj.final_action_mask[t])
            )
            if not same_mask:
                _fail(
                    f"step {t}: final_action_mask differs from action_mask although the episode "
                    "goes on"
                )

    # the observation after an auto-reset is the reset observation for the reset key
    reset_state, reset_ts = env.reset(jax.random.PRNGKey(seed + 3), params)
    s, t_ = reset_state, reset_ts
    k = jax.random.PRNGKey(seed + 4)
    for _ in range(env.max_steps + 1):
        k, k_act, k_step = jax.random.split(k, 3)
        a = sample_actions(env, k_act, t_, params)
        s_next, t_next = jit_step(k_step, s, a, params)
        if bool(t_next.done):
            _, want = env.reset_env(jax.random.split(k_step)[1], params)
            _trees_close(t_next.obs, want.obs, "obs after auto-reset vs reset_env obs")
            break
        s, t_ = s_next, t_next
    else:
        _fail(f"no episode ended within max_steps + 1 = {env.max_steps + 1} steps")

    # batched == unbatched
    keys = jax.random.split(jax.random.PRNGKey(seed + 5), batch)
    b_state, b_ts = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    b_actions = jax.vmap(lambda k, t: sample_actions(env, k, t, params))(keys, b_ts)
    b_next = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))(keys, b_state, b_actions, params)
    for b in range(batch):
        one_state, one_ts = jit_reset(keys[b], params)
        _trees_close(
            jax.tree_util.tree_map(lambda x, b=b: x[b], (b_state, b_ts)),
            (one_state, one_ts),
            "batched reset vs unbatched",
        )
        one_next = jit_step(keys[b], one_state, b_actions[b], params)
        _trees_close(
            jax.tree_util.tree_map(lambda x, b=b: x[b], b_next),
            one_next,
            "batched step vs unbatched",
        )

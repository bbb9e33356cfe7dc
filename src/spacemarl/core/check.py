"""The conformance harness that every registered environment passes: ``check_env``."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.spaces import Box, Discrete, MultiDiscrete, ObservationEntities, Space
from spacemarl.core.types import TimeStep

Array = jax.Array


class EnvCheckError(AssertionError):
    """An environment broke the contract; the message says which part."""


def _fail(msg: str) -> None:
    raise EnvCheckError(msg)


def sample_actions(env: MultiAgentEnv[Any, Any], key: Array, ts: TimeStep, params: Any) -> Array:
    """Uniform random team actions ``(num_agents, *action_shape)`` respecting ``ts.action_mask``."""
    spec = env.action_spec(params)
    keys = jax.random.split(key, env.num_agents)
    if isinstance(spec, Discrete):
        return jax.vmap(spec.sample)(keys, ts.action_mask)
    return jax.vmap(lambda k: spec.sample(k))(keys)


def _rollout(env: MultiAgentEnv[Any, Any], key: Array, params: Any, n_steps: int) -> Any:
    """Scan a random-action rollout.

    Returns the stacked ``(n_steps, …)`` time steps, ``state.time`` of the returned states,
    ``env.global_state`` of the returned states and ``env.team_state`` of each time step's
    ``global_state``.
    """
    key_reset, key_run = jax.random.split(key)
    state, ts = env.reset(key_reset, params)

    def body(carry: tuple[Any, TimeStep], k: Array) -> tuple[tuple[Any, TimeStep], Any]:
        state, ts = carry
        k_act, k_step = jax.random.split(k)
        actions = sample_actions(env, k_act, ts, params)
        state, ts = env.step(k_step, state, actions, params)
        rows = env.global_state(state, params)
        team = env.team_state(ts.global_state, params)
        return (state, ts), (ts, state.time, rows, team)

    _, out = jax.lax.scan(body, (state, ts), jax.random.split(key_run, n_steps))
    return out


CORE_FIELDS = ("final_alive", "global_state", "final_global_state")
"""The time-step fields the core's ``reset``/``step_once``/``step`` fill (``complete``)."""


def _check_timestep(
    env: MultiAgentEnv[Any, Any],
    ts: TimeStep,
    params: Any,
    where: str,
    state_dim: int,
    entities: ObservationEntities | None = None,
) -> None:
    n = env.num_agents
    obs_spec: Space = env.observation_spec(params)
    n_actions = env.n_actions(params)
    for name in CORE_FIELDS:
        if getattr(ts, name) is None:
            _fail(
                f"{where}: {name} is None; the core's reset/step/step_once fill it "
                "(MultiAgentEnv.complete), so an override must keep it"
            )
    expected = {
        "obs": ((n, *obs_spec.shape), np.float32),
        "final_obs": ((n, *obs_spec.shape), np.float32),
        "reward": ((n,), np.float32),
        "terminated": ((), np.bool_),
        "truncated": ((), np.bool_),
        "alive": ((n,), np.bool_),
        "final_alive": ((n,), np.bool_),
        "action_mask": ((n, n_actions), np.bool_),
        "final_action_mask": ((n, n_actions), np.bool_),
        "global_state": ((n, state_dim), np.float32),
        "final_global_state": ((n, state_dim), np.float32),
    }
    for name, (shape, dtype) in expected.items():
        value = np.asarray(getattr(ts, name))
        if value.shape != shape:
            _fail(f"{where}: {name} has shape {value.shape}, expected {shape}")
        if value.dtype != dtype:
            _fail(f"{where}: {name} has dtype {value.dtype}, expected {np.dtype(dtype)}")
    for name in ("obs", "final_obs", "reward", "global_state", "final_global_state"):
        if not np.all(np.isfinite(np.asarray(getattr(ts, name)))):
            _fail(f"{where}: {name} holds NaN or inf")
    for leaf in jax.tree_util.tree_leaves(ts.info):
        arr = np.asarray(leaf)
        if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
            _fail(f"{where}: info holds NaN or inf")
    if isinstance(obs_spec, Box):
        for name in ("obs", "final_obs"):
            obs = np.asarray(getattr(ts, name))
            low, high = obs_spec.low_array, obs_spec.high_array
            outside = (obs < low) | (obs > high)
            if np.any(outside):
                agent, *entry = (int(i) for i in np.argwhere(outside)[0])
                at = tuple(entry)
                _fail(
                    f"{where}: {name} outside the observation spec: agent {agent}, entry "
                    f"{at[0] if len(at) == 1 else at} = {obs[(agent, *at)]:g} not in "
                    f"[{low[at]:g}, {high[at]:g}]"
                )
    if entities is not None and entities.presence_index is not None:
        for name in ("obs", "final_obs"):
            _, rows, _ = entities.split(jnp.asarray(getattr(ts, name)))
            flag = np.asarray(rows)[..., entities.presence_index]
            if not np.all((flag == 0.0) | (flag == 1.0)):
                _fail(
                    f"{where}: {name}'s entity presence flags (column {entities.presence_index} "
                    f"of each entity row) hold {sorted(set(flag.ravel().tolist()))[:5]}; "
                    "expected only 0 and 1"
                )
    mask = np.asarray(ts.action_mask)
    alive = np.asarray(ts.alive)
    if np.any(alive & ~mask.any(axis=-1)):
        _fail(f"{where}: an alive agent has no allowed action")


def _check_entities(env: MultiAgentEnv[Any, Any], params: Any) -> ObservationEntities | None:
    """The environment's entity layout, checked against its observation spec (or ``None``)."""
    layout = env.observation_entities(params)
    if layout is None:
        return None
    if not isinstance(layout, ObservationEntities):
        _fail(f"observation_entities returned {layout!r}, not ObservationEntities or None")
    obs_spec = env.observation_spec(params)
    if not isinstance(obs_spec, Box) or len(obs_spec.shape) != 1:
        _fail(f"observation_entities needs a flat Box observation; the spec is {obs_spec!r}")
    if layout.obs_dim != obs_spec.shape[0]:
        _fail(
            f"observation_entities: self_dim {layout.self_dim} + n_entities "
            f"{layout.n_entities} × entity_dim {layout.entity_dim} = {layout.obs_dim}, but the "
            f"observation has {obs_spec.shape[0]} entries"
        )
    return layout


def _check_team_state(team: Any, where: str) -> None:
    """Fail unless ``team`` is one finite float32 vector ``(team_dim,)``."""
    arr = np.asarray(team)
    if arr.ndim != 1:
        _fail(f"{where}: team_state has shape {arr.shape}, expected one vector (team_dim,)")
    if arr.dtype != np.float32:
        _fail(f"{where}: team_state has dtype {arr.dtype}, expected float32")
    if not np.all(np.isfinite(arr)):
        _fail(f"{where}: team_state holds NaN or inf")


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
    reset_strategy: str = "every-step",
) -> None:
    """Check that ``env`` with ``params`` honours the environment contract.

    ``reset_strategy`` other than ``"every-step"`` (see :mod:`spacemarl.core.reset`) adds
    :func:`check_reset_strategy` of that strategy (a batch of ``batch`` environments, seed
    ``seed``) to the checks below, which are those of ``env.step`` itself.

    Checks: reset/step run eagerly, under ``jit`` and under ``vmap``; shapes and dtypes match the
    specs; values are finite; observations lie inside the (per-dimension) observation bounds;
    the same key gives the same trajectory; batched == unbatched; jit == eager; auto-reset
    happens exactly at the time limit (``state.time`` restarts, ``obs`` is the reset
    observation, ``final_obs`` the last one); masks and ``alive`` are consistent.

    The core's fields: ``global_state`` is ``(num_agents, d) float32``, finite and equal to
    ``env.global_state`` of the returned state (the reset's after an auto-reset);
    ``final_alive``, ``final_action_mask`` and ``final_global_state`` equal ``alive``,
    ``action_mask`` and ``global_state`` while the episode goes on and, after an auto-reset,
    describe the state ``step_once`` reached (computed before the merge); ``team_state`` of the
    global state is one finite float32 vector, the same batched and unbatched.

    An ``observation_entities`` layout must add up to the observation width, and its presence
    flags must be 0 or 1. Raises :class:`EnvCheckError` on failure.
    """
    if reset_strategy != "every-step":
        from spacemarl.core.reset import check_strategy

        check_strategy(reset_strategy)  # refuse a bad name before the checks run
    key = jax.random.PRNGKey(seed)
    steps = n_steps if n_steps is not None else env.max_steps + 3
    spec = env.action_spec(params)
    if not isinstance(spec, Discrete | Box | MultiDiscrete):
        _fail(f"action_spec returned {spec!r}, not a spacemarl space")
    entities = _check_entities(env, params)

    # eager reset / step
    state, ts = env.reset(key, params)
    if int(state.time) != 0:
        _fail(f"reset: state.time is {int(state.time)}, expected 0")
    gs = np.asarray(env.global_state(state, params))
    if gs.ndim != 2 or gs.shape[0] != env.num_agents or not np.all(np.isfinite(gs)):
        _fail(f"global_state has shape {gs.shape} or non-finite values")
    if gs.dtype != np.float32:
        _fail(f"global_state has dtype {gs.dtype}, expected float32")
    state_dim = gs.shape[1]

    def check(ts: TimeStep, where: str) -> None:
        _check_timestep(env, ts, params, where, state_dim, entities)

    check(ts, "reset")
    _trees_close(ts.global_state, gs, "reset: global_state vs env.global_state of the state")
    _trees_close(ts.final_alive, ts.alive, "reset: final_alive vs alive")
    _trees_close(ts.final_global_state, gs, "reset: final_global_state vs global_state")
    team = env.team_state(ts.global_state, params)
    _check_team_state(team, "reset")
    actions = sample_actions(env, jax.random.PRNGKey(seed + 1), ts, params)
    if not bool(jnp.all(jax.vmap(spec.contains)(actions))):
        _fail("sampled actions are not contained in action_spec")
    k_step = jax.random.PRNGKey(seed + 2)
    eager_state, eager_ts = env.step(k_step, state, actions, params)
    check(eager_ts, "step")

    # jit == eager
    jit_reset = jax.jit(env.reset)
    jit_step = jax.jit(env.step)
    jit_team = jax.jit(env.team_state)
    _trees_close(jit_reset(key, params), (state, ts), "jit reset vs eager reset")
    _trees_close(
        jit_step(k_step, state, actions, params), (eager_state, eager_ts), "jit step vs eager"
    )
    _trees_close(jit_team(ts.global_state, params), team, "jit team_state vs eager")

    # same key → same trajectory; a full rollout with auto-reset
    rollout = jax.jit(lambda k: _rollout(env, k, params, steps))
    out1 = rollout(key)
    out2 = rollout(key)
    _trees_close(out1, out2, "same key, two rollouts")
    # host copies once: the per-step checks below slice NumPy arrays, not device arrays
    traj, times, state_rows, teams = jax.tree_util.tree_map(np.asarray, out1)
    for t in range(steps):
        check(jax.tree_util.tree_map(lambda x, t=t: x[t], traj), f"step {t}")
    rows_close = np.isclose(traj.global_state, state_rows, rtol=1e-5, atol=1e-5)
    rows_close = rows_close.reshape(steps, -1).all(axis=-1)
    if not rows_close.all():
        _fail(
            f"step {int(np.argmin(rows_close))}: global_state vs env.global_state of the "
            "returned state: values differ"
        )
    if teams.shape[1:] != np.shape(team):
        _fail(f"team_state has shape {teams.shape[1:]} after a step, {np.shape(team)} at reset")
    for t in range(steps):
        _check_team_state(teams[t], f"step {t}")

    # auto-reset and truncation
    done = traj.terminated | traj.truncated
    truncated, terminated = traj.truncated, traj.terminated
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
            continue
        if times[t] != expected_time:
            _fail(f"step {t}: state.time {times[t]}, expected {expected_time}")
        if expected_time >= env.max_steps:
            _fail(f"step {t}: no truncation at max_steps {env.max_steps}")
        # while the episode goes on, each final_* field is its current twin, exactly
        for name in ("obs", "action_mask", "alive", "global_state"):
            now, final = getattr(traj, name)[t], getattr(traj, f"final_{name}")[t]
            if not np.array_equal(now, final):
                _fail(f"step {t}: final_{name} differs from {name} although the episode goes on")

    # the step that ends an episode: final_* fields from the state step_once reached, the
    # others from the reset for the reset key
    jit_step_once = jax.jit(env.step_once)
    s, t_ = jit_reset(jax.random.PRNGKey(seed + 3), params)
    k = jax.random.PRNGKey(seed + 4)
    for _ in range(env.max_steps + 1):
        k, k_act, k_step = jax.random.split(k, 3)
        a = sample_actions(env, k_act, t_, params)
        s_next, t_next = jit_step(k_step, s, a, params)
        if bool(t_next.done):
            break
        s, t_ = s_next, t_next
    else:
        _fail(f"no episode ended within max_steps + 1 = {env.max_steps + 1} steps")
    k_once, k_reset = jax.random.split(k_step)
    reached, reached_ts = jit_step_once(k_once, s, a, params)
    check(reached_ts, "step_once")
    for name in ("obs", "action_mask", "alive", "global_state"):
        _trees_close(
            getattr(reached_ts, f"final_{name}"),
            getattr(reached_ts, name),
            f"step_once: final_{name} vs {name} (no auto-reset)",
        )
    reset_state, want = jit_reset(k_reset, params)
    _trees_close(t_next.obs, want.obs, "obs after auto-reset vs reset_env obs")
    _trees_close(t_next.alive, want.alive, "alive after an auto-reset vs reset's alive")
    _trees_close(
        t_next.global_state, want.global_state, "global_state after an auto-reset vs reset's"
    )
    _trees_close(
        t_next.global_state,
        env.global_state(reset_state, params),
        "global_state after an auto-reset vs env.global_state of the reset state",
    )
    _trees_close(t_next.final_obs, reached_ts.obs, "final_obs vs the obs step_once reached")
    _trees_close(
        t_next.final_alive,
        reached_ts.alive,
        "final_alive after an auto-reset vs the alive set of the state step_once reached",
    )
    _trees_close(
        t_next.final_global_state,
        env.global_state(reached, params),
        "final_global_state after an auto-reset vs env.global_state of the state step_once reached",
    )

    # batched == unbatched
    keys = jax.random.split(jax.random.PRNGKey(seed + 5), batch)
    b_state, b_ts = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    b_actions = jax.vmap(lambda k, t: sample_actions(env, k, t, params))(keys, b_ts)
    b_next = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))(keys, b_state, b_actions, params)
    b_team = jax.jit(jax.vmap(env.team_state, in_axes=(0, None)))(b_next[1].global_state, params)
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
        _trees_close(
            b_team[b], jit_team(one_next[1].global_state, params), "batched team_state vs unbatched"
        )
    if reset_strategy != "every-step":
        check_reset_strategy(env, params, reset_strategy, seed=seed, batch=batch)


def _strategy_rollout(batched: Any, key: Array, params: Any, n_steps: int) -> Any:
    """Scan ``n_steps`` random-action steps of a :class:`~spacemarl.core.reset.BatchedEnv`.

    Returns the first time steps, the stacked time steps ``(n_steps, B, …)``, the states
    reached ``(n_steps, B, …)`` and the keys each step used ``(n_steps, B)``.
    """
    env = batched.env
    key_reset, key_run = jax.random.split(key)
    state, ts0 = batched.reset(key_reset, params)
    act = jax.vmap(lambda k, t: sample_actions(env, k, t, params))

    def body(carry: tuple[Any, TimeStep], k: Array) -> tuple[tuple[Any, TimeStep], Any]:
        state, ts = carry
        k_act, k_step = jax.random.split(k)
        keys = jax.random.split(k_step, batched.num_envs)
        actions = act(jax.random.split(k_act, batched.num_envs), ts)
        state, ts = batched.step(keys, state, actions, params)
        return (state, ts), (ts, state.envs, keys, actions)

    _, (traj, states, keys, actions) = jax.lax.scan(
        body, (state, ts0), jax.random.split(key_run, n_steps)
    )
    return ts0, traj, states, keys, actions


def check_reset_strategy(
    env: MultiAgentEnv[Any, Any],
    params: Any,
    strategy: str,
    *,
    seed: int = 0,
    batch: int = 3,
    n_steps: int | None = None,
) -> None:
    """Check ``env``'s batched stepping under a reset strategy of :mod:`spacemarl.core.reset`.

    A random-action rollout of ``batch`` environments over ``n_steps`` steps (default
    ``2 · max_steps + 3``, so that every environment ends at least one episode and an
    optimistic pool of ``batch`` entries is drawn again) must: run under ``jit`` and give the
    same trajectory for the same key; pass the per-step checks of :func:`check_env` on every
    row (shapes, dtypes, finite values, observation bounds, ``global_state`` equal to
    ``env.global_state`` of the returned state, ``final_*`` equal to their current twins while
    an episode goes on, ``state.time`` restarting exactly where an episode ends, truncation at
    ``max_steps``); and equal a reference built from the unbatched ``step_once`` and ``reset``:
    ``"every-step"`` and ``"per-episode"`` must equal ``vmap(env.step)`` bit for bit,
    ``"optimistic"`` must start each ending environment from the next unused pool entry
    ``reset(split(draw_key, batch)[i])`` in batch order, with the keys the module documents.

    Raises:
        EnvCheckError: on the first failure, naming the step, the row and the field.
        ValueError: an unknown strategy.
    """
    from spacemarl.core.reset import POOL_SALT, BatchedEnv, check_strategy

    check_strategy(strategy)
    steps = n_steps if n_steps is not None else 2 * env.max_steps + 3
    batched = BatchedEnv(env, batch, reset=strategy)
    key = jax.random.PRNGKey(seed)
    rollout = jax.jit(lambda k: _strategy_rollout(batched, k, params, steps))
    first = rollout(key)
    _trees_close(first, rollout(key), f"{strategy}: same key, two rollouts")
    ts0, traj, states, keys, actions = jax.tree_util.tree_map(np.asarray, first)
    state_dim = ts0.global_state.shape[-1]
    entities = _check_entities(env, params)
    rows = jax.jit(jax.vmap(jax.vmap(lambda s: env.global_state(s, params))))(states)
    for t in range(steps):
        for b in range(batch):
            where = f"{strategy}: step {t}, environment {b}"
            one = jax.tree_util.tree_map(lambda x, t=t, b=b: x[t, b], traj)
            _check_timestep(env, one, params, where, state_dim, entities)
    if not np.allclose(traj.global_state, np.asarray(rows), rtol=1e-5, atol=1e-5):
        _fail(f"{strategy}: global_state vs env.global_state of the returned state differ")
    done = traj.terminated | traj.truncated
    times = states.time
    for b in range(batch):
        expected = 0
        for t in range(steps):
            expected += 1
            where = f"{strategy}: step {t}, environment {b}"
            if done[t, b]:
                if times[t, b] != 0:
                    _fail(f"{where}: the episode ended but state.time is {times[t, b]}, not 0")
                early = expected < env.max_steps and env.early_truncation
                if traj.truncated[t, b] and expected != env.max_steps and not early:
                    _fail(f"{where}: truncated after {expected} steps, max_steps {env.max_steps}")
                expected = 0
                continue
            if times[t, b] != expected:
                _fail(f"{where}: state.time {times[t, b]}, expected {expected}")
            for name in ("obs", "action_mask", "alive", "global_state"):
                now, final = getattr(traj, name)[t, b], getattr(traj, f"final_{name}")[t, b]
                if not np.array_equal(now, final):
                    _fail(f"{where}: final_{name} differs from {name} although the episode goes on")
    if not done.any(axis=0).all():
        _fail(f"{strategy}: an environment ended no episode in {steps} steps")

    # the reference: env.step_once / env.reset vmapped, the strategy's keys, the pool's
    # entries handed out on the host in batch order
    key_reset, _ = jax.random.split(key)
    reset_b = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    step_once_b = jax.jit(jax.vmap(env.step_once, in_axes=(0, 0, 0, None)))
    merge_b = jax.jit(jax.vmap(env.merge_reset))
    split_b = jax.jit(jax.vmap(jax.random.split))
    state_ref, _ = reset_b(jax.random.split(key_reset, batch), params)
    pool_key = jax.random.fold_in(key_reset, POOL_SALT)
    pool: Any = None
    unused: list[int] = []
    for t in range(steps):
        halves = split_b(jnp.asarray(keys[t]))
        reached, ts = step_once_b(halves[:, 0], state_ref, jnp.asarray(actions[t]), params)
        ending = np.flatnonzero(np.asarray(ts.done))
        if strategy == "optimistic":
            if pool is None or len(unused) < len(ending):
                pool_key, draw_key = jax.random.split(pool_key)
                pool = reset_b(jax.random.split(draw_key, batch), params)
                unused = list(range(batch))
            index = np.zeros(batch, np.int32)
            for row in ending:
                index[row] = unused.pop(0)
            fresh = jax.tree_util.tree_map(lambda x, i=index: x[i], pool)
        else:
            fresh = reset_b(halves[:, 1], params)
        state_ref, ts = merge_b(ts.done, *fresh, reached, ts)
        got = jax.tree_util.tree_map(lambda x, t=t: x[t], (states, traj))
        _trees_close(got, (state_ref, ts), f"{strategy}: step {t} vs the reference")

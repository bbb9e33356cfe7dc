"""Scratch: where the rover step's time goes, and proposed speed-ups timed beside the original.

Standalone copies of the hot functions of ``src/spacemarl/envs/rover/env.py`` and
``objective.py`` (which this file does not modify), each timed side by side with the original
in one run, as jitted ``lax.scan`` loops over a vmapped batch, interleaved round by round (the
machine is shared: the minimum over rounds is the figure of merit, the median is also shown).

    .venv/bin/python benchmarks/scratch_rover_opt.py            # components + full step
    .venv/bin/python benchmarks/scratch_rover_opt.py --quick    # fewer rounds

Proposed changes (each checked for equal outputs against the original below):

1. ``_observe``: draw the dropout/noise random numbers only when ``sensor_dropout > 0`` or
   ``observation_noise > 0`` (``lax.cond`` on a predicate of the params; under a vmap over the
   batch with shared params the predicate is unbatched and the cond stays a real branch; with
   zero noise the output is bit-identical because ``uniform >= 0`` always keeps the reading).
2. ``closed_form_step_values``: the k + 1 smallest per POI by ``min`` reductions with tie counts
   instead of ``lax.top_k`` (which XLA:CPU lowers to a full stable sort of every row).
3. ``sense``: x / y as separate ``(N, K)`` arrays, sector sums as ``where``-sums over sign-test
   masks instead of a one-hot tensor contracted by ``einsum`` (XLA:CPU emits four batched dots
   of 1×10 by 10×4 — 81,920 tiny matmuls per call at batch 8192).
4. (core, not env) a batched step that computes the vmapped reset only when some environment
   of the batch is done: ``lax.cond(any(done), reset-and-merge, identity)`` outside the vmap.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import spacemarl  # noqa: E402
from spacemarl.core.check import sample_actions  # noqa: E402
from spacemarl.envs.rover.env import RoverEnv, RoverParams, RoverState  # noqa: E402
from spacemarl.envs.rover.objective import metric_distance  # noqa: E402

Array = jax.Array
# Wall-clock by default; ``--cpu-time`` switches to this process's CPU time, which other
# processes on the shared machine disturb far less (XLA:CPU runs these loops on one thread).
CLOCK: Callable[[], float] = time.perf_counter


# -- proposed replacements -------------------------------------------------------------------
def smallest_sorted(masked: Array, width: int) -> Array:
    """The ``width`` smallest of each row of ``masked (M, N)``, ascending, with multiplicity.

    Sort-free: level by level, the next distinct value is a ``min`` over the entries above the
    previous level and its multiplicity a count; slot j takes the last level whose count-before
    is ≤ j. Equal to ``-lax.top_k(-masked, width)[0]`` (also for ties and ``inf`` entries).
    """
    prev = jnp.full(masked.shape[:-1], -jnp.inf, masked.dtype)
    before = jnp.zeros(masked.shape[:-1], jnp.int32)
    slots = [jnp.full(masked.shape[:-1], jnp.inf, masked.dtype) for _ in range(width)]
    for _ in range(width):
        level = jnp.min(jnp.where(masked > prev[..., None], masked, jnp.inf), axis=-1)
        count = jnp.sum(masked == level[..., None], axis=-1, dtype=jnp.int32)
        for j in range(width):
            slots[j] = jnp.where(before <= j, level, slots[j])
        before = before + count
        prev = level
    return jnp.stack(slots, axis=-1)


def two_smallest(masked: Array) -> tuple[Array, Array]:
    """Smallest and second smallest of each row (the second equals the first on a tie)."""
    s1 = jnp.min(masked, axis=-1)
    is_min = masked == s1[..., None]
    rest = jnp.min(jnp.where(is_min, jnp.inf, masked), axis=-1)
    s2 = jnp.where(jnp.sum(is_min, axis=-1) >= 2, s1, rest)
    return s1, s2


def smallest_sorted_reduce(masked: Array, width: int) -> Array:
    """As :func:`smallest_sorted`, in ONE variadic ``lax.reduce`` over the last axis.

    The reduction carries the ``width`` smallest so far as a sorted tuple; two tuples merge by
    the order-statistic identity ``c_j = min_i max(a_{i-1}, b_{j-i})`` (``a_{-1} = -inf``), an
    associative and commutative combine, so XLA may reduce in any order.
    """
    inf = jnp.asarray(jnp.inf, masked.dtype)

    def combine(a: tuple[Array, ...], b: tuple[Array, ...]) -> tuple[Array, ...]:
        out = []
        for j in range(width):
            best = b[j]  # i = 0: max(-inf, b_j)
            for i in range(1, j + 2):
                left = a[i - 1]
                right = b[j - i] if j - i >= 0 else None
                term = left if right is None else jnp.maximum(left, right)
                best = jnp.minimum(best, term)
            out.append(best)
        return tuple(out)

    operands = (masked,) + tuple(jnp.full_like(masked, jnp.inf) for _ in range(width - 1))
    out = jax.lax.reduce(operands, (inf,) * width, combine, (masked.ndim - 1,))
    return jnp.stack(out, axis=-1)


def sum_where_reduce(weights: Array, masks: tuple[Array, ...]) -> Array:
    """``stack([sum(where(m, weights, 0), -1) for m in masks], -1)`` as one variadic reduce."""
    zero = jnp.zeros((), weights.dtype)
    terms = tuple(jnp.where(m, weights, zero) for m in masks)
    out = jax.lax.reduce(
        terms, (zero,) * len(terms), lambda a, b: tuple(x + y for x, y in zip(a, b, strict=True)),
        (weights.ndim - 1,),
    )
    return jnp.stack(out, axis=-1)


def closed_form_step_values_opt(
    delta: Array, eligible: Array, poi_values: Array, coupling: int, variadic: bool = False
) -> tuple[Array, Array, Array]:
    """``objective.closed_form_step_values`` with the order statistics taken sort-free.

    ``variadic``: one variadic reduce per POI row (:func:`smallest_sorted_reduce`) instead of
    level-by-level ``min`` / count passes.
    """
    n_rovers = delta.shape[-1]
    masked = jnp.where(eligible, delta, jnp.inf)
    alone = jnp.where(eligible, poi_values[:, None] / jnp.where(eligible, delta, 1.0), 0.0)
    if coupling == 1:
        if n_rovers >= 2 and variadic:
            two = smallest_sorted_reduce(masked, 2)
            s1, s2 = two[:, 0], two[:, 1]
        elif n_rovers >= 2:
            s1, s2 = two_smallest(masked)
        else:
            s1, s2 = masked[:, 0], jnp.full(masked.shape[:1], jnp.inf)
        full = jnp.where(jnp.isfinite(s1), poi_values / jnp.where(jnp.isfinite(s1), s1, 1.0), 0.0)
        rest = jnp.where(masked <= s1[:, None], s2[:, None], s1[:, None])
        removed = jnp.where(
            jnp.isfinite(rest), poi_values[:, None] / jnp.where(jnp.isfinite(rest), rest, 1.0), 0.0
        )
        return full, removed, alone
    k = coupling
    width = min(k + 1, n_rovers)
    smallest = (smallest_sorted_reduce if variadic else smallest_sorted)(masked, width)
    if width < k + 1:
        pad = jnp.full(smallest.shape[:1] + (k + 1 - width,), jnp.inf)
        smallest = jnp.concatenate([smallest, pad], axis=-1)
    kth = smallest[:, k - 1]
    sum_k = jnp.sum(jnp.where(jnp.isfinite(smallest[:, :k]), smallest[:, :k], 0.0), axis=-1)
    has_k = jnp.isfinite(kth)
    full = jnp.where(has_k, poi_values * k / jnp.where(has_k, sum_k, 1.0), 0.0)
    kplus = smallest[:, k]
    has_kplus = jnp.isfinite(kplus)
    swapped = sum_k[:, None] - jnp.where(jnp.isfinite(masked), masked, 0.0) + kplus[:, None]
    among = masked <= kth[:, None]
    removed_ok = jnp.where(among, has_kplus[:, None], has_k[:, None])
    removed_sum = jnp.where(among, swapped, sum_k[:, None])
    removed = jnp.where(
        removed_ok, poi_values[:, None] * k / jnp.where(removed_ok, removed_sum, 1.0), 0.0
    )
    return full, removed, alone


class ObserveGated(RoverEnv):
    """Change 1 only: the noise/dropout draws behind ``lax.cond``."""

    def _observe(self, key: Array, state: RoverState, params: RoverParams) -> Array:
        reading = self.sense(state, params)

        def corrupt(reading: Array) -> Array:
            key_drop, key_noise = jax.random.split(key)
            keep = jax.random.uniform(key_drop, reading.shape) >= params.sensor_dropout
            noise = params.observation_noise * jax.random.normal(key_noise, reading.shape)
            return jnp.maximum(jnp.where(keep, reading + noise, 0.0), 0.0)

        noisy = (params.sensor_dropout > 0) | (params.observation_noise > 0)
        reading = jax.lax.cond(noisy, corrupt, lambda r: r, reading)
        return jnp.where(state.alive[:, None], reading, 0.0).astype(jnp.float32)


class ValuesSortFree(ObserveGated):
    """Changes 1 + 2: sort-free order statistics in ``_step_values``."""

    variadic = False

    def _step_values(self, state: RoverState, params: RoverParams) -> tuple[Array, Array]:
        if self.reward not in ("global", "local", "difference"):
            return super()._step_values(state, params)
        d2, delta = self._poi_geometry(state, params)
        eligible = (d2 <= jnp.square(params.observation_radius)) & state.alive[None, :]
        full, removed, alone = closed_form_step_values_opt(
            delta, eligible, state.poi_values, self.coupling, self.variadic
        )
        if self.reward == "global":
            return full, full[None, :]
        if self.reward == "local":
            return full, alone.T
        return full, jnp.concatenate([full[None, :], removed.T], axis=0)


class SenseWhere(ValuesSortFree):
    """Changes 1 + 2 + 3: split-coordinate sensing with where-sums per sector."""

    def sense(self, state: RoverState, params: RoverParams) -> Array:
        return sense_opt(self, state, params, self.variadic)


class Variadic(SenseWhere):
    """Changes 1–3 + 5: the sector sums and the order statistics as variadic reductions."""

    variadic = True


def sense_opt(
    env: RoverEnv, state: RoverState, params: RoverParams, variadic: bool = False
) -> Array:
    """``RoverEnv.sense`` with x / y split and sector sums by ``where`` (no einsum).

    ``variadic``: the four sector sums of each reading in one variadic reduce.
    """
    px, py = state.positions[:, 0], state.positions[:, 1]
    cos, sin = jnp.cos(state.headings)[:, None], jnp.sin(state.headings)[:, None]

    def relative(ex: Array, ey: Array) -> tuple[Array, Array, Array]:
        dx = ex[None, :] - px[:, None]  # (N, K): entity k seen from rover i
        dy = ey[None, :] - py[:, None]
        return dx * dx + dy * dy, cos * dx + sin * dy, -sin * dx + cos * dy

    rd2, rx, ry = relative(px, py)
    others = (~jnp.eye(env.num_agents, dtype=bool)) & state.alive[None, :]
    rover_w = jnp.where(
        others & (rd2 <= jnp.square(params.communication_radius)),
        1.0 / metric_distance(rd2, params.delta_min, env.distance_metric),
        0.0,
    )
    pd2, qx, qy = relative(state.poi_positions[:, 0], state.poi_positions[:, 1])
    poi_w = jnp.where(
        pd2 <= jnp.square(params.poi_sensing_radius),
        state.poi_values[None, :] / metric_distance(pd2, params.delta_min, env.distance_metric),
        0.0,
    )

    def per_sector(w: Array, xb: Array, yb: Array) -> Array:
        if env.n_sectors != 4:
            return jnp.einsum("nk,nks->ns", w, env.sectors(xb, yb))
        masks = (
            (xb > 0) & (yb >= 0),
            (xb <= 0) & (yb > 0),
            (xb < 0) & (yb <= 0),
            (xb >= 0) & (yb < 0),
        )
        if variadic:
            return sum_where_reduce(w, masks)
        return jnp.stack([jnp.sum(jnp.where(m, w, 0.0), axis=-1) for m in masks], axis=-1)

    return jnp.concatenate([per_sector(rover_w, rx, ry), per_sector(poi_w, qx, qy)], axis=-1)


def lazy_reset_step(env: RoverEnv) -> Callable[..., Any]:
    """Change 4 (core): vmapped ``env.step`` whose vmapped reset runs only if any env is done.

    Equal to ``vmap(env.step)``: the same key split, the same merge; the reset is skipped only
    when no environment of the batch needs it.
    """
    step_env = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))
    reset_env = jax.vmap(env.reset_env, in_axes=(0, None))

    def step(keys: Array, state: Any, actions: Array, params: Any) -> Any:
        split = jax.vmap(jax.random.split)(keys)
        key_step, key_reset = split[:, 0], split[:, 1]
        next_state, ts = step_env(key_step, state, actions, params)
        truncated = (next_state.time >= env.max_steps) & ~ts.terminated
        done = ts.terminated | truncated
        ts = ts.replace(final_obs=ts.obs, truncated=truncated)

        def merge(args: Any) -> Any:
            next_state, ts = args
            reset_state, reset_ts = reset_env(key_reset, params)

            def pick(r: Array, s: Array) -> Array:
                d = done.reshape(done.shape + (1,) * (s.ndim - 1))
                return jnp.where(d, r, s)

            state = jax.tree_util.tree_map(pick, reset_state, next_state)
            ts = ts.replace(
                obs=pick(reset_ts.obs, ts.obs),
                alive=pick(reset_ts.alive, ts.alive),
                action_mask=pick(reset_ts.action_mask, ts.action_mask),
            )
            return state, ts

        return jax.lax.cond(jnp.any(done), merge, lambda a: a, (next_state, ts))

    return step


# -- set-up ----------------------------------------------------------------------------------
def goal_overrides(reward: str = "difference", n: int = 10, m: int = 20, coupling: int = 1) -> dict:
    """10 rovers / 20 POIs on the 40 × 40 world, a fixed random layout (as compare_anchors)."""
    rng = np.random.default_rng(20)
    pos = rng.uniform(2.0, 38.0, (m, 2)).astype(np.float32)
    val = rng.uniform(1.0, 10.0, m).astype(np.float32)
    return {"n_rovers": n, "n_pois": m, "reward": reward, "coupling": coupling,
            "poi_positions": pos, "poi_values": val}


def build(cls: type[RoverEnv], overrides: dict) -> tuple[RoverEnv, RoverParams]:
    """``make("rover-v0", …)`` but with the environment class ``cls``."""
    env0, params = spacemarl.make("rover-v0", "paper-fig4", **overrides)
    env = cls(
        n_rovers=env0.num_agents, n_pois=env0.n_pois, max_steps=env0.max_steps,
        coupling=env0.coupling, n_sectors=env0.n_sectors, reward=env0.reward,
        distance_metric=env0.distance_metric, bounded=env0.bounded, poi_layout=env0.poi_layout,
    )
    return env, params


def full_rollout(env: RoverEnv, batch: int, steps: int, step_fn: Callable | None = None) -> Callable:
    """The benchmark's rollout (as ``spacemarl.bench.make_rollout``), optionally another step."""
    step = step_fn or jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def run(state: Any, ts: Any, key: Array, params: Any) -> Any:
        act = jax.vmap(lambda k, t: sample_actions(env, k, t, params))

        def body(carry: Any, k: Array) -> Any:
            state, ts = carry
            k_act, k_step = jax.random.split(k)
            actions = act(jax.random.split(k_act, batch), ts)
            state, ts = step(jax.random.split(k_step, batch), state, actions, params)
            return (state, ts), (ts.obs[:, :2].sum(), ts.reward.sum())

        return jax.lax.scan(body, (state, ts), jax.random.split(key, steps))

    return jax.jit(run)


def component_loop(fn: Callable, steps: int) -> Callable:
    """Scan ``fn(state, key, params) -> pytree`` ``steps`` times with a fresh key each step.

    The sum of every output leaf per environment nudges the positions and headings, so that no
    part of ``fn`` is loop-invariant (hoisted) or dead (eliminated).
    """

    def run(state: Any, key: Array, params: Any) -> Any:
        def body(carry: Any, i: Array) -> Any:
            s = carry
            out = fn(s, jax.random.fold_in(key, i), params)
            total = sum(
                jnp.sum(x.astype(jnp.float32).reshape(x.shape[0], -1), axis=-1)
                for x in jax.tree_util.tree_leaves(out)
            )
            s = s.replace(
                positions=s.positions + 1e-7 * total[:, None, None],
                headings=s.headings + 1e-7 * total[:, None],
            )
            return s, None

        return jax.lax.scan(body, state, jnp.arange(steps))[0]

    return jax.jit(run)


def interleaved(cases: dict[str, tuple[Callable, tuple]], rounds: int) -> dict[str, list[float]]:
    """Warm each case up, then time one call of every case per round, round after round."""
    for fn, args in cases.values():
        jax.block_until_ready(fn(*args))
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(rounds):
        for name, (fn, args) in cases.items():
            t0 = CLOCK()
            jax.block_until_ready(fn(*args))
            times[name].append(CLOCK() - t0)
    return times


def report(title: str, times: dict[str, list[float]], batch: int, steps: int, base: str) -> None:
    """Print ms per step and env-steps/s (min and median over rounds) and speed-up vs ``base``."""
    print(f"\n{title} (batch {batch}, {steps} steps/call, {len(next(iter(times.values())))} rounds)")
    print(f"{'case':44s} {'ms/step min':>11s} {'median':>8s} {'env-steps/s (min)':>18s} {'×':>6s}")
    ref = min(times[base])
    for name, ts in times.items():
        best = min(ts)
        print(f"{name:44s} {best / steps * 1e3:11.2f} {statistics.median(ts) / steps * 1e3:8.2f} "
              f"{batch * steps / best:18.3e} {ref / best:6.2f}")


# -- checks ----------------------------------------------------------------------------------
def check_equal(overrides: dict, batch: int = 64, steps: int = 90) -> None:
    """Original vs proposed env (and lazy-reset step): same obs, rewards and credit."""
    env0, params = build(RoverEnv, overrides)
    env1, _ = build(SenseWhere, overrides)
    env2, _ = build(Variadic, overrides)
    key = jax.random.PRNGKey(3)
    init = jax.jit(jax.vmap(env0.reset, in_axes=(0, None)))
    state, ts = init(jax.random.split(key, batch), params)
    outs = []
    for env, step_fn in ((env0, None), (env1, None), (env1, lazy_reset_step(env1)), (env2, None)):
        run = full_rollout(env, batch, steps, step_fn)
        (s, t), _ = run(state, ts, key, params)
        outs.append((s, t))
    for i, (s, t) in enumerate(outs[1:], 1):
        for name, a, b in (("obs", outs[0][1].obs, t.obs), ("reward", outs[0][1].reward, t.reward),
                           ("credit", outs[0][1].info.credit, t.info.credit),
                           ("positions", outs[0][0].positions, s.positions),
                           ("best", outs[0][0].best, s.best)):
            err = float(jnp.max(jnp.abs(a - b)))
            scale = float(jnp.max(jnp.abs(a))) + 1e-12
            ok = np.allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)
            if not ok:
                raise AssertionError(f"variant {i}: {name} differs (max |Δ| {err:.3g}, scale {scale:.3g})")
    # order statistics on random rows with ties and infs
    rng = np.random.default_rng(0)
    x = rng.integers(0, 6, (4096, 10)).astype(np.float32)
    x[rng.random(x.shape) < 0.3] = np.inf
    for width in (2, 3, 4):
        want = -jax.lax.top_k(-jnp.asarray(x), width)[0]
        got = smallest_sorted(jnp.asarray(x), width)
        assert np.array_equal(np.asarray(want), np.asarray(got)), width
        got = smallest_sorted_reduce(jnp.asarray(x), width)
        assert np.array_equal(np.asarray(want), np.asarray(got)), width
    s1, s2 = two_smallest(jnp.asarray(x))
    want = -jax.lax.top_k(-jnp.asarray(x), 2)[0]
    assert np.array_equal(np.asarray(want[:, 0]), np.asarray(s1))
    assert np.array_equal(np.asarray(want[:, 1]), np.asarray(s2))
    print(f"equal outputs: original vs proposed ({overrides['reward']}, coupling "
          f"{overrides.get('coupling', 1)}), {steps} steps at batch {batch}: ok")


# -- main ------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    """Run the equality checks, the component timings and the full-step timings."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=8192)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--cpu-time", action="store_true", help="time by process CPU time")
    p.add_argument("--skip", default="", help="comma list of: check,components,full,matched")
    args = p.parse_args(argv)
    rounds = 3 if args.quick else args.rounds
    global CLOCK
    if args.cpu_time:
        CLOCK = time.process_time
    skip = set(args.skip.split(","))
    B, T = args.batch, args.steps
    print(f"jax {jax.__version__} {jax.default_backend()}; load {open('/proc/loadavg').read().split()[:3]}")

    if "check" not in skip:
        check_equal(goal_overrides("difference"))
        check_equal(goal_overrides("global", n=5, m=7, coupling=2))
        check_equal(goal_overrides("difference", n=9, m=6, coupling=3))

    ov = goal_overrides("difference")
    env0, params = build(RoverEnv, ov)
    env1, _ = build(SenseWhere, ov)
    env2, _ = build(Variadic, ov)
    keys = jax.random.split(jax.random.PRNGKey(0), B)
    state, ts = jax.jit(jax.vmap(env0.reset, in_axes=(0, None)))(keys, params)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (B, env0.num_agents, 2), minval=-1, maxval=1)
    step_keys = jax.random.split(jax.random.PRNGKey(2), B)

    if "components" not in skip:
        V = jax.vmap  # noqa: N806
        env_g, _ = build(ObserveGated, ov)

        def comp(f: Callable) -> tuple[Callable, tuple]:
            return component_loop(f, T), (state, jax.random.PRNGKey(7), params)

        def keys_of(k: Array) -> Array:
            return jax.random.split(k, B)

        sv = lambda e: lambda s, k, p: V(lambda x: e._step_values(x, p))(s)  # noqa: E731
        se = lambda e: lambda s, k, p: V(e.step_env, in_axes=(0, 0, 0, None))(  # noqa: E731
            keys_of(k), s, actions, p)
        st_ = lambda e: lambda s, k, p: V(e.step, in_axes=(0, 0, 0, None))(  # noqa: E731
            keys_of(k), s, actions, p)
        rs = lambda e: lambda s, k, p: V(lambda kk: e.reset_env(kk, p))(keys_of(k))  # noqa: E731
        # component: [(label, fn)], the first is the original
        groups: dict[str, list[tuple[str, Callable]]] = {
            "sense": [
                ("orig: einsum over one-hot sectors", lambda s, k, p: V(lambda x: env0.sense(x, p))(s)),
                ("(3) split xy + 4 where-sums", lambda s, k, p: V(lambda x: sense_opt(env1, x, p))(s)),
                ("(5) … as one variadic reduce",
                 lambda s, k, p: V(lambda x: sense_opt(env1, x, p, True))(s)),
            ],
            "observe = sense + noise draws": [
                ("orig", lambda s, k, p: V(lambda kk, x: env0._observe(kk, x, p))(keys_of(k), s)),
                ("(1) draws behind lax.cond",
                 lambda s, k, p: V(lambda kk, x: env_g._observe(kk, x, p))(keys_of(k), s)),
            ],
            "step values D (C=11, M=20)": [
                ("orig: lax.top_k (a stable sort)", sv(env0)),
                ("(2) min + tie count", sv(env1)),
                ("(5) one variadic (s1, s2) reduce", sv(env2)),
            ],
            "move (+ drawing the actions)": [
                ("orig", lambda s, k, p: V(lambda x, a: env0.move(x.positions, x.headings, a, x.alive, p))(
                    s, jax.random.uniform(k, (B, env0.num_agents, 2), minval=-1, maxval=1))),
            ],
            "reset_env": [("orig", rs(env0)), ("(1)+(3)", rs(env1)), ("(1)+(3)+(5)", rs(env2))],
            "sample_actions (+ split(k, B))": [
                ("core", lambda s, k, p: V(lambda kk: sample_actions(env0, kk, ts, p))(keys_of(k))),
            ],
            "split(k, B) alone": [("", lambda s, k, p: jax.random.key_data(keys_of(k)))],
            "step_env (no auto-reset)": [("orig", se(env0)), ("(1)+(2)+(3)", se(env1)),
                                         ("(1)+(2)+(3)+(5)", se(env2))],
            "env.step (auto-reset)": [("orig", st_(env0)), ("(1)+(2)+(3)", st_(env1)),
                                      ("(1)+(2)+(3)+(5)", st_(env2))],
        }
        cases: dict[str, tuple[Callable, tuple]] = {}
        for name, variants in groups.items():
            for label, fn in variants:
                cases[f"{name} | {label}"] = comp(fn)
        times = interleaved(cases, rounds)
        print(f"\ncomponents, 10 rovers / 20 POIs, D (batch {B}, {T} steps/call, {rounds} rounds; "
              "ms per step: min [median]; × = speed-up over the first line of the group)")
        for name, variants in groups.items():
            print(f"  {name}")
            base = min(times[f"{name} | {variants[0][0]}"])
            for label, _ in variants:
                t = times[f"{name} | {label}"]
                print(f"      {label:40s} {min(t) / T * 1e3:8.2f} [{statistics.median(t) / T * 1e3:7.2f}]"
                      f"  {base / min(t):5.2f}×")

    if "full" not in skip:
        variants: dict[str, tuple[Callable, tuple]] = {}
        for reward in ("difference", "global"):
            ov = goal_overrides(reward)
            for label, cls, lazy in (
                ("orig", RoverEnv, False),
                ("1 gated noise", ObserveGated, False),
                ("1+2 + sort-free", ValuesSortFree, False),
                ("1+2+3 + where-sum sense", SenseWhere, False),
                ("1+2+3+5 + variadic reductions", Variadic, False),
                ("1+2+3+5+4 + lazy batched reset", Variadic, True),
            ):
                env, params = build(cls, ov)
                run = full_rollout(env, B, T, lazy_reset_step(env) if lazy else None)
                variants[f"{reward[:4]} {label}"] = (run, (state, ts, jax.random.PRNGKey(5), params))
        times = interleaved(variants, rounds)
        report("full benchmark step (random actions + env.step), 10 rovers / 20 POIs", times, B, T,
               "diff orig")

    if "matched" not in skip:
        ov = goal_overrides("global", n=5, m=7, coupling=2)
        ov["observation_radius"] = 5.0
        variants = {}
        for batch in (1024, B):
            k = jax.random.split(jax.random.PRNGKey(0), batch)
            for label, cls, lazy in (("orig", RoverEnv, False), ("1+2+3", SenseWhere, False),
                                     ("1+2+3+5", Variadic, False), ("1+2+3+5+4", Variadic, True)):
                env, params = build(cls, ov)
                st, t0 = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(k, params)
                run = full_rollout(env, batch, T, lazy_reset_step(env) if lazy else None)
                variants[f"b{batch} {label}"] = (run, (st, t0, jax.random.PRNGKey(5), params))
        times = interleaved(variants, rounds)
        for batch in (1024, B):
            sub = {n: v for n, v in times.items() if n.startswith(f"b{batch} ")}
            report("matched setting (5 rovers, 7 POIs, k=2, G)", sub, batch, T, f"b{batch} orig")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Scratch: where the rover step's time goes, and proposed speed-ups timed beside the original.

Standalone copies of the hot functions of ``src/spacemarl/envs/rover/{env,objective,generator}.py``
and ``src/spacemarl/core/{env,check}.py`` (which this file does not modify), each checked for
equal outputs against the original and timed side by side with it in one run: jitted
``lax.scan`` loops over a vmapped batch, interleaved round by round. The machine is shared, so
each case reports the minimum over rounds of wall-clock time and of this process's CPU time
(XLA:CPU runs most of these loops on one thread; some fusions it splits over both cores, whose
CPU time then adds up).

    .venv/bin/python benchmarks/scratch_rover_opt.py                # checks, components, full step
    .venv/bin/python benchmarks/scratch_rover_opt.py --skip components --rounds 3

Proposed changes, cumulative (env = ``envs/rover``, core = ``core``):

1. env ``_observe``: draw the dropout / noise random numbers only when ``sensor_dropout > 0`` or
   ``observation_noise > 0`` (``lax.cond`` on the params; with the params shared by a vmapped
   batch the predicate is unbatched, so the cond stays a branch). With both zero the original
   output is reproduced bit for bit (``uniform >= 0`` keeps every reading, ``+ 0 * noise``).
2. env ``_poi_geometry`` / ``sense`` / ``_rover_d2``: squared distances as ``dx*dx + dy*dy``,
   not ``jnp.sum(diff * diff, axis=-1)``: XLA:CPU hands that size-2 reduction to its YNN
   reduce, which at ``(8192, 20, 10, 2)`` costs ~13 ms per call.
3. env / objective ``closed_form_step_values``: the k + 1 smallest distances per POI by one
   variadic ``lax.reduce`` (merge of sorted tuples) instead of ``lax.top_k``, which XLA:CPU
   lowers to a full stable sort of every ``(POI, ·)`` row.
4. env ``sense``: x / y as separate ``(N, K)`` arrays and the four sector sums of each reading
   as one variadic reduce of ``where``-masked weights, instead of a one-hot ``(N, K, 4)`` tensor
   contracted by ``einsum`` (XLA:CPU: four batched dots, 81,920 1×10·10×4 matmuls each).
5. env ``sample_start``: the dead-at-start and failure draws (a uniform and a ``randint``) only
   when their probabilities are > 0 (``lax.cond``; same keys, same values otherwise).
6. core ``MultiAgentEnv.step`` used batched: compute the vmapped reset only when some
   environment of the batch is done — ``lax.cond(any(done), reset-and-merge, identity)``
   outside the vmap (a ``step_batch`` helper); bit-identical to ``vmap(env.step)``.
7. core ``sample_actions`` (not used by the benchmark protocol, which keeps the core's): one
   draw of shape ``(n_agents, *shape)`` for a ``Box`` team instead of ``n_agents`` split keys
   and draws. Changes the random stream (same distribution), so it is timed, not compared.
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

import spacemarl
from spacemarl.core.check import sample_actions
from spacemarl.core.types import TimeStep
from spacemarl.envs.rover.env import RoverEnv, RoverMetrics, RoverParams, RoverState
from spacemarl.envs.rover.objective import metric_distance

Array = jax.Array


# -- (3) order statistics without a sort -----------------------------------------------------
def smallest_sorted_reduce(masked: Array, width: int) -> Array:
    """The ``width`` smallest entries of each row of ``masked (…, N)``, ascending, with ties.

    One variadic ``lax.reduce`` over the last axis whose carry is the ``width`` smallest so far
    as a sorted tuple; two sorted tuples merge by ``c_j = min_i max(a_{i-1}, b_{j-i})`` (with
    ``a_{-1} = -inf``), an associative and commutative combine. Equal to
    ``-lax.top_k(-masked, width)[0]``, ties and ``inf`` entries included.
    """
    inf = jnp.asarray(jnp.inf, masked.dtype)

    def combine(a: tuple[Array, ...], b: tuple[Array, ...]) -> tuple[Array, ...]:
        out = []
        for j in range(width):
            best = b[j]  # i = 0: max(a_{-1} = -inf, b_j)
            for i in range(1, j + 2):
                term = a[i - 1] if j - i < 0 else jnp.maximum(a[i - 1], b[j - i])
                best = jnp.minimum(best, term)
            out.append(best)
        return tuple(out)

    operands = (masked, *(jnp.full_like(masked, jnp.inf) for _ in range(width - 1)))
    out = jax.lax.reduce(operands, (inf,) * width, combine, (masked.ndim - 1,))
    return jnp.stack(out, axis=-1)


def closed_form_step_values_opt(
    delta: Array, eligible: Array, poi_values: Array, coupling: int
) -> tuple[Array, Array, Array]:
    """``objective.closed_form_step_values`` with the order statistics by one variadic reduce."""
    n_rovers = delta.shape[-1]
    masked = jnp.where(eligible, delta, jnp.inf)
    alone = jnp.where(eligible, poi_values[:, None] / jnp.where(eligible, delta, 1.0), 0.0)
    if coupling == 1:
        if n_rovers >= 2:
            two = smallest_sorted_reduce(masked, 2)
            s1, s2 = two[:, 0], two[:, 1]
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
    smallest = smallest_sorted_reduce(masked, width)
    if width < k + 1:
        pad = jnp.full((*smallest.shape[:1], k + 1 - width), jnp.inf)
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


# -- (4) sensing ----------------------------------------------------------------------------
def sector_masks(xb: Array, yb: Array) -> tuple[Array, Array, Array, Array]:
    """SPEC's four body-frame sectors (front-left, back-left, back-right, front-right)."""
    return ((xb > 0) & (yb >= 0), (xb <= 0) & (yb > 0), (xb < 0) & (yb <= 0), (xb >= 0) & (yb < 0))


def sum_where_reduce(weights: Array, masks: tuple[Array, ...]) -> Array:
    """``stack([sum(where(m, weights, 0), -1) for m in masks], -1)`` as ONE variadic reduce."""
    zero = jnp.zeros((), weights.dtype)
    terms = tuple(jnp.where(m, weights, zero) for m in masks)
    out = jax.lax.reduce(
        terms,
        (zero,) * len(terms),
        lambda a, b: tuple(x + y for x, y in zip(a, b, strict=True)),
        (weights.ndim - 1,),
    )
    return jnp.stack(out, axis=-1)


def sense_opt(env: RoverEnv, state: RoverState, params: RoverParams) -> Array:
    """``RoverEnv.sense``: x / y split, sector sums by one variadic reduce (no einsum)."""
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
        return sum_where_reduce(w, sector_masks(xb, yb))

    return jnp.concatenate([per_sector(rover_w, rx, ry), per_sector(poi_w, qx, qy)], axis=-1)


def sense_d2_only(env: RoverEnv, state: RoverState, params: RoverParams) -> Array:
    """``RoverEnv.sense`` verbatim except change 2 (explicit ``dx*dx + dy*dy``)."""
    pos, heading = state.positions, state.headings
    cos, sin = jnp.cos(heading)[:, None], jnp.sin(heading)[:, None]

    def body_frame(delta_xy: Array) -> tuple[Array, Array]:
        x_b = cos * delta_xy[..., 0] + sin * delta_xy[..., 1]
        y_b = -sin * delta_xy[..., 0] + cos * delta_xy[..., 1]
        return x_b, y_b

    def sq(d: Array) -> Array:
        return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]

    rover_delta = pos[None, :, :] - pos[:, None, :]
    rd2 = sq(rover_delta)
    others = (~jnp.eye(env.num_agents, dtype=bool)) & state.alive[None, :]
    rover_weight = jnp.where(
        others & (rd2 <= jnp.square(params.communication_radius)),
        1.0 / metric_distance(rd2, params.delta_min, env.distance_metric),
        0.0,
    )
    poi_delta = state.poi_positions[None, :, :] - pos[:, None, :]
    pd2 = sq(poi_delta)
    poi_weight = jnp.where(
        pd2 <= jnp.square(params.poi_sensing_radius),
        state.poi_values[None, :] / metric_distance(pd2, params.delta_min, env.distance_metric),
        0.0,
    )
    rover_sectors = env.sectors(*body_frame(rover_delta))
    poi_sectors = env.sectors(*body_frame(poi_delta))
    rover_reading = jnp.einsum("nk,nks->ns", rover_weight, rover_sectors)
    poi_reading = jnp.einsum("nk,nks->ns", poi_weight, poi_sectors)
    return jnp.concatenate([rover_reading, poi_reading], axis=-1)


# -- (5) start states -----------------------------------------------------------------------
def sample_start_opt(
    key: Array, params: Any, n_rovers: int, n_pois: int, max_steps: int, poi_layout: str
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """``generator.sample_start`` with the failure draws skipped when their probability is 0."""
    k_r, k_a, k_h, k_dead, k_fail, k_when, k_poi, k_val = jax.random.split(key, 8)
    radius = params.start_radius * jnp.sqrt(jax.random.uniform(k_r, (n_rovers,)))
    angle = jax.random.uniform(k_a, (n_rovers,), minval=0.0, maxval=2 * jnp.pi)
    centre = jnp.stack([params.start_x, params.start_y]).astype(jnp.float32)
    positions = centre + jnp.stack([radius * jnp.cos(angle), radius * jnp.sin(angle)], -1)
    upper = jnp.stack([params.world_width, params.world_height])
    positions = jnp.clip(positions, 0.0, upper).astype(jnp.float32)
    headings = jax.random.uniform(k_h, (n_rovers,), minval=-jnp.pi, maxval=jnp.pi)
    alive = jax.lax.cond(
        params.dead_at_start_prob > 0,
        lambda: jax.random.uniform(k_dead, (n_rovers,)) >= params.dead_at_start_prob,
        lambda: jnp.ones((n_rovers,), bool),
    )

    def failures() -> Array:
        fails = jax.random.uniform(k_fail, (n_rovers,)) < params.failure_prob
        when = jax.random.randint(k_when, (n_rovers,), 1, max_steps + 1)
        return jnp.where(fails, when, max_steps + 1).astype(jnp.int32)

    fail_step = jax.lax.cond(
        params.failure_prob > 0, failures, lambda: jnp.full((n_rovers,), max_steps + 1, jnp.int32)
    )
    if poi_layout == "random":
        poi_positions = jax.random.uniform(k_poi, (n_pois, 2)) * upper
        poi_values = jax.random.uniform(
            k_val, (n_pois,), minval=params.poi_value_low, maxval=params.poi_value_high
        )
    else:
        poi_positions = jnp.asarray(params.poi_positions, jnp.float32)
        poi_values = jnp.asarray(params.poi_values, jnp.float32)
    return (
        positions,
        headings.astype(jnp.float32),
        alive,
        fail_step,
        poi_positions.astype(jnp.float32),
        poi_values.astype(jnp.float32),
    )


# -- the cumulative variants ----------------------------------------------------------------
class Opt1(RoverEnv):
    """(1): the noise / dropout draws behind ``lax.cond``."""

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


class Opt2(Opt1):
    """(1)–(2): explicit squared distances (no size-2 reductions)."""

    def _poi_geometry(self, state: RoverState, params: RoverParams) -> tuple[Array, Array]:
        dx = state.poi_positions[:, None, 0] - state.positions[None, :, 0]
        dy = state.poi_positions[:, None, 1] - state.positions[None, :, 1]
        d2 = dx * dx + dy * dy
        return d2, metric_distance(d2, params.delta_min, self.distance_metric)

    @staticmethod
    def _rover_d2(positions: Array) -> Array:
        dx = positions[:, None, 0] - positions[None, :, 0]
        dy = positions[:, None, 1] - positions[None, :, 1]
        return dx * dx + dy * dy

    def sense(self, state: RoverState, params: RoverParams) -> Array:
        return sense_d2_only(self, state, params)


class Opt3(Opt2):
    """(1)–(3): sort-free order statistics (variadic reduce) in ``_step_values``."""

    def _step_values(self, state: RoverState, params: RoverParams) -> tuple[Array, Array]:
        if self.reward not in ("global", "local", "difference"):
            return super()._step_values(state, params)
        d2, delta = self._poi_geometry(state, params)
        eligible = (d2 <= jnp.square(params.observation_radius)) & state.alive[None, :]
        full, removed, alone = closed_form_step_values_opt(
            delta, eligible, state.poi_values, self.coupling
        )
        if self.reward == "global":
            return full, full[None, :]
        if self.reward == "local":
            return full, alone.T
        return full, jnp.concatenate([full[None, :], removed.T], axis=0)


class Opt4(Opt3):
    """(1)–(4): sensing with split coordinates and one variadic reduce per reading."""

    def sense(self, state: RoverState, params: RoverParams) -> Array:
        return sense_opt(self, state, params)


class Opt5(Opt4):
    """(1)–(5): failure draws at reset only when their probability is > 0."""

    def reset_env(self, key: Array, params: RoverParams) -> tuple[RoverState, TimeStep]:
        positions, headings, alive, fail_step, poi_pos, poi_val = sample_start_opt(
            key, params, self.num_agents, self.n_pois, self.max_steps, self.poi_layout
        )
        state = RoverState(
            positions=positions,
            headings=headings,
            alive=alive,
            fail_step=fail_step,
            poi_positions=poi_pos,
            poi_values=poi_val,
            best_objective=jnp.zeros((self.n_pois,), jnp.float32),
            best=jnp.zeros((len(self._weights), self.n_pois), jnp.float32),
            time=jnp.int32(0),
        )
        obs = self._observe(jax.random.fold_in(key, 1), state, params)
        zeros = jnp.zeros((self.num_agents,), jnp.float32)
        ts = TimeStep(
            obs=obs,
            final_obs=obs,
            reward=zeros,
            terminated=jnp.asarray(False),
            truncated=jnp.asarray(False),
            alive=alive,
            action_mask=jnp.ones((self.num_agents, 1), bool),
            info=RoverMetrics(jnp.float32(0.0), jnp.int32(0), zeros),
        )
        return state, ts


def step_batch(env: Any) -> Callable[..., Any]:
    """(6) core: ``vmap(env.step)`` whose vmapped reset runs only when any env is done.

    Same key split and merge as ``MultiAgentEnv.step``; bit-identical results.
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
                return jnp.where(done.reshape(done.shape + (1,) * (s.ndim - 1)), r, s)

            state = jax.tree_util.tree_map(pick, reset_state, next_state)
            ts = ts.replace(
                obs=pick(reset_ts.obs, ts.obs),
                alive=pick(reset_ts.alive, ts.alive),
                action_mask=pick(reset_ts.action_mask, ts.action_mask),
            )
            return state, ts

        return jax.lax.cond(jnp.any(done), merge, lambda a: a, (next_state, ts))

    return step


def sample_actions_one_draw(env: Any, key: Array, ts: Any, params: Any) -> Array:
    """(7) core: a ``Box`` team's actions in one draw (other spaces: ``sample_actions``)."""
    from spacemarl.core.spaces import Box

    spec = env.action_spec(params)
    if isinstance(spec, Box) and np.isfinite(spec.low) and np.isfinite(spec.high):
        shape = (env.num_agents, *spec.shape)
        return jax.random.uniform(key, shape, spec.dtype, spec.low, spec.high)
    return sample_actions(env, key, ts, params)


VARIANTS: tuple[tuple[str, type[RoverEnv], bool], ...] = (
    ("orig", RoverEnv, False),
    ("+1 gated noise", Opt1, False),
    ("+2 explicit d2", Opt2, False),
    ("+3 sort-free order stats", Opt3, False),
    ("+4 variadic sector sums", Opt4, False),
    ("+5 gated failure draws", Opt5, False),
    ("+6 lazy batched reset (core)", Opt5, True),
)


# -- set-up ----------------------------------------------------------------------------------
def goal_overrides(reward: str = "difference", n: int = 10, m: int = 20, coupling: int = 1) -> dict:
    """N rovers / M POIs on the 40 × 40 world, a fixed random layout (seed 20, values 1–10)."""
    rng = np.random.default_rng(20)
    pos = rng.uniform(2.0, 38.0, (m, 2)).astype(np.float32)
    val = rng.uniform(1.0, 10.0, m).astype(np.float32)
    return {
        "n_rovers": n,
        "n_pois": m,
        "reward": reward,
        "coupling": coupling,
        "poi_positions": pos,
        "poi_values": val,
    }


def build(cls: type[RoverEnv], overrides: dict) -> tuple[RoverEnv, RoverParams]:
    """``make("rover-v0", "paper-fig4", **overrides)`` with the environment class ``cls``."""
    env0, params = spacemarl.make("rover-v0", "paper-fig4", **overrides)
    env = cls(
        n_rovers=env0.num_agents,
        n_pois=env0.n_pois,
        max_steps=env0.max_steps,
        coupling=env0.coupling,
        n_sectors=env0.n_sectors,
        reward=env0.reward,
        distance_metric=env0.distance_metric,
        bounded=env0.bounded,
        poi_layout=env0.poi_layout,
    )
    return env, params


def full_rollout(
    env: RoverEnv, batch: int, steps: int, lazy: bool = False, one_draw: bool = False
) -> Callable:
    """The benchmark's rollout (as ``spacemarl.bench.make_rollout``).

    ``lazy``: change 6 (lazy batched reset); ``one_draw``: change 7 (team actions in one draw).
    """
    step = step_batch(env) if lazy else jax.vmap(env.step, in_axes=(0, 0, 0, None))
    sampler = sample_actions_one_draw if one_draw else sample_actions

    def run(state: Any, ts: Any, key: Array, params: Any) -> Any:
        act = jax.vmap(lambda k, t: sampler(env, k, t, params))

        def body(carry: Any, k: Array) -> Any:
            state, ts = carry
            k_act, k_step = jax.random.split(k)
            actions = act(jax.random.split(k_act, batch), ts)
            state, ts = step(jax.random.split(k_step, batch), state, actions, params)
            return (state, ts), None

        return jax.lax.scan(body, (state, ts), jax.random.split(key, steps))[0]

    return jax.jit(run)


def component_loop(fn: Callable, steps: int) -> Callable:
    """Scan ``fn(state, key, params) -> pytree`` ``steps`` times with a fresh key each step.

    The sum of every output leaf per environment nudges the positions and headings, so that no
    part of ``fn`` is loop-invariant (hoisted) or unused (eliminated).
    """

    def run(state: Any, key: Array, params: Any) -> Any:
        def body(s: Any, i: Array) -> Any:
            out = fn(s, jax.random.fold_in(key, i), params)
            total = sum(
                jnp.sum(x.astype(jnp.float32).reshape(x.shape[0], -1), axis=-1)
                for x in jax.tree_util.tree_leaves(out)
            )
            return s.replace(
                positions=s.positions + 1e-7 * total[:, None, None],
                headings=s.headings + 1e-7 * total[:, None],
            ), None

        return jax.lax.scan(body, state, jnp.arange(steps))[0]

    return jax.jit(run)


Timing = dict[str, dict[str, list[float]]]


def interleaved(cases: dict[str, tuple[Callable, tuple]], rounds: int) -> Timing:
    """Warm every case up, then time one call of each per round; wall and CPU seconds."""
    for fn, args in cases.values():
        jax.block_until_ready(fn(*args))
    out: Timing = {name: {"wall": [], "cpu": []} for name in cases}
    for _ in range(rounds):
        for name, (fn, args) in cases.items():
            w0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready(fn(*args))
            out[name]["wall"].append(time.perf_counter() - w0)
            out[name]["cpu"].append(time.process_time() - c0)
    return out


def show(title: str, times: Timing, batch: int, steps: int, base: str | None = None) -> None:
    """Print ms per step (wall min, CPU min), env-steps/s by wall min, speed-ups vs ``base``."""
    base = base or next(iter(times))
    print(
        f"\n{title} — batch {batch}, {steps} steps per call, "
        f"{len(times[base]['wall'])} rounds; ms per step; speed-up vs {base!r}"
    )
    print(
        f"  {'case':40s} {'wall min':>9s} {'(median)':>9s} {'cpu min':>8s} "
        f"{'env-steps/s':>12s} {'× wall':>7s} {'× cpu':>6s}"
    )
    bw, bc = min(times[base]["wall"]), min(times[base]["cpu"])
    for name, t in times.items():
        w, c = min(t["wall"]), min(t["cpu"])
        print(
            f"  {name:40s} {w / steps * 1e3:9.2f} {statistics.median(t['wall']) / steps * 1e3:9.2f}"
            f" {c / steps * 1e3:8.2f} {batch * steps / w:12.3e} {bw / w:7.2f} {bc / c:6.2f}"
        )


# -- checks ----------------------------------------------------------------------------------
def check_equal(overrides: dict, batch: int = 32, steps: int = 90) -> None:
    """Every variant (and the lazy batched reset) vs the original: equal rollouts."""
    env0, params = build(RoverEnv, overrides)
    key = jax.random.PRNGKey(3)
    state, ts = jax.jit(jax.vmap(env0.reset, in_axes=(0, None)))(
        jax.random.split(key, batch), params
    )
    (s0, t0) = full_rollout(env0, batch, steps)(state, ts, key, params)
    for label, cls, lazy in VARIANTS[1:]:
        env, _ = build(cls, overrides)
        s, t = full_rollout(env, batch, steps, lazy)(state, ts, key, params)
        for name, a, b in (
            ("obs", t0.obs, t.obs),
            ("reward", t0.reward, t.reward),
            ("credit", t0.info.credit, t.info.credit),
            ("alive", t0.alive, t.alive),
            ("positions", s0.positions, s.positions),
            ("best", s0.best, s.best),
            ("fail_step", s0.fail_step, s.fail_step),
        ):
            if not np.allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5):
                err = float(
                    jnp.max(jnp.abs(jnp.asarray(a, jnp.float32) - jnp.asarray(b, jnp.float32)))
                )
                raise AssertionError(f"{label}: {name} differs (max |Δ| {err:.3g})")
    rng = np.random.default_rng(0)
    x = rng.integers(0, 6, (4096, 10)).astype(np.float32)
    x[rng.random(x.shape) < 0.3] = np.inf
    for width in (1, 2, 3, 4):
        want = -jax.lax.top_k(-jnp.asarray(x), width)[0]
        assert np.array_equal(
            np.asarray(want), np.asarray(smallest_sorted_reduce(jnp.asarray(x), width))
        )
    extra = {k: v for k, v in overrides.items() if k not in ("poi_positions", "poi_values")}
    print(f"  equal rollouts, every variant vs orig: {extra}: ok")


# -- main ------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    """Run the equality checks, the component timings and the full-step timings."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=8192)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--skip", default="", help="comma list of: check,components,full,matched")
    args = p.parse_args(argv)
    rounds, skip, B, T = args.rounds, set(args.skip.split(",")), args.batch, args.steps
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    print(f"jax {jax.__version__} ({jax.default_backend()}), load average {'/'.join(load)}")

    if "check" not in skip:
        print("checks (batch 32, 90 steps, auto-resets included):")
        check_equal(goal_overrides("difference"))
        check_equal(goal_overrides("global"))
        check_equal({**goal_overrides("global", n=5, m=7, coupling=2), "observation_radius": 5.0})
        check_equal(goal_overrides("local", n=9, m=6, coupling=3))
        check_equal(
            {
                **goal_overrides("difference"),
                "sensor_dropout": 0.2,
                "observation_noise": 0.1,
                "failure_prob": 0.3,
                "dead_at_start_prob": 0.1,
            }
        )

    ov = goal_overrides("difference")
    envs = {label: build(cls, ov)[0] for label, cls, _ in VARIANTS[:-1]}
    env0, params = build(RoverEnv, ov)
    state, ts = jax.jit(jax.vmap(env0.reset, in_axes=(0, None)))(
        jax.random.split(jax.random.PRNGKey(0), B), params
    )
    actions = jax.random.uniform(
        jax.random.PRNGKey(1), (B, env0.num_agents, 2), minval=-1, maxval=1
    )

    if "components" not in skip:
        V = jax.vmap
        e1, e2, e3, e4, e5 = (envs[v[0]] for v in VARIANTS[1:6])

        def keys_of(k: Array) -> Array:
            return jax.random.split(k, B)

        def comp(f: Callable) -> tuple[Callable, tuple]:
            return component_loop(f, T), (state, jax.random.PRNGKey(7), params)

        def sense(fn: Callable) -> Callable:
            return lambda s, k, p: V(lambda x: fn(x, p))(s)

        def values(e: RoverEnv) -> Callable:
            return lambda s, k, p: V(lambda x: e._step_values(x, p))(s)

        def reset(e: RoverEnv) -> Callable:
            return lambda s, k, p: V(lambda kk: e.reset_env(kk, p))(keys_of(k))

        def step_env(e: RoverEnv) -> Callable:
            return lambda s, k, p: V(e.step_env, in_axes=(0, 0, 0, None))(keys_of(k), s, actions, p)

        def step(e: RoverEnv) -> Callable:
            return lambda s, k, p: V(e.step, in_axes=(0, 0, 0, None))(keys_of(k), s, actions, p)

        groups: dict[str, dict[str, Callable]] = {
            "sense (no noise)": {
                "orig (einsum over one-hot sectors)": sense(lambda x, p: env0.sense(x, p)),
                "(2) explicit d2, einsum kept": sense(lambda x, p: sense_d2_only(env0, x, p)),
                "(2)+(4) split xy, variadic sums": sense(lambda x, p: sense_opt(env0, x, p)),
            },
            "observe = sense + noise draws": {
                "orig": lambda s, k, p: V(lambda kk, x: env0._observe(kk, x, p))(keys_of(k), s),
                "(1) draws behind lax.cond": lambda s, k, p: V(lambda kk, x: e1._observe(kk, x, p))(
                    keys_of(k), s
                ),
            },
            "step values D (11 × 20 per env)": {
                "orig (top_k = sort; sum over size 2)": values(env0),
                "(2) explicit d2": values(e2),
                "(2)+(3) variadic order statistics": values(e3),
            },
            "move": {
                "orig": lambda s, k, p: V(
                    lambda x, a: env0.move(x.positions, x.headings, a, x.alive, p)
                )(s, actions),
            },
            "reset_env": {
                "orig": reset(env0),
                "(1)+(2)+(4)": reset(e4),
                "(1)+(2)+(4)+(5)": reset(e5),
            },
            "sample_actions (with split(k, B))": {
                "core": lambda s, k, p: V(lambda kk: sample_actions(env0, kk, ts, p))(keys_of(k)),
                "(7) one draw per team": lambda s, k, p: V(
                    lambda kk: sample_actions_one_draw(env0, kk, ts, p)
                )(keys_of(k)),
            },
            "step_env (no auto-reset)": {"orig": step_env(env0), "(1)-(4)": step_env(e4)},
            "env.step (auto-reset)": {"orig": step(env0), "(1)-(5)": step(e5)},
        }
        cases = {f"{g} | {n}": comp(fn) for g, d in groups.items() for n, fn in d.items()}
        times = interleaved(cases, rounds)
        print(
            f"\ncomponents, 10 rovers / 20 POIs, D — batch {B}, {T} steps per call, "
            f"{rounds} rounds; ms per step: wall min (median), CPU min; "
            "× = wall-min speed-up over the group's first line"
        )
        for g, d in groups.items():
            print(f"  {g}")
            first = min(times[f"{g} | {next(iter(d))}"]["wall"])
            for n in d:
                t = times[f"{g} | {n}"]
                print(
                    f"      {n:40s} {min(t['wall']) / T * 1e3:8.2f} "
                    f"({statistics.median(t['wall']) / T * 1e3:7.2f}) "
                    f"{min(t['cpu']) / T * 1e3:8.2f}"
                    f"  {first / min(t['wall']):6.2f}×"
                )

    if "full" not in skip:
        for reward in ("difference", "global"):
            ov = goal_overrides(reward)
            cases = {}
            for label, cls, lazy in VARIANTS:
                env, prm = build(cls, ov)
                cases[label] = (
                    full_rollout(env, B, T, lazy),
                    (state, ts, jax.random.PRNGKey(5), prm),
                )
            env, prm = build(Opt5, ov)
            cases["+7 one action draw per team (core)"] = (
                full_rollout(env, B, T, lazy=True, one_draw=True),
                (state, ts, jax.random.PRNGKey(5), prm),
            )
            show(
                f"full benchmark step (random actions + env.step), 10 rovers / 20 POIs, {reward}",
                interleaved(cases, rounds),
                B,
                T,
            )

    if "matched" not in skip:
        ov = {**goal_overrides("global", n=5, m=7, coupling=2), "observation_radius": 5.0}
        for batch in (1024, B):
            cases = {}
            for label, cls, lazy in VARIANTS:
                env, prm = build(cls, ov)
                st, t0 = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(
                    jax.random.split(jax.random.PRNGKey(0), batch), prm
                )
                cases[label] = (
                    full_rollout(env, batch, T, lazy),
                    (st, t0, jax.random.PRNGKey(5), prm),
                )
            cases["+7 one action draw per team (core)"] = (
                full_rollout(env, batch, T, lazy=True, one_draw=True),
                (st, t0, jax.random.PRNGKey(5), prm),
            )
            show(
                "matched setting (5 rovers, 7 POIs, coupling 2, G, r_obs 5)",
                interleaved(cases, rounds),
                batch,
                T,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

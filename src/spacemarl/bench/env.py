"""Environment throughput: env-steps/s, agent-steps/s and peak memory (``spacemarl bench env``).

Protocol (see ``/work/shared/BENCHMARKS.md`` and ``docs/benchmarks.md``): for each batch size,
``batch`` environments are reset (``vmap``), then one jitted ``lax.scan`` rolls them forward
``steps`` steps. Inside the scan, every step samples uniform random team actions per
environment with :func:`spacemarl.core.check.sample_actions` and steps the batch with auto-reset
through :class:`spacemarl.core.reset.BatchedEnv` under the chosen reset strategy (``reset``:
``"every-step"``, the default, is the public ``env.step`` vmapped over the batch;
``"per-episode"`` and ``"optimistic"`` are described in :mod:`spacemarl.core.reset`);
``params`` is a traced argument, shared by the batch.
One warm-up call compiles and runs the rollout; then ``repeats`` rollouts are timed, each from
the same reset state with a fresh key and ending in ``block_until_ready``. The reset is not
timed. ``env_steps_per_s`` is the median over repeats of ``batch * steps / seconds``; one
env-step advances every agent of one environment once, so ``agent_steps_per_s =
env_steps_per_s * num_agents``.

Peak memory is ``ru_maxrss`` (MB) of a process. The resident-set maximum never goes down, so by
default each batch size runs in a fresh worker process (``python -m spacemarl.bench.env
--worker JSON``) that prints one JSON line; ``fresh_process=False`` measures in this process
(fast, for tests) and then reports the process's peak so far.

Command line::

    spacemarl bench env rover-v0 --batches 1,64 --steps 100 \\
        --set n_rovers=10 --set reward='"global"'
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from spacemarl.bench.common import (
    DEFAULT_RESULTS,
    format_machine,
    format_rate,
    from_jsonable,
    machine_header,
    parse_positive_ints,
    parse_setting,
    peak_rss_mb,
    positive_int,
    save_result,
    to_jsonable,
)

DEFAULT_BATCHES: tuple[int, ...] = (1, 64, 1024, 8192)
RESULT_KIND = "spacemarl.bench_env"
WORKER_MODULE = "spacemarl.bench.env"
_WORKER_FLAG = "--worker"


# -- measurement -----------------------------------------------------------------------------
def make_rollout(
    env: Any, params: Any, batch: int, steps: int, reset: str = "every-step"
) -> tuple[Callable, Callable]:
    """The jitted reset and rollout of a benchmark.

    Args:
        env: a :class:`~spacemarl.core.MultiAgentEnv`.
        params: its parameters (shared by the batch; passed to the jitted functions traced).
        batch: parallel environments.
        steps: scan length.
        reset: the reset strategy (:data:`spacemarl.core.reset.RESET_STRATEGIES`).

    Returns:
        ``init(key) -> (state, ts)``: the vmapped reset; ``run(state, ts, key, params) ->
        (state, ts)``: ``steps`` steps of random actions (sampled inside the scan) and the
        batch's step with auto-reset; ``state`` is a :class:`~spacemarl.core.reset.BatchState`.
    """
    import jax

    from spacemarl.core.check import sample_actions
    from spacemarl.core.reset import BatchedEnv

    batched = BatchedEnv(env, batch, reset=reset)
    step = batched.step

    def init(key: Any) -> Any:
        return batched.reset(key, params)

    def run(state: Any, ts: Any, key: Any, p: Any) -> Any:
        act = jax.vmap(lambda k, t: sample_actions(env, k, t, p))

        def body(carry: Any, k: Any) -> tuple[Any, None]:
            state, ts = carry
            k_act, k_step = jax.random.split(k)
            actions = act(jax.random.split(k_act, batch), ts)
            state, ts = step(jax.random.split(k_step, batch), state, actions, p)
            return (state, ts), None

        carry, _ = jax.lax.scan(body, (state, ts), jax.random.split(key, steps))
        return carry

    return jax.jit(init), jax.jit(run)


def measure_batch(
    env_id: str,
    preset: str | None = None,
    batch: int = 1024,
    steps: int = 100,
    repeats: int = 3,
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    reset: str = "every-step",
) -> dict[str, Any]:
    """Measure one batch size in this process (no fresh process; see :func:`bench_env`).

    Returns:
        ``batch``, ``env_steps_per_s`` (median over repeats), ``agent_steps_per_s``,
        ``all_env_steps_per_s`` (every repeat), ``rollout_s`` (median seconds of one timed
        rollout), ``warmup_s`` (compile + first rollout), ``baseline_rss_mb`` (``ru_maxrss``
        before the environment was built) and ``peak_rss_mb`` (``ru_maxrss`` at the end).
    """
    import jax

    import spacemarl.envs  # noqa: F401  (registers the environments)
    from spacemarl.core.registry import make

    if batch < 1 or steps < 1 or repeats < 1:
        raise ValueError(f"batch, steps and repeats must be ≥ 1 (got {batch}, {steps}, {repeats})")
    baseline = peak_rss_mb()
    env, params = make(env_id, preset, **dict(overrides or {}))
    init, run = make_rollout(env, params, batch, steps, reset)
    key = jax.random.PRNGKey(seed)
    k_init, k_run = jax.random.split(key)
    state, ts = jax.block_until_ready(init(k_init))

    t0 = time.perf_counter()
    jax.block_until_ready(run(state, ts, jax.random.fold_in(k_run, 0), params))
    warmup = time.perf_counter() - t0

    seconds = []
    for r in range(repeats):
        k = jax.random.fold_in(k_run, r + 1)
        t0 = time.perf_counter()
        jax.block_until_ready(run(state, ts, k, params))
        seconds.append(time.perf_counter() - t0)
    rates = [batch * steps / s for s in seconds]
    env_rate = statistics.median(rates)
    return {
        "batch": batch,
        "env_steps_per_s": env_rate,
        "agent_steps_per_s": env_rate * env.num_agents,
        "all_env_steps_per_s": rates,
        "rollout_s": statistics.median(seconds),
        "warmup_s": warmup,
        "num_agents": env.num_agents,
        "reset": reset,
        "baseline_rss_mb": baseline,
        "peak_rss_mb": peak_rss_mb(),
    }


def _cost(compiled: Any) -> dict[str, Any]:
    """XLA's cost analysis (flops, bytes accessed, transcendentals) and the HLO op histogram of
    a compiled function."""
    import collections
    import re

    analysis = compiled.cost_analysis()
    if isinstance(analysis, list):  # older JAX: one dict per device
        analysis = analysis[0] if analysis else {}
    analysis = analysis or {}
    text = compiled.as_text()
    ops = collections.Counter(re.findall(r"=\s*[^\s=]+\s+([a-z][a-z0-9\-]*)\(", text))
    return {
        "flops": float(analysis.get("flops", float("nan"))),
        "bytes_accessed": float(analysis.get("bytes accessed", float("nan"))),
        "transcendentals": float(analysis.get("transcendentals", float("nan"))),
        "hlo_ops": sum(ops.values()),
        "ops": dict(ops.most_common()),
    }


def profile_batch(
    env_id: str,
    preset: str | None = None,
    batch: int = 1024,
    steps: int = 50,
    repeats: int = 3,
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    reset: str = "every-step",
) -> dict[str, Any]:
    """Where a batched step's time goes: XLA's own cost model beside interleaved timings.

    Three programs of ``batch`` environments are compiled and each is run as a ``lax.scan``
    of ``steps`` steps on fixed random actions: ``step`` (the batch's step under ``reset``),
    ``step_once`` (``vmap(env.step_once)``: the transition alone, no auto-reset) and ``reset``
    (``vmap(env.reset)``, one call). For each: ``cost`` (:func:`_cost` of one call: flops,
    bytes accessed, transcendentals, the HLO op histogram) and the median seconds over
    ``repeats`` rounds in which the three alternate (a change of load falls on all alike).
    ``per_env_step`` divides flops and bytes by ``batch``; ``reset_share`` is ``1 −
    step_once / step`` of the timed medians.
    """
    import jax

    import spacemarl.envs  # noqa: F401
    from spacemarl.core.check import sample_actions
    from spacemarl.core.registry import make
    from spacemarl.core.reset import BatchedEnv

    env, params = make(env_id, preset, **dict(overrides or {}))
    batched = BatchedEnv(env, batch, reset=reset)
    key = jax.random.PRNGKey(seed)
    state, ts = jax.jit(batched.reset)(key, params)
    keys = jax.random.split(jax.random.fold_in(key, 1), batch)
    actions = jax.jit(jax.vmap(lambda k, t: sample_actions(env, k, t, params)))(keys, ts)
    once = jax.vmap(env.step_once, in_axes=(0, 0, 0, None))

    def scan_of(fn: Callable) -> Callable:
        def run(carry: Any, k: Any, p: Any) -> Any:
            def body(c: Any, kk: Any) -> tuple[Any, Any]:
                nxt, out = fn(jax.random.split(kk, batch), c, actions, p)
                return nxt, out.reward.sum()

            return jax.lax.scan(body, carry, jax.random.split(k, steps))

        return jax.jit(run)

    programs = {
        "step": (scan_of(batched.step), state),
        "step_once": (scan_of(once), state.envs),
    }
    one_call = {
        "step": jax.jit(batched.step).lower(keys, state, actions, params).compile(),
        "step_once": jax.jit(once).lower(keys, state.envs, actions, params).compile(),
        "reset": jax.jit(jax.vmap(env.reset, in_axes=(0, None))).lower(keys, params).compile(),
    }
    reset_fn = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    for fn, carry in programs.values():
        jax.block_until_ready(fn(carry, key, params))
    jax.block_until_ready(reset_fn(keys, params))
    seconds: dict[str, list[float]] = {name: [] for name in ("step", "step_once", "reset")}
    for r in range(repeats):
        k = jax.random.fold_in(key, r + 2)
        for name, (fn, carry) in programs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(carry, k, params))
            seconds[name].append((time.perf_counter() - t0) / steps)
        t0 = time.perf_counter()
        jax.block_until_ready(reset_fn(keys, params))
        seconds["reset"].append(time.perf_counter() - t0)
    parts: dict[str, Any] = {}
    for name, compiled in one_call.items():
        cost = _cost(compiled)
        median = statistics.median(seconds[name])
        parts[name] = {
            "seconds_per_call": median,
            "env_steps_per_s": batch / median,
            "cost": cost,
            "per_env_step": {
                "flops": cost["flops"] / batch,
                "bytes_accessed": cost["bytes_accessed"] / batch,
            },
        }
    return {
        "env_id": env_id,
        "preset": preset,
        "batch": batch,
        "steps": steps,
        "repeats": repeats,
        "reset": reset,
        "parts": parts,
        "reset_share": 1.0
        - parts["step_once"]["seconds_per_call"] / parts["step"]["seconds_per_call"],
    }


def run_worker(
    spec: Mapping[str, Any], timeout: float | None = None, pythonpath: str | None = None
) -> dict[str, Any]:
    """Run :func:`measure_batch` with ``spec`` (its keyword arguments) in a fresh process.

    The worker is ``sys.executable -m spacemarl.bench.env --worker JSON`` and prints one JSON
    line. ``pythonpath`` (a checkout's ``src`` folder) is put first on the worker's
    ``PYTHONPATH``, so that the same measurement runs another version of spacemarl side by side
    (a ``git worktree`` of an earlier commit).

    Returns:
        The worker's dict; on failure (a crash, running out of memory, ``timeout`` seconds)
        ``{"batch": …, "error": "…"}``.
    """
    payload = json.dumps(to_jsonable(dict(spec)))
    cmd = [sys.executable, "-m", WORKER_MODULE, _WORKER_FLAG, payload]
    env = None
    if pythonpath is not None:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            [pythonpath, *([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])]
        )
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, check=False, env=env
        )
    except subprocess.TimeoutExpired:
        return {"batch": spec.get("batch"), "error": f"timed out after {timeout} s"}
    for line in reversed(proc.stdout.strip().splitlines()):
        if line.startswith("{"):
            out: dict[str, Any] = json.loads(line)
            return out
    tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
    return {
        "batch": spec.get("batch"),
        "error": f"worker exited with {proc.returncode}: " + " | ".join(tail),
    }


def bench_env(
    env_id: str,
    preset: str | None = None,
    batches: Sequence[int] = DEFAULT_BATCHES,
    steps: int = 100,
    repeats: int = 3,
    overrides: Mapping[str, Any] | None = None,
    fresh_process: bool = True,
    seed: int = 0,
    timeout: float | None = None,
    reset: str = "every-step",
) -> dict[str, Any]:
    """Benchmark a registered environment's random-action throughput and peak memory.

    Args:
        env_id: a registered id, e.g. ``"rover-v0"``.
        preset: the environment's named scenario (its default when ``None``).
        batches: batch sizes (parallel environments) to measure.
        steps: length of each jitted rollout (``lax.scan``).
        repeats: timed rollouts per batch size (the median is reported).
        overrides: constructor settings / parameter fields passed to ``make`` (JSON-able
            values for ``fresh_process``; NumPy arrays are sent as lists).
        fresh_process: measure each batch size in a fresh worker process, so that
            ``peak_rss_mb`` belongs to that batch size alone. ``False`` measures in this
            process (fast; ``peak_rss_mb`` is then the process's peak so far).
        seed: PRNG seed of the resets and the actions.
        timeout: seconds allowed per worker process (``None``: no limit).
        reset: the reset strategy (:data:`spacemarl.core.reset.RESET_STRATEGIES`).

    Returns:
        A JSON-serialisable dict: ``kind``, ``env_id``, ``preset``, ``overrides``, ``num_agents``,
        ``steps``, ``repeats``, ``seed``, ``fresh_process``, ``protocol`` (one line),
        ``machine`` (:func:`machine_header`) and ``results``: one dict per batch size as
        :func:`measure_batch` returns (or ``{"batch", "error"}`` where a worker failed).
    """
    import spacemarl.envs  # noqa: F401
    from spacemarl.core.registry import spec as registry_spec
    from spacemarl.core.reset import check_strategy

    check_strategy(reset)
    entry = registry_spec(env_id)
    preset_name = entry.default_preset if preset is None else preset
    overrides_j = to_jsonable(dict(overrides or {}))
    results: list[dict[str, Any]] = []
    for batch in batches:
        args = {
            "env_id": env_id,
            "preset": preset_name,
            "batch": int(batch),
            "steps": int(steps),
            "repeats": int(repeats),
            "overrides": overrides_j,
            "seed": int(seed),
            "reset": reset,
        }
        if fresh_process:
            results.append(run_worker(args, timeout=timeout))
        else:
            results.append(measure_batch(**{**args, "overrides": dict(overrides or {})}))
    num_agents = next((r["num_agents"] for r in results if "num_agents" in r), None)
    return {
        "kind": RESULT_KIND,
        "env_id": env_id,
        "preset": preset_name,
        "overrides": overrides_j,
        "num_agents": num_agents,
        "steps": int(steps),
        "repeats": int(repeats),
        "seed": int(seed),
        "fresh_process": bool(fresh_process),
        "reset": reset,
        "protocol": (
            "jitted lax.scan of random actions (sample_actions) + env.step with auto-reset, "
            f"vmapped over the batch (reset strategy {reset}); warm-up call, then median "
            "over repeats"
        ),
        "machine": machine_header(),
        "results": results,
    }


# -- reporting -------------------------------------------------------------------------------
def _short(value: Any) -> str:
    arr = np.asarray(value) if isinstance(value, list) else None
    if arr is not None and arr.ndim >= 1 and arr.size > 4:
        return "array(" + "×".join(str(d) for d in arr.shape) + ")"
    return json.dumps(value) if not isinstance(value, str) else value


def format_table(result: Mapping[str, Any]) -> str:
    """A markdown table of :func:`bench_env`'s result, under a header naming the setting.

    Columns: batch, env-steps/s, agent-steps/s, rollout seconds, warm-up seconds, peak RSS.
    """
    overrides = result.get("overrides") or {}
    setting = ", ".join(f"{k}={_short(v)}" for k, v in overrides.items()) or "no overrides"
    lines = [
        f"spacemarl bench: {result['env_id']} preset {result['preset']} ({setting}); "
        f"{result['num_agents']} agents, {result['steps']} steps × {result['repeats']} repeats, "
        f"reset {result.get('reset', 'every-step')}",
        f"machine: {format_machine(result.get('machine', {}))}",
        "memory: " + ("fresh process per batch" if result.get("fresh_process") else "this process"),
        "",
        "| batch | env-steps/s | agent-steps/s | rollout s | warm-up s | peak RSS MB |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for row in result["results"]:
        if "error" in row:
            lines.append(f"| {row['batch']} | failed: {row['error'][:60]} | | | | |")
            continue
        lines.append(
            f"| {row['batch']} | {format_rate(row['env_steps_per_s'])} | "
            f"{format_rate(row['agent_steps_per_s'])} | {row['rollout_s']:.3f} | "
            f"{row['warmup_s']:.2f} | {row['peak_rss_mb']:.0f} |"
        )
    return "\n".join(lines)


# -- command line ----------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``spacemarl bench env``."""
    parser.add_argument("env", help="environment id, e.g. rover-v0")
    parser.add_argument(
        "--preset", default=None, help="preset (default: the environment's default)"
    )
    parser.add_argument(
        "--batches",
        type=parse_positive_ints,
        default=DEFAULT_BATCHES,
        help="comma-separated batch sizes (default: 1,64,1024,8192)",
    )
    parser.add_argument(
        "--steps", type=positive_int, default=100, help="rollout length (default: 100)"
    )
    parser.add_argument(
        "--repeats", type=positive_int, default=3, help="timed repeats (default: 3)"
    )
    parser.add_argument("--seed", type=int, default=0, help="PRNG seed (default: 0)")
    parser.add_argument(
        "--reset",
        default="every-step",
        choices=("every-step", "optimistic", "per-episode"),
        help="reset strategy (default: every-step, the public env.step)",
    )
    parser.add_argument(
        "--set",
        dest="settings",
        action="append",
        type=parse_setting,
        default=[],
        metavar="NAME=VALUE",
        help="override for make() (VALUE parsed as JSON, else a string); repeatable",
    )
    parser.add_argument(
        "--overrides", default=None, metavar="JSON", help="overrides for make() as one JSON object"
    )
    parser.add_argument(
        "--in-process",
        action="store_true",
        help="measure in this process (peak memory is then not per batch size)",
    )
    parser.add_argument("--timeout", type=float, default=None, help="seconds per worker process")
    parser.add_argument("--results", default=DEFAULT_RESULTS, help="JSON output folder")
    parser.add_argument("--no-save", action="store_true", help="do not write the JSON result")


def run_from_args(args: argparse.Namespace) -> int:
    """Run :func:`bench_env` with parsed options, print the table, save the JSON."""
    overrides: dict[str, Any] = {}
    if args.overrides:
        overrides.update(from_jsonable(json.loads(args.overrides)))
    overrides.update(dict(args.settings))
    result = bench_env(
        args.env,
        preset=args.preset,
        batches=args.batches,
        steps=args.steps,
        repeats=args.repeats,
        overrides=overrides,
        fresh_process=not args.in_process,
        seed=args.seed,
        timeout=args.timeout,
        reset=args.reset,
    )
    print(format_table(result))
    if not args.no_save:
        print(f"saved: {save_result(result, args.results)}")
    return 0


def worker_main(argv: Sequence[str] | None = None) -> int:
    """The fresh-process worker: ``python -m spacemarl.bench.env --worker JSON`` prints one
    JSON line, :func:`measure_batch` of the keyword arguments in ``JSON``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 2 or args[0] != _WORKER_FLAG:
        raise SystemExit(f"usage: python -m {WORKER_MODULE} {_WORKER_FLAG} JSON")
    spec = json.loads(args[1])
    spec["overrides"] = from_jsonable(spec.get("overrides") or {})
    print(json.dumps(to_jsonable(measure_batch(**spec))), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(worker_main())

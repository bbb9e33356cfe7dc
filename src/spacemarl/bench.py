"""Environment throughput benchmarks: env-steps/s, agent-steps/s and peak memory.

Protocol (see ``/work/shared/BENCHMARKS.md`` and ``benchmarks/README.md``): for each batch size,
``batch`` environments are reset (``vmap``), then one jitted ``lax.scan`` rolls them forward
``steps`` steps. Inside the scan, every step samples uniform random team actions per
environment with :func:`spacemarl.core.sample_actions` and calls the public ``env.step`` (with
auto-reset), vmapped over the batch; ``params`` is a traced argument, shared by the batch. One
warm-up call compiles and runs the rollout; then ``repeats`` rollouts are timed, each from the
same reset state with a fresh key and ending in ``block_until_ready``. The reset is not timed.
``env_steps_per_s`` is the median over repeats of ``batch * steps / seconds``; one env-step
advances every agent of one environment once, so ``agent_steps_per_s = env_steps_per_s *
n_agents``.

Peak memory is ``ru_maxrss`` (MB) of a process. The resident-set maximum never goes down, so by
default each batch size runs in a fresh worker process (``python -m spacemarl.bench --worker
JSON``) that prints one JSON line; ``fresh_process=False`` measures in this process (fast, for
tests) and then reports the process's peak so far.

Command line::

    python -m spacemarl.bench env rover-v0 --batches 1,64 --steps 100 \\
        --set n_rovers=10 --set reward='"global"'
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_BATCHES: tuple[int, ...] = (1, 64, 1024, 8192)
RESULT_KIND = "spacemarl.bench_env"
_WORKER_FLAG = "--worker"


# -- machine ---------------------------------------------------------------------------------
def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine_header() -> dict[str, Any]:
    """Describe the machine and software that a benchmark ran on.

    Returns:
        A JSON-serialisable dict: ``cpu_model`` (from ``/proc/cpuinfo``), ``cpu_cores``
        (``os.cpu_count()``), ``cpu_cores_usable`` (this process's CPU affinity),
        ``load_average`` (1, 5, 15 min; the machines are shared), ``memory_total_mb``,
        ``jax_version``, ``jaxlib_version``, ``backend``, ``devices``, ``python_version``,
        ``platform`` and ``timestamp`` (UTC, ISO 8601).
    """
    import jax
    import jaxlib

    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count() or 1
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = []
    try:
        memory_mb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20
    except (ValueError, OSError, AttributeError):
        memory_mb = float("nan")
    return {
        "cpu_model": _cpu_model(),
        "cpu_cores": os.cpu_count() or 1,
        "cpu_cores_usable": usable,
        "load_average": load,
        "memory_total_mb": round(memory_mb),
        "jax_version": jax.__version__,
        "jaxlib_version": getattr(jaxlib, "__version__", "unknown"),
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "python_version": platform.python_version(),
        "platform": platform.platform(),
        "timestamp": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (``ru_maxrss``), in MB (2**20 bytes)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 1024


# -- JSON helpers ----------------------------------------------------------------------------
def to_jsonable(value: Any) -> Any:
    """``value`` with NumPy/JAX arrays and scalars turned into lists and Python numbers."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if hasattr(value, "__array__") and not isinstance(value, str | bytes):
        return to_jsonable(np.asarray(value).tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # JSON has no inf/nan; make() parses "inf" back for float fields
    return value


def _from_jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _from_jsonable(v) for k, v in value.items()}
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    return value


# -- measurement -----------------------------------------------------------------------------
def make_rollout(env: Any, params: Any, batch: int, steps: int) -> tuple[Callable, Callable]:
    """The jitted reset and rollout of a benchmark.

    Args:
        env: a :class:`~spacemarl.core.MultiAgentEnv`.
        params: its parameters (shared by the batch; passed to the jitted functions traced).
        batch: parallel environments.
        steps: scan length.

    Returns:
        ``init(key) -> (state, ts)``: the vmapped reset; ``run(state, ts, key, params) ->
        (state, ts)``: ``steps`` steps of random actions (sampled inside the scan) and
        ``env.step`` with auto-reset, vmapped over the batch.
    """
    import jax

    from spacemarl.core.check import sample_actions

    reset = jax.vmap(env.reset, in_axes=(0, None))
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def init(key: Any) -> Any:
        return reset(jax.random.split(key, batch), params)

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
    init, run = make_rollout(env, params, batch, steps)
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
        "n_agents": env.num_agents,
        "baseline_rss_mb": baseline,
        "peak_rss_mb": peak_rss_mb(),
    }


def run_worker(spec: Mapping[str, Any], timeout: float | None = None) -> dict[str, Any]:
    """Run :func:`measure_batch` with ``spec`` (its keyword arguments) in a fresh process.

    The worker is ``sys.executable -m spacemarl.bench --worker JSON`` and prints one JSON line.

    Returns:
        The worker's dict; on failure (a crash, running out of memory, ``timeout`` seconds)
        ``{"batch": …, "error": "…"}``.
    """
    payload = json.dumps(to_jsonable(dict(spec)))
    cmd = [sys.executable, "-m", "spacemarl.bench", _WORKER_FLAG, payload]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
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

    Returns:
        A JSON-serialisable dict: ``kind``, ``env_id``, ``preset``, ``overrides``, ``n_agents``,
        ``steps``, ``repeats``, ``seed``, ``fresh_process``, ``protocol`` (one line),
        ``machine`` (:func:`machine_header`) and ``results``: one dict per batch size as
        :func:`measure_batch` returns (or ``{"batch", "error"}`` where a worker failed).
    """
    import spacemarl.envs  # noqa: F401
    from spacemarl.core.registry import spec as registry_spec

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
        }
        if fresh_process:
            results.append(run_worker(args, timeout=timeout))
        else:
            results.append(measure_batch(**{**args, "overrides": dict(overrides or {})}))
    n_agents = next((r["n_agents"] for r in results if "n_agents" in r), None)
    return {
        "kind": RESULT_KIND,
        "env_id": env_id,
        "preset": preset_name,
        "overrides": overrides_j,
        "n_agents": n_agents,
        "steps": int(steps),
        "repeats": int(repeats),
        "seed": int(seed),
        "fresh_process": bool(fresh_process),
        "protocol": (
            "jitted lax.scan of random actions (sample_actions) + env.step with auto-reset, "
            "vmapped over the batch; warm-up call, then median over repeats"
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


def format_rate(x: float | None) -> str:
    """A throughput in three significant figures (``1.23e+05``); ``-`` for ``None``."""
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.3g}" if x < 1e4 else f"{x:.2e}"


def format_machine(machine: Mapping[str, Any]) -> str:
    """One line describing :func:`machine_header`'s dict."""
    load = machine.get("load_average") or []
    load_s = f", load {'/'.join(str(x) for x in load)}" if load else ""
    return (
        f"{machine.get('cpu_model')} ({machine.get('cpu_cores')} cores{load_s}), "
        f"JAX {machine.get('jax_version')} ({machine.get('backend')}), "
        f"Python {machine.get('python_version')}, {machine.get('platform')}"
    )


def format_table(result: Mapping[str, Any]) -> str:
    """A markdown table of :func:`bench_env`'s result, under a header naming the setting.

    Columns: batch, env-steps/s, agent-steps/s, rollout seconds, warm-up seconds, peak RSS.
    """
    overrides = result.get("overrides") or {}
    setting = ", ".join(f"{k}={_short(v)}" for k, v in overrides.items()) or "no overrides"
    lines = [
        f"spacemarl bench: {result['env_id']} preset {result['preset']} ({setting}); "
        f"{result['n_agents']} agents, {result['steps']} steps × {result['repeats']} repeats",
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


def save_result(
    result: Mapping[str, Any],
    directory: str | os.PathLike[str] = "benchmarks/results",
    name: str | None = None,
) -> Path:
    """Write ``result`` as indented JSON to ``directory`` under a timestamped name.

    Args:
        result: a benchmark result (any JSON-serialisable mapping).
        directory: output folder (created if missing).
        name: file stem before the timestamp (default: ``bench_<env_id>``).

    Returns:
        The path written, ``<directory>/<name>_<YYYYmmdd-HHMMSS>.json`` (a counter is added
        if that exists already).
    """
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    stem = name or f"bench_{result.get('env_id', 'env')}"
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = folder / f"{stem}_{stamp}.json"
    counter = 1
    while path.exists():
        path = folder / f"{stem}_{stamp}_{counter}.json"
        counter += 1
    path.write_text(json.dumps(to_jsonable(result), indent=2) + "\n", encoding="utf-8")
    return path


# -- command line ----------------------------------------------------------------------------
def _parse_setting(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--set expects NAME=VALUE, got {text!r}")
    name, raw = text.split("=", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw  # a bare string such as reward=global
    return name.strip(), _from_jsonable(value)


def _parse_batches(text: str) -> tuple[int, ...]:
    try:
        batches = tuple(int(b) for b in text.split(",") if b.strip())
    except ValueError as err:
        raise argparse.ArgumentTypeError(
            f"--batches expects integers like 1,64,1024: {text!r}"
        ) from err
    if not batches or min(batches) < 1:
        raise argparse.ArgumentTypeError(f"--batches expects positive integers: {text!r}")
    return batches


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m spacemarl.bench``."""
    parser = argparse.ArgumentParser(
        prog="python -m spacemarl.bench", description=__doc__.splitlines()[0]
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_env = sub.add_parser("env", help="environment throughput and peak memory")
    p_env.add_argument("env", help="environment id, e.g. rover-v0")
    p_env.add_argument("--preset", default=None, help="preset (default: the environment's default)")
    p_env.add_argument(
        "--batches",
        type=_parse_batches,
        default=DEFAULT_BATCHES,
        help="comma-separated batch sizes (default: 1,64,1024,8192)",
    )
    p_env.add_argument("--steps", type=int, default=100, help="rollout length (default: 100)")
    p_env.add_argument("--repeats", type=int, default=3, help="timed repeats (default: 3)")
    p_env.add_argument("--seed", type=int, default=0, help="PRNG seed (default: 0)")
    p_env.add_argument(
        "--set",
        dest="settings",
        action="append",
        type=_parse_setting,
        default=[],
        metavar="NAME=VALUE",
        help="override for make() (VALUE parsed as JSON, else a string); repeatable",
    )
    p_env.add_argument(
        "--overrides", default=None, metavar="JSON", help="overrides for make() as one JSON object"
    )
    p_env.add_argument(
        "--in-process",
        action="store_true",
        help="measure in this process (peak memory is then not per batch size)",
    )
    p_env.add_argument("--timeout", type=float, default=None, help="seconds per worker process")
    p_env.add_argument("--results", default="benchmarks/results", help="JSON output folder")
    p_env.add_argument("--no-save", action="store_true", help="do not write the JSON result")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m spacemarl.bench env ENV …`` (and the internal ``--worker JSON`` mode)."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list[:1] == [_WORKER_FLAG]:
        if len(args_list) != 2:
            raise SystemExit(f"usage: python -m spacemarl.bench {_WORKER_FLAG} JSON")
        spec = json.loads(args_list[1])
        spec["overrides"] = _from_jsonable(spec.get("overrides") or {})
        print(json.dumps(measure_batch(**spec)), flush=True)
        return 0
    args = build_parser().parse_args(args_list)
    overrides: dict[str, Any] = {}
    if args.overrides:
        overrides.update(_from_jsonable(json.loads(args.overrides)))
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
    )
    print(format_table(result))
    if not args.no_save:
        print(f"saved: {save_result(result, args.results)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

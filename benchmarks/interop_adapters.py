"""Adapter latency and SuperSuit vector throughput of the PettingZoo adapter.

Run from the repository root (each measurement in a fresh process, so compile costs are seen
as a new user sees them)::

    .venv/bin/python benchmarks/interop_adapters.py --label after \
        --json benchmarks/results/interop_adapters_after.json

What it measures, per environment (``rover-v0:paper-fig4``, ``eos-v0:direct-3-heterogeneous``):

* ``first_reset_s`` / ``first_step_s``: the first ``reset`` and ``step`` of a new adapter in a
  new process (compilation included, or served from JAX's persistent cache where the adapter
  turns it on). Measured twice in two fresh processes sharing one new, empty cache folder
  (``cold`` then ``second_process``), so a persistent cache shows as a faster second process.
* ``warm_step_ms``: the median wall-clock time of ``adapter.step`` over ``--steps`` steps after
  a warm-up episode (the actions, valid for the current mask, are chosen outside the timer).
* ``jax_vector``: the JAX-native vector view (256 copies, jitted ``step`` and on-device random
  masked actions in a Python loop of 100 steps): agent-steps per second (absent before it
  existed).
* SuperSuit: ``pettingzoo_env_to_vec_env_v1`` then ``concat_vec_envs_v1(…, 4, num_cpus=0)``:
  ``build_and_first_reset_s`` (the four copies are cloudpickled by SuperSuit) and
  ``agent_steps_per_s`` (agent-steps over ``--vec-steps`` vector steps, auto-resets included).

The script only uses ``make_parallel_env`` and PettingZoo/SuperSuit API, so the same file
measures the adapter before and after a change.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

CASES: tuple[tuple[str, str], ...] = (
    ("rover-v0", "paper-fig4"),
    ("eos-v0", "direct-3-heterogeneous"),
)


def _valid_action(space: Any, info: dict[str, Any], rng: np.random.Generator) -> Any:
    """A random action allowed by ``info["action_mask"]`` (discrete) or by the space (Box)."""
    mask = info.get("action_mask") if isinstance(info, dict) else None
    if hasattr(space, "n") and mask is not None:
        allowed = np.flatnonzero(np.asarray(mask))
        return np.int32(rng.choice(allowed))
    if hasattr(space, "n"):
        return np.int32(rng.integers(space.n))
    return rng.uniform(space.low, space.high).astype(space.dtype)


def _cold(env_id: str, preset: str) -> dict[str, float]:
    """First reset and step of a new adapter in this (fresh) process."""
    t0 = time.perf_counter()
    from spacemarl.interop import make_parallel_env

    adapter = make_parallel_env(env_id, preset)
    t1 = time.perf_counter()
    _, infos = adapter.reset(seed=0)
    t2 = time.perf_counter()
    rng = np.random.default_rng(0)
    adapter.step({a: _valid_action(adapter.action_space(a), infos[a], rng) for a in adapter.agents})
    t3 = time.perf_counter()
    return {"import_and_make_s": t1 - t0, "first_reset_s": t2 - t1, "first_step_s": t3 - t2}


def _warm(env_id: str, preset: str, steps: int) -> dict[str, float]:
    """Median warm ``step`` latency over ``steps`` steps (episodes restarted as they end)."""
    from spacemarl.interop import make_parallel_env

    adapter = make_parallel_env(env_id, preset)
    rng = np.random.default_rng(1)
    times: list[float] = []
    _, infos = adapter.reset(seed=0)
    warmup = adapter.env.max_steps + 2
    for n in range(warmup + steps):
        if not adapter.agents:
            _, infos = adapter.reset(seed=n)
        actions = {a: _valid_action(adapter.action_space(a), infos[a], rng) for a in adapter.agents}
        t0 = time.perf_counter()
        _, _, _, _, infos = adapter.step(actions)
        dt = time.perf_counter() - t0
        if n >= warmup:
            times.append(dt)
    arr = np.asarray(times) * 1e3
    return {
        "warm_step_ms": float(np.median(arr)),
        "warm_step_ms_p90": float(np.percentile(arr, 90)),
        "steps": steps,
    }


def _supersuit(env_id: str, preset: str, copies: int, vec_steps: int) -> dict[str, float]:
    """Build the SuperSuit vector env, then vector-step it with mask-respecting actions."""
    import supersuit

    from spacemarl.interop import make_parallel_env

    t0 = time.perf_counter()
    vec = supersuit.pettingzoo_env_to_vec_env_v1(make_parallel_env(env_id, preset))
    vec = supersuit.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="gymnasium")
    _, infos = vec.reset(seed=0)
    t1 = time.perf_counter()
    rng = np.random.default_rng(2)
    space = vec.single_action_space if hasattr(vec, "single_action_space") else vec.action_space

    def act(infos: Any) -> np.ndarray:
        return np.stack([_valid_action(space, info, rng) for info in infos])

    for _ in range(20):  # warm-up
        _, _, _, _, infos = vec.step(act(infos))
    t2 = time.perf_counter()
    for _ in range(vec_steps):
        _, _, _, _, infos = vec.step(act(infos))
    t3 = time.perf_counter()
    return {
        "copies": copies,
        "num_envs": int(vec.num_envs),
        "build_and_first_reset_s": t1 - t0,
        "vec_steps": vec_steps,
        "agent_steps_per_s": vec_steps * int(vec.num_envs) / (t3 - t2),
    }


def _jax_vector(env_id: str, preset: str, num_envs: int, steps: int) -> dict[str, Any]:
    """The JAX-native vector view: jitted batched steps in a Python loop, random masked
    actions sampled on the device; agent-steps per second after a warm-up."""
    try:
        from spacemarl.interop import make_vector_env
    except ImportError:  # the adapter before the vector view existed
        return {"available": False}
    import jax

    vec = make_vector_env(env_id, preset, num_envs=num_envs)
    key = jax.random.PRNGKey(0)
    states, ts = vec.reset(key)

    def run(n: int, states: Any, ts: Any, key: Any) -> tuple[Any, Any, Any]:
        for _ in range(n):
            key, k_act, k_step = jax.random.split(key, 3)
            actions = vec.sample_actions(k_act, ts.action_mask)
            states, ts = vec.step(k_step, states, actions)
        jax.block_until_ready(ts.obs)
        return states, ts, key

    states, ts, key = run(5, states, ts, key)  # compile and warm up
    t0 = time.perf_counter()
    run(steps, states, ts, key)
    dt = time.perf_counter() - t0
    return {
        "available": True,
        "num_envs": num_envs,
        "steps": steps,
        "agent_steps_per_s": steps * num_envs * vec.env.num_agents / dt,
    }


def _child(args: argparse.Namespace) -> None:
    env_id, preset = args.case.split(":")
    out: dict[str, Any]
    if args.part == "cold":
        out = _cold(env_id, preset)
    elif args.part == "warm":
        out = _warm(env_id, preset, args.steps)
    elif args.part == "jax_vector":
        out = _jax_vector(env_id, preset, 256, 100)
    else:
        out = _supersuit(env_id, preset, args.copies, args.vec_steps)
    print(json.dumps(out))


def _run_child(part: str, case: str, args: argparse.Namespace, env: dict[str, str]) -> Any:
    cmd = [
        sys.executable,
        __file__,
        "--child",
        "--part",
        part,
        "--case",
        case,
        "--steps",
        str(args.steps),
        "--copies",
        str(args.copies),
        "--vec-steps",
        str(args.vec_steps),
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{part} {case} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    """Parse the options, run each measurement in a fresh process, print and write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--label", default="current")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--copies", type=int, default=4)
    parser.add_argument("--vec-steps", type=int, default=200)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--part", default="warm", help=argparse.SUPPRESS)
    parser.add_argument("--case", default="rover-v0:paper-fig4", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _child(args)
        return

    from spacemarl.bench.common import machine_header

    results: dict[str, Any] = {
        "benchmark": "interop_adapters",
        "label": args.label,
        "machine": machine_header(),
        "cases": {},
    }
    with tempfile.TemporaryDirectory() as home:
        # as a new user: no JAX_* variables, and a new, empty home folder (so a default cache
        # folder under ~/.cache starts empty)
        env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
        env["HOME"] = home
        env["MPLBACKEND"] = "Agg"
        for env_id, preset in CASES:
            case = f"{env_id}:{preset}"
            row = {
                "cold": _run_child("cold", case, args, env),
                "second_process": _run_child("cold", case, args, env),
                **_run_child("warm", case, args, env),
                "supersuit": _run_child("supersuit", case, args, env),
                "jax_vector": _run_child("jax_vector", case, args, env),
            }
            results["cases"][case] = row
            print(case, json.dumps(row), flush=True)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()

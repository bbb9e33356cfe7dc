"""spacemarl rover vs the VMAS ``discovery`` anchor, side by side in one run, plus the goal setting.

    .venv/bin/python benchmarks/compare_anchors.py                 # full run (about 10–15 min)
    .venv/bin/python benchmarks/compare_anchors.py --batches 1,64 --no-goal   # quick look

1. Installs the anchor venv (``benchmarks/install_anchors.sh``) if it is missing.
2. For each batch size (default 1, 64, 1024, 8192), in this order and each in a fresh process:
   VMAS ``discovery`` (5 agents, 7 targets, 2 agents per target) through
   ``benchmarks/anchor_vmas.py``, then the matched spacemarl rover through
   ``spacemarl.bench.env.run_worker``. Both: 100-step rollouts of uniform random actions, one
   warm-up rollout, median of 3 timed rollouts, ``ru_maxrss`` of the process. The machine is
   shared and its load changes within minutes (VMAS's many small PyTorch ops suffer most), so
   each side is tried ``--rounds`` times (default 2), alternating, and the best try of each
   side is kept; every try and the load average after it are in the JSON.
3. The goal setting: rover with 10 rovers and 20 POIs, reward ``difference`` and ``global``, at
   batch 8192 and 65536 (the latter with ``--big-steps`` steps per rollout, default 20, to keep
   the run short; throughput per step does not depend on the rollout length once it is long
   enough to hide the call overhead).
4. EOS (``--eos-batches``, default 1, 1024, 8192; preset ``direct-3-heterogeneous``, the
   setting of the earlier EOS figures).
5. Prints markdown tables under the machine header and saves everything as JSON under
   ``benchmarks/results/compare_anchors_<timestamp>.json``.

Side by side with an earlier commit (``--before DIR``: a ``git worktree add DIR <commit>``
checkout): every spacemarl measurement (the goal setting, EOS, and the spacemarl side of the
anchor comparison) is made twice per round, once with ``DIR/src`` first on the worker's
``PYTHONPATH`` and once with this checkout, alternating; each row then holds ``before``,
``after`` and their ratio (best try of each). ``--reset`` picks the reset strategy of this
checkout's side (``spacemarl.core.reset``; the earlier commit may not have strategies, so its
side always runs its default ``env.step``).

Matched setting (``MATCHED_OVERRIDES``): ``n_rovers=5, n_pois=7, coupling=2, reward="global"``
on the default 40 × 40 world, with a fixed random POI layout (seed 7, uniform in [2, 38]²,
value 1 each, like VMAS's equal targets) and ``observation_radius = 5`` — VMAS's
``covering_range`` 0.25 in its 2 × 2 world, scaled by 20 to the 40 × 40 world. Differences that
remain: VMAS integrates momentum and collisions (2 substeps) and casts 15 lidar rays per agent;
the rover is quasi-static with 4 sector densities; the rover auto-resets every 40 steps (the
reset is inside the timed loop), VMAS runs with no horizon.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))

from spacemarl.bench.common import (  # noqa: E402
    format_machine,
    format_rate,
    machine_header,
    save_result,
    to_jsonable,
)
from spacemarl.bench.env import run_worker  # noqa: E402

ANCHOR_PY = HERE / ".anchors" / "venv" / "bin" / "python"
ANCHOR_SCRIPT = HERE / "anchor_vmas.py"
INSTALL_SCRIPT = HERE / "install_anchors.sh"
ENV_ID = "rover-v0"
PRESET = "paper-fig4"


def random_layout(n_pois: int, seed: int, values: str = "ones") -> tuple[np.ndarray, np.ndarray]:
    """A fixed random POI layout on the 40 × 40 world: positions uniform in [2, 38]²."""
    rng = np.random.default_rng(seed)
    positions = rng.uniform(2.0, 38.0, (n_pois, 2)).astype(np.float32)
    if values == "ones":
        vals = np.ones(n_pois, np.float32)
    else:
        vals = rng.uniform(1.0, 10.0, n_pois).astype(np.float32)
    return positions, vals


def matched_overrides() -> dict[str, Any]:
    """The rover setting matched to VMAS discovery (5 agents, 7 targets, 2 per target)."""
    pos, val = random_layout(7, seed=7, values="ones")
    return {
        "n_rovers": 5,
        "n_pois": 7,
        "coupling": 2,
        "reward": "global",
        "observation_radius": 5.0,
        "poi_positions": pos,
        "poi_values": val,
    }


def goal_overrides(reward: str) -> dict[str, Any]:
    """The goal setting: 10 rovers, 20 POIs (fixed random layout, values 1–10), coupling 1."""
    pos, val = random_layout(20, seed=20, values="uniform")
    return {
        "n_rovers": 10,
        "n_pois": 20,
        "reward": reward,
        "poi_positions": pos,
        "poi_values": val,
    }


def ensure_anchor_venv() -> None:
    """Run ``install_anchors.sh`` unless the anchor venv's python exists."""
    if ANCHOR_PY.exists():
        return
    print("anchor venv missing: running install_anchors.sh", flush=True)
    subprocess.run(["bash", str(INSTALL_SCRIPT)], check=True)


def run_vmas(batch: int, steps: int, repeats: int, timeout: float | None) -> dict[str, Any]:
    """VMAS discovery (5 agents, 7 targets, 2 per target) at ``batch`` in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "vmas.json"
        cmd = [
            str(ANCHOR_PY),
            str(ANCHOR_SCRIPT),
            "--scenario",
            "discovery",
            "--n-agents",
            "5",
            "--n-targets",
            "7",
            "--agents-per-target",
            "2",
            "--batch",
            str(batch),
            "--steps",
            str(steps),
            "--repeats",
            str(repeats),
            "--json",
            str(out),
        ]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            return {"batch": batch, "error": f"timed out after {timeout} s"}
        if proc.returncode != 0 or not out.exists():
            tail = " | ".join(proc.stderr.strip().splitlines()[-3:])
            return {"batch": batch, "error": f"exit {proc.returncode}: {tail}"}
        result: dict[str, Any] = json.loads(out.read_text())
        return result


def run_ours(
    overrides: dict[str, Any],
    batch: int,
    steps: int,
    repeats: int,
    timeout: float | None,
    reset: str | None = None,
    pythonpath: str | None = None,
    env_id: str = ENV_ID,
    preset: str = PRESET,
) -> dict[str, Any]:
    """A spacemarl environment (the rover by default) at ``batch`` in a fresh process.

    ``reset``: the reset strategy (``None``: the worker's default, which an earlier commit
    without strategies understands too); ``pythonpath``: another checkout's ``src`` first on
    the worker's path.
    """
    spec: dict[str, Any] = {
        "env_id": env_id,
        "preset": preset,
        "batch": batch,
        "steps": steps,
        "repeats": repeats,
        "overrides": to_jsonable(overrides),
        "seed": 0,
    }
    if reset is not None:
        spec["reset"] = reset
    return run_worker(spec, timeout=timeout, pythonpath=pythonpath)


def side_by_side(
    measure: Any, rounds: int, before: str | None, reset: str | None
) -> dict[str, Any]:
    """``measure(reset, pythonpath)`` for this checkout and, with ``before``, the earlier one,
    alternating for ``rounds`` rounds; the best try of each side and ``ratio`` = after / before.
    """
    tries: dict[str, list[dict[str, Any]]] = {"after": [], "before": []}
    for _ in range(rounds):
        if before is not None:
            tries["before"].append(_with_load(measure(None, str(Path(before) / "src"))))
        tries["after"].append(_with_load(measure(reset, None)))
    out: dict[str, Any] = {"after": best_of(tries["after"]), "tries": tries}
    if before is not None:
        out["before"] = best_of(tries["before"])
        a, b = _rate(out["after"]), _rate(out["before"])
        out["ratio"] = a / b if a and b else None
    return out


def _with_load(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` with the 1-minute load average at its end (the machine is shared)."""
    return {**row, "load_after": round(os.getloadavg()[0], 2)}


def best_of(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The row with the highest ``env_steps_per_s`` (the least disturbed try); errors last."""
    ok = [r for r in rows if "error" not in r]
    return max(ok, key=lambda r: r["env_steps_per_s"]) if ok else rows[-1]


def _rate(row: dict[str, Any]) -> float | None:
    return None if "error" in row else float(row["env_steps_per_s"])


def _rss(row: dict[str, Any]) -> str:
    return "-" if "error" in row else f"{row['peak_rss_mb']:.0f}"


def comparison_table(rows: list[dict[str, Any]]) -> str:
    """Markdown: batch, spacemarl and VMAS env-steps/s, their ratio and both peak RSS."""
    lines = [
        "| batch | spacemarl env-steps/s | VMAS env-steps/s | ratio | spacemarl peak RSS MB "
        "| VMAS peak RSS MB |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for row in rows:
        ours, theirs = _rate(row["spacemarl"]), _rate(row["vmas"])
        ratio = f"{ours / theirs:.1f}×" if ours and theirs else "-"
        lines.append(
            f"| {row['batch']} | {format_rate(ours)} | {format_rate(theirs)} | {ratio} | "
            f"{_rss(row['spacemarl'])} | {_rss(row['vmas'])} |"
        )
    return "\n".join(lines)


def goal_table(rows: list[dict[str, Any]], label: str = "reward") -> str:
    """Markdown: setting, batch, steps, env-steps/s, agent-steps/s, peak RSS (and, side by side
    with an earlier commit, its env-steps/s and the ratio)."""
    paired = any("before" in row for row in rows)
    extra_head = " before env-steps/s | ratio |" if paired else ""
    lines = [
        f"| {label} | batch | steps | env-steps/s | agent-steps/s | peak RSS MB |{extra_head}",
        "| --- | ---: | ---: | ---: | ---: | ---: |" + (" ---: | ---: |" if paired else ""),
    ]
    for row in rows:
        res = row["result"]
        extra = ""
        if paired:
            ratio = row.get("ratio")
            extra = f" {format_rate(_rate(row['before']))} | " + (
                f"{ratio:.2f}× |" if ratio else "- |"
            )
        if "error" in res:
            lines.append(
                f"| {row[label]} | {row['batch']} | {row['steps']} | "
                f"failed: {res['error'][:60]} | | |{extra}"
            )
            continue
        lines.append(
            f"| {row[label]} | {row['batch']} | {row['steps']} | "
            f"{format_rate(res['env_steps_per_s'])} | {format_rate(res['agent_steps_per_s'])} | "
            f"{res['peak_rss_mb']:.0f} |{extra}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and the goal setting; print the tables and save the JSON."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batches", default="1,64,1024,8192", help="anchor comparison batch sizes")
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--goal-batches", default="8192,65536", help="goal-setting batch sizes")
    p.add_argument("--goal-rewards", default="difference,global")
    p.add_argument("--big-steps", type=int, default=20, help="rollout length at batch > 8192")
    p.add_argument("--no-goal", action="store_true", help="skip the 10-rover / 20-POI setting")
    p.add_argument("--no-anchor", action="store_true", help="skip the VMAS comparison")
    p.add_argument("--eos-batches", default="1,1024,8192", help="EOS batch sizes")
    p.add_argument("--eos-preset", default="direct-3-heterogeneous")
    p.add_argument("--no-eos", action="store_true", help="skip EOS")
    p.add_argument(
        "--reset",
        default=None,
        choices=("every-step", "optimistic", "per-episode"),
        help="reset strategy of this checkout's side (default: env.step's every-step)",
    )
    p.add_argument(
        "--before",
        default=None,
        metavar="DIR",
        help="a checkout of an earlier commit: measure every spacemarl setting side by side",
    )
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per process")
    p.add_argument(
        "--rounds",
        type=int,
        default=2,
        help="tries per side and batch, alternating VMAS / spacemarl; the best of each is kept",
    )
    p.add_argument("--results", default=str(HERE / "results"), help="JSON output folder")
    args = p.parse_args(argv)

    machine = machine_header()
    print(f"machine: {format_machine(machine)}", flush=True)
    timeout = args.timeout if args.timeout > 0 else None
    report: dict[str, Any] = {
        "kind": "spacemarl.compare_anchors",
        "machine": machine,
        "steps": args.steps,
        "repeats": args.repeats,
        "rounds": args.rounds,
        "matched_overrides": to_jsonable(matched_overrides()),
        "matched_notes": (
            "40x40 world, fixed random POIs (seed 7, uniform in [2,38]^2, value 1), "
            "observation_radius 5 = VMAS covering_range 0.25 x 20; rover auto-resets every "
            "40 steps inside the timed loop, VMAS max_steps=None"
        ),
        "reset": args.reset or "every-step",
        "before": args.before,
        "anchor": [],
        "goal": [],
        "eos": [],
    }

    if not args.no_anchor:
        ensure_anchor_venv()
        for batch in (int(b) for b in args.batches.split(",")):
            tries: dict[str, list[dict[str, Any]]] = {"spacemarl": [], "vmas": []}
            if args.before:
                tries["before"] = []
            for _ in range(args.rounds):  # alternate the sides; keep each side's best
                tries["vmas"].append(_with_load(run_vmas(batch, args.steps, args.repeats, timeout)))
                if args.before:
                    tries["before"].append(
                        _with_load(
                            run_ours(
                                matched_overrides(),
                                batch,
                                args.steps,
                                args.repeats,
                                timeout,
                                pythonpath=str(Path(args.before) / "src"),
                            )
                        )
                    )
                tries["spacemarl"].append(
                    _with_load(
                        run_ours(
                            matched_overrides(),
                            batch,
                            args.steps,
                            args.repeats,
                            timeout,
                            args.reset,
                        )
                    )
                )
            ours, vmas = best_of(tries["spacemarl"]), best_of(tries["vmas"])
            row = {"batch": batch, "spacemarl": ours, "vmas": vmas, "tries": tries}
            if args.before:
                row["before"] = best_of(tries["before"])
            report["anchor"].append(row)
            print(
                f"  batch {batch}: spacemarl {format_rate(_rate(ours))}, "
                f"VMAS {format_rate(_rate(vmas))} env-steps/s",
                flush=True,
            )

    if not args.no_goal:
        for batch in (int(b) for b in args.goal_batches.split(",")):
            steps = args.steps if batch <= 8192 else args.big_steps
            for reward in args.goal_rewards.split(","):
                pair = side_by_side(
                    lambda reset, path, reward=reward, batch=batch, steps=steps: run_ours(
                        goal_overrides(reward), batch, steps, args.repeats, timeout, reset, path
                    ),
                    args.rounds if args.before else 1,
                    args.before,
                    args.reset,
                )
                report["goal"].append(
                    {"reward": reward, "batch": batch, "steps": steps, "result": pair["after"]}
                    | {k: v for k, v in pair.items() if k != "after"}
                )
                print(
                    f"  goal {reward} batch {batch}: {format_rate(_rate(pair['after']))} "
                    f"env-steps/s"
                    + (f" ({pair['ratio']:.2f}× before)" if pair.get("ratio") else ""),
                    flush=True,
                )

    if not args.no_eos:
        for batch in (int(b) for b in args.eos_batches.split(",")):
            pair = side_by_side(
                lambda reset, path, batch=batch: run_ours(
                    {},
                    batch,
                    args.steps,
                    args.repeats,
                    timeout,
                    reset,
                    path,
                    "eos-v0",
                    args.eos_preset,
                ),
                args.rounds if args.before else 1,
                args.before,
                args.reset,
            )
            report["eos"].append(
                {"preset": args.eos_preset, "batch": batch, "steps": args.steps}
                | {"result": pair["after"]}
                | {k: v for k, v in pair.items() if k != "after"}
            )
            print(
                f"  EOS batch {batch}: {format_rate(_rate(pair['after']))} env-steps/s"
                + (f" ({pair['ratio']:.2f}× before)" if pair.get("ratio") else ""),
                flush=True,
            )

    report["machine_after"] = {"load_average": [round(x, 2) for x in os.getloadavg()]}
    print()
    print(f"machine: {format_machine(machine)}")
    if report["anchor"]:
        print(
            "\nrover (5 rovers, 7 POIs, coupling 2, G) vs VMAS discovery (5 agents, 7 targets, "
            f"2 per target), {args.steps} steps, median of {args.repeats} rollouts, best of "
            f"{args.rounds} alternating fresh-process tries per side:\n"
        )
        print(comparison_table(report["anchor"]))
    if report["goal"]:
        print("\nrover 10 rovers / 20 POIs (goal: 1e6 env-steps/s at batch 8192):\n")
        print(goal_table(report["goal"]))
    if report["eos"]:
        print(f"\nEOS {args.eos_preset}:\n")
        print(goal_table(report["eos"], label="preset"))
    path = save_result(report, args.results, name="compare_anchors")
    print(f"\nsaved: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

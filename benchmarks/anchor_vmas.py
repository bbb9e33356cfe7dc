"""Anchor benchmark: VMAS (PyTorch) scenario throughput with random actions.

Run with the anchor venv's python (see benchmarks/install_anchors.sh); this
script must not import spacemarl or jax.

    benchmarks/.anchors/venv/bin/python benchmarks/anchor_vmas.py \
        --scenario discovery --n-agents 5 --n-targets 7 --agents-per-target 2 \
        --batch 1024 --steps 100 --repeats 3 --json OUT.json

Protocol: build the scenario on CPU with ``num_envs=batch``, run one warm-up
rollout of ``steps`` steps, then time ``repeats`` rollouts of ``steps`` steps.
Each step draws one uniform random continuous action per agent for all envs at
once (torch tensors, inside the timed loop) and calls ``env.step``. The env is
reset before each rollout, outside the timed region. ``env_steps_per_s`` is
the median over repeats of ``batch * steps / rollout_seconds``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import resource
import statistics
import sys
import time

import torch
import vmas


def _scenario_kwargs(args: argparse.Namespace) -> dict:
    if args.scenario == "discovery":
        return {
            "num_agents": args.num_agents,
            "n_targets": args.n_targets,
            "agents_per_target": args.agents_per_target,
        }
    if args.scenario == "transport":
        return {"num_agents": args.num_agents}
    raise SystemExit(f"unsupported scenario: {args.scenario}")


def _action_bounds(env) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Per-agent (low, high) tensors of the continuous action space."""
    bounds = []
    for space in env.action_space.spaces:
        low = torch.as_tensor(space.low, dtype=torch.float32)
        high = torch.as_tensor(space.high, dtype=torch.float32)
        bounds.append((low, high - low))
    return bounds


def _rollout(env, bounds, batch: int, steps: int, gen: torch.Generator) -> float:
    env.reset()
    t0 = time.perf_counter()
    for _ in range(steps):
        actions = [
            low + span * torch.rand((batch, low.shape[0]), generator=gen) for low, span in bounds
        ]
        env.step(actions)
    return time.perf_counter() - t0


def _peak_rss_mb() -> float:
    # ru_maxrss is KiB on Linux, bytes on macOS.
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024 * 1024) if sys.platform == "darwin" else rss / 1024


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="discovery", choices=["discovery", "transport"])
    p.add_argument("--n-agents", dest="num_agents", type=int, default=5)
    p.add_argument("--n-targets", type=int, default=7)
    p.add_argument("--agents-per-target", type=int, default=2)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--threads",
        type=int,
        default=os.cpu_count() or 1,
        help="torch.set_num_threads (default: machine core count)",
    )
    p.add_argument("--json", dest="json_out", default=None, help="write results here")
    args = p.parse_args(argv)

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    gen = torch.Generator().manual_seed(args.seed)

    with torch.no_grad():
        env = vmas.make_env(
            scenario=args.scenario,
            num_envs=args.batch,
            device="cpu",
            continuous_actions=True,
            max_steps=None,
            seed=args.seed,
            **_scenario_kwargs(args),
        )
        bounds = _action_bounds(env)

        _rollout(env, bounds, args.batch, args.steps, gen)  # warm-up
        times = [_rollout(env, bounds, args.batch, args.steps, gen) for _ in range(args.repeats)]

    rates = [args.batch * args.steps / t for t in times]
    result = {
        "anchor": "vmas",
        "vmas_version": importlib.metadata.version("vmas"),
        "torch_version": torch.__version__,
        "scenario": args.scenario,
        "batch": args.batch,
        "num_agents": args.num_agents,
        "steps": args.steps,
        "repeats": args.repeats,
        "torch_threads": torch.get_num_threads(),
        "env_steps_per_s": statistics.median(rates),
        "all_env_steps_per_s": rates,
        "peak_rss_mb": _peak_rss_mb(),
    }
    if args.scenario == "discovery":
        result["n_targets"] = args.n_targets
        result["agents_per_target"] = args.agents_per_target

    text = json.dumps(result, indent=2)
    if args.json_out:
        os.makedirs(os.path.dirname(os.path.abspath(args.json_out)), exist_ok=True)
        with open(args.json_out, "w") as f:
            f.write(text + "\n")
    print(text)
    return result


if __name__ == "__main__":
    main()

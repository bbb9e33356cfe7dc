"""The ``spacemarl`` command: envs, train, eval, render, reproduce, bench."""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np

from spacemarl.cli.options import add_config_arguments, config_from_args
from spacemarl.core.params import param, validate_fields


@dataclass(frozen=True)
class TrainOptions:
    """What to train and where to write it."""

    env: str = param("rover-v0", "registered environment id")
    preset: str = param("paper-fig4", "named scenario of the environment")
    reward: str = param(
        "difference",
        "reward structure",
        choices=("global", "local", "difference", "difference_po", "dpp"),
    )
    seeds: int = param(4, "seeds trained at once (vmapped)", low=1)
    generations: int = param(200, "CCEA generations", low=1)
    chunk: int = param(25, "generations per jitted call (progress, metrics)", low=1)
    seed: int = param(0, "base seed", low=0)
    out: str = param("runs/train", "output folder (a timestamped run folder is made inside)")

    def __post_init__(self) -> None:
        validate_fields(self)


def _cmd_envs(args: argparse.Namespace) -> int:
    from spacemarl.core.registry import registered

    for entry in registered():
        presets = ", ".join(
            p + (" (default)" if p == entry.default_preset else "") for p in entry.presets
        )
        print(f"{entry.env_id:<14} {entry.description}\n{'':<14} presets: {presets}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from spacemarl.algos.ccea import CCEAConfig
    from spacemarl.experiments.training import TrainSpec, evaluate_teams, save_policies, train

    options = config_from_args(args, TrainOptions)
    config = config_from_args(args, CCEAConfig)
    spec = TrainSpec(
        env_id=options.env,
        preset=options.preset,
        overrides={**parse_settings(args.set), "reward": options.reward},
        config=config,
        seeds=options.seeds,
        generations=options.generations,
        chunk=options.chunk,
        seed=options.seed,
    )
    if args.resume:
        run_dir = Path(args.resume)
        if not (run_dir / "checkpoints").is_dir():
            raise FileNotFoundError(f"--resume {run_dir}: no checkpoints/ folder there")
    else:
        run_dir = Path(options.out) / time.strftime("%Y%m%d-%H%M%S")
    result = train(
        spec,
        progress=not args.no_progress,
        checkpoint_dir=run_dir / "checkpoints",
        checkpoint_every=args.checkpoint_every,
        resume=bool(args.resume),
    )
    save_policies(run_dir, options.reward, result)
    finals = evaluate_teams(result.algo, result.params, result.champion_teams())
    curve = np.asarray(result.metrics.champion_objective)
    metrics = {"final_G": finals.tolist(), "champion_G_per_generation": curve.tolist()}
    (run_dir / "metrics.json").write_text(json.dumps(metrics))
    print(f"run folder: {run_dir}")
    print(f"final G per seed: {np.round(finals, 3).tolist()} (mean {finals.mean():.3f})")
    return 0


def parse_settings(items: list[str] | None) -> dict[str, Any]:
    """``["name=value", …]`` → a dict; values are read as JSON (numbers, lists, true/false)."""
    settings: dict[str, Any] = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--set {item!r}: expected NAME=VALUE, e.g. communication_radius=10")
        try:
            settings[name.strip()] = json.loads(text)
        except json.JSONDecodeError:
            settings[name.strip()] = text
    return settings


def _cmd_eval(args: argparse.Namespace) -> int:
    from spacemarl.experiments.training import evaluate_teams, find_policies, load_policies

    for path in find_policies(args.run_dir):
        loaded = load_policies(path)
        finals = evaluate_teams(loaded.algo, loaded.params, loaded.teams)
        print(
            f"{loaded.name:<14} G per seed {np.round(finals, 3).tolist()}  "
            f"mean {finals.mean():.3f}  best {finals.max():.3f}"
        )
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from spacemarl.style import save_gif

    target = Path(args.target)
    if target.is_dir():
        from spacemarl.experiments.training import (
            evaluate_teams,
            find_policies,
            load_policies,
            record_team,
        )

        paths = find_policies(target)
        wanted = args.policy or "best"
        if wanted != "best":
            paths = [p for p in paths if p.stem == wanted]
            if not paths:
                names = [p.stem for p in find_policies(target)]
                raise ValueError(f"render: no policy named {wanted!r} in {target}; have {names}")
        # the best seed of the best policy file, by G on the fixed evaluation episodes
        candidates = []
        for path in paths:
            loaded = load_policies(path)
            finals = evaluate_teams(loaded.algo, loaded.params, loaded.teams)
            candidates.append((float(finals.max()), int(np.argmax(finals)), loaded))
        _, best, loaded = max(candidates, key=lambda c: c[0])
        states = record_team(loaded.algo, loaded.params, loaded.teams[best], seed=args.seed)
        frames = [_frame(loaded.env, loaded.params, states, t) for t in range(len(states))]
        out = args.out or str(target / "figures" / f"{loaded.name}.gif")
        print(save_gif(frames, out))
        return 0
    from spacemarl.core.registry import make

    env, params = make(args.target, args.preset)
    states = _scripted_episode(env, params, args.policy or "heuristic", args.seed, args.steps)
    frames = [_frame(env, params, states, t) for t in range(len(states))]
    print(save_gif(frames, args.out or f"{env.name}_{args.policy or 'heuristic'}.gif"))
    return 0


def _frame(env: Any, params: Any, states: list[Any], t: int) -> np.ndarray:
    from spacemarl.envs.rover.render import render_frame

    if env.name == "rover":
        return render_frame(env, params, states[: t + 1])
    return np.asarray(env.render(states[t], params))


def _scripted_episode(
    env: Any, params: Any, policy: str, seed: int, steps: int | None = None
) -> list[Any]:
    import importlib

    # each environment package keeps heuristic_policy(env, state, params), random_policy(env, key)
    package = type(env).__module__.rpartition(".")[0]
    policies = importlib.import_module(f"{package}.heuristics")
    heuristic_policy, random_policy = policies.heuristic_policy, policies.random_policy

    if policy not in ("heuristic", "random"):
        raise SystemExit(
            f"render: --policy must be heuristic or random for an environment id, got {policy!r}"
        )
    key = jax.random.PRNGKey(seed)
    state, _ = env.reset(key, params)
    step = jax.jit(env.step_env)
    act = jax.jit(
        lambda s, k: (
            heuristic_policy(env, s, params) if policy == "heuristic" else random_policy(env, k)
        )
    )
    states = [state]
    for _ in range(env.max_steps if steps is None else min(steps, env.max_steps)):
        key, k_act, k_step = jax.random.split(key, 3)
        state, ts = step(k_step, state, act(state, k_act), params)
        states.append(state)
        if bool(ts.terminated | ts.truncated):  # an episode that ends early (e.g. eos-v0)
            break
    return states


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from spacemarl.experiments import REPRODUCTIONS

    if args.name not in REPRODUCTIONS:
        raise SystemExit(
            f"reproduce: unknown reproduction {args.name!r}; available: {sorted(REPRODUCTIONS)}"
        )
    size = "quick" if args.quick else args.size
    from spacemarl.experiments.framework import Reproduction, run_reproduction

    entry = REPRODUCTIONS[args.name]
    if isinstance(entry, Reproduction):
        from spacemarl.analysis.claims import claims_markdown

        done = run_reproduction(
            entry,
            size,
            args.out,
            backend=args.backend,
            workers=args.workers,
            progress=not args.no_progress,
            command=sys.argv,
        )
        print(f"report: {done.report}")
        print("\n".join(claims_markdown(done.claims)))
        return 0
    module = entry  # not yet on the framework: the module's own run()
    placement: dict[str, Any] = {}
    if args.backend != "inprocess" or args.workers is not None:
        import inspect

        accepted = inspect.signature(module.run).parameters
        if "backend" not in accepted:
            raise SystemExit(f"reproduce: {args.name} runs in-process only (no --backend)")
        placement = {"backend": args.backend}
        if args.workers is not None:
            if "workers" not in accepted:
                raise SystemExit(f"reproduce: {args.name} takes no --workers")
            placement["workers"] = args.workers
    outcome = module.run(
        size, args.out, progress=not args.no_progress, command=sys.argv, **placement
    )
    print(f"report: {outcome.run_dir / 'report.md'}")
    for row in outcome.claims:
        status = "holds" if row["holds"] else "does not hold"
        print(
            f"  {row['claim']:<10} {row['mean_difference']:+.3f} "
            f"[{row['ci_low']:+.3f}, {row['ci_high']:+.3f}]  {status}"
        )
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    from spacemarl.experiments.study import run_study

    outcome = run_study(
        args.spec,
        size=args.size,
        out_root=args.out,
        resume=args.resume,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.no_progress,
        command=sys.argv,
    )
    print(f"report: {outcome.run_dir / 'report.md'}")
    for row in outcome.summary:
        print(
            f"  {row['cell']:<40} G IQM {row['iqm']:.3f} "
            f"[{row['ci_low']:.3f}, {row['ci_high']:.3f}] over {row['n']} seeds"
        )
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from spacemarl.bench.cli import run_bench

    return run_bench(args)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``spacemarl`` command."""
    from spacemarl.algos.ccea import CCEAConfig

    parser = argparse.ArgumentParser(prog="spacemarl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    sub.add_parser("envs", help="list registered environments and presets").set_defaults(
        func=_cmd_envs
    )

    p_train = sub.add_parser("train", help="train CCEA teams (seeds vmapped)")
    add_config_arguments(p_train, TrainOptions)
    add_config_arguments(p_train, CCEAConfig)
    p_train.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="an environment setting (constructor argument or parameter field), repeatable, "
        "e.g. --set communication_radius=10 --set max_steps=30",
    )
    p_train.add_argument(
        "--checkpoint-every",
        type=int,
        default=1,
        help="write the whole training state every N chunks (default: 1)",
    )
    p_train.add_argument(
        "--resume",
        default=None,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its checkpoint (same options as the first call)",
    )
    p_train.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_train.set_defaults(func=_cmd_train)

    p_eval = sub.add_parser("eval", help="evaluate the policies saved in a run folder")
    p_eval.add_argument("run_dir", help="a run folder holding policies/*.json")
    p_eval.set_defaults(func=_cmd_eval)

    p_render = sub.add_parser("render", help="render an episode to GIF (ENV id or RUN folder)")
    p_render.add_argument("target", help="environment id (e.g. rover-v0) or a run folder")
    p_render.add_argument(
        "--preset", default=None, help="preset of the environment (default: its default)"
    )
    p_render.add_argument(
        "--policy",
        default=None,
        help="heuristic | random for an environment id (default heuristic); for a run folder "
        "a policy name such as paper-fig4-difference (default: the best one)",
    )
    p_render.add_argument("--out", default=None, help="output GIF path")
    p_render.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    p_render.add_argument(
        "--steps", type=int, default=None, help="at most this many steps (default: the episode)"
    )
    p_render.set_defaults(func=_cmd_render)

    p_rep = sub.add_parser("reproduce", help="run a reproduction and write its report folder")
    p_rep.add_argument("name", help="reproduction name, e.g. rover-rewards")
    p_rep.add_argument(
        "--size",
        default="quick",
        choices=("smoke", "quick", "medium", "full"),
        help="run size (default: quick)",
    )
    p_rep.add_argument("--quick", action="store_true", help="same as --size quick")
    p_rep.add_argument("--out", default="runs", help="output root (default: runs)")
    p_rep.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_rep.add_argument(
        "--backend",
        default="inprocess",
        help="where grid cells run: inprocess (default), pool or ray (reproductions on the runner)",
    )
    p_rep.add_argument("--workers", type=int, default=None, help="pool / Ray workers")
    p_rep.set_defaults(func=_cmd_reproduce)

    p_study = sub.add_parser(
        "study", help="run a grid from a YAML or Python spec and write its report folder"
    )
    p_study.add_argument("spec", help="the study spec: SPEC.yaml or SPEC.py (defining STUDY)")
    p_study.add_argument(
        "--backend",
        default="inprocess",
        choices=("inprocess", "pool", "ray"),
        help="where cells run: in this process, on spawned local workers, or as Ray tasks "
        "(default: inprocess)",
    )
    p_study.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: the usable cores)"
    )
    p_study.add_argument(
        "--address", default=None, help="Ray only: join this cluster (default: a local instance)"
    )
    p_study.add_argument("--out", default="runs", help="output root (default: runs)")
    p_study.add_argument(
        "--size",
        default=None,
        choices=("smoke", "quick", "medium", "full"),
        help="run size from the spec's sizes (default: the settings as written)",
    )
    p_study.add_argument(
        "--resume",
        default=None,
        metavar="RUN_DIR",
        help="continue the study folder RUN_DIR: finished cells are skipped",
    )
    p_study.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_study.set_defaults(func=_cmd_study)

    from spacemarl.bench.cli import add_bench_commands

    p_bench = sub.add_parser(
        "bench", help="benchmarks: environment throughput, CCEA vs the lab code, learners"
    )
    add_bench_commands(p_bench)
    p_bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spacemarl`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, KeyError, TypeError, FileNotFoundError) as err:
        print(f"spacemarl {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

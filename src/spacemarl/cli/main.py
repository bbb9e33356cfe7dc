"""The ``spacemarl`` command: envs, train, eval, render, reproduce, study, bench.

``train``, ``eval``, ``render`` and ``study`` work for every registered learner and
environment through the pipeline (:mod:`spacemarl.pipeline`): ``spacemarl train --algo NAME``
offers that learner's config fields (``spacemarl train --algo NAME --help`` lists them), and
environment settings are given with ``--set NAME=VALUE`` (``--reward R`` is ``--set reward=R``),
checked by the chosen environment.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.cli.options import add_config_arguments, given_fields, option_name

# options of ``train`` outside RunSpec; a learner field with one of these names (or a RunSpec
# field's) is offered as ``--<algo>-<field>`` instead
TRAIN_EXTRA_OPTIONS = (
    "out",
    "name",
    "set",
    "reward",
    "checkpoint_every",
    "resume",
    "max_chunks",
    "no_progress",
)
RUN_OPTION_NAMES = {"env_id": "--env", "algo": "--algo"}


def _cmd_envs(args: argparse.Namespace) -> int:
    from spacemarl.core.registry import registered

    for entry in registered():
        presets = ", ".join(
            p + (" (default)" if p == entry.default_preset else "") for p in entry.presets
        )
        hooks = [name for name in ("heuristic", "renderer") if getattr(entry, name) is not None]
        extra = f"; registers {' and '.join(hooks)}" if hooks else ""
        print(f"{entry.env_id:<14} {entry.description}\n{'':<14} presets: {presets}{extra}")
    return 0


def parse_settings(items: list[str] | None) -> dict[str, Any]:
    """``["name=value", …]`` → a dict; values are read as JSON (numbers, lists, true/false,
    ``inf``), else kept as strings (:func:`spacemarl.bench.common.parse_setting`)."""
    from spacemarl.bench.common import parse_setting

    settings: dict[str, Any] = {}
    for item in items or []:
        try:
            name, value = parse_setting(item)
        except argparse.ArgumentTypeError as err:
            raise ValueError(f"--set {item!r}: {err}, e.g. communication_radius=10") from err
        settings[name] = value
    return settings


def _learner_options(algo: str) -> tuple[type, dict[str, str]]:
    """The config class of ``algo`` and the option names of its fields that would clash."""
    import dataclasses

    from spacemarl.algos.api import algorithm_spec
    from spacemarl.pipeline import RunSpec

    cls = algorithm_spec(algo).cls.config_class
    taken = {f.name for f in dataclasses.fields(RunSpec)} | set(TRAIN_EXTRA_OPTIONS)
    clashes = {
        f.name: f"--{algo}-{f.name.replace('_', '-')}"
        for f in dataclasses.fields(cls)
        if f.name in taken
    }
    return cls, clashes


def train_spec_from_args(args: argparse.Namespace, base: Any | None = None) -> Any:
    """The :class:`~spacemarl.pipeline.RunSpec` of ``spacemarl train``'s options.

    Args:
        args: the parsed options (only the options given are set).
        base: the spec of the run being resumed: what the options do not set comes from it.
    """
    from spacemarl.pipeline import RunSpec

    run_fields = given_fields(args, RunSpec)
    algo = run_fields.get("algo", base.algo if base is not None else RunSpec.algo)
    cls, _ = _learner_options(algo)
    kept = base.config if base is not None and base.algo == algo else {}
    config = {**kept, **given_fields(args, cls, "config.")}
    given = parse_settings(args.set)
    if args.reward is not None:
        if "reward" in given and given["reward"] != args.reward:
            raise ValueError(
                f"--reward {args.reward} and --set reward={given['reward']} disagree; give one"
            )
        given["reward"] = args.reward
    overrides = {**(base.overrides if base is not None else {}), **given}
    if base is None:
        return RunSpec(**run_fields, config=config, overrides=overrides)
    return base.replace(**run_fields, config=config, overrides=overrides)


def _print_evaluation(label: str, summary: dict[str, Any]) -> None:
    mode = "greedy" if summary["deterministic"] else "stochastic"
    print(f"{label}: {mode}, {summary['episodes']} evaluation episodes per seed")
    rows = [("return", summary["return"]), ("length", summary["length"])]
    rows += [(name, values) for name, values in summary["info"].items()]
    rows.append(("forbidden", summary["forbidden_actions"]))
    for name, values in rows:
        per_seed = np.round(np.asarray(values, dtype=np.float64), 3).tolist()
        print(f"  {name:<20} per seed {per_seed}  mean {np.mean(values):.3f}")


def _cmd_train(args: argparse.Namespace) -> int:
    from spacemarl.analysis.report import new_run_dir
    from spacemarl.pipeline import build, load_policies, read_spec, save_policies, train
    from spacemarl.pipeline.policies import check_policy_name
    from spacemarl.storage import check_writable_dir, write_json_atomic

    if args.resume:
        run_dir = Path(args.resume)
        spec = train_spec_from_args(args, read_spec(run_dir))
        check_writable_dir(run_dir, "--resume")
    else:
        spec = train_spec_from_args(args)
        check_writable_dir(args.out, "--out")
    name = check_policy_name(args.name or spec.algo)
    build(spec)  # the environment and the learner refuse bad settings before a folder is made
    if not args.resume:
        run_dir = new_run_dir(args.out, "")  # <out>/<timestamp>[-n]: never an earlier run's
    print(f"run folder: {run_dir}", flush=True)
    live = None
    if args.tensorboard:
        from spacemarl.export import TrainingTensorBoard

        live = TrainingTensorBoard(run_dir / "tensorboard")
    try:
        result = train(
            spec,
            run_dir,
            progress=not args.no_progress,
            resume=bool(args.resume),
            checkpoint_every=args.checkpoint_every,
            max_chunks=args.max_chunks,
            on_metrics=live,
        )
    except BaseException:
        # a run refused before it wrote anything (e.g. the memory check) leaves no folder
        if not args.resume and not any(run_dir.iterdir()):
            run_dir.rmdir()
        raise
    if result.done < spec.updates:
        print(
            f"stopped after {result.done} of {spec.updates} updates (--max-chunks); continue "
            f"with: spacemarl train --resume {run_dir}"
        )
        return 0
    saved = save_policies(run_dir, name, spec, result.policies())
    # evaluated through the saved file: what eval and render will load
    summary = load_policies(saved).evaluate().summary()
    write_json_atomic(run_dir / "evaluation.json", {"policy": name, "greedy": summary})
    _print_evaluation(f"{name} ({spec.label()})", summary)
    return 0


def _selected_policies(run_dir: Path, wanted: str | None) -> list[Path]:
    from spacemarl.pipeline import find_policies

    paths = find_policies(run_dir)
    if wanted is None:
        return paths
    chosen = [p for p in paths if p.stem == wanted]
    if not chosen:
        raise ValueError(f"no policy named {wanted!r} in {run_dir}; have {[p.stem for p in paths]}")
    return chosen


def _cmd_eval(args: argparse.Namespace) -> int:
    from spacemarl.core.params import check_int
    from spacemarl.pipeline import load_policies

    # the same ranges as RunSpec's eval_episodes / eval_seed, before anything is loaded
    if args.episodes is not None:
        check_int("eval", "--episodes", args.episodes, 1, 10**6)
    if args.eval_seed is not None:
        check_int("eval", "--eval-seed", args.eval_seed, 0, 2**31 - 1)
    protocol = {"episodes": args.episodes, "eval_seed": args.eval_seed}
    for path in _selected_policies(Path(args.run_dir), args.policy):
        loaded = load_policies(path)
        summary = loaded.evaluate(deterministic=not args.stochastic, **protocol).summary()
        _print_evaluation(f"{loaded.name} ({loaded.spec.label()})", summary)
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import jax

    import spacemarl.envs  # noqa: F401  (registers the environments)
    from spacemarl.core.registry import spec as env_entry
    from spacemarl.pipeline.render import frames, scripted_episode
    from spacemarl.style import save_gif

    target = Path(args.target)
    if target.is_dir():
        from spacemarl.pipeline import default_score, load_policies, record_policy_episode
        from spacemarl.pipeline.policies import best_seed

        if args.policy in ("heuristic", "random"):
            raise ValueError(
                f"render: --policy {args.policy} is for an environment id; for a run folder "
                "give a policy name (default: the best one)"
            )
        candidates = []
        for path in _selected_policies(target, args.policy):
            loaded = load_policies(path)
            evaluation = loaded.evaluate()
            # the best seed by the system objective (or the return) on the evaluation episodes
            summary = evaluation.summary()
            candidates.append((loaded, evaluation.score(default_score(summary))))
        index, seed = best_seed([score for _, score in candidates])
        loaded = candidates[index][0]
        states = record_policy_episode(loaded, seed, episode=args.seed)
        if args.steps is not None:
            states = states[: args.steps + 1]
        entry = env_entry(loaded.spec.env_id)
        out = args.out or str(target / "figures" / f"{loaded.name}.gif")
        print(save_gif(frames(entry, loaded.env, loaded.params, states), out))
        return 0
    from spacemarl.core.registry import make, registered

    if args.target not in [e.env_id for e in registered()]:
        raise ValueError(
            f"render: {args.target!r} is neither a run folder nor a registered environment id "
            f"({', '.join(e.env_id for e in registered())})"
        )
    env, params = make(args.target, args.preset, **parse_settings(args.set))
    policy = args.policy or "heuristic"
    entry = env_entry(args.target)
    states = scripted_episode(
        entry, env, params, policy, jax.random.PRNGKey(args.seed), steps=args.steps
    )
    out = args.out or f"{args.target}_{policy}.gif"
    print(save_gif(frames(entry, env, params, states), out))
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from spacemarl.experiments import REPRODUCTIONS

    if args.name not in REPRODUCTIONS:
        raise SystemExit(
            f"reproduce: unknown reproduction {args.name!r}; available: {sorted(REPRODUCTIONS)}"
        )
    if args.quick and args.size not in (None, "quick"):
        raise ValueError(f"reproduce: --quick and --size {args.size} disagree; give one")
    size = "quick" if args.quick else args.size or "quick"
    _check_workers(args.workers)
    from spacemarl.experiments.framework import Reproduction, run_reproduction

    entry = REPRODUCTIONS[args.name]
    if isinstance(entry, Reproduction):
        from spacemarl.analysis.claims import claims_markdown

        done = run_reproduction(
            entry,
            size,
            args.out,
            run_dir=args.resume,
            backend=args.backend,
            workers=args.workers,
            progress=not args.no_progress,
            command=sys.argv,
            cells=args.cells,
        )
        print(f"report: {done.report}")
        if done.cells_not_run:
            print(f"{len(done.cells_not_run)} cells not run (--cells); continue with --resume")
        print("\n".join(claims_markdown(done.claims)))
        return 0
    module = entry  # not yet on the framework: the module's own run()
    if args.cells is not None:
        raise ValueError(f"reproduce: {args.name} is not on the framework yet; no --cells")
    if args.resume is not None:
        raise ValueError(f"reproduce: {args.name} is not on the framework yet; no --resume")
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


def _check_workers(workers: int | None) -> None:
    """Refuse a bad ``--workers`` before any folder is made."""
    if workers is not None and workers < 1:
        raise ValueError(f"--workers {workers} is not allowed; expected an integer ≥ 1")


def _cmd_study(args: argparse.Namespace) -> int:
    from spacemarl.experiments.study import run_study

    _check_workers(args.workers)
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
            f"  {row['cell']:<40} {outcome.score} IQM {row['iqm']:.3f} "
            f"[{row['ci_low']:.3f}, {row['ci_high']:.3f}] over {row['n']} seeds"
        )
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from spacemarl.bench.cli import run_bench

    return run_bench(args)


def _add_train_parser(sub: Any, algo: str) -> None:
    """``spacemarl train``: the run's options, then the chosen learner's config fields."""
    from spacemarl.algos.api import algorithm_spec, registered_algorithms
    from spacemarl.pipeline import RunSpec

    learners = ", ".join(registered_algorithms())
    p_train = sub.add_parser(
        "train",
        help="train any registered learner on any registered environment (seeds vmapped)",
        description=f"Train a learner ({learners}) on an environment, every seed vmapped in one "
        "jitted run, checkpointed every chunk; saves the policies and evaluates them. "
        f"Learner fields below are {algo}'s; `spacemarl train --algo NAME --help` shows "
        "another learner's.",
    )
    add_config_arguments(
        p_train,
        RunSpec,
        title="run",
        description=f"what to train, for how long, how to log and evaluate (--algo: {learners})",
        names=RUN_OPTION_NAMES,
    )
    cls, clashes = _learner_options(algo)
    add_config_arguments(
        p_train,
        cls,
        dest_prefix="config.",
        title=f"{algo} ({cls.__name__})",
        description=algorithm_spec(algo).summary
        + (f"; {', '.join(clashes.values())} are its own" if clashes else ""),
        names=clashes,
    )
    env_group = p_train.add_argument_group(
        "environment settings", "checked by the chosen environment (its messages list them)"
    )
    env_group.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="an environment setting (constructor argument or parameter field), repeatable, "
        "e.g. --set communication_radius=10 --set max_steps=30",
    )
    env_group.add_argument(
        "--reward",
        default=None,
        metavar="NAME",
        help="the environment's reward setting, i.e. --set reward=NAME (default: the preset's)",
    )
    out = p_train.add_argument_group("output")
    out.add_argument(
        option_name("out"),
        default="runs/train",
        help="output root; a timestamped run folder is made inside (default: runs/train)",
    )
    out.add_argument(
        "--name", default=None, help="name of the saved policies (default: the learner's name)"
    )
    out.add_argument(
        "--checkpoint-every",
        type=int,
        default=1,
        help="write the whole training state every N chunks (default: 1)",
    )
    out.add_argument(
        "--resume",
        default=None,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its checkpoint; options left out come from "
        "RUN_DIR/spec.json, options given must agree with it",
    )
    out.add_argument(
        "--max-chunks",
        type=int,
        default=None,
        metavar="N",
        help="stop after N chunks (checkpointed); continue later with --resume RUN_DIR",
    )
    out.add_argument(
        "--tensorboard",
        action="store_true",
        help="write TensorBoard scalars of the learning curves to RUN_DIR/tensorboard/ after "
        "every chunk (needs tensorboardX: pip install 'spacemarl[interop]')",
    )
    out.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_train.set_defaults(func=_cmd_train)


def _add_eval_render_parsers(sub: Any) -> None:
    p_eval = sub.add_parser(
        "eval", help="evaluate the policies saved in a run folder (any learner)"
    )
    p_eval.add_argument("run_dir", help="a run folder holding policies/*.json")
    p_eval.add_argument("--policy", default=None, help="only this policy name (default: all)")
    p_eval.add_argument(
        "--stochastic",
        action="store_true",
        help="the learner's stochastic policy (default: greedy)",
    )
    p_eval.add_argument(
        "--episodes", type=int, default=None, help="evaluation episodes (default: the run's)"
    )
    p_eval.add_argument(
        "--eval-seed", type=int, default=None, help="evaluation-key seed (default: the run's)"
    )
    p_eval.set_defaults(func=_cmd_eval)

    p_render = sub.add_parser("render", help="render an episode to GIF (ENV id or RUN folder)")
    p_render.add_argument("target", help="environment id (e.g. rover-v0) or a run folder")
    p_render.add_argument(
        "--preset", default=None, help="environment id only: its preset (default: its default)"
    )
    p_render.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="environment id only: an environment setting, repeatable",
    )
    p_render.add_argument(
        "--policy",
        default=None,
        help="heuristic | random for an environment id (default heuristic); for a run folder "
        "a policy name (default: the best seed of the best policy)",
    )
    p_render.add_argument("--out", default=None, help="output GIF path")
    p_render.add_argument(
        "--seed",
        type=int,
        default=0,
        help="episode: the key seed for an environment id, the evaluation episode for a run "
        "folder (default: 0)",
    )
    p_render.add_argument(
        "--steps", type=int, default=None, help="at most this many steps (default: the episode)"
    )
    p_render.set_defaults(func=_cmd_render)


def _default_learner() -> str:
    """``RunSpec``'s default learner (the first registered one where it is missing)."""
    from spacemarl.algos.api import registered_algorithms
    from spacemarl.pipeline import RunSpec

    default = str(RunSpec.algo)
    return default if default in registered_algorithms() else registered_algorithms()[0]


def _chosen_learner(argv: Sequence[str]) -> str:
    """The learner whose fields ``spacemarl train`` offers: ``--algo``, else the one of the run
    being resumed (``--resume RUN_DIR``), else the default."""
    from spacemarl.algos.api import registered_algorithms

    if not argv or argv[0] != "train":
        return _default_learner()
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--algo", default=None)
    pre.add_argument("--resume", default=None)
    known, _ = pre.parse_known_args(list(argv[1:]))
    algo = known.algo
    if algo is None and known.resume is not None:
        stored = Path(known.resume) / "spec.json"
        if stored.is_file():
            algo = json.loads(stored.read_text()).get("algo")
    algo = algo or _default_learner()
    if algo not in registered_algorithms():
        raise ValueError(
            f"--algo {algo!r} is not a registered learner; expected one of "
            f"{registered_algorithms()}"
        )
    return str(algo)


def build_parser(algo: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of the ``spacemarl`` command (``train`` offers ``algo``'s fields)."""
    parser = argparse.ArgumentParser(
        prog="spacemarl", description=(__doc__ or "").strip().splitlines()[0]
    )
    sub = parser.add_subparsers(dest="command", required=True)

    sub.add_parser("envs", help="list registered environments and presets").set_defaults(
        func=_cmd_envs
    )
    _add_train_parser(sub, algo or _default_learner())
    _add_eval_render_parsers(sub)

    p_rep = sub.add_parser("reproduce", help="run a reproduction and write its report folder")
    p_rep.add_argument("name", help="reproduction name, e.g. rover-rewards")
    p_rep.add_argument(
        "--size",
        default=None,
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
    p_rep.add_argument(
        "--resume",
        default=None,
        metavar="RUN_DIR",
        help="continue the run folder RUN_DIR (same reproduction and size): its finished cells "
        "are loaded, the rest run",
    )
    p_rep.add_argument(
        "--cells",
        action="append",
        default=None,
        metavar="PATTERN",
        help="run only the cells whose key matches PATTERN (fnmatch, e.g. 'direct-*-mappo'; "
        "repeatable); the report names the cells left out, --resume runs them later",
    )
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

    from spacemarl.export import add_export_command
    from spacemarl.site import add_report_command

    add_export_command(sub)
    add_report_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spacemarl`` command."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    try:
        algo = _chosen_learner(arguments)
    except ValueError as err:
        print(f"spacemarl train: error: {err}", file=sys.stderr)
        return 2
    parser = build_parser(algo)
    args = parser.parse_args(arguments)
    try:
        return int(args.func(args))
    except (
        ValueError,
        KeyError,
        TypeError,
        OverflowError,
        FileNotFoundError,
        FileExistsError,
        MemoryError,
        FloatingPointError,
    ) as err:
        print(f"spacemarl {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

"""spacemarl ``push-v0`` ``transport-like`` vs VMAS ``transport`` (+ BenchMARL MAPPO), side by side.

    .venv/bin/python benchmarks/push_vs_vmas.py     # both parts (~15 min, quiet machine)
    .venv/bin/python benchmarks/push_vs_vmas.py --no-train --batches 1,64   # a quick look

Run it niced on a shared machine (``nice -n 19``). It installs the anchor venv
(``benchmarks/install_anchors.sh``) if it is missing, then:

1. **Environment throughput**, for each batch size (default 1, 64, 1024, 8192), each side in a
   fresh process (the resident-set maximum never goes down): VMAS ``transport`` (4 agents, one
   package of mass 50, continuous actions) with uniform random actions, one warm-up rollout
   and the median of ``--repeats`` timed 100-step rollouts, run by this file's ``vmas-env``
   worker under the anchor venv's python; then spacemarl ``push-v0`` ``transport-like`` through
   ``spacemarl.bench.env.run_worker`` (a jitted ``lax.scan`` rollout of random actions, the same
   warm-up / median protocol). Each side is tried ``--rounds`` times, alternating, and the
   best try of each side is kept (the machine is shared); every try is in the JSON.
2. **Training** on the same frame budget (``--frames`` env-steps; a frame is one step of one
   environment, all agents at once, as BenchMARL counts it):

   - BenchMARL 1.5's MAPPO with its default configuration (``ExperimentConfig``,
     ``MappoConfig``, ``MlpConfig`` and the ``vmas/transport`` task from their YAML files:
     6 000 frames per iteration from 10 environments, 45 minibatches of 400, lr 5e-5, 2 × 256
     tanh MLPs, 100-step episodes) on VMAS ``transport``, in the ``benchmarl`` worker. Changed
     only what does not train: ``max_n_frames`` = the budget, evaluation every
     ``--eval-every`` frames on ``--eval-episodes`` deterministic episodes, no loggers, no
     rendering, no checkpoints.
   - spacemarl MAPPO (``mappo``, the config in :data:`OURS_CONFIG`) on ``push-v0``
     ``transport-like``, in the ``ours-train`` worker: the pipeline's ``RunSpec``, ``build`` and
     ``ChunkRunner`` (``jit(vmap(algo.run))``, one seed), the greedy policy evaluated by the
     pipeline's protocol (``evaluate_policies``) on fixed evaluation episodes after every
     chunk of about ``--eval-every`` frames.

   Both sides: training wall-clock counts collection and learning, not evaluation (nor, for
   spacemarl, the first call's compilation, reported apart as ``compile_s``); the delivery rate
   is the share of evaluation episodes in which the package reached the goal (VMAS: the
   package's ``on_goal`` flag in the last observation of the episode, cut at its first done;
   spacemarl: the episode's ``deliveries`` metric > 0); the time to the threshold is the
   training seconds (and frames) at the first evaluation with a delivery rate ≥
   :data:`THRESHOLD`. Peak memory: ``ru_maxrss`` of each worker process.

The physics differ: VMAS integrates momentum and collisions (the package has mass 50 and
keeps moving), ``push-v0`` is quasi-static (a target moves only while the summed push exceeds
its static friction, and stops at once). The tasks match in layout (4 robots, one package that
needs most of them, a goal region) and in what counts as success, not in dynamics. JSON into
``benchmarks/results/push_vs_vmas_<timestamp>.json``.

This file runs under two interpreters: the project's (the orchestrator and the ``ours-*``
workers) and the anchor venv's (the ``vmas-env`` and ``benchmarl`` workers, which import
neither spacemarl nor JAX).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
ANCHOR_PY = HERE / ".anchors" / "venv" / "bin" / "python"
INSTALL_SCRIPT = HERE / "install_anchors.sh"
ENV_ID = "push-v0"
PRESET = "transport-like"
THRESHOLD = 0.8  # the solved threshold: the package on the goal in ≥ 80 % of episodes
EVAL_SEED = 10_010  # spacemarl's fixed evaluation keys (never used for training)
VMAS_MAX_STEPS = 100  # BenchMARL's vmas/transport task: 100-step episodes
VMAS_ON_GOAL = 10  # index of the package's on_goal flag in a VMAS transport observation
# spacemarl MAPPO on transport-like: the learner's defaults except the batch of environments
# (64 instead of 16: the CPU runs 64 environments per step at nearly the cost of 16) and one
# update per 50-step rollout of them (3 200 frames per update)
OURS_CONFIG: dict[str, Any] = {"num_envs": 64, "rollout_length": 50}


def _peak_rss_mb() -> float:
    """Peak resident set of this process (``ru_maxrss``) in MB."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024 * 1024) if sys.platform == "darwin" else rss / 1024


def _emit(result: dict[str, Any]) -> None:
    """Print a worker's result as the last line of its stdout (the orchestrator reads it)."""
    print(json.dumps(result), flush=True)


# -- anchor workers (anchor venv: torch, vmas, benchmarl; never spacemarl or jax) --------------
def vmas_env_worker(batch: int, steps: int, repeats: int, seed: int) -> dict[str, Any]:
    """VMAS ``transport`` (4 agents, package mass 50) random-action throughput at ``batch``.

    One warm-up rollout of ``steps`` steps, then ``repeats`` timed rollouts, each after a reset
    outside the timed region; every step draws uniform random continuous actions for all
    environments (inside the timed loop) and calls ``env.step``. No horizon (``max_steps``
    None), as the throughput of the physics alone.

    Returns:
        ``env_steps_per_s`` (median), every repeat's rate, ``peak_rss_mb`` and versions.
    """
    import torch
    import vmas

    torch.set_num_threads(os.cpu_count() or 1)
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        env = vmas.make_env(
            scenario="transport",
            num_envs=batch,
            device="cpu",
            continuous_actions=True,
            max_steps=None,
            seed=seed,
            n_agents=4,
        )
        bounds = []
        for space in env.action_space.spaces:
            low = torch.as_tensor(space.low, dtype=torch.float32)
            high = torch.as_tensor(space.high, dtype=torch.float32)
            bounds.append((low, high - low))

        def rollout() -> float:
            env.reset()
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(
                    [lo + sp * torch.rand((batch, lo.shape[0]), generator=gen) for lo, sp in bounds]
                )
            return time.perf_counter() - t0

        rollout()  # warm-up
        seconds = [rollout() for _ in range(repeats)]
    rates = [batch * steps / s for s in seconds]
    return {
        "anchor": "vmas",
        "scenario": "transport",
        "vmas_version": importlib.metadata.version("vmas"),
        "torch_version": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "batch": batch,
        "num_agents": 4,
        "steps": steps,
        "env_steps_per_s": statistics.median(rates),
        "agent_steps_per_s": 4 * statistics.median(rates),
        "all_env_steps_per_s": rates,
        "peak_rss_mb": _peak_rss_mb(),
    }


def _vmas_episode_outcomes(rollouts: list[Any]) -> tuple[list[bool], list[float]]:
    """``(delivered, return)`` of each BenchMARL evaluation episode, cut at its first done.

    ``rollouts`` holds one TensorDict per evaluation environment, ``(T, …)``; an episode is
    delivered when the package's ``on_goal`` flag is set in its last next-observation; its
    return is the mean over agents of the summed reward (transport's reward is shared).
    """
    delivered, returns = [], []
    for r in rollouts:
        done = r.get(("next", "done")).reshape(r.batch_size[0], -1).any(-1)
        first = done.nonzero()
        if first.numel():
            r = r[: int(first[0, 0]) + 1]
        obs = r.get(("next", "agents", "observation"))  # (T, agents, obs)
        delivered.append(bool(obs[-1, :, VMAS_ON_GOAL].max() > 0.5))
        reward = r.get(("next", "agents", "reward"))  # (T, agents, 1)
        returns.append(float(reward.sum(0).mean()))
    return delivered, returns


def _record_callback(base: type) -> type:
    """The BenchMARL callback recording every evaluation (``base``: BenchMARL's ``Callback``).

    Built at run time (BenchMARL is importable only in the anchor venv) and bound as a module
    global, because BenchMARL pickles its callbacks by qualified name.
    """

    class _Record(base):
        def __init__(self) -> None:
            super().__init__()
            self.evaluations: list[dict[str, Any]] = []
            self.clock = {"start": 0.0, "eval_s": 0.0, "eval_start": 0.0}

        def on_evaluation_end(self, rollouts: list[Any]) -> None:
            delivered, returns = _vmas_episode_outcomes(list(rollouts))
            # training seconds up to this evaluation's start, the earlier evaluations excluded
            trained = self.clock["eval_start"] - self.clock["start"] - self.clock["eval_s"]
            self.evaluations.append(
                {
                    "frames": int(self.experiment.total_frames),
                    "train_s": trained,
                    "delivery_rate": sum(delivered) / len(delivered),
                    "return": sum(returns) / len(returns),
                    "episodes": len(delivered),
                }
            )

    _Record.__qualname__ = _Record.__name__ = "_Record"
    globals()["_Record"] = _Record
    return _Record


def benchmarl_worker(
    frames: int, eval_every: int, eval_episodes: int, seed: int, folder: str
) -> dict[str, Any]:
    """BenchMARL MAPPO (default config) on VMAS ``transport`` for ``frames`` frames.

    Returns:
        ``frames``, ``train_s`` (collection + learning, evaluation excluded), ``setup_s``,
        ``env_steps_per_s`` (= frames / train_s), ``evaluations`` (frames, train seconds,
        delivery rate, mean return at each evaluation), ``final`` (the last evaluation),
        ``time_to_threshold`` (or None), ``peak_rss_mb``, the config and versions.
    """
    import torch
    from benchmarl.algorithms import MappoConfig
    from benchmarl.environments import VmasTask
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.experiment.callback import Callback
    from benchmarl.models.mlp import MlpConfig

    config = ExperimentConfig.get_from_yaml()
    per_batch = config.on_policy_collected_frames_per_batch
    if frames % per_batch or eval_every % per_batch:
        raise SystemExit(
            f"benchmarl: --frames {frames} and --eval-every {eval_every} must be multiples of "
            f"BenchMARL's {per_batch} frames per iteration"
        )
    # what does not train: the budget, evaluation, no loggers / rendering / checkpoints
    config.max_n_frames = frames
    config.evaluation_interval = eval_every
    config.evaluation_episodes = eval_episodes
    config.loggers = []
    config.create_json = True  # BenchMARL evaluates only with a logger or its JSON on
    config.render = False
    config.checkpoint_interval = 0
    config.checkpoint_at_end = False
    config.save_folder = folder
    task = VmasTask.TRANSPORT.get_from_yaml()

    record = _record_callback(Callback)()
    evaluations: list[dict[str, Any]] = record.evaluations
    clock = record.clock

    t0 = time.perf_counter()
    experiment = Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=seed,
        config=config,
        callbacks=[record],
    )
    setup_s = time.perf_counter() - t0
    inner = experiment._evaluation_loop

    def timed_evaluation() -> None:
        e0 = time.perf_counter()
        clock["eval_start"] = e0
        inner()  # the callback runs inside and reads eval_start
        clock["eval_s"] += time.perf_counter() - e0

    experiment._evaluation_loop = timed_evaluation
    clock["start"] = time.perf_counter()
    experiment.run()
    total = time.perf_counter() - clock["start"]
    train_s = total - clock["eval_s"]
    # BenchMARL evaluates after the first iteration and every eval_every frames; the budget's
    # last iteration is evaluated when frames is a multiple of eval_every
    reached = [e for e in evaluations if e["delivery_rate"] >= THRESHOLD]
    return {
        "side": "benchmarl",
        "benchmarl_version": importlib.metadata.version("benchmarl"),
        "torchrl_version": importlib.metadata.version("torchrl"),
        "vmas_version": importlib.metadata.version("vmas"),
        "torch_version": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "task": "vmas/transport",
        "task_config": dict(task.config),
        "frames": int(experiment.total_frames),
        "setup_s": setup_s,
        "train_s": train_s,
        "eval_s": clock["eval_s"],
        "env_steps_per_s": experiment.total_frames / train_s,
        "evaluations": evaluations,
        "final": evaluations[-1] if evaluations else None,
        "time_to_threshold": reached[0] if reached else None,
        "peak_rss_mb": _peak_rss_mb(),
        "config": {
            "frames_per_iteration": per_batch,
            "n_envs": config.on_policy_n_envs_per_worker,
            "minibatch_iters": config.on_policy_n_minibatch_iters,
            "minibatch_size": config.on_policy_minibatch_size,
            "lr": config.lr,
        },
    }


# -- spacemarl workers (the project's python) -------------------------------------------------
def ours_train_worker(
    frames: int, eval_every: int, eval_episodes: int, seed: int, config: dict[str, Any]
) -> dict[str, Any]:
    """spacemarl MAPPO on ``push-v0`` ``transport-like`` for about ``frames`` env-steps.

    The budget is rounded up to whole updates of ``num_envs × rollout_length`` frames and
    evaluated every ``chunk`` updates (``eval_every`` frames rounded up to whole updates).

    Returns:
        The same fields as :func:`benchmarl_worker` (``train_s`` excludes evaluation and the
        first chunk's compilation, ``compile_s``), plus the spec.
    """
    import jax
    import numpy as np

    from spacemarl.bench.common import machine_header
    from spacemarl.pipeline.evaluate import evaluate_policies
    from spacemarl.pipeline.spec import RunSpec, build
    from spacemarl.pipeline.train import ChunkRunner, init_states

    per_update = int(config["num_envs"]) * int(config["rollout_length"])
    updates = -(-frames // per_update)
    chunk = max(1, -(-eval_every // per_update))
    spec = RunSpec(
        env_id=ENV_ID,
        algo="mappo",
        preset=PRESET,
        config={**config, "total_updates": updates},
        seeds=1,
        updates=updates,
        chunk=chunk,
        seed=seed,
        eval_episodes=eval_episodes,
        eval_seed=EVAL_SEED,
    )
    t0 = time.perf_counter()
    _env, params, algo = build(spec)
    state = jax.block_until_ready(init_states(spec, algo, params))
    runner = ChunkRunner(algo)
    setup_s = time.perf_counter() - t0

    def evaluate(s: Any) -> tuple[float, float]:
        ev = evaluate_policies(
            algo,
            params,
            jax.vmap(algo.policy_params)(s),
            eval_seed=EVAL_SEED,
            episodes=eval_episodes,
        )
        deliveries = np.asarray(ev.info.deliveries)[0]  # (episodes,)
        return float(np.mean(deliveries > 0)), float(np.mean(ev.returns[0]))

    # compile the chunk (and the evaluation) outside the training clock: a copy runs once
    c0 = time.perf_counter()
    warm, _ = runner(state, min(chunk, updates))
    jax.block_until_ready(warm)
    evaluate(warm)
    compile_s = time.perf_counter() - c0
    del warm

    evaluations: list[dict[str, Any]] = []
    train_s, eval_s, done = 0.0, 0.0, 0
    while done < updates:
        n = min(chunk, updates - done)
        t = time.perf_counter()
        state, _metrics = runner(state, n)
        jax.block_until_ready(state)
        train_s += time.perf_counter() - t
        done += n
        e = time.perf_counter()
        rate, ret = evaluate(state)
        eval_s += time.perf_counter() - e
        evaluations.append(
            {
                "frames": done * per_update,
                "train_s": train_s,
                "delivery_rate": rate,
                "return": ret,
                "episodes": eval_episodes,
            }
        )
    reached = [e for e in evaluations if e["delivery_rate"] >= THRESHOLD]
    return {
        "side": "spacemarl",
        "machine": machine_header(),
        "task": f"{ENV_ID}/{PRESET}",
        "spec": spec.to_json(),
        "frames": updates * per_update,
        "setup_s": setup_s,
        "compile_s": compile_s,
        "train_s": train_s,
        "eval_s": eval_s,
        "env_steps_per_s": updates * per_update / train_s,
        "evaluations": evaluations,
        "final": evaluations[-1],
        "time_to_threshold": reached[0] if reached else None,
        "peak_rss_mb": _peak_rss_mb(),
        "config": dict(config),
    }


# -- orchestration (the project's python) ------------------------------------------------------
def _run_json(cmd: list[str], timeout: float | None) -> dict[str, Any]:
    """Run a worker command and parse the JSON of its last stdout line (or an error row)."""
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout} s"}
    for line in reversed(proc.stdout.strip().splitlines()):
        if line.startswith("{"):
            out: dict[str, Any] = json.loads(line)
            return out
    tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-4:])
    return {"error": f"exit {proc.returncode}: {tail}"}


def _worker_cmd(python: Path | str, mode: str, **kwargs: Any) -> list[str]:
    return [str(python), str(Path(__file__).resolve()), "--worker", mode, json.dumps(kwargs)]


def _with_load(row: dict[str, Any]) -> dict[str, Any]:
    return {**row, "load_after": [round(x, 2) for x in os.getloadavg()]}


def _best(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if "error" not in r]
    return max(ok, key=lambda r: r["env_steps_per_s"]) if ok else rows[-1]


def env_table(rows: list[dict[str, Any]]) -> str:
    """Markdown: batch, both sides' env-steps/s, the ratio, both peak RSS."""
    from spacemarl.bench.common import format_rate

    lines = [
        "| batch | push transport-like env-steps/s | VMAS transport env-steps/s | ratio "
        "| spacemarl peak RSS MB | VMAS peak RSS MB |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for row in rows:
        ours, theirs = row["spacemarl"], row["vmas"]
        a = None if "error" in ours else ours["env_steps_per_s"]
        b = None if "error" in theirs else theirs["env_steps_per_s"]
        ratio = f"{a / b:.1f}×" if a and b else "-"
        rss_a = "-" if "error" in ours else f"{ours['peak_rss_mb']:.0f}"
        rss_b = "-" if "error" in theirs else f"{theirs['peak_rss_mb']:.0f}"
        rates = f"{format_rate(a)} | {format_rate(b)}"
        lines.append(f"| {row['batch']} | {rates} | {ratio} | {rss_a} | {rss_b} |")
    return "\n".join(lines)


def _threshold_text(side: dict[str, Any]) -> str:
    hit = side.get("time_to_threshold")
    if not hit:
        return "not reached"
    return f"{hit['train_s']:.1f} s ({hit['frames']} frames)"


def train_table(ours: dict[str, Any], theirs: dict[str, Any]) -> str:
    """Markdown: each side's frames, training throughput, delivery rate, return, time to the
    threshold and peak RSS, and the throughput ratio."""
    lines = [
        "| side | frames | train s | env-steps/s | delivery rate | return | "
        f"time to {THRESHOLD:.0%} delivered | peak RSS MB |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, side in (
        ("spacemarl MAPPO, push transport-like", ours),
        ("BenchMARL MAPPO, VMAS transport", theirs),
    ):
        if "error" in side:
            lines.append(f"| {name} | failed: {side['error'][:80]} | | | | | | |")
            continue
        final = side["final"]
        lines.append(
            f"| {name} | {side['frames']} | {side['train_s']:.1f} | {side['env_steps_per_s']:.0f} "
            f"| {final['delivery_rate']:.2f} ({final['episodes']} ep.) | {final['return']:.2f} "
            f"| {_threshold_text(side)} | {side['peak_rss_mb']:.0f} |"
        )
    if "error" not in ours and "error" not in theirs:
        lines.append("")
        lines.append(
            f"Training throughput ratio: {ours['env_steps_per_s'] / theirs['env_steps_per_s']:.0f}×"
        )
    return "\n".join(lines)


def ensure_anchor_venv() -> None:
    """Run ``install_anchors.sh`` (VMAS and BenchMARL) unless both are installed."""
    subprocess.run(["bash", str(INSTALL_SCRIPT)], check=True, stdout=subprocess.DEVNULL)


def main(argv: list[str] | None = None) -> int:
    """Run both parts (or the part asked for), print the tables and save the JSON."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    p.add_argument("payload", nargs="?", default=None, help=argparse.SUPPRESS)
    p.add_argument("--batches", default="1,64,1024,8192")
    p.add_argument("--steps", type=int, default=100, help="steps per timed rollout")
    p.add_argument("--repeats", type=int, default=3, help="timed rollouts (median)")
    p.add_argument("--rounds", type=int, default=2, help="alternating tries per side and batch")
    p.add_argument("--frames", type=int, default=60_000, help="training budget, both sides")
    p.add_argument("--eval-every", type=int, default=12_000, help="frames between evaluations")
    p.add_argument("--eval-episodes", type=int, default=100, help="episodes per evaluation")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-env", action="store_true", help="skip the throughput part")
    p.add_argument("--no-train", action="store_true", help="skip the training part")
    p.add_argument("--no-benchmarl", action="store_true", help="train the spacemarl side only")
    p.add_argument("--timeout", type=float, default=1800.0, help="seconds per worker")
    p.add_argument("--results", default=str(HERE / "results"))
    args = p.parse_args(argv)

    if args.worker is not None:
        kwargs = json.loads(args.payload or "{}")
        workers: dict[str, Callable[..., dict[str, Any]]] = {
            "vmas-env": vmas_env_worker,
            "benchmarl": benchmarl_worker,
            "ours-train": ours_train_worker,
        }
        if args.worker not in workers:
            raise SystemExit(f"--worker {args.worker!r}: expected one of {sorted(workers)}")
        _emit(workers[args.worker](**kwargs))
        return 0

    sys.path.insert(0, str(ROOT / "src"))
    from spacemarl.bench.common import format_machine, machine_header, save_result
    from spacemarl.bench.env import run_worker

    machine = machine_header()
    print(f"machine: {format_machine(machine)}", flush=True)
    ensure_anchor_venv()
    timeout = args.timeout if args.timeout > 0 else None
    report: dict[str, Any] = {
        "kind": "spacemarl.push_vs_vmas",
        "machine": machine,
        "physics_note": (
            "VMAS integrates momentum and collisions; push-v0 is quasi-static (a target moves "
            "only while the summed push exceeds its static friction). Same layout and success "
            "criterion, different dynamics."
        ),
        "env": [],
        "train": None,
    }
    if not args.no_env:
        for batch in (int(b) for b in args.batches.split(",")):
            tries: dict[str, list[dict[str, Any]]] = {"spacemarl": [], "vmas": []}
            for _ in range(args.rounds):
                cmd = _worker_cmd(
                    ANCHOR_PY,
                    "vmas-env",
                    batch=batch,
                    steps=args.steps,
                    repeats=args.repeats,
                    seed=args.seed,
                )
                tries["vmas"].append(_with_load(_run_json(cmd, timeout)))
                spec = {
                    "env_id": ENV_ID,
                    "preset": PRESET,
                    "batch": batch,
                    "steps": args.steps,
                    "repeats": args.repeats,
                    "seed": args.seed,
                }
                tries["spacemarl"].append(_with_load(run_worker(spec, timeout=timeout)))
            row = {
                "batch": batch,
                "spacemarl": _best(tries["spacemarl"]),
                "vmas": _best(tries["vmas"]),
                "tries": tries,
            }
            report["env"].append(row)
            print(env_table([row]).splitlines()[-1], flush=True)
    if not args.no_train:
        common = {
            "frames": args.frames,
            "eval_every": args.eval_every,
            "eval_episodes": args.eval_episodes,
            "seed": args.seed,
        }
        ours = _with_load(
            _run_json(
                _worker_cmd(sys.executable, "ours-train", **common, config=OURS_CONFIG), timeout
            )
        )
        print(f"spacemarl trained: {ours.get('error') or _threshold_text(ours)}", flush=True)
        theirs: dict[str, Any] = {"error": "not run (--no-benchmarl)"}
        if not args.no_benchmarl:
            with tempfile.TemporaryDirectory() as tmp:
                theirs = _with_load(
                    _run_json(_worker_cmd(ANCHOR_PY, "benchmarl", **common, folder=tmp), timeout)
                )
            print(
                f"BenchMARL trained: {theirs.get('error') or _threshold_text(theirs)}", flush=True
            )
        report["train"] = {"spacemarl": ours, "benchmarl": theirs, "frames": args.frames}
    report["machine_after"] = {"load_average": [round(x, 2) for x in os.getloadavg()]}
    print(f"\nmachine: {format_machine(machine)}")
    if report["env"]:
        print(
            f"\nenvironment throughput, random actions, {args.steps}-step rollouts, median of "
            f"{args.repeats}, best of {args.rounds} fresh-process tries per side:\n"
        )
        print(env_table(report["env"]))
    if report["train"]:
        print(
            f"\ntraining, {args.frames} frames each, evaluation every {args.eval_every} frames "
            f"on {args.eval_episodes} episodes (the physics differ: see the docstring):\n"
        )
        print(train_table(report["train"]["spacemarl"], report["train"]["benchmarl"]))
    path = save_result(report, args.results, name="push_vs_vmas")
    print(f"\nsaved: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

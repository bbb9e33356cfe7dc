"""Reproduction ``rover-rewards`` (seed 000, Fig. 11 at full observability): CCEA with G, P, D.

The document reports final system performance D > T(G) > P at full observability, and (for the
papers it builds on) D beating G by up to 400 %. This module trains CCEA teams with each reward
on the same seeds, evaluates every champion team on the same fixed evaluation keys, and writes
a report folder with learning curves, final-G figures, a GIF of the best team, the trained
policies and a claims table with paired-seed bootstrap intervals.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.algos.ccea import CCEAConfig
from spacemarl.algos.common.checkpoint import write_text_atomic
from spacemarl.analysis import plots
from spacemarl.analysis.provenance import provenance, provenance_markdown
from spacemarl.analysis.stats import bootstrap_ci, iqm, paired_difference, relative_improvement
from spacemarl.credit.structures import SHORT_NAMES
from spacemarl.envs.rover.render import render_episode
from spacemarl.experiments.training import (
    TrainResult,
    TrainSpec,
    evaluate_teams,
    record_team,
    save_policies,
    train,
)

NAME = "rover-rewards"
REWARDS: tuple[str, ...] = ("global", "local", "difference")


@dataclass(frozen=True)
class Size:
    """How big a run of this reproduction is."""

    seeds: int
    population: int
    generations: int
    chunk: int
    eval_episodes: int
    preset: str = "paper-fig4"
    overrides: dict[str, Any] = field(default_factory=dict)


SIZES: dict[str, Size] = {
    "smoke": Size(seeds=2, population=6, generations=4, chunk=2, eval_episodes=2),
    "quick": Size(seeds=8, population=20, generations=150, chunk=25, eval_episodes=4),
    "medium": Size(seeds=10, population=40, generations=600, chunk=50, eval_episodes=8),
    "full": Size(seeds=30, population=50, generations=3000, chunk=100, eval_episodes=16),
}


@dataclass
class Outcome:
    """What a run produced: final evaluation G per reward and seed, curves and the folder."""

    run_dir: Path
    finals: dict[str, np.ndarray]  # reward -> (seeds,)
    curves: dict[str, np.ndarray]  # reward -> (seeds, generations)
    claims: list[dict[str, Any]]


def specs_for(size: Size) -> dict[str, TrainSpec]:
    """The training cell of every reward; the same seeds and evaluation keys for each."""
    config = CCEAConfig(population_size=size.population, eval_episodes=size.eval_episodes)
    return {
        reward: TrainSpec(
            env_id="rover-v0",
            preset=size.preset,
            overrides={**size.overrides, "reward": reward},
            config=config,
            seeds=size.seeds,
            generations=size.generations,
            chunk=size.chunk,
            seed=0,
        )
        for reward in REWARDS
    }


def claims_table(finals: dict[str, np.ndarray], seed: int = 0) -> list[dict[str, Any]]:
    """The claims of the document against what was measured (paired by seed)."""
    rows = []
    for better, worse, document in (
        ("difference", "global", "D > T(G) at full observability (Fig. 11)"),
        ("global", "local", "T(G) > P at full observability (Fig. 11)"),
        ("difference", "local", "D > P at full observability (Fig. 11)"),
    ):
        diff = paired_difference(finals[better], finals[worse], seed=seed)
        rows.append(
            {
                "claim": f"{SHORT_NAMES[better]} > {SHORT_NAMES[worse]}",
                "document": document,
                "better_iqm": float(iqm(finals[better])),
                "worse_iqm": float(iqm(finals[worse])),
                "mean_difference": diff.mean,
                "ci_low": diff.low,
                "ci_high": diff.high,
                "relative_improvement_pct": relative_improvement(finals[better], finals[worse]),
                "holds": bool(diff.low > 0),
                "n_seeds": diff.n,
            }
        )
    return rows


def run(
    size_name: str = "quick",
    out_root: str | Path = "runs",
    *,
    progress: bool = True,
    command: list[str] | None = None,
    gif: bool = True,
) -> Outcome:
    """Run the reproduction at ``size_name`` and write ``<out_root>/rover-rewards/<timestamp>/``."""
    if size_name not in SIZES:
        raise ValueError(
            f"{NAME}: size = {size_name!r} is not allowed; expected one of {tuple(SIZES)}"
        )
    size = SIZES[size_name]
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(out_root) / NAME / stamp
    suffix = 1
    while run_dir.exists():
        run_dir = Path(out_root) / NAME / f"{stamp}-{suffix}"
        suffix += 1
    (run_dir / "results").mkdir(parents=True)
    info = provenance(command)
    specs = specs_for(size)
    config = {
        "name": NAME,
        "size": size_name,
        "settings": asdict(size),
        "cells": {r: s.to_json() for r, s in specs.items()},
        "provenance": info,
    }
    write_text_atomic(run_dir / "config.json", json.dumps(config, indent=2))

    results: dict[str, TrainResult] = {}
    finals: dict[str, np.ndarray] = {}
    curves: dict[str, np.ndarray] = {}
    started = time.perf_counter()
    for reward, spec in specs.items():
        result = train(spec, progress=progress, description=f"{NAME} {SHORT_NAMES[reward]}")
        results[reward] = result
        curves[reward] = np.asarray(result.metrics.champion_objective)
        finals[reward] = evaluate_teams(result.algo, result.params, result.champion_teams())
        save_policies(run_dir, reward, result)
    elapsed = time.perf_counter() - started

    _write_results(run_dir, finals, curves, results)
    figures = _figures(run_dir, finals, curves, size)
    if gif:
        best_reward = max(finals, key=lambda r: float(np.max(finals[r])))
        best_seed = int(np.argmax(finals[best_reward]))
        result = results[best_reward]
        states = record_team(result.algo, result.params, result.champion_teams()[best_seed])
        figures["best team"] = Path(
            render_episode(
                result.env, result.params, states, str(run_dir / "figures" / "best_team.gif")
            )
        )
    claims = claims_table(finals)
    write_text_atomic(run_dir / "results" / "claims.json", json.dumps(claims, indent=2))
    report = _report(info, size_name, size, finals, claims, figures, run_dir, elapsed)
    write_text_atomic(run_dir / "report.md", report)
    return Outcome(run_dir, finals, curves, claims)


def _write_results(
    run_dir: Path,
    finals: dict[str, np.ndarray],
    curves: dict[str, np.ndarray],
    results: dict[str, TrainResult],
) -> None:
    with (run_dir / "results" / "final.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["reward", "seed", "final_G"])
        for reward, values in finals.items():
            for seed, value in enumerate(values):
                writer.writerow([reward, seed, f"{value:.6f}"])
    with (run_dir / "results" / "curves.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["reward", "seed", "generation", "champion_G", "mean_team_G"])
        for reward, curve in curves.items():
            mean_team = np.asarray(results[reward].metrics.mean_objective)
            for seed in range(curve.shape[0]):
                for gen in range(curve.shape[1]):
                    writer.writerow(
                        [
                            reward,
                            seed,
                            gen + 1,
                            f"{curve[seed, gen]:.6f}",
                            f"{mean_team[seed, gen]:.6f}",
                        ]
                    )


def _figures(
    run_dir: Path, finals: dict[str, np.ndarray], curves: dict[str, np.ndarray], size: Size
) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    labelled_curves = {SHORT_NAMES[r]: c for r, c in curves.items()}
    labelled_finals = {SHORT_NAMES[r]: f for r, f in finals.items()}
    generations = np.arange(1, size.generations + 1)
    return {
        "learning curves": plots.learning_curves(
            labelled_curves,
            generations,
            fig_dir / "learning_curves.png",
            title=f"CCEA on {size.preset}: champion team G (IQM, 95 % CI over seeds)",
            xlabel="generation",
            ylabel="system objective G",
        ),
        "final G": plots.final_bars(
            labelled_finals,
            fig_dir / "final_G.png",
            title="final G on the fixed evaluation episodes",
            ylabel="system objective G",
        ),
    }


def _report(
    info: dict[str, Any],
    size_name: str,
    size: Size,
    finals: dict[str, np.ndarray],
    claims: list[dict[str, Any]],
    figures: dict[str, Path],
    run_dir: Path,
    elapsed: float,
) -> str:
    lines = [f"# {NAME} — CCEA with G, P and D on the rover domain ({size_name})", ""]
    lines.append(provenance_markdown(info))
    lines += [
        "## Setting",
        "",
        f"- preset `{size.preset}` {size.overrides or ''}; {size.seeds} seeds (the same for every "
        f"reward), population {size.population} per rover, {size.generations} generations",
        f"- evaluation: the champion team (each population's best network), greedy, on "
        f"{size.eval_episodes} fixed evaluation episodes shared by every method",
        f"- wall-clock for training all cells: {elapsed:.1f} s",
        "",
        "## Final system objective G",
        "",
        "| reward | IQM | 95 % CI of the IQM | mean | seeds |",
        "| --- | --- | --- | --- | --- |",
    ]
    for reward, values in finals.items():
        low, high = bootstrap_ci(values)
        lines.append(
            f"| {SHORT_NAMES[reward]} | {iqm(values):.3f} | "
            f"[{float(low):.3f}, {float(high):.3f}] | "
            f"{np.mean(values):.3f} | {len(values)} |"
        )
    lines += [
        "",
        "## Claims: the document reports / we measured",
        "",
        "| claim | the document reports | we measured (IQM) | paired difference (mean, 95 % CI) "
        "| relative | holds |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for row in claims:
        lines.append(
            f"| {row['claim']} | {row['document']} "
            f"| {row['better_iqm']:.3f} vs {row['worse_iqm']:.3f} "
            f"| {row['mean_difference']:+.3f} [{row['ci_low']:+.3f}, {row['ci_high']:+.3f}] "
            f"| {row['relative_improvement_pct']:+.1f} % | {'yes' if row['holds'] else 'no'} |"
        )
    lines += [
        "",
        "A claim holds when the 95 % bootstrap interval of the seed-paired difference "
        "lies above 0.",
        "The papers behind seed 000 report D beating G by up to 400 % with larger teams and "
        "restricted communication; this run's relative figure is in the table above.",
        "",
        "## Figures",
        "",
    ]
    for title, path in figures.items():
        lines.append(f"![{title}]({path.relative_to(run_dir).as_posix()})")
        lines.append("")
    lines += [
        "## Files",
        "",
        "- `config.json` — settings of every cell and the provenance",
        "- `results/final.csv`, `results/curves.csv`, `results/claims.json` — raw results",
        "- `policies/<reward>.msgpack` + `.json` — the champion teams of every seed "
        "(`spacemarl eval`, `spacemarl render`)",
        "",
    ]
    return "\n".join(lines)

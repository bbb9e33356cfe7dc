"""Reproduction ``rover-rewards`` (seed 000, Fig. 11 at full observability): CCEA with G, P, D.

The document reports final system performance D > T(G) > P at full observability, and (for the
papers it builds on) D beating G by up to 400 %. This module trains CCEA teams with each reward
on the same seeds, evaluates every champion team on the same fixed evaluation keys, and writes
a report folder with learning curves, final-G figures, a GIF of the best team, the trained
policies and a claims table with paired-seed bootstrap intervals — for two settings: the
document's Fig. 4 layout (``paper-fig4``) and the ``random`` preset, where POIs of values 1–10
are redrawn every episode and rovers that start together compete for the same POIs (the
congestion in which a local reward misleads).
"""

from __future__ import annotations

import csv
import io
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
CLAIMS: tuple[tuple[str, str, str], ...] = (
    ("difference", "global", "D > T(G) at full observability (Fig. 11)"),
    ("global", "local", "T(G) > P at full observability (Fig. 11)"),
    ("difference", "local", "D > P at full observability (Fig. 11)"),
)


@dataclass(frozen=True)
class Size:
    """How big a run of this reproduction is."""

    seeds: int
    population: int
    generations: int
    chunk: int
    eval_episodes: int
    presets: tuple[str, ...] = ("paper-fig4", "random")
    overrides: dict[str, Any] = field(default_factory=dict)


SIZES: dict[str, Size] = {
    "smoke": Size(seeds=2, population=6, generations=4, chunk=2, eval_episodes=2),
    "quick": Size(seeds=8, population=20, generations=150, chunk=25, eval_episodes=4),
    "medium": Size(seeds=10, population=40, generations=600, chunk=50, eval_episodes=8),
    "full": Size(seeds=30, population=50, generations=3000, chunk=100, eval_episodes=16),
}


@dataclass
class Outcome:
    """What a run produced: final evaluation G and curves per preset and reward, the claims."""

    run_dir: Path
    finals: dict[str, dict[str, np.ndarray]]  # preset -> reward -> (seeds,)
    curves: dict[str, dict[str, np.ndarray]]  # preset -> reward -> (seeds, generations)
    claims: list[dict[str, Any]]  # one row per preset and claim


def specs_for(size: Size, preset: str) -> dict[str, TrainSpec]:
    """The training cell of every reward on ``preset``; the same seeds and evaluation keys."""
    config = CCEAConfig(population_size=size.population, eval_episodes=size.eval_episodes)
    return {
        reward: TrainSpec(
            env_id="rover-v0",
            preset=preset,
            overrides={**size.overrides, "reward": reward},
            config=config,
            seeds=size.seeds,
            generations=size.generations,
            chunk=size.chunk,
            seed=0,
        )
        for reward in REWARDS
    }


def claims_table(finals: dict[str, np.ndarray], preset: str, seed: int = 0) -> list[dict[str, Any]]:
    """The document's claims against what was measured on ``preset`` (paired by seed)."""
    rows = []
    for better, worse, document in CLAIMS:
        diff = paired_difference(finals[better], finals[worse], seed=seed)
        rows.append(
            {
                "preset": preset,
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


def _new_run_dir(out_root: str | Path) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(out_root) / NAME / stamp
    suffix = 1
    while run_dir.exists():
        run_dir = Path(out_root) / NAME / f"{stamp}-{suffix}"
        suffix += 1
    (run_dir / "results").mkdir(parents=True)
    return run_dir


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
    run_dir = _new_run_dir(out_root)
    info = provenance(command)
    cells = {preset: specs_for(size, preset) for preset in size.presets}
    config = {
        "name": NAME,
        "size": size_name,
        "settings": asdict(size),
        "cells": {p: {r: s.to_json() for r, s in specs.items()} for p, specs in cells.items()},
        "provenance": info,
    }
    write_text_atomic(run_dir / "config.json", json.dumps(config, indent=2))

    finals: dict[str, dict[str, np.ndarray]] = {}
    curves: dict[str, dict[str, np.ndarray]] = {}
    figures: dict[str, Path] = {}
    claims: list[dict[str, Any]] = []
    best: tuple[float, TrainResult | None, int] = (-np.inf, None, 0)
    started = time.perf_counter()
    for preset, specs in cells.items():
        finals[preset], curves[preset] = {}, {}
        mean_team: dict[str, np.ndarray] = {}
        for reward, spec in specs.items():
            label = f"{NAME} {preset} {SHORT_NAMES[reward]}"
            result = train(spec, progress=progress, description=label)
            curves[preset][reward] = np.asarray(result.metrics.champion_objective)
            mean_team[reward] = np.asarray(result.metrics.mean_objective)
            final = evaluate_teams(result.algo, result.params, result.champion_teams())
            finals[preset][reward] = final
            save_policies(run_dir, f"{preset}-{reward}", result)
            if float(final.max()) > best[0]:
                best = (float(final.max()), result, int(np.argmax(final)))
        _write_results(run_dir, preset, finals[preset], curves[preset], mean_team)
        figures.update(_figures(run_dir, preset, finals[preset], curves[preset], size))
        claims += claims_table(finals[preset], preset)
    elapsed = time.perf_counter() - started

    _, best_result, best_seed = best
    if gif and best_result is not None:
        team = best_result.champion_teams()[best_seed]
        states = record_team(best_result.algo, best_result.params, team)
        path = run_dir / "figures" / "best_team.gif"
        figures["best team"] = Path(
            render_episode(best_result.env, best_result.params, states, str(path))
        )
    write_text_atomic(run_dir / "results" / "claims.json", json.dumps(claims, indent=2))
    report = _report(info, size_name, size, finals, claims, figures, run_dir, elapsed)
    write_text_atomic(run_dir / "report.md", report)
    return Outcome(run_dir, finals, curves, claims)


def _write_results(
    run_dir: Path,
    preset: str,
    finals: dict[str, np.ndarray],
    curves: dict[str, np.ndarray],
    mean_team: dict[str, np.ndarray],
) -> None:
    final_csv = io.StringIO()
    writer = csv.writer(final_csv)
    writer.writerow(["preset", "reward", "seed", "final_G"])
    for reward, values in finals.items():
        for seed, value in enumerate(values):
            writer.writerow([preset, reward, seed, f"{value:.6f}"])
    write_text_atomic(run_dir / "results" / f"final_{preset}.csv", final_csv.getvalue())
    curves_csv = io.StringIO()
    writer = csv.writer(curves_csv)
    writer.writerow(["preset", "reward", "seed", "generation", "champion_G", "mean_team_G"])
    for reward, curve in curves.items():
        for seed in range(curve.shape[0]):
            for gen in range(curve.shape[1]):
                champion, team = curve[seed, gen], mean_team[reward][seed, gen]
                writer.writerow([preset, reward, seed, gen + 1, f"{champion:.6f}", f"{team:.6f}"])
    write_text_atomic(run_dir / "results" / f"curves_{preset}.csv", curves_csv.getvalue())


def _figures(
    run_dir: Path,
    preset: str,
    finals: dict[str, np.ndarray],
    curves: dict[str, np.ndarray],
    size: Size,
) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    generations = np.arange(1, size.generations + 1)
    return {
        f"learning curves, {preset}": plots.learning_curves(
            {SHORT_NAMES[r]: c for r, c in curves.items()},
            generations,
            fig_dir / f"learning_curves_{preset}.png",
            title=f"CCEA on {preset}: champion team G (IQM, 95 % CI over seeds)",
            xlabel="generation",
            ylabel="system objective G",
        ),
        f"final G, {preset}": plots.final_bars(
            {SHORT_NAMES[r]: f for r, f in finals.items()},
            fig_dir / f"final_G_{preset}.png",
            title=f"{preset}: final G on the fixed evaluation episodes",
            ylabel="system objective G",
        ),
    }


def _report(
    info: dict[str, Any],
    size_name: str,
    size: Size,
    finals: dict[str, dict[str, np.ndarray]],
    claims: list[dict[str, Any]],
    figures: dict[str, Path],
    run_dir: Path,
    elapsed: float,
) -> str:
    presets = ", ".join(f"`{p}`" for p in size.presets)
    lines = [f"# {NAME} — CCEA with G, P and D on the rover domain ({size_name})", ""]
    lines.append(provenance_markdown(info))
    lines += [
        "## Setting",
        "",
        f"- presets {presets} {size.overrides or ''}; {size.seeds} seeds (the same for every "
        f"reward), population {size.population} per rover, {size.generations} generations",
        "- `paper-fig4` is the document's Fig. 4 layout; `random` redraws POIs of value 1–10 "
        "every episode, so rovers that start together compete for the same POIs (congestion)",
        f"- evaluation: the champion team (each population's best network), greedy, on "
        f"{size.eval_episodes} fixed evaluation episodes shared by every method",
        f"- wall-clock for training all cells: {elapsed:.1f} s",
        "",
        "## Final system objective G",
        "",
        "| preset | reward | IQM | 95 % CI of the IQM | mean | seeds |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for preset, by_reward in finals.items():
        for reward, values in by_reward.items():
            low, high = bootstrap_ci(values)
            lines.append(
                f"| {preset} | {SHORT_NAMES[reward]} | {iqm(values):.3f} | "
                f"[{float(low):.3f}, {float(high):.3f}] | {np.mean(values):.3f} | {len(values)} |"
            )
    lines += [
        "",
        "## Claims: the document reports / we measured",
        "",
        "| preset | claim | the document reports | we measured (IQM) "
        "| paired difference (mean, 95 % CI) | relative | holds |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in claims:
        lines.append(
            f"| {row['preset']} | {row['claim']} | {row['document']} "
            f"| {row['better_iqm']:.3f} vs {row['worse_iqm']:.3f} "
            f"| {row['mean_difference']:+.3f} [{row['ci_low']:+.3f}, {row['ci_high']:+.3f}] "
            f"| {row['relative_improvement_pct']:+.1f} % | {'yes' if row['holds'] else 'no'} |"
        )
    lines += [
        "",
        "A claim holds when the 95 % bootstrap interval of the seed-paired difference "
        "lies above 0. The papers behind seed 000 report D beating G by up to 400 % with larger "
        "teams and restricted communication; this run's relative figures are in the table.",
        "",
        "## Figures",
        "",
    ]
    for title, path in figures.items():
        lines += [f"![{title}]({path.relative_to(run_dir).as_posix()})", ""]
    lines += [
        "## Files",
        "",
        "- `config.json` — settings of every cell and the provenance",
        "- `results/final_<preset>.csv`, `results/curves_<preset>.csv`, `results/claims.json`",
        "- `policies/<preset>-<reward>.msgpack` + `.json` — the champion teams of every seed "
        "(`spacemarl eval`, `spacemarl render`)",
        "",
    ]
    return "\n".join(lines)

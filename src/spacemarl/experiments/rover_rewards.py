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

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.algos.ccea import CCEAConfig
from spacemarl.analysis import plots
from spacemarl.analysis.provenance import provenance_markdown
from spacemarl.analysis.report import paired_claim, write_csv
from spacemarl.analysis.stats import bootstrap_ci, iqm
from spacemarl.credit.structures import SHORT_NAMES
from spacemarl.envs.rover.render import render_episode
from spacemarl.experiments.cells import training_cell
from spacemarl.experiments.rover_sweeps import analyse_radius, analyse_team, cell_key, sweep_cells
from spacemarl.experiments.runs import begin_run
from spacemarl.experiments.training import TrainSpec, load_policies, record_team
from spacemarl.runner import Cell, run_grid
from spacemarl.storage import write_text_atomic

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
    radii: tuple[float, ...] = ()  # communication radii of the sweep (inf: full observability)
    radius_preset: str = "paper-fig4"
    team_sizes: tuple[int, ...] = ()  # rovers per team of the team-size sweep
    team_preset: str = "random"


INF = float("inf")
SIZES: dict[str, Size] = {
    "smoke": Size(
        seeds=2,
        population=6,
        generations=4,
        chunk=2,
        eval_episodes=2,
        radii=(2.0, INF),
        team_sizes=(2, 8),
    ),
    "quick": Size(seeds=8, population=20, generations=150, chunk=25, eval_episodes=4),
    "medium": Size(
        seeds=10,
        population=20,
        generations=150,
        chunk=25,
        eval_episodes=4,
        radii=(1.0, 4.0, INF),
        team_sizes=(4, 8, 16),
    ),
    "full": Size(
        seeds=30,
        population=50,
        generations=3000,
        chunk=100,
        eval_episodes=16,
        radii=(0.5, 1.0, 2.0, 4.0, 8.0, 16.0, INF),
        team_sizes=(4, 8, 16, 32),
    ),
}


@dataclass
class Outcome:
    """What a run produced: final evaluation G and curves per preset and reward, the claims."""

    run_dir: Path
    finals: dict[str, dict[str, np.ndarray]]  # preset -> reward -> (seeds,)
    curves: dict[str, dict[str, np.ndarray]]  # preset -> reward -> (seeds, generations)
    claims: list[dict[str, Any]]  # one row per preset and claim


def spec_for(size: Size, preset: str, reward: str, overrides: dict[str, Any]) -> TrainSpec:
    """The training cell of ``reward`` on ``preset`` with ``overrides``; same seeds and keys."""
    return TrainSpec(
        env_id="rover-v0",
        preset=preset,
        overrides={**size.overrides, **overrides, "reward": reward},
        config=CCEAConfig(population_size=size.population, eval_episodes=size.eval_episodes),
        seeds=size.seeds,
        generations=size.generations,
        chunk=size.chunk,
        seed=0,
    )


def specs_for(size: Size, preset: str) -> dict[str, TrainSpec]:
    """The full-observability cell of every reward on ``preset``."""
    return {reward: spec_for(size, preset, reward, {}) for reward in REWARDS}


def grid(size: Size) -> list[Cell]:
    """Every cell of a run: the main comparison, then the sweeps; no spec trained twice."""
    cells = {
        cell_key(preset, reward, {}): training_cell(cell_key(preset, reward, {}), spec)
        for preset in size.presets
        for reward, spec in specs_for(size, preset).items()
    }
    for cell in sweep_cells(
        lambda preset, reward, o: spec_for(size, preset, reward, o),
        size.radius_preset,
        size.radii,
        size.team_preset,
        size.team_sizes,
    ):
        cells.setdefault(cell.key, cell)
    return list(cells.values())


def claims_table(finals: dict[str, np.ndarray], preset: str, seed: int = 0) -> list[dict[str, Any]]:
    """The document's claims against what was measured on ``preset`` (paired by seed)."""
    return [
        paired_claim(
            finals[better],
            finals[worse],
            claim=f"{SHORT_NAMES[better]} > {SHORT_NAMES[worse]}",
            document=document,
            seed=seed,
            preset=preset,
        )
        for better, worse, document in CLAIMS
    ]


def run(
    size_name: str = "quick",
    out_root: str | Path = "runs",
    *,
    progress: bool = True,
    command: list[str] | None = None,
    gif: bool = True,
    backend: str = "inprocess",
    workers: int | None = None,
) -> Outcome:
    """Run the reproduction at ``size_name`` and write ``<out_root>/rover-rewards/<timestamp>/``.

    Every cell goes through :func:`spacemarl.runner.run_grid` on ``backend`` (``inprocess``,
    ``pool`` or ``ray``); its result lands in ``results/<key>.json`` and its policies under
    ``cells/<key>/policies/``.
    """
    size, run_dir, info = begin_run(
        NAME, SIZES, size_name, out_root, command=command, backend=backend
    )
    cells = grid(size)
    config = {
        "name": NAME,
        "size": size_name,
        "settings": asdict(size),
        "cells": [cell.to_json() for cell in cells],
        "provenance": info,
    }
    write_text_atomic(run_dir / "config.json", json.dumps(config, indent=2))

    started = time.perf_counter()
    results = run_grid(cells, run_dir, backend=backend, workers=workers, progress=progress)
    elapsed = time.perf_counter() - started

    finals: dict[str, dict[str, np.ndarray]] = {}
    curves: dict[str, dict[str, np.ndarray]] = {}
    figures: dict[str, Path] = {}
    claims: list[dict[str, Any]] = []
    for preset in size.presets:
        keys = {reward: cell_key(preset, reward, {}) for reward in REWARDS}
        finals[preset] = {r: np.asarray(results[k]["final"]) for r, k in keys.items()}
        curves[preset] = {r: np.asarray(results[k]["champion"]) for r, k in keys.items()}
        mean_team = {r: np.asarray(results[k]["mean_team"]) for r, k in keys.items()}
        _write_results(run_dir, preset, finals[preset], curves[preset], mean_team)
        figures.update(_figures(run_dir, preset, finals[preset], curves[preset], size))
        claims += claims_table(finals[preset], preset)
    sweep_lines: list[str] = []
    if size.radii:
        figs, rows, lines = analyse_radius(results, size.radius_preset, size.radii, run_dir)
        figures.update(figs)
        claims += rows
        sweep_lines += lines
    if size.team_sizes:
        figs, rows, lines = analyse_team(results, size.team_preset, size.team_sizes, run_dir)
        figures.update(figs)
        claims += rows
        sweep_lines += lines

    if gif:
        best = max(
            (c.key for c in cells),
            key=lambda k: (max(results[k]["final"]), k),
        )
        loaded = load_policies(run_dir / "cells" / best / results[best]["policies"])
        seed = int(np.argmax(results[best]["final"]))
        states = record_team(loaded.algo, loaded.params, loaded.teams[seed])
        path = run_dir / "figures" / "best_team.gif"
        figures[f"best team ({best}, seed {seed})"] = Path(
            render_episode(loaded.env, loaded.params, states, str(path))
        )
    write_text_atomic(run_dir / "results" / "claims.json", json.dumps(claims, indent=2))
    report = _report(info, size_name, size, finals, claims, figures, run_dir, elapsed, sweep_lines)
    write_text_atomic(run_dir / "report.md", report)
    return Outcome(run_dir, finals, curves, claims)


def _write_results(
    run_dir: Path,
    preset: str,
    finals: dict[str, np.ndarray],
    curves: dict[str, np.ndarray],
    mean_team: dict[str, np.ndarray],
) -> None:
    write_csv(
        run_dir / "results" / f"final_{preset}.csv",
        ["preset", "reward", "seed", "final_G"],
        (
            [preset, r, seed, float(v)]
            for r, values in finals.items()
            for seed, v in enumerate(values)
        ),
    )
    write_csv(
        run_dir / "results" / f"curves_{preset}.csv",
        ["preset", "reward", "seed", "generation", "champion_G", "mean_team_G"],
        (
            [preset, r, seed, gen + 1, float(curve[seed, gen]), float(mean_team[r][seed, gen])]
            for r, curve in curves.items()
            for seed in range(curve.shape[0])
            for gen in range(curve.shape[1])
        ),
    )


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
    sweep_lines: list[str],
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
            f"| {_percent(row['relative_improvement_pct'])} | {'yes' if row['holds'] else 'no'} |"
        )
    lines += [
        "",
        "A claim holds when the 95 % bootstrap interval of the seed-paired difference "
        'lies above 0 (for "P(∞) = P(r)": when it contains 0). The papers behind seed 000 '
        "report D beating G by up to 400 % with larger teams and restricted communication; "
        "this run's relative figures are in the table.",
        "",
        *sweep_lines,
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
        "- `results/<cell>.json` — every cell's result (the runner skips finished cells)",
        "- `cells/<cell>/policies/<cell>.msgpack` + `.json` — the champion teams of every seed "
        "(`spacemarl eval`, `spacemarl render`)",
        "",
    ]
    return "\n".join(lines)


def _percent(value: float) -> str:
    """``+12.3 %``, or ``—`` where a relative figure does not apply (NaN)."""
    return "—" if np.isnan(value) else f"{value:+.1f} %"

"""Reproduction ``rover-rewards`` (seed 000, Fig. 11 at full observability): G, P and D.

The document reports final system performance D > T(G) > P at full observability, and (for the
papers it builds on) D beating G by up to 400 %. This reproduction trains CCEA teams with each
reward on the same seeds, evaluates every champion team on the same fixed evaluation keys, and
reports learning curves, final-G figures, a GIF of the best team, the trained policies and the
claims with paired-seed bootstrap intervals — for two settings: the document's Fig. 4 layout
(``paper-fig4``) and the ``random`` preset, where POIs of values 1–10 are redrawn every episode
and rovers that start together compete for the same POIs (the congestion in which a local
reward misleads). From ``smoke`` on (not at ``quick``, the demo) it adds the
communication-radius and team-size sweeps of :mod:`spacemarl.experiments.rover_sweeps`.

It runs on the reproduction framework (:mod:`spacemarl.experiments.framework`): this module
supplies its sizes, its cells (:func:`grid`) and its analysis (:func:`analyse`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.algos.ccea import CCEAConfig
from spacemarl.analysis import plots
from spacemarl.analysis.claims import Claim
from spacemarl.analysis.report import write_csv
from spacemarl.analysis.stats import bootstrap_ci, iqm
from spacemarl.credit.structures import SHORT_NAMES
from spacemarl.envs.rover.render import render_episode
from spacemarl.experiments.cells import training_cell
from spacemarl.experiments.framework import Analysis, Reproduction, ResultsByKey, Section
from spacemarl.experiments.rover_sweeps import (
    BEATS,
    QUANTITY,
    analyse_radius,
    analyse_team,
    cell_key,
    sweep_cells,
)
from spacemarl.experiments.training import TrainSpec, load_policies, record_team
from spacemarl.runner import Cell

NAME = "rover-rewards"
REWARDS: tuple[str, ...] = ("global", "local", "difference")
LEARNER = "ccea"
# (better, worse, what the document reports); each holds when the 95 % interval of the
# seed-paired difference of final G lies above 0 (rule BEATS, fixed before any run)
CLAIMS: tuple[tuple[str, str, str], ...] = (
    ("difference", "global", "D > T(G) at full observability (Fig. 11)"),
    ("global", "local", "T(G) > P at full observability (Fig. 11)"),
    ("difference", "local", "D > P at full observability (Fig. 11)"),
)
# The claims the quick claim test asserts (preset, learner, statement), chosen before it first
# ran: D > G is the only main claim that held in every quick run; the sweep claims are those
# that held at the medium size (docs/reproductions/rover-rewards.md). Every other claim is
# reported only.
ASSERTED: frozenset[tuple[str, str, str]] = frozenset(
    {
        ("paper-fig4", LEARNER, "D > G"),
        ("random", LEARNER, "D > G"),
        ("paper-fig4", LEARNER, "D > G at r_c = 1"),
        ("random", LEARNER, "D > G with 4 rovers"),
        ("random", LEARNER, "D > G with 8 rovers"),
    }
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
    gif: bool = True  # render the best team's evaluation episode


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


def main_claims(finals: Mapping[str, np.ndarray], preset: str) -> list[Claim]:
    """The document's claims on ``preset``: every pair of :data:`CLAIMS`, paired by seed.

    Args:
        finals: reward -> ``(n_seeds,)`` final G of the same seeds.
        preset: the preset (a label of every claim).
    """
    return [
        Claim.paired(
            finals[better],
            finals[worse],
            f"{SHORT_NAMES[better]} > {SHORT_NAMES[worse]}",
            document,
            quantity=QUANTITY,
            rule=BEATS,
            labels={"preset": preset, "learner": LEARNER},
        )
        for better, worse, document in CLAIMS
    ]


def mark_asserted(claims: list[Claim]) -> list[Claim]:
    """``claims`` with ``asserted`` set on exactly those of :data:`ASSERTED`."""
    return [
        dataclasses.replace(
            c,
            asserted=(c.labels.get("preset", ""), c.labels.get("learner", ""), c.statement)
            in ASSERTED,
        )
        for c in claims
    ]


def analyse(results: ResultsByKey, size: Size, run_dir: Path) -> Analysis:
    """Claims, figures and report sections of a run from every cell's result.

    Writes ``results/final_<preset>.csv`` and ``results/curves_<preset>.csv``, the figures
    under ``figures/`` and, with ``size.gif``, ``figures/best_team.gif`` (the cell and seed with
    the highest final G, replayed on its first evaluation episode).
    """
    finals: dict[str, dict[str, np.ndarray]] = {}
    figures: dict[str, Path] = {}
    claims: list[Claim] = []
    for preset in size.presets:
        keys = {reward: cell_key(preset, reward, {}) for reward in REWARDS}
        finals[preset] = {r: np.asarray(results[k]["final"]) for r, k in keys.items()}
        curves = {r: np.asarray(results[k]["champion"]) for r, k in keys.items()}
        mean_team = {r: np.asarray(results[k]["mean_team"]) for r, k in keys.items()}
        _write_results(run_dir, preset, finals[preset], curves, mean_team)
        figures.update(_figures(run_dir, preset, finals[preset], curves, size))
        claims += main_claims(finals[preset], preset)
    sections = [_setting(size), _finals_section(finals)]
    learner = {"learner": LEARNER}
    if size.radii:
        figs, rows, section = analyse_radius(
            results, size.radius_preset, size.radii, run_dir, labels=learner
        )
        figures.update(figs)
        claims += rows
        sections.append(section)
    if size.team_sizes:
        figs, rows, section = analyse_team(
            results, size.team_preset, size.team_sizes, run_dir, labels=learner
        )
        figures.update(figs)
        claims += rows
        sections.append(section)
    if size.gif:
        figures.update(_best_team_gif(results, run_dir))
    return Analysis(mark_asserted(claims), figures, sections)


def _best_team_gif(results: ResultsByKey, run_dir: Path) -> dict[str, Path]:
    """Render the team with the highest final G of any cell (ties: the larger key)."""
    best = max(results, key=lambda k: (max(results[k]["final"]), k))
    loaded = load_policies(run_dir / "cells" / best / results[best]["policies"])
    seed = int(np.argmax(results[best]["final"]))
    states = record_team(loaded.algo, loaded.params, loaded.teams[seed])
    path = render_episode(
        loaded.env, loaded.params, states, str(run_dir / "figures" / "best_team.gif")
    )
    return {f"best team ({best}, seed {seed})": Path(path)}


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


def _setting(size: Size) -> Section:
    presets = ", ".join(f"`{p}`" for p in size.presets)
    return Section(
        "Setting",
        [
            f"- presets {presets} {size.overrides or ''}; {size.seeds} seeds (the same for "
            f"every reward), CCEA with population {size.population} per rover, "
            f"{size.generations} generations",
            "- `paper-fig4` is the document's Fig. 4 layout; `random` redraws POIs of value "
            "1–10 every episode, so rovers that start together compete for the same POIs "
            "(congestion)",
            f"- evaluation: the champion team (each population's best network), greedy, on "
            f"{size.eval_episodes} fixed evaluation episodes shared by every method",
        ],
    )


def _finals_section(finals: dict[str, dict[str, np.ndarray]]) -> Section:
    lines = [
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
        "The papers behind seed 000 report D beating G by up to 400 % with larger teams and "
        "restricted communication; this run's relative figures are in the claims table. Per "
        "seed and per generation: `results/final_<preset>.csv`, `results/curves_<preset>.csv`.",
    ]
    return Section("Final system objective G", lines)


REPRODUCTION: Reproduction[Size] = Reproduction(
    name=NAME,
    title="G, P and D on the rover domain",
    sizes=SIZES,
    cells=grid,
    analyse=analyse,
)

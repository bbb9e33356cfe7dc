"""Reproduction ``rover-rewards`` (seed 000, Fig. 11 at full observability): G, P and D.

The document reports final system performance D > T(G) > P at full observability, and (for the
papers it builds on) D beating G by up to 400 %. This reproduction trains teams with each reward
on the same seeds with two learners — CCEA, and the document's own learner, online simulated
annealing (one network and one annealing chain per rover) — evaluates every trained team on the
same fixed evaluation episodes, and reports learning curves, final-G figures, a GIF of the best
team, the trained policies and the claims with paired-seed bootstrap intervals, per learner and
for two settings: the document's Fig. 4 layout
(``paper-fig4``) and the ``random`` preset, where POIs of values 1–10 are redrawn every episode
and rovers that start together compete for the same POIs (the congestion in which a local
reward misleads). From ``smoke`` on (not at ``quick``, the demo) it adds the
communication-radius and team-size sweeps of :mod:`spacemarl.experiments.rover_sweeps`.

Both learners get the same training budget in episodes: CCEA plays ``population`` team episodes
a generation, simulated annealing two (the current team and one proposal) an iteration, so it
runs ``generations × population / 2`` iterations. The sweeps use CCEA.

It runs on the reproduction framework (:mod:`spacemarl.experiments.framework`) and trains
through the pipeline (:mod:`spacemarl.pipeline`): this module supplies its sizes, its cells
(:func:`grid`) and its analysis (:func:`analyse`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.analysis import plots
from spacemarl.analysis.claims import Claim
from spacemarl.analysis.report import write_csv
from spacemarl.analysis.stats import bootstrap_ci, iqm
from spacemarl.credit.structures import SHORT_NAMES
from spacemarl.envs.rover.render import render_episode
from spacemarl.experiments.framework import Analysis, Reproduction, ResultsByKey, Section
from spacemarl.experiments.rover_sweeps import (
    BEATS,
    DEFAULT_LEARNER,
    QUANTITY,
    analyse_radius,
    analyse_team,
    cell_key,
    final_g,
    sweep_cells,
)
from spacemarl.pipeline.cell import spec_cell
from spacemarl.pipeline.policies import load_policies, record_policy_episode
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import Cell

NAME = "rover-rewards"
REWARDS: tuple[str, ...] = ("global", "local", "difference")
LEARNERS: tuple[str, ...] = ("ccea", "annealing")
LEARNER_NAMES = {"ccea": "CCEA", "annealing": "simulated annealing"}
LEARNER_SHORT = {"ccea": "CCEA", "annealing": "SA"}  # figure labels
ENV_ID = "rover-v0"
SEED = 0  # seed i of every cell trains with jax.random.split(PRNGKey(SEED), seeds)[i]
EVAL_SEED = 1234  # the fixed evaluation episodes, shared by every cell
# (better, worse, what the document reports); each holds when the 95 % interval of the
# seed-paired difference of final G lies above 0 (rule BEATS, fixed before any run)
CLAIMS: tuple[tuple[str, str, str], ...] = (
    ("difference", "global", "D > T(G) at full observability (Fig. 11)"),
    ("global", "local", "T(G) > P at full observability (Fig. 11)"),
    ("difference", "local", "D > P at full observability (Fig. 11)"),
)
# The claims the quick claim test asserts (preset, learner, statement), chosen before it first
# ran: with CCEA, D > G is the only main claim that held in every quick run; the sweep claims
# are those that held at the medium size (docs/reproductions/rover-rewards.md). Every other
# claim — every simulated-annealing claim among them — is reported only.
ASSERTED: frozenset[tuple[str, str, str]] = frozenset(
    {
        ("paper-fig4", "ccea", "D > G"),
        ("random", "ccea", "D > G"),
        ("paper-fig4", "ccea", "D > G at r_c = 1"),
        ("random", "ccea", "D > G with 4 rovers"),
        ("random", "ccea", "D > G with 8 rovers"),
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
    learners: tuple[str, ...] = LEARNERS  # of the main comparison (the sweeps use CCEA)
    gif: bool = True  # render the best team's evaluation episode

    def __post_init__(self) -> None:
        unknown = [name for name in self.learners if name not in LEARNERS]
        if unknown or not self.learners:
            raise ValueError(
                f"Size.learners = {self.learners!r} is not allowed; expected a non-empty "
                f"subset of {LEARNERS}"
            )

    def updates(self, learner: str) -> int:
        """Training updates of ``learner``: the same training episodes for every learner.

        CCEA: ``generations`` (``population`` team episodes each); simulated annealing:
        ``generations × population / 2`` iterations (two team episodes each).
        """
        return self.generations if learner == "ccea" else self.generations * self.population // 2

    def episodes_per_update(self, learner: str) -> int:
        """Training episodes a learner plays per update (the x-axis of the curves)."""
        return self.population if learner == "ccea" else 2

    def log_every(self, learner: str) -> int:
        """Updates per curve point: one generation's worth of episodes for every learner."""
        return 1 if learner == "ccea" else max(self.population // 2, 1)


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


def spec_for(
    size: Size, preset: str, reward: str, overrides: dict[str, Any], learner: str = "ccea"
) -> RunSpec:
    """The run of ``learner`` with ``reward`` on ``preset`` with ``overrides``.

    Every run has the same seeds (:data:`SEED`), the same training budget in episodes
    (:meth:`Size.updates`) and the same fixed evaluation episodes (:data:`EVAL_SEED`,
    ``size.eval_episodes``), which the learners' own training curves use too.
    """
    if learner == "ccea":
        config: dict[str, Any] = {"population_size": size.population}
    elif learner == "annealing":
        config = {}  # the document's settings are the defaults (SPEC ROVER DETAILS)
    else:
        raise ValueError(f"{NAME}: learner = {learner!r} is not allowed; expected {LEARNERS}")
    updates = size.updates(learner)
    return RunSpec(
        env_id=ENV_ID,
        algo=learner,
        preset=preset,
        overrides={**size.overrides, **overrides, "reward": reward},
        config={**config, "eval_episodes": size.eval_episodes, "eval_seed": EVAL_SEED},
        seeds=size.seeds,
        updates=updates,
        chunk=min(size.chunk * size.log_every(learner), updates),
        log_every=size.log_every(learner),
        seed=SEED,
        eval_episodes=size.eval_episodes,
        eval_seed=EVAL_SEED,
    )


def grid(size: Size) -> list[Cell]:
    """Every cell of a run: the main comparison (every learner), then the sweeps (CCEA); no
    spec trained twice."""
    cells: dict[str, Cell] = {}
    for preset in size.presets:
        for learner in size.learners:
            for reward in REWARDS:
                key = cell_key(preset, reward, {}, learner)
                cells[key] = spec_cell(key, spec_for(size, preset, reward, {}, learner))
    for cell in sweep_cells(
        lambda preset, reward, o: spec_for(size, preset, reward, o),
        size.radius_preset,
        size.radii,
        size.team_preset,
        size.team_sizes,
    ):
        cells.setdefault(cell.key, cell)
    return list(cells.values())


def main_claims(finals: Mapping[str, np.ndarray], preset: str, learner: str) -> list[Claim]:
    """The document's claims on ``preset`` with ``learner``: every pair of :data:`CLAIMS`.

    Args:
        finals: reward -> ``(n_seeds,)`` final G of the same seeds.
        preset, learner: where the claims were measured (their labels).
    """
    return [
        Claim.paired(
            finals[better],
            finals[worse],
            f"{SHORT_NAMES[better]} > {SHORT_NAMES[worse]}",
            document,
            quantity=QUANTITY,
            rule=BEATS,
            labels={"preset": preset, "learner": learner},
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


@dataclass(frozen=True)
class MainResults:
    """The main comparison of one preset and learner, read from its cells' results.

    Attributes:
        final: reward -> ``(seeds,)`` final G on the fixed evaluation episodes.
        champion: reward -> ``(seeds, points)`` the learner's champion (CCEA) or current
            (annealing) team's G on the same episodes, at every curve point.
        training: reward -> ``(seeds, points)`` mean G of the training episodes.
        episodes: ``(points,)`` training episodes played by each curve point's end.
    """

    final: dict[str, np.ndarray]
    champion: dict[str, np.ndarray]
    training: dict[str, np.ndarray]
    episodes: np.ndarray


def main_results(results: ResultsByKey, size: Size, preset: str, learner: str) -> MainResults:
    """The main cells of ``preset`` and ``learner`` (every reward) from the runner's results."""
    cells = {r: results[cell_key(preset, r, {}, learner)] for r in REWARDS}
    curves = {r: c["curves"] for r, c in cells.items()}
    updates = np.asarray(next(iter(curves.values()))["updates"], np.int64)
    return MainResults(
        final={r: final_g(c) for r, c in cells.items()},
        champion={
            r: np.asarray(c["learner"]["champion_objective"], np.float64) for r, c in curves.items()
        },
        training={
            r: np.asarray(c["episodes"]["info"]["objective"], np.float64) for r, c in curves.items()
        },
        episodes=updates * size.episodes_per_update(learner),
    )


def analyse(results: ResultsByKey, size: Size, run_dir: Path) -> Analysis:
    """Claims, figures and report sections of a run from every cell's result.

    Writes ``results/final_<preset>.csv`` and ``results/curves_<preset>.csv`` (every learner),
    the figures under ``figures/`` and, with ``size.gif``, ``figures/best_team.gif`` (the cell
    and seed with the highest final G, replayed on the first evaluation episode).
    """
    main = {
        preset: {learner: main_results(results, size, preset, learner) for learner in size.learners}
        for preset in size.presets
    }
    figures: dict[str, Path] = {}
    claims: list[Claim] = []
    for preset, by_learner in main.items():
        _write_results(run_dir, preset, by_learner)
        figures.update(_figures(run_dir, preset, by_learner))
        for learner, measured in by_learner.items():
            claims += main_claims(measured.final, preset, learner)
    sections = [_setting(size), _finals_section(main)]
    sweep_labels = {"learner": DEFAULT_LEARNER}
    if size.radii:
        figs, rows, section = analyse_radius(
            results, size.radius_preset, size.radii, run_dir, labels=sweep_labels
        )
        figures.update(figs)
        claims += rows
        sections.append(section)
    if size.team_sizes:
        figs, rows, section = analyse_team(
            results, size.team_preset, size.team_sizes, run_dir, labels=sweep_labels
        )
        figures.update(figs)
        claims += rows
        sections.append(section)
    if size.gif:
        figures.update(_best_team_gif(results, run_dir))
    return Analysis(mark_asserted(claims), figures, sections)


def _best_team_gif(results: ResultsByKey, run_dir: Path) -> dict[str, Path]:
    """Render the team with the highest final G of any cell (ties: the larger key)."""
    best = max(results, key=lambda k: (float(np.max(final_g(results[k]))), k))
    loaded = load_policies(run_dir / "cells" / best / results[best]["policies"])
    seed = int(np.argmax(final_g(results[best])))
    states = record_policy_episode(loaded, seed)
    path = render_episode(
        loaded.env, loaded.params, states, str(run_dir / "figures" / "best_team.gif")
    )
    return {f"best team ({best}, seed {seed})": Path(path)}


def _write_results(run_dir: Path, preset: str, by_learner: Mapping[str, MainResults]) -> None:
    write_csv(
        run_dir / "results" / f"final_{preset}.csv",
        ["preset", "learner", "reward", "seed", "final_G"],
        (
            [preset, learner, r, seed, float(v)]
            for learner, measured in by_learner.items()
            for r, values in measured.final.items()
            for seed, v in enumerate(values)
        ),
    )
    write_csv(
        run_dir / "results" / f"curves_{preset}.csv",
        ["preset", "learner", "reward", "seed", "training_episodes", "champion_G", "training_G"],
        (
            [
                preset,
                learner,
                r,
                seed,
                int(episodes),
                float(curve[seed, point]),
                float(measured.training[r][seed, point]),
            ]
            for learner, measured in by_learner.items()
            for r, curve in measured.champion.items()
            for seed in range(curve.shape[0])
            for point, episodes in enumerate(measured.episodes)
        ),
    )


def _figures(run_dir: Path, preset: str, by_learner: Mapping[str, MainResults]) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    figures: dict[str, Path] = {}
    for learner, measured in by_learner.items():
        name = LEARNER_NAMES[learner]
        # CCEA's figure keeps the file name of the runs before the second learner
        suffix = "" if learner == DEFAULT_LEARNER else f"_{learner}"
        figures[f"learning curves, {preset}, {name}"] = plots.learning_curves(
            {SHORT_NAMES[r]: c for r, c in measured.champion.items()},
            measured.episodes,
            fig_dir / f"learning_curves_{preset}{suffix}.png",
            title=f"{name} on {preset}: trained team's G (IQM, 95 % CI over seeds)",
            xlabel="training episodes",
            ylabel="system objective G",
        )
    figures[f"final G, {preset}"] = plots.final_bars(
        {
            f"{SHORT_NAMES[r]} ({LEARNER_SHORT[learner]})": values
            for learner, measured in by_learner.items()
            for r, values in measured.final.items()
        },
        fig_dir / f"final_G_{preset}.png",
        title=f"{preset}: final G on the fixed evaluation episodes",
        ylabel="system objective G",
    )
    return figures


def _setting(size: Size) -> Section:
    presets = ", ".join(f"`{p}`" for p in size.presets)
    if size.overrides:
        presets += f" with {size.overrides}"
    lines = [
        f"- presets {presets}; {size.seeds} seeds (the same for every reward and learner); "
        "every learner plays the same number of training episodes, "
        f"{size.generations * size.population} per seed",
        "- `paper-fig4` is the document's Fig. 4 layout; `random` redraws POIs of value 1–10 "
        "every episode, so rovers that start together compete for the same POIs (congestion)",
    ]
    if "ccea" in size.learners:
        lines.append(
            f"- CCEA: population {size.population} per rover, {size.updates('ccea')} "
            "generations; the trained team is the champion (each population's best network)"
        )
    if "annealing" in size.learners:
        lines.append(
            f"- simulated annealing (the document's learner): one network and one annealing "
            f"chain per rover, {size.updates('annealing')} iterations of one proposal each "
            "(default settings: p_mut 0.1, σ 0.2, T_0 0.1, cooling 0.995); the trained team is "
            "the current team"
        )
    lines.append(
        f"- evaluation: the trained team, greedy, on {size.eval_episodes} fixed evaluation "
        "episodes shared by every cell"
    )
    if size.radii or size.team_sizes:
        lines.append("- the sweeps train CCEA")
    return Section("Setting", lines)


def _finals_section(main: Mapping[str, Mapping[str, MainResults]]) -> Section:
    learners = list(next(iter(main.values())))
    names = [LEARNER_NAMES[learner] for learner in learners]
    lines = [
        "Final G (IQM over seeds, 95 % bootstrap interval of the IQM), every learner side by "
        "side on the same seeds and evaluation episodes:",
        "",
        "| preset | reward | " + " | ".join(names) + " |",
        "|" + " --- |" * (2 + len(names)),
    ]
    for preset, by_learner in main.items():
        for reward in REWARDS:
            cells = []
            for learner in learners:
                values = by_learner[learner].final[reward]
                low, high = bootstrap_ci(values)
                cells.append(f"{iqm(values):.3f} [{float(low):.3f}, {float(high):.3f}]")
            lines.append(f"| {preset} | {SHORT_NAMES[reward]} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "The papers behind seed 000 report D beating G by up to 400 % with larger teams and "
        "restricted communication; this run's relative figures are in the claims table. Per "
        "seed and per curve point: `results/final_<preset>.csv`, `results/curves_<preset>.csv`.",
    ]
    return Section("Final system objective G", lines)


REPRODUCTION: Reproduction[Size] = Reproduction(
    name=NAME,
    title="G, P and D on the rover domain",
    sizes=SIZES,
    cells=grid,
    analyse=analyse,
)

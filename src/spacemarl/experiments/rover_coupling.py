"""Reproduction ``rover-coupling``: CCEA with G, D and D++ under tight coupling (k = 3).

The papers behind seed 000 report that under tight coupling — a POI counts only when k rovers
observe it at once — D++ (Rahmattalabi, Chung, Colby & Tumer, IROS 2016) is up to 166 % better
than D and G and converges about 4× faster. This module trains CCEA on the ``coupled`` preset
(9 rovers, 6 POIs, k = 3, r_obs = 4) with each reward on the same seeds, one runner cell per
reward (seeds vmapped inside), evaluates every champion team on the same fixed evaluation
episodes, and writes learning curves, final-G bars, the policies and a claims table with
paired-seed bootstrap intervals: D++ > D, D++ > G, and the generations each method needs to
reach 90 % of the level at which G ends (convergence speed).
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.algos.ccea import CCEAConfig
from spacemarl.analysis import plots
from spacemarl.analysis.provenance import provenance_markdown
from spacemarl.analysis.report import (
    figures_markdown,
    format_ci,
    markdown_table,
    paired_claim,
    write_csv,
)
from spacemarl.analysis.stats import bootstrap_ci, iqm, paired_difference, running_average
from spacemarl.credit.structures import SHORT_NAMES
from spacemarl.experiments.cells import train_cell
from spacemarl.experiments.runs import begin_run
from spacemarl.experiments.training import TrainSpec
from spacemarl.runner import Cell, cell_dir, run_grid
from spacemarl.storage import write_text_atomic

NAME = "rover-coupling"
PRESET = "coupled"
REWARDS: tuple[str, ...] = ("global", "difference", "dpp")
CONVERGENCE_FRACTION = 0.9
PUBLISHED_IMPROVEMENT = "up to 166 % better than D and G (IROS 2016)"
PUBLISHED_SPEED = "about 4× faster convergence (IROS 2016)"


@dataclass(frozen=True)
class Size:
    """How big a run of this reproduction is."""

    seeds: int
    population: int
    generations: int
    chunk: int
    eval_episodes: int
    overrides: dict[str, Any] = field(default_factory=dict)


SIZES: dict[str, Size] = {
    "smoke": Size(seeds=2, population=4, generations=3, chunk=3, eval_episodes=2),
    "quick": Size(seeds=6, population=16, generations=100, chunk=25, eval_episodes=4),
    # medium: ≤ 20 minutes on 2 cores (the D++ cell evaluates 82 counterfactuals per step)
    "medium": Size(seeds=10, population=16, generations=150, chunk=50, eval_episodes=4),
    "full": Size(seeds=30, population=50, generations=3000, chunk=100, eval_episodes=16),
}


@dataclass
class Outcome:
    """What a run produced: final G and curves per reward, the claims and convergence."""

    run_dir: Path
    finals: dict[str, np.ndarray]  # reward -> (seeds,)
    curves: dict[str, np.ndarray]  # reward -> (seeds, generations)
    claims: list[dict[str, Any]]
    convergence: dict[str, np.ndarray]  # reward -> (seeds,) generations to reach the level


# -- the cell --------------------------------------------------------------------------------
def ccea_cell(
    cell_dir: Path,
    *,
    preset: str,
    reward: str,
    seeds: int,
    population: int,
    generations: int,
    chunk: int,
    eval_episodes: int,
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Runner cell: train CCEA on ``preset`` with ``reward``, every seed vmapped.

    Trains through :func:`spacemarl.experiments.cells.train_cell`, which writes
    ``policies/<preset>-<reward>.{json,msgpack}`` (the champion team of every seed); adds
    ``curves.npz`` (``champion_objective`` and ``mean_objective``, ``(seeds, generations)``)
    under ``cell_dir``.

    Returns:
        ``final_G`` (one per seed, the champion team on the fixed evaluation episodes),
        ``policy`` (the policy JSON's path relative to ``cell_dir``), ``curves`` (the same for
        the curves file) and ``seconds`` (wall-clock of the training).
    """
    spec = TrainSpec(
        env_id="rover-v0",
        preset=preset,
        overrides={**(overrides or {}), "reward": reward},
        config=CCEAConfig(population_size=population, eval_episodes=eval_episodes),
        seeds=seeds,
        generations=generations,
        chunk=chunk,
        seed=seed,
    )
    started = time.perf_counter()
    trained = train_cell(cell_dir, spec.to_json(), name=f"{preset}-{reward}")
    seconds = time.perf_counter() - started
    curves = cell_dir / "curves.npz"
    np.savez(
        curves,
        champion_objective=np.asarray(trained["champion"]),
        mean_objective=np.asarray(trained["mean_team"]),
    )
    return {
        "final_G": trained["final"],
        "policy": trained["policies"],
        "curves": curves.name,
        "seconds": seconds,
    }


def cells_for(size: Size, preset: str = PRESET, rewards: tuple[str, ...] = REWARDS) -> list[Cell]:
    """One runner cell per reward on ``preset``: the same seeds and evaluation keys for all."""
    return [
        Cell(
            key=f"{preset}-{reward}",
            fn=f"{__name__}:ccea_cell",
            kwargs={
                "preset": preset,
                "reward": reward,
                "seeds": size.seeds,
                "population": size.population,
                "generations": size.generations,
                "chunk": size.chunk,
                "eval_episodes": size.eval_episodes,
                "overrides": dict(size.overrides),
            },
        )
        for reward in rewards
    ]


def collect_policies(run_dir: Path, cells: list[Cell], results: dict[str, Any]) -> None:
    """Copy every cell's policy files to ``run_dir/policies/`` (for ``spacemarl eval/render``)."""
    target = run_dir / "policies"
    target.mkdir(parents=True, exist_ok=True)
    for cell in cells:
        policy = cell_dir(run_dir, cell.key) / results[cell.key]["policy"]
        for path in (policy, policy.with_suffix(".msgpack")):
            shutil.copyfile(path, target / path.name)


# -- analysis --------------------------------------------------------------------------------
def generations_to_reach(curves: np.ndarray, level: float | np.ndarray) -> np.ndarray:
    """First generation (1-based) at which each curve reaches ``level``.

    Args:
        curves: ``(seeds, generations)`` champion objective per generation.
        level: the target, ``()`` or one per seed ``(seeds,)``.

    Returns:
        ``(seeds,) float64``; a curve that never reaches the level gets ``generations + 1``
        (censored: "more than the run").
    """
    curves = np.asarray(curves, np.float64)
    target = np.broadcast_to(np.asarray(level, np.float64), curves.shape[:1])
    reached = curves >= target[:, None]
    first = np.argmax(reached, axis=1) + 1.0
    return np.where(reached.any(axis=1), first, curves.shape[1] + 1.0)


def smoothing_window(generations: int) -> int:
    """Trailing window of the running average the convergence measure uses (a tenth of the run)."""
    return max(1, generations // 10)


def smoothed(curves: np.ndarray) -> np.ndarray:
    """``(seeds, generations)`` trailing running average over :func:`smoothing_window`."""
    return running_average(curves, smoothing_window(curves.shape[1]))


def convergence_level(curves: dict[str, np.ndarray], baseline: str = "global") -> np.ndarray:
    """``(seeds,)``: ``CONVERGENCE_FRACTION`` × the level at which G ends, per seed.

    The level is G's smoothed curve at the last generation (the mean of its last tenth of the
    run), so one lucky evaluation does not set it; per seed, because the comparison is paired.
    """
    return CONVERGENCE_FRACTION * smoothed(curves[baseline])[:, -1]


def claims_table(
    finals: dict[str, np.ndarray], curves: dict[str, np.ndarray], seed: int = 0
) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    """Claims (D++ > D, D++ > G, D++ converges faster than G and D) and generations to converge.

    Convergence: per seed, the first generation whose smoothed champion G (trailing running
    average over a tenth of the run) reaches 90 % of the level at which that seed's G run ends;
    a difference ``generations(other) − generations(D++)`` above 0 means D++ is faster. The
    speed-up is the ratio of the mean generations.
    """
    level = convergence_level(curves)
    convergence = {r: generations_to_reach(smoothed(c), level) for r, c in curves.items()}
    rows = [
        paired_claim(
            finals["dpp"],
            finals[other],
            claim=f"D++ > {SHORT_NAMES[other]}",
            document=f"D++ {PUBLISHED_IMPROVEMENT}",
            seed=seed,
            kind="final G",
        )
        for other in ("difference", "global")
    ]
    for other in ("global", "difference"):
        diff = paired_difference(convergence[other], convergence["dpp"], seed=seed)
        speedup = float(np.mean(convergence[other]) / np.mean(convergence["dpp"]))
        rows.append(
            {
                "claim": f"D++ converges faster than {SHORT_NAMES[other]}",
                "document": PUBLISHED_SPEED,
                "kind": "generations to 90 % of G's final level",
                "better_iqm": float(iqm(convergence["dpp"])),
                "worse_iqm": float(iqm(convergence[other])),
                "mean_difference": diff.mean,
                "ci_low": diff.low,
                "ci_high": diff.high,
                "relative_improvement_pct": 100.0 * (speedup - 1.0),
                "speedup": speedup,
                "level": float(np.mean(level)),
                "holds": bool(diff.low > 0),
                "n_seeds": diff.n,
            }
        )
    return rows, convergence


# -- the run ---------------------------------------------------------------------------------
def run(
    size_name: str = "quick",
    out_root: str | Path = "runs",
    *,
    progress: bool = True,
    command: list[str] | None = None,
    backend: str = "inprocess",
    workers: int | None = None,
    run_dir: str | Path | None = None,
) -> Outcome:
    """Run the reproduction at ``size_name`` and write ``<out_root>/rover-coupling/<timestamp>/``.

    ``run_dir`` continues an earlier run folder instead (finished cells are not rerun).
    """
    size, folder, info = begin_run(
        NAME, SIZES, size_name, out_root, run_dir=run_dir, command=command, backend=backend
    )
    cells = cells_for(size)
    config = {
        "name": NAME,
        "size": size_name,
        "settings": asdict(size),
        "cells": [c.to_json() for c in cells],
        "convergence_fraction": CONVERGENCE_FRACTION,
        "provenance": info,
    }
    write_text_atomic(folder / "config.json", json.dumps(config, indent=2))
    started = time.perf_counter()
    results = run_grid(cells, folder, backend=backend, workers=workers, progress=progress)
    elapsed = time.perf_counter() - started
    collect_policies(folder, cells, results)

    finals: dict[str, np.ndarray] = {}
    curves: dict[str, np.ndarray] = {}
    mean_team: dict[str, np.ndarray] = {}
    for cell in cells:
        reward = cell.kwargs["reward"]
        result = results[cell.key]
        finals[reward] = np.asarray(result["final_G"], np.float64)
        with np.load(cell_dir(folder, cell.key) / result["curves"]) as stored:
            curves[reward] = np.asarray(stored["champion_objective"], np.float64)
            mean_team[reward] = np.asarray(stored["mean_objective"], np.float64)
    claims, convergence = claims_table(finals, curves)
    _write_results(folder, finals, curves, mean_team, convergence, claims)
    figures = _figures(folder, finals, curves, float(np.mean(convergence_level(curves))))
    seconds = {c.kwargs["reward"]: float(results[c.key]["seconds"]) for c in cells}
    report = _report(
        info, size_name, size, finals, convergence, claims, figures, folder, seconds, elapsed
    )
    write_text_atomic(folder / "report.md", report)
    return Outcome(folder, finals, curves, claims, convergence)


def _write_results(
    run_dir: Path,
    finals: dict[str, np.ndarray],
    curves: dict[str, np.ndarray],
    mean_team: dict[str, np.ndarray],
    convergence: dict[str, np.ndarray],
    claims: list[dict[str, Any]],
) -> None:
    results = run_dir / "results"
    write_csv(
        results / "final.csv",
        ["reward", "seed", "final_G", "generations_to_converge"],
        [
            [reward, seed, float(value), float(convergence[reward][seed])]
            for reward, values in finals.items()
            for seed, value in enumerate(values)
        ],
    )
    write_csv(
        results / "curves.csv",
        ["reward", "seed", "generation", "champion_G", "mean_team_G"],
        [
            [reward, seed, gen + 1, float(curve[seed, gen]), float(mean_team[reward][seed, gen])]
            for reward, curve in curves.items()
            for seed in range(curve.shape[0])
            for gen in range(curve.shape[1])
        ],
    )
    write_text_atomic(results / "claims.json", json.dumps(claims, indent=2))


def _figures(
    run_dir: Path, finals: dict[str, np.ndarray], curves: dict[str, np.ndarray], level: float
) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    generations = np.arange(1, next(iter(curves.values())).shape[1] + 1)
    return {
        "learning curves": plots.learning_curves(
            {SHORT_NAMES[r]: c for r, c in curves.items()},
            generations,
            fig_dir / "learning_curves.png",
            title=f"CCEA on {PRESET} (k = 3): champion team G (IQM, 95 % CI)",
            xlabel="generation",
            ylabel="system objective G",
            reference_lines={"90 % of G's final level (mean)": level} if level > 0 else None,
        ),
        "final G": plots.final_bars(
            {SHORT_NAMES[r]: f for r, f in finals.items()},
            fig_dir / "final_G.png",
            title=f"{PRESET} (k = 3): final G on the fixed evaluation episodes",
            ylabel="system objective G",
        ),
    }


def _report(
    info: dict[str, Any],
    size_name: str,
    size: Size,
    finals: dict[str, np.ndarray],
    convergence: dict[str, np.ndarray],
    claims: list[dict[str, Any]],
    figures: dict[str, Path],
    run_dir: Path,
    seconds: dict[str, float],
    elapsed: float,
) -> str:
    lines = [f"# {NAME} — CCEA with G, D and D++ under tight coupling ({size_name})", ""]
    lines.append(provenance_markdown(info))
    lines += [
        "## Setting",
        "",
        f"- preset `{PRESET}`: 9 rovers, 6 POIs, a POI counts only when k = 3 rovers are within "
        f"r_obs = 4 at the same step, T = 30 {size.overrides or ''}",
        f"- CCEA: {size.seeds} seeds (the same for every reward, vmapped in one cell), "
        f"population {size.population} per rover, {size.generations} generations",
        f"- evaluation: the champion team, greedy, on {size.eval_episodes} fixed evaluation "
        "episodes shared by every method",
        "- training wall-clock per cell: "
        + ", ".join(f"{SHORT_NAMES[r]} {s:.1f} s" for r, s in seconds.items())
        + f" (this call's grid: {elapsed:.1f} s; cells finished earlier are not rerun)",
        "",
        "## Final system objective G",
        "",
    ]
    rows = []
    for reward, values in finals.items():
        low, high = bootstrap_ci(values)
        gens = convergence[reward]
        rows.append(
            [
                SHORT_NAMES[reward],
                f"{iqm(values):.3f}",
                f"[{float(low):.3f}, {float(high):.3f}]",
                f"{np.mean(values):.3f}",
                f"{np.mean(gens):.1f}",
                f"{int(np.sum(gens > size.generations))}",
                len(values),
            ]
        )
    lines += markdown_table(
        [
            "reward",
            "IQM",
            "95 % CI of the IQM",
            "mean",
            "mean generations to 90 % of G's final level",
            "seeds that never reach it",
            "seeds",
        ],
        rows,
    )
    lines += ["", "## Claims: the document reports / we measured", ""]
    claim_rows = []
    for row in claims:
        if row["kind"] == "final G":
            measured = f"{row['better_iqm']:.3f} vs {row['worse_iqm']:.3f} (IQM)"
            relative = f"{row['relative_improvement_pct']:+.1f} %"
        else:
            measured = f"{row['better_iqm']:.1f} vs {row['worse_iqm']:.1f} generations (IQM)"
            relative = f"{row['speedup']:.2f}× faster"
        claim_rows.append(
            [
                row["claim"],
                row["document"],
                measured,
                format_ci(row["mean_difference"], row["ci_low"], row["ci_high"]),
                relative,
                "yes" if row["holds"] else "no",
            ]
        )
    lines += markdown_table(
        [
            "claim",
            "the document reports",
            "we measured",
            "paired difference (mean, 95 % CI)",
            "relative",
            "holds",
        ],
        claim_rows,
    )
    lines += [
        "",
        "A claim holds when the 95 % bootstrap interval of the seed-paired difference lies above "
        "0 (for convergence: generations of the other reward minus those of D++). Convergence "
        "counts, per seed, the first generation whose champion G — smoothed by a trailing "
        f"running average over {smoothing_window(size.generations)} generations — reaches "
        f"{CONVERGENCE_FRACTION:.0%} of the level at which G ends on the same seed (G's "
        "smoothed last value); a seed that never reaches it counts as generations + 1, so "
        "the speed-up is a lower bound when D or G seeds never get there.",
        "",
    ]
    lines += ["## Figures", "", *figures_markdown(figures, run_dir)]
    lines += [
        "## Files",
        "",
        "- `config.json` — settings of every cell and the provenance",
        "- `results/final.csv`, `results/curves.csv`, `results/claims.json`; "
        "`results/<cell>.json` — the runner's per-cell results",
        "- `cells/<cell>/` — each cell's policies and curves; `policies/` — copies of every "
        "cell's champion teams (`spacemarl eval`, `spacemarl render`)",
        "",
    ]
    return "\n".join(lines)

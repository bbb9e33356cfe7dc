"""The sweeps of ``rover-rewards``: communication radius (seed Fig. 11) and team size.

Radius sweep: G, P, D and D(PO) trained at communication radii r_c from very small to full
observability; r_c restricts only the rover sensors and D(PO)'s set of rovers (SPEC ROVER
DETAILS), POIs stay visible. The document's Fig. 11: D stays high as r_c shrinks; G loses
performance at moderate radii and recovers a little at very small ones; P is flat.

Team-size sweep: G, P and D with more and more rovers on the same layout; the papers behind
seed 000 report D's advantage over G growing with the number of rovers ("up to 400 %").

Every point is one runner cell of the pipeline (:func:`spacemarl.pipeline.cell.spec_cell`);
cells with the same spec share one key, so the full-observability cells of the main comparison
are not trained twice.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.analysis import plots
from spacemarl.analysis.claims import Claim, Rule
from spacemarl.analysis.report import format_ci, markdown_table, write_csv
from spacemarl.analysis.stats import bootstrap_ci, iqm
from spacemarl.credit.structures import SHORT_NAMES
from spacemarl.envs.rover.presets import preset_settings
from spacemarl.experiments.framework import Section
from spacemarl.pipeline.cell import spec_cell
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import Cell

RADIUS_REWARDS: tuple[str, ...] = ("global", "local", "difference", "difference_po")
TEAM_REWARDS: tuple[str, ...] = ("global", "local", "difference")
QUANTITY = "final G on the fixed evaluation episodes"
# the decision rules, fixed before any run: a difference holds when its 95 % interval lies
# above 0; "P is flat" holds when the interval of P(∞) − P(smallest) contains 0
BEATS = Rule.above(0.0)
FLAT = Rule.contains(0.0)
SpecFor = Callable[[str, str, dict[str, Any]], RunSpec]
DEFAULT_LEARNER = "ccea"  # the sweeps' learner, and the one whose keys carry no suffix


def cell_key(
    preset: str, reward: str, overrides: Mapping[str, Any], learner: str = DEFAULT_LEARNER
) -> str:
    """``<preset>-<reward>[-rc=<r>][-n=<rovers>][-<learner>]``: one key per distinct spec.

    CCEA's keys carry no learner suffix (they are the keys of every earlier run folder).
    """
    key = f"{preset}-{reward}"
    if "communication_radius" in overrides:
        key += f"-rc={overrides['communication_radius']:g}"
    if "n_rovers" in overrides:
        key += f"-n={overrides['n_rovers']}"
    if learner != DEFAULT_LEARNER:
        key += f"-{learner}"
    return key


def final_g(result: Mapping[str, Any]) -> np.ndarray:
    """``(seeds,)`` final G of a pipeline cell's result: the greedy policy's mean system
    objective on the fixed evaluation episodes (``evaluation.info.objective``)."""
    return np.asarray(result["evaluation"]["info"]["objective"], np.float64)


def team_overrides(preset: str, n_rovers: int) -> dict[str, Any]:
    """The overrides of one team size; the preset's own size is the preset (no override)."""
    return {} if n_rovers == preset_settings(preset)[0]["n_rovers"] else {"n_rovers": n_rovers}


def radius_overrides(radius: float) -> dict[str, Any]:
    """The overrides of one radius; r_c = ∞ is the preset's default (no override)."""
    return {} if math.isinf(radius) else {"communication_radius": float(radius)}


def sweep_cells(
    spec_for: SpecFor,
    radius_preset: str,
    radii: Sequence[float],
    team_preset: str,
    team_sizes: Sequence[int],
) -> list[Cell]:
    """Every cell of both sweeps (radius × reward, team size × reward), keys unique."""
    cells: dict[str, Cell] = {}
    points = [
        (radius_preset, reward, radius_overrides(r)) for r in radii for reward in RADIUS_REWARDS
    ]
    points += [
        (team_preset, reward, team_overrides(team_preset, n))
        for n in team_sizes
        for reward in TEAM_REWARDS
    ]
    for preset, reward, overrides in points:
        key = cell_key(preset, reward, overrides)
        cells.setdefault(key, spec_cell(key, spec_for(preset, reward, overrides)))
    return list(cells.values())


def _finals(
    results: Mapping[str, dict[str, Any]],
    preset: str,
    rewards: Sequence[str],
    overrides: Sequence[dict[str, Any]],
) -> dict[str, np.ndarray]:
    """reward -> ``(n_points, n_seeds)`` final G."""
    return {
        reward: np.array([final_g(results[cell_key(preset, reward, o)]) for o in overrides])
        for reward in rewards
    }


def analyse_radius(
    results: Mapping[str, dict[str, Any]],
    preset: str,
    radii: Sequence[float],
    run_dir: Path,
    labels: Mapping[str, str] | None = None,
) -> tuple[dict[str, Path], list[Claim], Section]:
    """Figure, claims and report section of the radius sweep.

    The claims, each paired by seed (the same seeds train every cell):
    D > G at every finite radius; G loses performance from r_c = ∞ to the middle radius of the
    sweep; G recovers from the middle radius to the smallest; P is flat (the interval of
    P(∞) − P(smallest) contains 0); D is robust (its drop from ∞ to the smallest radius is
    smaller than G's drop from ∞ to the middle radius). Every claim carries ``labels`` and
    ``preset``.
    """
    where = {"preset": preset, **(labels or {})}
    radii = sorted(radii)
    finals = _finals(results, preset, RADIUS_REWARDS, [radius_overrides(r) for r in radii])
    finite = [r for r in radii if not math.isinf(r)]
    shown = np.array([r if not math.isinf(r) else 2.0 * max(finite, default=1.0) for r in radii])
    figure = plots.sweep_plot(
        shown,
        {SHORT_NAMES[r]: f for r, f in finals.items()},
        run_dir / "figures" / f"final_G_vs_radius_{preset}.png",
        title=f"{preset}: final G vs communication radius (rightmost point: r_c = ∞)",
        xlabel="communication radius r_c",
        ylabel="system objective G",
        log_x=True,
    )
    write_csv(
        run_dir / "results" / f"radius_sweep_{preset}.csv",
        ["preset", "communication_radius", "reward", "seed", "final_G"],
        (
            [preset, f"{r:g}", reward, seed, float(v)]
            for reward, table in finals.items()
            for r, row in zip(radii, table, strict=True)
            for seed, v in enumerate(row)
        ),
    )
    g, p, d = finals["global"], finals["local"], finals["difference"]
    i_inf, i_small, i_mid = len(radii) - 1, 0, (len(radii) - 1) // 2
    claims = [
        Claim.paired(
            d[i],
            g[i],
            f"D > G at r_c = {radii[i]:g}",
            "D stays above T(G) under restricted communication (Fig. 11)",
            quantity=QUANTITY,
            rule=BEATS,
            labels=where,
        )
        for i in range(len(radii))
        if not math.isinf(radii[i])
    ]
    if len(radii) >= 3 and math.isinf(radii[-1]):
        mid, small = f"{radii[i_mid]:g}", f"{radii[i_small]:g}"
        claims += [
            Claim.paired(
                g[i_inf],
                g[i_mid],
                f"G(∞) > G({mid})",
                "T(G) loses performance as the radius shrinks (Fig. 11)",
                quantity=QUANTITY,
                rule=BEATS,
                labels=where,
            ),
            Claim.paired(
                g[i_small],
                g[i_mid],
                f"G({small}) > G({mid})",
                "T(G) recovers slightly at very small radii (Fig. 11)",
                quantity=QUANTITY,
                rule=BEATS,
                labels=where,
            ),
            Claim.paired(
                g[i_inf] - g[i_mid],
                d[i_inf] - d[i_small],
                f"G's drop ∞→{mid} > D's drop ∞→{small}",
                "D is robust to a reduced communication radius (Fig. 11)",
                quantity=f"drop of {QUANTITY}",
                rule=BEATS,
                labels=where,
            ),
            Claim.paired(
                p[i_inf],
                p[i_small],
                f"P(∞) = P({small})",
                "P is flat (Fig. 11)",
                quantity=QUANTITY,
                rule=FLAT,
                labels=where,
            ),
        ]
    header = ["r_c", *(f"{SHORT_NAMES[r]} IQM [95 % CI]" for r in RADIUS_REWARDS)]
    rows = []
    for i, r in enumerate(radii):
        cells = []
        for reward in RADIUS_REWARDS:
            low, high = bootstrap_ci(finals[reward][i])
            cells.append(f"{iqm(finals[reward][i]):.2f} [{float(low):.2f}, {float(high):.2f}]")
        rows.append([f"{r:g}", *cells])
    section = Section(
        f"Communication-radius sweep (`{preset}`)",
        [
            *markdown_table(header, rows),
            "",
            f"Per seed: `results/radius_sweep_{preset}.csv`.",
        ],
    )
    return {f"final G vs radius, {preset}": figure}, claims, section


def analyse_team(
    results: Mapping[str, dict[str, Any]],
    preset: str,
    team_sizes: Sequence[int],
    run_dir: Path,
    seed: int = 0,
    labels: Mapping[str, str] | None = None,
) -> tuple[dict[str, Path], list[Claim], Section]:
    """Figure, claims and report section of the team-size sweep.

    Claims: D > G at every team size (paired by seed), and D's relative advantage over G grows
    from the smallest to the largest team — a bootstrap (seeds resampled independently within
    each size) of ``(D/G − 1)(largest) − (D/G − 1)(smallest)`` of the means, above 0. Every
    claim carries ``labels`` and ``preset``.
    """
    where = {"preset": preset, **(labels or {})}
    sizes = sorted(team_sizes)
    finals = _finals(results, preset, TEAM_REWARDS, [team_overrides(preset, n) for n in sizes])
    figure = plots.sweep_plot(
        np.array(sizes, np.float64),
        {SHORT_NAMES[r]: f for r, f in finals.items()},
        run_dir / "figures" / f"final_G_vs_team_size_{preset}.png",
        title=f"{preset}: final G vs number of rovers",
        xlabel="rovers",
        ylabel="system objective G",
        log_x=True,
    )
    write_csv(
        run_dir / "results" / f"team_sweep_{preset}.csv",
        ["preset", "n_rovers", "reward", "seed", "final_G"],
        (
            [preset, n, reward, s, float(v)]
            for reward, table in finals.items()
            for n, row in zip(sizes, table, strict=True)
            for s, v in enumerate(row)
        ),
    )
    g, d = finals["global"], finals["difference"]
    claims = [
        Claim.paired(
            d[i],
            g[i],
            f"D > G with {n} rovers",
            "D beats T(G) (up to 400 % with larger teams)",
            quantity=QUANTITY,
            rule=BEATS,
            labels=where,
        )
        for i, n in enumerate(sizes)
    ]
    header = ["rovers", *(f"{SHORT_NAMES[r]} IQM" for r in TEAM_REWARDS), "D − G (mean, 95 % CI)"]
    rows = []
    for i, n in enumerate(sizes):
        claim = claims[i]
        diff = format_ci(*_measured(claim), 2)
        rel = "—" if claim.relative_pct is None else f"{claim.relative_pct:+.0f} %"
        rows.append([n, *(f"{iqm(finals[r][i]):.2f}" for r in TEAM_REWARDS), f"{diff} ({rel})"])
    if len(sizes) >= 2:
        growth, low, high = relative_gain_growth(d[0], g[0], d[-1], g[-1], seed=seed)
        small = float(np.mean(d[0]) / np.mean(g[0]) - 1.0)
        large = float(np.mean(d[-1]) / np.mean(g[-1]) - 1.0)
        claims.append(
            Claim.from_interval(
                f"(D/G − 1) grows {sizes[0]} → {sizes[-1]} rovers",
                "D's advantage over G grows with the number of rovers",
                statistic=f"D/G − 1 of the seed means of {QUANTITY}: {large:.3f} with "
                f"{sizes[-1]} rovers minus {small:.3f} with {sizes[0]}; 2000 bootstrap "
                "resamples of the seeds within each size",
                estimate=growth,
                ci_low=low,
                ci_high=high,
                rule=BEATS,
                n_seeds=int(g.shape[1]),
                labels=where,
            )
        )
    section = Section(
        f"Team-size sweep (`{preset}`)",
        [*markdown_table(header, rows), "", f"Per seed: `results/team_sweep_{preset}.csv`."],
    )
    return {f"final G vs team size, {preset}": figure}, claims, section


def _measured(claim: Claim) -> tuple[float, float, float]:
    """``(estimate, ci_low, ci_high)`` of a measured claim."""
    if claim.estimate is None or claim.ci_low is None or claim.ci_high is None:
        raise ValueError(f"claim {claim.statement!r} was not measured")
    return claim.estimate, claim.ci_low, claim.ci_high


def relative_gain_growth(
    d_small: np.ndarray,
    g_small: np.ndarray,
    d_large: np.ndarray,
    g_large: np.ndarray,
    n_boot: int = 2000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``(D/G − 1)`` of the means at the large size minus at the small size, with a 95 % CI.

    Args:
        d_small, g_small: ``(n_seeds,)`` final G of D and G at the small size (paired by seed).
        d_large, g_large: the same at the large size.
        n_boot: bootstrap resamples (seeds resampled within each size, pairs kept).
        seed: NumPy generator seed.

    Returns:
        ``(estimate, low, high)``.
    """
    rng = np.random.default_rng(seed)

    def gain(d: np.ndarray, g: np.ndarray, idx: np.ndarray) -> np.ndarray:
        return np.mean(d[idx], axis=-1) / np.mean(g[idx], axis=-1) - 1.0

    n_s, n_l = len(d_small), len(d_large)
    idx_s = rng.integers(0, n_s, (n_boot, n_s))
    idx_l = rng.integers(0, n_l, (n_boot, n_l))
    dist = gain(d_large, g_large, idx_l) - gain(d_small, g_small, idx_s)
    estimate = float(
        gain(d_large, g_large, np.arange(n_l)) - gain(d_small, g_small, np.arange(n_s))
    )
    low, high = np.quantile(dist, [0.025, 0.975])
    return estimate, float(low), float(high)

"""Reproduction ``rover-alignment`` (seed 000, Figs. 9–10): alignment/sensitivity of P, G, D, D(PO).

The document visualises, for the four rewards, how often a rover's reward moves with the system
objective (alignment) and how much more it reacts to the rover's own actions than to the others'
(sensitivity): P is highly sensitive but poorly aligned in the centre of the state space, G is
aligned but insensitive, D is high on both and D(PO) (D at a communication radius of 10) is
slightly less aligned; in the x–y plane D(PO) builds "aligned bridges" towards the high-value
POI where P is anti-aligned.

Here states are sampled from trained teams (short CCEA runs with G and D on ``paper-fig4``) and
untrained teams (random networks); at a random step one rover is picked and, open loop, either
its own actions from that step on or the other rovers' are replaced by uniform random actions
(the rest replayed unchanged). The estimator of :mod:`spacemarl.credit.alignment` turns the
pairs into alignment and sensitivity; the report bins them as Fig. 9 (the rover's summed POI
and rover sensors) and Fig. 10 (its x–y position) and checks the document's statements with
bootstrap intervals over the sampled states.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.ccea import CCEA, CCEAConfig
from spacemarl.algos.common.rollout import record_episode, team_act
from spacemarl.analysis.provenance import provenance_markdown
from spacemarl.analysis.report import (
    figures_markdown,
    format_ci,
    markdown_table,
    write_csv,
)
from spacemarl.core.registry import make
from spacemarl.credit.alignment import (
    DEFAULT_TOLERANCE,
    AlignmentResult,
    env_objective,
    env_reward,
    sample_values,
    select,
    summarize,
)
from spacemarl.credit.structures import SHORT_NAMES
from spacemarl.envs.rover import RoverEnv, RoverParams, RoverSummary
from spacemarl.experiments.rover_coupling import ccea_cell, collect_policies
from spacemarl.experiments.runs import begin_run
from spacemarl.experiments.training import load_policies
from spacemarl.runner import Cell, cell_dir, run_grid
from spacemarl.storage import write_text_atomic
from spacemarl.style import STYLE, save_figure

Array = jax.Array

NAME = "rover-alignment"
PRESET = "paper-fig4"
REWARDS: tuple[str, ...] = ("local", "global", "difference", "difference_po")
TRAIN_REWARDS: tuple[str, ...] = ("global", "difference")
LOG_CAP = 6.0  # |log10 L| beyond this (and ±inf) is capped in differences and figures
FIG9_CAP = 2.0  # brightness of a sensitivity symbol saturates at |log10 L| = 2


@dataclass(frozen=True)
class Size:
    """How big a run of this reproduction is."""

    seeds: int  # CCEA seeds per training reward (each seed's champion team is sampled)
    population: int
    generations: int
    chunk: int
    eval_episodes: int
    untrained_teams: int
    samples_per_team: int  # sampled states (episode, step, rover) per team
    perturbations: int  # K own and K others' perturbations per sampled state
    batch: int = 128  # sampled states per jitted batch
    communication_radius: float = 10.0  # D(PO)'s r_c (the document's Fig. 9–10 setting)
    feature_bins: int = 6
    xy_bins: int = 10


SIZES: dict[str, Size] = {
    "smoke": Size(
        seeds=2,
        population=4,
        generations=2,
        chunk=2,
        eval_episodes=2,
        untrained_teams=2,
        samples_per_team=8,
        perturbations=2,
        batch=16,
        feature_bins=3,
        xy_bins=4,
    ),
    "quick": Size(
        seeds=4,
        population=16,
        generations=60,
        chunk=30,
        eval_episodes=4,
        untrained_teams=8,
        samples_per_team=64,
        perturbations=6,
    ),
    "medium": Size(  # ≤ 20 minutes on 2 cores
        seeds=8,
        population=16,
        generations=120,
        chunk=40,
        eval_episodes=4,
        untrained_teams=16,
        samples_per_team=128,
        perturbations=8,
    ),
    "full": Size(
        seeds=16,
        population=50,
        generations=1000,
        chunk=100,
        eval_episodes=16,
        untrained_teams=32,
        samples_per_team=1024,
        perturbations=16,
        feature_bins=8,
        xy_bins=16,
    ),
}


@dataclass
class Outcome:
    """What a run produced: the estimate per reward, the sampled features and the claims."""

    run_dir: Path
    results: dict[str, AlignmentResult]  # reward -> per-sample values and summary
    features: dict[str, np.ndarray]  # name -> (S,) (same states for every reward)
    claims: list[dict[str, Any]]


# -- sampling perturbed episodes -------------------------------------------------------------
def perturbed_positions(
    env: RoverEnv,
    params: RoverParams,
    positions: Array,
    headings: Array,
    alive: Array,
    changed: Array,
    start: Array,
    actions: Array,
) -> Array:
    """Replay an episode open loop; the ``changed`` rovers follow ``actions`` after ``start``.

    Args:
        env, params: the rover domain.
        positions: ``(T + 1, N, 2)`` recorded positions (index 0 = the start).
        headings: ``(T + 1, N)`` recorded headings.
        alive: ``(T + 1, N) bool`` recorded alive flags.
        changed: ``(N,) bool`` rovers whose actions are replaced.
        start: ``() int32`` the perturbed step ``t0``: moves ``t0 + 1 .. T`` are replaced.
        actions: ``(T, N, 2)`` the replacement actions of move ``t`` at row ``t − 1``.

    Returns:
        ``(T + 1, N, 2)``: the changed rovers' new positions, every other rover's recorded ones.
    """

    def body(carry: tuple[Array, Array], t: Array) -> tuple[tuple[Array, Array], Array]:
        pos, head = carry
        new_pos, new_head = env.move(pos, head, actions[t - 1], alive[t], params)
        use = changed & (t > start)
        pos = jnp.where(use[:, None], new_pos, positions[t])
        head = jnp.where(use, new_head, headings[t])
        return (pos, head), pos

    steps = jnp.arange(1, positions.shape[0])
    _, moved = jax.lax.scan(body, (positions[0], headings[0]), steps)
    return jnp.concatenate([positions[:1], moved], axis=0)


def sample_state(
    env: RoverEnv,
    params: RoverParams,
    summary_params: RoverParams,
    algo: CCEA,
    team: Array,
    key: Array,
    n_perturbations: int,
) -> tuple[RoverSummary, RoverSummary, RoverSummary, Array, Array]:
    """One sampled state with its own and others' perturbations.

    Plays one episode of ``team (N, num_params)``, draws a step ``t0`` in ``0 .. T − 1`` and a
    rover ``i``, and replaces, open loop, either rover ``i``'s actions from ``t0`` on or every
    other rover's by uniform random actions in ``[−1, 1]²``.

    Returns:
        base summary; own perturbations ``(K, …)``; others' perturbations ``(K, …)``; the rover
        ``() int32``; features ``(5,)`` = (summed POI sensor, summed rover sensor, x, y, t0) of
        rover ``i`` at step ``t0``.
    """
    k_episode, k_step, k_agent, k_self, k_others = jax.random.split(key, 5)
    states, _ = record_episode(env, params, team_act(algo.team_policy(team)), k_episode)
    n, horizon = env.num_agents, env.max_steps
    start = jax.random.randint(k_step, (), 0, horizon)
    agent = jax.random.randint(k_agent, (), 0, n)
    mine = jnp.arange(n) == agent

    def summarise(positions: Array) -> RoverSummary:
        return env.summary(
            positions[1:],
            states.alive[1:],
            states.poi_positions[0],
            states.poi_values[0],
            summary_params,
        )

    def perturb(k: Array, changed: Array) -> RoverSummary:
        actions = jax.random.uniform(k, (horizon, n, 2), minval=-1.0, maxval=1.0)
        moved = perturbed_positions(
            env, params, states.positions, states.headings, states.alive, changed, start, actions
        )
        return summarise(moved)

    own = jax.vmap(lambda k: perturb(k, mine))(jax.random.split(k_self, n_perturbations))
    others = jax.vmap(lambda k: perturb(k, ~mine))(jax.random.split(k_others, n_perturbations))
    at_start = jax.tree_util.tree_map(lambda x: x[start], states)
    reading = env.sense(at_start, params)[agent]  # (2 · n_sectors,)
    sectors = env.n_sectors
    features = jnp.stack(
        [
            jnp.sum(reading[sectors:]),
            jnp.sum(reading[:sectors]),
            at_start.positions[agent, 0],
            at_start.positions[agent, 1],
            start.astype(jnp.float32),
        ]
    )
    return summarise(states.positions), own, others, agent, features


FEATURES: tuple[str, ...] = ("poi_sensor", "rover_sensor", "x", "y", "step")


# -- the cells -------------------------------------------------------------------------------
def alignment_cell(
    cell_dir: Path,
    *,
    preset: str,
    reward: str,
    policies: list[str],
    untrained_teams: int,
    samples_per_team: int,
    perturbations: int,
    batch: int,
    communication_radius: float,
    tolerance: float = DEFAULT_TOLERANCE,
    seed: int = 0,
) -> dict[str, Any]:
    """Runner cell: alignment and sensitivity of ``reward`` on states of trained/untrained teams.

    The sampled states depend only on the teams and ``seed``, so every reward's cell sees the
    same states and perturbations (the comparisons are paired by sample). Writes
    ``samples.npz`` (per-sample counts, changes, features and team source) under ``cell_dir``.

    Returns:
        the summary of :class:`~spacemarl.credit.alignment.AlignmentResult` (all samples) plus
        ``trained`` and ``untrained`` summaries and ``samples_file`` (the file name).
    """
    env, params = make("rover-v0", preset)
    assert isinstance(env, RoverEnv) and isinstance(params, RoverParams)
    algo = CCEA(env, CCEAConfig())
    teams, sources = [], []
    for path in policies:
        loaded = load_policies(path)
        if loaded.teams.shape[1:] != (env.num_agents, algo.network.num_params):
            raise ValueError(f"{path}: teams of shape {loaded.teams.shape} do not fit {preset}")
        teams.append(np.asarray(loaded.teams))
        sources += [str(loaded.spec.overrides.get("reward", "trained"))] * loaded.teams.shape[0]
    init_key = jax.random.fold_in(jax.random.PRNGKey(seed), 1)
    shape = (untrained_teams, env.num_agents, algo.network.num_params)
    teams.append(np.asarray(algo.config.init_std * jax.random.normal(init_key, shape)))
    sources += ["untrained"] * untrained_teams
    all_teams = jnp.asarray(np.concatenate(teams))
    n_samples = all_teams.shape[0] * samples_per_team
    team_of = np.repeat(np.arange(all_teams.shape[0]), samples_per_team)
    sample_keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.PRNGKey(seed), s))(
        jnp.arange(n_samples)
    )
    summary_params = dataclasses.replace(params, communication_radius=communication_radius)
    reward_fn = env_reward(env, reward)
    objective_fn = env_objective(env)

    @jax.jit
    def run_batch(batch_teams: Array, keys: Array) -> tuple[Array, ...]:
        base, own, others, agent, features = jax.vmap(
            lambda t, k: sample_state(env, params, summary_params, algo, t, k, perturbations)
        )(batch_teams, keys)
        values = sample_values(reward_fn, objective_fn, base, own, others, agent, tolerance)
        return (*values, agent, features)

    outputs: list[list[np.ndarray]] = []
    for begin in range(0, n_samples, batch):
        index = np.arange(begin, begin + batch) % n_samples  # the last batch wraps (same shape)
        out = run_batch(all_teams[team_of[index]], sample_keys[index])
        keep = min(batch, n_samples - begin)
        outputs.append([np.asarray(o)[:keep] for o in out])
    aligned, counted, left_out, own_change, others_change, agent, features = (
        np.concatenate(parts) for parts in zip(*outputs, strict=True)
    )
    source = np.asarray(sources)[team_of]
    result = summarize(aligned, counted, left_out, own_change, others_change, tolerance)
    samples = cell_dir / "samples.npz"
    np.savez(
        samples,
        aligned=aligned,
        counted=counted,
        left_out=left_out,
        self_change=own_change,
        others_change=others_change,
        agent=agent,
        features=features,
        source=source,
        team=team_of,
    )
    trained = source != "untrained"
    return {
        **result.to_summary(),
        "trained": select(result, trained, tolerance).to_summary(),
        "untrained": select(result, ~trained, tolerance).to_summary(),
        "samples_file": samples.name,
        "tolerance": tolerance,
    }


def training_cells(size: Size) -> list[Cell]:
    """Short CCEA runs on the preset (one cell per training reward, seeds vmapped)."""
    return [
        Cell(
            key=f"train-{PRESET}-{reward}",
            fn=f"{ccea_cell.__module__}:{ccea_cell.__name__}",
            kwargs={
                "preset": PRESET,
                "reward": reward,
                "seeds": size.seeds,
                "population": size.population,
                "generations": size.generations,
                "chunk": size.chunk,
                "eval_episodes": size.eval_episodes,
            },
        )
        for reward in TRAIN_REWARDS
    ]


def estimation_cells(size: Size, policies: list[str]) -> list[Cell]:
    """One alignment cell per evaluated reward; all sample the same states."""
    return [
        Cell(
            key=f"alignment-{PRESET}-{reward}",
            fn=f"{__name__}:alignment_cell",
            kwargs={
                "preset": PRESET,
                "reward": reward,
                "policies": policies,
                "untrained_teams": size.untrained_teams,
                "samples_per_team": size.samples_per_team,
                "perturbations": size.perturbations,
                "batch": size.batch,
                "communication_radius": size.communication_radius,
            },
        )
        for reward in REWARDS
    ]


# -- analysis --------------------------------------------------------------------------------
def capped_log_sensitivity(sensitivity: np.ndarray) -> np.ndarray:
    """``log10 L`` clipped to ``[−LOG_CAP, LOG_CAP]`` (``±inf`` become the caps; NaN stays)."""
    with np.errstate(divide="ignore"):
        logs = np.log10(np.asarray(sensitivity, np.float64))
    return np.clip(logs, -LOG_CAP, LOG_CAP)


def _bootstrap(statistic: Any, n: int, n_boot: int = 2000, seed: int = 0) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    draws = np.array([statistic(rng.integers(0, n, n)) for _ in range(n_boot)])
    low, high = np.nanquantile(draws, [0.025, 0.975])
    return float(low), float(high)


def alignment_difference(
    better: AlignmentResult, worse: AlignmentResult, mask: np.ndarray | None = None, seed: int = 0
) -> tuple[float, float, float]:
    """``F(better) − F(worse)`` (pooled fractions) with a 95 % bootstrap over sampled states.

    Both results must come from the same sampled states (resampled jointly).
    """
    arrays = [
        np.asarray(x, np.float64)
        for x in (better.aligned, better.counted, worse.aligned, worse.counted)
    ]
    if mask is not None:
        arrays = [a[np.asarray(mask, bool)] for a in arrays]
    a_aligned, a_counted, b_aligned, b_counted = arrays

    def statistic(index: np.ndarray) -> float:
        a = a_aligned[index].sum() / max(a_counted[index].sum(), 1.0)
        b = b_aligned[index].sum() / max(b_counted[index].sum(), 1.0)
        return float(a - b)

    point = statistic(np.arange(len(a_aligned)))
    low, high = _bootstrap(statistic, len(a_aligned), seed=seed)
    return point, low, high


def sensitivity_difference(
    better: AlignmentResult, worse: AlignmentResult, seed: int = 0
) -> tuple[float, float, float]:
    """Median capped ``log10 L`` of ``better`` minus ``worse``, bootstrap over sampled states."""
    a = capped_log_sensitivity(np.asarray(better.sensitivity))
    b = capped_log_sensitivity(np.asarray(worse.sensitivity))

    def statistic(index: np.ndarray) -> float:
        return float(np.nanmedian(a[index]) - np.nanmedian(b[index]))

    point = statistic(np.arange(len(a)))
    low, high = _bootstrap(statistic, len(a), seed=seed)
    return point, low, high


def claims_table(
    results: dict[str, AlignmentResult], features: dict[str, np.ndarray], world_width: float
) -> list[dict[str, Any]]:
    """The document's statements about Figs. 9–10 against the estimates."""
    rows: list[dict[str, Any]] = []
    for reward in ("global", "difference"):
        res = results[reward]
        value = float(res.mean_alignment)
        misaligned = int(np.sum(np.asarray(res.counted) - np.asarray(res.aligned)))
        rows.append(
            {
                "claim": f"F({SHORT_NAMES[reward]}) = 1",
                "document": f"{SHORT_NAMES[reward]} is perfectly aligned (factored)",
                "measured": f"F = {value:.4f}, {misaligned} misaligned of "
                f"{int(res.pairs_counted)} pairs",
                "mean_difference": value - 1.0,
                "ci_low": value - 1.0,
                "ci_high": value - 1.0,
                "holds": misaligned == 0,
            }
        )
    middle = (features["x"] > world_width / 3) & (features["x"] < 2 * world_width / 3)
    comparisons = (
        ("difference", "local", None, "F(D) > F(P)", "P is poorly aligned in the centre (Fig. 9)"),
        ("global", "local", None, "F(G) > F(P)", "P is poorly aligned, G aligned (Fig. 9)"),
        (
            "difference",
            "difference_po",
            None,
            "F(D) > F(D(PO))",
            "D(PO): a slight drop in alignment (Fig. 9)",
        ),
        (
            "difference_po",
            "local",
            None,
            "F(D(PO)) > F(P)",
            "D(PO) stays aligned where P is not (Fig. 9)",
        ),
        (
            "difference_po",
            "local",
            middle,
            "F(D(PO)) > F(P), middle third of x",
            "aligned bridges of D(PO) towards the big POI where P is anti-aligned (Fig. 10)",
        ),
    )
    for better, worse, mask, claim, document in comparisons:
        point, low, high = alignment_difference(results[better], results[worse], mask)
        rows.append(
            {
                "claim": claim,
                "document": document,
                "measured": f"{_pooled(results[better], mask):.3f} vs "
                f"{_pooled(results[worse], mask):.3f}",
                "mean_difference": point,
                "ci_low": low,
                "ci_high": high,
                "holds": bool(low > 0),
            }
        )
    for better, worse, claim, document in (
        ("local", "difference", "L(P) > L(D)", "P is the most sensitive (infinite)"),
        ("local", "global", "L(P) > L(G)", "P is highly sensitive, G insensitive (Fig. 9)"),
        ("difference", "global", "L(D) > L(G)", "D is highly sensitive, G is not (Fig. 9)"),
        (
            "difference_po",
            "global",
            "L(D(PO)) > L(G)",
            "D(PO)'s sensitivity remains strong everywhere (Fig. 9)",
        ),
    ):
        point, low, high = sensitivity_difference(results[better], results[worse])
        rows.append(
            {
                "claim": claim,
                "document": document,
                "measured": f"median L {_median(results[better])} vs {_median(results[worse])}",
                "mean_difference": point,
                "ci_low": low,
                "ci_high": high,
                "holds": bool(low > 0),
            }
        )
    return rows


def _pooled(result: AlignmentResult, mask: np.ndarray | None) -> float:
    keep = np.ones(result.aligned.shape, bool) if mask is None else np.asarray(mask, bool)
    counted = np.asarray(result.counted)[keep].sum()
    return float(np.asarray(result.aligned)[keep].sum() / max(counted, 1))


def _median(result: AlignmentResult) -> str:
    value = float(result.median_sensitivity)
    return "∞" if np.isinf(value) else f"{value:.3g}"


def binned_alignment(
    result: AlignmentResult, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]
) -> np.ndarray:
    """Pooled alignment per bin ``shape`` (NaN where no pair was counted)."""
    aligned = np.zeros(shape)
    counted = np.zeros(shape)
    np.add.at(aligned, (rows, cols), np.asarray(result.aligned))
    np.add.at(counted, (rows, cols), np.asarray(result.counted))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counted > 0, aligned / np.maximum(counted, 1), np.nan)


def binned_log_sensitivity(
    result: AlignmentResult, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]
) -> np.ndarray:
    """Median capped ``log10 L`` per bin (NaN where no sample has a defined L)."""
    logs = capped_log_sensitivity(np.asarray(result.sensitivity))
    out = np.full(shape, np.nan)
    for r in range(shape[0]):
        for c in range(shape[1]):
            values = logs[(rows == r) & (cols == c)]
            values = values[~np.isnan(values)]
            if values.size:
                out[r, c] = np.median(values)
    return out


def quantile_bins(values: np.ndarray, n_bins: int) -> np.ndarray:
    """Equal-count bin index ``(S,) int`` in ``0 .. n_bins − 1`` (ties share a bin)."""
    edges = np.quantile(values, np.linspace(0, 1, n_bins + 1)[1:-1])
    return np.searchsorted(edges, values, side="right").astype(int)


def _subplots(n_rows: int, n_cols: int, figsize: tuple[float, float]) -> tuple[Any, Any]:
    with plt.rc_context(STYLE):
        return plt.subplots(n_rows, n_cols, figsize=figsize, squeeze=False)


def _draw_symbols(ax: Any, signed: np.ndarray, brightness: np.ndarray) -> None:
    """A ``+``/``−`` per bin (``signed`` > 0 / < 0), white with ``brightness`` in [0, 1]."""
    ax.set_facecolor("0.08")
    n_rows, n_cols = signed.shape
    for r in range(n_rows):
        for c in range(n_cols):
            if np.isnan(signed[r, c]):
                continue
            level = float(np.clip(brightness[r, c], 0.0, 1.0))
            shade = 0.2 + 0.8 * level
            symbol = "+" if signed[r, c] > 0 else "−"
            ax.text(
                c,
                r,
                symbol,
                ha="center",
                va="center",
                fontsize=11,
                fontweight="bold",
                color=(shade, shade, shade),
            )
    ax.set_xlim(-0.5, n_cols - 0.5)
    ax.set_ylim(-0.5, n_rows - 0.5)
    ax.set_xticks([])
    ax.set_yticks([])


def figure_state_space(
    results: dict[str, AlignmentResult], features: dict[str, np.ndarray], n_bins: int, path: Path
) -> Path:
    """Seed Fig. 9: per reward, alignment and sensitivity binned by "more POIs" × "more rovers".

    Bins are equal-count bins of the rover's summed POI sensor (x) and rover sensor (y) at the
    perturbed step. Alignment: ``+`` when F > ½, brightness ``|F − ½| / ½``; sensitivity:
    ``+`` when L > 1, brightness ``min(|log10 L|, 2) / 2``.
    """
    cols = quantile_bins(features["poi_sensor"], n_bins)
    rows = quantile_bins(features["rover_sensor"], n_bins)
    shape = (n_bins, n_bins)
    fig, grid = _subplots(len(results), 2, (5.2, 2.4 * len(results)))
    for index, (reward, result) in enumerate(results.items()):
        alignment = binned_alignment(result, rows, cols, shape)
        logs = binned_log_sensitivity(result, rows, cols, shape)
        _draw_symbols(grid[index, 0], alignment - 0.5, np.abs(alignment - 0.5) / 0.5)
        _draw_symbols(grid[index, 1], logs, np.minimum(np.abs(logs), FIG9_CAP) / FIG9_CAP)
        grid[index, 0].set_ylabel(f"{SHORT_NAMES[reward]}\nmore rovers →")
    for column, title in enumerate(("alignment", "sensitivity")):
        grid[0, column].set_title(title)
        grid[-1, column].set_xlabel("more POIs →")
    return save_figure(fig, path)


def figure_plane(
    results: dict[str, AlignmentResult],
    features: dict[str, np.ndarray],
    n_bins: int,
    params: RoverParams,
    path: Path,
) -> Path:
    """Seed Fig. 10: alignment binned by the rover's x–y position, POIs drawn on top."""
    width, height = float(params.world_width), float(params.world_height)
    cols = np.clip((features["x"] / width * n_bins).astype(int), 0, n_bins - 1)
    rows = np.clip((features["y"] / height * n_bins).astype(int), 0, n_bins - 1)
    shape = (n_bins, n_bins)
    poi_positions = np.asarray(params.poi_positions)
    poi_values = np.asarray(params.poi_values)
    fig, grid = _subplots(1, len(results), (3.0 * len(results), 3.2))
    axes = grid[0]
    for ax, (reward, result) in zip(axes, results.items(), strict=True):
        alignment = binned_alignment(result, rows, cols, shape)
        _draw_symbols(ax, alignment - 0.5, np.abs(alignment - 0.5) / 0.5)
        scale = n_bins / width
        ax.scatter(
            poi_positions[:, 0] * scale - 0.5,
            poi_positions[:, 1] * n_bins / height - 0.5,
            s=12 + 12 * poi_values,
            facecolors="none",
            edgecolors="tab:green",
            linewidths=1.2,
        )
        ax.set_aspect("equal")
        ax.set_title(f"{SHORT_NAMES[reward]} alignment")
        ax.set_xlabel("x →")
    axes[0].set_ylabel("y →")
    return save_figure(fig, path)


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
    """Run the reproduction at ``size_name`` and write ``<out_root>/rover-alignment/<timestamp>/``.

    ``run_dir`` continues an earlier run folder instead (finished cells are not rerun).
    """
    size, folder, info = begin_run(
        NAME, SIZES, size_name, out_root, run_dir=run_dir, command=command, backend=backend
    )
    train = training_cells(size)
    config: dict[str, Any] = {
        "name": NAME,
        "size": size_name,
        "settings": asdict(size),
        "provenance": info,
    }
    write_text_atomic(folder / "config.json", json.dumps(config, indent=2))
    started = time.perf_counter()
    trained = run_grid(train, folder, backend=backend, workers=workers, progress=progress)
    collect_policies(folder, train, trained)
    policies = [str((cell_dir(folder, c.key) / trained[c.key]["policy"]).resolve()) for c in train]
    estimate = estimation_cells(size, policies)
    estimates = run_grid(estimate, folder, backend=backend, workers=workers, progress=progress)
    elapsed = time.perf_counter() - started
    config["cells"] = [c.to_json() for c in train + estimate]
    write_text_atomic(folder / "config.json", json.dumps(config, indent=2))

    results: dict[str, AlignmentResult] = {}
    features: dict[str, np.ndarray] = {}
    sources = np.zeros(0)
    for cell in estimate:
        reward = cell.kwargs["reward"]
        summary = estimates[cell.key]
        with np.load(cell_dir(folder, cell.key) / summary["samples_file"]) as stored:
            results[reward] = summarize(
                stored["aligned"],
                stored["counted"],
                stored["left_out"],
                stored["self_change"],
                stored["others_change"],
                summary["tolerance"],
            )
            features = {name: stored["features"][:, i] for i, name in enumerate(FEATURES)}
            sources = stored["source"]
    _, params = make("rover-v0", PRESET)
    claims = claims_table(results, features, float(params.world_width))
    _write_results(folder, results, features, sources, estimates, estimate, claims)
    fig_dir = folder / "figures"
    figures = {
        "Fig. 9: alignment and sensitivity over more POIs × more rovers": figure_state_space(
            results, features, size.feature_bins, fig_dir / "fig9_state_space.png"
        ),
        "Fig. 10: alignment in the x–y plane": figure_plane(
            results, features, size.xy_bins, params, fig_dir / "fig10_plane.png"
        ),
    }
    finals = {c.kwargs["reward"]: trained[c.key]["final_G"] for c in train}
    report = _report(
        info,
        size_name,
        size,
        results,
        estimates,
        estimate,
        claims,
        figures,
        folder,
        finals,
        elapsed,
    )
    write_text_atomic(folder / "report.md", report)
    return Outcome(folder, results, features, claims)


def _write_results(
    run_dir: Path,
    results: dict[str, AlignmentResult],
    features: dict[str, np.ndarray],
    sources: np.ndarray,
    estimates: dict[str, Any],
    cells: list[Cell],
    claims: list[dict[str, Any]],
) -> None:
    out = run_dir / "results"
    header = ["reward", "sample", "source", *FEATURES]
    header += ["aligned", "counted", "left_out", "self_change", "others_change", "sensitivity"]
    write_csv(
        out / "samples.csv",
        header,
        [
            [
                reward,
                s,
                str(sources[s]),
                *(float(features[f][s]) for f in FEATURES),
                int(res.aligned[s]),
                int(res.counted[s]),
                int(res.left_out[s]),
                float(res.self_change[s]),
                float(res.others_change[s]),
                float(res.sensitivity[s]),
            ]
            for reward, res in results.items()
            for s in range(res.aligned.shape[0])
        ],
    )
    summary = {c.kwargs["reward"]: estimates[c.key] for c in cells}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    write_text_atomic(out / "claims.json", json.dumps(claims, indent=2))


def _report(
    info: dict[str, Any],
    size_name: str,
    size: Size,
    results: dict[str, AlignmentResult],
    estimates: dict[str, Any],
    cells: list[Cell],
    claims: list[dict[str, Any]],
    figures: dict[str, Path],
    run_dir: Path,
    finals: dict[str, list[float]],
    elapsed: float,
) -> str:
    n_teams = size.seeds * len(TRAIN_REWARDS) + size.untrained_teams
    lines = [f"# {NAME} — alignment and sensitivity of P, G, D and D(PO) ({size_name})", ""]
    lines.append(provenance_markdown(info))
    trained_g = ", ".join(f"{SHORT_NAMES[r]}-trained {np.mean(v):.2f}" for r, v in finals.items())
    lines += [
        "## Setting",
        "",
        f"- preset `{PRESET}` (the document's Fig. 4 layout), full observability for the "
        f"rollouts; D(PO) at a communication radius of {size.communication_radius:g} "
        "(the document's setting for Figs. 9–10)",
        f"- teams: {size.seeds} CCEA champions per training reward "
        f"({', '.join(SHORT_NAMES[r] for r in TRAIN_REWARDS)}; population {size.population}, "
        f"{size.generations} generations; mean final G: {trained_g}) and "
        f"{size.untrained_teams} untrained teams (random networks): {n_teams} teams",
        f"- {size.samples_per_team} sampled states per team "
        f"({n_teams * size.samples_per_team} in all), each with {size.perturbations} own and "
        f"{size.perturbations} others' open-loop perturbations (uniform random actions from the "
        "perturbed step on); the same states for every reward",
        f"- changes below {DEFAULT_TOLERANCE:g} count as 0; wall-clock of this call "
        f"{elapsed:.1f} s (cells finished earlier are not rerun)",
        "",
        "## Alignment and sensitivity per reward",
        "",
    ]
    rows = []
    for cell in cells:
        reward = cell.kwargs["reward"]
        s = estimates[cell.key]
        res = results[reward]
        rows.append(
            [
                SHORT_NAMES[reward],
                f"{s['mean_alignment']:.3f}",
                f"{s['trained']['mean_alignment']:.3f}",
                f"{s['untrained']['mean_alignment']:.3f}",
                _median(res),
                f"{s['pairs_left_out']} of {s['pairs_left_out'] + s['pairs_counted']}",
                f"{s['infinite_sensitivity']}",
                f"{s['undefined_sensitivity']}",
            ]
        )
    lines += markdown_table(
        [
            "reward",
            "mean alignment",
            "trained teams",
            "untrained teams",
            "median sensitivity",
            "pairs left out (both changes 0)",
            "samples with L = ∞",
            "samples with L undefined",
        ],
        rows,
    )
    lines += ["", "## Claims: the document reports / we measured", ""]
    lines += markdown_table(
        ["claim", "the document reports", "we measured", "difference (95 % CI)", "holds"],
        [
            [
                row["claim"],
                row["document"],
                row["measured"],
                format_ci(row["mean_difference"], row["ci_low"], row["ci_high"]),
                "yes" if row["holds"] else "no",
            ]
            for row in claims
        ],
    )
    lines += [
        "",
        "Alignment F is the fraction of counted pairs (own perturbations) where the reward and "
        "G change in the same direction; pairs where neither changes are left out, pairs where "
        "only one changes count as misaligned. Sensitivity L is the mean |change| of the reward "
        "under the rover's own perturbations over that under the others'. Differences of F are "
        "of pooled fractions; differences of L are of the median log10 L (±∞ capped at "
        f"±{LOG_CAP:g}); intervals are 95 % bootstraps over the sampled states (every reward "
        "sees the same states, so they are paired). F(G) = 1 and F(D) = 1 hold exactly or not "
        "at all (no interval).",
        "",
    ]
    lines += ["## Figures", "", *figures_markdown(figures, run_dir)]
    lines += [
        "Fig. 9 bins the sampled states by the rover's summed POI sensor (x, equal-count bins) "
        "and summed rover sensor (y); a `+` marks F > ½ (alignment) or L > 1 (sensitivity), a "
        "`−` the opposite, brighter further from ½ or from L = 1. Fig. 10 bins by the rover's "
        "position; POIs are green circles sized by value.",
        "",
        "## Files",
        "",
        "- `config.json` — settings, cells and provenance",
        "- `results/samples.csv` (every sampled state and reward), `results/summary.json`, "
        "`results/claims.json`; `results/<cell>.json` — the runner's per-cell results",
        "- `cells/<cell>/` — training curves, policies and `samples.npz`; `policies/` — the "
        "trained teams the states came from",
        "",
    ]
    return "\n".join(lines)

"""Reproduction ``rover-alignment`` (seed 000, Figs. 9–10): alignment/sensitivity of P, G, D, D(PO).

The document visualises, for the four rewards, how often a rover's reward moves with the system
objective (alignment) and how much more it reacts to the rover's own actions than to the others'
(sensitivity): P is highly sensitive but has "low alignment with the global reward in most of
the center areas, which correspond to a moderate concentration of rovers and POIs" (Fig. 9), G
is aligned but insensitive, D is high on both and D(PO) (D at a communication radius of 10) is
slightly less aligned; in the x–y plane D(PO) builds "aligned bridges" towards the high-value
POI where P is anti-aligned (Fig. 10).

States are sampled from teams of three sources on ``paper-fig4``: CCEA champions trained with G,
CCEA champions trained with D (each trained by the pipeline's cell,
:func:`spacemarl.pipeline.cell.run_cell`) and untrained teams (random networks). At a random
step one rover is picked and, open loop, either its own actions from that step on or the other
rovers' are replaced by uniform random actions (the rest replayed unchanged). One runner cell
per source trains its teams, samples its states and evaluates all four rewards on the same
states with :mod:`spacemarl.credit.alignment`; the analysis pools the sources.

Claims (rules fixed in code before the run): every interval is a 95 % bootstrap over *teams* —
the independent unit; a team's sampled states are not independent of each other — resampled
within each source. F(G) = 1, F(D) = 1 and P's infinite sensitivity ratios hold by construction
(open-loop perturbations; P ignores the other rovers) and are sanity checks. P's misalignment is
measured where the document places it: the central region of the Fig. 9 plane
(:func:`central_region`).

It runs on the reproduction framework (:mod:`spacemarl.experiments.framework`): this module
supplies its sizes, its cells (:func:`grid`) and its analysis (:func:`analyse`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.api import Algorithm, make_algorithm
from spacemarl.algos.common.rollout import record_episode
from spacemarl.analysis.claims import Claim, Kind, Rule
from spacemarl.analysis.report import write_csv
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
from spacemarl.experiments.framework import Analysis, Reproduction, ResultsByKey, Section
from spacemarl.pipeline import RunSpec, load_policies
from spacemarl.pipeline.cell import run_cell
from spacemarl.pipeline.train import CHECKPOINT
from spacemarl.runner import Cell
from spacemarl.storage import write_json_atomic
from spacemarl.style import STYLE, save_figure

Array = jax.Array

NAME = "rover-alignment"
PRESET = "paper-fig4"
LEARNER = "ccea"
REWARDS: tuple[str, ...] = ("local", "global", "difference", "difference_po")
TRAIN_REWARDS: tuple[str, ...] = ("global", "difference")
UNTRAINED = "untrained"
SOURCES: tuple[str, ...] = (*TRAIN_REWARDS, UNTRAINED)  # the order of the teams
FEATURES: tuple[str, ...] = ("poi_sensor", "rover_sensor", "x", "y", "step")
LOG_CAP = 6.0  # |log10 L| beyond this (and ±inf) is capped in differences and figures
FIG9_CAP = 2.0  # brightness of a sensitivity symbol saturates at |log10 L| = 2
# The document's "center areas ... a moderate concentration of rovers and POIs" (Fig. 9): the
# sampled states whose summed POI sensor AND summed rover sensor both lie between these
# quantiles of all sampled states (the middle third of each axis of the Fig. 9 plane).
CENTRAL_QUANTILES = (1.0 / 3.0, 2.0 / 3.0)
N_BOOT = 2000
# the decision rules, fixed before any run
EXACT = Rule.contains(1.0)  # an identity: the (degenerate) interval must be exactly 1
BEATS = Rule.above(0.0)  # a difference holds when its interval lies above 0
BELOW_HALF = Rule.below(0.5)  # "low alignment": P's interval below F = ½ (a "−" in Fig. 9)
# The claims the quick claim test asserts, chosen before it first ran: every claim the test
# asserted before the move (P's misalignment now measured in the central region, the identities
# now sanity checks); "F(P) < ½, central region" is reported only.
ASSERTED: frozenset[str] = frozenset(
    {
        "F(G) = 1",
        "F(D) = 1",
        "F(D) > F(P), central region",
        "F(G) > F(P)",
        "F(D) > F(D(PO))",
        "F(D(PO)) > F(P)",
        "F(D(PO)) > F(P), middle third of x",
        "L(P) > L(D)",
        "L(P) > L(G)",
        "L(D) > L(G)",
        "L(D(PO)) > L(G)",
    }
)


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
    algo: Algorithm[Any],
    team: Any,
    key: Array,
    n_perturbations: int,
) -> tuple[RoverSummary, RoverSummary, RoverSummary, Array, Array]:
    """One sampled state with its own and others' perturbations.

    Plays one episode of ``team`` — the learner's ``policy_params`` of one seed, e.g. a CCEA
    team ``(N, num_params)`` — with its greedy policy (``algo.make_policy``), draws a step
    ``t0`` in ``0 .. T − 1`` and a rover ``i``, and replaces, open loop, either rover ``i``'s
    actions from ``t0`` on or every other rover's by uniform random actions in ``[−1, 1]²``.
    ``summary_params`` are the parameters the rewards read (D(PO)'s communication radius).

    Returns:
        base summary; own perturbations ``(K, …)``; others' perturbations ``(K, …)``; the rover
        ``() int32``; features ``(5,)`` = (summed POI sensor, summed rover sensor, x, y, t0) of
        rover ``i`` at step ``t0`` (:data:`FEATURES`).
    """
    k_episode, k_step, k_agent, k_self, k_others = jax.random.split(key, 5)
    states, _ = record_episode(env, params, algo.make_policy(team), k_episode, algo.init_carry())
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


def untrained_teams(algo: Algorithm[Any], params: Any, n_teams: int, seed: int) -> Array:
    """``(n_teams, N, num_params)`` random teams, drawn as CCEA draws its initial networks
    (``init_std`` × a standard normal), from ``fold_in(PRNGKey(seed), 1)``."""
    template = algo.policy_template(params)
    key = jax.random.fold_in(jax.random.PRNGKey(seed), 1)
    return algo.config.init_std * jax.random.normal(key, (n_teams, *template.shape))


def estimate_states(
    env: RoverEnv,
    params: RoverParams,
    algo: Algorithm[Any],
    teams: Array,
    *,
    first_team: int,
    samples_per_team: int,
    perturbations: int,
    batch: int,
    communication_radius: float,
    tolerance: float,
    seed: int,
) -> dict[str, np.ndarray]:
    """Sample ``samples_per_team`` states of each of ``teams (M, N, num_params)`` and evaluate
    every reward of :data:`REWARDS` on them.

    Sample ``s`` of the run (team ``first_team + s // samples_per_team``) draws its episode,
    step, rover and perturbations from ``fold_in(PRNGKey(seed), s)``, so a team's states do not
    depend on which cell samples it. All rewards see the same states and perturbations.

    Returns:
        ``aligned``, ``counted``, ``left_out`` ``(R, S) int32``; ``self_change``,
        ``others_change`` ``(R, S)`` (R rewards in :data:`REWARDS` order, S = M ·
        samples_per_team); ``agent (S,)``, ``features (S, 5)`` (:data:`FEATURES`), ``team
        (S,)`` (the run's team index).
    """
    n_samples = teams.shape[0] * samples_per_team
    local_team = np.repeat(np.arange(teams.shape[0]), samples_per_team)
    first = first_team * samples_per_team
    root = jax.random.PRNGKey(seed)
    sample_keys = jax.vmap(lambda s: jax.random.fold_in(root, s))(
        jnp.arange(first, first + n_samples)
    )
    summary_params = dataclasses.replace(params, communication_radius=communication_radius)
    objective_fn = env_objective(env)
    reward_fns = [env_reward(env, reward) for reward in REWARDS]

    @jax.jit
    def run_batch(batch_teams: Array, keys: Array) -> tuple[Array, ...]:
        base, own, others, agent, features = jax.vmap(
            lambda t, k: sample_state(env, params, summary_params, algo, t, k, perturbations)
        )(batch_teams, keys)
        per_reward = [
            sample_values(fn, objective_fn, base, own, others, agent, tolerance)
            for fn in reward_fns
        ]
        return (*(jnp.stack(v) for v in zip(*per_reward, strict=True)), agent, features)

    parts: list[list[np.ndarray]] = []
    for begin in range(0, n_samples, batch):
        index = np.arange(begin, begin + batch) % n_samples  # the last batch wraps (same shape)
        out = [np.asarray(o) for o in run_batch(teams[local_team[index]], sample_keys[index])]
        keep = min(batch, n_samples - begin)
        *by_reward, agent, features = out
        parts.append([*(v[:, :keep] for v in by_reward), agent[:keep], features[:keep]])
    columns = list(zip(*parts, strict=True))
    arrays = {name: np.concatenate(columns[i], axis=1) for i, name in enumerate(PER_REWARD)}
    arrays["agent"] = np.concatenate(columns[len(PER_REWARD)])
    arrays["features"] = np.concatenate(columns[len(PER_REWARD) + 1])
    arrays["team"] = first_team + local_team
    return arrays


PER_REWARD: tuple[str, ...] = ("aligned", "counted", "left_out", "self_change", "others_change")


def result_of(arrays: Mapping[str, np.ndarray], reward: str, tolerance: float) -> AlignmentResult:
    """The :class:`AlignmentResult` of ``reward`` from :func:`estimate_states`' arrays."""
    row = REWARDS.index(reward)
    aligned, counted, left_out, self_change, others_change = (
        arrays[name][row] for name in PER_REWARD
    )
    return summarize(aligned, counted, left_out, self_change, others_change, tolerance)


# -- the cells -------------------------------------------------------------------------------
def train_spec(size: Size, reward: str) -> RunSpec:
    """The CCEA training of one source: the same seeds and evaluation episodes for G and D."""
    return RunSpec(
        env_id="rover-v0",
        algo=LEARNER,
        preset=PRESET,
        overrides={"reward": reward},
        config={"population_size": size.population, "eval_episodes": size.eval_episodes},
        seeds=size.seeds,
        updates=size.generations,
        chunk=size.chunk,
        seed=0,
        eval_episodes=size.eval_episodes,
    )


def states_cell(
    cell_dir: Path,
    *,
    preset: str,
    source: str,
    train: dict[str, Any] | None,
    untrained: int,
    first_team: int,
    samples_per_team: int,
    perturbations: int,
    batch: int,
    communication_radius: float,
    tolerance: float = DEFAULT_TOLERANCE,
    seed: int = 0,
) -> dict[str, Any]:
    """Runner cell: the teams of one source, their sampled states and every reward's estimate.

    With ``train`` (a :meth:`RunSpec.to_json`), trains the teams by the pipeline's cell
    (:func:`~spacemarl.pipeline.cell.run_cell`: policies ``policies/<preset>-<source>.json``,
    the evaluation of every seed, the curves) and samples each seed's champion team; without,
    samples ``untrained`` random teams (:func:`untrained_teams`). Writes ``samples.npz``
    (:func:`estimate_states`' arrays and ``rewards``) under ``cell_dir``.

    Returns:
        ``source``, ``teams``, ``first_team``, ``samples``, ``samples_file``, ``tolerance``,
        ``estimates`` (every reward's :meth:`AlignmentResult.to_summary`) and, for trained
        teams, ``training`` (the pipeline cell's result).
    """
    env, params = make("rover-v0", preset)
    if not isinstance(env, RoverEnv) or not isinstance(params, RoverParams):
        raise TypeError(f"states_cell: rover-v0 {preset!r} did not build a RoverEnv")
    out: dict[str, Any] = {"source": source}
    if train is not None:
        # the checkpoint stays until the estimate is written: a cell rerun after a crash in the
        # estimate loads the finished training instead of repeating it
        trained = run_cell(cell_dir, train, name=f"{preset}-{source}", keep_checkpoint=True)
        loaded = load_policies(cell_dir / trained["policies"])
        algo = make_algorithm(loaded.spec.algo, env, loaded.spec.learner_config())
        teams = jnp.asarray(loaded.policies)
        out["training"] = trained
    else:
        algo = make_algorithm(LEARNER, env)
        teams = untrained_teams(algo, params, untrained, seed)
    expected = tuple(algo.policy_template(params).shape)
    if tuple(teams.shape[1:]) != expected:
        raise ValueError(
            f"states_cell {source!r}: teams of shape {tuple(teams.shape)} do not fit {preset} "
            f"(one team is {expected})"
        )
    arrays = estimate_states(
        env,
        params,
        algo,
        teams,
        first_team=first_team,
        samples_per_team=samples_per_team,
        perturbations=perturbations,
        batch=batch,
        communication_radius=communication_radius,
        tolerance=tolerance,
        seed=seed,
    )
    samples = Path(cell_dir) / "samples.npz"
    stored: dict[str, Any] = {"rewards": np.asarray(REWARDS), **arrays}
    np.savez(samples, **stored)
    (Path(cell_dir) / CHECKPOINT).unlink(missing_ok=True)
    return {
        **out,
        "teams": int(teams.shape[0]),
        "first_team": first_team,
        "samples": int(arrays["team"].shape[0]),
        "samples_file": samples.name,
        "tolerance": tolerance,
        "estimates": {r: result_of(arrays, r, tolerance).to_summary() for r in REWARDS},
    }


def cell_key(source: str) -> str:
    """``states-paper-fig4-<source>``: the cell of one source's teams."""
    return f"states-{PRESET}-{source}"


def grid(size: Size) -> list[Cell]:
    """One cell per source (G-trained, D-trained, untrained); their teams numbered in order."""
    cells = []
    first_team = 0
    for source in SOURCES:
        trained = source != UNTRAINED
        cells.append(
            Cell(
                key=cell_key(source),
                fn=f"{__name__}:{states_cell.__name__}",
                kwargs={
                    "preset": PRESET,
                    "source": source,
                    "train": train_spec(size, source).to_json() if trained else None,
                    "untrained": 0 if trained else size.untrained_teams,
                    "first_team": first_team,
                    "samples_per_team": size.samples_per_team,
                    "perturbations": size.perturbations,
                    "batch": size.batch,
                    "communication_radius": size.communication_radius,
                },
            )
        )
        first_team += size.seeds if trained else size.untrained_teams
    return cells


# -- the pooled samples ----------------------------------------------------------------------
@dataclass(frozen=True)
class Samples:
    """Every sampled state of a run, pooled over the cells (teams in :data:`SOURCES` order).

    Attributes:
        results: reward -> :class:`AlignmentResult` over all ``S`` states (the same states).
        features: name (:data:`FEATURES`) -> ``(S,)``.
        team: ``(S,) int`` the team each state was sampled from.
        source: ``(S,) str`` the team's source (``global``, ``difference``, ``untrained``).
        tolerance: the estimate's tolerance.
    """

    results: dict[str, AlignmentResult]
    features: dict[str, np.ndarray]
    team: np.ndarray
    source: np.ndarray
    tolerance: float


def load_samples(results: ResultsByKey, run_dir: Path) -> Samples:
    """Read every cell's ``samples.npz`` and pool them."""
    stored: list[dict[str, np.ndarray]] = []
    tolerance = DEFAULT_TOLERANCE
    for source in SOURCES:
        key = cell_key(source)
        result = results[key]
        tolerance = float(result["tolerance"])
        with np.load(run_dir / "cells" / key / result["samples_file"]) as data:
            if tuple(data["rewards"]) != REWARDS:
                raise ValueError(f"{key}: samples of rewards {tuple(data['rewards'])}")
            arrays = {name: np.asarray(data[name]) for name in data.files}
        arrays["source"] = np.full(arrays["team"].shape, source)
        stored.append(arrays)
    pooled = {
        name: np.concatenate([s[name] for s in stored], axis=1 if name in PER_REWARD else 0)
        for name in (*PER_REWARD, "agent", "features", "team", "source")
    }
    return Samples(
        results={r: result_of(pooled, r, tolerance) for r in REWARDS},
        features={name: pooled["features"][:, i] for i, name in enumerate(FEATURES)},
        team=pooled["team"],
        source=pooled["source"],
        tolerance=tolerance,
    )


def central_region(features: Mapping[str, np.ndarray]) -> tuple[np.ndarray, dict[str, Any]]:
    """The Fig. 9 plane's centre: ``(mask (S,) bool, bounds)``.

    A state is central when its rover's summed POI sensor and its summed rover sensor both lie
    between the :data:`CENTRAL_QUANTILES` of all sampled states (inclusive); ``bounds`` gives
    each feature's ``(low, high)``.
    """
    mask = np.ones(features["poi_sensor"].shape, bool)
    bounds = {}
    for name in ("poi_sensor", "rover_sensor"):
        low, high = np.quantile(features[name], CENTRAL_QUANTILES)
        mask &= (features[name] >= low) & (features[name] <= high)
        bounds[name] = (float(low), float(high))
    return mask, bounds


def middle_third_x(features: Mapping[str, np.ndarray], world_width: float) -> np.ndarray:
    """``(S,) bool``: the rover's x in the middle third of the world (Fig. 10's "bridges")."""
    x = features["x"]
    return (x > world_width / 3) & (x < 2 * world_width / 3)


# -- the team bootstrap ----------------------------------------------------------------------
@dataclass(frozen=True)
class TeamResamples:
    """Sample indices by team and their bootstrap over teams.

    Attributes:
        everything: ``(S,)`` every sample.
        per_team: the samples of each team, in team order.
        draws: ``n_boot`` resamples: per source as many of its teams as it has, drawn with
            replacement, each contributing all its samples.
    """

    everything: np.ndarray
    per_team: list[np.ndarray]
    draws: list[np.ndarray]

    @classmethod
    def of(
        cls, team: np.ndarray, source: np.ndarray, n_boot: int = N_BOOT, seed: int = 0
    ) -> TeamResamples:
        """The resamples of states from ``team (S,)`` of ``source (S,)`` (the strata)."""
        team = np.asarray(team)
        teams = np.unique(team)
        per_team = [np.flatnonzero(team == t) for t in teams]
        source_of = {t: np.asarray(source)[idx[0]] for t, idx in zip(teams, per_team, strict=True)}
        strata = [
            np.flatnonzero([source_of[t] == s for t in teams])
            for s in sorted(set(source_of.values()))
        ]
        rng = np.random.default_rng(seed)
        draws = []
        for _ in range(n_boot):
            chosen = np.concatenate([rng.choice(members, members.size) for members in strata])
            draws.append(np.concatenate([per_team[i] for i in chosen]))
        return cls(np.arange(team.size), per_team, draws)

    @property
    def n_teams(self) -> int:
        """How many teams (the independent units)."""
        return len(self.per_team)

    def interval(
        self, statistic: Callable[[np.ndarray], float], confidence: float = 0.95
    ) -> tuple[float, float, float, list[float]]:
        """``(estimate, low, high, per team)`` of ``statistic(sample indices) -> float``.

        The interval is the percentile interval over :attr:`draws` (NaN draws — no sample
        counted in a resample — are ignored); ``per team`` is the statistic of each team's own
        samples, where it is defined.
        """
        draws = np.array([statistic(index) for index in self.draws])
        tail = (1.0 - confidence) / 2.0
        low, high = np.nanquantile(draws, [tail, 1.0 - tail])
        per_team = [statistic(index) for index in self.per_team]
        defined = [float(v) for v in per_team if np.isfinite(v)]
        return float(statistic(self.everything)), float(low), float(high), defined


def pooled_alignment(
    result: AlignmentResult, mask: np.ndarray | None = None
) -> Callable[[np.ndarray], float]:
    """``index -> F``: the fraction of aligned pairs over the counted pairs of the samples
    ``index`` (restricted to ``mask``), NaN when none is counted."""
    aligned = np.asarray(result.aligned, np.float64)
    counted = np.asarray(result.counted, np.float64)
    where = np.ones(aligned.shape, bool) if mask is None else np.asarray(mask, bool)

    def statistic(index: np.ndarray) -> float:
        keep = index[where[index]]
        total = counted[keep].sum()
        return float(aligned[keep].sum() / total) if total > 0 else float("nan")

    return statistic


def capped_log_sensitivity(sensitivity: np.ndarray) -> np.ndarray:
    """``log10 L`` clipped to ``[−LOG_CAP, LOG_CAP]`` (``±inf`` become the caps; NaN stays)."""
    with np.errstate(divide="ignore"):
        logs = np.log10(np.asarray(sensitivity, np.float64))
    return np.clip(logs, -LOG_CAP, LOG_CAP)


def median_log_sensitivity(result: AlignmentResult) -> Callable[[np.ndarray], float]:
    """``index -> median capped log10 L`` of the samples ``index`` (NaN when none is defined)."""
    logs = capped_log_sensitivity(np.asarray(result.sensitivity))

    def statistic(index: np.ndarray) -> float:
        values = logs[index]
        values = values[~np.isnan(values)]
        return float(np.median(values)) if values.size else float("nan")

    return statistic


def difference(
    better: Callable[[np.ndarray], float], worse: Callable[[np.ndarray], float]
) -> Callable[[np.ndarray], float]:
    """``index -> better(index) − worse(index)`` (the same samples on both sides: paired)."""
    return lambda index: better(index) - worse(index)


# -- claims ----------------------------------------------------------------------------------
def _bootstrap_text(n_teams: int) -> str:
    return (
        f"95 % bootstrap over the {n_teams} teams ({N_BOOT} resamples of the teams within each "
        "source: G-trained, D-trained, untrained)"
    )


def identity_claim(samples: Samples, reward: str, resamples: TeamResamples, document: str) -> Claim:
    """``F(reward) = 1``, a sanity check: exact (no interval), every counted pair aligned."""
    result = samples.results[reward]
    aligned, counted = int(np.sum(result.aligned)), int(np.sum(result.counted))
    value = aligned / max(counted, 1)
    per_team = [pooled_alignment(result)(index) for index in resamples.per_team]
    return Claim.from_interval(
        f"F({SHORT_NAMES[reward]}) = 1",
        document,
        statistic=f"fraction of aligned own-perturbation pairs ({counted - aligned} misaligned "
        f"of {counted}); an identity under open-loop perturbations, so exact (no interval)",
        estimate=value,
        ci_low=value,
        ci_high=value,
        rule=EXACT,
        n_seeds=resamples.n_teams,
        per_seed=[v for v in per_team if np.isfinite(v)],
        kind="sanity check",
        labels={"preset": PRESET},
    )


def _difference_claim(
    statement: str,
    document: str,
    statistic: str,
    a: Callable[[np.ndarray], float],
    b: Callable[[np.ndarray], float],
    resamples: TeamResamples,
    kind: Kind = "reproduction",
) -> Claim:
    """``a > b`` for two statistics of the same states, bootstrapped over teams."""
    point, low, high, per_team = resamples.interval(difference(a, b))
    return Claim.from_interval(
        statement,
        document,
        statistic=f"{statistic}; " + _bootstrap_text(resamples.n_teams),
        estimate=point,
        ci_low=low,
        ci_high=high,
        rule=BEATS,
        n_seeds=resamples.n_teams,
        per_seed=per_team,
        kind=kind,
        labels={"preset": PRESET},
        compared=(a(resamples.everything), b(resamples.everything)),
    )


def alignment_claim(
    samples: Samples,
    better: str,
    worse: str,
    resamples: TeamResamples,
    document: str,
    region: tuple[str, np.ndarray] | None = None,
) -> Claim:
    """``F(better) > F(worse)`` on the same states (optionally a named region of them)."""
    where, mask = region if region is not None else ("", None)
    suffix = f", {where}" if where else ""
    return _difference_claim(
        f"F({SHORT_NAMES[better]}) > F({SHORT_NAMES[worse]}){suffix}",
        document,
        f"pooled fraction of aligned own-perturbation pairs{suffix}, difference",
        pooled_alignment(samples.results[better], mask),
        pooled_alignment(samples.results[worse], mask),
        resamples,
    )


def sensitivity_claim(
    samples: Samples,
    better: str,
    worse: str,
    resamples: TeamResamples,
    document: str,
    *,
    kind: Kind = "reproduction",
) -> Claim:
    """``L(better) > L(worse)``: the difference of the median capped log10 L, same states."""
    return _difference_claim(
        f"L({SHORT_NAMES[better]}) > L({SHORT_NAMES[worse]})",
        document,
        f"median log10 L (±∞ capped at ±{LOG_CAP:g}), difference",
        median_log_sensitivity(samples.results[better]),
        median_log_sensitivity(samples.results[worse]),
        resamples,
        kind,
    )


def claims_for(samples: Samples, world_width: float) -> list[Claim]:
    """The document's statements about Figs. 9–10 against the estimates (:data:`ASSERTED`
    marked), every interval a bootstrap over teams."""
    resamples = TeamResamples.of(samples.team, samples.source)
    central, _ = central_region(samples.features)
    middle = middle_third_x(samples.features, world_width)
    centre = ("central region", central)
    p_central = pooled_alignment(samples.results["local"], central)
    point, low, high, per_team = resamples.interval(p_central)
    p_low = Claim.from_interval(
        "F(P) < ½, central region",
        "P has low alignment in most of the center areas: a − in Fig. 9",
        statistic="pooled fraction of aligned own-perturbation pairs of P, central region; "
        + _bootstrap_text(resamples.n_teams),
        estimate=point,
        ci_low=low,
        ci_high=high,
        rule=BELOW_HALF,
        n_seeds=resamples.n_teams,
        per_seed=per_team,
        labels={"preset": PRESET},
    )
    sanity: Kind = "sanity check"
    claims = [
        identity_claim(samples, "global", resamples, "G is perfectly aligned (factored)"),
        identity_claim(samples, "difference", resamples, "D is perfectly aligned (factored)"),
        alignment_claim(
            samples,
            "difference",
            "local",
            resamples,
            "P has low alignment in most of the center areas (a moderate concentration of "
            "rovers and POIs), D is aligned (Fig. 9)",
            region=centre,
        ),
        p_low,
        alignment_claim(
            samples, "global", "local", resamples, "P is poorly aligned, G aligned (Fig. 9)"
        ),
        alignment_claim(
            samples,
            "difference",
            "difference_po",
            resamples,
            "D(PO): a slight drop in alignment throughout the space (Fig. 9)",
        ),
        alignment_claim(
            samples,
            "difference_po",
            "local",
            resamples,
            "D(PO) stays aligned where P is not (Fig. 9)",
        ),
        alignment_claim(
            samples,
            "difference_po",
            "local",
            resamples,
            "aligned bridges of D(PO) towards the big POI where P is anti-aligned (Fig. 10)",
            region=("middle third of x", middle),
        ),
        sensitivity_claim(
            samples,
            "local",
            "difference",
            resamples,
            "P is the most sensitive (infinite: P ignores the other rovers)",
            kind=sanity,
        ),
        sensitivity_claim(
            samples,
            "local",
            "global",
            resamples,
            "P is highly sensitive, G insensitive (Fig. 9; P's L is infinite by construction)",
            kind=sanity,
        ),
        sensitivity_claim(
            samples, "difference", "global", resamples, "D is highly sensitive, G is not (Fig. 9)"
        ),
        sensitivity_claim(
            samples,
            "difference_po",
            "global",
            resamples,
            "D(PO)'s sensitivity remains strong everywhere (Fig. 9)",
        ),
    ]
    return [dataclasses.replace(c, asserted=c.statement in ASSERTED) for c in claims]


# -- analysis --------------------------------------------------------------------------------
def analyse(results: ResultsByKey, size: Size, run_dir: Path) -> Analysis:
    """Claims, figures and report sections from the three cells' samples.

    Writes ``results/samples.csv`` (every state × reward with its features and source),
    ``results/summary.json`` (every reward's summary over all, trained, untrained and central
    states) and the figures ``figures/fig9_state_space.png`` and ``figures/fig10_plane.png``.
    """
    samples = load_samples(results, run_dir)
    _, params = make("rover-v0", PRESET)
    assert isinstance(params, RoverParams)
    claims = claims_for(samples, float(params.world_width))
    central, bounds = central_region(samples.features)
    summaries = _summaries(samples, central)
    _write_results(run_dir, samples, summaries)
    fig_dir = run_dir / "figures"
    figures = {
        "Fig. 9: alignment and sensitivity over more POIs × more rovers": figure_state_space(
            samples.results, samples.features, size.feature_bins, fig_dir / "fig9_state_space.png"
        ),
        "Fig. 10: alignment in the x–y plane": figure_plane(
            samples.results, samples.features, size.xy_bins, params, fig_dir / "fig10_plane.png"
        ),
    }
    finals = {
        source: np.asarray(results[cell_key(source)]["training"]["evaluation"]["info"]["objective"])
        for source in TRAIN_REWARDS
    }
    sections = [
        _setting(size, samples, finals, central, bounds),
        _per_reward(samples, summaries),
    ]
    return Analysis(claims, figures, sections)


def _summaries(samples: Samples, central: np.ndarray) -> dict[str, dict[str, Any]]:
    trained = samples.source != UNTRAINED
    out = {}
    for reward, result in samples.results.items():
        out[reward] = {
            **result.to_summary(),
            "trained": select(result, trained, samples.tolerance).to_summary(),
            "untrained": select(result, ~trained, samples.tolerance).to_summary(),
            "central": select(result, central, samples.tolerance).to_summary(),
        }
    return out


def _write_results(
    run_dir: Path, samples: Samples, summaries: Mapping[str, dict[str, Any]]
) -> None:
    out = run_dir / "results"
    header = ["reward", "sample", "team", "source", *FEATURES]
    header += ["aligned", "counted", "left_out", "self_change", "others_change", "sensitivity"]
    features = samples.features
    write_csv(
        out / "samples.csv",
        header,
        (
            [
                reward,
                s,
                int(samples.team[s]),
                str(samples.source[s]),
                *(float(features[f][s]) for f in FEATURES),
                int(res.aligned[s]),
                int(res.counted[s]),
                int(res.left_out[s]),
                float(res.self_change[s]),
                float(res.others_change[s]),
                float(res.sensitivity[s]),
            ]
            for reward, res in samples.results.items()
            for s in range(res.aligned.shape[0])
        ),
    )
    write_json_atomic(out / "summary.json", dict(summaries))


def _median(value: float) -> str:
    return "∞" if np.isinf(value) else f"{value:.3g}"


def _setting(
    size: Size,
    samples: Samples,
    finals: Mapping[str, np.ndarray],
    central: np.ndarray,
    bounds: Mapping[str, tuple[float, float]],
) -> Section:
    n_teams = int(np.unique(samples.team).size)
    trained_g = ", ".join(f"{SHORT_NAMES[r]}-trained {np.mean(v):.2f}" for r, v in finals.items())
    poi, rover = bounds["poi_sensor"], bounds["rover_sensor"]
    low_q, high_q = CENTRAL_QUANTILES
    return Section(
        "Setting",
        [
            f"- preset `{PRESET}` (the document's Fig. 4 layout), full observability for the "
            f"rollouts; D(PO) at a communication radius of {size.communication_radius:g} "
            "(the document's setting for Figs. 9–10)",
            f"- teams: {size.seeds} CCEA champions per training reward "
            f"({', '.join(SHORT_NAMES[r] for r in TRAIN_REWARDS)}; population {size.population}, "
            f"{size.generations} generations; mean final G: {trained_g}) and "
            f"{size.untrained_teams} untrained teams (random networks): {n_teams} teams",
            f"- {size.samples_per_team} sampled states per team "
            f"({samples.team.size} in all), each with {size.perturbations} own and "
            f"{size.perturbations} others' open-loop perturbations (uniform random actions from "
            "the perturbed step on); the same states for every reward",
            f"- central region of the Fig. 9 plane (fixed before the run): summed POI sensor in "
            f"[{poi[0]:.3g}, {poi[1]:.3g}] and summed rover sensor in [{rover[0]:.3g}, "
            f"{rover[1]:.3g}] — the {low_q:.0%}–{high_q:.0%} quantiles of each over all sampled "
            f"states: {int(central.sum())} of {central.size} states",
            f"- changes below {samples.tolerance:g} count as 0; every interval resamples teams "
            "(a team's states are not independent), within each source",
        ],
    )


def _per_reward(samples: Samples, summaries: Mapping[str, dict[str, Any]]) -> Section:
    lines = [
        "| reward | mean alignment | central region | trained teams | untrained teams | "
        "median sensitivity | pairs left out (both changes 0) | samples with L = ∞ | "
        "samples with L undefined |",
        "|" + " --- |" * 9,
    ]
    for reward in REWARDS:
        s = summaries[reward]
        lines.append(
            f"| {SHORT_NAMES[reward]} | {s['mean_alignment']:.3f} | "
            f"{s['central']['mean_alignment']:.3f} | {s['trained']['mean_alignment']:.3f} | "
            f"{s['untrained']['mean_alignment']:.3f} | {_median(s['median_sensitivity'])} | "
            f"{s['pairs_left_out']} of {s['pairs_left_out'] + s['pairs_counted']} | "
            f"{s['infinite_sensitivity']} | {s['undefined_sensitivity']} |"
        )
    lines += [
        "",
        "Alignment F is the fraction of counted pairs (own perturbations) where the reward and "
        "G change in the same direction; pairs where neither changes are left out, pairs where "
        "only one changes count as misaligned. Sensitivity L is the mean |change| of the reward "
        "under the rover's own perturbations over that under the others'. Differences of F are "
        "of pooled fractions; differences of L are of the median log10 L (±∞ capped at "
        f"±{LOG_CAP:g}). F(G) = 1 and F(D) = 1 hold by construction (open-loop perturbations "
        "replay the other rovers, so G(z) − G(z′) = D(z) − D(z′)), and so does P's infinite L "
        "(P ignores the other rovers): those are sanity checks, not evidence for the document.",
    ]
    return Section("Alignment and sensitivity per reward", lines)


# -- figures ---------------------------------------------------------------------------------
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


def _outline_centre(ax: Any, n_bins: int) -> None:
    """Dashed outline of the central region (:data:`CENTRAL_QUANTILES`) in bin coordinates."""
    low, high = (n_bins * q - 0.5 for q in CENTRAL_QUANTILES)
    ax.add_patch(
        Rectangle(
            (low, low),
            high - low,
            high - low,
            fill=False,
            edgecolor="tab:orange",
            linestyle="--",
            linewidth=1.0,
        )
    )


def figure_state_space(
    results: Mapping[str, AlignmentResult],
    features: Mapping[str, np.ndarray],
    n_bins: int,
    path: Path,
) -> Path:
    """Seed Fig. 9: per reward, alignment and sensitivity binned by "more POIs" × "more rovers".

    Bins are equal-count bins of the rover's summed POI sensor (x) and rover sensor (y) at the
    perturbed step; the dashed box is the central region of the claims. Alignment: ``+`` when
    F > ½, brightness ``|F − ½| / ½``; sensitivity: ``+`` when L > 1, brightness
    ``min(|log10 L|, 2) / 2``.
    """
    cols = quantile_bins(features["poi_sensor"], n_bins)
    rows = quantile_bins(features["rover_sensor"], n_bins)
    shape = (n_bins, n_bins)
    fig, grid_axes = _subplots(len(results), 2, (5.2, 2.4 * len(results)))
    for index, (reward, result) in enumerate(results.items()):
        alignment = binned_alignment(result, rows, cols, shape)
        logs = binned_log_sensitivity(result, rows, cols, shape)
        _draw_symbols(grid_axes[index, 0], alignment - 0.5, np.abs(alignment - 0.5) / 0.5)
        _draw_symbols(grid_axes[index, 1], logs, np.minimum(np.abs(logs), FIG9_CAP) / FIG9_CAP)
        for column in range(2):
            _outline_centre(grid_axes[index, column], n_bins)
        grid_axes[index, 0].set_ylabel(f"{SHORT_NAMES[reward]}\nmore rovers →")
    for column, title in enumerate(("alignment", "sensitivity")):
        grid_axes[0, column].set_title(title)
        grid_axes[-1, column].set_xlabel("more POIs →")
    return save_figure(fig, path)


def figure_plane(
    results: Mapping[str, AlignmentResult],
    features: Mapping[str, np.ndarray],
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
    fig, grid_axes = _subplots(1, len(results), (3.0 * len(results), 3.2))
    axes = grid_axes[0]
    for ax, (reward, result) in zip(axes, results.items(), strict=True):
        alignment = binned_alignment(result, rows, cols, shape)
        _draw_symbols(ax, alignment - 0.5, np.abs(alignment - 0.5) / 0.5)
        ax.scatter(
            poi_positions[:, 0] * n_bins / width - 0.5,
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


REPRODUCTION: Reproduction[Size] = Reproduction(
    name=NAME,
    title="alignment and sensitivity of P, G, D and D(PO)",
    sizes=SIZES,
    cells=grid,
    analyse=analyse,
)

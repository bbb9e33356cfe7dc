"""Reproduction ``ship-tracking`` (seed 004): four LEO satellites tilt their cameras to track
a ship on an 18 × 18 sea/land grid.

The document trains MADDPG on two experiments — exp. 1, the ship shuttles between two ports;
exp. 2, it starts at the red port and sails between all ports at random — and reports the
share of the 50 steps in which some satellite sees the ship, over 100 test episodes: MADDPG
63.5 % (exp. 1) and ~73 % (exp. 2) against 50.1 % and 60.4 % for random camera motion.

Here, on both experiments, with and without the communication channel (the last ship position
any satellite reported, in every observation):

- learned: MADDPG and MATD3 (``algos/maddpg.py``) and MAPPO where it is registered, each a
  pipeline :class:`~spacemarl.pipeline.RunSpec` (seeds vmapped, the greedy policies evaluated
  on the fixed evaluation episodes), on the same budget in team env-steps;
- scripted: random tilting (the document's baseline), the environment's heuristic and the
  oracle (a central planner that knows the ship's position: the upper bound), each evaluated by
  the pipeline's protocol on the same episodes (:func:`scripted_cell`). They read the true
  state, so communication does not change them: one cell per experiment.

Claims (rules fixed below before any run): MADDPG covers more than random camera motion (the
document's finding, paired on the same episodes); MADDPG reaches the document's level; random
tilting covers the document's 50.1 % (a sanity check: the footprint was calibrated to it) and
60.4 % (exp. 2, a reproduction); our goal, ≥ 90 % coverage, for every learner, reported with
the coverage as a share of the oracle's.

Intervals: a learner's over its training seeds (the independent unit); a scripted policy has
no training seed, so its interval resamples the evaluation episodes (each an independent
episode of a fixed policy).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import spacemarl.algos  # noqa: F401  (registers the learners whose configs the cells use)
from spacemarl.algos.api import make_config, registered_algorithms
from spacemarl.analysis import plots
from spacemarl.analysis.claims import Claim, Kind, Rule
from spacemarl.analysis.report import markdown_table, write_csv
from spacemarl.analysis.stats import Level, bootstrap_ci, episode_level, iqm, seed_level
from spacemarl.core.registry import make
from spacemarl.envs.ship_tracking import SCRIPTED_POLICIES
from spacemarl.experiments.framework import (
    Analysis,
    Reproduction,
    ResultsByKey,
    Section,
    learned_spec,
)
from spacemarl.pipeline.cell import spec_cell
from spacemarl.pipeline.evaluate import evaluate_scripted
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import Cell

NAME = "ship-tracking"
ENV_ID = "ship-tracking-v0"
EXPERIMENTS: tuple[str, ...] = ("exp1", "exp2")
COMMUNICATION: tuple[bool, ...] = (False, True)
SCRIPTED: tuple[str, ...] = ("random", "heuristic", "oracle")
# the heuristic reads the communication channel's last reported position when it is on; random
# tilting and the oracle (the true ship position) do not depend on it: one cell per experiment
CHANNEL_FREE: tuple[str, ...] = ("random", "oracle")
OFF_POLICY: tuple[str, ...] = ("maddpg", "matd3")
ON_POLICY: tuple[str, ...] = ("mappo",)
COVERAGE = "coverage"  # the environment's episode info: share of steps the ship was seen
EVAL_SEED = 40_004  # evaluation keys: the same for every cell, never used for training
CHUNKS = 10  # compiled calls per learned cell
SCRIPTED_CELL = "spacemarl.experiments.ship_tracking:scripted_cell"
SCRIPTED_FORMAT = "spacemarl.ship-tracking-scripted/1"

# -- the document's numbers and the decision rules, fixed before any run -----------------------
DOCUMENT_MADDPG = {"exp1": 0.635, "exp2": 0.73}
DOCUMENT_RANDOM = {"exp1": 0.501, "exp2": 0.604}
GOAL = 0.90  # our goal: ≥ 90 % coverage (the interval's lower end above it)
# the claims the quick claim test asserts (experiment, communication, statement), chosen before
# it first ran: the document's one comparison, on both experiments, in its own setting
BEATS_RANDOM = "MADDPG covers more than random camera motion"
ASSERTED: frozenset[tuple[str, bool, str]] = frozenset(
    {("exp1", False, BEATS_RANDOM), ("exp2", False, BEATS_RANDOM)}
)

TINY_MADDPG: dict[str, Any] = {
    "num_envs": 2,
    "steps_per_update": 5,
    "batch_size": 16,
    "learning_starts": 16,
    "actor_hidden_sizes": (8,),
    "critic_hidden_sizes": (8,),
}
TINY_MAPPO: dict[str, Any] = {"num_envs": 2, "hidden_sizes": (8,), "critic_hidden_sizes": (8,)}
# MADDPG at the reference's width (2 × 64) with the known answers' learning rates and a
# replay warm-up of 2048 team steps (41 episodes of near-uniform tilting)
SMALL_MADDPG: dict[str, Any] = {
    "num_envs": 16,
    "steps_per_update": 2,
    "batch_size": 256,
    "learning_starts": 2048,
    "actor_learning_rate": 1e-3,
    "critic_learning_rate": 1e-3,
}
# medium: the quick config run longer, its replay capped at the quick run's whole replay (48 000
# team steps, the most recent 960 episodes): a replay sized from medium's 320 000 planned steps
# is 2.9 GB of training state for 5 seeds, and writing its checkpoint took 14.5 GB and was
# killed for memory on the 24 GB development machine
MEDIUM_MADDPG: dict[str, Any] = {**SMALL_MADDPG, "buffer_capacity": 48_000}
SMALL_MAPPO: dict[str, Any] = {
    "num_envs": 16,
    "hidden_sizes": (64, 64),
    "critic_hidden_sizes": (64, 64),
}


@dataclass(frozen=True)
class Size:
    """How big a run of this reproduction is.

    Attributes:
        seeds: training seeds per learned cell (vmapped; the same keys in every cell).
        eval_episodes: evaluation episodes (the document: 100), the same keys for every method.
        points: learning-curve points per learned cell.
        updates: updates of an off-policy cell (MADDPG / MATD3).
        maddpg: config fields of the MADDPG and MATD3 cells (the rest: each name's defaults).
        mappo: config fields of the MAPPO cells; ``num_envs`` × ``batch_rollout`` team steps
            per update, as many updates as give the off-policy cells' team env-steps.
        batch_rollout: steps per environment per MAPPO update.
        experiments, communication: the settings run.
        learners: learned methods, those registered (MAPPO is skipped where it is not).
    """

    seeds: int
    eval_episodes: int
    points: int
    updates: int
    maddpg: dict[str, Any] = field(default_factory=dict)
    mappo: dict[str, Any] = field(default_factory=dict)
    batch_rollout: int = 50
    experiments: tuple[str, ...] = EXPERIMENTS
    communication: tuple[bool, ...] = COMMUNICATION
    learners: tuple[str, ...] = OFF_POLICY + ON_POLICY


SIZES: dict[str, Size] = {
    # the pipeline in seconds: every method once (exp. 1 without communication), tiny
    # networks and budgets; the other settings' claims are listed as not run
    "smoke": Size(
        seeds=2,
        eval_episodes=4,
        points=2,
        updates=4,
        maddpg=TINY_MADDPG,
        mappo=TINY_MAPPO,
        batch_rollout=20,  # 4 updates × 2 envs × 5 steps = 40 team steps: one MAPPO update
        experiments=("exp1",),
        communication=(False,),
    ),
    # minutes on 2 cores: 48 000 team steps (960 episodes) per seed
    "quick": Size(
        seeds=3,
        eval_episodes=100,
        points=30,
        updates=1_500,
        maddpg=SMALL_MADDPG,
        mappo=SMALL_MAPPO,
    ),
    # the numbers quoted in the docs: 320 000 team steps (6 400 episodes) per seed
    "medium": Size(
        seeds=5,
        eval_episodes=100,
        points=50,
        updates=10_000,
        maddpg=MEDIUM_MADDPG,
        mappo=SMALL_MAPPO,
    ),
    # the reference's settings (one environment, an update every 100 steps, learning after
    # 25 600 steps, 1e6 replay) for 1.5 M team steps (30 000 episodes); a GPU run
    "full": Size(
        seeds=10,
        eval_episodes=100,
        points=100,
        updates=15_000,
        maddpg={},
        mappo={"num_envs": 16},
        batch_rollout=625,  # 16 × 625 = 10 000 team steps per update: 150 updates
    ),
}


# -- the cells ----------------------------------------------------------------------------------
def learners(size: Size) -> tuple[str, ...]:
    """The size's learned methods that are registered (MAPPO may not be)."""
    known = set(registered_algorithms())
    return tuple(name for name in size.learners if name in known)


def comm_label(communication: bool) -> str:
    """``"on"`` / ``"off"``: the communication label of claims and tables."""
    return "on" if communication else "off"


def learned_key(experiment: str, communication: bool, algo: str) -> str:
    """File-safe key of a learned cell, e.g. ``exp1-comm-off-maddpg``."""
    return f"{experiment}-comm-{comm_label(communication)}-{algo}"


def scripted_key(experiment: str, policy: str, communication: bool | None = None) -> str:
    """File-safe key of a scripted cell: ``exp1-random`` (channel-free policies) or
    ``exp1-comm-on-heuristic``."""
    if communication is None:
        return f"{experiment}-{policy}"
    return f"{experiment}-comm-{comm_label(communication)}-{policy}"


def scripted_settings(size: Size) -> list[tuple[str, str, bool | None]]:
    """``(experiment, policy, communication)`` of every scripted cell (None: channel-free)."""
    out: list[tuple[str, str, bool | None]] = []
    for e in size.experiments:
        out += [(e, p, None) for p in CHANNEL_FREE]
        out += [(e, "heuristic", c) for c in size.communication]
    return out


def team_steps(size: Size) -> int:
    """Team env-steps of an off-policy cell: ``updates × num_envs × steps_per_update``."""
    config = make_config("maddpg", dict(size.maddpg))
    return size.updates * int(config.num_envs) * int(config.steps_per_update)


def on_policy_updates(size: Size) -> int:
    """MAPPO updates giving the off-policy cells' team env-steps.

    Raises:
        ValueError: the budget is not a whole number of MAPPO updates.
    """
    num_envs = int(size.mappo.get("num_envs", 16))
    per_update = num_envs * size.batch_rollout
    if team_steps(size) % per_update:
        raise ValueError(
            f"ship-tracking: {team_steps(size)} team env-steps are not a whole number of MAPPO "
            f"updates of {num_envs} envs × batch_rollout = {size.batch_rollout}"
        )
    return team_steps(size) // per_update


def run_spec(size: Size, experiment: str, communication: bool, algo: str) -> RunSpec:
    """The pipeline run of one learner on one setting (seed ``i`` the same in every cell)."""
    if algo in ON_POLICY:
        updates = on_policy_updates(size)
        config = {"rollout_length": size.batch_rollout, **size.mappo}
    else:
        updates = size.updates
        # the replay is sized from the planned updates
        config = {"total_updates": updates, **size.maddpg}
    return learned_spec(
        ENV_ID,
        algo,
        experiment,
        {"communication": communication},
        config,
        seeds=size.seeds,
        updates=updates,
        points=size.points,
        eval_episodes=size.eval_episodes,
        eval_seed=EVAL_SEED,
        chunks=CHUNKS,
    )


def grid(size: Size) -> list[Cell]:
    """Every cell: the learners per experiment × communication, the scripted policies per
    experiment."""
    cells = [
        spec_cell(learned_key(e, c, a), run_spec(size, e, c, a))
        for e in size.experiments
        for c in size.communication
        for a in learners(size)
    ]
    cells += [
        Cell(
            scripted_key(e, policy, c),
            SCRIPTED_CELL,
            {
                "preset": e,
                "policy": policy,
                "eval_seed": EVAL_SEED,
                "episodes": size.eval_episodes,
                "communication": bool(c),
            },
        )
        for e, policy, c in scripted_settings(size)
    ]
    return cells


def scripted_cell(
    cell_dir: Path,
    preset: str,
    policy: str,
    eval_seed: int,
    episodes: int,
    communication: bool = False,
) -> dict[str, Any]:
    """Evaluate a scripted policy (``random``, ``heuristic``, ``oracle``) on the fixed episodes
    of ``preset`` with the communication channel on or off.

    Returns:
        ``{"format", "policy", "preset", "evaluation": Evaluation.summary() (one "seed"),
        "coverage_per_episode": [E]}``.
    """
    del cell_dir  # nothing to save: the policy is the environment's
    if policy not in SCRIPTED_POLICIES:
        raise ValueError(f"ship-tracking: unknown policy {policy!r}; expected {SCRIPTED}")
    env, params = make(ENV_ID, preset, communication=communication)
    evaluation = evaluate_scripted(
        env, params, SCRIPTED_POLICIES[policy], eval_seed=eval_seed, episodes=episodes
    )
    coverage = np.asarray(evaluation.info.coverage, np.float64)[0]
    return {
        "format": SCRIPTED_FORMAT,
        "policy": policy,
        "preset": preset,
        "communication": communication,
        "evaluation": evaluation.summary(),
        "coverage_per_episode": coverage.tolist(),
    }


# -- reading the results ------------------------------------------------------------------------
def learned_coverage(result: dict[str, Any]) -> np.ndarray:
    """``(seeds,)`` each seed's greedy coverage, the mean over the evaluation episodes."""
    return np.asarray(result["evaluation"]["info"][COVERAGE], np.float64)


def episode_coverage(result: dict[str, Any]) -> np.ndarray:
    """``(episodes,)`` a scripted policy's coverage per evaluation episode."""
    return np.asarray(result["coverage_per_episode"], np.float64)


# -- the analysis -------------------------------------------------------------------------------
# Every claim of every setting is always listed: measured when its cells finished, else not
# run with the reason (a setting the size leaves out, or a cell a ``cells=`` selection left
# out), so the claims table has the same rows whichever cells ran.
OUTSIDE_SIZE = "not measured at this size"


def _missing(keys: list[str]) -> str:
    """The not-run reason of a claim whose cells did not run in this run folder."""
    return f"cell {', '.join(keys)} not run (a cells selection left it out)"


def _claims(
    experiment: str,
    comm: bool,
    names: tuple[str, ...],
    learned: dict[str, np.ndarray],
    scripted: dict[str, np.ndarray],
    reason: str | None,
) -> list[Claim]:
    """The learners' claims of one setting.

    Args:
        names: the size's learners (each gets its claims, measured or not run).
        learned: ``{algo: (seeds,)}`` coverage of the learners whose cell finished.
        scripted: ``{"random" / "oracle": (episodes,)}`` of the scripted cells that finished.
        reason: why the whole setting is not run (outside the size), or None.
    """
    labels = {"experiment": experiment, "communication": comm_label(comm)}
    random_key, oracle_key = scripted_key(experiment, "random"), scripted_key(experiment, "oracle")
    out: list[Claim] = []
    for algo in names:
        upper = _upper(algo)
        key = learned_key(experiment, comm, algo)
        values = learned.get(algo)
        own = reason or (None if values is not None else _missing([key]))
        beats = f"{upper} covers more than random camera motion"
        asserted = (experiment, comm, beats) in ASSERTED
        why = own or (None if "random" in scripted else _missing([random_key]))
        if why is not None or values is None:
            out.append(
                Claim.not_run(
                    beats,
                    _document(experiment, algo),
                    rule=Rule.above(0.0),
                    reason=why or OUTSIDE_SIZE,
                    labels=labels,
                    asserted=asserted,
                )
            )
        else:
            # paired by episodes: the random policy's mean on the very episodes every seed faced
            out.append(
                Claim.paired(
                    values,
                    np.full_like(values, float(np.mean(scripted["random"]))),
                    beats,
                    _document(experiment, algo),
                    quantity="coverage − random tilting's coverage",
                    labels=labels,
                    asserted=asserted,
                )
            )
        goal = f"{upper} reaches our goal of {GOAL:.0%} coverage"
        goal_document = f"— (our goal; the document's best is {DOCUMENT_MADDPG[experiment]:.1%})"
        if own is not None or values is None:
            out.append(
                Claim.not_run(
                    goal,
                    goal_document,
                    rule=Rule.above(GOAL),
                    reason=own or OUTSIDE_SIZE,
                    labels=labels,
                )
            )
        else:
            out.append(
                Claim.level(
                    values,
                    goal,
                    goal_document,
                    quantity="coverage (IQM over seeds)",
                    rule=Rule.above(GOAL),
                    labels=labels,
                )
            )
        share_statement = f"{upper} reaches {GOAL:.0%} of the oracle's coverage"
        share_document = "— (our goal as a share of the upper bound)"
        why = own or (None if "oracle" in scripted else _missing([oracle_key]))
        if why is not None or values is None:
            out.append(
                Claim.not_run(
                    share_statement,
                    share_document,
                    rule=Rule.above(GOAL),
                    reason=why or OUTSIDE_SIZE,
                    labels=labels,
                )
            )
        else:
            share = values / float(np.mean(scripted["oracle"]))
            low, high = bootstrap_ci(share, iqm)
            out.append(
                Claim.from_interval(
                    share_statement,
                    share_document,
                    statistic="coverage ÷ oracle's mean coverage (IQM over seeds)",
                    estimate=float(iqm(share)),
                    ci_low=float(low),
                    ci_high=float(high),
                    rule=Rule.above(GOAL),
                    n_seeds=len(values),
                    per_seed=share.tolist(),
                    labels=labels,
                )
            )
        if algo == "maddpg":
            statement = "MADDPG tracks the ship at least as often as the document's MADDPG"
            rule = Rule.above(DOCUMENT_MADDPG[experiment])
            if own is not None or values is None:
                out.append(
                    Claim.not_run(
                        statement,
                        _document(experiment),
                        rule=rule,
                        reason=own or OUTSIDE_SIZE,
                        labels=labels,
                    )
                )
            else:
                out.append(
                    Claim.level(
                        values,
                        statement,
                        _document(experiment),
                        quantity="coverage (IQM over seeds)",
                        rule=rule,
                        labels=labels,
                    )
                )
    return out


def _random_claims(experiment: str, random: np.ndarray | None, reason: str) -> list[Claim]:
    """Random tilting against the document's number (``reason``: why, when ``random`` is None)."""
    target = DOCUMENT_RANDOM[experiment]
    statement = f"random camera motion covers {target:.1%}"
    document = f"random camera motion {target:.1%}"
    # exp. 1's footprint was calibrated to this number: it holds by construction
    kind: Kind = "sanity check" if experiment == "exp1" else "reproduction"
    labels = {"experiment": experiment, "communication": "any"}
    if random is None:
        return [
            Claim.not_run(
                statement,
                document,
                rule=Rule.contains(target),
                reason=reason,
                kind=kind,
                labels=labels,
            )
        ]
    level = episode_level(random)
    return [
        Claim.from_interval(
            statement,
            document,
            statistic="coverage (mean over evaluation episodes, episodes resampled)",
            estimate=level.estimate,
            ci_low=level.low,
            ci_high=level.high,
            rule=Rule.contains(target),
            n_seeds=level.n,
            kind=kind,
            labels=labels,
        )
    ]


def _upper(algo: str) -> str:
    return algo.upper()


def _document(experiment: str, algo: str = "maddpg") -> str:
    """What the document reports for a learner's claims of ``experiment``."""
    if algo != "maddpg":
        return "— (the document trains MADDPG only)"
    return (
        f"MADDPG {DOCUMENT_MADDPG[experiment]:.1%} vs random {DOCUMENT_RANDOM[experiment]:.1%} "
        f"({'exp. 1' if experiment == 'exp1' else 'exp. 2'}, 100 test episodes)"
    )


def analyse(results: ResultsByKey, size: Size, run_dir: Path) -> Analysis:
    """Coverage of every method, the claims, a coverage table and one bar figure per setting.

    ``results`` may hold only some of the size's cells (``run_reproduction(..., cells=…)``):
    a claim whose cells did not finish is listed as not run, a method whose cell did not
    finish has no table row, a setting with no finished cell no figure.
    """
    names = learners(size)
    claims: list[Claim] = []
    rows: list[list[str]] = []
    csv_rows: list[list[Any]] = []
    figures: dict[str, Path] = {}
    for experiment in EXPERIMENTS:
        in_size = experiment in size.experiments
        scripted = {
            p: episode_coverage(results[scripted_key(experiment, p)])
            for p in CHANNEL_FREE
            if in_size and scripted_key(experiment, p) in results
        }
        oracle_mean = float(np.mean(scripted["oracle"])) if "oracle" in scripted else None
        random_reason = (
            OUTSIDE_SIZE if not in_size else _missing([scripted_key(experiment, "random")])
        )
        claims += _random_claims(experiment, scripted.get("random"), random_reason)
        for policy, values in scripted.items():
            level = episode_level(values)
            document = DOCUMENT_RANDOM[experiment] if policy == "random" else None
            rows.append(_row(experiment, "any", policy, level, oracle_mean, document))
            csv_rows.append(_csv(experiment, "any", policy, level, oracle_mean))
        for comm in COMMUNICATION:
            setting_run = in_size and comm in size.communication
            learned = {
                a: learned_coverage(results[learned_key(experiment, comm, a)])
                for a in names
                if setting_run and learned_key(experiment, comm, a) in results
            }
            claims += _claims(
                experiment, comm, names, learned, scripted, None if setting_run else OUTSIDE_SIZE
            )
            if not setting_run:
                continue
            bars: dict[str, np.ndarray] = {**learned, **scripted}
            heuristic_key = scripted_key(experiment, "heuristic", comm)
            if heuristic_key in results:
                heuristic = episode_coverage(results[heuristic_key])
                bars["heuristic"] = heuristic
                level = episode_level(heuristic)
                rows.append(
                    _row(experiment, comm_label(comm), "heuristic", level, oracle_mean, None)
                )
                csv_rows.append(_csv(experiment, comm_label(comm), "heuristic", level, oracle_mean))
            for algo, values in learned.items():
                level = seed_level(values)
                document = DOCUMENT_MADDPG[experiment] if algo == "maddpg" else None
                rows.append(_row(experiment, comm_label(comm), algo, level, oracle_mean, document))
                csv_rows.append(_csv(experiment, comm_label(comm), algo, level, oracle_mean))
            if not bars:
                continue
            path = run_dir / "figures" / f"coverage-{experiment}-comm-{comm_label(comm)}.png"
            figures[f"Coverage, {experiment}, communication {comm_label(comm)}"] = plots.final_bars(
                bars,
                path,
                title=f"ship tracking {experiment}, communication {comm_label(comm)}",
                ylabel="coverage (learners: IQM over seeds; scripted: over episodes)",
            )
    write_csv(
        run_dir / "results" / "coverage.csv",
        [
            "experiment",
            "communication",
            "method",
            "coverage",
            "ci_low",
            "ci_high",
            "n",
            "unit",
            "share_of_oracle",
        ],
        csv_rows,
    )
    header = [
        "experiment",
        "communication",
        "method",
        "coverage [95 % CI]",
        "over",
        "share of the oracle",
        "the document",
    ]
    sections = [
        Section("Setting", _setting_lines(size, names)),
        Section("Coverage", markdown_table(header, rows)),
    ]
    return Analysis(claims=claims, figures=figures, sections=sections)


def _row(
    experiment: str,
    comm: str,
    method: str,
    level: Level,
    oracle: float | None,
    document: float | None,
) -> list[str]:
    return [
        experiment,
        comm,
        method,
        f"{level.estimate:.3f} [{level.low:.3f}, {level.high:.3f}]",
        f"{level.n} {level.unit}",
        f"{level.estimate / oracle:.3f}" if oracle else "—",
        f"{document:.3f}" if document is not None else "—",
    ]


def _csv(experiment: str, comm: str, method: str, level: Level, oracle: float | None) -> list[Any]:
    share = level.estimate / oracle if oracle else float("nan")
    return [
        experiment,
        comm,
        method,
        level.estimate,
        level.low,
        level.high,
        level.n,
        level.unit,
        share,
    ]


def _setting_lines(size: Size, names: tuple[str, ...]) -> list[str]:
    lines = [
        f"- `{ENV_ID}`, experiments {', '.join(size.experiments)}, communication "
        f"{', '.join(comm_label(c) for c in size.communication)}; 4 satellites, 50-step "
        "episodes ending by truncation, discrete tilting.",
        f"- Learned: {', '.join(names)}; {size.seeds} seeds each, {team_steps(size)} team "
        f"env-steps per seed ({team_steps(size) // 50} episodes); greedy policies evaluated.",
        f"- Off-policy config over the defaults: `{size.maddpg}`, {size.updates} updates.",
    ]
    if "mappo" in names:
        lines.append(
            f"- MAPPO config over the defaults: `{size.mappo}`, rollout {size.batch_rollout}, "
            f"{on_policy_updates(size)} updates."
        )
    lines += [
        f"- Scripted: {', '.join(SCRIPTED)}; random tilting and the oracle do not read the "
        "channel (one cell per experiment), the heuristic does (one cell per setting).",
        f"- Evaluation: {size.eval_episodes} episodes on fixed keys (seed {EVAL_SEED}), the "
        "same for every method. Learner intervals: bootstrap over training seeds (IQM); "
        "scripted intervals: bootstrap over episodes (mean).",
    ]
    return lines


REPRODUCTION: Reproduction[Size] = Reproduction(
    name=NAME,
    title="MADDPG, MATD3 and MAPPO against random, heuristic and oracle camera tilting",
    sizes=SIZES,
    cells=grid,
    analyse=analyse,
)

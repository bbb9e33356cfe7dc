"""Reproduction ``eos-lazy`` (seed 001, issue 12): where A2C's satellites go lazy, and who fixes it.

Seed 001's three heterogeneous satellites averaged 50–60 captures per episode (of a 600 cap)
with very few transfers, which the document read as "lazy agents": the satellites without the
ground station stopped contributing once their memory was full. It proposed QMIX-like value
decomposition as future work. The study has two parts:

- **part 1, the regime** — the seed's own A2C (1024 ReLU → 512 tanh, lr 3e-4, 16 envs × 5,
  independent learners, reward R2) on ``direct-3-heterogeneous`` and ``direct-3-homogeneous``,
  for as much of the seed's budget as a size allows; the lazy-agent measure
  (:mod:`spacemarl.analysis.lazy`) of its greedy (and acting) policies: each satellite's share of
  the team's captures and downlinks, memory filled, useful vs back-and-forth transfers;
- **part 2, the learners** — on :data:`REGIME` (``direct-3-heterogeneous``, the document's lazy
  scenario, fixed before any run), IQL (DQN's independent learners), VDN, QMIX, MAPPO and
  MA-POCA beside part 1's A2C cell and the scripted heuristic: the same training seeds (seed
  ``i`` has the same key in every cell), the same team env-steps per seed and the same
  evaluation episodes, so every comparison is paired by seed.

Cells, sizes and the analysis only (:mod:`spacemarl.experiments.framework`); training,
evaluation and the saved policies are the pipeline's, the cell keys, the curve and claim pieces
of the ``eos`` reproduction (:mod:`spacemarl.experiments.eos`) are reused by import.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import spacemarl.algos  # noqa: F401  (registers the learners whose configs the cells use)
from spacemarl.algos.api import make_config
from spacemarl.analysis import plots
from spacemarl.analysis.claims import Claim, Rule
from spacemarl.analysis.lazy import LazyMeasure, contribution_share, lazy_measure_of_summary
from spacemarl.analysis.report import markdown_table, write_csv
from spacemarl.analysis.stats import bootstrap_ci, iqm, running_average
from spacemarl.core.registry import make
from spacemarl.experiments import eos
from spacemarl.experiments.framework import (
    Analysis,
    Reproduction,
    ResultsByKey,
    Section,
    learned_spec,
)
from spacemarl.pipeline.cell import spec_cell
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import Cell

NAME = "eos-lazy"
ENV_ID = eos.ENV_ID
EVAL_SEED = eos.EVAL_SEED  # the eos reproduction's evaluation keys, never used for training
SCENARIOS: tuple[str, ...] = ("direct-3-heterogeneous", "direct-3-homogeneous")
# part 2's setting, fixed before any run: the document's lazy scenario
REGIME = "direct-3-heterogeneous"
# part 2's learners beside part 1's A2C cell (IQL = DQN's independent learners)
LEARNERS: tuple[str, ...] = ("dqn", "vdn", "qmix", "mappo", "mapoca")
OFF_POLICY = ("dqn", "vdn", "qmix")  # num_envs × steps_per_update team steps per update
BATCH = eos.ON_POLICY_BATCH  # MAPPO, MA-POCA: num_envs × batch_rollout per update
LEARNER_NAMES: dict[str, str] = {
    **eos.LEARNER_NAMES,
    "dqn": "IQL (DQN)",
    "vdn": "VDN",
    "qmix": "QMIX",
}
CAPTURED, TRANSFERRED, DOWNLINKED = eos.CAPTURED, eos.TRANSFERRED, eos.DOWNLINKED
CHUNKS, CHECKPOINT_EVERY = eos.CHUNKS, eos.CHECKPOINT_EVERY

# -- decision rules, fixed before any run -----------------------------------------------------
# A satellite is lazy when its share of the team's work (its captures + its downlinks ÷ the
# team's) is below half an even split, 1 / (2N). From the seed: a satellite that stops at its
# memory limit (10 images, no downlink) in a team of 50–60 captures and ≈ 20–30 downlinks has a
# share of ≈ 10 / 80 = 0.125 < 1/6, while the heuristic's relay satellite (few captures, most
# downlinks) and every even split are far above it. The capture share alone is not the measure:
# it would call the heuristic's relay satellite lazy (0.04 of the captures).
LAZY_SHARE_OF_EVEN = 0.5
# "laziness appears": the IQM over seeds of the smallest satellite's work share, with its
# interval, lies below the floor (greedy evaluation)
# the goal, per learner: captures within 10 % of the heuristic on the same episodes ...
GOAL_FRACTION = 0.9
# ... with every satellite contributing: the smallest work share's interval above the floor
ASSERTED: frozenset[tuple[str, str]] = frozenset()  # nothing asserted at quick (see the doc)

# the seed's A2C (its networks and learning rate are A2C's defaults; 16 envs × 5 steps)
SEED_A2C: dict[str, Any] = {"num_envs": 16, "rollout_length": 5}
# IQL at the eos reproduction's small DQN (2 × 64, batch 128, 32 envs, the seed's ε schedule)
SMALL_IQL: dict[str, Any] = dict(eos.SMALL_DQN)
# VDN / QMIX: the reference's hyper-parameters except an MLP agent on single-step replay
# (windows of 1: the GRU's 32 × 32-step windows cost 8× the compute per gradient step), and
# one gradient step per vectorised step of 32 envs like IQL; ε falls over half the run
SMALL_VALUE: dict[str, Any] = {
    "num_envs": 32,
    "steps_per_update": 1,
    "batch_size": 128,
    "learning_starts": 512,
    "agent_network": "mlp",
    "hidden_sizes": (64, 64),
    "sequence_length": 1,
    "burn_in": 0,
}
TINY_VALUE: dict[str, Any] = {
    **SMALL_VALUE,
    "num_envs": 4,
    "batch_size": 16,
    "learning_starts": 16,
    "hidden_sizes": (8,),
    "mixing_embed_dim": 8,
    "hypernet_hidden": 8,
}


@dataclass(frozen=True)
class Size:
    """How big a run of ``eos-lazy`` is.

    Attributes:
        seeds: seeds per cell (vmapped; seed ``i`` has the same training key in every cell).
        eval_episodes: evaluation episodes per seed (the same keys in every cell).
        points: learning-curve points per cell.
        a2c_updates: updates of the A2C cells; the study's budget in team env-steps per seed
            is ``a2c_updates × num_envs × rollout_length`` of ``a2c``, the same for every
            learner.
        a2c: A2C's config fields (the rest: its defaults, the seed's networks).
        iql, vdn, qmix, mappo, mapoca: each learner's config fields; their updates follow from
            the budget (``num_envs × steps_per_update`` or ``num_envs × batch_rollout`` team
            steps per update, which must divide it).
        batch_rollout: MAPPO / MA-POCA steps per environment per update.
        epsilon_fraction: VDN / QMIX ε reaches its floor after this fraction of the budget.
        scenarios: part 1's presets; learners: part 2's learners (on :data:`REGIME`).
        stochastic: also evaluate each learner's acting (stochastic / ε-greedy) policy.
    """

    seeds: int
    eval_episodes: int
    points: int
    a2c_updates: int
    a2c: dict[str, Any] = field(default_factory=lambda: dict(SEED_A2C))
    iql: dict[str, Any] = field(default_factory=lambda: dict(SMALL_IQL))
    vdn: dict[str, Any] = field(default_factory=lambda: dict(SMALL_VALUE))
    qmix: dict[str, Any] = field(default_factory=lambda: dict(SMALL_VALUE))
    mappo: dict[str, Any] = field(default_factory=lambda: dict(eos.SMALL_MAPPO))
    mapoca: dict[str, Any] = field(default_factory=lambda: dict(eos.SMALL_MAPOCA))
    batch_rollout: int = 125
    epsilon_fraction: float = 0.5
    scenarios: tuple[str, ...] = SCENARIOS
    learners: tuple[str, ...] = LEARNERS
    stochastic: bool = True


TINY_IQL = {**SMALL_IQL, "num_envs": 4, "batch_size": 16, "learning_starts": 16}
TINY_IQL["hidden_sizes"] = (8,)
SIZES: dict[str, Size] = {
    # the pipeline in seconds: every cell, tiny networks, 160 team env-steps per seed
    "smoke": Size(
        seeds=2,
        eval_episodes=2,
        points=4,
        a2c_updates=8,
        a2c={**SEED_A2C, "num_envs": 4, "trunk_sizes": (8,), "trunk_activations": ("tanh",)},
        iql=TINY_IQL,
        vdn=TINY_VALUE,
        qmix=TINY_VALUE,
        mappo=eos.TINY_MAPPO,
        mapoca=eos.TINY_MAPOCA,
        batch_rollout=40,
        stochastic=False,
    ),
    # ≈ 20 min niced on the shared 2-core machine: the seed's A2C for 24 000 team env-steps
    # per seed (300 of its updates), every learner on the same budget
    # (the acting policies are not evaluated here: one compilation less per cell)
    "quick": Size(seeds=3, eval_episodes=4, points=30, a2c_updates=300, stochastic=False),
    # as far as the CPU goes: 5× quick (120 000 team env-steps per seed)
    "medium": Size(seeds=3, eval_episodes=8, points=50, a2c_updates=1500),
    # the seed's budget (300 000 A2C updates of 16 × 5: 24 M team env-steps per seed), every
    # learner at its defaults but for the budget's envs (VDN / QMIX: the reference's GRU)
    "full": Size(
        seeds=10,
        eval_episodes=16,
        points=500,
        a2c_updates=300_000,
        iql={"num_envs": 16},
        vdn={"num_envs": 16},
        qmix={"num_envs": 16},
        mappo={},
        mapoca={},
    ),
}


# -- the cells ----------------------------------------------------------------------------------
def cell_key(preset: str, algo: str) -> str:
    """``<preset>-<algo>``: the eos reproduction's key scheme for the direct part."""
    return f"{preset}-{algo}"


def budget(size: Size) -> int:
    """Team env-steps per seed of every cell: the A2C cells' ``updates × envs × rollout``."""
    config = make_config("a2c", dict(size.a2c))
    return size.a2c_updates * int(config.num_envs) * int(config.rollout_length)


def learner_config(size: Size, algo: str) -> dict[str, Any]:
    """``algo``'s config fields at ``size`` (before the budget-derived ones)."""
    by_algo = {
        "a2c": size.a2c,
        "dqn": size.iql,
        "vdn": size.vdn,
        "qmix": size.qmix,
        "mappo": size.mappo,
        "mapoca": size.mapoca,
    }
    if algo not in by_algo:
        raise ValueError(
            f"eos-lazy: learner {algo!r} is not part of the study; expected one of "
            f"{sorted(by_algo)}"
        )
    return dict(by_algo[algo])


def steps_per_update(size: Size, algo: str) -> int:
    """Team env-steps one update of ``algo`` collects at ``size``."""
    config = learner_config(size, algo)
    if algo in BATCH:
        num_envs = int(make_config("a2c", dict(size.a2c)).num_envs)
        return num_envs * size.batch_rollout
    made = make_config(algo, config)
    per_env = made.steps_per_update if algo in OFF_POLICY else made.rollout_length
    return int(made.num_envs) * int(per_env)


def updates_of(size: Size, algo: str) -> int:
    """Updates of ``algo`` at ``size``: the budget ÷ its team env-steps per update.

    Raises:
        ValueError: the budget is not a whole number of ``algo``'s updates.
    """
    total, per_update = budget(size), steps_per_update(size, algo)
    if total % per_update:
        raise ValueError(
            f"eos-lazy: the budget of {total} team env-steps per seed is not a whole number of "
            f"{algo} updates of {per_update} team env-steps; change its num_envs, "
            "steps_per_update or batch_rollout"
        )
    return total // per_update


def run_spec(size: Size, preset: str, algo: str) -> RunSpec:
    """The pipeline run of ``algo`` on ``preset`` at ``size`` (paired seeds, shared keys)."""
    updates = updates_of(size, algo)
    config = learner_config(size, algo)
    if algo in BATCH:
        config = {
            "num_envs": int(make_config("a2c", dict(size.a2c)).num_envs),
            "rollout_length": size.batch_rollout,
            **config,
        }
        if algo == "mapoca":
            config["decay_updates"] = updates  # ML-Agents' linear decay over the run
    if algo in OFF_POLICY:
        config["total_updates"] = updates  # sizes the replay buffer from the run
    if algo in ("vdn", "qmix"):
        config["epsilon_anneal_steps"] = max(1, math.ceil(size.epsilon_fraction * budget(size)))
    return learned_spec(
        ENV_ID,
        algo,
        preset,
        {},
        config,
        seeds=size.seeds,
        updates=updates,
        points=size.points,
        eval_episodes=size.eval_episodes,
        eval_seed=EVAL_SEED,
        chunks=CHUNKS,
    )


def plan(size: Size) -> list[tuple[str, str]]:
    """``(preset, algo)`` of every cell: A2C on :data:`REGIME`, part 2's learners there, then
    A2C on part 1's other scenarios (so that a run cut short has part 2 first)."""
    out = [(REGIME, "a2c")] if REGIME in size.scenarios else []
    out += [(REGIME, algo) for algo in size.learners]
    out += [(preset, "a2c") for preset in size.scenarios if preset != REGIME]
    return out


def grid(size: Size) -> list[Cell]:
    """Every cell: the pipeline's runner cell, the heuristic on the same evaluation keys."""
    return [
        spec_cell(
            cell_key(preset, algo),
            run_spec(size, preset, algo),
            heuristic=True,
            stochastic=size.stochastic,
            checkpoint_every=CHECKPOINT_EVERY,
        )
        for preset, algo in plan(size)
    ]


def team_env_steps(result: dict[str, Any]) -> np.ndarray:
    """``(points,)`` team env-steps per seed collected by the end of each curve block: updates ×
    ``num_envs × steps_per_update`` (IQL, VDN, QMIX) or ``× rollout_length`` (the rest)."""
    spec = result["spec"]
    config = make_config(spec["algo"], spec["config"])
    per_env = config.steps_per_update if spec["algo"] in OFF_POLICY else config.rollout_length
    updates = np.asarray(result["curves"]["updates"], np.float64)
    return updates * int(config.num_envs) * int(per_env)


# -- the lazy-agent measure of a cell -------------------------------------------------------
def memory_capacity(result: dict[str, Any]) -> float:
    """One satellite's memory in units (``EOSParams.memory_capacity``) of a cell's setting."""
    spec = RunSpec.from_json(result["spec"])
    _, params = make(spec.env_id, spec.preset, **spec.overrides)
    return float(params.memory_capacity)


def measure(result: dict[str, Any], policy: str = "evaluation") -> LazyMeasure:
    """The lazy-agent measure ``(seeds, …)`` of a cell's evaluation (``"evaluation"``: greedy,
    ``"evaluation_stochastic"``: the acting policy, ``"heuristic"``: the scripted one)."""
    return lazy_measure_of_summary(result[policy], memory_capacity(result))


def work_shares(result: dict[str, Any], policy: str = "evaluation") -> np.ndarray:
    """``(seeds, N)`` each satellite's share of the team's captures + downlinks."""
    per_agent = result[policy]["info_per_agent"]
    return contribution_share(per_agent["captured"], per_agent["downlinked"])


def lazy_floor(result: dict[str, Any]) -> float:
    """The work share below which a satellite is lazy: ``LAZY_SHARE_OF_EVEN / N``."""
    n = np.asarray(result["evaluation"]["info_per_agent"]["captured"]).shape[-1]
    return LAZY_SHARE_OF_EVEN / n


def min_work_share(result: dict[str, Any], policy: str = "evaluation") -> np.ndarray:
    """``(seeds,)`` the smallest satellite's work share (0 for a team that did nothing)."""
    return work_shares(result, policy).min(axis=-1)


# -- claims -------------------------------------------------------------------------------------
DOC_LAZY = (
    "3 heterogeneous A2C satellites: 50–60 captures of 600, very few transfers — lazy agents "
    "that stopped contributing once their memory was full (§4.3.3, Figs. 4.20–4.22)"
)
DOC_HOMOGENEOUS = (
    "3 homogeneous A2C satellites: captures never reach 600, transfers fall to 0; no laziness "
    "reported (§4.3.2)"
)
DOC_GOAL = (
    "future work: value decomposition (VDN, QMIX) to mitigate lazy agents and guarantee "
    "contributions from every satellite (§5); issue 12's goal: captures within 10 % of the "
    "heuristic with every satellite contributing"
)
LAZY = "laziness appears for A2C"
WITHIN = "captures within 10 % of the heuristic"
EVERY = "every satellite contributing"


def _lazy_claim(
    result: dict[str, Any], labels: dict[str, str], document: str, why: str | None
) -> Claim:
    floor = lazy_floor(result)
    return Claim.level(
        min_work_share(result),
        LAZY,
        document,
        quantity="smallest satellite's share of the team's captures + downlinks (greedy "
        f"evaluation; lazy below {floor:.3f} = half an even split)",
        rule=Rule.below(floor),
        labels=labels,
        uninformative=why,
    )


def lazy_claims(results: ResultsByKey) -> list[Claim]:
    """Part 1: per scenario, the smallest satellite's work share of A2C's greedy policy below
    the lazy floor (uninformative when the team's captures hardly moved in training)."""
    claims = []
    for preset in SCENARIOS:
        labels = {"scenario": preset, "learner": "A2C"}
        document = DOC_LAZY if preset == REGIME else DOC_HOMOGENEOUS
        result = results.get(cell_key(preset, "a2c"))
        if result is None:
            claims.append(
                Claim.not_run(
                    LAZY, document, rule=Rule.below(LAZY_SHARE_OF_EVEN / 3), labels=labels
                )
            )
            continue
        note = eos.untrained_note(result, eos.capture_cap(RunSpec.from_json(result["spec"])))
        claims.append(
            eos._unless_untrained(functools.partial(_lazy_claim, result, labels, document), note)
        )
    return claims


def goal_claims(results: ResultsByKey) -> list[Claim]:
    """Part 2: per learner on :data:`REGIME`, captures ÷ the heuristic's (same episodes) above
    0.9 and the smallest work share above the lazy floor."""
    claims = []
    for algo in ("a2c", *LEARNERS):
        labels = {"scenario": REGIME, "learner": LEARNER_NAMES[algo]}
        result = results.get(cell_key(REGIME, algo))
        if result is None:
            claims += [
                Claim.not_run(WITHIN, DOC_GOAL, rule=Rule.above(GOAL_FRACTION), labels=labels),
                Claim.not_run(
                    EVERY, DOC_GOAL, rule=Rule.above(LAZY_SHARE_OF_EVEN / 3), labels=labels
                ),
            ]
            continue
        heuristic = eos.evaluated(result, CAPTURED, "heuristic")
        ratio = eos.evaluated(result, CAPTURED) / np.maximum(heuristic, 1e-9)
        floor = lazy_floor(result)
        claims += [
            Claim.level(
                ratio,
                WITHIN,
                DOC_GOAL,
                quantity="greedy evaluation captures ÷ the heuristic's on the same episodes",
                rule=Rule.above(GOAL_FRACTION),
                labels=labels,
            ),
            Claim.level(
                min_work_share(result),
                EVERY,
                DOC_GOAL,
                quantity="smallest satellite's share of the team's captures + downlinks "
                f"(greedy evaluation; contributing above {floor:.3f} = half an even split)",
                rule=Rule.above(floor),
                labels=labels,
            ),
        ]
    return claims


def claims_of(results: ResultsByKey) -> list[Claim]:
    """Part 1's laziness claims, the eos reproduction's direct-part claims of A2C (the same
    keys and rules), and part 2's goal per learner."""
    claims = lazy_claims(results)
    claims += eos.heterogeneous_claims(results) + eos.homogeneous_claims(results)
    claims += goal_claims(results)
    return [
        dataclasses.replace(c, asserted=(c.labels.get("scenario", ""), c.statement) in ASSERTED)
        for c in claims
    ]


# -- the analysis -------------------------------------------------------------------------------
def analyse(results: ResultsByKey, size: Size, run_dir: Path) -> Analysis:
    """Claims, the lazy table, the learners' table, figures; writes ``results/lazy.csv``
    (every cell, policy, seed and satellite) and ``results/curves.csv``."""
    rows = lazy_rows(results)
    _write_tables(run_dir, results, rows)
    sections = [_setting(size), _lazy_section(results), _learners_section(results)]
    return Analysis(claims_of(results), _figures(run_dir, results), sections)


POLICIES = {"evaluation": "greedy", "evaluation_stochastic": "acting", "heuristic": "heuristic"}


def lazy_rows(results: ResultsByKey) -> list[list[Any]]:
    """One row per cell × policy × seed × satellite of the lazy-agent measure."""
    rows: list[list[Any]] = []
    for key, result in results.items():
        for policy, label in POLICIES.items():
            if policy not in result:
                continue
            m = measure(result, policy)
            work = work_shares(result, policy)
            per_agent = result[policy]["info_per_agent"]
            for seed in range(m.capture_share.shape[0]):
                for sat in range(m.capture_share.shape[1]):
                    rows.append(
                        [
                            key,
                            label,
                            seed,
                            sat,
                            float(per_agent["captured"][seed][sat]),
                            float(per_agent["downlinked"][seed][sat]),
                            float(per_agent["transferred"][seed][sat]),
                            float(per_agent["relayed_downlinked"][seed][sat]),
                            float(m.capture_share[seed, sat]),
                            float(m.downlink_share[seed, sat]),
                            float(work[seed, sat]),
                            float(m.memory_fill[seed, sat]),
                        ]
                    )
    return rows


LAZY_COLUMNS = [
    "cell",
    "policy",
    "seed",
    "satellite",
    "captured",
    "downlinked",
    "transferred",
    "relayed_downlinked",
    "capture_share",
    "downlink_share",
    "work_share",
    "memory_fill",
]


def _write_tables(run_dir: Path, results: ResultsByKey, rows: list[list[Any]]) -> None:
    write_csv(run_dir / "results" / "lazy.csv", LAZY_COLUMNS, rows)
    curve_rows = []
    for key, result in results.items():
        curves = {name: eos.curve(result, name) for name in (CAPTURED, TRANSFERRED, DOWNLINKED)}
        steps = team_env_steps(result)
        for seed in range(curves[CAPTURED].shape[0]):
            for t, step in enumerate(steps):
                curve_rows.append(
                    [key, seed, float(step)] + [float(c[seed, t]) for c in curves.values()]
                )
    write_csv(
        run_dir / "results" / "curves.csv",
        ["cell", "seed", "team_env_steps", CAPTURED, TRANSFERRED, DOWNLINKED],
        curve_rows,
    )


def _mean_shares(shares: np.ndarray) -> str:
    return " / ".join(f"{x:.2f}" for x in shares.mean(axis=0))


def _iqm_text(values: np.ndarray) -> str:
    low, high = bootstrap_ci(values)
    return f"{float(iqm(values)):.1f} [{float(low):.1f}, {float(high):.1f}]"


def _share_text(values: np.ndarray) -> str:
    low, high = bootstrap_ci(values)
    return f"{float(iqm(values)):.2f} [{float(low):.2f}, {float(high):.2f}]"


def _lazy_row(key: str, result: dict[str, Any], policy: str) -> list[Any]:
    m = measure(result, policy)
    info = result[policy]["info"]
    return [
        key,
        POLICIES[policy],
        _iqm_text(np.asarray(info[CAPTURED], np.float64)),
        _iqm_text(np.asarray(info[DOWNLINKED], np.float64)),
        _iqm_text(m.transfers),
        _iqm_text(m.useful_transfers),
        _mean_shares(m.capture_share),
        _mean_shares(m.downlink_share),
        _mean_shares(work_shares(result, policy)),
        _share_text(min_work_share(result, policy)),
        _mean_shares(m.memory_fill),
    ]


LAZY_HEADER = [
    "cell",
    "policy",
    "captured",
    "downlinked",
    "transferred",
    "useful transfers",
    "capture share per satellite",
    "downlink share",
    "work share (captures + downlinks)",
    "smallest work share",
    "memory filled",
]


def _lazy_section(results: ResultsByKey) -> Section:
    rows = []
    for preset in SCENARIOS:
        result = results.get(cell_key(preset, "a2c"))
        if result is None:
            rows.append([cell_key(preset, "a2c"), "not run"] + ["—"] * (len(LAZY_HEADER) - 2))
            continue
        for policy in POLICIES:
            if policy in result:
                rows.append(_lazy_row(cell_key(preset, "a2c"), result, policy))
    lines = markdown_table(LAZY_HEADER, rows)
    lines += [
        "",
        "Per seed, the means over the evaluation episodes (the same keys for every policy); "
        "levels are IQMs over seeds [95 % bootstrap CI], shares the means over seeds. "
        "*greedy*: the trained policy's argmax; *acting*: the policy the learner trains with "
        "(what the document's curves show); *heuristic*: the scripted policy. Transfers count "
        "memory units sent (every pass); useful transfers are units a satellite downlinked "
        "that another captured. A satellite is lazy when its work share is below half an even "
        "split (1/6 for three).",
    ]
    return Section("Part 1: where A2C goes lazy", lines)


def learner_rows(results: ResultsByKey) -> list[list[Any]]:
    """One row per learner on :data:`REGIME` (and the heuristic), in the study's order."""
    rows: list[list[Any]] = []
    baseline = results.get(cell_key(REGIME, "a2c"))
    first = None
    for algo in ("a2c", *LEARNERS):
        result = results.get(cell_key(REGIME, algo))
        if result is None:
            rows.append([LEARNER_NAMES[algo], "not run"] + ["—"] * 8)
            continue
        first = first or result
        m = measure(result)
        captured = eos.evaluated(result, CAPTURED)
        versus = (
            eos.paired_text(captured, eos.evaluated(baseline, CAPTURED))
            if baseline is not None and algo != "a2c"
            else "—"
        )
        rows.append(
            [
                LEARNER_NAMES[algo],
                f"{team_env_steps(result)[-1]:.0f}",
                _iqm_text(captured),
                versus,
                _iqm_text(eos.evaluated(result, DOWNLINKED)),
                _iqm_text(m.useful_transfers),
                _iqm_text(m.transfers),
                _mean_shares(m.capture_share),
                _share_text(min_work_share(result)),
                f"{result['seconds']:.0f}",
            ]
        )
    if first is not None:
        m = measure(first, "heuristic")
        rows.append(
            [
                "heuristic",
                "—",
                _iqm_text(eos.evaluated(first, CAPTURED, "heuristic")),
                "—",
                _iqm_text(eos.evaluated(first, DOWNLINKED, "heuristic")),
                _iqm_text(m.useful_transfers),
                _iqm_text(m.transfers),
                _mean_shares(m.capture_share),
                _share_text(min_work_share(first, "heuristic")),
                "—",
            ]
        )
    return rows


def _learners_section(results: ResultsByKey) -> Section:
    lines = markdown_table(
        [
            "learner",
            "team env-steps per seed",
            "captured (greedy)",
            "captured − A2C (paired mean [95 % CI])",
            "downlinked",
            "useful transfers",
            "transferred",
            "capture share per satellite",
            "smallest work share",
            "seconds",
        ],
        learner_rows(results),
    )
    lines += [
        "",
        f"All on `{REGIME}` (R2), the same training seeds, the same team env-steps per seed "
        "and the same evaluation episodes as the heuristic; greedy evaluation, IQM over seeds "
        "[95 % bootstrap CI]; the paired difference is by seed.",
    ]
    return Section(f"Part 2: the learners on {REGIME}", lines)


def _config_text(config: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in config.items()) if config else "(defaults)"


def _setting(size: Size) -> Section:
    lines = [
        f"- {size.seeds} seeds per cell, seed i with the same training key in every cell; "
        f"{size.eval_episodes} evaluation episodes per seed on the keys of evaluation seed "
        f"{EVAL_SEED}, shared by every cell and the heuristic",
        f"- budget: {budget(size)} team env-steps per seed for every learner (A2C "
        f"{size.a2c_updates} updates); reward R2 (the presets' own)",
    ]
    for algo in ("a2c", *size.learners):
        lines.append(
            f"- {LEARNER_NAMES[algo]}: {updates_of(size, algo)} updates of "
            f"{steps_per_update(size, algo)} team env-steps; config "
            f"{_config_text(learner_config(size, algo))} (the rest: its defaults)"
        )
    lines.append(
        f"- VDN / QMIX ε falls linearly to its floor over {size.epsilon_fraction:.0%} of the "
        "budget; MA-POCA's lr, ε and β decay linearly over its run"
    )
    return Section("Setting", lines)


def _figures(run_dir: Path, results: ResultsByKey) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    figures: dict[str, Path] = {}
    present = {
        LEARNER_NAMES[algo]: results[cell_key(REGIME, algo)]
        for algo in ("a2c", *LEARNERS)
        if cell_key(REGIME, algo) in results
    }
    if not present:
        return figures
    first = next(iter(present.values()))
    cap = eos.capture_cap(RunSpec.from_json(first["spec"]))
    heuristic = float(eos.evaluated(first, CAPTURED, "heuristic")[0])
    # the learners log on different update grids: every curve is interpolated (per seed) onto
    # one grid of team env-steps, the budget in :data:`FIGURE_POINTS` steps
    total = float(team_env_steps(first)[-1])
    xs = np.linspace(total / FIGURE_POINTS, total, FIGURE_POINTS)
    for name in (CAPTURED, TRANSFERRED):
        what = name.removesuffix("_total")
        curves = {}
        for label, result in present.items():
            values = eos.curve(result, name)
            smooth = running_average(values, max(1, values.shape[1] // 10))
            steps = team_env_steps(result)
            curves[label] = np.stack([np.interp(xs, steps, row) for row in smooth])
        refs = {f"heuristic ({heuristic:.0f})": heuristic}
        if name == CAPTURED:
            refs[f"cap ({cap})"] = float(cap)
        figures[f"{REGIME}: {what} per training episode"] = plots.learning_curves(
            curves,
            xs,
            fig_dir / f"{REGIME}_{what}.png",
            title=f"{REGIME}: images {what} per training episode (running average)",
            xlabel="team env steps per seed",
            ylabel=f"images {what} per episode",
            reference_lines=refs,
        )
    return figures


FIGURE_POINTS = 50

REPRODUCTION: Reproduction[Size] = Reproduction(
    name=NAME,
    title="where A2C's satellites go lazy, and IQL, VDN, QMIX, MAPPO, MA-POCA beside it "
    "(seed 001, issue 12)",
    sizes=SIZES,
    cells=grid,
    analyse=analyse,
)

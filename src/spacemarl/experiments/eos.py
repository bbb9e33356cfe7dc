"""Reproduction ``eos`` (seed 001): DQN and A2C on the Earth-observation constellation.

Three parts, as in the document's chapter 4:

- **single** — environment tuning: one satellite (R1), DQN against A2C at the three coverage
  settings (75 %, 12.5–25 %, 25–50 %). The document reports that A2C reaches the 200-capture cap
  after about 2000 episodes at 12.5–25 % while DQN stalls (its ε reaches the floor too early).
- **indirect** — two satellites on one orbit with capture / downlink / noop, A2C independent
  learners, observation ``independent`` / ``partial`` / ``full`` × reward R1, R2, R3. The
  document reports that R2 learns fastest.
- **direct** — A2C with R2 on ``direct-2-heterogeneous``, ``direct-3-homogeneous`` (reports:
  never 600 captures, transfers drop to 0) and ``direct-3-heterogeneous`` (reports: 50–60
  captures per episode with very few transfers — "lazy agents"); beside it, MAPPO and MA-POCA
  (issue 9: the stronger learners seed 003 uses) on the same settings, seeds, evaluation keys
  and budget in team env-steps, reported in a table (no claim of the document is about them).

It runs on the reproduction framework (:mod:`spacemarl.experiments.framework`): this module
supplies its sizes, its cells (:func:`grid`: one :class:`~spacemarl.pipeline.RunSpec` per
algorithm × setting, the seeds vmapped, trained, evaluated and saved by the pipeline's runner
cell) and its analysis (:func:`analyse`). The training curves are the pipeline's: the mean of
EOS's episode ``info`` (``captured_total``, ``transferred_total``, …) over the training
episodes that finished in each block of ``log_every`` updates. The greedy policies and the
scripted heuristic are evaluated by the pipeline's one protocol on the same fixed keys.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import spacemarl.algos  # noqa: F401  (registers the learners whose configs the cells use)
from spacemarl.algos.api import make_config
from spacemarl.analysis import plots
from spacemarl.analysis.claims import Claim, Rule
from spacemarl.analysis.report import markdown_table, write_csv
from spacemarl.analysis.stats import bootstrap_ci, iqm, paired_difference, running_average
from spacemarl.core.registry import make
from spacemarl.experiments.framework import (
    Analysis,
    Reproduction,
    ResultsByKey,
    Section,
    learned_spec,
)
from spacemarl.pipeline.cell import spec_cell
from spacemarl.pipeline.curves import backfill_unfinished
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import Cell

NAME = "eos"
ENV_ID = "eos-v0"
COVERAGES: tuple[str, ...] = ("75", "12.5-25", "25-50")
OBSERVATIONS: tuple[str, ...] = ("independent", "partial", "full")
REWARDS: tuple[str, ...] = ("r1", "r2", "r3")
DIRECT: tuple[str, ...] = (
    "direct-2-heterogeneous",
    "direct-3-homogeneous",
    "direct-3-heterogeneous",
)
SINGLE_ALGOS: tuple[str, ...] = ("dqn", "a2c")
# the direct part's learners: the seed's A2C, then MAPPO and MA-POCA beside it
DIRECT_ALGOS: tuple[str, ...] = ("a2c", "mappo", "mapoca")
ON_POLICY_BATCH = ("mappo", "mapoca")  # PPO-family learners: a long rollout per update
# the EOS episode info fields the curves and evaluations report (team totals per episode)
CAPTURED, TRANSFERRED, DOWNLINKED = "captured_total", "transferred_total", "downlinked_total"
INFO_COLUMNS: tuple[str, ...] = (CAPTURED, TRANSFERRED, DOWNLINKED, "length", "starved")
EVAL_SEED = 10_001  # evaluation keys: the same for every cell, never used for training
CHUNKS = 10  # compiled calls per cell (progress, metrics file, checkpoint)
CHECKPOINT_EVERY = 5  # chunks between checkpoints (a DQN replay buffer is tens of MB)

# -- decision rules, fixed before any run -----------------------------------------------------
FINAL_FRACTION = 0.1  # "final" training level: the last 10 % of the log points
INITIAL_FRACTION = 0.1  # "initial" training level: the first 10 % (the untrained team)
REACH_CAP_FRACTION = 0.95  # "reaches the cap": the IQM's interval above 95 % of the cap
LAZY_TRANSFER_RATIO = 0.1  # "few transfers": transferred < 10 % of captured
STOP_TRANSFER_RATIO = 0.1  # "stop transferring": final transfers < 10 % of the initial level
SEED_BAND = (50.0, 60.0)  # direct-3-heterogeneous captures per episode, the document's range
# A claim whose rule an untrained team meets as well (a level *below* something, or inside a
# band) is uninformative when it holds although the cell's training captures per episode moved
# by less than this fraction of the cap between the initial and the final level (mean over
# seeds of |final − initial|): such a "holds" says nothing about what training reproduces.
LEARNED_FRACTION = 0.1
# The claim the quick claim test asserts (scenario, statement), chosen before it first ran.
ASSERTED: frozenset[tuple[str, str]] = frozenset({("single 12.5–25 %", "A2C reaches the cap")})

SMALL_A2C: dict[str, Any] = {
    "num_envs": 32,
    "rollout_length": 5,
    "learning_rate": 1e-3,
    "trunk_sizes": (64, 64),
    "trunk_activations": ("relu", "tanh"),
}
SMALL_DQN: dict[str, Any] = {
    "num_envs": 32,
    "batch_size": 128,
    "learning_starts": 512,
    "hidden_sizes": (64, 64),
}
# MAPPO and MA-POCA at the A2C cells' width (64 → 64); the rest: each learner's defaults
SMALL_MAPPO: dict[str, Any] = {"hidden_sizes": (64, 64), "critic_hidden_sizes": (64, 64)}
SMALL_MAPOCA: dict[str, Any] = {
    "hidden_sizes": (64, 64),
    "critic_embed_dim": 64,
    "critic_hidden_sizes": (64, 64),
}
TINY_MAPPO: dict[str, Any] = {"hidden_sizes": (8,), "critic_hidden_sizes": (8,)}
TINY_MAPOCA: dict[str, Any] = {
    "hidden_sizes": (8,),
    "critic_embed_dim": 8,
    "critic_hidden_sizes": (8,),
}


@dataclass(frozen=True)
class Size:
    """How big a run of this reproduction is.

    Attributes:
        seeds: seeds per cell (vmapped; the same keys in every cell, so comparisons pair).
        eval_episodes: greedy evaluation episodes per seed (the same keys in every cell).
        points: learning-curve points per cell (``log_every = updates // points``).
        single_updates: A2C updates of a single-agent cell; dqn_updates: DQN updates.
        multi_updates: A2C updates of a two- or three-satellite cell.
        a2c, dqn: config fields of every A2C / DQN cell (the rest: the seed's defaults).
        coverages: single-agent coverage settings; single_algos: the learners compared there.
        observations, rewards: the indirect grid; direct: the direct-cooperation presets.
        direct_algos: the learners of the direct part (A2C first).
        mappo, mapoca: config fields of the MAPPO / MA-POCA cells (the rest: their defaults;
            ``num_envs`` is the A2C cells', ``rollout_length`` is ``batch_rollout``).
        batch_rollout: steps per environment per update of MAPPO and MA-POCA; their updates
            are the A2C cells' team env-steps ÷ (``num_envs`` × this), which must be whole.
    """

    seeds: int
    eval_episodes: int
    points: int
    single_updates: int
    dqn_updates: int
    multi_updates: int
    a2c: dict[str, Any] = field(default_factory=dict)
    dqn: dict[str, Any] = field(default_factory=dict)
    coverages: tuple[str, ...] = COVERAGES
    single_algos: tuple[str, ...] = SINGLE_ALGOS
    observations: tuple[str, ...] = OBSERVATIONS
    rewards: tuple[str, ...] = REWARDS
    direct: tuple[str, ...] = DIRECT
    direct_algos: tuple[str, ...] = DIRECT_ALGOS
    mappo: dict[str, Any] = field(default_factory=dict)
    mapoca: dict[str, Any] = field(default_factory=dict)
    batch_rollout: int = 125


SIZES: dict[str, Size] = {
    # the pipeline in seconds: every part, tiny networks and budgets
    "smoke": Size(
        seeds=2,
        eval_episodes=2,
        points=4,
        single_updates=8,
        dqn_updates=8,
        multi_updates=8,
        a2c={**SMALL_A2C, "num_envs": 4, "trunk_sizes": (8,), "trunk_activations": ("tanh",)},
        dqn={
            **SMALL_DQN,
            "num_envs": 4,
            "batch_size": 16,
            "learning_starts": 16,
            "hidden_sizes": (8,),
        },
        coverages=("12.5-25",),
        observations=("partial",),
        rewards=("r1", "r2"),
        direct=("direct-3-heterogeneous",),
        mappo=TINY_MAPPO,
        mapoca=TINY_MAPOCA,
        batch_rollout=40,  # 8 × 4 × 5 = 160 team env-steps: 4 envs × 40 steps, one update
    ),
    # minutes on 2 cores: the single-agent claim at a size where A2C reaches the cap (480 k
    # team steps per seed), one observation mode of the indirect grid and the two
    # three-satellite scenarios at a short budget
    "quick": Size(
        seeds=5,
        eval_episodes=4,
        points=100,
        single_updates=3000,
        dqn_updates=9000,
        multi_updates=600,
        a2c=SMALL_A2C,
        dqn=SMALL_DQN,
        coverages=("12.5-25",),
        observations=("partial",),
        direct=("direct-3-homogeneous", "direct-3-heterogeneous"),
        mappo=SMALL_MAPPO,
        mapoca=SMALL_MAPOCA,
    ),
    # every cell of the grid, small networks
    "medium": Size(
        seeds=3,
        eval_episodes=8,
        points=100,
        single_updates=3000,
        dqn_updates=9000,
        multi_updates=1000,
        a2c=SMALL_A2C,
        dqn=SMALL_DQN,
        mappo=SMALL_MAPPO,
        mapoca=SMALL_MAPOCA,
    ),
    # the document's scale: its networks and hyper-parameters (A2C 1024 ReLU → 512 tanh,
    # lr 3e-4, 16 envs × 5 steps, 8–24 M team steps per cell; DQN Table 3.1 with one env,
    # 500 k steps); a GPU run
    "full": Size(
        seeds=10,
        eval_episodes=16,
        points=500,
        single_updates=100_000,
        dqn_updates=500_000,
        multi_updates=300_000,
        a2c={"num_envs": 16, "rollout_length": 5},
        dqn={"num_envs": 1},  # Table 3.1: one gradient step per environment step
    ),
}


# -- the cells ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Setting:
    """One algorithm on one EOS setting: what a cell trains.

    Attributes:
        part: ``single``, ``indirect`` or ``direct``.
        algo: ``a2c`` or ``dqn`` (single), ``a2c`` (indirect), any of :data:`DIRECT_ALGOS`
            (direct).
        preset: an EOS preset; overrides: its coverage (single) or reward (indirect).
    """

    part: str
    algo: str
    preset: str
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        """File-safe cell key, e.g. ``single-12.5-25-a2c`` or ``indirect-partial-r2-a2c``."""
        if self.part == "single":
            return f"single-{self.overrides['coverage']}-{self.algo}"
        if self.part == "indirect":
            return f"{self.preset}-{self.overrides['reward']}-{self.algo}"
        return f"{self.preset}-{self.algo}"


def settings(size: Size) -> list[Setting]:
    """Every setting of a run: single (learners × coverage), indirect, direct."""
    out = [
        Setting("single", algo, "single", {"coverage": coverage})
        for coverage in size.coverages
        for algo in size.single_algos
    ]
    out += [
        Setting("indirect", "a2c", f"indirect-{obs}", {"reward": reward})
        for obs in size.observations
        for reward in size.rewards
    ]
    out += [
        Setting("direct", algo, preset, {}) for preset in size.direct for algo in size.direct_algos
    ]
    return out


def a2c_steps_per_update(size: Size) -> int:
    """Team env-steps of one A2C update at ``size``: ``num_envs × rollout_length``."""
    config = make_config("a2c", dict(size.a2c))
    return int(config.num_envs) * int(config.rollout_length)


def batch_schedule(size: Size) -> tuple[int, int, int]:
    """``(num_envs, updates, team env-steps)`` of a MAPPO / MA-POCA cell at ``size``.

    The budget is the multi-agent A2C cells' (``multi_updates`` × A2C's env-steps per update),
    collected by A2C's number of environments with ``batch_rollout`` steps each per update.

    Raises:
        ValueError: the budget is not a whole number of such updates.
    """
    num_envs = int(make_config("a2c", dict(size.a2c)).num_envs)
    budget = size.multi_updates * a2c_steps_per_update(size)
    per_update = num_envs * size.batch_rollout
    if budget % per_update:
        raise ValueError(
            f"eos: the A2C cells' budget of {budget} team env-steps is not a whole number of "
            f"MAPPO / MA-POCA updates of {num_envs} envs × batch_rollout = {size.batch_rollout} "
            "steps; choose a batch_rollout that divides it"
        )
    return num_envs, budget // per_update, budget


def run_spec(size: Size, setting: Setting) -> RunSpec:
    """The pipeline run of ``setting`` at ``size``: seed ``i`` has the same key in every cell."""
    if setting.algo == "dqn":
        updates = size.dqn_updates
        # DQN sizes its replay buffer from the planned updates
        config = {"total_updates": updates, **size.dqn}
    elif setting.algo in ON_POLICY_BATCH:
        num_envs, updates, _ = batch_schedule(size)
        config = {
            "num_envs": num_envs,
            "rollout_length": size.batch_rollout,
            **(size.mappo if setting.algo == "mappo" else size.mapoca),
        }
        if setting.algo == "mapoca":
            # ML-Agents decays lr, ε and β linearly over the whole run (its max_steps)
            config["decay_updates"] = updates
    else:
        updates = size.single_updates if setting.part == "single" else size.multi_updates
        config = dict(size.a2c)
    return learned_spec(
        ENV_ID,
        setting.algo,
        setting.preset,
        setting.overrides,
        config,
        seeds=size.seeds,
        updates=updates,
        points=size.points,
        eval_episodes=size.eval_episodes,
        eval_seed=EVAL_SEED,
        chunks=CHUNKS,
    )


def grid(size: Size) -> list[Cell]:
    """Every cell of a run: the pipeline's runner cell, with the heuristic on the same keys."""
    return [
        spec_cell(s.key, run_spec(size, s), heuristic=True, checkpoint_every=CHECKPOINT_EVERY)
        for s in settings(size)
    ]


# -- reading a cell's result ----------------------------------------------------------------
def capture_cap(spec: RunSpec) -> int:
    """The team's capture cap of a run: ``capture_cap_factor · N · M0`` (200 / 400 / 600)."""
    env, params = make(spec.env_id, spec.preset, **spec.overrides)
    memory = env.num_agents * int(params.memory_capacity)
    return math.ceil(float(params.capture_cap_factor) * memory)


def curve(result: dict[str, Any], name: str) -> np.ndarray:
    """``(seeds, points)`` per-episode training curve of an info field (or ``"returns"``).

    The mean over the training episodes that finished in each block; points before a seed's
    first finished episode take its first measured value (:func:`backfill_unfinished`).
    """
    episodes = result["curves"]["episodes"]
    values = episodes[name] if name == "returns" else episodes["info"][name]
    return backfill_unfinished(values, episodes["finished"])


def training_episodes(result: dict[str, Any]) -> np.ndarray:
    """``(points,)`` training episodes finished by the end of each block, mean over seeds."""
    finished = np.asarray(result["curves"]["episodes"]["finished"], np.float64)
    return np.cumsum(finished, axis=1).mean(axis=0)


def team_env_steps(result: dict[str, Any]) -> np.ndarray:
    """``(points,)`` team transitions collected by the end of each block (the on-policy
    learners: ``num_envs × rollout_length`` per update; DQN: ``num_envs × steps_per_update``)."""
    spec = result["spec"]
    config = make_config(spec["algo"], spec["config"])
    per_update = config.num_envs * (
        config.steps_per_update if spec["algo"] == "dqn" else config.rollout_length
    )
    return np.asarray(result["curves"]["updates"], np.float64) * per_update


def evaluated(result: dict[str, Any], name: str, policy: str = "evaluation") -> np.ndarray:
    """``(seeds,)`` greedy evaluation mean per episode of an info field (``"heuristic"``: 1)."""
    return np.asarray(result[policy]["info"][name], np.float64)


def final_level(values: np.ndarray) -> np.ndarray:
    """``(seeds,)`` mean of the last :data:`FINAL_FRACTION` of a ``(seeds, T)`` curve."""
    t = values.shape[1]
    return values[:, t - max(1, round(FINAL_FRACTION * t)) :].mean(axis=1)


def initial_level(values: np.ndarray) -> np.ndarray:
    """``(seeds,)`` mean of the first :data:`INITIAL_FRACTION` of a ``(seeds, T)`` curve."""
    t = values.shape[1]
    return values[:, : max(1, round(INITIAL_FRACTION * t))].mean(axis=1)


def learning_auc(result: dict[str, Any], cap: float) -> np.ndarray:
    """``(seeds,)`` learning speed: mean captured per episode over the whole run ÷ cap.

    The area under the per-episode captured curve against updates (every cell of a comparison
    shares the update grid), normalised to [0, 1]: a method that rises earlier scores higher.
    """
    return curve(result, CAPTURED).mean(axis=1) / cap


def untrained_note(result: dict[str, Any], cap: float) -> str | None:
    """Why a "holds" of ``result``'s cell would be uninformative, or None if the team learned.

    The team learned when its training captures per episode moved by at least
    :data:`LEARNED_FRACTION` of the cap between the initial and the final level (the mean over
    seeds of ``|final − initial|``).
    """
    captured = curve(result, CAPTURED)
    moved = float(np.mean(np.abs(final_level(captured) - initial_level(captured))))
    margin = LEARNED_FRACTION * cap
    if moved >= margin:
        return None
    return (
        f"training captures moved by {moved:.1f} per episode (< {margin:g} = "
        f"{LEARNED_FRACTION:.0%} of the cap) from the first to the last "
        f"{FINAL_FRACTION:.0%}: an untrained team meets this rule too"
    )


def _unless_untrained(build: Callable[[str | None], Claim], note: str | None) -> Claim:
    """``build(None)``, or ``build(note)`` (uninformative) when it holds and ``note`` is set."""
    claim = build(None)
    return build(note) if claim.holds and note is not None else claim


# -- claims -------------------------------------------------------------------------------------
SINGLE = "single 12.5–25 %"
DOC_CAP = "single satellite, 12.5–25 %: A2C reaches the 200 cap after ~2000 episodes (Fig. 4.5)"
DOC_STALL = "DQN stalls: running average 50–130 captures per training episode (Fig. 4.3)"
DOC_POOR_Q = "DQN stalls because ε reaches its floor too early: a poor Q-function (§4.1)"
DOC_R2 = {
    "independent": "R2 starts learning before 200 episodes, R1 ~350, R3 unstable (4.7–4.9)",
    "partial": "R2 improves from the start, stable by ~400 episodes; R1, R3 after 3000",
    "full": "R2 improves before 150 episodes; R1 ~8000, R3 ~4000 (4.13–4.15)",
}
DOC_TRANSFERS = "3 homogeneous: transfers fall from > 80 per episode to 0 (Fig. 4.18)"
DOC_BELOW = "3 homogeneous never reach 600 captures (Fig. 4.17)"
DOC_BAND = "3 heterogeneous average 50–60 captures per episode (Fig. 4.20)"
DOC_LAZY = "3 heterogeneous transfer very few images: lazy agents (Figs. 4.21, 4.22)"
FINAL_TEXT = f"over the last {FINAL_FRACTION:.0%} of training"


def single_claims(results: ResultsByKey) -> list[Claim]:
    """A2C against DQN on one satellite at 12.5–25 % coverage."""
    labels = {"scenario": SINGLE}
    a2c, dqn = results.get("single-12.5-25-a2c"), results.get("single-12.5-25-dqn")
    floor = REACH_CAP_FRACTION * 200
    claims = []
    if a2c is None:
        claims.append(
            Claim.not_run("A2C reaches the cap", DOC_CAP, rule=Rule.above(floor), labels=labels)
        )
    else:
        cap = capture_cap(RunSpec.from_json(a2c["spec"]))
        floor = REACH_CAP_FRACTION * cap
        claims.append(
            Claim.level(
                evaluated(a2c, CAPTURED),
                "A2C reaches the cap",
                DOC_CAP,
                quantity=f"greedy evaluation captures per episode (cap {cap})",
                rule=Rule.above(floor),
                labels=labels,
            )
        )
    rows = [
        ("A2C > DQN in training", DOC_STALL, Rule.above(0.0)),
        ("DQN stalls in training", DOC_STALL, Rule.below(floor)),
        ("A2C > DQN greedy", DOC_POOR_Q, Rule.above(0.0)),
        ("DQN greedy below the cap (poor Q-function)", DOC_POOR_Q, Rule.below(floor)),
    ]
    if a2c is None or dqn is None:
        return claims + [
            Claim.not_run(statement, document, rule=rule, labels=labels)
            for statement, document, rule in rows
        ]
    cap = capture_cap(RunSpec.from_json(dqn["spec"]))
    a2c_train = final_level(curve(a2c, CAPTURED))
    dqn_train = final_level(curve(dqn, CAPTURED))
    note = untrained_note(dqn, cap)
    training = f"captures per training episode (exploring policies) {FINAL_TEXT}"
    greedy = "greedy evaluation captures per episode"
    claims.append(
        Claim.paired(a2c_train, dqn_train, rows[0][0], DOC_STALL, quantity=training, labels=labels)
    )
    claims.append(
        _unless_untrained(
            lambda why: Claim.level(
                dqn_train,
                rows[1][0],
                DOC_STALL,
                quantity=f"DQN {training}",
                rule=rows[1][2],
                labels=labels,
                uninformative=why,
            ),
            note,
        )
    )
    a2c_eval, dqn_eval = evaluated(a2c, CAPTURED), evaluated(dqn, CAPTURED)
    claims.append(
        Claim.paired(a2c_eval, dqn_eval, rows[2][0], DOC_POOR_Q, quantity=greedy, labels=labels)
    )
    claims.append(
        _unless_untrained(
            lambda why: Claim.level(
                dqn_eval,
                rows[3][0],
                DOC_POOR_Q,
                quantity=f"DQN {greedy}",
                rule=rows[3][2],
                labels=labels,
                uninformative=why,
            ),
            note,
        )
    )
    return claims


def reward_claims(results: ResultsByKey) -> list[Claim]:
    """R2 against the better of R1 and R3, per observation mode of the indirect grid."""
    claims = []
    for obs in OBSERVATIONS:
        keys = {r: f"indirect-{obs}-{r}-a2c" for r in REWARDS}
        labels = {"scenario": f"indirect-{obs}"}
        statement = "R2 learns fastest"
        if not all(k in results for k in keys.values()):
            claims.append(
                Claim.not_run(statement, DOC_R2[obs], rule=Rule.above(0.0), labels=labels)
            )
            continue
        cap = capture_cap(RunSpec.from_json(results[keys["r2"]]["spec"]))
        auc = {r: learning_auc(results[k], cap) for r, k in keys.items()}
        claims.append(
            Claim.paired(
                auc["r2"],
                np.maximum(auc["r1"], auc["r3"]),
                statement,
                DOC_R2[obs],
                quantity="area under the captured curve ÷ cap, R2 − max(R1, R3) per seed",
                labels=labels,
            )
        )
    return claims


def homogeneous_claims(results: ResultsByKey) -> list[Claim]:
    """Three homogeneous satellites: transfers fall to 0, captures stay below 600."""
    labels = {"scenario": "direct-3-homogeneous"}
    result = results.get("direct-3-homogeneous-a2c")
    rows = [
        ("3 homogeneous: transfers fall", DOC_TRANSFERS, Rule.above(0.0)),
        ("3 homogeneous stop transferring", DOC_TRANSFERS, Rule.below(STOP_TRANSFER_RATIO)),
        ("3 homogeneous stay below 600", DOC_BELOW, Rule.below(600)),
    ]
    if result is None:
        return [
            Claim.not_run(statement, document, rule=rule, labels=labels)
            for statement, document, rule in rows
        ]
    cap = capture_cap(RunSpec.from_json(result["spec"]))
    transferred = curve(result, TRANSFERRED)
    initial, final = initial_level(transferred), final_level(transferred)
    note = untrained_note(result, cap)
    return [
        Claim.paired(
            initial,
            final,
            rows[0][0],
            DOC_TRANSFERS,
            quantity=f"training transfers per episode, first − last {FINAL_FRACTION:.0%}",
            labels=labels,
        ),
        Claim.level(
            final / np.maximum(initial, 1e-9),
            rows[1][0],
            DOC_TRANSFERS,
            quantity=f"training transfers per episode, last ÷ first {FINAL_FRACTION:.0%}",
            rule=rows[1][2],
            labels=labels,
        ),
        _unless_untrained(
            lambda why: Claim.level(
                evaluated(result, CAPTURED),
                rows[2][0],
                DOC_BELOW,
                quantity=f"greedy evaluation captures per episode (cap {cap})",
                rule=Rule.below(cap),
                labels=labels,
                uninformative=why,
            ),
            note,
        ),
    ]


def heterogeneous_claims(results: ResultsByKey) -> list[Claim]:
    """Three heterogeneous satellites: 50–60 captures per episode, few transfers."""
    labels = {"scenario": "direct-3-heterogeneous"}
    result = results.get("direct-3-heterogeneous-a2c")
    middle = sum(SEED_BAND) / 2
    rows = [
        ("3 heterogeneous: 50–60 captures", DOC_BAND, Rule.contains(middle)),
        ("3 heterogeneous: few transfers", DOC_LAZY, Rule.below(LAZY_TRANSFER_RATIO)),
    ]
    if result is None:
        return [
            Claim.not_run(statement, document, rule=rule, labels=labels)
            for statement, document, rule in rows
        ]
    cap = capture_cap(RunSpec.from_json(result["spec"]))
    captured = final_level(curve(result, CAPTURED))
    transferred = final_level(curve(result, TRANSFERRED))
    note = untrained_note(result, cap)
    # few transfers of nothing captured is no evidence of lazy agents either
    lazy_note = note or (
        "the median seed captured nothing: few transfers of nothing say nothing"
        if float(np.median(captured)) <= 0
        else None
    )
    return [
        _unless_untrained(
            lambda why: Claim.level(
                captured,
                rows[0][0],
                DOC_BAND,
                quantity=f"training captures per episode {FINAL_TEXT} (the band's middle "
                f"{middle:g})",
                rule=rows[0][2],
                labels=labels,
                uninformative=why,
            ),
            note,
        ),
        _unless_untrained(
            lambda why: Claim.level(
                transferred / np.maximum(captured, 1e-9),
                rows[1][0],
                DOC_LAZY,
                quantity=f"training transferred ÷ captured {FINAL_TEXT}",
                rule=rows[1][2],
                labels=labels,
                uninformative=why,
            ),
            lazy_note,
        ),
    ]


def claims_of(results: ResultsByKey) -> list[Claim]:
    """Every claim of the document against what the cells measured (not run where absent);
    :data:`ASSERTED` marks the claim test's claim."""
    claims = (
        single_claims(results)
        + reward_claims(results)
        + homogeneous_claims(results)
        + heterogeneous_claims(results)
    )
    return [
        dataclasses.replace(c, asserted=(c.labels.get("scenario", ""), c.statement) in ASSERTED)
        for c in claims
    ]


# -- the analysis -------------------------------------------------------------------------------
def analyse(results: ResultsByKey, size: Size, run_dir: Path) -> Analysis:
    """Claims, figures (curves with heuristic and cap lines) and report sections of a run.

    Writes ``results/curves.csv`` (every cell, seed and curve point) and
    ``results/evaluation.csv`` (every cell's greedy evaluation per seed and its heuristic).
    """
    _write_tables(run_dir, results)
    sections = [_setting(size), _cells_section(results)]
    direct = _direct_section(results)
    if direct is not None:
        sections.append(direct)
    return Analysis(claims_of(results), _figures(run_dir, results), sections)


CURVE_COLUMNS: tuple[str, ...] = (CAPTURED, TRANSFERRED, DOWNLINKED, "length")


def _write_tables(run_dir: Path, results: ResultsByKey) -> None:
    out = run_dir / "results"
    curve_rows = []
    eval_rows = []
    for key, result in results.items():
        updates = result["curves"]["updates"]
        finished = np.asarray(result["curves"]["episodes"]["finished"])
        episodes = np.cumsum(finished, axis=1)
        curves = {name: curve(result, name) for name in (*CURVE_COLUMNS, "returns")}
        for seed in range(finished.shape[0]):
            for t, update in enumerate(updates):
                curve_rows.append(
                    [key, seed, update, int(episodes[seed, t]), int(finished[seed, t])]
                    + [float(curves[name][seed, t]) for name in (*CURVE_COLUMNS, "returns")]
                )
        for policy in ("evaluation", "heuristic"):
            summary = result[policy]
            per_satellite = summary.get("info_per_agent", {}).get("captured")
            for seed, ret in enumerate(summary["return"]):
                eval_rows.append(
                    [key, "learned" if policy == "evaluation" else "heuristic", seed, ret]
                    + [summary["info"][name][seed] for name in INFO_COLUMNS]
                    + [
                        ""
                        if per_satellite is None
                        else " ".join(f"{x:g}" for x in per_satellite[seed])
                    ]
                )
    write_csv(
        out / "curves.csv",
        ["cell", "seed", "updates", "episodes", "finished", *CURVE_COLUMNS, "return"],
        curve_rows,
    )
    write_csv(
        out / "evaluation.csv",
        ["cell", "policy", "seed", "return", *INFO_COLUMNS, "captured_per_satellite"],
        eval_rows,
    )


def _window(t: int) -> int:
    return max(1, t // 10)


def _figures(run_dir: Path, results: ResultsByKey) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    figures: dict[str, Path] = {}
    for key, result in results.items():
        cap = capture_cap(RunSpec.from_json(result["spec"]))
        x = training_episodes(result)
        names = [CAPTURED] + ([TRANSFERRED] if key.startswith("direct-") else [])
        for name in names:
            what = name.removesuffix("_total")
            values = curve(result, name)
            w = _window(values.shape[1])
            heuristic = float(evaluated(result, name, "heuristic")[0])
            refs = {f"heuristic ({heuristic:.0f})": heuristic}
            if name == CAPTURED:
                refs[f"cap ({cap})"] = float(cap)
            figures[f"{key}: {what}"] = plots.learning_curves(
                {
                    "per log point": values,
                    f"running average ({w} points)": running_average(values, w),
                },
                x,
                fig_dir / f"{key}_{what}.png",
                title=f"{key}: images {what} per episode",
                xlabel="training episodes (mean over seeds)",
                ylabel=f"images {what} per episode",
                reference_lines=refs,
            )
    # the reward comparison of each observation mode, on the shared env-step axis
    for obs in OBSERVATIONS:
        keys = {r: f"indirect-{obs}-{r}-a2c" for r in REWARDS}
        present = {r.upper(): results[k] for r, k in keys.items() if k in results}
        if len(present) < 2:
            continue
        first = next(iter(present.values()))
        cap = capture_cap(RunSpec.from_json(first["spec"]))
        curves = {}
        for label, result in present.items():
            values = curve(result, CAPTURED)
            curves[label] = running_average(values, _window(values.shape[1]))
        figures[f"indirect-{obs}: R1 / R2 / R3"] = plots.learning_curves(
            curves,
            team_env_steps(first),
            fig_dir / f"indirect-{obs}_rewards.png",
            title=f"indirect-{obs}: captured per episode (running average)",
            xlabel="team env steps",
            ylabel="images captured per episode",
            reference_lines={f"cap ({cap})": float(cap)},
        )
    return figures


def _config_text(config: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in config.items()) if config else "(defaults)"


def _setting(size: Size) -> Section:
    return Section(
        "Setting",
        [
            f"- {size.seeds} seeds per cell (the same training keys in every cell, so "
            f"comparisons are paired by seed); {size.eval_episodes} greedy evaluation episodes "
            f"per seed on fixed keys (evaluation seed {EVAL_SEED}) shared by every cell and by "
            "the scripted heuristic",
            f"- A2C config {_config_text(size.a2c)}; DQN config {_config_text(size.dqn)} (the "
            "rest: defaults, i.e. the seed's hyper-parameters; DQN keeps the seed's ε ×0.999 per "
            "gradient step to 0.15)",
            f"- updates per cell: single-agent A2C {size.single_updates}, DQN "
            f"{size.dqn_updates}, multi-agent A2C {size.multi_updates}; {size.points} curve "
            "points per cell",
            _batch_text(size),
            "- training curves: the mean over the training episodes that finished in each "
            "block of updates (all parallel environments); before a seed's first finished "
            "episode, its first measured value; x = training episodes finished (mean over seeds)",
            f'- "initial" / "final" = the first / last {FINAL_FRACTION:.0%} of the curve '
            f"points; a claim that an untrained team meets as well (a level below a bound or "
            f"inside a band) is *uninformative* when the cell's training captures moved by "
            f"less than {LEARNED_FRACTION:.0%} of the cap between the two",
        ],
    )


def _batch_text(size: Size) -> str:
    learners = [a for a in size.direct_algos if a in ON_POLICY_BATCH]
    if not learners or not size.direct:
        return "- direct part: A2C only"
    num_envs, updates, budget = batch_schedule(size)
    configs = "; ".join(
        f"{LEARNER_NAMES[a]} {_config_text(size.mappo if a == 'mappo' else size.mapoca)}"
        for a in learners
    )
    return (
        f"- direct part: {', '.join(LEARNER_NAMES[a] for a in size.direct_algos)} on the same "
        f"seeds and evaluation keys, each {budget} team env-steps per seed (the multi-agent A2C "
        f"budget); MAPPO and MA-POCA collect {num_envs} envs × {size.batch_rollout} steps per "
        f"update, {updates} update{'' if updates == 1 else 's'} ({configs}; the rest: their "
        "defaults, MA-POCA's lr, ε and "
        "β decaying linearly over the run)"
    )


def _iqm_text(values: np.ndarray) -> str:
    low, high = bootstrap_ci(values)
    return f"{float(iqm(values)):.1f} [{float(low):.1f}, {float(high):.1f}]"


def _cells_section(results: ResultsByKey) -> Section:
    rows = []
    for key, result in results.items():
        cap = capture_cap(RunSpec.from_json(result["spec"]))
        captured = curve(result, CAPTURED)
        steps = team_env_steps(result)
        rows.append(
            [
                key,
                cap,
                _iqm_text(evaluated(result, CAPTURED)),
                f"{iqm(initial_level(captured)):.1f}",
                f"{iqm(final_level(captured)):.1f}",
                f"{iqm(final_level(curve(result, TRANSFERRED))):.1f}",
                f"{evaluated(result, CAPTURED, 'heuristic')[0]:.1f}",
                f"{steps[-1]:.0f}",
                f"{training_episodes(result)[-1]:.0f}",
                f"{result['seconds']:.0f}",
            ]
        )
    lines = markdown_table(
        [
            "cell",
            "cap",
            "greedy eval captured (IQM [95 % CI])",
            "initial training captured",
            "final training captured",
            "final training transferred",
            "heuristic captured",
            "team env steps",
            "episodes",
            "seconds",
        ],
        rows,
    )
    lines += [
        "",
        "Training levels are IQMs over seeds of the per-seed initial / final levels; per seed and "
        "point: `results/curves.csv`; evaluation per seed: `results/evaluation.csv`.",
    ]
    return Section("Cells", lines)


# -- the direct part's learners side by side ----------------------------------------------------
LEARNER_NAMES = {"a2c": "A2C", "mappo": "MAPPO", "mapoca": "MA-POCA", "dqn": "DQN"}


def capture_shares(result: dict[str, Any], policy: str = "evaluation") -> np.ndarray | None:
    """``(seeds, num_agents)`` each satellite's share of its team's captures in the greedy
    evaluation (per seed: captures per episode of satellite ``i`` ÷ the team's; NaN for a
    seed that captured nothing), or None where the result has no per-satellite counts."""
    per_agent = result[policy].get("info_per_agent", {})
    if "captured" not in per_agent:
        return None
    captured = np.asarray(per_agent["captured"], np.float64)  # (seeds, N)
    total = captured.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, captured / total, np.nan)


def _shares_text(shares: np.ndarray | None) -> str:
    if shares is None:
        return "—"
    seeds_with_captures = ~np.all(np.isnan(shares), axis=-1)
    if not np.any(seeds_with_captures):
        return "no captures"
    mean = np.nanmean(shares[seeds_with_captures], axis=0)
    return " / ".join(f"{x:.2f}" for x in mean)


def paired_text(a: np.ndarray, b: np.ndarray) -> str:
    """``(seeds,)`` paired results -> "mean [low, high]" of ``a − b`` (``—`` when unpaired)."""
    if a.shape != b.shape or a.size < 2:
        return "—"
    d = paired_difference(a, b)
    return f"{d.mean:+.1f} [{d.low:+.1f}, {d.high:+.1f}]"


def direct_rows(results: ResultsByKey) -> list[list[Any]]:
    """One row per direct preset × learner (and the heuristic) of the learners' table."""
    rows: list[list[Any]] = []
    for preset in DIRECT:
        present = [a for a in DIRECT_ALGOS if f"{preset}-{a}" in results]
        if not present:
            continue
        baseline = results.get(f"{preset}-a2c")
        for algo in present:
            result = results[f"{preset}-{algo}"]
            captured = evaluated(result, CAPTURED)
            versus = (
                paired_text(captured, evaluated(baseline, CAPTURED))
                if baseline is not None and algo != "a2c"
                else "—"
            )
            rows.append(
                [
                    preset,
                    LEARNER_NAMES.get(algo, algo),
                    f"{team_env_steps(result)[-1]:.0f}",
                    _iqm_text(captured),
                    versus,
                    _iqm_text(evaluated(result, TRANSFERRED)),
                    _iqm_text(evaluated(result, DOWNLINKED)),
                    _shares_text(capture_shares(result)),
                    f"{iqm(final_level(curve(result, CAPTURED))):.1f}",
                    f"{iqm(final_level(curve(result, TRANSFERRED))):.1f}",
                    f"{result['seconds']:.0f}",
                ]
            )
        first = results[f"{preset}-{present[0]}"]
        rows.append(
            [
                preset,
                "heuristic",
                "—",
                f"{evaluated(first, CAPTURED, 'heuristic')[0]:.1f}",
                "—",
                f"{evaluated(first, TRANSFERRED, 'heuristic')[0]:.1f}",
                f"{evaluated(first, DOWNLINKED, 'heuristic')[0]:.1f}",
                _shares_text(capture_shares(first, "heuristic")),
                "—",
                "—",
                "—",
            ]
        )
    return rows


def _direct_section(results: ResultsByKey) -> Section | None:
    rows = direct_rows(results)
    if not rows:
        return None
    lines = markdown_table(
        [
            "scenario",
            "learner",
            "team env-steps per seed",
            "greedy eval captured (IQM [95 % CI])",
            "captured − A2C (paired mean [95 % CI])",
            "greedy eval transferred",
            "greedy eval downlinked",
            "share of captures per satellite (greedy, mean over seeds)",
            "final training captured",
            "final training transferred",
            "seconds",
        ],
        rows,
    )
    lines += [
        "",
        "Every learner of a scenario trains on the same seeds for the same team env-steps and "
        "is evaluated greedily on the same keys as the heuristic. Transfers and downlinks count "
        "memory units (every pass of an image between satellites counts). No claim of the "
        "document is about MAPPO or MA-POCA: this table is reported, nothing in it is asserted.",
    ]
    return Section("Direct cooperation: A2C, MAPPO and MA-POCA", lines)


REPRODUCTION: Reproduction[Size] = Reproduction(
    name=NAME,
    title="DQN and A2C on the EOS constellation, seed 001",
    sizes=SIZES,
    cells=grid,
    analyse=analyse,
)

"""``spacemarl reproduce scouts-parameters``: the mission-parameter studies of seed 002 (SPEC §3).

The seed trains a homogeneous team policy by neuroevolution for every mission setting and
reads the trained team's map quality R (Σ found / Σ total concentration) as the measure of the
setting. Four studies, each a full-factorial grid of trainings with ``trials`` seeds per cell:

1. *agent-focused* (Figs. 3, 4): agents × satellite accuracy (fake groups) × sensor failure ×
   agent failure × agent id — the seed's 3 × 2⁴ design, 5 trials;
2. *agent id* (Fig. 5): id on/off for 1..20 agents, R and R per agent;
3. *satellite inaccuracy* (Fig. 6): agents × fake groups (5 real), a heatmap;
4. *resource-focused* (Figs. 7, 8): agents × episode length × spread × size, the seed's
   20 × 3³ design with 5 trials (2,700 trainings).

Beside them, the learners the seed compared — neuroevolution, REINFORCE and DQN, each a
homogeneous (shared) team policy — on the seed's default mission (one figure of map quality
and its spread across trials).

Every training is one pipeline cell (:func:`spacemarl.pipeline.cell.spec_cell`: its trials
vmapped in one process, every trial's greedy champion evaluated on the same fixed episodes);
cells go to the runner's workers (``--backend ray`` for the full design). A mission setting has
one key (:func:`mission_key`), so a setting that two studies share is trained once and read by
both. The analysis reads only finished cells: a study whose cells did not run (``--cells``)
reports its claims as not run.

Claims (rules fixed here before any run; :data:`ASSERTED_AT_QUICK` are the claims a quick claim
test asserts, chosen before any run — that test is not in the suite, as neither held at the
quick size, docs/reproductions/scouts-parameters.md): in study 4, the number of agents has the
largest standardised regression coefficient and cluster size's coefficient is larger in
magnitude than spread's — the seed's two headline findings. Everything else is reported
only: the same dominance of the agents in study 1, the signs of the sensor-failure,
agent-failure and spread/size coefficients, what the id does (bigger gain with more agents; a
gain on average over teams of 2 or more; none for one agent), the diminishing returns per
agent, fake groups barely mattering, and the learners' spread.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.analysis import plots
from spacemarl.analysis.claims import Claim, Rule
from spacemarl.analysis.regression import (
    bootstrap_coefficients,
    coefficient_plot,
    factorial_heatmap,
    grouped_plot,
    grouped_summary,
)
from spacemarl.analysis.report import markdown_table, write_csv
from spacemarl.analysis.stats import iqm
from spacemarl.experiments.framework import Analysis, Reproduction, Section
from spacemarl.pipeline.cell import spec_cell
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import Cell

ENV_ID = "scouts-v0"
SCORE = "map_quality"
QUANTITY = "map quality R of the greedy team on the fixed evaluation episodes"
DOCUMENT_FIG3 = "seed 002 §4.1, Figs. 3-4"
DOCUMENT_FIG5 = "seed 002 §4.2, Fig. 5"
DOCUMENT_FIG6 = "seed 002 §4.3, Fig. 6"
DOCUMENT_FIG7 = "seed 002 §4.4, Figs. 7-8"
DOCUMENT_LEARNERS = "seed 002 §4 (learners compared)"
N_BOOT = 2000
# -- the decision rules, fixed before any run ------------------------------------------------
BEATS = Rule.above(0.0)  # the whole 95 % interval above 0
HURTS = Rule.below(0.0)
NO_EFFECT = Rule.contains(0.0)
# "fake groups barely matter": R lost from 0 to the most fake groups, averaged over the agent
# levels, is below 0.05 (5 % of the map) over its whole interval
BARELY = Rule.below(0.05)
# "fake groups are minor": |β_fake| is below a quarter of |β_agents| over the whole interval
MINOR_FRACTION = 0.25
# The claims a quick claim test asserts (statement, study), chosen before any run: the
# seed's two headline findings as study 4 measures them, so the test trains study 4's cells
# only (8 at the quick size); study 1's "agents dominate" is reported
ASSERTED_AT_QUICK: frozenset[tuple[str, str]] = frozenset(
    {
        ("agents have the largest coefficient", "resource-focused"),
        ("|size| > |spread|", "resource-focused"),
    }
)
FACTORS_1 = ("agents", "fake_groups", "sensor_failure", "agent_failure", "agent_id")
FACTORS_4 = ("agents", "episode_ticks", "spread", "size")


@dataclass(frozen=True)
class Mission:
    """One mission setting: the environment's settings a study varies.

    Attributes:
        agents: scouts (``num_agents``).
        fake_groups: fake groups in the satellite prior (``n_fake``; 5 real groups).
        sensor_failure: probability a reading returns 0 (``sensor_dropout``).
        agent_failure: probability a scout is dead from the start (``dead_at_start_prob``).
        agent_id: the binary agent id in the observation.
        episode_ticks: the episode's budget in ticks (the seed's "timesteps").
        spread: max distance of a cluster centre from the map centre (``cluster_spread``).
        size: mean cluster diameter / 4, in cells (``cluster_size``).
    """

    agents: int
    fake_groups: int
    sensor_failure: float
    agent_failure: float
    agent_id: bool
    episode_ticks: int
    spread: float
    size: float

    def overrides(self, max_size: float) -> dict[str, Any]:
        """The environment settings (``spacemarl train --set``) of this mission; the field's
        window is sized for ``max_size`` so every mission of a run shares its programs."""
        return {
            "num_agents": self.agents,
            "n_fake": self.fake_groups,
            "sensor_dropout": self.sensor_failure,
            "dead_at_start_prob": self.agent_failure,
            "agent_id": self.agent_id,
            "episode_ticks": self.episode_ticks,
            "cluster_spread": self.spread,
            "cluster_size": self.size,
            "max_cluster_size": max_size,
        }

    def factor(self, name: str) -> float:
        """The value of factor ``name`` (an attribute; the id as 0/1)."""
        return float(getattr(self, name))


def mission_key(m: Mission) -> str:
    """``n=<agents>-fake=<f>-sensor=<p>-fail=<p>-id=<0|1>-ticks=<t>-spread=<s>-size=<d>``."""
    return (
        f"n={m.agents}-fake={m.fake_groups}-sensor={m.sensor_failure:g}-"
        f"fail={m.agent_failure:g}-id={int(m.agent_id)}-ticks={m.episode_ticks}-"
        f"spread={m.spread:g}-size={m.size:g}"
    )


@dataclass(frozen=True)
class ScoutsParametersSize:
    """One size of the reproduction (every field JSON-able, stored in ``config.json``).

    Attributes:
        preset: the scouts preset every mission starts from (the seed's: ``seed``).
        base: the mission settings a study does not vary.
        trials: seeds per cell (vmapped in one process; the seed's 5).
        generations, population, hidden: neuroevolution's budget and network.
        eval_episodes: fixed evaluation episodes of every trained team.
        agents_1, fake_1, sensor_1, failure_1: study 1's levels (the id is always off/on).
        agents_2: study 2's team sizes (id off/on).
        agents_3, fake_3: study 3's heatmap axes.
        agents_4, ticks_4, spread_4, size_4: study 4's levels.
        learners: the learners compared on ``base`` (empty: no comparison).
        learner_episodes: the comparison's budget in team episodes per trial, the same for
            every learner.
    """

    preset: str
    base: Mission
    trials: int
    generations: int
    population: int
    hidden: int
    eval_episodes: int
    agents_1: tuple[int, ...]
    fake_1: tuple[int, ...]
    sensor_1: tuple[float, ...]
    failure_1: tuple[float, ...]
    agents_2: tuple[int, ...]
    agents_3: tuple[int, ...]
    fake_3: tuple[int, ...]
    agents_4: tuple[int, ...]
    ticks_4: tuple[int, ...]
    spread_4: tuple[float, ...]
    size_4: tuple[float, ...]
    learners: tuple[str, ...] = ("neuroevolution", "reinforce", "dqn")
    learner_episodes: int = 0

    @property
    def max_size(self) -> float:
        """The largest cluster size of any mission of this size (the field's window)."""
        return max((self.base.size, *self.size_4))

    @property
    def ticks_per_decision(self) -> int:
        """Ticks per high-level decision (every preset: 4)."""
        return 4


SEED_BASE = Mission(
    agents=6,
    fake_groups=0,
    sensor_failure=0.0,
    agent_failure=0.0,
    agent_id=False,
    episode_ticks=400,
    spread=20.0,
    size=1.0,
)
SIZES: dict[str, ScoutsParametersSize] = {
    # seconds: the pipeline end to end on the 16 × 16 world; two factors per study vary
    # (the others' claims are not run at this size), no learner comparison
    "smoke": ScoutsParametersSize(
        preset="small",
        base=dataclasses.replace(SEED_BASE, agents=2, episode_ticks=40, spread=5.0),
        trials=2,
        generations=2,
        population=4,
        hidden=4,
        eval_episodes=2,
        agents_1=(1, 2),
        fake_1=(0,),
        sensor_1=(0.0,),
        failure_1=(0.0,),
        agents_2=(1, 2),
        agents_3=(1, 2),
        fake_3=(0, 2),
        agents_4=(2,),
        ticks_4=(40,),
        spread_4=(2.0, 5.0),
        size_4=(0.5, 1.0),
        learners=(),
    ),
    # minutes on 2 cores: the seed's world, every factor shrunk to two levels, a small budget
    "quick": ScoutsParametersSize(
        preset="seed",
        base=SEED_BASE,
        trials=5,
        generations=10,
        population=10,
        hidden=10,
        eval_episodes=4,
        agents_1=(1, 8),
        fake_1=(0, 10),
        sensor_1=(0.0, 0.1),
        failure_1=(0.0, 0.15),
        agents_2=(1, 4, 8),
        agents_3=(1, 8),
        fake_3=(0, 20),
        agents_4=(1, 8),
        ticks_4=(400,),
        spread_4=(10.0, 30.0),
        size_4=(0.5, 2.0),
        learner_episodes=100,
    ),
    # ≤ 20 minutes on a small machine: three levels where the seed has three
    "medium": ScoutsParametersSize(
        preset="seed",
        base=SEED_BASE,
        trials=5,
        generations=30,
        population=20,
        hidden=10,
        eval_episodes=8,
        agents_1=(1, 6, 12),
        fake_1=(0, 10),
        sensor_1=(0.0, 0.1),
        failure_1=(0.0, 0.15),
        agents_2=(1, 4, 8, 12),
        agents_3=(1, 6, 12),
        fake_3=(0, 10, 20),
        agents_4=(1, 6, 12),
        ticks_4=(200, 400),
        spread_4=(10.0, 30.0),
        size_4=(0.5, 2.0),
        learner_episodes=600,
    ),
    # the seed's design (2,700 trainings in study 4 alone): a Ray cluster's job
    "full": ScoutsParametersSize(
        preset="seed",
        base=SEED_BASE,
        trials=5,
        generations=200,
        population=50,
        hidden=10,
        eval_episodes=8,
        agents_1=(1, 6, 12),
        fake_1=(0, 10),
        sensor_1=(0.0, 0.1),
        failure_1=(0.0, 0.15),
        agents_2=tuple(range(1, 21)),
        agents_3=(1, 4, 8, 12, 16, 20),
        fake_3=(0, 5, 10, 15, 20),
        agents_4=tuple(range(1, 21)),
        ticks_4=(200, 400, 600),
        spread_4=(10.0, 20.0, 30.0),
        size_4=(0.5, 1.25, 2.0),
        learner_episodes=10_000,
    ),
}


# -- the studies' missions ---------------------------------------------------------------
def study_missions(size: ScoutsParametersSize) -> dict[str, list[Mission]]:
    """Each study's missions, full factorial in the order of its factors (last fastest)."""
    b = size.base
    rep = dataclasses.replace
    return {
        "agent-focused": [
            rep(
                b,
                agents=n,
                fake_groups=f,
                sensor_failure=s,
                agent_failure=a,
                agent_id=i,
            )
            for n in size.agents_1
            for f in size.fake_1
            for s in size.sensor_1
            for a in size.failure_1
            for i in (False, True)
        ],
        "agent-id": [rep(b, agents=n, agent_id=i) for n in size.agents_2 for i in (False, True)],
        "satellite": [rep(b, agents=n, fake_groups=f) for n in size.agents_3 for f in size.fake_3],
        "resource-focused": [
            rep(b, agents=n, episode_ticks=t, spread=s, size=d)
            for n in size.agents_4
            for t in size.ticks_4
            for s in size.spread_4
            for d in size.size_4
        ],
    }


def training_spec(size: ScoutsParametersSize, mission: Mission) -> RunSpec:
    """Neuroevolution of one homogeneous team policy on ``mission`` (the seed's instrument)."""
    return RunSpec(
        env_id=ENV_ID,
        algo="neuroevolution",
        preset=size.preset,
        overrides=mission.overrides(size.max_size),
        config={
            "population_size": size.population,
            "hidden_size": size.hidden,
            "eval_episodes": size.eval_episodes,
        },
        seeds=size.trials,
        updates=size.generations,
        chunk=size.generations,
        eval_episodes=size.eval_episodes,
    )


def learner_spec(size: ScoutsParametersSize, learner: str) -> RunSpec:
    """``learner`` on the base mission with a budget of ``learner_episodes`` team episodes per
    trial: neuroevolution ``population × generations`` episodes; REINFORCE and DQN 16
    environments × whole episodes of decisions; every policy shared by the team (homogeneous,
    the seed's), no agent id."""
    b = size.base
    decisions = b.episode_ticks // size.ticks_per_decision
    episodes = size.learner_episodes
    envs = 16
    config: dict[str, Any]
    if learner == "neuroevolution":
        updates = max(1, episodes // size.population)
        config = {
            "population_size": size.population,
            "hidden_size": size.hidden,
            "eval_episodes": size.eval_episodes,
        }
    elif learner == "reinforce":
        # one update per whole episode of every environment: exact Monte-Carlo returns
        updates = max(1, episodes // envs)
        config = {
            "num_envs": envs,
            "rollout_length": decisions,
            "share_parameters": True,
            "agent_ids": False,
        }
    elif learner == "dqn":
        steps = 4
        updates = max(1, episodes * decisions // (envs * steps))
        config = {
            "num_envs": envs,
            "steps_per_update": steps,
            "total_updates": updates,
            "batch_size": 128,
            "learning_starts": 256,
            "hidden_sizes": [64, 64],
            "epsilon_schedule": "linear",
            "epsilon_decay_updates": max(1, updates // 2),
            "share_parameters": True,
            "agent_ids": False,
        }
    else:
        raise ValueError(
            f"scouts-parameters: learner {learner!r} is not compared; expected one of "
            "('neuroevolution', 'reinforce', 'dqn')"
        )
    return RunSpec(
        env_id=ENV_ID,
        algo=learner,
        preset=size.preset,
        overrides=b.overrides(size.max_size),
        config=config,
        seeds=size.trials,
        updates=updates,
        chunk=updates,
        eval_episodes=size.eval_episodes,
    )


def learner_key(learner: str) -> str:
    """``learners-<learner>``."""
    return f"learners-{learner}"


def grid(size: ScoutsParametersSize) -> list[Cell]:
    """Every cell: each distinct mission once (studies share missions) and the learners; the
    resource-focused study first, then the learners (a run stopped early has a headline claim
    and the learners' figure)."""
    cells: dict[str, Cell] = {}
    studies = study_missions(size)

    def add(name: str) -> None:
        for m in studies[name]:
            key = mission_key(m)
            cells.setdefault(key, spec_cell(key, training_spec(size, m)))

    add("resource-focused")
    for learner in size.learners:
        cells[learner_key(learner)] = spec_cell(learner_key(learner), learner_spec(size, learner))
    for name in ("agent-focused", "agent-id", "satellite"):
        add(name)
    return list(cells.values())


# -- reading the results -----------------------------------------------------------------
def trial_scores(result: Mapping[str, Any]) -> np.ndarray:
    """``(trials,)`` the map quality R of each trial's greedy team (the evaluation's mean)."""
    return np.asarray(result["evaluation"]["info"][SCORE], np.float64)


def _have(results: Mapping[str, Any], missions: Sequence[Mission]) -> bool:
    return all(mission_key(m) in results for m in missions)


def design_matrix(
    results: Mapping[str, Any], missions: Sequence[Mission], factors: Sequence[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(X (cells · trials, k), y (cells · trials,), cell (cells · trials,) int)``: one row
    per training (trial) of each mission."""
    rows, ys, cell = [], [], []
    for i, m in enumerate(missions):
        scores = trial_scores(results[mission_key(m)])
        for value in scores:
            rows.append([m.factor(f) for f in factors])
            ys.append(value)
            cell.append(i)
    return np.asarray(rows, np.float64), np.asarray(ys, np.float64), np.asarray(cell)


def _varied(missions: Sequence[Mission], factors: Sequence[str]) -> list[str]:
    """The factors that take more than one level over ``missions``."""
    return [f for f in factors if len({m.factor(f) for m in missions}) > 1]


def _interval(draws: np.ndarray) -> tuple[float, float]:
    low, high = np.quantile(draws, [0.025, 0.975])
    return float(low), float(high)


def _mean_by(
    results: Mapping[str, Any], missions: Sequence[Mission]
) -> np.ndarray:  # (missions, trials)
    return np.stack([trial_scores(results[mission_key(m)]) for m in missions])


@dataclass(frozen=True)
class StudyFit:
    """A study's fit: the factors varied, the classical fit and its bootstrap draws."""

    factors: tuple[str, ...]
    coef: dict[str, float]
    draws: dict[str, np.ndarray]
    r2: float
    n: int
    table: list[list[Any]]


def fit_study(
    results: Mapping[str, Any],
    missions: Sequence[Mission],
    factors: Sequence[str],
    run_dir: Path,
    figure: str,
    title: str,
    seed: int = 0,
) -> tuple[StudyFit, Path]:
    """OLS of R on the study's varied factors (standardised), bootstrap over trainings (the
    independent unit), and its coefficient plot (seed Figs. 4, 7)."""
    varied = _varied(missions, factors)
    x, y, cell = design_matrix(results, missions, varied)
    groups = np.arange(len(y))  # every training is independent
    fit, draws = bootstrap_coefficients(x, y, varied, groups=groups, n_boot=N_BOOT, seed=seed)
    path = coefficient_plot(fit, run_dir / "figures" / figure, title=title)
    table = [
        [r["factor"], f"{r['coef']:+.4f}", f"[{r['low']:+.4f}, {r['high']:+.4f}]"]
        for r in fit.table()
    ]
    del cell
    return (
        StudyFit(
            tuple(varied),
            {f: float(c) for f, c in zip(varied, fit.coef, strict=True)},
            {f: draws[:, j] for j, f in enumerate(varied)},
            float(fit.r2),
            int(fit.n),
            table,
        ),
        path,
    )


def _coef_claim(
    fit: StudyFit,
    factor: str,
    statement: str,
    document: str,
    rule: Rule,
    study: str,
) -> Claim:
    low, high = _interval(fit.draws[factor])
    return Claim.from_interval(
        statement,
        document,
        statistic=f"standardised OLS coefficient of {factor} on R ({fit.n} trainings; "
        f"{N_BOOT} bootstrap resamples of the trainings)",
        estimate=fit.coef[factor],
        ci_low=low,
        ci_high=high,
        rule=rule,
        n_seeds=fit.n,
        labels={"study": study},
        asserted=(statement, study) in ASSERTED_AT_QUICK,
    )


def _contrast_claim(
    fit: StudyFit,
    estimate: float,
    draws: np.ndarray,
    statement: str,
    document: str,
    statistic: str,
    rule: Rule,
    study: str,
) -> Claim:
    low, high = _interval(draws)
    return Claim.from_interval(
        statement,
        document,
        statistic=f"{statistic} ({fit.n} trainings; {N_BOOT} bootstrap resamples of the trainings)",
        estimate=estimate,
        ci_low=low,
        ci_high=high,
        rule=rule,
        n_seeds=fit.n,
        labels={"study": study},
        asserted=(statement, study) in ASSERTED_AT_QUICK,
    )


def _not_run(statement: str, document: str, rule: Rule, study: str, reason: str) -> Claim:
    return Claim.not_run(
        statement,
        document,
        rule=rule,
        reason=reason,
        labels={"study": study},
        asserted=(statement, study) in ASSERTED_AT_QUICK,
    )


STUDY_1_CLAIMS: tuple[tuple[str, Rule], ...] = (
    ("agents have the largest coefficient", BEATS),
    ("sensor failure slightly helps (β > 0)", BEATS),
    ("agent failure costs (β < 0)", HURTS),
    ("fake groups are minor (|β_fake| < |β_agents| / 4)", BEATS),
    ("the id helps more with the largest team than with the smallest", BEATS),
)


def analyse_agent_focused(
    results: Mapping[str, Any], size: ScoutsParametersSize, run_dir: Path
) -> tuple[list[Claim], dict[str, Path], list[Section]]:
    """Study 1: the regression (Fig. 4), the grouped panels (Fig. 3) and their claims."""
    study, doc = "agent-focused", DOCUMENT_FIG3
    missions = study_missions(size)[study]
    if not _have(results, missions):
        reason = "the study's cells did not run (--cells)"
        return [_not_run(s, doc, r, study, reason) for s, r in STUDY_1_CLAIMS], {}, []
    fit, coef_path = fit_study(
        results,
        missions,
        FACTORS_1,
        run_dir,
        "fig4_coefficients_agent_focused.png",
        f"agent-focused study: standardised coefficients on R ({size.trials} trials per cell)",
    )
    x, y, _ = design_matrix(results, missions, FACTORS_1)
    panels = [
        grouped_summary(x, y, FACTORS_1, factor, "agents")
        for factor in FACTORS_1
        if factor != "agents" and factor in fit.factors
    ]
    grouped_path = grouped_plot(
        panels,
        run_dir / "figures" / "fig3_grouped_agent_focused.png",
        title="R by parameter level, grouped by the number of agents",
    )
    write_csv(
        run_dir / "results" / "agent_focused.csv",
        [*FACTORS_1, "trial", "map_quality"],
        ([*row, i % size.trials, value] for i, (row, value) in enumerate(zip(x, y, strict=True))),
    )
    claims: list[Claim] = []
    others = [f for f in fit.factors if f != "agents"]
    draws = fit.draws
    if "agents" in fit.factors and others:
        top_other = np.max(np.stack([np.abs(draws[f]) for f in others]), axis=0)
        estimate = abs(fit.coef["agents"]) - max(abs(fit.coef[f]) for f in others)
        claims.append(
            _contrast_claim(
                fit,
                estimate,
                np.abs(draws["agents"]) - top_other,
                "agents have the largest coefficient",
                doc,
                "|β_agents| − max over the other factors of |β|",
                BEATS,
                study,
            )
        )
    named = {
        "sensor_failure": "sensor failure slightly helps (β > 0)",
        "agent_failure": "agent failure costs (β < 0)",
    }
    for factor, statement in named.items():
        rule = dict(STUDY_1_CLAIMS)[statement]
        if factor in fit.factors:
            claims.append(_coef_claim(fit, factor, statement, doc, rule, study))
    if "fake_groups" in fit.factors and "agents" in fit.factors:
        claims.append(
            _contrast_claim(
                fit,
                MINOR_FRACTION * abs(fit.coef["agents"]) - abs(fit.coef["fake_groups"]),
                MINOR_FRACTION * np.abs(draws["agents"]) - np.abs(draws["fake_groups"]),
                "fake groups are minor (|β_fake| < |β_agents| / 4)",
                doc,
                "|β_agents| / 4 − |β_fake|",
                BEATS,
                study,
            )
        )
    claims.append(id_growth_claim(results, missions, size, study, doc))
    measured = {c.statement for c in claims}
    claims += [
        _not_run(s, doc, r, study, "a factor has one level at this size")
        for s, r in STUDY_1_CLAIMS
        if s not in measured
    ]
    section = Section(
        "Study 1: agent-focused factorial (seed Figs. 3, 4)",
        [
            f"{len(missions)} missions × {size.trials} trials = {fit.n} trainings; levels: agents "
            f"{list(size.agents_1)}, fake groups {list(size.fake_1)}, sensor failure "
            f"{list(size.sensor_1)}, agent failure {list(size.failure_1)}, agent id off/on. "
            f"OLS of R on the standardised factors, R² = {fit.r2:.3f}.",
            "",
            *markdown_table(
                ["factor", "coefficient", "95 % interval (bootstrap over trainings)"], fit.table
            ),
            "",
            "Per training: `results/agent_focused.csv`.",
        ],
    )
    figures = {"Fig. 3: R by parameter, per number of agents": grouped_path}
    figures["Fig. 4: coefficients of the agent-focused study"] = coef_path
    return claims, figures, [section]


def id_growth_claim(
    results: Mapping[str, Any],
    missions: Sequence[Mission],
    size: ScoutsParametersSize,
    study: str,
    document: str,
    seed: int = 0,
) -> Claim:
    """``[R(id) − R(no id)]`` with the most agents minus the same with the fewest, each side
    averaged over the study's other factors; bootstrap of the trials within each cell."""
    statement = "the id helps more with the largest team than with the smallest"
    agents = sorted({m.agents for m in missions})
    if len(agents) < 2:
        return _not_run(statement, document, BEATS, study, "one team size at this size")
    rng = np.random.default_rng(seed)

    def gain(n: int, draw: bool) -> float:
        on = [m for m in missions if m.agents == n and m.agent_id]
        off = [m for m in missions if m.agents == n and not m.agent_id]

        def mean(group: list[Mission]) -> float:
            values = []
            for m in group:
                scores = trial_scores(results[mission_key(m)])
                if draw:
                    scores = scores[rng.integers(0, len(scores), len(scores))]
                values.append(scores.mean())
            return float(np.mean(values))

        return mean(on) - mean(off)

    estimate = gain(agents[-1], False) - gain(agents[0], False)
    draws = np.array([gain(agents[-1], True) - gain(agents[0], True) for _ in range(N_BOOT)])
    low, high = _interval(draws)
    return Claim.from_interval(
        statement,
        document,
        statistic=f"[R(id) − R(no id)] at {agents[-1]} agents minus at {agents[0]}, means over "
        f"the other factors; {N_BOOT} resamples of the trials within each cell",
        estimate=estimate,
        ci_low=low,
        ci_high=high,
        rule=BEATS,
        n_seeds=size.trials,
        labels={"study": study},
        asserted=(statement, study) in ASSERTED_AT_QUICK,
    )


STUDY_2_CLAIMS: tuple[tuple[str, Rule], ...] = (
    ("with the id better than without (teams of 2 or more)", BEATS),
    ("the id changes nothing for one agent", NO_EFFECT),
    ("R per agent falls from the smallest to the largest team", BEATS),
)


def analyse_agent_id(
    results: Mapping[str, Any], size: ScoutsParametersSize, run_dir: Path
) -> tuple[list[Claim], dict[str, Path], list[Section]]:
    """Study 2: R and R per agent against the team size, id on/off (Fig. 5)."""
    study, doc = "agent-id", DOCUMENT_FIG5
    missions = study_missions(size)[study]
    if not _have(results, missions):
        reason = "the study's cells did not run (--cells)"
        return [_not_run(s, doc, r, study, reason) for s, r in STUDY_2_CLAIMS], {}, []
    agents = sorted(set(size.agents_2))
    b = size.base

    def table(on: bool) -> np.ndarray:  # (teams, trials)
        return _mean_by(results, [dataclasses.replace(b, agents=n, agent_id=on) for n in agents])

    with_id, without = table(True), table(False)
    xs = np.asarray(agents, np.float64)
    fig_r = plots.sweep_plot(
        xs,
        {"with id": with_id, "without id": without},
        run_dir / "figures" / "fig5_agent_id.png",
        title="R against the number of agents",
        xlabel="agents",
        ylabel="map quality R",
    )
    fig_per = plots.sweep_plot(
        xs,
        {"with id": with_id / xs[:, None], "without id": without / xs[:, None]},
        run_dir / "figures" / "fig5_agent_id_per_agent.png",
        title="R per agent against the number of agents",
        xlabel="agents",
        ylabel="R / agents",
    )
    claims: list[Claim] = []
    label = {"study": study}
    many = [i for i, n in enumerate(agents) if n >= 2]
    if many:
        claims.append(
            Claim.paired(
                with_id[many].mean(axis=0),
                without[many].mean(axis=0),
                STUDY_2_CLAIMS[0][0],
                doc,
                quantity=f"{QUANTITY}, mean over teams of {[agents[i] for i in many]}",
                rule=BEATS,
                labels=label,
            )
        )
    if agents[0] == 1:
        claims.append(
            Claim.paired(
                with_id[0],
                without[0],
                STUDY_2_CLAIMS[1][0],
                doc,
                quantity=f"{QUANTITY} with one agent",
                rule=NO_EFFECT,
                labels=label,
            )
        )
    if len(agents) >= 2:
        pooled = (with_id + without) / 2 / xs[:, None]
        claims.append(
            Claim.paired(
                pooled[0],
                pooled[-1],
                STUDY_2_CLAIMS[2][0],
                doc,
                quantity=f"R / agents (id on and off averaged), {agents[0]} vs {agents[-1]} agents",
                rule=BEATS,
                labels=label,
            )
        )
    measured = {c.statement for c in claims}
    claims += [
        _not_run(s, doc, r, study, "too few team sizes at this size")
        for s, r in STUDY_2_CLAIMS
        if s not in measured
    ]
    rows = [
        [n, f"{iqm(without[i]):.3f}", f"{iqm(with_id[i]):.3f}", f"{iqm(with_id[i] / n):.3f}"]
        for i, n in enumerate(agents)
    ]
    section = Section(
        "Study 2: agent id on/off against the team size (seed Fig. 5)",
        markdown_table(
            ["agents", "R without id (IQM)", "R with id (IQM)", "R/agent with id"], rows
        ),
    )
    figures = {"Fig. 5: R against agents, id on/off": fig_r, "Fig. 5: R per agent": fig_per}
    return claims, figures, [section]


STUDY_3_CLAIMS: tuple[tuple[str, Rule], ...] = (
    ("more agents map more (heatmap rows)", BEATS),
    ("fake groups barely matter (R lost < 0.05 at the most fake groups)", BARELY),
)


def analyse_satellite(
    results: Mapping[str, Any], size: ScoutsParametersSize, run_dir: Path
) -> tuple[list[Claim], dict[str, Path], list[Section]]:
    """Study 3: agents × fake groups heatmap (Fig. 6) and its two claims, paired by trial."""
    study, doc = "satellite", DOCUMENT_FIG6
    missions = study_missions(size)[study]
    if not _have(results, missions):
        reason = "the study's cells did not run (--cells)"
        return [_not_run(s, doc, r, study, reason) for s, r in STUDY_3_CLAIMS], {}, []
    x, y, _ = design_matrix(results, missions, ("agents", "fake_groups"))
    heat = factorial_heatmap(
        x,
        y,
        ("agents", "fake_groups"),
        "agents",
        "fake_groups",
        run_dir / "figures" / "fig6_agents_fake_groups.png",
        title=f"mean R by agents and fake groups ({size.base.fake_groups + 5} groups max real 5)",
        cbar_label="map quality R",
    )
    agents, fakes = sorted(set(size.agents_3)), sorted(set(size.fake_3))
    b = size.base

    def row(**changes: Any) -> np.ndarray:
        return trial_scores(results[mission_key(dataclasses.replace(b, **changes))])

    claims: list[Claim] = []
    label = {"study": study}
    if len(agents) >= 2:
        most = np.mean([row(agents=agents[-1], fake_groups=f) for f in fakes], axis=0)
        fewest = np.mean([row(agents=agents[0], fake_groups=f) for f in fakes], axis=0)
        claims.append(
            Claim.paired(
                most,
                fewest,
                STUDY_3_CLAIMS[0][0],
                doc,
                quantity=f"{QUANTITY}: {agents[-1]} vs {agents[0]} agents, mean over fake groups",
                rule=BEATS,
                labels=label,
            )
        )
    if len(fakes) >= 2:
        clean = np.mean([row(agents=n, fake_groups=fakes[0]) for n in agents], axis=0)
        noisy = np.mean([row(agents=n, fake_groups=fakes[-1]) for n in agents], axis=0)
        claims.append(
            Claim.paired(
                clean,
                noisy,
                STUDY_3_CLAIMS[1][0],
                doc,
                quantity=f"{QUANTITY}: {fakes[0]} vs {fakes[-1]} fake groups, mean over agents",
                rule=BARELY,
                labels=label,
            )
        )
    measured = {c.statement for c in claims}
    claims += [
        _not_run(s, doc, r, study, "one level at this size")
        for s, r in STUDY_3_CLAIMS
        if s not in measured
    ]
    summary = grouped_summary(x, y, ("agents", "fake_groups"), "fake_groups", "agents")
    rows = [
        [f"{n:g}", *(f"{v:.3f}" for v in summary.mean[i])]
        for i, n in enumerate(summary.within_levels)
    ]
    section = Section(
        "Study 3: agents × fake groups (seed Fig. 6)",
        [
            "Mean R over the trials (5 real groups in every mission):",
            "",
            *markdown_table(["agents", *(f"{f:g} fake" for f in summary.levels)], rows),
        ],
    )
    return claims, {"Fig. 6: R by agents and fake groups": heat}, [section]


STUDY_4_CLAIMS: tuple[tuple[str, Rule], ...] = (
    ("size hurts (β < 0)", HURTS),
    ("spread hurts (β < 0)", HURTS),
    ("|size| > |spread|", BEATS),
    ("agents have the largest coefficient", BEATS),
)


def analyse_resource_focused(
    results: Mapping[str, Any], size: ScoutsParametersSize, run_dir: Path
) -> tuple[list[Claim], dict[str, Path], list[Section]]:
    """Study 4: the regression (Fig. 7), R against agents per size and spread (Fig. 8)."""
    study, doc = "resource-focused", DOCUMENT_FIG7
    missions = study_missions(size)[study]
    if not _have(results, missions):
        reason = "the study's cells did not run (--cells)"
        return [_not_run(s, doc, r, study, reason) for s, r in STUDY_4_CLAIMS], {}, []
    fit, coef_path = fit_study(
        results,
        missions,
        FACTORS_4,
        run_dir,
        "fig7_coefficients_resource_focused.png",
        f"resource-focused study: standardised coefficients on R ({size.trials} trials)",
    )
    claims: list[Claim] = []
    for factor, statement in (("size", "size hurts (β < 0)"), ("spread", "spread hurts (β < 0)")):
        if factor in fit.factors:
            claims.append(_coef_claim(fit, factor, statement, doc, HURTS, study))
    if "size" in fit.factors and "spread" in fit.factors:
        claims.append(
            _contrast_claim(
                fit,
                abs(fit.coef["size"]) - abs(fit.coef["spread"]),
                np.abs(fit.draws["size"]) - np.abs(fit.draws["spread"]),
                "|size| > |spread|",
                doc,
                "|β_size| − |β_spread|",
                BEATS,
                study,
            )
        )
    others = [f for f in fit.factors if f != "agents"]
    if "agents" in fit.factors and others:
        top = np.max(np.stack([np.abs(fit.draws[f]) for f in others]), axis=0)
        claims.append(
            _contrast_claim(
                fit,
                abs(fit.coef["agents"]) - max(abs(fit.coef[f]) for f in others),
                np.abs(fit.draws["agents"]) - top,
                "agents have the largest coefficient",
                doc,
                "|β_agents| − max over the other factors of |β|",
                BEATS,
                study,
            )
        )
    measured = {c.statement for c in claims}
    claims += [
        _not_run(s, doc, r, study, "a factor has one level at this size")
        for s, r in STUDY_4_CLAIMS
        if s not in measured
    ]
    agents = sorted(set(size.agents_4))
    ticks = max(size.ticks_4)
    lines = {}
    for d in sorted(set(size.size_4)):
        for s in sorted(set(size.spread_4)):
            group = [
                dataclasses.replace(size.base, agents=n, episode_ticks=ticks, spread=s, size=d)
                for n in agents
            ]
            lines[f"size {d:g}, spread {s:g}"] = _mean_by(results, group)
    fig8 = plots.sweep_plot(
        np.asarray(agents, np.float64),
        lines,
        run_dir / "figures" / "fig8_agents_size_spread.png",
        title=f"R against agents per cluster size and spread ({ticks} ticks)",
        xlabel="agents",
        ylabel="map quality R",
    )
    x, y, _ = design_matrix(results, missions, FACTORS_4)
    write_csv(
        run_dir / "results" / "resource_focused.csv",
        [*FACTORS_4, "trial", "map_quality"],
        ([*row, i % size.trials, value] for i, (row, value) in enumerate(zip(x, y, strict=True))),
    )
    rows = [[name, *(f"{iqm(v):.3f}" for v in table)] for name, table in lines.items()]
    section = Section(
        "Study 4: resource-focused factorial (seed Figs. 7, 8)",
        [
            f"{len(missions)} missions × {size.trials} trials = {fit.n} trainings; levels: agents "
            f"{agents}, episode ticks {list(size.ticks_4)}, spread {list(size.spread_4)}, size "
            f"{list(size.size_4)}. OLS on the standardised factors, R² = {fit.r2:.3f}.",
            "",
            *markdown_table(
                ["factor", "coefficient", "95 % interval (bootstrap over trainings)"], fit.table
            ),
            "",
            f"R (IQM over trials) against agents at {ticks} ticks:",
            "",
            *markdown_table(["size, spread", *(f"{n} agents" for n in agents)], rows),
            "",
            "Per training: `results/resource_focused.csv`.",
        ],
    )
    figures = {
        "Fig. 7: coefficients of the resource-focused study": coef_path,
        "Fig. 8: R against agents per size and spread": fig8,
    }
    return claims, figures, [section]


LEARNER_CLAIMS: tuple[tuple[str, Rule], ...] = (
    ("neuroevolution varies least across trials", BEATS),
)


def spread_gap(values: Mapping[str, np.ndarray], seed: int = 0) -> tuple[float, float, float]:
    """``min over the RL learners of their std across trials − neuroevolution's std``, with a
    95 % interval from resampling each learner's trials independently."""
    rng = np.random.default_rng(seed)
    names = [n for n in values if n != "neuroevolution"]

    def gap(draw: bool) -> float:
        def sd(v: np.ndarray) -> float:
            v = v[rng.integers(0, len(v), len(v))] if draw else v
            return float(np.std(v, ddof=1))

        return min(sd(values[n]) for n in names) - sd(values["neuroevolution"])

    draws = np.array([gap(True) for _ in range(N_BOOT)])
    low, high = _interval(draws)
    return gap(False), low, high


def analyse_learners(
    results: Mapping[str, Any], size: ScoutsParametersSize, run_dir: Path
) -> tuple[list[Claim], dict[str, Path], list[Section]]:
    """The learners compared on the base mission: one figure of R across trials."""
    doc, study = DOCUMENT_LEARNERS, "learners"
    statement, rule = LEARNER_CLAIMS[0]
    keys = [learner_key(n) for n in size.learners]
    if not size.learners or not all(k in results for k in keys):
        reason = "the learner cells did not run (--cells) or none at this size"
        return [_not_run(statement, doc, rule, study, reason)], {}, []
    values = {n: trial_scores(results[learner_key(n)]) for n in size.learners}
    figure = plots.final_bars(
        values,
        run_dir / "figures" / "learners_map_quality.png",
        title=f"learners on the base mission ({size.learner_episodes} team episodes per trial)",
        ylabel="map quality R",
    )
    claims: list[Claim] = []
    if "neuroevolution" in values and len(values) >= 2:
        estimate, low, high = spread_gap(values)
        claims.append(
            Claim.from_interval(
                statement,
                doc,
                statistic="min over REINFORCE and DQN of the std of R across trials − "
                f"neuroevolution's; {N_BOOT} resamples of each learner's trials",
                estimate=estimate,
                ci_low=low,
                ci_high=high,
                rule=rule,
                n_seeds=size.trials,
                labels={"study": study},
            )
        )
    else:
        claims.append(_not_run(statement, doc, rule, study, "fewer than two learners"))
    rows = [
        [
            name,
            f"{iqm(v):.3f}",
            f"{float(np.mean(v)):.3f}",
            f"{float(np.std(v, ddof=1)) if len(v) > 1 else 0.0:.3f}",
            f"{float(v.min()):.3f}–{float(v.max()):.3f}",
        ]
        for name, v in values.items()
    ]
    section = Section(
        "Learners compared (seed §4: similar quality; neuroevolution the least variation)",
        [
            f"Base mission, {size.trials} trials each, {size.learner_episodes} team episodes per "
            "trial for every learner; homogeneous (shared) team policies, no agent id.",
            "",
            *markdown_table(["learner", "R IQM", "mean", "std across trials", "range"], rows),
        ],
    )
    return claims, {"learners: map quality across trials": figure}, [section]


def analyse(results: Mapping[str, Any], size: ScoutsParametersSize, run_dir: Path) -> Analysis:
    """Every study's claims, figures and sections (studies whose cells did not run: not run)."""
    (run_dir / "results").mkdir(parents=True, exist_ok=True)
    claims: list[Claim] = []
    figures: dict[str, Path] = {}
    sections = [
        Section(
            "Setting",
            [
                f"Preset `{size.preset}` of `{ENV_ID}`; every mission trained by neuroevolution "
                f"(one homogeneous team policy; population {size.population}, {size.generations} "
                f"generations, hidden {size.hidden}), {size.trials} trials per mission vmapped "
                f"in one cell, each trial's champion evaluated on {size.eval_episodes} fixed "
                "episodes; the response is the map quality R (the seed's reward).",
                f"Missions not varied by a study: {dataclasses.asdict(size.base)}.",
            ],
        )
    ]
    for part in (
        analyse_agent_focused,
        analyse_agent_id,
        analyse_satellite,
        analyse_resource_focused,
        analyse_learners,
    ):
        c, f, s = part(results, size, run_dir)
        claims += c
        figures.update(f)
        sections += s
    return Analysis(claims, figures, sections)


REPRODUCTION = Reproduction(
    name="scouts-parameters",
    title="mission parameters of the lunar scouts (seed 002)",
    sizes=SIZES,
    cells=grid,
    analyse=analyse,
)


def count_trainings(size: ScoutsParametersSize) -> dict[str, int]:
    """Trainings per study (cells × trials) and in all (distinct missions × trials)."""
    missions = study_missions(size)
    out = {name: len(ms) * size.trials for name, ms in missions.items()}
    distinct = {mission_key(m) for ms in missions.values() for m in ms}
    out["distinct"] = len(distinct) * size.trials
    out["learners"] = len(size.learners) * size.trials
    return out

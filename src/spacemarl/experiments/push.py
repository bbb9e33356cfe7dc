"""Reproduction ``push`` (seed 003): robots push targets too heavy for one of them to a goal.

The document trains hexapod robots in Unity with PPO (each robot its own reward) and MA-POCA
(one group reward) on a 20 × 1 bar of 10, 15 and 20 kg (two robots, two goal strips; Figs.
7.2–7.4: cumulative reward vs steps, PPO ahead at every mass), and MA-POCA on the preliminary
task of 3 robots and 6 targets needing 1, 2 or 3 robots (Fig. 5.6: the reward rises; the small
targets are delivered consistently, the medium and large ones are not).

Here, on ``push-v0`` (2-D, quasi-static: SPEC §4):

- learned, each a pipeline :class:`~spacemarl.pipeline.RunSpec` (seeds vmapped, the greedy
  policies evaluated on the same fixed evaluation episodes): IPPO on the per-agent reward
  (``reward="individual"``, the document's PPO), MA-POCA on the group reward (``"group"``,
  each robot's reward is the group's: ``team_reward="own"``) and MAPPO on the group reward
  beside both, on the same budget in team env-steps;
- settings: the bar at the three masses (``heavy-10/15/20``), the six targets
  (``multi``), and two the document did not test, on the 10 kg bar (which the survivor can
  still deliver alone): robots that fail for good mid-episode (``faults``: the shared fault
  model, each robot fails at a uniform step with probability :data:`FAILURE_PROB`) and robots
  that fall often (``falls``: a random stumble with probability :data:`STUMBLE_PROB` per step);
- scripted, on the same episodes (:func:`scripted_cell`): the environment's heuristic
  (get behind the target, push toward the goal) and random policy on every setting, and the
  heuristic with one robot on the bar (``solo``), which tells whether a mass needs two.

Compared on deliveries per episode (what the task is for, the same for every reward) and on
return (each learner's own reward, as the document plots them). Intervals: a learner's over
its training seeds, a scripted policy's over the evaluation episodes.

Claims (rules fixed in code before any run): PPO delivers more than MA-POCA at each mass (the
document; its result rested on hexapod locomotion — "PPO ... learned how to walk better" —
which this 2-D task lacks, so the claim has no reason to carry over); the 15 and 20 kg bars
are delivered only by two robots together (one robot alone delivers none; the pair does) and
one robot alone can deliver the 10 kg bar; MA-POCA delivers more than PPO and MAPPO when robots
fail or fall (its design claim, which the document did not test); MA-POCA's team learns the
six-target task (more deliveries than the random team).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import spacemarl.algos  # noqa: F401  (registers the learners whose configs the cells use)
from spacemarl.algos.api import make_config
from spacemarl.analysis import plots
from spacemarl.analysis.claims import Claim, Kind, Rule
from spacemarl.analysis.report import markdown_table, write_csv
from spacemarl.analysis.stats import Level, episode_level, seed_level
from spacemarl.core.registry import make
from spacemarl.envs.push import SCRIPTED_POLICIES
from spacemarl.experiments.framework import (
    Analysis,
    Reproduction,
    ResultsByKey,
    Section,
    learned_spec,
)
from spacemarl.pipeline.cell import spec_cell
from spacemarl.pipeline.curves import backfill_unfinished
from spacemarl.pipeline.evaluate import evaluate_scripted
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import Cell

NAME = "push"
ENV_ID = "push-v0"
EVAL_SEED = 30_003  # evaluation keys: the same for every cell, never used for training
CHUNKS = 10  # compiled calls per learned cell
SCRIPTED_CELL = "spacemarl.experiments.push:scripted_cell"
SCRIPTED_FORMAT = "spacemarl.push-scripted/1"
FAILURE_PROB = 0.5  # faults: each robot fails for good at a uniform step with this probability
STUMBLE_PROB = 0.01  # falls: each acting robot falls at random with this probability per step


@dataclass(frozen=True)
class Setting:
    """One task of the reproduction: a preset and the overrides that make it."""

    preset: str
    overrides: dict[str, Any]
    text: str


SETTINGS: dict[str, Setting] = {
    "heavy-10": Setting("push-heavy-10", {}, "2 robots, the 10 kg bar (one robot can, barely)"),
    "heavy-15": Setting("push-heavy-15", {}, "2 robots, the 15 kg bar (two needed)"),
    "heavy-20": Setting("push-heavy-20", {}, "2 robots, the 20 kg bar (two needed)"),
    "multi": Setting("push-multi", {}, "3 robots, 6 targets needing 1 / 1 / 2 / 2 / 3 / 3"),
    "faults": Setting(
        "push-heavy-10",
        {"failure_prob": FAILURE_PROB},
        f"the 10 kg bar, each robot removed for good mid-episode with probability {FAILURE_PROB}",
    ),
    "falls": Setting(
        "push-heavy-10",
        {"stumble_prob": STUMBLE_PROB},
        f"the 10 kg bar, each robot falls at random with probability {STUMBLE_PROB} per step",
    ),
}
HEAVY: tuple[str, ...] = ("heavy-10", "heavy-15", "heavy-20")
MASSES = {"heavy-10": 10, "heavy-15": 15, "heavy-20": 20}
LEARNERS: tuple[str, ...] = ("ippo", "mapoca", "mappo")
REWARD = {"ippo": "individual", "mapoca": "group", "mappo": "group"}
LEARNER_NAMES = {"ippo": "PPO", "mapoca": "MA-POCA", "mappo": "MAPPO"}
SCRIPTED: tuple[str, ...] = ("heuristic", "random")
SOLO = "solo-heuristic"  # the heuristic with one robot (heavy settings only)
FIELDS: tuple[str, ...] = ("deliveries", "falls")  # the environment's typed episode metrics
MEASURES: tuple[str, ...] = ("deliveries", "return", "falls")  # the evaluation table's columns

# -- the document's statements and the decision rules, fixed before any run --------------------
HEXAPOD_NOTE = (
    "the seed's result rested on hexapod locomotion (PPO 'learned how to walk better'), which "
    "this 2-D task lacks"
)
NONE_ALONE = 0.05  # "one robot delivers none": the interval of deliveries per episode below this
PPO_BEATS_POCA = "PPO delivers more than MA-POCA"
PPO_RETURN = "PPO's return exceeds MA-POCA's (each on its own reward)"
SOLO_NONE = "one robot alone delivers no bar"
PAIR_DELIVERS = "two robots together deliver the bar"
SOLO_CAN = "one robot alone can deliver the bar"
POCA_BEATS_PPO = "MA-POCA delivers more than PPO"
POCA_BEATS_MAPPO = "MA-POCA delivers more than MAPPO"
LEARNS = "{learner} delivers more than the random team"
# the claims the quick claim test asserts, chosen before it first ran: the physics the
# document's design rests on, on the bar (setting, statement); every learned claim is reported
ASSERTED: frozenset[tuple[str, str]] = frozenset(
    {
        ("heavy-15", SOLO_NONE),
        ("heavy-20", SOLO_NONE),
        ("heavy-15", PAIR_DELIVERS),
        ("heavy-20", PAIR_DELIVERS),
    }
)

TINY_NETWORKS: dict[str, dict[str, Any]] = {
    "ippo": {"hidden_sizes": (8,), "critic_hidden_sizes": (8,)},
    "mappo": {"hidden_sizes": (8,), "critic_hidden_sizes": (8,)},
    "mapoca": {
        "hidden_sizes": (8,),
        "critic_embed_dim": 8,
        "critic_hidden_sizes": (8,),
        "num_minibatches": 2,
    },
}
SMALL_NETWORKS: dict[str, dict[str, Any]] = {
    "ippo": {"hidden_sizes": (64, 64), "critic_hidden_sizes": (64, 64)},
    "mappo": {"hidden_sizes": (64, 64), "critic_hidden_sizes": (64, 64)},
    "mapoca": {"hidden_sizes": (64, 64), "critic_embed_dim": 64, "critic_hidden_sizes": (64, 64)},
}
# ML-Agents' defaults for both of the document's trainers (2 × 256 hidden, SPEC's ALGORITHM
# DETAILS); MAPPO at the same width
SEED_NETWORKS: dict[str, dict[str, Any]] = {
    "ippo": {"hidden_sizes": (256, 256), "critic_hidden_sizes": (256, 256)},
    "mappo": {"hidden_sizes": (256, 256), "critic_hidden_sizes": (256, 256)},
    "mapoca": {"num_minibatches": 4},  # 64 × 64 steps: ML-Agents' batch of 1024
}


@dataclass(frozen=True)
class Size:
    """How big a run of this reproduction is.

    Attributes:
        seeds: training seeds per learned cell (vmapped; the same keys in every cell).
        eval_episodes: evaluation episodes, the same keys for every method.
        points: learning-curve points per learned cell.
        updates: updates of every learned cell; each collects ``num_envs × rollout_length``
            team env-steps, so every learner has the same budget.
        num_envs, rollout_length: the on-policy batch of every learner.
        networks: per learner, the config fields over its defaults (network widths).
        settings: the tasks run (keys of :data:`SETTINGS`).
        learners: the learned methods.
        max_steps: episode length override (``None``: the presets' 500).
    """

    seeds: int
    eval_episodes: int
    points: int
    updates: int
    num_envs: int
    rollout_length: int
    networks: dict[str, dict[str, Any]] = field(default_factory=dict)
    settings: tuple[str, ...] = tuple(SETTINGS)
    learners: tuple[str, ...] = LEARNERS
    max_steps: int | None = None


SIZES: dict[str, Size] = {
    # the pipeline in seconds: the 15 kg bar only, 32-step episodes, tiny networks, one
    # update per learner; every other setting's claims are listed as not run
    "smoke": Size(
        seeds=2,
        eval_episodes=2,
        points=2,
        updates=2,
        num_envs=2,
        rollout_length=16,
        networks=TINY_NETWORKS,
        settings=("heavy-15",),
        max_steps=32,
    ),
    # minutes on 2 cores: every setting, 96 000 team env-steps (192 episodes) per seed
    "quick": Size(
        seeds=3,
        eval_episodes=32,
        points=20,
        updates=60,
        num_envs=16,
        rollout_length=100,
        networks=SMALL_NETWORKS,
    ),
    # the numbers quoted in the docs: 480 000 team env-steps (960 episodes) per seed
    "medium": Size(
        seeds=5,
        eval_episodes=100,
        points=50,
        updates=300,
        num_envs=16,
        rollout_length=100,
        networks=SMALL_NETWORKS,
    ),
    # the document's scale: 30 M steps per training (Figs. 7.2–7.4) at ML-Agents' widths,
    # 10 seeds; a GPU run
    "full": Size(
        seeds=10,
        eval_episodes=100,
        points=200,
        updates=7_500,
        num_envs=64,
        rollout_length=64,
        networks=SEED_NETWORKS,
    ),
}


# -- the cells ----------------------------------------------------------------------------------
def learned_key(setting: str, algo: str) -> str:
    """File-safe key of a learned cell, e.g. ``heavy-15-ippo``."""
    return f"{setting}-{algo}"


def scripted_key(setting: str, policy: str) -> str:
    """File-safe key of a scripted cell, e.g. ``heavy-15-heuristic`` or
    ``heavy-15-solo-heuristic``."""
    return f"{setting}-{policy}"


def team_steps(size: Size) -> int:
    """Team env-steps per seed of every learned cell: ``updates × num_envs × rollout_length``."""
    return size.updates * size.num_envs * size.rollout_length


def overrides(size: Size, setting: str, **extra: Any) -> dict[str, Any]:
    """The environment overrides of ``setting`` at ``size`` (plus ``extra``)."""
    out = {**SETTINGS[setting].overrides, **extra}
    if size.max_steps is not None:
        out["max_steps"] = size.max_steps
    return out


def run_spec(size: Size, setting: str, algo: str) -> RunSpec:
    """The pipeline run of one learner on one setting (seed ``i`` the same in every cell)."""
    config: dict[str, Any] = {
        "num_envs": size.num_envs,
        "rollout_length": size.rollout_length,
        **size.networks.get(algo, {}),
    }
    if algo == "mapoca":
        # every robot already receives the group reward: summing it over the team would
        # count it N times; ML-Agents decays lr, ε and β over the whole run
        config.update(team_reward="own", decay_updates=size.updates)
    else:
        config["total_updates"] = size.updates
    return learned_spec(
        ENV_ID,
        algo,
        SETTINGS[setting].preset,
        overrides(size, setting, reward=REWARD[algo]),
        config,
        seeds=size.seeds,
        updates=size.updates,
        points=size.points,
        eval_episodes=size.eval_episodes,
        eval_seed=EVAL_SEED,
        chunks=CHUNKS,
    )


def scripted_settings(size: Size) -> list[tuple[str, str]]:
    """``(setting, policy)`` of every scripted cell: heuristic and random everywhere, the
    one-robot heuristic on the bar."""
    out = [(s, p) for s in size.settings for p in SCRIPTED]
    out += [(s, SOLO) for s in size.settings if s in HEAVY]
    return out


def grid(size: Size) -> list[Cell]:
    """Every cell: the learners per setting, then the scripted policies."""
    cells = [
        spec_cell(learned_key(s, a), run_spec(size, s, a))
        for s in size.settings
        for a in size.learners
    ]
    for s, policy in scripted_settings(size):
        solo = policy == SOLO
        cells.append(
            Cell(
                scripted_key(s, policy),
                SCRIPTED_CELL,
                {
                    "preset": SETTINGS[s].preset,
                    "policy": "heuristic" if solo else policy,
                    "overrides": overrides(size, s, **({"num_agents": 1} if solo else {})),
                    "eval_seed": EVAL_SEED,
                    "episodes": size.eval_episodes,
                },
            )
        )
    return cells


def scripted_cell(
    cell_dir: Path,
    preset: str,
    policy: str,
    overrides: dict[str, Any],
    eval_seed: int,
    episodes: int,
) -> dict[str, Any]:
    """Evaluate a scripted policy (``heuristic``, ``random``) of ``push-v0`` on the fixed
    episodes of ``preset`` with ``overrides``.

    Returns:
        ``{"format", "policy", "preset", "overrides", "evaluation": Evaluation.summary()
        (one "seed"), "per_episode": {"return", "deliveries", "falls": [E]}}``.
    """
    del cell_dir  # nothing to save: the policy is the environment's
    if policy not in SCRIPTED_POLICIES:
        raise ValueError(
            f"push: unknown policy {policy!r}; expected one of {sorted(SCRIPTED_POLICIES)}"
        )
    env, params = make(ENV_ID, preset, **overrides)
    evaluation = evaluate_scripted(
        env, params, SCRIPTED_POLICIES[policy], eval_seed=eval_seed, episodes=episodes
    )
    per_episode = {
        # (1, E, N) returns: the team mean per episode, as the learners' evaluation reports
        "return": np.asarray(evaluation.returns, np.float64)[0].mean(-1).tolist(),
        **{
            name: np.asarray(getattr(evaluation.info, name), np.float64)[0].tolist()
            for name in FIELDS
        },
    }
    return {
        "format": SCRIPTED_FORMAT,
        "policy": policy,
        "preset": preset,
        "overrides": overrides,
        "evaluation": evaluation.summary(),
        "per_episode": per_episode,
    }


# -- reading the results ------------------------------------------------------------------------
def learned(result: dict[str, Any], name: str) -> np.ndarray:
    """``(seeds,)`` each seed's greedy mean per evaluation episode of ``"return"``,
    ``"deliveries"`` or ``"falls"``."""
    evaluation = result["evaluation"]
    values = evaluation["return"] if name == "return" else evaluation["info"][name]
    return np.asarray(values, np.float64)


def episodes(result: dict[str, Any], name: str) -> np.ndarray:
    """``(episodes,)`` a scripted policy's ``"return"``, ``"deliveries"`` or ``"falls"``."""
    return np.asarray(result["per_episode"][name], np.float64)


def curve(result: dict[str, Any], name: str) -> np.ndarray:
    """``(seeds, points)`` training curve: the mean over the training episodes that finished
    in each block of ``"returns"`` or an info field (points before a seed's first finished
    episode take its first measured value)."""
    eps = result["curves"]["episodes"]
    values = eps[name] if name == "returns" else eps["info"][name]
    return backfill_unfinished(values, eps["finished"])


def curve_steps(result: dict[str, Any]) -> np.ndarray:
    """``(points,)`` team env-steps collected by the end of each curve block."""
    config = make_config(result["spec"]["algo"], result["spec"]["config"])
    per_update = int(config.num_envs) * int(config.rollout_length)
    return np.asarray(result["curves"]["updates"], np.float64) * per_update


# -- the claims ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ClaimPlan:
    """A claim of the table: what it says, the cells it needs and how it is measured.

    ``measure(results)`` builds the measured :class:`Claim`; when a needed cell is missing
    (not in this size, or left out by ``--cells``) the claim is listed as not run instead.
    """

    setting: str
    statement: str
    document: str
    rule: Rule
    needs: tuple[str, ...]
    measure: Callable[[ResultsByKey], Claim]
    kind: Kind = "reproduction"

    def claim(self, results: ResultsByKey, size: Size) -> Claim:
        """The measured claim, or ``Claim.not_run`` naming what did not run."""
        labels = {"setting": self.setting}
        asserted = (self.setting, self.statement) in ASSERTED
        missing = [k for k in self.needs if k not in results]
        if missing:
            reason = (
                "not measured at this size"
                if self.setting not in size.settings
                else f"cells not run: {', '.join(missing)}"
            )
            return Claim.not_run(
                self.statement,
                self.document,
                rule=self.rule,
                reason=reason,
                kind=self.kind,
                labels=labels,
                asserted=asserted,
            )
        return self.measure(results)


def _paired(setting: str, statement: str, document: str, a: str, b: str) -> ClaimPlan:
    """``a`` delivers more than ``b`` (learners, paired by seed) on ``setting``."""

    def measure(results: ResultsByKey) -> Claim:
        return Claim.paired(
            learned(results[learned_key(setting, a)], "deliveries"),
            learned(results[learned_key(setting, b)], "deliveries"),
            statement,
            document,
            quantity=f"deliveries per episode, {LEARNER_NAMES[a]} − {LEARNER_NAMES[b]}",
            labels={"setting": setting},
            asserted=(setting, statement) in ASSERTED,
        )

    keys = (learned_key(setting, a), learned_key(setting, b))
    return ClaimPlan(setting, statement, document, Rule.above(0.0), keys, measure)


def _ppo_return(setting: str, document: str) -> ClaimPlan:
    def measure(results: ResultsByKey) -> Claim:
        return Claim.paired(
            learned(results[learned_key(setting, "ippo")], "return"),
            learned(results[learned_key(setting, "mapoca")], "return"),
            PPO_RETURN,
            document,
            quantity="return per episode (PPO: per-agent reward, team mean; MA-POCA: group)",
            labels={"setting": setting},
        )

    keys = (learned_key(setting, "ippo"), learned_key(setting, "mapoca"))
    return ClaimPlan(setting, PPO_RETURN, document, Rule.above(0.0), keys, measure)


def _scripted_level(
    setting: str, statement: str, document: str, policy: str, rule: Rule, kind: Kind
) -> ClaimPlan:
    def measure(results: ResultsByKey) -> Claim:
        level = episode_level(episodes(results[scripted_key(setting, policy)], "deliveries"))
        return Claim.from_interval(
            statement,
            document,
            statistic=f"deliveries per episode of the {policy} (mean, episodes resampled)",
            estimate=level.estimate,
            ci_low=level.low,
            ci_high=level.high,
            rule=rule,
            n_seeds=level.n,
            kind=kind,
            labels={"setting": setting},
            asserted=(setting, statement) in ASSERTED,
        )

    return ClaimPlan(
        setting, statement, document, rule, (scripted_key(setting, policy),), measure, kind
    )


def _learns(setting: str, algo: str, document: str) -> ClaimPlan:
    statement = LEARNS.format(learner=LEARNER_NAMES[algo])

    def measure(results: ResultsByKey) -> Claim:
        values = learned(results[learned_key(setting, algo)], "deliveries")
        random = float(np.mean(episodes(results[scripted_key(setting, "random")], "deliveries")))
        # paired by episodes: the random team's mean on the very episodes every seed faced
        return Claim.paired(
            values,
            np.full_like(values, random),
            statement,
            document,
            quantity=f"deliveries per episode, {LEARNER_NAMES[algo]} − the random team",
            labels={"setting": setting},
            asserted=(setting, statement) in ASSERTED,
        )

    keys = (learned_key(setting, algo), scripted_key(setting, "random"))
    return ClaimPlan(setting, statement, document, Rule.above(0.0), keys, measure)


def claim_plans() -> list[ClaimPlan]:
    """Every claim of the table, in report order (the same whatever the size)."""
    plans: list[ClaimPlan] = []
    for s in HEAVY:
        mass = MASSES[s]
        fig = {10: "7.2", 15: "7.3", 20: "7.4"}[mass]
        document = f"PPO above MA-POCA at {mass} kg (Fig. {fig}, cumulative reward); {HEXAPOD_NOTE}"
        plans.append(_paired(s, PPO_BEATS_POCA, document, "ippo", "mapoca"))
        plans.append(_ppo_return(s, document))
        plans.append(_learns(s, "ippo", f"— (PPO's reward rises over training, Fig. {fig})"))
        if mass == 10:
            plans.append(
                _scripted_level(
                    s,
                    SOLO_CAN,
                    "one robot can push the 10 kg bar, 'possible, although difficult' (§7.2)",
                    SOLO,
                    Rule.above(0.0),
                    "reproduction",
                )
            )
        else:
            needs_two = f"the {mass} kg bar 'required both agents to collaboratively push' (§7.2)"
            # friction (n − ½) f_max with n = 2 by construction: one robot cannot move it
            plans.append(
                _scripted_level(
                    s, SOLO_NONE, needs_two, SOLO, Rule.below(NONE_ALONE), "sanity check"
                )
            )
            plans.append(
                _scripted_level(
                    s, PAIR_DELIVERS, needs_two, "heuristic", Rule.above(0.0), "reproduction"
                )
            )
    plans.append(
        _learns(
            "multi",
            "mapoca",
            "MA-POCA's reward rises; the small targets delivered consistently (Fig. 5.6)",
        )
    )
    plans.append(
        _paired("multi", PPO_BEATS_POCA, "— (the seed trained MA-POCA only here)", "ippo", "mapoca")
    )
    for s in ("faults", "falls"):
        what = "robots fail for good" if s == "faults" else "robots fall often"
        document = (
            f"— (not tested by the seed: {what}; MA-POCA is built for agents that leave, "
            "Cohen et al. 2021, seed §2.0.2)"
        )
        plans.append(_paired(s, POCA_BEATS_PPO, document, "mapoca", "ippo"))
        plans.append(_paired(s, POCA_BEATS_MAPPO, document, "mapoca", "mappo"))
    return plans


# -- the analysis -------------------------------------------------------------------------------
def analyse(results: ResultsByKey, size: Size, run_dir: Path) -> Analysis:
    """Claims, a table of every method on every setting, learning curves per setting."""
    claims = [plan.claim(results, size) for plan in claim_plans()]
    rows: list[list[str]] = []
    csv_rows: list[list[Any]] = []
    figures: dict[str, Path] = {}
    for s in size.settings:
        methods: list[tuple[str, list[Level]]] = []
        for a in size.learners:
            if learned_key(s, a) in results:
                r = results[learned_key(s, a)]
                methods.append((a, [seed_level(learned(r, n)) for n in MEASURES]))
        for _, policy in (p for p in scripted_settings(size) if p[0] == s):
            if scripted_key(s, policy) in results:
                r = results[scripted_key(s, policy)]
                methods.append((policy, [episode_level(episodes(r, n)) for n in MEASURES]))
        for method, cols in methods:
            rows.append(
                [
                    s,
                    method,
                    *(f"{c.estimate:.2f} [{c.low:.2f}, {c.high:.2f}]" for c in cols),
                    f"{cols[0].n} {cols[0].unit}",
                ]
            )
            csv_rows.append(
                [
                    s,
                    method,
                    *(v for c in cols for v in (c.estimate, c.low, c.high)),
                    cols[0].n,
                    cols[0].unit,
                ]
            )
        done = {
            a: results[learned_key(s, a)] for a in size.learners if learned_key(s, a) in results
        }
        if done:
            x = curve_steps(next(iter(done.values())))
            for name, what in (("returns", "return"), ("deliveries", "deliveries")):
                path = run_dir / "figures" / f"{what}-{s}.png"
                figures[f"{s}: training {what} per episode"] = plots.learning_curves(
                    {LEARNER_NAMES[a]: curve(r, name) for a, r in done.items()},
                    x,
                    path,
                    title=f"push {s}: {SETTINGS[s].text}",
                    xlabel="team env-steps per seed",
                    ylabel=f"training {what} per episode",
                )
    write_csv(
        run_dir / "results" / "evaluation.csv",
        [
            "setting",
            "method",
            *(
                f"{n}{suffix}"
                for n in ("deliveries", "return", "falls")
                for suffix in ("", "_low", "_high")
            ),
            "n",
            "unit",
        ],
        csv_rows,
    )
    header = ["setting", "method", "deliveries / episode", "return", "falls / episode", "over"]
    sections = [
        Section("Setting", _setting_lines(size)),
        Section("Evaluation", markdown_table(header, rows)),
    ]
    return Analysis(claims=claims, figures=figures, sections=sections)


def _setting_lines(size: Size) -> list[str]:
    episode = size.max_steps or 500
    lines = [
        f"- `{ENV_ID}`; settings: "
        + "; ".join(f"`{s}` ({SETTINGS[s].text})" for s in size.settings)
        + f"; {episode}-step episodes.",
        f"- Learned: {', '.join(LEARNER_NAMES[a] for a in size.learners)} "
        "(PPO = IPPO on the per-agent reward; MA-POCA and MAPPO on the group reward); "
        f"{size.seeds} seeds each, {team_steps(size)} team env-steps per seed "
        f"({size.updates} updates of {size.num_envs} envs × {size.rollout_length} steps); "
        "greedy policies evaluated.",
        "- Config over each learner's defaults: "
        + "; ".join(f"{LEARNER_NAMES[a]} `{size.networks.get(a, {})}`" for a in size.learners)
        + "; MA-POCA with `team_reward='own'` and its decay over the whole run.",
        "- Scripted: the environment's heuristic and random policy on every setting, the "
        "heuristic with one robot (`solo-heuristic`) on the bar.",
        f"- Evaluation: {size.eval_episodes} episodes on fixed keys (seed {EVAL_SEED}), the "
        "same for every method. Learner intervals: bootstrap over training seeds (IQM); "
        "scripted intervals: bootstrap over episodes (mean). Returns are each method's own "
        "reward (PPO's per-agent reward averaged over the team; the others the group reward), "
        "as the seed plots them; deliveries and falls do not depend on the reward.",
    ]
    return lines


REPRODUCTION: Reproduction[Size] = Reproduction(
    name=NAME,
    title="PPO, MA-POCA and MAPPO pushing heavy targets (and when robots fail or fall)",
    sizes=SIZES,
    cells=grid,
    analyse=analyse,
)

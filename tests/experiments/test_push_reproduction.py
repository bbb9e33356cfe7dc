"""The push reproduction: its cells, its claims on made-up results (estimates and verdicts by
hand), a subset of cells, the scripted cell against the environment's own policies, and the
whole pipeline at the smoke size."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spacemarl.analysis.claims import find_claim
from spacemarl.experiments import REPRODUCTIONS
from spacemarl.experiments import push as pr
from spacemarl.experiments.framework import run_reproduction
from spacemarl.pipeline.cell import RUN_CELL
from spacemarl.pipeline.spec import RunSpec

REPRODUCTION = pr.REPRODUCTION
ALL = dataclasses.replace(pr.SIZES["smoke"], settings=tuple(pr.SETTINGS))


def test_registered_and_cells_pair_seeds_budgets_and_rewards() -> None:
    assert REPRODUCTIONS["push"] is REPRODUCTION
    size = pr.SIZES["smoke"]
    cells = pr.grid(size)
    learned = [c for c in cells if c.fn == RUN_CELL]
    scripted = [c for c in cells if c.fn == pr.SCRIPTED_CELL]
    # smoke: the 15 kg bar, every learner once, heuristic, random and the one-robot heuristic
    assert {c.key for c in learned} == {"heavy-15-ippo", "heavy-15-mapoca", "heavy-15-mappo"}
    assert {c.key for c in scripted} == {
        "heavy-15-heuristic",
        "heavy-15-random",
        "heavy-15-solo-heuristic",
    }
    # quick: 6 settings × 3 learners, heuristic + random on each, the solo heuristic on the bar
    assert len(pr.grid(pr.SIZES["quick"])) == 6 * 3 + 6 * 2 + 3
    for cell in learned:
        spec = RunSpec.from_json(cell.kwargs["spec"])
        assert (spec.env_id, spec.seeds, spec.seed) == (pr.ENV_ID, size.seeds, 0)
        assert (spec.eval_seed, spec.eval_episodes) == (pr.EVAL_SEED, size.eval_episodes)
        assert spec.preset == "push-heavy-15"
        # PPO on the per-agent reward, MA-POCA and MAPPO on the group reward
        assert spec.overrides == {"reward": pr.REWARD[spec.algo], "max_steps": 32}
        config = spec.config
        # the same budget for every learner: 2 updates × 2 envs × 16 steps
        assert spec.updates * config["num_envs"] * config["rollout_length"] == 64
        assert pr.team_steps(size) == 64
        if spec.algo == "mapoca":
            assert config["team_reward"] == "own" and config["decay_updates"] == spec.updates
    solo = next(c for c in scripted if c.key == "heavy-15-solo-heuristic")
    assert solo.kwargs["policy"] == "heuristic"
    assert solo.kwargs["overrides"] == {"num_agents": 1, "max_steps": 32}
    for cell in scripted:
        assert (cell.kwargs["eval_seed"], cell.kwargs["episodes"]) == (pr.EVAL_SEED, 2)
    # the faults and falls settings: the 10 kg bar with the fault model or stumbles on
    quick = {c.key: c for c in pr.grid(pr.SIZES["quick"])}
    faults = RunSpec.from_json(quick["faults-mapoca"].kwargs["spec"])
    assert faults.preset == "push-heavy-10"
    assert faults.overrides == {"failure_prob": pr.FAILURE_PROB, "reward": "group"}
    falls = quick["falls-random"].kwargs["overrides"]
    assert falls == {"stumble_prob": pr.STUMBLE_PROB}
    assert [c.to_json() for c in pr.grid(size)] == [c.to_json() for c in cells]
    assert len({c.key for c in cells}) == len(cells)


def learned_result(size: pr.Size, setting: str, algo: str, deliveries: list[float]) -> dict:
    """A learned cell's result with hand-picked per-seed evaluation values and flat curves."""
    spec = pr.run_spec(size, setting, algo)
    points = [[d, d] for d in deliveries]
    return {
        "spec": spec.to_json(),
        "evaluation": {
            "return": [100.0 * d + 1.0 for d in deliveries],
            "info": {"deliveries": deliveries, "falls": [0.5] * len(deliveries)},
        },
        "curves": {
            "updates": [1, 2],
            "episodes": {
                "returns": points,
                "finished": [[1, 1]] * len(deliveries),
                "info": {"deliveries": points, "falls": points},
            },
        },
    }


def scripted_result(deliveries: list[float]) -> dict:
    """A scripted cell's result with hand-picked per-episode deliveries."""
    n = len(deliveries)
    return {
        "per_episode": {
            "deliveries": deliveries,
            "return": [100.0 * d for d in deliveries],
            "falls": [0.0] * n,
        }
    }


# per seed (two seeds): PPO ahead on the bar, MA-POCA ahead with faults and falls
LEARNED = {
    "ippo": [2.0, 3.0],
    "mapoca": [1.0, 1.0],
    "mappo": [0.5, 1.5],
}
AHEAD = {"ippo": [0.0, 1.0], "mapoca": [2.0, 2.0], "mappo": [1.0, 1.0]}
SCRIPTED = {"heuristic": [4.0, 4.0, 5.0, 5.0], "random": [0.0, 0.0, 0.0, 1.0]}
SOLO = {"heavy-10": [1.0, 2.0, 3.0, 2.0], "heavy-15": [0.0] * 4, "heavy-20": [0.0, 0.0, 1.0, 0.0]}


def made_up(size: pr.Size) -> dict[str, dict[str, Any]]:
    results: dict[str, dict[str, Any]] = {}
    for s in size.settings:
        table = AHEAD if s in ("faults", "falls") else LEARNED
        for a in size.learners:
            results[pr.learned_key(s, a)] = learned_result(size, s, a, table[a])
        for _, policy in (p for p in pr.scripted_settings(size) if p[0] == s):
            values = SOLO[s] if policy == pr.SOLO else SCRIPTED[policy]
            results[pr.scripted_key(s, policy)] = scripted_result(values)
    return results


def folders(path: Path) -> Path:
    for name in ("figures", "results"):
        (path / name).mkdir(exist_ok=True)
    return path


def test_claims_on_made_up_results(tmp_path: Path) -> None:
    analysis = pr.analyse(made_up(ALL), ALL, folders(tmp_path))
    claims = list(analysis.claims)
    beats = find_claim(claims, pr.PPO_BEATS_POCA, setting="heavy-15")
    # PPO 2, 3 vs MA-POCA 1, 1 on the same seeds: +1.5 on average, both differences > 0
    assert beats.estimate == pytest.approx(1.5) and beats.verdict == "holds"
    assert "hexapod" in beats.document
    ret = find_claim(claims, pr.PPO_RETURN, setting="heavy-20")
    assert ret.estimate == pytest.approx(150.0) and ret.verdict == "holds"  # 100 × 1.5
    # one robot on the 15 kg bar: 0 in every episode, the interval [0, 0] below 0.05
    solo15 = find_claim(claims, pr.SOLO_NONE, setting="heavy-15")
    assert solo15.estimate == 0.0 and solo15.verdict == "holds"
    assert solo15.kind == "sanity check" and solo15.asserted
    # on the 20 kg bar one episode delivered: mean 0.25, not below 0.05
    solo20 = find_claim(claims, pr.SOLO_NONE, setting="heavy-20")
    assert solo20.estimate == pytest.approx(0.25) and solo20.verdict == "does not hold"
    pair = find_claim(claims, pr.PAIR_DELIVERS, setting="heavy-15")
    assert pair.estimate == pytest.approx(4.5) and pair.verdict == "holds" and pair.asserted
    can = find_claim(claims, pr.SOLO_CAN, setting="heavy-10")
    assert can.estimate == pytest.approx(2.0) and can.verdict == "holds" and not can.asserted
    # MA-POCA 1, 1 vs the random team's mean 0.25 on the same episodes: +0.75
    learns = find_claim(claims, pr.LEARNS.format(learner="MA-POCA"), setting="multi")
    assert learns.estimate == pytest.approx(0.75) and learns.verdict == "holds"
    faults = find_claim(claims, pr.POCA_BEATS_PPO, setting="faults")
    assert faults.estimate == pytest.approx(1.5) and faults.verdict == "holds"
    mappo = find_claim(claims, pr.POCA_BEATS_MAPPO, setting="falls")
    assert mappo.estimate == pytest.approx(1.0) and mappo.verdict == "holds"
    # the asserted claims are exactly the chosen ones
    assert {(c.labels["setting"], c.statement) for c in claims if c.asserted} == pr.ASSERTED
    # two figures (return, deliveries) per setting
    assert len(analysis.figures) == 2 * len(pr.SETTINGS)
    assert all(p.exists() for p in analysis.figures.values())
    table = "\n".join(analysis.sections[1].lines)
    # IQM of two seeds is their mean: PPO 2.5 deliveries, return 251; MA-POCA 1.0
    assert "| heavy-15 | ippo | 2.50 [2.00, 3.00] | 251.00 [201.00, 301.00] |" in table
    assert "| heavy-15 | solo-heuristic | 0.00 [0.00, 0.00] |" in table
    assert (tmp_path / "results" / "evaluation.csv").exists()


def test_claims_of_a_cells_subset_are_not_run_and_the_rest_measured(tmp_path: Path) -> None:
    full = pr.analyse(made_up(ALL), ALL, folders(tmp_path))
    left_out = {"heavy-20-solo-heuristic", "faults-mappo", "multi-random"}
    part = {k: v for k, v in made_up(ALL).items() if k not in left_out}
    analysis = pr.analyse(part, ALL, tmp_path)

    def rows(claims: Any) -> set[tuple[str, str]]:
        return {(c.statement, c.labels["setting"]) for c in claims}

    assert rows(analysis.claims) == rows(full.claims)
    solo = find_claim(analysis.claims, pr.SOLO_NONE, setting="heavy-20")
    assert solo.verdict == "not run" and "heavy-20-solo-heuristic" in solo.note and solo.asserted
    assert find_claim(analysis.claims, pr.POCA_BEATS_MAPPO, setting="faults").verdict == "not run"
    learns = find_claim(analysis.claims, pr.LEARNS.format(learner="MA-POCA"), setting="multi")
    assert learns.verdict == "not run"
    # the claims whose cells ran keep their numbers
    for claim in analysis.claims:
        if claim.verdict != "not run":
            same = find_claim(full.claims, claim.statement, **claim.labels)
            assert (claim.estimate, claim.ci_low, claim.ci_high) == (
                same.estimate,
                same.ci_low,
                same.ci_high,
            )
    table = "\n".join(analysis.sections[1].lines)
    assert "| faults | mappo |" not in table and "| faults | mapoca |" in table
    # a setting the size does not run: its claims are not run "at this size"
    smoke = pr.analyse(made_up(pr.SIZES["smoke"]), pr.SIZES["smoke"], tmp_path)
    skipped = find_claim(smoke.claims, pr.SOLO_NONE, setting="heavy-20")
    assert skipped.verdict == "not run" and "not measured at this size" in skipped.note


def test_scripted_cell_is_the_environments_policy_on_the_fixed_episodes(tmp_path: Path) -> None:
    short = {"max_steps": 24}
    random = pr.scripted_cell(tmp_path, "push-heavy-15", "random", short, pr.EVAL_SEED, 3)
    again = pr.scripted_cell(tmp_path, "push-heavy-15", "random", short, pr.EVAL_SEED, 3)
    heuristic = pr.scripted_cell(tmp_path, "push-heavy-15", "heuristic", short, pr.EVAL_SEED, 3)
    assert random == again  # the random policy's keys come from the fixed episodes
    for result in (random, heuristic):
        per = result["per_episode"]
        summary = result["evaluation"]
        assert all(len(per[n]) == 3 for n in pr.MEASURES)
        # the per-episode values average to the evaluation's own means
        assert np.mean(per["return"]) == pytest.approx(summary["return"][0], rel=1e-5)
        for name in pr.FIELDS:
            assert np.mean(per[name]) == pytest.approx(summary["info"][name][0])
            assert all(float(v).is_integer() and v >= 0 for v in per[name])  # counts
    # the heuristic drives toward the bar: its shaping return beats random tilting of wheels
    assert np.mean(heuristic["per_episode"]["return"]) > np.mean(random["per_episode"]["return"])
    with pytest.raises(ValueError, match="unknown policy 'greedy'"):
        pr.scripted_cell(tmp_path, "push-heavy-15", "greedy", short, pr.EVAL_SEED, 3)


def test_smoke_run(tmp_path: Path) -> None:
    outcome = run_reproduction(REPRODUCTION, "smoke", tmp_path, progress=False, command=["test"])
    size = pr.SIZES["smoke"]
    assert set(outcome.cells_run) == {c.key for c in pr.grid(size)}
    report = outcome.report.read_text()
    assert "## Evaluation" in report and "## Claims" in report
    assert (outcome.run_dir / "results" / "evaluation.csv").exists()
    beats = find_claim(outcome.claims, pr.PPO_BEATS_POCA, setting="heavy-15")
    ippo = np.asarray(outcome.results["heavy-15-ippo"]["evaluation"]["info"]["deliveries"])
    mapoca = np.asarray(outcome.results["heavy-15-mapoca"]["evaluation"]["info"]["deliveries"])
    assert beats.estimate == pytest.approx(float(np.mean(ippo - mapoca)))
    # settings smoke does not run keep their claims, as not run (the asserted ones too)
    skipped = find_claim(outcome.claims, pr.SOLO_NONE, setting="heavy-20")
    assert skipped.verdict == "not run" and skipped.asserted
    solo = find_claim(outcome.claims, pr.SOLO_NONE, setting="heavy-15")
    assert solo.verdict != "not run"  # measured (32-step episodes: no delivery at all)
    assert len(outcome.figures) == 2 and all(p.exists() for p in outcome.figures.values())


# -- the claims at the quick size -----------------------------------------------------------------
# pr.ASSERTED, chosen before this test first ran: on the 15 and 20 kg bars one robot alone
# delivers none and the heuristic pair delivers (the physics the document's design rests on).
# Only the cells those claims need run: the same cells as in `spacemarl reproduce push --size
# quick`.
CLAIM_CELLS = ["heavy-15-heuristic", "heavy-20-heuristic", "heavy-*-solo-heuristic"]


@pytest.mark.claim
def test_quick_heavy_bars_need_two_robots(tmp_path: Path) -> None:
    outcome = run_reproduction(
        REPRODUCTION,
        "quick",
        tmp_path,
        progress=False,
        command=["pytest", "claim"],
        cells=CLAIM_CELLS,
    )
    for claim in outcome.claims:
        if claim.verdict != "not run":
            print(f"{claim.statement:<50} {claim.labels} {claim.verdict:<14} {claim.estimate}")
    assert set(outcome.cells_run) == {
        "heavy-15-heuristic",
        "heavy-20-heuristic",
        "heavy-10-solo-heuristic",
        "heavy-15-solo-heuristic",
        "heavy-20-solo-heuristic",
    }
    asserted = {(c.labels["setting"], c.statement) for c in outcome.claims if c.asserted}
    assert asserted == pr.ASSERTED
    for setting, statement in sorted(pr.ASSERTED):
        claim = find_claim(outcome.claims, statement, setting=setting)
        assert claim.n_seeds == pr.SIZES["quick"].eval_episodes  # episodes, for a script
        assert claim.holds, claim

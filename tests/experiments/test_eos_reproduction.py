"""The eos reproduction: its pieces, the pipeline at the smoke size, the claim at the quick size."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.envs.eos import make_eos, random_policy
from spacemarl.experiments import REPRODUCTIONS, eos
from spacemarl.storage import load_pytree


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> eos.Outcome:
    return eos.run("smoke", tmp_path_factory.mktemp("runs"), progress=False, command=["test"])


def test_per_episode_means_from_running_totals() -> None:
    # totals 0, 10, 10, 30 over episodes 0, 1, 1, 3: intervals give 10 / 1, none, 20 / 2; the
    # first interval (no episode yet) takes the first measured value, the empty one repeats it
    totals = np.array([[0, 10, 10, 30], [0, 0, 0, 0]])
    episodes = np.array([[0, 1, 1, 3], [0, 0, 0, 0]])
    np.testing.assert_array_equal(
        eos.per_episode(totals, episodes), [[10, 10, 10, 10], [0, 0, 0, 0]]
    )
    np.testing.assert_array_equal(eos.per_episode([[3, 7, 12]], [[1, 2, 4]]), [[3, 4, 2.5]])


def test_episode_log_sums_what_the_finished_episodes_captured() -> None:
    env, params = make_eos("direct-3-heterogeneous", segment_length=20, capture_cap_factor=2.0)
    wrapped = eos.EpisodeLog(env, params)
    assert wrapped.cap == 60

    def body(state: Any, key: jax.Array) -> tuple[Any, tuple[Any, ...]]:
        k_act, k_step = jax.random.split(key)
        state, ts = wrapped.step(k_step, state, random_policy(env, k_act), params)
        info = ts.info
        return state, (ts.done, info.captured_total, info.transferred_total, info.length)

    state, _ = wrapped.reset(jax.random.PRNGKey(3), params)
    keys = jax.random.split(jax.random.PRNGKey(4), 2000)
    state, (done, captured, transferred, length) = jax.jit(lambda s: jax.lax.scan(body, s, keys))(
        state
    )
    done = np.asarray(done)
    assert done.sum() >= 3
    assert int(state.episodes) == done.sum()
    assert int(state.captured) == np.asarray(captured)[done].sum()
    assert int(state.transferred) == np.asarray(transferred)[done].sum()
    assert int(state.length) == np.asarray(length)[done].sum()
    assert int(state.capped) == (np.asarray(captured)[done] >= 60).sum()


def test_heuristic_evaluation_is_deterministic_and_reaches_the_single_cap() -> None:
    env, params = make_eos("single")
    keys = eos.eval_keys(3)
    first = eos.evaluate_heuristic(env, params, keys)
    second = eos.evaluate_heuristic(env, params, keys)
    for name in first:
        np.testing.assert_array_equal(first[name], second[name])
    # the heuristic keeps one image of reserve and downlinks every pass: it never starves
    np.testing.assert_array_equal(first["captured"], [200, 200, 200])
    assert not first["starved"].any()


def _fake(cap: int, eval_captured: list[float], curves: dict[str, list[list[float]]]) -> dict:
    seeds = len(eval_captured)
    filled = {m: curves.get(m, [[0.0] * 10] * seeds) for m in eos.CURVE_METRICS}
    return {
        "cap": cap,
        "eval": {"captured": [[v, v] for v in eval_captured]},
        "curves": filled,
    }


def test_claims_follow_the_stated_rules() -> None:
    n = 5
    rising = [[float(t) * 40 for t in range(10)]] * n
    flat = [[40.0] * 10] * n
    results = {
        "single-12.5-25-a2c": _fake(200, [200.0] * n, {"captured": [[200.0] * 10] * n}),
        "single-12.5-25-dqn": _fake(
            200, [200.0, 200.0, 150.0, 200.0, 200.0], {"captured": [[30.0] * 10] * n}
        ),
        "indirect-partial-r1-a2c": _fake(400, [0.0] * n, {"captured": flat}),
        "indirect-partial-r2-a2c": _fake(400, [0.0] * n, {"captured": rising}),
        "indirect-partial-r3-a2c": _fake(400, [0.0] * n, {"captured": flat}),
        "direct-3-homogeneous-a2c": _fake(
            600, [300.0] * n, {"transferred": [[80.0] + [0.0] * 9] * n}
        ),
        "direct-3-heterogeneous-a2c": _fake(
            600,
            [55.0] * n,
            {"captured": [[55.0] * 10] * n, "transferred": [[2.0] * 10] * n},
        ),
    }
    rows = {r["claim"]: r for r in eos.claims_table(results, eos.SIZES["smoke"])}
    assert rows["A2C reaches the cap"]["holds"]
    assert rows["A2C reaches the cap"]["estimate"] == 200.0
    assert rows["A2C > DQN in training (DQN stalls)"]["holds"]
    assert rows["A2C > DQN in training (DQN stalls)"]["estimate"] == pytest.approx(170.0)
    # DQN's greedy policy at the cap in 4 of 5 seeds: its IQM (200) is not below 190
    greedy = rows["A2C > DQN greedy (poor Q-function)"]
    assert greedy["estimate"] == pytest.approx(10.0) and not greedy["holds"]
    partial = rows["R2 learns fastest (partial)"]
    # AUC: R2 mean 180 / 400 = 0.45, R1 = R3 = 40 / 400 = 0.1
    assert partial["holds"] and partial["estimate"] == pytest.approx(0.35)
    assert rows["R2 learns fastest (full)"]["n_seeds"] == 0  # not run
    assert rows["3 homogeneous stop transferring"]["holds"]
    assert rows["3 homogeneous stay below 600"]["holds"]
    assert rows["3 heterogeneous: 50–60 captures"]["holds"]
    assert rows["3 heterogeneous: few transfers"]["estimate"] == pytest.approx(2 / 55)
    assert rows["3 heterogeneous: few transfers"]["holds"]

    # the same rules reject the opposite outcomes
    results["single-12.5-25-a2c"] = _fake(200, [150.0, 200.0, 120.0, 200.0, 180.0], {})
    results["direct-3-heterogeneous-a2c"] = _fake(
        600, [55.0] * n, {"captured": [[120.0] * 10] * n, "transferred": [[40.0] * 10] * n}
    )
    rows = {r["claim"]: r for r in eos.claims_table(results, eos.SIZES["smoke"])}
    assert not rows["A2C reaches the cap"]["holds"]
    assert not rows["3 heterogeneous: 50–60 captures"]["holds"]
    assert not rows["3 heterogeneous: few transfers"]["holds"]


def test_smoke_run_writes_the_report_folder(smoke_run: eos.Outcome) -> None:
    run_dir = smoke_run.run_dir
    size = eos.SIZES["smoke"]
    keys = [spec.key for spec in eos.cells_for(size)]
    assert keys == [
        "single-12.5-25-dqn",
        "single-12.5-25-a2c",
        "indirect-partial-r1-a2c",
        "indirect-partial-r2-a2c",
        "direct-3-heterogeneous-a2c",
    ]
    names = ["config.json", "report.md", "results/claims.json", "results/curves.csv"]
    names += ["results/evaluation.csv", "figures/indirect-partial_rewards.png"]
    names += ["figures/direct-3-heterogeneous-a2c_transferred.png"]
    for key in keys:
        names += [f"results/{key}.json", f"figures/{key}_captured.png"]
        names += [f"cells/{key}/params.msgpack", f"cells/{key}/policy.json"]
    for name in names:
        assert (run_dir / name).stat().st_size > 0, name

    report = (run_dir / "report.md").read_text()
    assert report.index("## Provenance") < report.index("## Claims")
    assert "the document reports" in report and "git commit" in report and "JAX" in report
    claims = json.loads((run_dir / "results" / "claims.json").read_text())
    assert len(claims) == 10 and {"claim", "estimate", "ci_low", "ci_high", "rule"} <= set(
        claims[0]
    )
    with (run_dir / "results" / "curves.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(keys) * size.seeds * size.points
    config = json.loads((run_dir / "config.json").read_text())
    assert [c["key"] for c in config["cells"]] == keys

    result = smoke_run.results["single-12.5-25-a2c"]
    assert np.asarray(result["curves"]["captured"]).shape == (size.seeds, size.points)
    assert np.asarray(result["eval"]["captured"]).shape == (size.seeds, size.eval_episodes)
    assert result["env_steps"][-1] == size.single_updates * 4 * 5  # updates × envs × rollout


def test_saved_parameters_reload_to_the_reported_evaluation(smoke_run: eos.Outcome) -> None:
    key = "single-12.5-25-a2c"
    result = smoke_run.results[key]
    spec = eos.CellSpec.from_json(result["spec"])
    env, params = make_eos(spec.preset, **spec.overrides)
    algo = eos.make_algo(spec, eos.EpisodeLog(env, params))
    fresh = jax.vmap(algo.init, in_axes=(0, None))(
        jax.random.split(jax.random.PRNGKey(7), 2), params
    )
    path = smoke_run.run_dir / "cells" / key / result["params"]
    states = fresh.replace(params=load_pytree(path, fresh.params))
    evaluation = eos.evaluate_learned(algo, states, env, params, eos.eval_keys(spec.eval_episodes))
    np.testing.assert_array_equal(evaluation["captured"], result["eval"]["captured"])
    changed = jax.tree_util.tree_map(
        lambda a, b: bool(jnp.any(a != b)), fresh.params, states.params
    )
    assert any(jax.tree_util.tree_leaves(changed))


def test_registry_lists_the_reproduction() -> None:
    assert REPRODUCTIONS["eos"] is eos
    with pytest.raises(ValueError, match="size"):
        eos.run("huge", "/nonexistent")


@pytest.mark.claim
def test_quick_a2c_reaches_the_single_agent_cap(tmp_path: Path) -> None:
    outcome = eos.run("quick", tmp_path, progress=False, command=["pytest", "claim"])
    for row in outcome.claims:
        print(
            f"{row['claim']:<34} {row['estimate']:10.3f} "
            f"[{row['ci_low']:.3f}, {row['ci_high']:.3f}] holds={row['holds']}"
        )
    print(f"report: {outcome.run_dir / 'report.md'}")
    row = next(r for r in outcome.claims if r["claim"] == "A2C reaches the cap")
    assert row["holds"], row
    a2c = outcome.results["single-12.5-25-a2c"]
    assert np.mean(a2c["eval"]["reached_cap"]) >= 0.95

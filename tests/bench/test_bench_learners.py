"""spacemarl.bench.learners and the step counter: counted work, rates, report structure."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np
import pytest

import spacemarl.algos  # registers the learners
import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.api import algorithm_spec, make_algorithm, registered_algorithms
from spacemarl.algos.common.rollout import play_episode, stateless_actor
from spacemarl.bench import learners
from spacemarl.bench.common import ratio
from spacemarl.bench.learners import BenchSetting
from spacemarl.bench.steps import StepCounter, count_steps
from spacemarl.cli.main import main as spacemarl_main
from spacemarl.core.check import sample_actions
from spacemarl.core.registry import make

CORRIDOR = BenchSetting("corridor-v0", "team")
TINY_A2C = {"num_envs": 4, "rollout_length": 3, "trunk_sizes": (8,), "trunk_activations": ("tanh",)}
RATE_KEYS = ("env_steps_per_s", "agent_steps_per_s", "updates_per_s")


def test_throughput_from_known_inputs() -> None:
    # 600 team env-steps and 2 seeds x 10 updates in 1.5 s, teams of 3
    rates = learners.throughput(600, 10, 2, 1.5, 3)
    assert rates["env_steps_per_s"] == pytest.approx(400.0)
    assert rates["agent_steps_per_s"] == pytest.approx(1200.0)
    assert rates["updates_per_s"] == pytest.approx(20 / 1.5)
    with pytest.raises(ValueError, match="seconds"):
        learners.throughput(600, 10, 2, 0.0, 3)
    assert ratio(3700.0, 37.0) == pytest.approx(100.0)
    assert math.isnan(ratio(1.0, 0.0))


def test_step_counter_counts_by_tracing_as_by_running() -> None:
    env, params = make("corridor-v0", "team")
    keys = jax.random.split(jax.random.PRNGKey(1), 5)

    def episodes(counter: StepCounter) -> Callable[[jax.Array], object]:
        act = stateless_actor(lambda state, ts, key: sample_actions(counter, key, ts, params))
        return jax.vmap(lambda k: play_episode(counter, params, act, k))

    # an episode runner scans the whole time limit (step_once -> step_env), 5 vmapped episodes
    assert count_steps(env, episodes, keys) == 5 * env.max_steps
    counter = StepCounter(env)
    jax.block_until_ready(jax.jit(episodes(counter))(keys))
    jax.effects_barrier()
    assert counter.count == 5 * env.max_steps
    counter.reset_count()
    assert counter.count == 0

    def a2c(counter: StepCounter) -> Callable[[jax.Array], object]:
        algo = make_algorithm("a2c", counter, TINY_A2C)
        return jax.vmap(lambda k: algo.run(algo.init(k, params), 3))

    # seeds x updates x num_envs x rollout_length (the auto-resetting step path), traced only
    assert count_steps(env, a2c, keys[:2]) == 2 * 3 * 4 * 3


def test_step_counter_passes_values_through_and_refuses_unknown_trip_counts() -> None:
    env, params = make("corridor-v0", "team")
    counter = StepCounter(env)
    key = jax.random.PRNGKey(2)
    state, ts = env.reset(key, params)
    actions = sample_actions(env, key, ts, params)
    bare = jax.jit(env.step)(key, state, actions, params)
    counted = jax.jit(counter.step)(key, state, actions, params)
    leaves = zip(jax.tree_util.tree_leaves(bare), jax.tree_util.tree_leaves(counted), strict=True)
    for a, b in leaves:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # an environment's own settings read through (a learner is built as on the bare env)
    rover, _ = make("rover-v0", "paper-fig4", reward="global")
    assert StepCounter(rover).reward == "global"

    def step(c: StepCounter, s: Any) -> Any:
        return c.step(key, s, actions, params)[0]

    def looped(c: StepCounter) -> Callable[[Any], Any]:
        return lambda s: jax.lax.while_loop(lambda x: x.time < 3, lambda x: step(c, x), s)

    def one_branch(c: StepCounter) -> Callable[[Any], Any]:
        return lambda s: jax.lax.cond(s.time > 0, lambda x: step(c, x), lambda x: x, s)

    def both_branches(c: StepCounter) -> Callable[[Any], Any]:
        return lambda s: jax.lax.cond(s.time > 0, lambda x: step(c, x), lambda x: step(c, x), s)

    with pytest.raises(ValueError, match="while_loop"):
        count_steps(env, looped, state)
    with pytest.raises(ValueError, match="branches"):
        count_steps(env, one_branch, state)
    assert count_steps(env, both_branches, state) == 1


def test_bench_learner_reports_counted_steps_and_consistent_rates() -> None:
    row = learners.bench_learner(
        "a2c", TINY_A2C, settings=(CORRIDOR,), seeds=2, updates=3, repeats=2
    )
    assert row["algo"] == "a2c" and row["env_id"] == "corridor-v0" and row["preset"] == "team"
    assert row["env_steps_per_call"] == 2 * 3 * 4 * 3
    assert row["env_steps_per_update"] == pytest.approx(4 * 3)
    assert row["config"]["num_envs"] == 4 and row["config_overrides"]["num_envs"] == 4
    assert len(row["seconds"]) == 2
    assert row["median_s"] == pytest.approx(float(np.median(row["seconds"])))
    expected = learners.throughput(72, 3, 2, row["median_s"], row["num_agents"])
    for name in RATE_KEYS:
        assert math.isfinite(row[name]) and row[name] > 0
        assert row[name] == pytest.approx(expected[name])
    assert row["compile_s"] > 0 and row["first_call_s"] > 0
    json.dumps(row)


def test_the_first_accepted_setting_is_used_and_refusals_are_named() -> None:
    rover = BenchSetting("rover-v0", "paper-fig4")
    setting, algo, env, _ = learners.choose_setting("a2c", TINY_A2C, (rover, CORRIDOR))
    assert setting == CORRIDOR and algo.name == "a2c" and env.name == "corridor"
    with pytest.raises(ValueError, match=r"rover-v0.*continuous"):
        learners.choose_setting("a2c", TINY_A2C, (rover,))
    # one learner's failure is a row, not a crash
    result = learners.bench_learners(["a2c"], {"a2c": TINY_A2C}, (rover,), updates=1, repeats=1)
    (row,) = result["results"]
    assert row["algo"] == "a2c" and "continuous" in row["error"]
    with pytest.raises(ValueError, match="not benchmarked"):
        learners.bench_learners([], {"a2c": {}}, (CORRIDOR,))
    with pytest.raises(ValueError, match="unknown algorithm"):
        learners.bench_learners(["a2c"], {"a2c_typo": {}}, (CORRIDOR,))


@pytest.mark.parametrize("name", registered_algorithms())
def test_every_registered_learner_at_its_known_answer_size(name: str) -> None:
    """Each learner on its own known-answer task (tiny), through the same protocol."""
    spec = algorithm_spec(name)
    if not spec.known_answers:
        pytest.fail(f"{name} registers no known-answer task to benchmark it at a tiny size")
    task = spec.known_answers[0]
    setting = BenchSetting(task.env_id, task.preset, task.overrides)
    # the profile has its own test (test_bench_learners_profile.py); here only the rates
    result = learners.bench_learners(
        [name], {name: task.config}, (setting,), seeds=2, updates=2, repeats=1, profile=False
    )
    (row,) = result["results"]
    assert "error" not in row, row
    assert row["env_steps_per_call"] > 0
    assert row["env_steps_per_call"] == pytest.approx(2 * 2 * row["env_steps_per_update"])
    for key in RATE_KEYS:
        assert math.isfinite(row[key]) and row[key] > 0
    assert set(result) >= {"kind", "protocol", "machine", "results", "settings"}
    assert f"| {name} |" in learners.format_table(result)


def test_command_line(tmp_path: Path) -> None:
    args = ["bench", "learners", "--algos", "a2c", "--env", "corridor-v0", "--preset", "team"]
    args += ["--config", "a2c.num_envs=2", "--config", "a2c.trunk_sizes=[8]"]
    args += ["--config", 'a2c.trunk_activations=["tanh"]', "--updates", "2", "--repeats", "1"]
    assert spacemarl_main([*args, "--results", str(tmp_path)]) == 0
    saved = json.loads(next(tmp_path.glob("bench_learners_*.json")).read_text())
    assert saved["kind"] == learners.RESULT_KIND
    (row,) = saved["results"]
    assert row["algo"] == "a2c" and row["config"]["num_envs"] == 2
    assert row["env_steps_per_call"] == 2 * 2 * 5  # updates x num_envs x rollout_length
    assert spacemarl_main(["bench", "learners", "--algos", "no-such", "--no-save"]) == 2
    assert spacemarl_main(["bench", "learners", "--preset", "team", "--no-save"]) == 2
    assert learners.parse_config_setting("a2c.num_envs=64") == ("a2c", "num_envs", 64)
    with pytest.raises(Exception, match=r"ALGO\.FIELD=VALUE"):
        learners.parse_config_setting("num_envs=64")

"""bench learners' memory and profile: the shares' arithmetic, XLA's buffer sizes against
known arrays, every accepted setting, and the profiled parts' work."""

from __future__ import annotations

import json
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.algos  # registers the learners
import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.common.collector import tree_nbytes
from spacemarl.bench import learners
from spacemarl.bench.common import Timing, compiled_memory
from spacemarl.bench.learners import BenchSetting
from spacemarl.cli.main import main as spacemarl_main

CORRIDOR = BenchSetting("corridor-v0", "team")
POINT_GOAL = BenchSetting("point-goal-v0", "single")
TINY_REINFORCE = {"num_envs": 3, "rollout_length": 4, "hidden_sizes": (8,)}
TINY_DQN = {"num_envs": 2, "batch_size": 8, "learning_starts": 4, "hidden_sizes": (8,)}


def _timing(median: float) -> Timing:
    return Timing(compile_s=1.0, first_call_s=1.0, seconds=(median,))


def test_profile_shares_split_the_training_call() -> None:
    # run 10 s: env 2, + tracking 1 (collect_random 3), + acting 2 (collect 5), learning 5
    timings = {
        "run": _timing(10.0),
        "env": _timing(2.0),
        "collect_random": _timing(3.0),
        "collect": _timing(5.0),
    }
    shares = learners.profile_shares(timings)
    assert list(shares) == list(learners.PROFILE_PARTS)
    for part, expected in zip(learners.PROFILE_PARTS, (0.2, 0.1, 0.2, 0.5), strict=True):
        assert shares[part] == pytest.approx(expected)
    assert sum(shares.values()) == pytest.approx(1.0)
    assert learners._profile_text({"shares": shares}) == "20 / 10 / 20 / 50"


def test_compiled_memory_counts_the_arguments_and_outputs() -> None:
    x, y = jnp.ones((1000,), jnp.float32), jnp.ones((10,), jnp.int32)
    compiled = jax.jit(lambda a, b: a * 2.0 + jnp.sum(b)).lower(x, y).compile()
    memory = compiled_memory(compiled)
    assert memory is not None
    # 4000 + 40 bytes in, 4000 out (a tuple of outputs would add its pointer table)
    assert memory["argument"] == 4040 and memory["output"] == 4000
    assert (
        memory["peak"] == memory["argument"] + memory["output"] + memory["temp"] - memory["alias"]
    )
    assert compiled_memory(object()) is None  # nothing to analyse: no numbers, no crash


@pytest.fixture(scope="module")
def every() -> dict[str, Any]:
    return learners.bench_learners(
        ["reinforce", "dqn"],
        {"reinforce": TINY_REINFORCE, "dqn": TINY_DQN},
        (CORRIDOR, POINT_GOAL),
        seeds=2,
        updates=2,
        repeats=1,
        every=True,
    )


def test_every_accepted_setting_gets_a_row_with_memory_and_profile(every: dict[str, Any]) -> None:
    rows = every["results"]
    assert every["every_setting"] is True
    # REINFORCE acts in both; DQN is refused on point-goal's continuous actions
    assert [(r["algo"], r["env_id"]) for r in rows] == [
        ("reinforce", "corridor-v0"),
        ("reinforce", "point-goal-v0"),
        ("dqn", "corridor-v0"),
    ]
    for row in rows:
        assert "error" not in row, row
        memory = row["memory"]
        assert memory["peak_mb"] >= memory["argument_mb"] > 0 and memory["peak_rss_mb"] > 0
    reinforce = rows[0]
    # every profiled part steps seeds × updates × rollout_length × num_envs like the training
    assert reinforce["env_steps_per_call"] == 2 * 2 * 4 * 3
    profile = reinforce["profile"]
    assert set(profile["median_s"]) == {"run", "env", "collect_random", "collect"}
    assert sum(profile["shares"].values()) == pytest.approx(1.0)
    assert all(math.isfinite(v) for v in profile["shares"].values())
    assert rows[2]["profile"] is None  # DQN has no rollout_length: not profiled
    table = learners.format_table(every)
    assert "| reinforce | point-goal-v0 (single) |" in table and "| dqn | corridor-v0" in table
    json.dumps(every)


def test_arguments_are_the_training_states() -> None:
    # XLA's argument bytes of the timed call are the vmapped training states' bytes
    setting, algo, env, params = learners.choose_setting("reinforce", TINY_REINFORCE, (CORRIDOR,))
    row = learners.bench_built(
        "reinforce", TINY_REINFORCE, setting, algo, env, params, 2, 2, 1, profile=False
    )
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    states = jax.eval_shape(jax.vmap(algo.init, in_axes=(0, None)), keys, params)
    assert row["memory"]["argument_mb"] * 2**20 == pytest.approx(tree_nbytes(states))
    assert row["profile"] is None


def test_profiled_parts_advance_the_environments_like_the_collector() -> None:
    _, algo, _, params = learners.choose_setting("reinforce", TINY_REINFORCE, (POINT_GOAL,))
    parts = learners.profile_functions(algo, updates=2)
    assert parts is not None
    loop = parts["start"](jax.random.PRNGKey(3), params)
    arg = (loop, algo.policy_params(algo.init(jax.random.PRNGKey(3), params)), params)
    steps = 2 * 4 * 3  # updates × rollout_length × num_envs
    for name in ("collect_random", "collect"):
        (after, _, _), checksum = jax.jit(parts[name])(arg)
        assert int(after.env_steps) == steps
        assert np.isfinite(float(checksum))
    (after, _, _), _ = jax.jit(parts["env"])(arg)
    # 8 vectorised steps from reset: every environment's clock is at 8 (point-goal episodes
    # last 10 steps and never terminate, so none has reset yet)
    np.testing.assert_array_equal(np.asarray(after.env_state.time), 8)


def test_command_line_on_and_every() -> None:
    args = ["bench", "learners", "--algos", "reinforce", "--on", "corridor-v0:team"]
    args += ["--config", "reinforce.num_envs=2", "--config", "reinforce.hidden_sizes=[8]"]
    args += ["--updates", "1", "--repeats", "1", "--every", "--no-profile", "--no-save"]
    assert spacemarl_main(args) == 0
    assert learners.parse_on("eos-v0:single") == BenchSetting("eos-v0", "single")
    assert learners.parse_on("eos-v0") == BenchSetting("eos-v0", None)
    both = ["bench", "learners", "--env", "corridor-v0", "--on", "corridor-v0:team"]
    assert spacemarl_main([*both, "--no-save"]) == 2

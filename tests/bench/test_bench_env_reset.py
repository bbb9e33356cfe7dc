"""spacemarl.bench.env with reset strategies, and profile_batch (values, not timing thresholds)."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest

from spacemarl.bench import env as bench
from spacemarl.core import make


def test_make_rollout_strategies_play_the_same_episodes_where_they_must() -> None:
    """The benchmark's rollout: every-step and per-episode end in the same state bit for bit;
    optimistic (other reset draws) ends elsewhere once episodes restarted."""
    env, params = make("rover-v0", None, max_steps=3)
    finals = {}
    for reset in ("every-step", "per-episode", "optimistic"):
        init, run = bench.make_rollout(env, params, batch=3, steps=7, reset=reset)
        state, ts = init(jax.random.PRNGKey(0))
        finals[reset] = run(state, ts, jax.random.PRNGKey(1), params)[0].envs.positions
    assert np.array_equal(finals["every-step"], finals["per-episode"])
    assert not np.array_equal(finals["every-step"], finals["optimistic"])


def test_bench_env_records_the_strategy_and_refuses_unknown_ones() -> None:
    result = bench.bench_env(
        "rover-v0",
        batches=(2,),
        steps=4,
        repeats=1,
        overrides={"max_steps": 2},
        fresh_process=False,
        reset="optimistic",
    )
    assert result["reset"] == "optimistic" and result["results"][0]["reset"] == "optimistic"
    assert result["results"][0]["env_steps_per_s"] > 0
    assert "reset optimistic" in bench.format_table(result)
    with pytest.raises(ValueError, match="reset = 'never'"):
        bench.bench_env("rover-v0", batches=(2,), fresh_process=False, reset="never")


def test_profile_batch_reports_the_cost_model_and_the_reset_share() -> None:
    out = bench.profile_batch(
        "rover-v0", batch=4, steps=3, repeats=1, overrides={"max_steps": 40, "n_rovers": 3}
    )
    parts = out["parts"]
    assert set(parts) == {"step", "step_once", "reset"}
    for part in parts.values():
        cost = part["cost"]
        assert cost["flops"] > 0 and cost["bytes_accessed"] > 0 and cost["hlo_ops"] > 0
        assert part["per_env_step"]["flops"] == pytest.approx(cost["flops"] / 4)
        assert math.isfinite(part["env_steps_per_s"]) and part["env_steps_per_s"] > 0
    # the every-step program holds the transition and the reset: it costs more than either
    step, once, reset = (parts[k]["cost"]["flops"] for k in ("step", "step_once", "reset"))
    assert step > once and step > reset
    assert out["reset_share"] < 1.0

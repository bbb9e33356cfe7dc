"""spacemarl.bench.common: the timing protocol, results and formats."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import jax.numpy as jnp
import pytest

from spacemarl.bench import common


def test_timing_draws_one_argument_per_call_or_chains_the_state() -> None:
    drawn: list[int] = []

    def arg_for(i: int) -> jnp.ndarray:
        drawn.append(i)
        return jnp.float32(i)

    timing = common.time_jitted(lambda x: (x + 1.0, x), arg_for, repeats=3)
    assert drawn == [0, 1, 2, 3]  # the first call, then one fresh argument per timed call
    assert len(timing.seconds) == 3 and all(s > 0 for s in timing.seconds)
    assert timing.median_s == sorted(timing.seconds)[1]
    assert timing.compile_s > 0 and timing.first_call_s > 0
    drawn.clear()
    common.time_jitted(lambda x: (x + 1.0, x), arg_for, repeats=3, chain=True)
    assert drawn == [0]  # training goes on from the state the last call left
    with pytest.raises(ValueError, match="repeats"):
        common.time_jitted(lambda x: (x, x), arg_for, repeats=0)


def test_interleaved_parts_are_timed_in_rounds() -> None:
    order: list[str] = []

    def arg_for(name: str) -> Callable[[int], jnp.ndarray]:  # records the order of the draws
        def draw(i: int) -> jnp.ndarray:
            order.append(f"{name}{i}")
            return jnp.float32(i)

        return draw

    parts = {"a": (lambda x: x * 2.0, arg_for("a")), "b": (lambda x: x + 1.0, arg_for("b"))}
    timings = common.time_interleaved(parts, repeats=2)
    assert order == ["a0", "b0", "a1", "b1", "a2", "b2"]
    assert set(timings) == {"a", "b"} and all(len(t.seconds) == 2 for t in timings.values())


def test_save_result_and_formats(tmp_path: Path) -> None:
    result = {"env_id": "x-v0", "rate": math.inf, "rows": [1.0]}
    path = common.save_result(result, tmp_path)
    assert path.name.startswith("bench_x-v0_") and path.suffix == ".json"
    assert json.loads(path.read_text()) == {"env_id": "x-v0", "rate": "inf", "rows": [1.0]}
    assert common.save_result(result, tmp_path) != path  # a second save, a new name
    assert common.format_rate(1234.5) == "1.23e+03"
    assert common.format_rate(123456.0) == "1.23e+05"
    assert common.format_rate(math.nan) == "-" and common.format_rate(None) == "-"
    machine = common.machine_header()
    assert machine["cpu_cores"] >= 1 and machine["backend"] in ("cpu", "gpu", "tpu")
    assert "compilation_cache" in machine and machine["cpu_model"] in common.format_machine(machine)

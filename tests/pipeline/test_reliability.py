"""Issue 16 in the pipeline: memory refused before anything allocates, allocation failures as
errors, verified checkpoints, the state guard, output folders checked first, run folders that
never collide."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pipeline.tiny import corridor_a2c
from spacemarl.algos.common.driver import StateGuard, run_chunked
from spacemarl.analysis.report import new_run_dir
from spacemarl.pipeline import CHECKPOINT, RunSpec, build, train
from spacemarl.pipeline.memory import (
    MemoryEstimate,
    check_run_memory,
    estimate_memory,
    largest_intermediate,
    tree_bytes,
)
from spacemarl.pipeline.train import init_states
from spacemarl.storage import read_checked_pytree, save_checked_pytree

GIB = 1024**3


def _ccea_rover(**changes: Any) -> RunSpec:
    """CCEA on a tiny rover task (it keeps the environment parameters in its state)."""
    base: dict[str, Any] = {
        "env_id": "rover-v0",
        "algo": "ccea",
        "preset": "random",
        "overrides": {"n_rovers": 2, "n_pois": 3, "max_steps": 5},
        "config": {"population_size": 4, "hidden_size": 4, "eval_episodes": 1},
        "seeds": 2,
        "updates": 4,
        "chunk": 2,
        "eval_episodes": 1,
    }
    return RunSpec(**{**base, **changes})


# -- case 1: memory ----------------------------------------------------------------------------
def test_the_state_estimate_is_the_bytes_init_builds() -> None:
    spec = _ccea_rover()
    _, params, algo = build(spec)
    estimate = estimate_memory(algo, params, spec.seed_keys(), spec.chunk)
    state = init_states(spec, algo, params)
    assert estimate.state == tree_bytes(state)
    # populations (seeds, agents, P, num_params) float32 dominate; hand count of the rest
    populations = 2 * algo.env.num_agents * 4 * algo.network.num_params * 4
    assert populations < estimate.state < populations + 1024
    # a chunk stacks its metrics over its updates: 2 updates hold twice one update's metrics
    one = jax.eval_shape(jax.vmap(algo.update), jax.eval_shape(lambda s: s, state))[1]
    assert estimate.metrics == 2 * tree_bytes(one)
    assert estimate.working >= estimate.state // 2  # the output populations at least
    assert estimate.total == estimate.state + max(estimate.state, estimate.working) + (
        estimate.metrics
    )


def test_largest_intermediate_reads_nested_jaxprs() -> None:
    def f(x: jax.Array) -> jax.Array:
        def body(c: jax.Array, _: Any) -> tuple[jax.Array, jax.Array]:
            big = jnp.outer(c, c)  # (64, 64) float32 = 16 KiB, only inside the scan body
            return c + big.sum(), big.sum()

        return jax.lax.scan(body, x, None, length=3)[0]

    jaxpr = jax.make_jaxpr(f)(jnp.ones(64))
    assert largest_intermediate(jaxpr.jaxpr) == 64 * 64 * 4


def test_a_run_that_cannot_fit_is_refused_in_seconds_with_the_figure(tmp_path: Path) -> None:
    # issue 16 case 1: 100 000 networks per agent of 4096 hidden units ≈ 134 GiB of populations,
    # more than this machine (or any CI runner) has; refused before init allocates
    started = time.perf_counter()
    command = [
        *(sys.executable, "-m", "spacemarl.cli.main", "train", "--seeds", "1", "--updates", "1"),
        *("--chunk", "1", "--population-size", "100000", "--hidden-size", "4096"),
        *("--eval-episodes", "1", "--no-progress", "--out", str(tmp_path / "runs")),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    elapsed = time.perf_counter() - started
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert "needs at least" in done.stderr and "GiB" in done.stderr, done.stderr
    assert "is available" in done.stderr
    assert elapsed < 60
    # refused before any run folder is made
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").iterdir())


def test_the_chunk_estimate_is_checked_before_compiling() -> None:
    spec = _ccea_rover()
    _, params, algo = build(spec)
    estimate = estimate_memory(algo, params, spec.seed_keys(), spec.chunk)
    # room for the state but not for the chunk: refused when the chunk is traced
    limit = 2 * estimate.state + estimate.metrics - 1
    assert estimate.total > limit
    with pytest.raises(MemoryError, match=r"chunks of 2 updates\) needs at least"):
        train(spec, progress=False, available_memory=limit)
    with pytest.raises(MemoryError, match=r"only 10 B is available"):
        train(spec, progress=False, available_memory=10)
    check_run_memory(MemoryEstimate(1, 100), "fits", available=200)


def test_a_failed_allocation_is_a_memory_error_naming_the_chunk() -> None:
    # a real allocation XLA cannot serve (1 TiB), not a mock: an error, never a hang
    @jax.jit
    def huge(state: jax.Array) -> tuple[jax.Array, jax.Array]:
        return state, jnp.zeros((1, 2**38), jnp.float32) + state  # a 1 TiB output buffer

    started = time.perf_counter()
    with pytest.raises(MemoryError, match=r"chunk 1 \(updates 1–1\): the device could not"):
        run_chunked(lambda s, n: huge(s), jnp.float32(0), 1, 1, progress=False, memory_note="x")
    assert time.perf_counter() - started < 30


# -- case 3: the state guard -------------------------------------------------------------------
def test_the_state_guard_names_a_leaf_that_turned_nan_or_inf() -> None:
    initial = {"radius": jnp.asarray(jnp.inf), "positions": jnp.zeros(3)}
    StateGuard(initial).check(initial, "fine")  # an infinite setting is not a failure

    def to(value: float) -> Any:
        def run(state: Any, n: int) -> tuple[Any, Any]:
            return {**state, "positions": state["positions"] + value}, jnp.zeros(n)

        return run

    with pytest.raises(FloatingPointError, match=r"training state \['positions'\] became NaN"):
        run_chunked(to(jnp.nan), initial, 2, 1, progress=False)
    with pytest.raises(FloatingPointError, match=r"training state \['positions'\] became inf"):
        run_chunked(to(jnp.inf), initial, 2, 1, progress=False)
    state, _ = run_chunked(to(1.0), initial, 2, 1, progress=False)
    np.testing.assert_array_equal(state["positions"], [2.0, 2.0, 2.0])
    with pytest.raises(FloatingPointError, match=r"initial training state holds NaN at"):
        StateGuard({"w": jnp.asarray([0.0, jnp.nan])})


def test_non_finite_config_values_are_refused_before_training() -> None:
    # issue 16 case 3: --init-std inf / --mutation-std inf used to train garbage with exit 0
    for field in ("init_std", "mutation_std"):
        with pytest.raises(ValueError, match=rf"CCEAConfig.{field} = inf is not finite"):
            _ccea_rover(config={field: float("inf")})
    inf = float("inf")
    for field, value in (("step_scale", inf), ("world_width", inf), ("poi_values", [inf] * 13)):
        with pytest.raises(ValueError, match=rf"RoverParams.{field} = .*not finite"):
            build(RunSpec(overrides={field: value}))


# -- case 2: verified checkpoints --------------------------------------------------------------
@pytest.fixture(scope="module")
def half_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunSpec, Path, dict[str, Any]]:
    """A CCEA run stopped after its first chunk, and its checkpoint's raw content."""
    spec = _ccea_rover()
    folder = tmp_path_factory.mktemp("half")
    train(spec, folder, progress=False, max_chunks=1)
    return spec, folder, read_checked_pytree(folder / CHECKPOINT)


def _resume_edited(half: tuple[RunSpec, Path, dict[str, Any]], tmp_path: Path, edit: Any) -> None:
    spec, folder, raw = half
    copy = tmp_path / f"run{len(list(tmp_path.iterdir()))}"
    copy.mkdir()
    (copy / "spec.json").write_bytes((folder / "spec.json").read_bytes())
    edited = jax.tree_util.tree_map(np.array, raw)  # a deep copy
    edit(edited)
    save_checked_pytree(copy / CHECKPOINT, edited)
    train(spec, copy, progress=False, resume=True)


def test_a_flipped_byte_is_refused_by_the_checksum(half_run: Any, tmp_path: Path) -> None:
    spec, folder, _ = half_run
    copy = tmp_path / "run"
    copy.mkdir()
    (copy / "spec.json").write_bytes((folder / "spec.json").read_bytes())
    data = bytearray((folder / CHECKPOINT).read_bytes())
    data[len(data) // 2] ^= 0x01
    (copy / CHECKPOINT).write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"checkpoint.msgpack: checksum mismatch"):
        train(spec, copy, progress=False, resume=True)
    (copy / CHECKPOINT).write_bytes(bytes(data[:100]))
    with pytest.raises(ValueError, match=r"checkpoint.msgpack: not a readable msgpack file"):
        train(spec, copy, progress=False, resume=True)


def test_a_counter_beyond_the_budget_is_refused(half_run: Any, tmp_path: Path) -> None:
    def edit(raw: dict[str, Any]) -> None:
        raw["done"] = np.int64(31)

    with pytest.raises(ValueError, match=r"done = 31 is outside this run's budget \[1, updates"):
        _resume_edited(half_run, tmp_path, edit)


def test_a_counter_off_the_chunk_grid_is_refused(half_run: Any, tmp_path: Path) -> None:
    def edit(raw: dict[str, Any]) -> None:
        raw["done"] = np.int64(1)

    with pytest.raises(ValueError, match=r"done = 1 is not on a chunk boundary \(chunk = 2\)"):
        _resume_edited(half_run, tmp_path, edit)


def test_cut_populations_are_refused(half_run: Any, tmp_path: Path) -> None:
    def edit(raw: dict[str, Any]) -> None:
        raw["state"]["populations"] = raw["state"]["populations"][:, :, :3]

    with pytest.raises(ValueError, match=r"leaf \['state'\].populations has shape \(2, 2, 3,"):
        _resume_edited(half_run, tmp_path, edit)


def test_edited_environment_parameters_are_refused(half_run: Any, tmp_path: Path) -> None:
    # issue 16 case 2: POI values × 1000 or communication_radius = NaN replaced the spec's
    def scaled(raw: dict[str, Any]) -> None:
        raw["state"]["env_params"]["poi_value_high"] = raw["state"]["env_params"][
            "poi_value_high"
        ] * np.float32(1000)

    with pytest.raises(
        ValueError, match=r"environment parameter .*poi_value_high = \[10000.0, 10000.0\] differ"
    ):
        _resume_edited(half_run, tmp_path, scaled)

    def nan(raw: dict[str, Any]) -> None:
        radius = raw["state"]["env_params"]["communication_radius"]
        raw["state"]["env_params"]["communication_radius"] = np.full_like(radius, np.nan)

    with pytest.raises(
        ValueError, match=r"environment parameter .*communication_radius = \[nan, nan\] differs"
    ):
        _resume_edited(half_run, tmp_path, nan)


def test_nan_populations_are_refused(half_run: Any, tmp_path: Path) -> None:
    def edit(raw: dict[str, Any]) -> None:
        raw["state"]["populations"][0, 0, 0, 0] = np.nan

    with pytest.raises(ValueError, match=r"checkpoint: training state .*populations became NaN"):
        _resume_edited(half_run, tmp_path, edit)


def test_an_unedited_checkpoint_resumes(half_run: Any, tmp_path: Path) -> None:
    spec = half_run[0]
    _resume_edited(half_run, tmp_path, lambda raw: None)
    assert int(read_checked_pytree(tmp_path / "run0" / CHECKPOINT)["done"]) == spec.updates


# -- cases 5 and 6: output folders -------------------------------------------------------------
def test_a_file_or_an_unwritable_folder_is_refused_before_anything_builds(tmp_path: Path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    started = time.perf_counter()
    with pytest.raises(ValueError, match=r"run folder .*afile cannot be a folder"):
        train(corridor_a2c(), afile, progress=False)
    with pytest.raises(ValueError, match=r"its part .*afile is a file"):
        train(corridor_a2c(), afile / "run", progress=False)
    if os.getuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        try:
            with pytest.raises(ValueError, match=r"is not writable"):
                train(corridor_a2c(), locked / "run", progress=False)
        finally:
            locked.chmod(0o700)
    assert not (afile.parent / "run").exists()
    assert time.perf_counter() - started < 5  # nothing compiled


def test_run_folders_started_in_the_same_second_never_collide(tmp_path: Path) -> None:
    folders: list[Path] = []
    lock = threading.Lock()

    def make() -> None:
        folder = new_run_dir(tmp_path, "")
        with lock:
            folders.append(folder)

    threads = [threading.Thread(target=make) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len({f.name for f in folders}) == 8
    assert all(f.is_dir() for f in folders)

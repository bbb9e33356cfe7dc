"""The experiment runner: skipping, stale results, retries of killed workers, every backend."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from runner.cells import calls
from spacemarl.runner import BACKENDS, Cell, CellError, result_path, run_grid
from spacemarl.runner.worker import WORKER_XLA_FLAGS, worker_environment

CELLS = "runner.cells"
TESTS_DIR = str(Path(__file__).resolve().parents[1])


def _grid(calls_dir: Path, killed: str | None = None, n: int = 4) -> list[Cell]:
    """``n`` square cells; the one keyed ``killed`` SIGKILLs its worker the first time."""
    cells = []
    for x in range(n):
        key = f"x={x}"
        fn = f"{CELLS}:killed_once" if key == killed else f"{CELLS}:square"
        cells.append(Cell(key, fn, {"x": x, "calls_dir": str(calls_dir), "key": key}))
    return cells


def _result_files(out: Path) -> list[str]:
    """Every file under ``results/`` (a duplicate or a left-over temporary would show here)."""
    return sorted(p.name for p in (out / "results").iterdir())


def _reference(tmp_path: Path, n: int = 4) -> dict[str, dict[str, Any]]:
    """The in-process results of the plain grid (what every backend must return)."""
    return run_grid(_grid(tmp_path / "ref-calls", n=n), tmp_path / "ref", progress=False)


def test_rerun_skips_finished_cells(tmp_path: Path) -> None:
    calls_dir, out = tmp_path / "calls", tmp_path / "exp"
    cells = _grid(calls_dir)
    first = run_grid(cells, out, progress=False)
    assert list(first) == [c.key for c in cells]  # grid order
    assert first["x=3"]["square"] == 9
    assert all(calls(calls_dir, c.key) == 1 for c in cells)
    assert (out / "cells" / "x=2" / "artefact.txt").read_text() == "2"
    # a rerun of the same folder runs nothing and returns the stored results
    assert run_grid(cells, out, progress=False) == first
    assert all(calls(calls_dir, c.key) == 1 for c in cells)
    # a lost result file (a crash before it was written) is the only cell run again
    result_path(out, "x=1").unlink()
    assert run_grid(cells, out, progress=False) == first
    assert [calls(calls_dir, c.key) for c in cells] == [1, 2, 1, 1]
    assert _result_files(out) == [f"x={x}.json" for x in range(4)]
    stored = json.loads(result_path(out, "x=0").read_text())
    assert stored["cell"] == cells[0].to_json() and stored["result"] == first["x=0"]


def test_a_stale_result_of_another_cell_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "exp"
    run_grid(_grid(tmp_path / "calls", n=1), out, progress=False)
    changed = Cell("x=0", f"{CELLS}:square", {"x": 5, "calls_dir": str(tmp_path), "key": "x=0"})
    with pytest.raises(ValueError, match="different cell"):
        run_grid([changed], out, progress=False)


def test_bad_grids_and_options_are_refused(tmp_path: Path) -> None:
    cell = _grid(tmp_path, n=1)[0]
    with pytest.raises(ValueError, match="appears twice"):
        run_grid([cell, cell], tmp_path / "a", progress=False)
    with pytest.raises(ValueError, match="backend = 'dask'"):
        run_grid([cell], tmp_path / "a", backend="dask", progress=False)
    with pytest.raises(ValueError, match="workers"):
        run_grid([cell], tmp_path / "a", backend="pool", workers=0, progress=False)
    with pytest.raises(ValueError, match="retries"):
        run_grid([cell], tmp_path / "a", backend="pool", retries=-1, progress=False)
    with pytest.raises(ValueError, match="address"):
        run_grid([cell], tmp_path / "a", backend="pool", address="auto", progress=False)
    with pytest.raises(ValueError, match="module:function"):
        Cell("k", "no_colon")
    with pytest.raises(ValueError, match="not allowed"):
        Cell("../escape", f"{CELLS}:square")
    assert BACKENDS == ("inprocess", "pool", "ray")
    assert not (tmp_path / "a" / "results").exists()


def test_inprocess_error_names_the_cell(tmp_path: Path) -> None:
    cell = Cell("bad", f"{CELLS}:fails", {"calls_dir": str(tmp_path), "key": "bad"})
    with pytest.raises(RuntimeError, match="boom") as caught:
        run_grid([cell], tmp_path / "exp", progress=False)
    assert any("'bad'" in note for note in caught.value.__notes__)
    assert not result_path(tmp_path / "exp", "bad").exists()


def test_worker_environment_limits_xla_threads() -> None:
    env = worker_environment(
        {"XLA_FLAGS": "--xla_dump_to=/tmp/x --xla_cpu_multi_thread_eigen=true"}
    )
    flags = env["XLA_FLAGS"].split()
    assert flags == ["--xla_dump_to=/tmp/x", *WORKER_XLA_FLAGS]
    assert env["JAX_COMPILATION_CACHE_DIR"].endswith(os.path.join("spacemarl", "jax"))
    assert env["OMP_NUM_THREADS"] == "1"


def test_pool_retries_a_killed_worker_and_matches_inprocess(tmp_path: Path) -> None:
    reference = _reference(tmp_path)
    calls_dir, out = tmp_path / "calls", tmp_path / "exp"
    cells = _grid(calls_dir, killed="x=1")
    before = dict(os.environ)
    results = run_grid(cells, out, backend="pool", workers=2, progress=False)
    assert results == reference and list(results) == list(reference)
    assert (calls_dir / "x=1.killed").exists()  # the first attempt really was killed
    assert all(calls(calls_dir, c.key) == 1 for c in cells)  # each finished exactly once
    assert _result_files(out) == [f"x={x}.json" for x in range(4)]
    assert dict(os.environ) == before  # the worker environment did not leak into the parent
    # rerun: nothing runs
    assert run_grid(cells, out, backend="pool", workers=2, progress=False) == reference
    assert all(calls(calls_dir, c.key) == 1 for c in cells)


def test_pool_gives_up_after_retries_and_does_not_retry_exceptions(tmp_path: Path) -> None:
    calls_dir, out = tmp_path / "calls", tmp_path / "exp"
    doomed = Cell(
        "doomed", f"{CELLS}:always_killed", {"calls_dir": str(calls_dir), "key": "doomed"}
    )
    with pytest.raises(CellError, match=r"'doomed'.*died 2 times.*retries = 1"):
        run_grid([doomed], out, backend="pool", workers=1, retries=1, progress=False)
    assert calls(calls_dir, "doomed") == 2
    assert not result_path(out, "doomed").exists()

    bad = Cell("bad", f"{CELLS}:fails", {"calls_dir": str(calls_dir), "key": "bad"})
    with pytest.raises(CellError, match=r"(?s)'bad'.*raised.*boom from the cell function"):
        run_grid([bad], out, backend="pool", workers=1, progress=False)
    assert calls(calls_dir, "bad") == 1


def test_pool_workers_are_spawned_with_limited_xla_threads(tmp_path: Path) -> None:
    cell = Cell("env", f"{CELLS}:environment")
    result = run_grid([cell], tmp_path / "exp", backend="pool", workers=1, progress=False)["env"]
    assert result["pid"] != os.getpid()
    assert all(flag in result["XLA_FLAGS"].split() for flag in WORKER_XLA_FLAGS)
    assert result["JAX_COMPILATION_CACHE_DIR"]


def test_ray_retries_a_killed_worker_joins_a_cluster_and_matches_inprocess(
    tmp_path: Path,
) -> None:
    """One Ray instance at a time: first the runner's own, then one this test starts."""
    ray = pytest.importorskip("ray")
    reference = _reference(tmp_path)
    calls_dir, out = tmp_path / "calls", tmp_path / "exp"
    cells = _grid(calls_dir, killed="x=2")
    started = time.perf_counter()
    results = run_grid(
        cells, out, backend="ray", workers=2, object_store_memory=80 * 1024**2, progress=False
    )
    print(f"ray backend, local instance started and stopped: {time.perf_counter() - started:.1f} s")
    assert results == reference and list(results) == list(reference)
    assert (calls_dir / "x=2.killed").exists()
    assert all(calls(calls_dir, c.key) == 1 for c in cells)
    assert _result_files(out) == [f"x={x}.json" for x in range(4)]
    assert not ray.is_initialized()  # the runner shut down the instance it started

    # --address: a separate driver process joins a running cluster, which outlives it
    ray.init(num_cpus=2, object_store_memory=80 * 1024**2, include_dashboard=False)
    try:
        address = ray.get_runtime_context().gcs_address
        joined_out, joined_calls = tmp_path / "joined", tmp_path / "joined-calls"
        script = (
            "import json, sys\n"
            "from spacemarl.runner import Cell, run_grid\n"
            "cells = [Cell(**c) for c in json.loads(sys.argv[1])]\n"
            "res = run_grid(cells, sys.argv[2], backend='ray', address=sys.argv[3], "
            "workers=2, progress=False)\n"
            "print('RESULTS', json.dumps(res))\n"
        )
        grid = [c.to_json() for c in _grid(joined_calls, killed="x=0")]
        env = {**os.environ, "PYTHONPATH": TESTS_DIR}
        done = subprocess.run(
            [sys.executable, "-c", script, json.dumps(grid), str(joined_out), address],
            capture_output=True,
            text=True,
            timeout=300,
            env=env,
            check=False,
        )
        assert done.returncode == 0, done.stderr[-3000:]
        line = next(x for x in done.stdout.splitlines() if x.startswith("RESULTS "))
        assert json.loads(line.removeprefix("RESULTS ")) == reference
        assert (joined_calls / "x=0.killed").exists()
        assert all(calls(joined_calls, f"x={x}") == 1 for x in range(4))
        assert ray.is_initialized()  # the cluster it joined is still up
    finally:
        ray.shutdown()


PARENT_SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from spacemarl.runner import Cell, run_grid
cell = Cell("sleeper", "runner.cells:sleeps", {{"pid_file": {pid_file!r}, "seconds": 120}})
run_grid([cell], {out!r}, backend="pool", workers=1, progress=False)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped by its new parent) counts as gone
    status = Path(f"/proc/{pid}/status")
    return not (status.exists() and "\nState:\tZ" in status.read_text())


def test_pool_workers_exit_when_their_parent_is_killed(tmp_path: Path) -> None:
    # issue 16 case 8: workers used to keep computing for a minute beside the resumed run
    pid_file = tmp_path / "worker.pid"
    script = PARENT_SCRIPT.format(tests=TESTS_DIR, pid_file=str(pid_file), out=str(tmp_path / "o"))
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 120
        while not pid_file.exists() or not pid_file.read_text():
            assert parent.poll() is None, "the parent ended before its worker started the cell"
            assert time.monotonic() < deadline, "the worker never started the cell"
            time.sleep(0.05)
        worker = int(pid_file.read_text())
        assert worker != parent.pid and _alive(worker)
        parent.kill()  # SIGKILL: no cleanup in the parent
        parent.wait()
        deadline = time.monotonic() + 10
        while _alive(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(worker), "the worker outlived its killed parent"
    finally:
        parent.kill()
        parent.wait()
        if pid_file.exists() and pid_file.read_text() and _alive(int(pid_file.read_text())):
            os.kill(int(pid_file.read_text()), 9)
    assert not result_path(tmp_path / "o", "sleeper").exists()


def test_damaged_result_files_are_named(tmp_path: Path) -> None:
    # issue 16 case 9: a results file with a missing key gave the bare message 'result'
    cells = _grid(tmp_path / "calls", n=1)
    run_grid(cells, tmp_path, progress=False)
    path = result_path(tmp_path, cells[0].key)
    stored = json.loads(path.read_text())
    del stored["result"]
    path.write_text(json.dumps(stored))
    with pytest.raises(
        ValueError, match=r"x=0.json: the result file lacks the key\(s\) \['result'\]"
    ):
        run_grid(cells, tmp_path, progress=False)
    path.write_text('{"format": "spacemarl.cell-result/1", "cell": ')
    with pytest.raises(ValueError, match=r"x=0.json: not a readable JSON file"):
        run_grid(cells, tmp_path, progress=False)

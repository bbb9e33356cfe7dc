"""Training results in the ecosystem's formats: marl-eval's JSON, a long CSV, TensorBoard.

``spacemarl export RUN --format marl-eval|csv|tensorboard [--out PATH]`` reads a run folder —
a training run (``spec.json`` + ``metrics.json``, optionally ``evaluation.json``), a runner cell
(the same files under ``cells/<name>/``) or a reproduction folder (every cell under ``cells/``)
— and writes:

* ``marl-eval``: the JSON layout marl-eval (PyPI ``id-marl-eval``) reads with its
  ``data_process_pipeline`` and plots / tests (IQM, probability of improvement) ::

      {env_id: {task: {algorithm: {"seed_<s>": {
          "step_<k>": {"step_count": int, "elapsed_time": float, "<metric>": [value], …},
          …,
          "absolute_metrics": {"<metric>": [value], …}}}}}}

  ``env_id`` is the registered id, ``task`` the preset (the environment's default where the
  spec names none), ``algorithm`` the learner (``<algo>`` for one run; ``<cell>`` for a
  reproduction's cells, which share a learner but not a setting). Step ``k`` is the ``k``-th
  learning-curve point; ``step_count`` is the learner's ``env_steps`` there (team transitions
  so far) or, for learners that do not count them, the update number. Step metrics are the
  training curves: ``episode_return`` (mean over agents), ``episode_length`` and every episode
  info field; ``elapsed_time`` is 0 (the curves carry no clock). ``absolute_metrics`` are the
  seed's greedy evaluation (``evaluation.json``; a reproduction cell's
  ``results/<cell>.json``), where there is one: ``episode_return``,
  ``episode_length`` and every info field. Every value is a one-element list, as marl-eval's
  own ``JsonLogger`` writes it.
* ``csv``: one row per value: ``run,env_id,task,algorithm,seed,point,update,step_count,
  source,metric,value`` (``source``: ``curve`` or ``evaluation``).
* ``tensorboard``: TensorBoard event files (through ``tensorboardX``, the ``interop`` extra):
  one folder per (algorithm, seed), scalars ``curve/<metric>`` at ``step_count`` and
  ``evaluation/<metric>`` at the last step.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.storage import read_json, write_json_atomic, write_text_atomic

FORMATS: tuple[str, ...] = ("marl-eval", "csv", "tensorboard")
CSV_COLUMNS: tuple[str, ...] = (
    "run",
    "env_id",
    "task",
    "algorithm",
    "seed",
    "point",
    "update",
    "step_count",
    "source",
    "metric",
    "value",
)


@dataclass(frozen=True)
class RunRecord:
    """One trained run's curves and evaluation, read from its folder.

    Attributes:
        name: the run's name (its folder's name).
        env_id, task, algorithm: see the module docstring.
        updates: ``(P,)`` the update number of each curve point.
        step_count: ``(S, P)`` team transitions so far (or the update number), per seed.
        curves: metric → ``(S, P)`` training-curve values.
        evaluation: metric → ``(S,)`` greedy-evaluation values (empty without one).
    """

    name: str
    env_id: str
    task: str
    algorithm: str
    updates: np.ndarray
    step_count: np.ndarray
    curves: dict[str, np.ndarray]
    evaluation: dict[str, np.ndarray]

    @property
    def seeds(self) -> int:
        """The number of seeds."""
        return int(self.step_count.shape[0])


def _default_preset(env_id: str) -> str:
    import spacemarl.envs  # noqa: F401  (registers the environments)
    from spacemarl.core.registry import spec

    try:
        return spec(env_id).default_preset
    except KeyError:
        return "default"


def _stored_evaluation(folder: Path) -> dict[str, Any]:
    """The greedy evaluation of a run: its ``evaluation.json`` (``spacemarl train``), else,
    for a reproduction's cell ``<root>/cells/<name>``, ``<root>/results/<name>.json``
    (``spacemarl.cell-result/1``: ``result.evaluation``); ``{}`` where there is none."""
    if (folder / "evaluation.json").is_file():
        return dict(read_json(folder / "evaluation.json").get("greedy", {}))
    cell_result = folder.parent.parent / "results" / f"{folder.name}.json"
    if folder.parent.name == "cells" and cell_result.is_file():
        stored = read_json(cell_result)
        if stored.get("format") == "spacemarl.cell-result/1":
            result = stored.get("result") or {}
            return dict(result.get("evaluation") or {})
    return {}


def read_run(folder: str | Path, algorithm: str | None = None) -> RunRecord:
    """Read one run folder (``spec.json`` and ``metrics.json``; ``evaluation.json`` if there).

    Args:
        folder: the run's folder.
        algorithm: the name to file it under (default: the spec's learner).

    Raises:
        FileNotFoundError: ``spec.json`` or ``metrics.json`` is missing.
        ValueError: the files are not spacemarl's run formats.
    """
    folder = Path(folder)
    for name in ("spec.json", "metrics.json"):
        if not (folder / name).is_file():
            raise FileNotFoundError(f"{folder}: no {name} (not a training run folder)")
    run_spec = read_json(folder / "spec.json")
    metrics = read_json(folder / "metrics.json")
    if metrics.get("format") != "spacemarl.metrics/1":
        raise ValueError(
            f"{folder / 'metrics.json'}: format {metrics.get('format')!r}, "
            "expected 'spacemarl.metrics/1'"
        )
    curves_json = metrics["curves"]
    updates = np.asarray(curves_json["updates"], dtype=np.int64)
    episodes = curves_json.get("episodes", {})
    curves: dict[str, np.ndarray] = {}
    for key, name in (("returns", "episode_return"), ("lengths", "episode_length")):
        if key in episodes:
            curves[name] = np.asarray(episodes[key], dtype=np.float64)
    for name, values in episodes.get("info", {}).items():
        curves[name] = np.asarray(values, dtype=np.float64)
    learner = curves_json.get("learner", {})
    seeds = int(run_spec["seeds"])
    if "env_steps" in learner:
        step_count = np.rint(np.asarray(learner["env_steps"], dtype=np.float64)).astype(np.int64)
    else:
        step_count = np.broadcast_to(updates, (seeds, updates.size)).copy()
    greedy = _stored_evaluation(folder)
    evaluation: dict[str, np.ndarray] = {}
    if "return" in greedy:
        evaluation["episode_return"] = np.asarray(greedy["return"], dtype=np.float64)
    if "length" in greedy:
        evaluation["episode_length"] = np.asarray(greedy["length"], dtype=np.float64)
    for name, values in greedy.get("info", {}).items():
        evaluation[name] = np.asarray(values, dtype=np.float64)
    env_id = str(run_spec["env_id"])
    preset = run_spec.get("preset")
    return RunRecord(
        name=folder.name,
        env_id=env_id,
        task=str(preset) if preset else _default_preset(env_id),
        algorithm=algorithm or str(run_spec["algo"]),
        updates=updates,
        step_count=step_count,
        curves=curves,
        evaluation=evaluation,
    )


def find_runs(folder: str | Path) -> list[RunRecord]:
    """The runs in ``folder``: itself (a training run or runner cell), or every cell of a
    reproduction / study (``cells/<name>/``, filed under the cell's name).

    Raises:
        FileNotFoundError: ``folder`` holds no run.
    """
    folder = Path(folder)
    if (folder / "spec.json").is_file():
        return [read_run(folder)]
    cells = sorted(p for p in (folder / "cells").glob("*") if (p / "spec.json").is_file())
    if not cells:
        raise FileNotFoundError(
            f"{folder}: neither a run folder (spec.json, metrics.json) nor a folder of cells "
            "(cells/<name>/spec.json)"
        )
    return [read_run(cell, algorithm=cell.name) for cell in cells]


def _check_name(name: str, what: str) -> str:
    if "," in name:  # marl-eval refuses algorithm names with commas
        raise ValueError(f"{what} {name!r} contains a comma, which marl-eval does not accept")
    return name


def to_marl_eval(runs: list[RunRecord]) -> dict[str, Any]:
    """The marl-eval JSON of ``runs`` (see the module docstring)."""
    out: dict[str, Any] = {}
    for run in runs:
        algos = out.setdefault(run.env_id, {}).setdefault(run.task, {})
        name = _check_name(run.algorithm, "algorithm name")
        if name in algos:
            raise ValueError(f"two runs file under {run.env_id}/{run.task}/{name}")
        seeds: dict[str, Any] = {}
        for s in range(run.seeds):
            seed_data: dict[str, Any] = {}
            for k in range(run.updates.size):
                step: dict[str, Any] = {
                    "step_count": int(run.step_count[s, k]),
                    "elapsed_time": 0.0,
                }
                step.update({m: [float(v[s, k])] for m, v in run.curves.items()})
                seed_data[f"step_{k}"] = step
            seed_data["absolute_metrics"] = {m: [float(v[s])] for m, v in run.evaluation.items()}
            seeds[f"seed_{s}"] = seed_data
        algos[name] = seeds
    return out


def csv_rows(runs: list[RunRecord]) -> Iterator[dict[str, Any]]:
    """The long-format rows of ``runs`` (columns :data:`CSV_COLUMNS`)."""
    for run in runs:
        base = {"run": run.name, "env_id": run.env_id, "task": run.task}
        base["algorithm"] = run.algorithm
        last = run.updates.size - 1
        for s in range(run.seeds):
            for k in range(run.updates.size):
                for metric, values in run.curves.items():
                    yield {
                        **base,
                        "seed": s,
                        "point": k,
                        "update": int(run.updates[k]),
                        "step_count": int(run.step_count[s, k]),
                        "source": "curve",
                        "metric": metric,
                        "value": float(values[s, k]),
                    }
            for metric, values in run.evaluation.items():
                yield {
                    **base,
                    "seed": s,
                    "point": last,
                    "update": int(run.updates[last]),
                    "step_count": int(run.step_count[s, last]),
                    "source": "evaluation",
                    "metric": metric,
                    "value": float(values[s]),
                }


def to_csv(runs: list[RunRecord]) -> str:
    """The CSV text of ``runs`` (a header, then :func:`csv_rows`)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(csv_rows(runs))
    return buffer.getvalue()


def _summary_writer(folder: Path | None, suffix: str = "") -> Any:
    """A tensorboardX ``SummaryWriter`` on ``folder`` (``None``: only check the import), or a
    clear ImportError without tensorboardX. ``suffix`` ends the event file's name (its name
    otherwise has a one-second timestamp, so two writers in one second would share a file)."""
    try:
        from tensorboardX import SummaryWriter
    except ImportError as err:
        raise ImportError(
            "TensorBoard scalars need tensorboardX: pip install 'spacemarl[interop]'"
        ) from err
    if folder is None:
        return None
    return SummaryWriter(logdir=str(folder), filename_suffix=suffix)


def write_tensorboard(runs: list[RunRecord], out: str | Path) -> list[Path]:
    """TensorBoard event files under ``out/<algorithm>/seed_<s>/``; returns the folders.

    Raises:
        ImportError: ``tensorboardX`` is not installed (``pip install 'spacemarl[interop]'``).
    """
    folders: list[Path] = []
    for run in runs:
        for s in range(run.seeds):
            folder = Path(out) / run.algorithm / f"seed_{s}"
            writer = _summary_writer(folder)
            try:
                for k in range(run.updates.size):
                    for metric, values in run.curves.items():
                        writer.add_scalar(
                            f"curve/{metric}", float(values[s, k]), int(run.step_count[s, k])
                        )
                for metric, values in run.evaluation.items():
                    writer.add_scalar(
                        f"evaluation/{metric}", float(values[s]), int(run.step_count[s, -1])
                    )
            finally:
                writer.close()
            folders.append(folder)
    return folders


class TrainingTensorBoard:
    """TensorBoard scalars written while a run trains (``spacemarl train --tensorboard``).

    Called after every chunk with the run folder (whose ``metrics.json`` the pipeline has just
    rewritten), it adds the learning-curve points completed since the last call to
    ``out/<algorithm>/seed_<s>/`` — the same layout and tags as ``export --format
    tensorboard``. Only whole ``log_every`` blocks are written (a block cut by a chunk boundary
    waits for the next chunk, so no point is written twice with two values); how many points
    are written is kept in ``out/written.json``, so a resumed run appends where the killed one
    stopped.
    """

    MARKER = "written.json"

    def __init__(self, out: str | Path) -> None:
        """Args: out: the folder of the event files (made on the first call).

        Raises:
            ImportError: ``tensorboardX`` is not installed (refused before any training).
        """
        self.out = Path(out)
        _summary_writer(None)  # the import check, before the run compiles

    def __call__(self, run_dir: Path, done: int) -> None:
        """Write the curve points of ``run_dir`` completed by update ``done``."""
        run = read_run(run_dir)
        spec = read_json(Path(run_dir) / "spec.json")
        log_every, total = int(spec["log_every"]), int(spec["updates"])
        complete = [
            k
            for k, end in enumerate(run.updates.tolist())
            if end <= done and (end % log_every == 0 or end == total)
        ]
        marker = self.out / self.MARKER
        written = int(read_json(marker)["points"]) if marker.is_file() else 0
        new = [k for k in complete if k >= written]
        if not new:
            return
        for s in range(run.seeds):
            writer = _summary_writer(self.out / run.algorithm / f"seed_{s}", f".{new[0]}")
            try:
                for k in new:
                    for metric, values in run.curves.items():
                        writer.add_scalar(
                            f"curve/{metric}", float(values[s, k]), int(run.step_count[s, k])
                        )
            finally:
                writer.close()
        write_json_atomic(marker, {"points": new[-1] + 1})


def export(folder: str | Path, fmt: str, out: str | Path | None = None) -> Path:
    """Export the run(s) in ``folder`` as ``fmt`` (one of :data:`FORMATS`) to ``out``.

    ``out`` defaults to ``<folder>/export/metrics.json`` (marl-eval), ``…/metrics.csv`` (csv)
    or ``…/tensorboard/`` (tensorboard). Returns the path written.

    Raises:
        ValueError: an unknown format.
    """
    if fmt not in FORMATS:
        raise ValueError(f"export format {fmt!r} is not one of {list(FORMATS)}")
    runs = find_runs(folder)
    default = {"marl-eval": "metrics.json", "csv": "metrics.csv", "tensorboard": "tensorboard"}
    path = Path(out) if out is not None else Path(folder) / "export" / default[fmt]
    if fmt == "marl-eval":
        write_json_atomic(path, to_marl_eval(runs))
    elif fmt == "csv":
        write_text_atomic(path, to_csv(runs))
    else:
        write_tensorboard(runs, path)
    return path


def add_export_command(sub: Any) -> None:
    """Add ``spacemarl export RUN --format … [--out PATH]`` to the command's subparsers."""
    parser = sub.add_parser(
        "export", help="write a run's results as marl-eval JSON, CSV or TensorBoard scalars"
    )
    parser.add_argument("run", help="a run folder, runner cell or reproduction folder")
    parser.add_argument("--format", required=True, choices=FORMATS, dest="fmt")
    parser.add_argument(
        "--out", default=None, help="output file (folder for tensorboard); default: RUN/export/"
    )
    parser.set_defaults(func=_cmd_export)


def _cmd_export(args: Any) -> int:
    path = export(args.run, args.fmt, args.out)
    print(f"wrote {path}")
    return 0

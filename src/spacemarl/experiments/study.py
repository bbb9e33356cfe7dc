"""``spacemarl study SPEC``: run any grid of any learner on any registered environment.

A spec names an environment, its preset(s), a full-factorial grid of settings, an optional
axis of reward settings, the learner and its config, the run sizes, and per-size changes::

    name: rover-comm-radius
    env: rover-v0
    presets: [paper-fig4]
    grid: {communication_radius: [2, 5, 10, 40]}   # environment settings (spacemarl train --set)
    overrides: {max_steps: 30}                      # fixed environment settings
    rewards: [global, difference]                   # optional: an axis over the env's `reward`
    algorithm: ccea                                 # any registered learner
    config: {population_size: 20}                   # its config fields
    seeds: 8
    updates: 150
    chunk: 25
    eval_episodes: 4
    sizes: {smoke: {seeds: 2, updates: 4, config: {population_size: 6}}}

Grid names are environment settings, or ``config.<field>`` for a learner setting
(``config.learning_rate: [1e-3, 3e-4]``). A Python spec is a file that defines a dict ``STUDY``
with the same keys. Every preset × grid point × reward is one runner cell
(:func:`spacemarl.pipeline.cell.run_cell`: its seeds vmapped, every seed's greedy policy
evaluated on the same fixed evaluation episodes, the policies saved under
``cells/<key>/policies/``). A cell's score is ``score`` — ``return`` or an ``info`` field of the
environment; by default the system objective ``objective`` where the environment reports one,
else the return. The study writes ``<out>/<name>/<timestamp>/`` with ``config.json`` (spec,
cells, provenance), ``results/`` (one JSON per cell from the runner, ``summary.csv``,
``final_scores.csv``), ``figures/`` and ``report.md``. Running it again with ``resume=`` that
folder (``spacemarl study … --resume DIR``) loads the finished cells and runs the rest; a
folder of another study, size or grid is refused before anything in it is written. Running the
same command without ``--resume`` starts a new folder.

Migrated from the CCEA-only spec (before the pipeline): ``generations`` is now ``updates``,
``population`` is ``config.population_size``, ``ccea: {...}`` is ``config: {...}``; the old
keys are refused with that hint.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import re
import runpy
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import jax
import numpy as np
import yaml

from spacemarl.algos.api import (
    algorithm_spec,
    make_algorithm,
    make_config,
    registered_algorithms,
)
from spacemarl.analysis import plots
from spacemarl.analysis.provenance import provenance, provenance_markdown
from spacemarl.analysis.report import (
    figures_markdown,
    iqm_summary,
    markdown_table,
    new_run_dir,
    write_csv,
)
from spacemarl.core.registry import make, registered
from spacemarl.credit.structures import SHORT_NAMES
from spacemarl.pipeline.cell import spec_cell
from spacemarl.pipeline.evaluate import RETURN, info_fields
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import BACKENDS, Cell, run_grid
from spacemarl.storage import check_writable_dir, read_json, write_text_atomic

SIZES: tuple[str, ...] = ("smoke", "quick", "medium", "full")
CONFIG_PREFIX = "config."
# The run settings a spec (and each ``sizes`` entry) may set, with their allowed ranges.
SCALARS: dict[str, tuple[int, int]] = {
    "seeds": (1, 100_000),
    "updates": (1, 10**12),
    "chunk": (1, 10**12),
    "log_every": (1, 10**12),
    "eval_episodes": (1, 10_000),
    "eval_seed": (0, 2**31 - 1),
    "seed": (0, 2**31 - 1),
}
# ``smoke`` must take seconds whatever the spec says; a spec's own ``sizes.smoke`` wins.
SIZE_DEFAULTS: dict[str, dict[str, int]] = {
    "smoke": {"seeds": 2, "updates": 4, "chunk": 2, "eval_episodes": 2},
}
KEYS: tuple[str, ...] = (
    "name",
    "description",
    "env",
    "preset",
    "presets",
    "grid",
    "overrides",
    "rewards",
    "algorithm",
    "config",
    "score",
    "sizes",
    *SCALARS,
)
# keys of the CCEA-only spec, refused with the new spelling
RENAMED: dict[str, str] = {
    "generations": "updates",
    "population": "config.population_size",
    "ccea": "config",
}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


class StudySpecError(ValueError):
    """A study spec with an unknown key or a bad value (the message names it)."""


@dataclass(frozen=True)
class StudySpec:
    """A validated study: the grid, the learner and its config, the run settings, the sizes.

    ``rewards`` empty: no reward axis (each environment's preset reward). ``score`` ``None``:
    ``objective`` where the environment reports one, else ``return``.
    """

    name: str
    env: str = "rover-v0"
    presets: tuple[str | None, ...] = (None,)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)
    rewards: tuple[str, ...] = ()
    algorithm: str = "ccea"
    config: dict[str, Any] = field(default_factory=dict)
    score: str | None = None
    seeds: int = 4
    updates: int = 100
    chunk: int = 25
    log_every: int = 1
    eval_episodes: int = 4
    eval_seed: int = 1234
    seed: int = 0
    sizes: dict[str, dict[str, Any]] = field(default_factory=dict)
    description: str = ""

    def at_size(self, size: str | None) -> StudySpec:
        """This spec with the settings of ``size`` (``None``: as written); a size's ``config``
        is merged over the spec's."""
        if size is None:
            return self
        if size not in SIZES:
            raise StudySpecError(f"size = {size!r} is not allowed; expected one of {SIZES}")
        settings: dict[str, Any] = {**SIZE_DEFAULTS.get(size, {}), **self.sizes.get(size, {})}
        config = {**self.config, **settings.pop("config", {})}
        return replace(self, **settings, config=config)

    def points(self) -> list[dict[str, Any]]:
        """Every grid point (full factorial, in the spec's order) as ``{name: value}``."""
        names = list(self.grid)
        return [
            dict(zip(names, values, strict=True))
            for values in itertools.product(*(self.grid[n] for n in names))
        ]

    def run_spec(self, preset: str | None, point: Mapping[str, Any], reward: str | None) -> RunSpec:
        """The :class:`RunSpec` of one cell."""
        config = {**self.config}
        overrides = {**self.overrides}
        for key, value in point.items():
            if key.startswith(CONFIG_PREFIX):
                config[key[len(CONFIG_PREFIX) :]] = value
            else:
                overrides[key] = value
        if reward is not None:
            overrides["reward"] = reward
        return RunSpec(
            env_id=self.env,
            algo=self.algorithm,
            preset=preset,
            overrides=overrides,
            config=config,
            seeds=self.seeds,
            updates=self.updates,
            chunk=min(self.chunk, self.updates),
            log_every=self.log_every,
            seed=self.seed,
            eval_episodes=self.eval_episodes,
            eval_seed=self.eval_seed,
        )

    def cells(self) -> list[tuple[Cell, dict[str, Any]]]:
        """Every cell with its labels ``{"preset", <grid names>…, "reward"}``, in grid order."""
        out = []
        for preset in self.presets:
            for point in self.points():
                for reward in self.rewards or (None,):
                    labels: dict[str, Any] = {"preset": preset or "default", **point}
                    if reward is not None:
                        labels["reward"] = reward
                    key = cell_key(labels)
                    out.append((spec_cell(key, self.run_spec(preset, point, reward)), labels))
        return out

    def label_names(self) -> list[str]:
        """The label columns of every table: preset, the grid names, reward (if an axis)."""
        return ["preset", *self.grid, *(["reward"] if self.rewards else [])]


def _value_text(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return "+".join(_value_text(v) for v in value)
    return str(value)


def cell_key(labels: Mapping[str, Any]) -> str:
    """A file-safe key: ``<preset>-<name>=<value>,…[-<reward>]``."""
    point = ",".join(
        f"{k}={_value_text(v)}" for k, v in labels.items() if k not in ("preset", "reward")
    )
    parts = [str(labels["preset"]), *([point] if point else [])]
    if "reward" in labels:
        parts.append(str(labels["reward"]))
    return re.sub(r"[^A-Za-z0-9_.=+,-]", ".", "-".join(parts))


def _fail(source: str, message: str) -> StudySpecError:
    return StudySpecError(f"study spec {source}: {message}")


def _int(source: str, where: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(source, f"{where} = {value!r} must be an integer")
    if not low <= value <= high:
        raise _fail(source, f"{where} = {value} is out of range; allowed [{low}, {high}]")
    return value


def _mapping(source: str, where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise _fail(source, f"{where} must be a mapping of names to values, got {value!r}")
    return dict(value)


def _refuse_renamed(source: str, where: str, keys: Any) -> None:
    for key in keys:
        if key in RENAMED:
            raise _fail(
                source,
                f"{where}{key!r} is from the CCEA-only spec; it is now {RENAMED[key]!r}",
            )


def _settings(source: str, where: str, data: Mapping[str, Any], config: bool) -> dict[str, Any]:
    """Run settings (and, in a ``sizes`` entry, ``config``) checked by name and range."""
    _refuse_renamed(source, where, data)
    out: dict[str, Any] = {}
    for key, value in data.items():
        if config and key == "config":
            out[key] = _mapping(source, f"{where}config", value)
        elif key in SCALARS:
            out[key] = _int(source, f"{where}{key}", value, *SCALARS[key])
        else:
            allowed = (*SCALARS, *(("config",) if config else ()))
            raise _fail(source, f"unknown key {where}{key!r}; allowed {allowed}")
    return out


def _names(source: str, where: str, value: Any) -> list[Any]:
    items = [value] if isinstance(value, str) or value is None else value
    if not isinstance(items, list | tuple) or not items:
        raise _fail(source, f"{where} must be a name or a non-empty list of names, got {value!r}")
    if len(set(map(str, items))) != len(items):
        raise _fail(source, f"{where} = {value!r} repeats a name")
    return list(items)


def parse_spec(data: Any, source: str = "<dict>") -> StudySpec:
    """Validate a spec (the parsed YAML or the ``STUDY`` dict) into a :class:`StudySpec`.

    Raises:
        StudySpecError: naming the unknown key or the bad value.
    """
    data = _mapping(source, "the spec", data)
    _refuse_renamed(source, "", data)
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise _fail(source, f"unknown key {unknown[0]!r}; allowed {KEYS}")
    if "name" not in data:
        raise _fail(source, "the key 'name' is missing")
    name = data["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        raise _fail(source, f"name = {name!r} must be a file-safe name (letters, digits, _.+-)")
    if "preset" in data and "presets" in data:
        raise _fail(source, "give either 'preset' or 'presets', not both")
    env = data.get("env", "rover-v0")
    entries = {entry.env_id: entry for entry in registered()}
    if env not in entries:
        raise _fail(source, f"env = {env!r} is not registered; expected one of {sorted(entries)}")
    presets = _names(source, "presets", data.get("presets", data.get("preset")))
    for preset in presets:
        if preset is not None and preset not in entries[env].presets:
            raise _fail(
                source, f"preset {preset!r} is not a preset of {env}; have {entries[env].presets}"
            )
    grid = _mapping(source, "grid", data.get("grid", {}))
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise _fail(source, f"grid.{key} must be a non-empty list of values, got {values!r}")
    overrides = _mapping(source, "overrides", data.get("overrides", {}))
    rewards = _names(source, "rewards", data["rewards"]) if "rewards" in data else []
    for where, mapping in (("grid", grid), ("overrides", overrides)):
        if rewards and "reward" in mapping:
            raise _fail(source, f"{where}.reward: the reward axis is given under 'rewards'")
    both = sorted(set(grid) & set(overrides))
    if both:
        raise _fail(source, f"{both[0]!r} is both in grid and in overrides")
    algorithm = data.get("algorithm", "ccea")
    if algorithm not in registered_algorithms():
        raise _fail(
            source,
            f"algorithm = {algorithm!r} is not a registered learner; expected one of "
            f"{registered_algorithms()}",
        )
    config = _mapping(source, "config", data.get("config", {}))
    score = data.get("score")
    if score is not None and not isinstance(score, str):
        raise _fail(source, f"score = {score!r} must be 'return' or an info field name")
    sizes = _mapping(source, "sizes", data.get("sizes", {}))
    for size in sizes:
        if size not in SIZES:
            raise _fail(source, f"unknown size sizes.{size!r}; allowed {SIZES}")
    spec = StudySpec(
        name=name,
        env=env,
        presets=tuple(presets),
        grid={k: list(v) for k, v in grid.items()},
        overrides=overrides,
        rewards=tuple(str(r) for r in rewards),
        algorithm=algorithm,
        config=config,
        score=score,
        sizes={
            size: _settings(
                source, f"sizes.{size}.", _mapping(source, f"sizes.{size}", value), True
            )
            for size, value in sizes.items()
        },
        description=str(data.get("description", "")),
        **_settings(source, "", {k: v for k, v in data.items() if k in SCALARS}, False),
    )
    _check_settings(spec, source)
    return spec


def _check_config(spec: StudySpec, source: str, where: str, config: Mapping[str, Any]) -> None:
    try:
        make_config(spec.algorithm, dict(config))
    except (TypeError, ValueError) as error:
        cls = algorithm_spec(spec.algorithm).cls.config_class
        names = sorted(f.name for f in dataclasses.fields(cls))
        raise _fail(source, f"{where}: {error} ({spec.algorithm} config fields: {names})") from None


def _check_settings(spec: StudySpec, source: str) -> None:
    """Build every distinct setting once, so a bad name or value fails before anything trains."""
    _check_config(spec, source, "config", spec.config)
    for size, settings in spec.sizes.items():
        _check_config(
            spec, source, f"sizes.{size}.config", {**spec.config, **settings.get("config", {})}
        )
    for key, values in spec.grid.items():
        if key.startswith(CONFIG_PREFIX):
            for i, value in enumerate(values):
                changed = {**spec.config, key[len(CONFIG_PREFIX) :]: value}
                _check_config(spec, source, f"grid.{key}[{i}] = {value!r}", changed)
    env_grid = {k: v for k, v in spec.grid.items() if not k.startswith(CONFIG_PREFIX)}
    for preset in spec.presets:
        for reward in spec.rewards or (None,):
            extra = {} if reward is None else {"reward": reward}
            try:
                env, params = make(spec.env, preset, **spec.overrides, **extra)
            except (TypeError, ValueError) as error:
                where = "overrides" + (f" / rewards ({reward!r})" if reward is not None else "")
                raise _fail(source, f"{where}: {error}") from None
            try:  # the learner's requirements (action kind, objective, …)
                make_algorithm(spec.algorithm, env, dict(spec.config))
            except (TypeError, ValueError) as error:
                raise _fail(source, f"algorithm: {error}") from None
        for key, values in env_grid.items():
            for i, value in enumerate(values):
                try:
                    make(spec.env, preset, **{**spec.overrides, key: value})
                except (TypeError, ValueError) as error:
                    raise _fail(source, f"grid.{key}[{i}] = {value!r}: {error}") from None
    if spec.score is not None and spec.score != RETURN:
        info = jax.eval_shape(lambda k: env.reset(k, params)[1].info, jax.random.PRNGKey(0))
        fields = sorted(info_fields(info))
        if spec.score not in fields:
            raise _fail(
                source, f"score = {spec.score!r} is neither 'return' nor an info field {fields}"
            )
    try:
        keys = [cell.key for cell, _ in spec.cells()]
    except (TypeError, ValueError) as error:
        raise _fail(source, str(error)) from None
    if len(set(keys)) != len(keys):
        raise _fail(source, "two grid points give the same cell key; make the values distinct")


def load_spec(path: str | Path) -> StudySpec:
    """Read and validate a ``.yaml``/``.yml`` spec or a ``.py`` file defining ``STUDY``."""
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"study spec {source}: no such file")
    if source.suffix in (".yaml", ".yml"):
        try:
            data = yaml.safe_load(source.read_text())
        except yaml.YAMLError as error:
            raise _fail(str(source), f"not valid YAML: {error}") from None
    elif source.suffix == ".py":
        namespace = runpy.run_path(str(source))
        if "STUDY" not in namespace:
            raise _fail(str(source), "a Python spec must define a dict named STUDY")
        data = namespace["STUDY"]
    else:
        raise _fail(str(source), "expected a .yaml, .yml or .py file")
    return parse_spec(data, str(source))


@dataclass
class StudyOutcome:
    """What a study produced.

    Attributes:
        run_dir: the study folder.
        results: cell key -> the cell's result (:func:`spacemarl.pipeline.cell.run_cell`).
        summary: one row per cell: labels, IQM, CI, mean, n of the per-seed score.
        score: the score's name (``return`` or an info field).
    """

    run_dir: Path
    results: dict[str, dict[str, Any]]
    summary: list[dict[str, Any]]
    score: str


def cell_scores(result: Mapping[str, Any], score: str) -> np.ndarray:
    """``(seeds,)`` per-seed score of a cell's greedy evaluation."""
    evaluation = result["evaluation"]
    values = evaluation["return"] if score == RETURN else evaluation["info"][score]
    return np.asarray(values, dtype=np.float64)


def run_study(
    spec: StudySpec | str | Path,
    *,
    size: str | None = None,
    out_root: str | Path = "runs",
    resume: str | Path | None = None,
    backend: str = "inprocess",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    command: list[str] | None = None,
) -> StudyOutcome:
    """Run every cell of ``spec`` through the runner and write the report folder.

    Args:
        spec: a :class:`StudySpec` or the path of a spec file.
        size: ``smoke`` | ``quick`` | ``medium`` | ``full`` (the spec's ``sizes``; ``None``:
            the settings as written).
        out_root: the new folder is ``<out_root>/<name>/<timestamp>/``.
        resume: an earlier folder of this study: its finished cells are skipped.
        backend, workers, address: passed to :func:`spacemarl.runner.run_grid`.
        progress: progress bar over cells.
        command: the command line recorded in the provenance (default ``sys.argv``).
    """
    if backend not in BACKENDS:
        raise ValueError(f"study: backend = {backend!r} is not allowed; expected {BACKENDS}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)):
        raise ValueError(f"study: workers = {workers!r} is not allowed; expected an integer ≥ 1")
    if workers is not None and workers < 1:
        raise ValueError(f"study: workers = {workers!r} is not allowed; expected an integer ≥ 1")
    study = (spec if isinstance(spec, StudySpec) else load_spec(spec)).at_size(size)
    cells = study.cells()
    cell_json = [cell.to_json() for cell, _ in cells]
    earlier: list[Any] = []
    # everything that can be refused is refused before a folder is made or a file rewritten
    if resume is not None:
        run_dir = Path(resume)
        stored_path = run_dir / "config.json"
        if not stored_path.is_file():
            raise FileNotFoundError(f"--resume {run_dir}: no config.json there")
        stored = read_json(stored_path)
        if stored.get("name") != study.name:
            raise ValueError(
                f"--resume {run_dir}: that folder belongs to another study "
                f"({stored.get('name')!r}, not {study.name!r})"
            )
        if stored.get("size") != size or stored.get("cells") != cell_json:
            raise ValueError(
                f"--resume {run_dir}: that folder holds study {study.name!r} at size "
                f"{stored.get('size')!r} with other cells; continue it with the same spec and "
                f"--size {stored.get('size') or '(none)'}, or start a fresh folder"
            )
        check_writable_dir(run_dir, "--resume")
        earlier = [*stored.get("earlier_provenance", []), stored.get("provenance")]
    else:
        check_writable_dir(out_root, "--out")
        run_dir = new_run_dir(out_root, study.name)
    info = provenance(command)
    config = {
        "name": study.name,
        "size": size,
        "spec": asdict(study),
        "cells": cell_json,
        "provenance": info,
        "earlier_provenance": earlier,
    }
    write_text_atomic(run_dir / "config.json", json.dumps(config, indent=2))
    results = run_grid(
        [cell for cell, _ in cells],
        run_dir,
        backend=backend,
        progress=progress,
        workers=workers,
        address=address,
    )
    first = results[cells[0][0].key]["evaluation"]
    score = study.score or ("objective" if "objective" in first["info"] else RETURN)
    summary = []
    for cell, labels in cells:
        final = cell_scores(results[cell.key], score)
        summary.append({"cell": cell.key, **labels, **iqm_summary(final)})
    _write_tables(run_dir, study, cells, results, summary, score)
    figures = _figures(run_dir, study, cells, results, score)
    report = _report(study, size, info, summary, figures, run_dir, backend, score)
    write_text_atomic(run_dir / "report.md", report)
    return StudyOutcome(run_dir, results, summary, score)


def _write_tables(
    run_dir: Path,
    study: StudySpec,
    cells: Sequence[tuple[Cell, dict[str, Any]]],
    results: Mapping[str, dict[str, Any]],
    summary: Sequence[dict[str, Any]],
    score: str,
) -> None:
    names = study.label_names()
    write_csv(
        run_dir / "results" / "summary.csv",
        ["cell", *names, "score", "iqm", "ci_low", "ci_high", "mean", "seeds"],
        (
            [
                row["cell"],
                *(_value_text(row[n]) for n in names),
                score,
                row["iqm"],
                row["ci_low"],
                row["ci_high"],
                row["mean"],
                row["n"],
            ]
            for row in summary
        ),
    )
    write_csv(
        run_dir / "results" / "final_scores.csv",
        ["cell", *names, "seed", score],
        (
            [cell.key, *(_value_text(labels[n]) for n in names), seed, float(value)]
            for cell, labels in cells
            for seed, value in enumerate(cell_scores(results[cell.key], score))
        ),
    )


def _sweep_values(values: Sequence[Any]) -> list[float] | None:
    """The grid values as finite floats when they can be an x axis, else None."""
    if len(values) < 2 or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in values
    ):
        return None
    floats = [float(v) for v in values]
    return floats if all(math.isfinite(v) for v in floats) else None


def _short_label(study: StudySpec, labels: Mapping[str, Any]) -> str:
    """``"communication_radius=2, D"`` (the preset too when the study has several)."""
    parts = [str(labels["preset"])] if len(study.presets) > 1 else []
    parts += [f"{k}={_value_text(labels[k])}" for k in study.grid]
    if "reward" in labels:
        parts.append(SHORT_NAMES.get(str(labels["reward"]), str(labels["reward"])))
    return ", ".join(parts) or str(labels["preset"])


def _figures(
    run_dir: Path,
    study: StudySpec,
    cells: Sequence[tuple[Cell, dict[str, Any]]],
    results: Mapping[str, dict[str, Any]],
    score: str,
) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    finals = {cell.key: cell_scores(results[cell.key], score) for cell, _ in cells}
    figures = {
        f"final {score} per cell": plots.final_bars(
            {_short_label(study, labels): finals[cell.key] for cell, labels in cells},
            fig_dir / f"final_{score}.png",
            title=f"{study.name}: final {score} on the fixed evaluation episodes",
            ylabel=score,
            figsize=(max(5.0, 0.6 * len(finals) + 2.0), 4.0),
        )
    }
    if len(study.grid) == 1:
        ((param, values),) = study.grid.items()
        xs = _sweep_values(values)
        for preset in study.presets if xs is not None else ():
            label = preset or "default"
            table = {
                str(reward): np.stack(
                    [
                        finals[cell.key]
                        for cell, labels in cells
                        if labels["preset"] == label and labels.get("reward") == reward
                    ]
                )
                for reward in study.rewards or (None,)
            }
            assert xs is not None
            figures[f"final {score} vs {param}, {label}"] = plots.sweep_plot(
                xs,
                table,
                fig_dir / f"final_{score}_vs_{param}_{label}.png",
                title=f"{study.name} ({label}): final {score} vs {param}",
                xlabel=param,
                ylabel=score,
            )
    return figures


def _report(
    study: StudySpec,
    size: str | None,
    info: dict[str, Any],
    summary: Sequence[dict[str, Any]],
    figures: Mapping[str, Path],
    run_dir: Path,
    backend: str,
    score: str,
) -> str:
    lines = [f"# Study {study.name} ({size or 'as written'})", ""]
    lines.append(provenance_markdown(info))
    grid = ", ".join(f"`{k}` ∈ {v}" for k, v in study.grid.items()) or "none"
    presets = ", ".join(f"`{p or 'default'}`" for p in study.presets)
    rewards = ", ".join(study.rewards) or "the presets' own"
    lines += [
        "## Setting",
        "",
        *([study.description, ""] if study.description else []),
        f"- environment `{study.env}`, presets {presets}; fixed settings {study.overrides or '{}'}",
        f"- grid (full factorial): {grid}; rewards: {rewards}",
        f"- learner `{study.algorithm}` with config {study.config or '{}'} (the rest: its "
        f"defaults); {study.seeds} seeds per cell (vmapped, the same seeds in every cell), "
        f"{study.updates} updates",
        f"- evaluation: each seed's greedy policy on {study.eval_episodes} fixed evaluation "
        f"episodes (seed {study.eval_seed}) shared by every cell; score: `{score}`",
        f"- {len(summary)} cells, backend `{backend}`",
        "",
        f"## Final {score} per cell",
        "",
    ]
    names = study.label_names()
    lines += markdown_table(
        [*names, "IQM", "95 % CI of the IQM", "mean", "seeds"],
        (
            [
                *(_value_text(row[n]) for n in names),
                row["iqm"],
                f"[{row['ci_low']:.3f}, {row['ci_high']:.3f}]",
                row["mean"],
                row["n"],
            ]
            for row in summary
        ),
    )
    lines += ["", "## Figures", ""]
    lines += figures_markdown(figures, run_dir)
    lines += [
        "## Files",
        "",
        "- `config.json` — the spec at this size, every cell and the provenance",
        "- `results/summary.csv` (one row per cell), `results/final_scores.csv` (one row per "
        "seed); `results/<cell>.json` — the runner's per-cell results (evaluation, learning "
        "curves)",
        "- `cells/<cell>/policies/` — each cell's trained policies (`spacemarl eval`, "
        "`spacemarl render`)",
        "",
    ]
    return "\n".join(lines)

"""``spacemarl study SPEC``: run any grid from a small YAML or Python spec and write a report.

A spec names an environment, its preset(s), a full-factorial grid of environment settings (the
names ``spacemarl train --set`` takes), the reward structures, the learner and its sizes::

    name: rover-comm-radius
    env: rover-v0
    presets: [paper-fig4]
    grid: {communication_radius: [2, 5, 10, 40]}
    overrides: {max_steps: 30}
    rewards: [global, difference]
    algorithm: ccea
    seeds: 8
    generations: 150
    population: 20
    sizes: {smoke: {seeds: 2, generations: 4, population: 6}}

A Python spec is a file that defines a dict ``STUDY`` with the same keys. Every preset × grid
point × reward is one runner cell (:func:`spacemarl.experiments.cells.train_cell`: its seeds
vmapped, the champion teams evaluated on the learner's fixed evaluation episodes, the policies
saved under ``cells/<key>/policies/``). The study writes ``<out>/<name>/<timestamp>/`` with
``config.json`` (spec, cells, provenance), ``results/`` (one JSON per cell from the runner,
``summary.csv``, ``final_G.csv``), ``figures/`` and ``report.md``; running it again with
``resume=`` that folder skips the finished cells.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import runpy
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from spacemarl.algos.ccea import CCEAConfig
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
from spacemarl.experiments.cells import training_cell
from spacemarl.experiments.training import TrainSpec
from spacemarl.runner import BACKENDS, Cell, run_grid
from spacemarl.storage import write_text_atomic

SIZES: tuple[str, ...] = ("smoke", "quick", "medium", "full")
ALGORITHMS: tuple[str, ...] = ("ccea",)
# The learner settings a spec (and each ``sizes`` entry) may set.
SCALARS: dict[str, tuple[int, int]] = {
    "seeds": (1, 100_000),
    "generations": (1, 10_000_000),
    "population": (2, 100_000),
    "chunk": (1, 10_000_000),
    "eval_episodes": (1, 10_000),
    "seed": (0, 2**31 - 1),
}
# ``smoke`` must take seconds whatever the spec says; a spec's own ``sizes.smoke`` wins.
SIZE_DEFAULTS: dict[str, dict[str, int]] = {
    "smoke": {"seeds": 2, "generations": 4, "population": 6, "chunk": 2, "eval_episodes": 2},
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
    "ccea",
    "sizes",
    *SCALARS,
)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


class StudySpecError(ValueError):
    """A study spec with an unknown key or a bad value (the message names it)."""


@dataclass(frozen=True)
class StudySpec:
    """A validated study: the grid, the learner settings, and per-size overrides."""

    name: str
    env: str = "rover-v0"
    presets: tuple[str | None, ...] = (None,)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)
    rewards: tuple[str, ...] = ("global", "difference")
    algorithm: str = "ccea"
    ccea: dict[str, Any] = field(default_factory=dict)
    seeds: int = 4
    generations: int = 100
    population: int = 20
    chunk: int = 25
    eval_episodes: int = 4
    seed: int = 0
    sizes: dict[str, dict[str, int]] = field(default_factory=dict)
    description: str = ""

    def at_size(self, size: str | None) -> StudySpec:
        """This spec with the learner settings of ``size`` (``None``: as written)."""
        if size is None:
            return self
        if size not in SIZES:
            raise StudySpecError(f"size = {size!r} is not allowed; expected one of {SIZES}")
        settings: dict[str, Any] = {**SIZE_DEFAULTS.get(size, {}), **self.sizes.get(size, {})}
        return replace(self, **settings)

    def points(self) -> list[dict[str, Any]]:
        """Every grid point (full factorial, in the spec's order) as ``{name: value}``."""
        names = list(self.grid)
        return [
            dict(zip(names, values, strict=True))
            for values in itertools.product(*(self.grid[n] for n in names))
        ]

    def config(self) -> CCEAConfig:
        """The learner settings of every cell."""
        return CCEAConfig(
            population_size=self.population, eval_episodes=self.eval_episodes, **self.ccea
        )

    def cells(self) -> list[tuple[Cell, dict[str, Any]]]:
        """Every cell with its labels ``{"preset", "reward", <grid names>…}``, in grid order."""
        out = []
        config = self.config()
        for preset in self.presets:
            for point in self.points():
                for reward in self.rewards:
                    spec = TrainSpec(
                        env_id=self.env,
                        preset=preset,
                        overrides={**self.overrides, **point, "reward": reward},
                        config=config,
                        seeds=self.seeds,
                        generations=self.generations,
                        chunk=min(self.chunk, self.generations),
                        seed=self.seed,
                    )
                    labels = {"preset": preset or "default", **point, "reward": reward}
                    out.append((training_cell(cell_key(labels), spec), labels))
        return out


def _value_text(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return "+".join(_value_text(v) for v in value)
    return str(value)


def cell_key(labels: Mapping[str, Any]) -> str:
    """A file-safe key: ``<preset>-<name>=<value>,…-<reward>``."""
    point = ",".join(
        f"{k}={_value_text(v)}" for k, v in labels.items() if k not in ("preset", "reward")
    )
    parts = [str(labels["preset"]), *([point] if point else []), str(labels["reward"])]
    return re.sub(r"[^A-Za-z0-9_.=+,-]", ".", "-".join(parts))


def _fail(source: str, message: str) -> StudySpecError:
    return StudySpecError(f"study spec {source}: {message}")


def _int(source: str, where: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(source, f"{where} = {value!r} must be an integer")
    if not low <= value <= high:
        raise _fail(source, f"{where} = {value} is out of range; allowed [{low}, {high}]")
    return value


def _scalars(source: str, where: str, data: Mapping[str, Any]) -> dict[str, int]:
    out = {}
    for key, value in data.items():
        if key not in SCALARS:
            raise _fail(source, f"unknown key {where}{key!r}; allowed {tuple(SCALARS)}")
        out[key] = _int(source, f"{where}{key}", value, *SCALARS[key])
    return out


def _mapping(source: str, where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise _fail(source, f"{where} must be a mapping of names to values, got {value!r}")
    return dict(value)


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
    for where, mapping in (("grid", grid), ("overrides", overrides)):
        if "reward" in mapping:
            raise _fail(source, f"{where}.reward: give reward structures under 'rewards'")
    both = sorted(set(grid) & set(overrides))
    if both:
        raise _fail(source, f"{both[0]!r} is both in grid and in overrides")
    rewards = _names(source, "rewards", data.get("rewards", ["global", "difference"]))
    algorithm = data.get("algorithm", "ccea")
    if algorithm not in ALGORITHMS:
        raise _fail(
            source,
            f"algorithm = {algorithm!r} is not supported by studies yet; expected one of "
            f"{ALGORITHMS}",
        )
    ccea = _mapping(source, "ccea", data.get("ccea", {}))
    allowed_ccea = {f.name for f in fields(CCEAConfig)} - {"population_size", "eval_episodes"}
    for key in ccea:
        if key not in allowed_ccea:
            raise _fail(source, f"unknown key ccea.{key!r}; allowed {sorted(allowed_ccea)}")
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
        ccea=ccea,
        sizes={
            size: _scalars(source, f"sizes.{size}.", _mapping(source, f"sizes.{size}", value))
            for size, value in sizes.items()
        },
        description=str(data.get("description", "")),
        **_scalars(source, "", {k: v for k, v in data.items() if k in SCALARS}),
    )
    _check_settings(spec, source)
    return spec


def _check_settings(spec: StudySpec, source: str) -> None:
    """Build every distinct environment setting once, so a bad name or value fails up front."""
    try:
        spec.config()
    except (TypeError, ValueError) as error:
        raise _fail(source, f"ccea: {error}") from None
    for preset in spec.presets:
        for reward in spec.rewards:
            try:
                make(spec.env, preset, **spec.overrides, reward=reward)
            except (TypeError, ValueError) as error:
                raise _fail(source, f"overrides / rewards ({reward!r}): {error}") from None
        for key, values in spec.grid.items():
            for i, value in enumerate(values):
                try:
                    make(spec.env, preset, **{**spec.overrides, key: value})
                except (TypeError, ValueError) as error:
                    raise _fail(source, f"grid.{key}[{i}] = {value!r}: {error}") from None
    keys = [cell.key for cell, _ in spec.cells()]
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
    """What a study produced."""

    run_dir: Path
    results: dict[str, dict[str, Any]]  # cell key -> the cell's result
    summary: list[dict[str, Any]]  # one row per cell: labels, IQM, CI, mean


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
    study = (spec if isinstance(spec, StudySpec) else load_spec(spec)).at_size(size)
    cells = study.cells()
    if resume is not None:
        run_dir = Path(resume)
        stored = run_dir / "config.json"
        if not stored.is_file():
            raise FileNotFoundError(f"--resume {run_dir}: no config.json there")
        if json.loads(stored.read_text()).get("name") != study.name:
            raise ValueError(f"--resume {run_dir}: that folder belongs to another study")
    else:
        run_dir = new_run_dir(out_root, study.name)
    info = provenance(command)
    config = {
        "name": study.name,
        "size": size,
        "spec": asdict(study),
        "cells": [cell.to_json() for cell, _ in cells],
        "provenance": info,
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
    summary = []
    for cell, labels in cells:
        final = np.asarray(results[cell.key]["final"], dtype=np.float64)
        summary.append({"cell": cell.key, **labels, **iqm_summary(final)})
    _write_tables(run_dir, study, cells, results, summary)
    figures = _figures(run_dir, study, cells, results)
    report = _report(study, size, info, summary, figures, run_dir, backend)
    write_text_atomic(run_dir / "report.md", report)
    return StudyOutcome(run_dir, results, summary)


def _write_tables(
    run_dir: Path,
    study: StudySpec,
    cells: Sequence[tuple[Cell, dict[str, Any]]],
    results: Mapping[str, dict[str, Any]],
    summary: Sequence[dict[str, Any]],
) -> None:
    names = ["preset", *study.grid, "reward"]
    write_csv(
        run_dir / "results" / "summary.csv",
        ["cell", *names, "final_G_iqm", "ci_low", "ci_high", "final_G_mean", "seeds"],
        (
            [
                row["cell"],
                *(_value_text(row[n]) for n in names),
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
        run_dir / "results" / "final_G.csv",
        ["cell", *names, "seed", "final_G"],
        (
            [cell.key, *(_value_text(labels[n]) for n in names), seed, float(value)]
            for cell, labels in cells
            for seed, value in enumerate(results[cell.key]["final"])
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
    parts.append(SHORT_NAMES.get(str(labels["reward"]), str(labels["reward"])))
    return ", ".join(parts)


def _figures(
    run_dir: Path,
    study: StudySpec,
    cells: Sequence[tuple[Cell, dict[str, Any]]],
    results: Mapping[str, dict[str, Any]],
) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    finals = {cell.key: np.asarray(results[cell.key]["final"]) for cell, _ in cells}
    figures = {
        "final G per cell": plots.final_bars(
            {_short_label(study, labels): finals[cell.key] for cell, labels in cells},
            fig_dir / "final_G.png",
            title=f"{study.name}: final G on the fixed evaluation episodes",
            ylabel="system objective G",
            figsize=(max(5.0, 0.6 * len(finals) + 2.0), 4.0),
        )
    }
    if len(study.grid) == 1:
        ((param, values),) = study.grid.items()
        xs = _sweep_values(values)
        for preset in study.presets if xs is not None else ():
            label = preset or "default"
            table = {
                reward: np.stack(
                    [
                        finals[cell.key]
                        for cell, labels in cells
                        if labels["preset"] == label and labels["reward"] == reward
                    ]
                )
                for reward in study.rewards
            }
            figures[f"final G vs {param}, {label}"] = plots.sweep_plot(
                xs,
                table,
                fig_dir / f"final_G_vs_{param}_{label}.png",
                title=f"{study.name} ({label}): final G vs {param}",
                xlabel=param,
                ylabel="system objective G",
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
) -> str:
    lines = [f"# Study {study.name} ({size or 'as written'})", ""]
    lines.append(provenance_markdown(info))
    grid = ", ".join(f"`{k}` ∈ {v}" for k, v in study.grid.items()) or "none"
    presets = ", ".join(f"`{p or 'default'}`" for p in study.presets)
    lines += [
        "## Setting",
        "",
        *([study.description, ""] if study.description else []),
        f"- environment `{study.env}`, presets {presets}; fixed settings {study.overrides or '{}'}",
        f"- grid (full factorial): {grid}; rewards {', '.join(study.rewards)}",
        f"- {study.algorithm}: {study.seeds} seeds per cell (vmapped, the same seeds in every "
        f"cell), population {study.population} per agent, {study.generations} generations",
        f"- evaluation: each seed's champion team on {study.eval_episodes} fixed evaluation "
        "episodes shared by every cell",
        f"- {len(summary)} cells, backend `{backend}`",
        "",
        "## Final system objective G per cell",
        "",
    ]
    names = ["preset", *study.grid, "reward"]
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
        "- `results/summary.csv` (one row per cell), `results/final_G.csv` (one row per seed); "
        "`results/<cell>.json` — the runner's per-cell results (with the training curves)",
        "- `cells/<cell>/policies/` — each cell's champion teams (`spacemarl eval`, "
        "`spacemarl render`)",
        "",
    ]
    return "\n".join(lines)

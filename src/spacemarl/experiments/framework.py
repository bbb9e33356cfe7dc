"""The one reproduction framework: a reproduction supplies sizes, cells and an analysis.

```python
REPRODUCTION = Reproduction(
    name="rover-rewards",
    title="G, P and D on the rover domain",
    sizes={"smoke": ..., "quick": ..., "medium": ..., "full": ...},
    cells=grid,          # size -> list[Cell]: every training of the run, keys unique
    analyse=analyse,     # (results by cell key, size, run_dir) -> Analysis
)
outcome = run_reproduction(REPRODUCTION, "quick", "runs")
```

:func:`run_reproduction` does everything else, the same way for every reproduction: checks the
size and the backend before anything runs, opens ``<out_root>/<name>/<timestamp>/`` (or
continues ``run_dir``), writes ``config.json`` (settings, cells, provenance), places the cells
on the runner (:func:`spacemarl.runner.run_grid`: in-process, process pool or Ray; each cell's
result written atomically as it ends, finished cells skipped on a rerun), calls the analysis,
and writes ``claims.json`` / ``claims.csv`` and ``report.md`` — provenance first, then the run,
the reproduction's sections, the claims table and the figures. ``docs/reproductions/
framework.md`` describes the contract.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

from spacemarl.analysis.claims import Claim, check_unique, claims_markdown, write_claims
from spacemarl.analysis.provenance import provenance_markdown
from spacemarl.analysis.report import figures_markdown
from spacemarl.experiments.runs import begin_run
from spacemarl.pipeline.spec import RunSpec
from spacemarl.runner import Cell, load_result, run_grid
from spacemarl.storage import check_writable_dir, read_json, to_jsonable, write_text_atomic

S = TypeVar("S")
CONFIG_FORMAT = "spacemarl.reproduction-config/1"
ResultsByKey = Mapping[str, dict[str, Any]]


@dataclass(frozen=True)
class Section:
    """One section of a report: a ``## title`` and its Markdown lines."""

    title: str
    lines: Sequence[str]

    def markdown(self) -> list[str]:
        """``["## title", "", *lines, ""]``."""
        return [f"## {self.title}", "", *self.lines, ""]


@dataclass(frozen=True)
class Analysis:
    """What a reproduction's analysis returns.

    Attributes:
        claims: every claim of the document this size speaks to, measured or
            :meth:`~spacemarl.analysis.claims.Claim.not_run`; statement + labels unique.
        figures: title -> file written under the run folder (PNG, GIF), in report order.
        sections: the reproduction's own report sections (setting, result tables, sweeps), in
            order; the framework adds provenance, the run, the claims table and the figures.
    """

    claims: Sequence[Claim]
    figures: Mapping[str, Path] = field(default_factory=dict)
    sections: Sequence[Section] = ()


@dataclass(frozen=True)
class Reproduction(Generic[S]):
    """A reproduction: a name, its sizes, its cells and its analysis — nothing else.

    Attributes:
        name: ``spacemarl reproduce NAME``; the run folder is ``<out_root>/<name>/…``.
        sizes: size name (``smoke``, ``quick``, ``medium``, ``full``) -> a size value (a frozen
            dataclass of the reproduction's choosing: seeds, budgets, sweep points).
        cells: ``cells(size) -> list[Cell]``: every cell of a run; keys unique, and the same
            size always gives the same cells (that is what makes a rerun skip finished ones).
        analyse: ``analyse(results, size, run_dir) -> Analysis``, with ``results`` every cell's
            result by key. It writes its figures (``run_dir / "figures"`` exists) and any
            result tables (``run_dir / "results"``) and returns claims, figures and sections; it
            trains nothing and runs no cell.
        title: what the report's heading says after the name.
    """

    name: str
    sizes: Mapping[str, S]
    cells: Callable[[S], Sequence[Cell]]
    analyse: Callable[[ResultsByKey, S, Path], Analysis]
    title: str = ""

    def with_size(self, size_name: str, size: S) -> Reproduction[S]:
        """This reproduction with ``size_name`` set to ``size`` (a test's variant of a size)."""
        return dataclasses.replace(self, sizes={**self.sizes, size_name: size})


@dataclass
class ReproductionOutcome:
    """What :func:`run_reproduction` produced.

    Attributes:
        run_dir: the run folder.
        size: the size's name.
        claims: the analysis's claims (also in ``claims.json`` / ``claims.csv``).
        figures: title -> file.
        results: every cell's result by key.
        cells_run: keys of the cells this call ran.
        cells_skipped: keys of the cells finished by an earlier call into the same folder.
        elapsed: wall-clock seconds of the cells this call ran.
        cells_not_run: keys of the size's cells that are unfinished because ``cells=``
            selected others (empty for a whole run).
    """

    run_dir: Path
    size: str
    claims: list[Claim]
    figures: dict[str, Path]
    results: dict[str, dict[str, Any]]
    cells_run: list[str]
    cells_skipped: list[str]
    elapsed: float
    cells_not_run: list[str] = field(default_factory=list)

    @property
    def report(self) -> Path:
        """``report.md`` of the run."""
        return self.run_dir / "report.md"


def size_settings(size: Any) -> Any:
    """A size as JSON (a dataclass's fields, anything else as it is)."""
    if dataclasses.is_dataclass(size) and not isinstance(size, type):
        return to_jsonable(dataclasses.asdict(size))
    return to_jsonable(size)


def run_reproduction(
    reproduction: Reproduction[Any],
    size: str = "quick",
    out_root: str | Path = "runs",
    *,
    run_dir: str | Path | None = None,
    backend: str = "inprocess",
    workers: int | None = None,
    progress: bool = True,
    command: list[str] | None = None,
    cells: Sequence[str] | None = None,
) -> ReproductionOutcome:
    """Run ``reproduction`` at ``size`` and write its report folder.

    Args:
        reproduction: what to run.
        size: one of ``reproduction.sizes``.
        out_root: where ``<name>/<timestamp>/`` is created.
        run_dir: continue this earlier run folder of the same reproduction and size instead
            (its finished cells are loaded, not rerun; report and claims are rewritten).
        backend: ``inprocess``, ``pool`` or ``ray`` (:func:`spacemarl.runner.run_grid`).
        workers: pool / Ray workers (default: the usable cores).
        progress: draw a progress bar over the cells.
        command: the command line for the provenance (default ``sys.argv``).
        cells: run only the cells whose key matches one of these ``fnmatch`` patterns (e.g.
            ``["direct-*-mappo"]``); ``None`` runs every cell. ``config.json`` still lists every
            cell of the size, the analysis gets the finished cells' results only (its claims
            over unfinished cells report them as not run), the report names the cells left out,
            and ``run_dir=`` later runs the rest.

    Returns:
        :class:`ReproductionOutcome`.

    Raises:
        ValueError: an unknown size or backend (before anything runs), a ``run_dir`` that holds
            another reproduction or size, a ``cells`` pattern that matches no cell, an analysis
            whose claims repeat or whose figures are missing, or an analysis that needs a cell
            the ``cells`` selection left out.
    """
    name = reproduction.name
    # everything that can be refused is refused before a folder is made or written
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)):
        raise ValueError(f"{name}: workers = {workers!r} is not allowed; expected an integer ≥ 1")
    if workers is not None and workers < 1:
        raise ValueError(f"{name}: workers = {workers!r} is not allowed; expected an integer ≥ 1")
    if run_dir is not None and not (Path(run_dir) / "config.json").is_file():
        raise FileNotFoundError(
            f"{name}: run_dir {run_dir} holds no config.json; it is not a run folder to continue"
        )
    check_writable_dir(run_dir if run_dir is not None else out_root, f"{name}: output folder")
    if cells is not None and size in reproduction.sizes:  # a bad pattern makes no folder
        select_cells(name, list(reproduction.cells(reproduction.sizes[size])), cells)
    size_value, folder, info = begin_run(
        name,
        reproduction.sizes,
        size,
        out_root,
        run_dir=run_dir,
        command=command,
        backend=backend,
    )
    every_cell = list(reproduction.cells(size_value))
    selected = select_cells(name, every_cell, cells)
    settings = size_settings(size_value)
    config_path = folder / "config.json"
    earlier: list[Any] = []
    if config_path.exists():
        stored = read_json(config_path)
        if (stored.get("name"), stored.get("size"), stored.get("settings")) != (
            name,
            size,
            json.loads(json.dumps(settings)),
        ):
            raise ValueError(
                f"{name}: run_dir {folder} holds a run of {stored.get('name')!r} at size "
                f"{stored.get('size')!r} with other settings; continue it with the same "
                "reproduction and size, or use a fresh folder"
            )
        earlier = [*stored.get("earlier_provenance", []), stored.get("provenance")]
    config = {
        "format": CONFIG_FORMAT,
        "name": name,
        "size": size,
        "settings": settings,
        "backend": backend,
        "workers": workers,
        "cells": [cell.to_json() for cell in every_cell],
        "provenance": info,
        "earlier_provenance": earlier,
    }
    write_text_atomic(config_path, json.dumps(config, indent=2))

    skipped = [cell.key for cell in every_cell if load_result(folder, cell) is not None]
    finished_before = set(skipped)
    # a selection runs its cells; whatever an earlier call finished is loaded all the same
    to_place = [c for c in every_cell if c.key in selected or c.key in finished_before]
    placed = {c.key for c in to_place}
    not_run = [c.key for c in every_cell if c.key not in placed]
    started = time.perf_counter()
    results = run_grid(to_place, folder, backend=backend, workers=workers, progress=progress)
    elapsed = time.perf_counter() - started
    ran = [cell.key for cell in to_place if cell.key not in finished_before]

    (folder / "figures").mkdir(parents=True, exist_ok=True)
    try:
        analysis = reproduction.analyse(results, size_value, folder)
    except KeyError as missing:
        if not not_run:
            raise
        raise ValueError(
            f"{name}: the analysis needs cell {missing} that this call did not run (the cells "
            f"selection left out {len(not_run)} cell(s)); its results are kept: run the rest "
            f"with --resume {folder}"
        ) from missing
    claims = list(analysis.claims)
    if not all(isinstance(c, Claim) for c in claims):
        raise ValueError(f"{name}: the analysis must return Claim objects")
    check_unique(claims)
    figures = {title: Path(path) for title, path in analysis.figures.items()}
    for title, path in figures.items():
        if not path.is_file() or not path.resolve().is_relative_to(folder.resolve()):
            raise ValueError(f"{name}: figure {title!r} ({path}) is not a file in {folder}")
    write_claims(folder, claims)
    run = RunFacts(backend, len(every_cell), ran, skipped, elapsed, bool(earlier), not_run)
    report = report_markdown(reproduction, size, info, run, analysis, folder)
    write_text_atomic(folder / "report.md", report)
    return ReproductionOutcome(
        folder, size, claims, figures, results, ran, skipped, elapsed, not_run
    )


def select_cells(name: str, cells: Sequence[Cell], patterns: Sequence[str] | None) -> set[str]:
    """The keys of ``cells`` that match one of ``patterns`` (``fnmatch``; all when ``None``).

    Raises:
        ValueError: an empty selection list, a pattern that is not a non-empty string, or one
            that matches no cell (the message lists the keys).
    """
    keys = [cell.key for cell in cells]
    if patterns is None:
        return set(keys)
    if isinstance(patterns, str) or not patterns:
        raise ValueError(
            f"{name}: cells = {patterns!r} is not allowed; expected a non-empty list of key "
            "patterns"
        )
    chosen: set[str] = set()
    for pattern in patterns:
        if not isinstance(pattern, str) or not pattern:
            raise ValueError(
                f"{name}: cells pattern {pattern!r} is not allowed; expected a non-empty string"
            )
        matched = fnmatch.filter(keys, pattern)
        if not matched:
            raise ValueError(
                f"{name}: cells pattern {pattern!r} matches none of this size's cells: "
                f"{', '.join(keys)}"
            )
        chosen.update(matched)
    return chosen


@dataclass(frozen=True)
class RunFacts:
    """How the cells of one call were placed and how long they took (for the report)."""

    backend: str
    n_cells: int
    ran: Sequence[str]
    skipped: Sequence[str]
    elapsed: float
    continued: bool
    not_run: Sequence[str] = ()


def report_markdown(
    reproduction: Reproduction[Any],
    size: str,
    info: Mapping[str, Any],
    run: RunFacts,
    analysis: Analysis,
    run_dir: Path,
) -> str:
    """``report.md``: heading, provenance, the run, the sections, the claims, the figures."""
    title = f" — {reproduction.title}" if reproduction.title else ""
    lines = [f"# {reproduction.name}{title} ({size})", "", provenance_markdown(dict(info))]
    lines += [
        "## Run",
        "",
        f"- size `{size}`; {run.n_cells} cells on backend `{run.backend}`: {len(run.ran)} run "
        f"now in {run.elapsed:.1f} s, {len(run.skipped)} finished earlier and loaded",
    ]
    if run.not_run:
        lines.append(
            f"- **{len(run.not_run)} cells not run** (this call selected cells by pattern; "
            f"continue the folder with `--resume` to run them): {', '.join(run.not_run)}"
        )
    if run.continued:
        lines.append(
            "- this folder continues an earlier call: its provenance is in `config.json` "
            "(`earlier_provenance`)"
        )
    lines.append("")
    for section in analysis.sections:
        lines += section.markdown()
    lines += [
        "## Claims: the document reports / we measured",
        "",
        *claims_markdown(list(analysis.claims)),
        "",
        "Every rule is fixed in code before the run (`spacemarl.analysis.claims.Rule`); an "
        "interval is a percentile bootstrap over seeds, the independent unit. A *sanity check* "
        "holds by construction and is no evidence for the document; *uninformative* means the "
        "numbers cannot speak to the claim (the note says why); *asserted* claims are the ones "
        "the reproduction's claim test asserts at the quick size.",
        "",
    ]
    if analysis.figures:
        lines += ["## Figures", "", *figures_markdown(dict(analysis.figures), run_dir)]
    lines += [
        "## Files",
        "",
        "- `config.json` — the size's settings, every cell and the provenance",
        "- `claims.json`, `claims.csv` — the claims table",
        "- `results/<cell>.json` — every cell's result (a rerun into this folder skips them)",
        "- `cells/<cell>/` — every cell's artefacts (trained policies: `spacemarl eval`, "
        "`spacemarl render`)",
        "- `figures/` — the figures above",
        "",
    ]
    return "\n".join(lines)


def learned_spec(
    env_id: str,
    algo: str,
    preset: str,
    overrides: Mapping[str, Any],
    config: Mapping[str, Any],
    *,
    seeds: int,
    updates: int,
    points: int,
    eval_episodes: int,
    eval_seed: int,
    chunks: int = 10,
) -> RunSpec:
    """A learned cell's :class:`~spacemarl.pipeline.spec.RunSpec` as every reproduction builds it.

    ``seeds`` vmapped seeds from training seed 0, ``updates`` in ``chunks`` compiled calls
    (at least one update each), a curve point every ``updates // points`` updates, and the
    greedy evaluation on ``eval_episodes`` episodes from ``eval_seed`` (the same keys for every
    cell of the reproduction).
    """
    return RunSpec(
        env_id=env_id,
        algo=algo,
        preset=preset,
        overrides=dict(overrides),
        config=dict(config),
        seeds=seeds,
        updates=updates,
        chunk=max(1, updates // chunks),
        log_every=max(1, updates // points),
        seed=0,
        eval_episodes=eval_episodes,
        eval_seed=eval_seed,
    )

"""A static HTML results site: ``spacemarl report runs/ --out site/``.

Reads every run folder under a root — training runs (``spec.json`` + ``metrics.json``) and
reproduction / study folders (``config.json``, ``claims.json``, ``report.md``, ``figures/``,
``cells/``) — and writes plain HTML with inline CSS and no scripts (opens from the file system,
no server):

* ``index.html``: every reproduction (its claims' verdicts) and every training run (env,
  preset, learner, seeds, updates, greedy evaluation);
* ``<slug>/index.html`` per reproduction: provenance (``config.json``: size, settings, backend,
  cells), the claims table, its ``report.md`` rendered (with markdown-it, already a dependency of
  the lock; as preformatted text without it), and every figure and GIF of the folder, copied
  beside the page;
* ``<slug>/index.html`` per training run: provenance (``spec.json``), the greedy evaluation, a
  learning-curve figure of the episode return per seed (drawn here) and the folder's GIFs.

A slug is the folder's path under the root with ``/`` as ``--``.
"""

from __future__ import annotations

import html
import json
import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.analysis.claims import VERDICTS
from spacemarl.storage import read_json, write_text_atomic

IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".gif", ".jpg", ".jpeg", ".svg")
CSS = """
body{font-family:system-ui,sans-serif;margin:2rem auto;max-width:70rem;padding:0 1rem;
color:#222}
h1,h2{border-bottom:1px solid #ddd;padding-bottom:.2rem}
table{border-collapse:collapse;margin:1rem 0;font-size:.9rem}
th,td{border:1px solid #ccc;padding:.25rem .5rem;text-align:left;vertical-align:top}
th{background:#f3f3f3}
.holds{color:#1a7f37;font-weight:600}.does-not-hold{color:#b42318;font-weight:600}
.uninformative,.not-run{color:#9a6700;font-weight:600}
img{max-width:100%;border:1px solid #eee;margin:.5rem 0}
pre{background:#f6f8fa;padding:.75rem;overflow:auto;font-size:.85rem}
nav{margin-bottom:1rem}
"""


@dataclass
class Page:
    """One page of the site: where its folder was and what it links to."""

    kind: str  # "reproduction" or "run"
    source: Path
    slug: str
    title: str
    summary: dict[str, str] = field(default_factory=dict)


def _slug(folder: Path, root: Path) -> str:
    rel = folder.relative_to(root).as_posix()
    return rel.replace("/", "--") if rel != "." else "root"


def _is_run(folder: Path) -> bool:
    return (folder / "spec.json").is_file() and (folder / "metrics.json").is_file()


def _is_reproduction(folder: Path) -> bool:
    return (folder / "config.json").is_file() and (
        (folder / "claims.json").is_file() or (folder / "report.md").is_file()
    )


def discover(root: str | Path) -> tuple[list[Path], list[Path]]:
    """``(reproductions, runs)`` under ``root`` (sorted); a reproduction's own cells are part
    of its page, not runs of their own.

    Raises:
        FileNotFoundError: ``root`` is not a folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root} is not a folder of runs")
    reproductions = sorted(
        p.parent for p in root.rglob("config.json") if _is_reproduction(p.parent)
    )
    inside = tuple(reproductions)
    runs = sorted(
        p.parent
        for p in root.rglob("spec.json")
        if _is_run(p.parent) and not any(r in p.parents for r in inside)
    )
    return reproductions, runs


def _e(value: Any) -> str:
    return html.escape(str(value))


def _page(title: str, body: str, home: str | None) -> str:
    nav = f'<nav><a href="{home}">← all results</a></nav>' if home else ""
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<link rel="icon" href="data:,">'
        f"<title>{_e(title)}</title><style>{CSS}</style></head>\n<body>{nav}"
        f"<h1>{_e(title)}</h1>\n{body}\n</body></html>\n"
    )


def _table(headers: Iterable[str], rows: Iterable[Iterable[str]]) -> str:
    """An HTML table; cells are already HTML."""
    head = "".join(f"<th>{_e(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict | list):
        return f"<code>{_e(json.dumps(value))}</code>"
    return _e(value)


def _markdown(text: str) -> str:
    try:
        from markdown_it import MarkdownIt
    except ImportError:
        return f"<pre>{_e(text)}</pre>"
    return str(MarkdownIt("commonmark", {"html": False}).enable("table").render(text))


def _copy_images(source: Path, dest: Path) -> list[str]:
    """Copy every image under ``source`` (figures, GIFs; not under ``cells/``) to ``dest``,
    keeping relative paths so the report's links resolve; returns those paths."""
    copied: list[str] = []
    for path in sorted(source.rglob("*")):
        rel = path.relative_to(source)
        if path.suffix.lower() not in IMAGE_SUFFIXES or not path.is_file():
            continue
        if rel.parts and rel.parts[0] in ("cells", "export"):
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
        copied.append(rel.as_posix())
    return copied


def _verdict(verdict: str) -> str:
    """A claim's verdict (analysis.claims: holds, does not hold, uninformative, not run)."""
    cls = verdict.replace(" ", "-") if verdict in VERDICTS else ""
    return f'<span class="{cls}">{_e(verdict)}</span>'


def _claims_table(claims: list[dict[str, Any]]) -> str:
    rows = []
    for c in claims:
        ci = (
            f"[{c['ci_low']:.4g}, {c['ci_high']:.4g}]"
            if isinstance(c.get("ci_low"), float) and isinstance(c.get("ci_high"), float)
            else ""
        )
        rows.append(
            [
                _e(c.get("statement", "")),
                _e(c.get("document", "")),
                _fmt(c.get("estimate", "")),
                _e(ci),
                _e(c.get("n_seeds", "")),
                _verdict(str(c.get("verdict", ""))),
                _e("yes" if c.get("asserted") else "no"),
            ]
        )
    headers = ("claim", "source", "estimate", "95 % CI", "seeds", "verdict", "asserted")
    return _table(headers, rows)


def reproduction_page(folder: Path, out: Path, slug: str) -> Page:
    """Write ``out/<slug>/index.html`` for a reproduction folder; returns its index entry."""
    dest = out / slug
    dest.mkdir(parents=True, exist_ok=True)
    config = read_json(folder / "config.json")
    claims = (
        read_json(folder / "claims.json").get("claims", [])
        if (folder / "claims.json").is_file()
        else []
    )
    name = str(config.get("name", folder.name))
    title = f"{name} ({config.get('size', '?')}) — {folder.name}"
    provenance = [
        ["folder", _e(folder)],
        ["reproduction", _e(name)],
        ["size", _e(config.get("size", ""))],
        ["settings", _fmt(config.get("settings", {}))],
        ["backend", _e(config.get("backend", ""))],
        ["cells", _e(", ".join(str(c.get("key", "")) for c in config.get("cells", [])))],
    ]
    body = ["<h2>Provenance</h2>", _table(("field", "value"), provenance)]
    if claims:
        body += ["<h2>Claims</h2>", _claims_table(claims)]
    images = _copy_images(folder, dest)
    if (folder / "report.md").is_file():
        body += ["<h2>Report</h2>", _markdown((folder / "report.md").read_text())]
    if images:
        body.append("<h2>Figures</h2>")
        body += [
            f'<figure><img src="{_e(p)}" alt="{_e(p)}"><figcaption>{_e(p)}</figcaption></figure>'
            for p in images
        ]
    write_text_atomic(dest / "index.html", _page(title, "\n".join(body), "../index.html"))
    verdicts = [str(c.get("verdict", "")) for c in claims]
    summary = {
        "size": _e(config.get("size", "")),
        "claims": ", ".join(_verdict(v) for v in verdicts) or "—",
    }
    return Page("reproduction", folder, slug, title, summary)


def _curve_figure(metrics: dict[str, Any], path: Path) -> bool:
    """Draw the episode-return curve per seed to ``path``; False where there is none."""
    curves = metrics.get("curves", {})
    returns = np.asarray(curves.get("episodes", {}).get("returns", []), dtype=np.float64)
    updates = np.asarray(curves.get("updates", []), dtype=np.float64)
    if returns.ndim != 2 or returns.shape[1] != updates.size or updates.size == 0:
        return False
    from spacemarl.style import new_figure, save_figure

    fig, ax = new_figure()
    for s, row in enumerate(returns):
        ax.plot(updates, row, label=f"seed {s}", lw=1.2)
    ax.set_xlabel("update")
    ax.set_ylabel("episode return (mean over agents)")
    if returns.shape[0] <= 8:
        ax.legend(fontsize=7)
    save_figure(fig, path)
    return True


def run_page(folder: Path, out: Path, slug: str) -> Page:
    """Write ``out/<slug>/index.html`` for a training run; returns its index entry."""
    dest = out / slug
    dest.mkdir(parents=True, exist_ok=True)
    spec = read_json(folder / "spec.json")
    metrics = read_json(folder / "metrics.json")
    title = f"{spec.get('algo', '?')} on {spec.get('env_id', '?')} — {folder.name}"
    fields = ["env_id", "preset", "algo", "seeds", "updates", "chunk", "log_every", "seed"]
    fields += ["eval_episodes", "eval_seed", "overrides", "config"]
    provenance = [["folder", _e(folder)]] + [[_e(k), _fmt(spec.get(k))] for k in fields]
    provenance.append(["updates done", _e(metrics.get("done", ""))])
    body = ["<h2>Provenance</h2>", _table(("field", "value"), provenance)]
    summary = {"env": _e(spec.get("env_id", "")), "preset": _e(spec.get("preset") or "default")}
    summary.update({"learner": _e(spec.get("algo", "")), "seeds": _e(spec.get("seeds", ""))})
    summary["evaluation"] = "—"
    if (folder / "evaluation.json").is_file():
        greedy = read_json(folder / "evaluation.json").get("greedy", {})
        rows = []
        for name in ("return", "length"):
            if name in greedy:
                rows.append([_e(name), _e(", ".join(f"{v:.4g}" for v in greedy[name]))])
        for name, values in greedy.get("info", {}).items():
            rows.append([_e(name), _e(", ".join(f"{v:.4g}" for v in values))])
        body += ["<h2>Greedy evaluation (per seed)</h2>", _table(("metric", "per seed"), rows)]
        if "return" in greedy:
            summary["evaluation"] = f"return {np.mean(greedy['return']):.4g}"
    if _curve_figure(metrics, dest / "learning_curve.png"):
        body += ["<h2>Learning curve</h2>", '<img src="learning_curve.png" alt="learning curve">']
    gifs = _copy_images(folder, dest)
    gifs = [g for g in gifs if g != "learning_curve.png"]
    if gifs:
        body.append("<h2>Figures and episodes</h2>")
        body += [f'<img src="{_e(p)}" alt="{_e(p)}">' for p in gifs]
    write_text_atomic(dest / "index.html", _page(title, "\n".join(body), "../index.html"))
    return Page("run", folder, slug, title, summary)


def build_site(root: str | Path, out: str | Path) -> list[Path]:
    """Write the site of every run under ``root`` into ``out``; returns the pages written
    (the index first).

    Raises:
        FileNotFoundError: ``root`` is not a folder.
    """
    root, out = Path(root), Path(out)
    reproductions, runs = discover(root)
    out.mkdir(parents=True, exist_ok=True)
    pages = [reproduction_page(f, out, _slug(f, root)) for f in reproductions]
    pages += [run_page(f, out, _slug(f, root)) for f in runs]
    body = [
        f"<p>{len(reproductions)} reproductions and {len(runs)} training runs under "
        f"<code>{_e(root)}</code>.</p>"
    ]
    repro_rows = [
        [
            f'<a href="{_e(p.slug)}/index.html">{_e(p.title)}</a>',
            p.summary["size"],
            p.summary["claims"],
        ]
        for p in pages
        if p.kind == "reproduction"
    ]
    if repro_rows:
        body += ["<h2>Reproductions</h2>", _table(("reproduction", "size", "claims"), repro_rows)]
    run_rows = [
        [
            f'<a href="{_e(p.slug)}/index.html">{_e(p.title)}</a>',
            p.summary["env"],
            p.summary["preset"],
            p.summary["learner"],
            p.summary["seeds"],
            p.summary["evaluation"],
        ]
        for p in pages
        if p.kind == "run"
    ]
    if run_rows:
        headers = ("run", "environment", "preset", "learner", "seeds", "greedy evaluation")
        body += ["<h2>Training runs</h2>", _table(headers, run_rows)]
    index = out / "index.html"
    write_text_atomic(index, _page("spacemarl results", "\n".join(body), None))
    return [index] + [out / p.slug / "index.html" for p in pages]


def add_report_command(sub: Any) -> None:
    """Add ``spacemarl report RUNS --out SITE`` to the command's subparsers."""
    parser = sub.add_parser("report", help="write a static HTML site of every run under a folder")
    parser.add_argument("runs", help="the folder of runs (e.g. runs/)")
    parser.add_argument("--out", default="site", help="output folder (default: site)")
    parser.set_defaults(func=_cmd_report)


def _cmd_report(args: Any) -> int:
    pages = build_site(args.runs, args.out)
    print(f"wrote {len(pages)} pages; open {pages[0]}")
    return 0

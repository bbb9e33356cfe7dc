"""``spacemarl report``: the static site, checked in headless Chromium (Debian's package,
installed by the set-up where missing): every page loads with no console errors and every
image resolves; the checker itself catches a broken image."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from site_browser import Browser, ensure_chromium

from spacemarl.cli.main import main
from spacemarl.site import build_site, discover


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    binary = ensure_chromium()
    if binary is None:
        pytest.skip("no chromium and no apt-get (as root) to install Debian's chromium package")
    chromium = Browser(binary)
    yield chromium
    chromium.close()


def make_runs(root: Path) -> None:
    """A reproduction folder and a training run, in spacemarl's formats (small, by hand)."""
    repro = root / "rover-coupling" / "20261216-160559"
    (repro / "figures").mkdir(parents=True)
    config: dict[str, Any] = {"format": "spacemarl.reproduction-config/1", "name": "rover-coupling"}
    config.update({"size": "quick", "settings": {"seeds": 2}, "backend": "inprocess"})
    config["cells"] = [{"key": "coupled-global"}, {"key": "coupled-dpp"}]
    (repro / "config.json").write_text(json.dumps(config))
    claim: dict[str, Any] = {"statement": "D++ > D", "document": "IROS 2016", "estimate": 0.86}
    claim.update({"ci_low": 0.63, "ci_high": 1.08, "n_seeds": 2, "verdict": "holds"})
    failing = {**claim, "statement": "D++ converges faster", "verdict": "does not hold"}
    claims = {"format": "spacemarl.claims/1", "claims": [claim, {**failing, "asserted": False}]}
    (repro / "claims.json").write_text(json.dumps(claims))
    (repro / "report.md").write_text(
        "# rover-coupling\n\n| cell | G |\n|---|---|\n| global | 0.4 |\n\n"
        "![learning curves](figures/learning_curves.png)\n"
    )
    rgb = np.zeros((20, 30, 3), np.uint8)
    rgb[:, :15] = (200, 30, 30)
    Image.fromarray(rgb).save(repro / "figures" / "learning_curves.png")
    frames = [Image.fromarray(np.full((16, 16, 3), v, np.uint8)) for v in (0, 128, 255)]
    frames[0].save(repro / "episode.gif", save_all=True, append_images=frames[1:])
    cell = repro / "cells" / "coupled-global"  # part of the reproduction, not a run page
    cell.mkdir(parents=True)
    (cell / "spec.json").write_text(json.dumps({"env_id": "rover-v0", "algo": "ccea"}))
    (cell / "metrics.json").write_text(json.dumps({"format": "spacemarl.metrics/1"}))

    run = root / "train" / "20261216-184202"
    run.mkdir(parents=True)
    spec: dict[str, Any] = {
        "format": "spacemarl.run-spec/1",
        "env_id": "corridor-v0",
        "algo": "a2c",
    }
    spec.update({"preset": None, "overrides": {}, "config": {"learning_rate": 3e-4}, "seeds": 2})
    (run / "spec.json").write_text(json.dumps({**spec, "updates": 3}))
    curves: dict[str, Any] = {"log_every": 1, "updates": [1, 2, 3]}
    curves["episodes"] = {"returns": [[0.1, 0.4, 0.7], [0.2, 0.5, 0.6]]}
    metrics = {"format": "spacemarl.metrics/1", "done": 3, "updates": 3, "curves": curves}
    (run / "metrics.json").write_text(json.dumps(metrics))
    greedy = {"return": [0.7, 0.6], "length": [3.0, 3.0], "info": {"at_goal": [1.0, 1.0]}}
    (run / "evaluation.json").write_text(json.dumps({"policy": "a2c", "greedy": greedy}))


def test_discover(tmp_path: Path) -> None:
    make_runs(tmp_path / "runs")
    reproductions, runs = discover(tmp_path / "runs")
    assert [p.name for p in reproductions] == ["20261216-160559"]
    assert [p.name for p in runs] == ["20261216-184202"]  # the cell belongs to its reproduction
    with pytest.raises(FileNotFoundError, match="not a folder of runs"):
        discover(tmp_path / "nowhere")


def test_site_pages_and_content(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_runs(tmp_path / "runs")
    assert main(["report", str(tmp_path / "runs"), "--out", str(tmp_path / "site")]) == 0
    assert "wrote 3 pages" in capsys.readouterr().out
    site = tmp_path / "site"
    index = (site / "index.html").read_text()
    assert "1 reproductions and 1 training runs" in index
    assert 'href="rover-coupling--20261216-160559/index.html"' in index
    assert 'href="train--20261216-184202/index.html"' in index
    repro = (site / "rover-coupling--20261216-160559" / "index.html").read_text()
    assert '<span class="holds">holds</span>' in repro
    assert '<span class="does-not-hold">does not hold</span>' in repro
    assert "<table>" in repro and "<td>global</td>" in repro  # report.md's table rendered
    assert (site / "rover-coupling--20261216-160559" / "figures" / "learning_curves.png").is_file()
    assert 'src="episode.gif"' in repro
    run = (site / "train--20261216-184202" / "index.html").read_text()
    assert "0.7, 0.6" in run and 'src="learning_curve.png"' in run
    assert "<script" not in index + repro + run


def test_every_page_loads_cleanly_in_chromium(tmp_path: Path, browser: Browser) -> None:
    make_runs(tmp_path / "runs")
    pages = build_site(tmp_path / "runs", tmp_path / "site")
    assert len(pages) == 3
    for page in pages:
        report = browser.visit(page.resolve().as_uri())
        assert report == {"console_errors": [], "broken_images": []}, page


def test_the_browser_check_sees_a_broken_image(tmp_path: Path, browser: Browser) -> None:
    page = tmp_path / "broken.html"
    page.write_text('<!DOCTYPE html><html><body><img src="missing.png"></body></html>')
    report = browser.visit(page.resolve().as_uri())
    assert report["broken_images"] == ["missing.png"]
    assert any("missing.png" in e for e in report["console_errors"])

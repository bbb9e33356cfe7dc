"""The spacemarl command: options from config fields, errors, and each subcommand's output."""

from __future__ import annotations

from pathlib import Path

import pytest
from PIL import Image

from spacemarl.cli.main import build_parser, main


def test_help_shows_each_field_doc_and_default(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = capsys.readouterr().out
    assert "--population-size" in text and "networks per agent sub-population" in text
    assert "default: 50" in text and "--mutation-prob" in text and "--reward" in text


def test_envs_lists_rover(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    assert "rover-v0" in out and "paper-fig4" in out


def test_bad_option_value_names_the_field(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--mutation-prob", "2", "--generations", "1"]) == 2
    assert "mutation_prob" in capsys.readouterr().err


def test_train_eval_render_round_trip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "train"
    args = [
        "train",
        "--seeds",
        "2",
        "--generations",
        "2",
        "--chunk",
        "2",
        "--population-size",
        "4",
        "--eval-episodes",
        "2",
        "--out",
        str(out),
        "--no-progress",
        "--reward",
        "global",
    ]
    assert main(args) == 0
    run_dir = next(out.iterdir())
    assert (run_dir / "policies" / "global.msgpack").exists()
    capsys.readouterr()
    assert main(["eval", str(run_dir)]) == 0
    assert "global" in capsys.readouterr().out
    gif = tmp_path / "best.gif"
    assert main(["render", str(run_dir), "--out", str(gif)]) == 0
    with Image.open(gif) as image:
        assert image.n_frames > 1


def test_render_env_with_heuristic(tmp_path: Path) -> None:
    gif = tmp_path / "h.gif"
    assert (
        main(
            [
                "render",
                "rover-v0",
                "--preset",
                "coupled",
                "--policy",
                "heuristic",
                "--out",
                str(gif),
            ]
        )
        == 0
    )
    with Image.open(gif) as image:
        assert image.n_frames == 31


def test_eval_on_a_folder_without_policies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["eval", str(tmp_path)]) == 2
    assert "no policies" in capsys.readouterr().err


def test_set_passes_environment_settings_and_rejects_unknown_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = [
        "train",
        "--seeds",
        "1",
        "--generations",
        "1",
        "--chunk",
        "1",
        "--population-size",
        "2",
        "--eval-episodes",
        "1",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert main([*base, "--set", "no_such_setting=3"]) == 2
    assert "no_such_setting" in capsys.readouterr().err
    assert main([*base, "--set", "communication_radius"]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err
    assert main([*base, "--set", "observation_radius=-1"]) == 2
    err = capsys.readouterr().err
    assert "observation_radius" in err and "-1" in err


def test_reproduce_rejects_an_unknown_backend_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["reproduce", "rover-rewards", "--size", "smoke", "--out", str(tmp_path)]
    assert main([*args, "--backend", "threads"]) == 2
    assert "backend = 'threads'" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())

"""The spacemarl command: options from config fields, errors, and every learner through
``train --algo NAME`` / ``eval RUN`` / ``render RUN`` (train, stop, resume, evaluate, render)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import pytest
from PIL import Image

from spacemarl.cli.main import build_parser, main
from spacemarl.pipeline import CHECKPOINT, RunSpec, load_policies, read_spec
from spacemarl.storage import read_json

# the evolution learners need the system objective: two rovers, five steps on paper-fig4
ROVER = ["--env", "rover-v0", "--preset", "paper-fig4", "--set", "n_rovers=2"]
ROVER += ["--set", "max_steps=5", "--reward", "global"]
CORRIDOR = ["--env", "corridor-v0", "--preset", "team"]
LEARNERS: dict[str, list[str]] = {
    "a2c": [*CORRIDOR, "--num-envs", "2", "--trunk-sizes", "8", "--trunk-activations", "tanh"],
    "dqn": [
        *CORRIDOR,
        *("--num-envs", "2", "--batch-size", "8", "--learning-starts", "4"),
        *("--buffer-capacity", "32", "--total-updates", "4", "--hidden-sizes", "8"),
    ],
    "ccea": [*ROVER, "--population-size", "3", "--ccea-eval-episodes", "2"],
    "annealing": [*ROVER, "--proposals", "2", "--annealing-eval-episodes", "2"],
    "neuroevolution": [*ROVER, "--population-size", "3", "--neuroevolution-eval-episodes", "2"],
}
RUN = ["--seeds", "2", "--updates", "4", "--chunk", "2", "--eval-episodes", "2", "--no-progress"]


def _run_dir(out: Path) -> Path:
    (run_dir,) = out.iterdir()
    return run_dir


def _policy_leaves(run_dir: Path, name: str) -> list[np.ndarray]:
    loaded = load_policies(run_dir / "policies" / f"{name}.json")
    return [np.asarray(leaf) for leaf in jax.tree_util.tree_leaves(loaded.policies)]


@pytest.mark.parametrize("algo", sorted(LEARNERS))
def test_every_learner_trains_resumes_evaluates_and_renders(
    algo: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["train", "--algo", algo, *LEARNERS[algo], *RUN]
    # one chunk, then the rest from the checkpoint
    assert main([*args, "--out", str(tmp_path / "split"), "--max-chunks", "1"]) == 0
    run_dir = _run_dir(tmp_path / "split")
    assert "stopped after 2 of 4 updates" in capsys.readouterr().out
    assert (run_dir / CHECKPOINT).exists() and not (run_dir / "policies").exists()
    spec = read_spec(run_dir)
    assert isinstance(spec, RunSpec) and spec.algo == algo and spec.updates == 4
    assert main(["train", "--resume", str(run_dir), "--no-progress"]) == 0
    assert read_json(run_dir / "metrics.json")["done"] == 4
    # the same run without a stop: bit-identical policies and curves
    assert main([*args, "--out", str(tmp_path / "whole")]) == 0
    whole = _run_dir(tmp_path / "whole")
    for a, b in zip(_policy_leaves(run_dir, algo), _policy_leaves(whole, algo), strict=True):
        np.testing.assert_array_equal(a, b)
    assert read_json(run_dir / "metrics.json") == read_json(whole / "metrics.json")

    evaluation = read_json(run_dir / "evaluation.json")
    assert evaluation["policy"] == algo and len(evaluation["greedy"]["return"]) == 2
    capsys.readouterr()
    assert main(["eval", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert f"{algo} ({algo} on {spec.env_id}" in out and "greedy, 2 evaluation episodes" in out
    returns = np.round(evaluation["greedy"]["return"], 3).tolist()
    assert f"return               per seed {returns}" in out

    gif = tmp_path / f"{algo}.gif"
    assert main(["render", str(run_dir), "--out", str(gif)]) == 0
    best = int(
        np.argmax(evaluation["greedy"]["info"].get("objective", evaluation["greedy"]["return"]))
    )
    with Image.open(gif) as image:
        # the reset and every step of the evaluation episode
        assert image.n_frames == evaluation["greedy"]["length"][best] + 1


def test_help_shows_the_chosen_learners_fields(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = capsys.readouterr().out
    assert "--population-size" in text and "networks per agent sub-population" in text
    assert "default: 50" in text and "--mutation-prob" in text and "--reward" in text
    assert "--ccea-eval-episodes" in text and "--eval-episodes" in text
    with pytest.raises(SystemExit):
        main(["train", "--algo", "a2c", "--help"])
    text = capsys.readouterr().out
    assert "a2c (A2CConfig)" in text and "--rollout-length" in text and "default: 1024,512" in text
    assert "--population-size" not in text


def test_an_unknown_learner_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--algo", "ppo9"]) == 2
    err = capsys.readouterr().err
    assert "'ppo9' is not a registered learner" in err and "a2c" in err


def test_envs_lists_environments_and_their_hooks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    assert "rover-v0" in out and "paper-fig4" in out and "registers heuristic and renderer" in out
    assert "corridor-v0" in out


def test_bad_option_values_name_the_field(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--mutation-prob", "2", "--updates", "1"]) == 2
    assert "mutation_prob" in capsys.readouterr().err
    assert main(["train", "--algo", "a2c", "--env", "corridor-v0", "--gamma", "3"]) == 2
    assert "A2CConfig.gamma = 3.0 is out of range" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--algo", "a2c", "--trunk-sizes", "8,x"])
    assert "--trunk-sizes" in capsys.readouterr().err


def test_environment_settings_belong_to_the_chosen_environment(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["train", "--seeds", "1", "--updates", "1", "--chunk", "1", "--eval-episodes", "1"]
    base += ["--population-size", "2", "--out", str(tmp_path), "--no-progress"]
    assert main([*base, "--set", "no_such_setting=3"]) == 2
    assert "no_such_setting" in capsys.readouterr().err
    assert main([*base, "--set", "communication_radius"]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err
    assert main([*base, "--set", "observation_radius=-1"]) == 2
    err = capsys.readouterr().err
    assert "observation_radius" in err and "-1" in err
    # EOS has rewards of its own: the rover's are refused by EOS, its own accepted
    eos = ["train", "--algo", "a2c", "--env", "eos-v0", "--preset", "single"]
    eos += ["--set", "max_steps=12", "--num-envs", "2", "--trunk-sizes", "8"]
    eos += ["--trunk-activations", "tanh", "--seeds", "1"]
    eos += ["--updates", "1", "--chunk", "1", "--eval-episodes", "1", "--no-progress"]
    assert main([*eos, "--reward", "difference", "--out", str(tmp_path / "bad")]) == 2
    assert "EOSEnv.reward = 'difference' is not allowed" in capsys.readouterr().err
    assert main([*eos, "--reward", "r2", "--out", str(tmp_path / "r2")]) == 0
    assert "captured_total" in capsys.readouterr().out
    assert read_spec(_run_dir(tmp_path / "r2")).overrides == {"max_steps": 12, "reward": "r2"}


def test_resume_refuses_other_options_and_finished_folders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["train", "--algo", "a2c", *LEARNERS["a2c"], *RUN, "--out", str(tmp_path)]
    assert main([*args, "--max-chunks", "1"]) == 0
    run_dir = _run_dir(tmp_path)
    capsys.readouterr()
    assert main(["train", "--resume", str(run_dir), "--seeds", "3", "--no-progress"]) == 2
    assert "belongs to another training spec" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path / "nothing"), "--no-progress"]) == 2
    assert "no spec.json" in capsys.readouterr().err


def test_render_env_with_heuristic_and_random(tmp_path: Path) -> None:
    gif = tmp_path / "h.gif"
    args = ["render", "rover-v0", "--preset", "coupled", "--policy", "heuristic"]
    assert main([*args, "--out", str(gif)]) == 0
    with Image.open(gif) as image:
        assert image.n_frames == 31  # the reset and 30 steps
    # a toy environment without a renderer: the state view; it ends when both agents arrive
    random_gif = tmp_path / "r.gif"
    args = ["render", "corridor-v0", "--policy", "random", "--set", "max_steps=6"]
    assert main([*args, "--out", str(random_gif), "--steps", "3"]) == 0
    with Image.open(random_gif) as image:
        assert image.n_frames == 4


def test_render_errors_name_what_is_missing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["render", "corridor-v0", "--policy", "heuristic"]) == 2
    assert "corridor-v0 registers no heuristic" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "nowhere")]) == 2
    assert "neither a run folder nor a registered environment id" in capsys.readouterr().err
    assert main(["render", "rover-v0", "--policy", "greedy"]) == 2
    assert "policy 'greedy' is not allowed" in capsys.readouterr().err


def test_eval_on_a_folder_without_policies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["eval", str(tmp_path)]) == 2
    assert "no policies" in capsys.readouterr().err
    (tmp_path / "policies").mkdir()
    (tmp_path / "policies" / "x.json").write_text(json.dumps({"name": "x"}))
    assert main(["eval", str(tmp_path), "--policy", "y"]) == 2
    assert "no policy named 'y'" in capsys.readouterr().err


def test_reproduce_rejects_an_unknown_backend_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["reproduce", "rover-rewards", "--size", "smoke", "--out", str(tmp_path)]
    assert main([*args, "--backend", "threads"]) == 2
    assert "backend = 'threads'" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


# -- issue 16 cases 5 and 9, issue 14: clear errors before anything compiles -------------------
def _error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    return err


def test_output_folders_are_checked_before_anything_compiles(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    err = _error(capsys, ["train", "--algo", "a2c", *LEARNERS["a2c"], *RUN, "--out", str(afile)])
    assert f"--out {afile} cannot be a folder" in err
    err = _error(
        capsys, ["train", "--algo", "a2c", *LEARNERS["a2c"], *RUN, "--out", str(afile / "runs")]
    )
    assert "is a file" in err
    assert afile.read_text() == "x"


def test_conflicting_options_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "runs"
    argv = ["train", *CORRIDOR, *RUN, "--out", str(out)]
    err = _error(capsys, [*argv, "--set", "reward=global", "--reward", "individual"])
    assert "--reward individual and --set reward=global disagree" in err
    err = _error(capsys, ["reproduce", "rover-rewards", "--quick", "--size", "smoke"])
    assert "--quick and --size smoke disagree" in err
    # a bad learner setting is refused before a run folder is made
    _error(capsys, ["train", "--algo", "a2c", *ROVER, *RUN, "--out", str(out)])
    assert not out.exists() or not list(out.iterdir())


def test_rejected_workers_leave_no_folders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "runs"
    for argv in (
        ["reproduce", "rover-rewards", "--size", "smoke", "--backend", "pool", "--workers", "0"],
        ["study", "examples/studies/rover-comm-radius.yaml", "--size", "smoke", "--workers", "-1"],
    ):
        err = _error(capsys, [*argv, "--out", str(out)])
        assert "is not allowed; expected an integer ≥ 1" in err
    assert not out.exists()


def test_out_of_range_integers_are_value_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _error(
        capsys, ["train", "--algo", "a2c", *LEARNERS["a2c"], *RUN, "--eval-seed", str(2**63)]
    )
    assert f"RunSpec.eval_seed = {2**63} is out of range" in err
    err = _error(capsys, ["eval", str(tmp_path), "--eval-seed", str(2**63)])
    assert f"eval.--eval-seed = {2**63} is out of range" in err
    err = _error(capsys, ["train", *ROVER, *RUN, "--ccea-eval-seed", str(2**63)])
    assert "CCEAConfig.eval_seed" in err and "does not fit in a 32-bit integer" in err
    err = _error(
        capsys, ["train", "--algo", "a2c", *LEARNERS["a2c"], *RUN, "--learning-rate", "inf"]
    )
    assert "A2CConfig.learning_rate = inf is not finite" in err


def test_help_prints_no_numeric_range_for_string_options(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # issue 14: --env used to print "allowed: [-inf, inf]"
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    env_help = text.split("--env STR registered")[1].split("--")[0]
    assert "allowed" not in env_help and "inf" not in env_help
    activation = text.split("--activation STR hidden")[1].split("--")[0]
    assert "allowed: one of ('sigmoid', 'tanh')" in activation
    assert "allowed: [1, inf)" in text.split("--chunk INT updates")[1].split("--")[0]

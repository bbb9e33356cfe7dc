"""RunSpec: validation names the field, JSON is the canonical form, build gives env + learner."""

from __future__ import annotations

import json
from typing import Any

import jax
import numpy as np
import pytest

from pipeline.tiny import TINY_A2C, corridor_a2c
from spacemarl.algos.a2c import A2C, A2CConfig
from spacemarl.algos.api import config_to_dict
from spacemarl.pipeline import RunSpec, build


def test_config_is_stored_complete_and_json_round_trips() -> None:
    spec = corridor_a2c()
    full = config_to_dict(A2CConfig(**TINY_A2C))
    assert spec.config == full  # every field, the defaults filled in, tuples as lists
    assert spec.config["trunk_sizes"] == [8] and spec.config["gamma"] == 0.99
    data = spec.to_json()
    assert data["format"] == "spacemarl.run-spec/1"
    again = RunSpec.from_json(json.loads(json.dumps(data)))
    assert again == spec and again.to_json() == data
    # a partial config and the complete one describe the same run
    assert RunSpec(**{**_fields(spec), "config": full}) == spec
    assert spec.learner_config() == A2CConfig(**TINY_A2C)


def _fields(spec: RunSpec) -> dict[str, Any]:
    return {k: v for k, v in spec.to_json().items() if k != "format"}


def test_overrides_become_plain_json() -> None:
    spec = RunSpec(
        env_id="bandit-v0",
        algo="a2c",
        overrides={"arm_means": np.array([[0.1, 0.2, 0.9, 0.3]], np.float32), "n_arms": 4},
    )
    assert isinstance(spec.overrides["arm_means"], list)
    np.testing.assert_allclose(spec.overrides["arm_means"], [[0.1, 0.2, 0.9, 0.3]], rtol=1e-6)
    env, params, algo = build(spec)
    assert env.n_arms == 4 and isinstance(algo, A2C)
    np.testing.assert_allclose(np.asarray(params.arm_means)[0, 2], 0.9, rtol=1e-6)


def test_build_makes_the_environment_and_the_learner() -> None:
    env, _, algo = build(corridor_a2c(overrides={"max_steps": 7}))
    assert env.num_agents == 2 and env.max_steps == 7
    assert isinstance(algo, A2C) and algo.config == A2CConfig(**TINY_A2C)
    assert algo.env is env


def test_seed_keys_split_the_base_seed() -> None:
    spec = corridor_a2c(seed=5, seeds=3)
    expected = jax.random.split(jax.random.PRNGKey(5), 3)
    np.testing.assert_array_equal(np.asarray(spec.seed_keys()), np.asarray(expected))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"seeds": 0}, r"RunSpec.seeds = 0 is out of range"),
        ({"updates": 2.5}, r"RunSpec.updates = 2.5 must be an integer"),
        ({"chunk": True}, r"RunSpec.chunk = True must be an integer"),
        ({"log_every": 0}, r"RunSpec.log_every = 0 is out of range"),
        ({"seed": -1}, r"RunSpec.seed = -1 is out of range"),
        ({"eval_episodes": 0}, r"RunSpec.eval_episodes = 0"),
        ({"env_id": "moon-v0"}, r"RunSpec.env_id = 'moon-v0' is not a registered environment"),
        ({"preset": "huge"}, r"RunSpec.preset = 'huge' is not a preset of corridor-v0"),
        ({"algo": "ppo9"}, r"RunSpec.algo = 'ppo9' is not a registered learner"),
        ({"config": {"learning_rat": 1.0}}, r"unknown config field\(s\) \['learning_rat'\]"),
        ({"config": {"gamma": 2.0}}, r"A2CConfig.gamma = 2.0 is out of range"),
        ({"overrides": {"max_steps": object()}}, r"RunSpec.overrides must hold JSON values"),
    ],
)
def test_bad_values_name_the_field(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        corridor_a2c(**changes)


def test_unknown_environment_settings_fail_when_built() -> None:
    with pytest.raises(ValueError, match="no_such_setting"):
        build(corridor_a2c(overrides={"no_such_setting": 1}))


def test_from_json_refuses_unknown_keys_and_formats() -> None:
    data = corridor_a2c().to_json()
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['generations'\]"):
        RunSpec.from_json({**data, "generations": 3})
    with pytest.raises(ValueError, match="format 'other/1'"):
        RunSpec.from_json({**data, "format": "other/1"})

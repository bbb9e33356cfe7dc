"""Training cells: checkpoints hold the whole state, a resumed run is bit-identical."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import numpy as np
import pytest

from spacemarl.algos.ccea import CCEAConfig
from spacemarl.experiments.training import CHECKPOINT, TrainSpec, train

SPEC = TrainSpec(
    env_id="rover-v0",
    preset="paper-fig4",
    overrides={"reward": "difference", "max_steps": 10},
    config=CCEAConfig(population_size=4, eval_episodes=1),
    seeds=2,
    generations=6,
    chunk=2,
)


def _leaves_equal(a: object, b: object) -> None:
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_interrupted_and_resumed_run_is_bit_identical(tmp_path: Path) -> None:
    whole = train(SPEC, progress=False)
    first = train(SPEC, progress=False, checkpoint_dir=tmp_path, max_chunks=1)
    assert first.metrics.champion_objective.shape == (2, 2)
    assert (tmp_path / CHECKPOINT).exists()
    resumed = train(SPEC, progress=False, checkpoint_dir=tmp_path, resume=True)
    _leaves_equal(resumed.state, whole.state)
    _leaves_equal(resumed.metrics, whole.metrics)
    assert resumed.metrics.champion_objective.shape == (2, 6)
    assert int(resumed.state.generation[0]) == 6


def test_resume_refuses_a_checkpoint_of_another_spec(tmp_path: Path) -> None:
    train(SPEC, progress=False, checkpoint_dir=tmp_path, max_chunks=1)
    other = dataclasses.replace(SPEC, seed=1)
    with pytest.raises(ValueError, match="another training spec"):
        train(other, progress=False, checkpoint_dir=tmp_path, resume=True)
    with pytest.raises(ValueError, match="checkpoint_dir"):
        train(SPEC, progress=False, resume=True)


def test_bad_spec_values_name_the_field() -> None:
    for name, value in (("seeds", 0), ("generations", 0), ("chunk", -1), ("seed", -3)):
        with pytest.raises(ValueError, match=name):
            dataclasses.replace(SPEC, **{name: value})

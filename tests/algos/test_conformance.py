"""Every registered learner passes check_algorithm: jit, vmap over seeds, same key → same
result, checkpoint + resume bit-identical, NaN stop, policy round trip, refusals and its known
answers (the learners' twin of tests/core's check_env over every registered environment)."""

from __future__ import annotations

import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.api import (  # importing spacemarl.algos registers the learners
    algorithm_spec,
    registered_algorithms,
)
from spacemarl.algos.check import check_algorithm

ALL_CHECKS = (
    "jit",
    "same key, same result",
    "NaN stop",
    "checkpoint + resume",
    "vmap over seeds",
    "policy round trip",
    "requirements",
    "known answers",
)


def test_the_five_learners_are_registered() -> None:
    assert {"a2c", "annealing", "ccea", "dqn", "neuroevolution"} <= set(registered_algorithms())


@pytest.mark.parametrize("name", registered_algorithms())
def test_check_algorithm(name: str) -> None:
    report = check_algorithm(name)
    for result in report.known_answers:  # shown with `pytest -rP`: the numbers the docs quote
        print(f"{name}: {result.known_answer.env_id} scores {result.scores.round(3).tolist()}")
    assert report.checks == ALL_CHECKS
    known = algorithm_spec(name).known_answers
    assert len(report.known_answers) == len(known) >= 1
    for result, answer in zip(report.known_answers, known, strict=True):
        assert result.solved
        assert result.scores.shape == (answer.seeds,)
        assert np.min(result.scores) >= answer.threshold
    requires = algorithm_spec(name).cls.requires
    # the rover has continuous actions and a system objective; the toy tasks neither
    if "continuous" not in requires.actions:
        assert "rover-v0" in report.refused_on
    if requires.objective:
        assert {"bandit-v0", "corridor-v0"} <= set(report.refused_on)
        assert "rover-v0" in report.accepted_on

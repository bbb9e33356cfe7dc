"""Saved policies of any learner: round trip, format, shape checks, finding, recording."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import pytest

from pipeline.tiny import assert_trees_equal, corridor_a2c
from spacemarl.pipeline import (
    RunSpec,
    evaluate_policies,
    find_policies,
    load_policies,
    record_policy_episode,
    save_policies,
    train,
)
from spacemarl.pipeline.policies import best_seed, check_policy_name

ROVER_CCEA = RunSpec(
    env_id="rover-v0",
    algo="ccea",
    preset="paper-fig4",
    overrides={"n_rovers": 3, "max_steps": 6, "reward": "difference"},
    config={"population_size": 4, "eval_episodes": 2},
    seeds=2,
    updates=2,
    chunk=2,
    eval_episodes=2,
)


def test_round_trip_of_a2c_policies(tmp_path: Path) -> None:
    spec = corridor_a2c(updates=2, chunk=2)
    result = train(spec, progress=False)
    path = save_policies(tmp_path, "a2c-team", spec, result.policies())
    assert path == tmp_path / "policies" / "a2c-team.json"
    meta = json.loads(path.read_text())
    assert meta["format"] == "spacemarl.policies/1" and meta["algorithm"] == "a2c"
    assert meta["seeds"] == 2 and RunSpec.from_json(meta["spec"]) == spec
    loaded = load_policies(path)
    assert loaded.name == "a2c-team" and loaded.spec == spec and loaded.seeds == 2
    assert_trees_equal(loaded.policies, result.policies())
    direct = evaluate_policies(
        result.algo, result.params, result.policies(), eval_seed=spec.eval_seed, episodes=3
    )
    assert loaded.evaluate().summary() == direct.summary()
    assert_trees_equal(
        loaded.seed_policy(1), jax.tree_util.tree_map(lambda x: x[1], loaded.policies)
    )
    with pytest.raises(ValueError, match=r"seed = 2 is out of range \[0, 2\)"):
        loaded.seed_policy(2)


def test_ccea_champion_evaluation_equals_its_own_last_champion_objective(tmp_path: Path) -> None:
    # CCEA scores its champion team on the fixed keys of (eval_seed, eval_episodes) every
    # generation; the pipeline's protocol with the same keys must give the very same numbers
    result = train(ROVER_CCEA, progress=False)
    evaluation = evaluate_policies(
        result.algo, result.params, result.policies(), eval_seed=1234, episodes=2
    )
    champion = np.asarray(result.metrics.learner.champion_objective)[:, -1]
    np.testing.assert_array_equal(np.asarray(evaluation.means["info"]["objective"]), champion)
    path = save_policies(tmp_path, "ccea", ROVER_CCEA, result.policies())
    loaded = load_policies(path)
    assert np.asarray(loaded.policies).shape == (2, 3, result.algo.network.num_params)
    np.testing.assert_array_equal(loaded.evaluate().score("objective"), champion)


def test_files_of_another_format_or_shape_are_refused(tmp_path: Path) -> None:
    spec = corridor_a2c(updates=1, chunk=1)
    result = train(spec, progress=False)
    path = save_policies(tmp_path, "p", spec, result.policies())
    meta = json.loads(path.read_text())
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"name": "old", "algorithm": "ccea", "spec": {}}))
    with pytest.raises(ValueError, match="older spacemarl"):
        load_policies(old)
    wider = dict(
        meta, spec={**meta["spec"], "config": {**meta["spec"]["config"], "trunk_sizes": [9]}}
    )
    path.write_text(json.dumps(wider))
    with pytest.raises(ValueError, match=r"has shape .*expects"):
        load_policies(path)
    with pytest.raises(ValueError, match="policy name 'a b'"):
        check_policy_name("a b")


def test_find_policies_lists_each_name_once(tmp_path: Path) -> None:
    for folder in ("policies", "cells/x/policies", "cells/y/policies"):
        (tmp_path / folder).mkdir(parents=True)
    for path in ("policies/a.json", "cells/x/policies/a.json", "cells/y/policies/b.json"):
        (tmp_path / path).write_text("{}")
    assert find_policies(tmp_path) == [
        tmp_path / "cells/y/policies/b.json",
        tmp_path / "policies/a.json",
    ]
    with pytest.raises(FileNotFoundError, match="no policies"):
        find_policies(tmp_path / "cells")


def test_recorded_episode_is_the_evaluated_one(tmp_path: Path) -> None:
    spec = corridor_a2c(updates=1, chunk=1, eval_episodes=3)
    result = train(spec, progress=False)
    loaded = load_policies(save_policies(tmp_path, "p", spec, result.policies()))
    sampled = loaded.evaluate(deterministic=False)
    for seed in range(2):
        for episode in range(3):
            states = record_policy_episode(loaded, seed, episode, deterministic=False)
            # from the reset to the step that ended it
            assert len(states) - 1 == sampled.lengths[seed, episode]
            assert [int(s.time) for s in states] == list(range(len(states)))
            at_goal = np.asarray(states[-1].positions) == 4
            np.testing.assert_array_equal(at_goal, np.asarray(sampled.info.at_goal)[seed, episode])
    # episode indices wrap around the evaluation keys
    first = record_policy_episode(loaded, 0, 0, deterministic=False)
    again = record_policy_episode(loaded, 0, 3, deterministic=False)
    assert_trees_equal(first, again)


def test_best_seed_picks_the_highest_score() -> None:
    assert best_seed([np.array([1.0, 3.0]), np.array([2.0, 0.5])]) == (0, 1)
    assert best_seed([np.array([1.0]), np.array([4.0, 0.5])]) == (1, 0)
    assert best_seed([np.array([2.0, 2.0]), np.array([2.0])]) == (0, 0)  # ties: the first
    with pytest.raises(ValueError, match="no policies"):
        best_seed([])

"""PettingZoo's parallel API and seed tests on ship-tracking-v0: both experiments, both action
versions, through ``spacemarl.interop.make_parallel_env``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from spacemarl.interop import make_parallel_env

CASES = [(preset, action) for preset in ("exp1", "exp2") for action in ("discrete", "continuous")]


@pytest.mark.parametrize(("preset", "action_type"), CASES, ids=[f"{p}-{a}" for p, a in CASES])
def test_parallel_api_and_seed(preset: str, action_type: str) -> None:
    def build():
        return make_parallel_env("ship-tracking-v0", preset, action_type=action_type)

    env = build()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PettingZoo reports API problems as warnings
        parallel_api_test(env, num_cycles=env.env.max_steps + 5)
        parallel_seed_test(build)


@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_an_episode_through_the_adapter_reports_coverage(action_type: str) -> None:
    env = make_parallel_env("ship-tracking-v0", "exp1", action_type=action_type)
    observations, _ = env.reset(seed=3)
    assert set(observations) == set(env.possible_agents) and len(observations) == 4
    space = env.action_space(env.possible_agents[0])
    steps, coverage = 0, None
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        rewards_seen = set(rewards.values())
        assert len(rewards_seen) == 1  # one shared team reward
        if all(truncations.values()):
            coverage = infos[env.possible_agents[0]]["coverage"]
    assert steps == 50 and not any(terminations.values())
    assert coverage is not None and 0.0 <= coverage <= 1.0
    assert space.shape == (() if action_type == "discrete" else (2,))
    assert np.all(np.isfinite(np.stack(list(observations.values()))))

"""PettingZoo's parallel API and seed tests on every scouts-v0 preset, through
``spacemarl.interop.make_parallel_env`` (tests/interop/test_pettingzoo_registry.py runs the
full set of PettingZoo tests on the default preset only); and an episode through the adapter
that ends with the seed's reward R paid to every scout."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from spacemarl.envs.scouts import PRESETS
from spacemarl.interop import make_parallel_env

# the seed preset's 100 decisions are cut to 12 here: the API test needs a few episodes only.
# small-fake keeps its fake groups, id and sensor failure, but no scout dead from the start:
# the adapter leaves such agents out of ``agents`` from the reset on, and PettingZoo's API test
# then warns that not every possible agent ended (the adapter's documented behaviour)
SHORT: dict[str, dict[str, Any]] = {
    "seed": {"episode_ticks": 48},
    "small-fake": {"dead_at_start_prob": 0.0},
}


@pytest.mark.parametrize("preset", PRESETS)
def test_parallel_api_and_seed(preset: str) -> None:
    def build():
        return make_parallel_env("scouts-v0", preset, **SHORT.get(preset, {}))

    env = build()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PettingZoo reports API problems as warnings
        parallel_api_test(env, num_cycles=env.env.max_steps + 5)
        parallel_seed_test(build)


def test_an_episode_through_the_adapter_pays_r_at_the_end() -> None:
    env = make_parallel_env("scouts-v0", "small")
    env.reset(seed=3)
    rewards_by_step = []
    quality = None
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        _, rewards, terminations, truncations, infos = env.step(actions)
        assert len(set(rewards.values())) == 1  # one shared team reward
        rewards_by_step.append(next(iter(rewards.values())))
        if all(truncations.values()) or all(terminations.values()):
            quality = infos[env.possible_agents[0]]["map_quality"]
    assert quality is not None and 0.0 <= quality <= 1.0
    # sparse: zero until the last step, which pays R = map quality
    assert np.all(np.asarray(rewards_by_step[:-1]) == 0.0)
    assert rewards_by_step[-1] == pytest.approx(quality)

"""Frames through the registry (renderer, env.render, the state view) and scripted episodes
that are the evaluation episodes of their key."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from spacemarl.core.registry import make
from spacemarl.core.registry import spec as env_entry
from spacemarl.pipeline import evaluate_heuristic, evaluation_keys
from spacemarl.pipeline.render import frames, random_actions, scripted_episode, state_frame


def test_each_environment_draws_through_its_registry_entry() -> None:
    rover, rover_params = make("rover-v0", "paper-fig4", n_rovers=2, max_steps=3)
    entry = env_entry("rover-v0")
    assert entry.renderer is not None
    states = scripted_episode(entry, rover, rover_params, "heuristic", jax.random.PRNGKey(0))
    drawn = frames(entry, rover, rover_params, states)
    assert len(drawn) == 4 and drawn[0].dtype == np.uint8 and drawn[0].shape[2] == 3
    # the registered renderer sees the episode so far: the trajectories change the picture
    alone = np.asarray(rover.render(states[-1], rover_params))
    assert drawn[-1].shape == alone.shape and not np.array_equal(drawn[-1], alone)

    corridor, corridor_params = make("corridor-v0", "team")
    toy = env_entry("corridor-v0")
    assert toy.renderer is None and not corridor.supports_render
    states = scripted_episode(toy, corridor, corridor_params, "random", jax.random.PRNGKey(1))
    drawn = frames(toy, corridor, corridor_params, states)
    assert len(drawn) == len(states)
    np.testing.assert_array_equal(drawn[-1], state_frame(states))


def test_a_scripted_episode_is_the_evaluation_episode_of_its_key() -> None:
    env, params = make("eos-v0", "single", max_steps=60)
    entry = env_entry("eos-v0")
    assert entry.heuristic is not None
    evaluation = evaluate_heuristic(env, params, entry.heuristic, eval_seed=4, episodes=2)
    for episode, key in enumerate(evaluation_keys(4, 2)):
        states = scripted_episode(entry, env, params, "heuristic", key)
        assert len(states) - 1 == evaluation.lengths[0, episode]
        # the last state holds the episode's totals the evaluation reported
        for name in ("captured", "downlinked", "transferred"):
            np.testing.assert_array_equal(
                np.asarray(getattr(states[-1], name)),
                np.asarray(getattr(evaluation.info, name))[0, episode],
            )
    again = scripted_episode(entry, env, params, "heuristic", evaluation_keys(4, 2)[1])
    assert len(again) == len(states) and int(again[-1].time) == int(states[-1].time)
    short = scripted_episode(entry, env, params, "heuristic", evaluation_keys(4, 2)[0], steps=5)
    assert len(short) == 6


def test_random_actions_stay_within_the_mask() -> None:
    env, params = make("bandit-v0", "masked")
    mask = np.asarray(params.arm_mask)
    keys = jax.random.split(jax.random.PRNGKey(0), 200)
    actions = np.asarray(jax.vmap(lambda k: random_actions(env, params, k, mask))(keys))
    assert actions.shape == (200, 2)
    for agent in range(2):
        allowed = set(np.flatnonzero(mask[agent]).tolist())
        assert set(actions[:, agent].tolist()) == allowed  # every allowed arm, nothing else


def test_a_missing_heuristic_or_an_unknown_policy_is_refused() -> None:
    env, params = make("corridor-v0")
    entry = env_entry("corridor-v0")
    with pytest.raises(ValueError, match="corridor-v0 registers no heuristic"):
        scripted_episode(entry, env, params, "heuristic", jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="policy 'greedy' is not allowed"):
        scripted_episode(entry, env, params, "greedy", jax.random.PRNGKey(0))

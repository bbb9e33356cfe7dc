"""The single-agent Gymnasium view (registered ids, Gymnasium's env checker) and the JAX-native
vector view (batched == one copy at a time)."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import make, registered
from spacemarl.interop import (
    GYMNASIUM_IDS,
    JaxVectorEnv,
    SpacemarlGymEnv,
    gymnasium_id,
    make_gymnasium_env,
    make_parallel_env,
    make_vector_env,
    register_gymnasium_envs,
)

SMALL: dict[str, dict[str, Any]] = {"eos-v0": {"max_steps": 24, "segment_length": 20}}
ONE_AGENT = [
    (entry.env_id, preset)
    for entry in registered()
    for preset in entry.presets
    if make(entry.env_id, preset)[0].num_agents == 1
]


def test_ids_cover_every_one_agent_preset() -> None:
    assert [gymnasium_id(e, p) for e, p in ONE_AGENT] == GYMNASIUM_IDS
    assert "spacemarl/eos-single-v0" in GYMNASIUM_IDS
    assert gymnasium_id("point-goal-v0", "single") == "spacemarl/point-goal-single-v0"
    assert register_gymnasium_envs() == GYMNASIUM_IDS  # idempotent
    assert all(gid in gymnasium.registry for gid in GYMNASIUM_IDS)


@pytest.mark.parametrize(("env_id", "preset"), ONE_AGENT, ids=[f"{e}:{p}" for e, p in ONE_AGENT])
def test_gymnasium_env_checker(env_id: str, preset: str) -> None:
    env = gymnasium.make(gymnasium_id(env_id, preset), **SMALL.get(env_id, {}))
    assert isinstance(env.unwrapped, SpacemarlGymEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports problems as warnings too
        check_env(env.unwrapped, skip_render_check=True)


def test_gymnasium_view_matches_the_adapter() -> None:
    env = gymnasium.make("spacemarl/eos-single-v0", **SMALL["eos-v0"])
    adapter = make_parallel_env("eos-v0", "single", **SMALL["eos-v0"])
    obs, info = env.reset(seed=4)
    obs_pz, _ = adapter.reset(seed=4)
    np.testing.assert_array_equal(obs, obs_pz["eos_0"])
    inner = env.unwrapped
    assert isinstance(inner, SpacemarlGymEnv)
    np.testing.assert_array_equal(inner.action_masks(), info["action_mask"].astype(bool))
    for _ in range(30):
        action = int(np.flatnonzero(inner.action_masks())[0])
        obs, reward, terminated, truncated, info = env.step(action)
        obs_pz, rew_pz, term_pz, trunc_pz, _ = adapter.step({"eos_0": action})
        np.testing.assert_array_equal(obs, obs_pz["eos_0"])
        assert (reward, terminated, truncated) == (
            rew_pz["eos_0"],
            term_pz["eos_0"],
            trunc_pz["eos_0"],
        )
        if terminated or truncated:
            break
    assert truncated, "the 24-step episode ends by its time limit"
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(0)


def test_gymnasium_view_needs_one_agent() -> None:
    with pytest.raises(ValueError, match="needs a one-agent environment; rover has 8 agents"):
        make_gymnasium_env("rover-v0")
    masked = make_gymnasium_env("bandit-v0", "single", invalid_action="resample")
    masked.reset(seed=0)
    assert masked.action_masks().dtype == np.bool_


def test_jax_vector_env_batched_equals_one_copy_at_a_time() -> None:
    # the masked bandit: discrete masked actions, and every step ends an episode (auto-reset)
    vec = make_vector_env("bandit-v0", "masked", num_envs=3)
    env, params = vec.env, vec.params
    one_step = jax.jit(env.step)
    key = jax.random.PRNGKey(0)
    states, ts = vec.reset(key)
    assert ts.obs.shape == (3, 2, *vec.observation_spec.shape)
    for t in range(4):
        k_act, k_step = jax.random.split(jax.random.PRNGKey(100 + t))
        actions = vec.sample_actions(k_act, ts.action_mask)
        assert actions.shape == (3, 2)
        picked = jnp.take_along_axis(ts.action_mask, actions[..., None], axis=-1)
        assert bool(jnp.all(picked)), "sampled actions stay within the masks"
        new_states, new_ts = vec.step(k_step, states, actions)
        step_keys = jax.random.split(k_step, 3)
        for i in range(3):
            one_state = jax.tree_util.tree_map(lambda x, i=i: x[i], states)
            _, one_ts = one_step(step_keys[i], one_state, actions[i], params)
            np.testing.assert_allclose(new_ts.obs[i], one_ts.obs, rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(new_ts.reward[i], one_ts.reward, rtol=1e-6, atol=1e-6)
            assert bool(new_ts.terminated[i]) == bool(one_ts.terminated)
        states, ts = new_states, new_ts
    with pytest.raises(ValueError, match=r"actions have shape \(3,\), want \(3, 2\)"):
        vec.step(key, states, jnp.zeros((3,), jnp.int32))
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        JaxVectorEnv(env, params, 0)


def test_a_preset_that_fails_to_build_is_skipped_with_a_warning(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from spacemarl.core import registry

    def factory(preset: str, **settings: Any) -> Any:
        raise ValueError("broken on purpose")

    entry = registry.EnvEntry("broken-v0", factory, ("bad",), "bad", "a preset that fails")
    monkeypatch.setitem(registry._REGISTRY, "broken-v0", entry)
    with pytest.warns(UserWarning, match=r"broken-v0:bad not registered \(broken on purpose\)"):
        ids = register_gymnasium_envs()
    assert ids == GYMNASIUM_IDS

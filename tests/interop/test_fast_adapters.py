"""The adapters' speed features: packed host transfers, pickling as settings (copies share
one compiled step) and the persistent compilation cache on by default."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

import cloudpickle
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.interop import SpacemarlParallelEnv, make_parallel_env
from spacemarl.interop import pettingzoo as pz
from spacemarl.interop.compile_cache import default_cache_dir
from spacemarl.runner.worker import DEFAULT_JAX_CACHE

SMALL_EOS: dict[str, Any] = {"max_steps": 24, "segment_length": 20}


def _compiled_steps() -> int:
    """How many programs the shared jitted step holds."""
    return int(pz._JIT_STEP._cache_size())  # type: ignore[attr-defined]


def test_pack_unpack_round_trip() -> None:
    tree = {
        "f": jnp.array([[1.5, -2.0], [3.25, np.inf]], jnp.float32),
        "i": jnp.array([-7, 2**30], jnp.int32),
        "b": jnp.array([True, False, True]),
        "u": jnp.array(200, jnp.uint8),
        "s": jnp.array(0.125, jnp.float32),
    }
    packed = jax.jit(pz._pack)(tree)
    assert packed.dtype == jnp.uint8 and packed.ndim == 1
    assert packed.shape == (4 * 4 + 2 * 4 + 3 + 1 + 4,)
    treedef, layout = pz._layout(jax.eval_shape(lambda: tree))
    out = pz._unpack(np.asarray(packed), treedef, layout)
    for name, value in tree.items():
        np.testing.assert_array_equal(out[name], np.asarray(value))
        assert out[name].dtype == np.asarray(value).dtype


def test_one_host_transfer_per_step(monkeypatch: pytest.MonkeyPatch) -> None:
    adapter = make_parallel_env("corridor-v0", "team")  # discrete actions, masks, metrics
    _, infos = adapter.reset(seed=0)
    calls: list[Any] = []
    real = jax.device_get

    def counting(x: Any) -> Any:
        calls.append(x)
        return real(x)

    monkeypatch.setattr(jax, "device_get", counting)
    for _ in range(3):
        actions = {a: int(np.flatnonzero(infos[a]["action_mask"])[-1]) for a in adapter.agents}
        _, _, _, _, infos = adapter.step(actions)
    assert len(calls) == 3, "one transfer per step"
    assert all(isinstance(c, jax.Array) and c.dtype == jnp.uint8 for c in calls)


def test_unpacked_step_equals_the_jax_step() -> None:
    adapter = make_parallel_env("eos-v0", "direct-3-heterogeneous", **SMALL_EOS)
    env, params = adapter.env, adapter.params
    obs, infos = adapter.reset(seed=5)
    reset, step_once = jax.jit(env.reset), jax.jit(env.step_once)  # the reference, compiled
    key = jax.random.PRNGKey(5)
    key, k = jax.random.split(key)
    state, ts = reset(k, params)
    for _ in range(4):
        actions = {a: int(np.flatnonzero(infos[a]["action_mask"])[0]) for a in adapter.agents}
        obs, rew, _, _, infos = adapter.step(actions)
        key, k = jax.random.split(key)
        team = jnp.asarray([actions[a] for a in adapter.possible_agents], jnp.int32)
        state, ts = step_once(k, state, team, params)
        np.testing.assert_array_equal(np.stack([obs[a] for a in adapter.possible_agents]), ts.obs)
        assert [rew[a] for a in adapter.possible_agents] == np.asarray(ts.reward).tolist()
        np.testing.assert_array_equal(infos["eos_0"]["captured"], np.asarray(ts.info.captured))
        np.testing.assert_array_equal(infos["eos_1"]["action_mask"], np.asarray(ts.action_mask[1]))


@pytest.mark.parametrize("dumps", [pickle.dumps, cloudpickle.dumps], ids=["pickle", "cloudpickle"])
def test_adapters_pickle_as_settings_and_share_the_compiled_step(dumps: Any) -> None:
    adapter = make_parallel_env("rover-v0", "random", invalid_action="raise", max_steps=6)
    adapter.reset(seed=3)
    adapter.step({a: np.zeros(2, np.float32) for a in adapter.agents})  # compiled here
    blob = dumps(adapter)
    assert len(blob) < 2000, "the settings, not the environment, are pickled"
    copy = pickle.loads(blob)
    assert copy.settings == adapter.settings
    assert copy.env is adapter.env and copy.params is adapter.params
    assert copy.agents == []  # a copy starts a fresh episode: call reset
    before = _compiled_steps()
    obs_a, _ = adapter.reset(seed=9)
    obs_b, _ = copy.reset(seed=9)
    actions = {a: np.full(2, 0.5, np.float32) for a in adapter.agents}
    step_a, step_b = adapter.step(actions), copy.step(actions)
    assert _compiled_steps() == before, "the copy compiled nothing new"
    for agent in adapter.possible_agents:
        np.testing.assert_array_equal(obs_a[agent], obs_b[agent])
        np.testing.assert_array_equal(step_a[0][agent], step_b[0][agent])
    assert step_a[1] == step_b[1]


def test_directly_built_adapters_pickle_by_value() -> None:
    adapter = make_parallel_env("point-goal-v0")
    direct = SpacemarlParallelEnv(adapter.env, adapter.params)
    assert direct.settings is None
    copy = cloudpickle.loads(cloudpickle.dumps(direct))
    assert copy.env is not direct.env
    np.testing.assert_array_equal(
        copy.reset(seed=1)[0]["pointgoal_0"], direct.reset(seed=1)[0]["pointgoal_0"]
    )


def test_supersuit_copies_share_one_environment() -> None:
    import supersuit

    vec = supersuit.pettingzoo_env_to_vec_env_v1(make_parallel_env("rover-v0", max_steps=6))
    vec = supersuit.concat_vec_envs_v1(vec, 3, num_cpus=0)
    envs = {id(sub.par_env.env) for sub in vec.vec_envs}
    assert len(envs) == 1
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (24, 8)


def _cache_in_fresh_process(env: dict[str, str]) -> dict[str, Any]:
    code = (
        "import json, jax, spacemarl.interop as i\n"
        "a = i.make_parallel_env('corridor-v0'); a.reset(seed=0)\n"
        "print(json.dumps({'dir': jax.config.jax_compilation_cache_dir,"
        " 'min': jax.config.jax_persistent_cache_min_compile_time_secs}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_compile_cache_on_by_default_in_the_runners_folder(tmp_path: Path) -> None:
    assert default_cache_dir() == DEFAULT_JAX_CACHE  # the runner's workers use the same folder
    base = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "SPACEMARL_"))}
    home = tmp_path / "home"
    got = _cache_in_fresh_process({**base, "HOME": str(home)})
    assert got == {"dir": str(home / ".cache" / "spacemarl" / "jax"), "min": 0.5}
    own = tmp_path / "own"
    forced = {**base, "HOME": str(home), "JAX_COMPILATION_CACHE_DIR": str(own)}
    got = _cache_in_fresh_process({**forced, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"})
    assert got == {"dir": str(own), "min": 0.0}
    assert any(own.iterdir()), "the adapter's compiled programs were written to the cache"
    off = _cache_in_fresh_process({**base, "HOME": str(home), "SPACEMARL_COMPILATION_CACHE": "0"})
    assert off["dir"] is None

"""PettingZoo's own tests over every registered environment, from the registry.

For each registered id (at its default preset, sizes kept small through ``SMALL``): the AEC
``api_test`` and ``seed_test`` through ``parallel_to_aec``, ``parallel_api_test``,
``parallel_seed_test``, ``render_test`` (``human`` and, where the environment renders,
``rgb_array``), ``state_test`` and ``max_cycles_test``. A newly registered environment is
tested here without a line of its own. The adapters of one environment share one environment
object (``make_parallel_env`` caches it per setting), so each compiles once.

``max_cycles_test`` needs episodes that last its 4 cycles: it runs on every environment whose
time limit can be set (``max_steps``); the others have a fixed horizon shorter than 4 steps
(one-shot and two-step games), which ``test_fixed_horizon_envs_are_shorter_than_max_cycles``
asserts, so the split cannot hide a failure.
"""

from __future__ import annotations

import types
import warnings
from typing import Any

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)
from pettingzoo.utils.conversions import parallel_to_aec

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import make, registered
from spacemarl.interop import SpacemarlParallelEnv, make_parallel_env

SMALL: dict[str, dict[str, Any]] = {
    "rover-v0": {"max_steps": 6},
    # segment_length 20 still fits the ground-station window (10) and two targets per segment
    "eos-v0": {"max_steps": 24, "segment_length": 20},
    # the presets' 200–500-step episodes cost minutes per preset; 40 steps still cover contacts
    "push-v0": {"max_steps": 40},
}
MAX_CYCLES = 4  # max_cycles_test's own
IDS = [entry.env_id for entry in registered()]
# PettingZoo's warnings that describe an environment's design rather than a fault: unbounded
# state boxes (a global state is not bounded a priori), and one-number observations and states
# (the one-shot games observe a single constant feature; a one-agent corridor's state is its
# cell, 0 at the start: so it is also all zeros there); and the adapter's own note on
# render_mode="human"
ALLOWED_WARNINGS = (
    r".*minimum (observation|state) space value is -infinity.*",
    r".*maximum (observation|state) space value is infinity.*",
    r"(Observation|State) is a single number",
    r"State numpy array is all zeros",
    r".*render_mode='human'.*",
)
# settings under which no episode can end by termination within max_cycles_test's 4 cycles:
# the corridor's goal (its last cell) is then 9 cells away, more than 4 dashes of 2 cells
MAX_CYCLES_SETTINGS: dict[str, dict[str, Any]] = {"corridor-v0": {"length": 2 * MAX_CYCLES + 2}}
# environments whose time limit is derived from other settings rather than a max_steps: the
# settings that give a limit of `cycles` decisions (scouts: ticks per decision × decisions, on
# the default field, where 4 decisions cannot check every resource cell)
DERIVED_HORIZON: dict[str, Any] = {
    "scouts-v0": lambda cycles: {"episode_ticks": 4 * cycles, "ticks_per_decision": 4},
}


def _horizon(env_id: str, cycles: int) -> dict[str, Any]:
    """The settings that end ``env_id``'s episodes after ``cycles`` steps."""
    if env_id in DERIVED_HORIZON:
        return dict(DERIVED_HORIZON[env_id](cycles))
    return {"max_steps": cycles}


def _adapter(env_id: str, **options: Any) -> SpacemarlParallelEnv:
    return make_parallel_env(env_id, **options, **SMALL.get(env_id, {}))


def _cycles(env_id: str) -> int:
    """Enough cycles for an episode and a reset (episodes are short at these sizes)."""
    return min(_adapter(env_id).env.max_steps + 2, 40)


def _strict() -> warnings.catch_warnings[Any]:
    """PettingZoo reports API problems as warnings: make them errors (but the allowed ones)."""
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    warnings.simplefilter("error")
    for pattern in ALLOWED_WARNINGS:
        warnings.filterwarnings("ignore", message=pattern)
    return ctx


def _strictly(fn: Any, *args: Any, **kwargs: Any) -> None:
    ctx = _strict()
    try:
        fn(*args, **kwargs)
    finally:
        ctx.__exit__(None, None, None)


def test_the_sweep_covers_the_registry() -> None:
    assert {"rover-v0", "eos-v0"} <= set(IDS)
    assert set(SMALL) | set(MAX_CYCLES_SETTINGS) <= set(IDS), "settings for unregistered ids"


@pytest.mark.parametrize("env_id", IDS)
def test_aec_api(env_id: str) -> None:
    _strictly(api_test, parallel_to_aec(_adapter(env_id)), num_cycles=_cycles(env_id))


@pytest.mark.parametrize("env_id", IDS)
def test_aec_seed(env_id: str) -> None:
    _strictly(seed_test, lambda: parallel_to_aec(_adapter(env_id)), num_cycles=_cycles(env_id))


@pytest.mark.parametrize("env_id", IDS)
def test_parallel_api(env_id: str) -> None:
    _strictly(parallel_api_test, _adapter(env_id), num_cycles=_cycles(env_id))


@pytest.mark.parametrize("env_id", IDS)
def test_parallel_seed(env_id: str) -> None:
    _strictly(parallel_seed_test, lambda: _adapter(env_id), num_cycles=_cycles(env_id))


@pytest.mark.parametrize("env_id", IDS)
def test_render(env_id: str) -> None:
    modes = _adapter(env_id).metadata["render_modes"]
    renders = _adapter(env_id).env.supports_render
    assert modes == (["human", "rgb_array"] if renders else ["human"])
    _strictly(
        render_test,
        lambda render_mode=None: parallel_to_aec(_adapter(env_id, render_mode=render_mode)),
    )


@pytest.mark.parametrize("env_id", IDS)
def test_state(env_id: str) -> None:
    adapter = _adapter(env_id)
    adapter.reset(seed=0)
    try:
        adapter.state()
    except NotImplementedError:  # no global_state: PettingZoo's state API is optional
        with pytest.raises(AttributeError, match="has no global_state"):
            _ = adapter.state_space
        return
    _strictly(state_test, parallel_to_aec(_adapter(env_id)), _adapter(env_id))


def _time_limited(env_id: str) -> bool:
    try:
        make(env_id, **_horizon(env_id, MAX_CYCLES))
    except ValueError as err:
        if "unknown setting 'max_steps'" in str(err):
            return False
        raise
    return True


TIME_LIMITED = [env_id for env_id in IDS if _time_limited(env_id)]


@pytest.mark.parametrize("env_id", TIME_LIMITED)
def test_max_cycles(env_id: str) -> None:
    settings = {**SMALL.get(env_id, {}), **MAX_CYCLES_SETTINGS.get(env_id, {})}

    def parallel_env(max_cycles: int) -> SpacemarlParallelEnv:
        return make_parallel_env(env_id, **{**settings, **_horizon(env_id, max_cycles)})

    module = types.SimpleNamespace(
        parallel_env=parallel_env,
        env=lambda max_cycles: parallel_to_aec(parallel_env(max_cycles)),
    )
    max_cycles_test(module)


def test_fixed_horizon_envs_are_shorter_than_max_cycles() -> None:
    fixed = [env_id for env_id in IDS if env_id not in TIME_LIMITED]
    for env_id in fixed:
        adapter = _adapter(env_id)
        assert adapter.env.max_steps < MAX_CYCLES, env_id
        adapter.reset(seed=0)
        for _ in range(adapter.env.max_steps):
            adapter.step({a: adapter.action_space(a).sample() for a in adapter.agents})
        assert adapter.agents == [], f"{env_id}: the episode outlived its fixed horizon"
    assert set(fixed) | set(TIME_LIMITED) == set(IDS)


@pytest.mark.parametrize("env_id", IDS)
def test_masks_in_info_only_for_discrete_actions(env_id: str) -> None:
    adapter = _adapter(env_id)
    _, infos = adapter.reset(seed=1)
    for agent, info in infos.items():
        space = adapter.action_space(agent)
        if hasattr(space, "n"):
            mask = info["action_mask"]
            assert mask.dtype == np.int8 and mask.shape == (space.n,)
            assert set(np.unique(mask).tolist()) <= {0, 1}
            assert space.contains(space.sample(mask))  # PettingZoo's idiom
        else:
            assert "action_mask" not in info

"""``check_env`` over every registered environment and every one of its presets, from the registry.

A newly registered environment is checked here without a line of its own. Sizes are kept small
through constructor overrides (a short time limit; the EOS orbit shortened) so the whole sweep
stays quick; an environment without an entry in ``SMALL`` runs at its preset's own sizes.
"""

from __future__ import annotations

from typing import Any

import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.core import check_env, make, registered

SMALL: dict[str, dict[str, Any]] = {
    "rover-v0": {"max_steps": 6},
    # segment_length 20 still fits the ground-station window (10) and two targets per segment
    "eos-v0": {"max_steps": 24, "segment_length": 20},
    # the presets' 200–500-step episodes cost minutes per preset; 40 steps still cover contacts
    "push-v0": {"max_steps": 40},
}

CASES = [(entry.env_id, preset) for entry in registered() for preset in entry.presets]


def test_the_sweep_covers_the_registry():
    ids = {env_id for env_id, _ in CASES}
    assert {"rover-v0", "eos-v0"} <= ids
    assert set(SMALL) <= ids, f"SMALL names unregistered ids: {sorted(set(SMALL) - ids)}"
    assert len(CASES) == sum(len(entry.presets) for entry in registered())


@pytest.mark.parametrize(("env_id", "preset"), CASES, ids=[f"{e}:{p}" for e, p in CASES])
def test_check_env(env_id: str, preset: str) -> None:
    env, params = make(env_id, preset, **SMALL.get(env_id, {}))
    check_env(env, params, batch=2)

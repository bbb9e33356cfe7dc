"""A registry of environments under versioned ids such as ``rover-v0``."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from spacemarl.core.env import MultiAgentEnv

_ID_PATTERN = re.compile(r"^[a-z][a-z0-9_-]*-v\d+$")

EnvFactory = Callable[..., tuple[MultiAgentEnv[Any, Any], Any]]


@dataclass(frozen=True)
class EnvEntry:
    """One registered environment: its id, how to build it and its named presets."""

    env_id: str
    factory: EnvFactory
    presets: tuple[str, ...]
    default_preset: str
    description: str


_REGISTRY: dict[str, EnvEntry] = {}


def register(
    env_id: str,
    factory: EnvFactory,
    presets: tuple[str, ...],
    default_preset: str,
    description: str,
) -> None:
    """Register ``factory(preset, **overrides) -> (env, params)`` under ``env_id`` (``name-vN``)."""
    if not _ID_PATTERN.match(env_id):
        raise ValueError(f"environment id {env_id!r} must look like 'name-v0'")
    if env_id in _REGISTRY and _REGISTRY[env_id].factory is not factory:
        raise ValueError(f"environment id {env_id!r} is already registered")
    if default_preset not in presets:
        raise ValueError(f"default preset {default_preset!r} is not one of {presets}")
    _REGISTRY[env_id] = EnvEntry(env_id, factory, presets, default_preset, description)


def registered() -> list[EnvEntry]:
    """All registered environments, sorted by id."""
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


def spec(env_id: str) -> EnvEntry:
    """The entry of ``env_id``; ``KeyError`` lists the known ids."""
    if env_id not in _REGISTRY:
        known = ", ".join(sorted(_REGISTRY)) or "none (import spacemarl.envs)"
        raise KeyError(f"unknown environment {env_id!r}; registered: {known}")
    return _REGISTRY[env_id]


def make(
    env_id: str, preset: str | None = None, **overrides: Any
) -> tuple[MultiAgentEnv[Any, Any], Any]:
    """Build a registered environment and its validated parameters.

    Args:
        env_id: a registered id such as ``"rover-v0"``.
        preset: a named scenario of the environment (its default when ``None``).
        **overrides: constructor settings or parameter fields that replace the preset's.

    Returns:
        ``(env, params)``.
    """
    entry = spec(env_id)
    name = entry.default_preset if preset is None else preset
    if name not in entry.presets:
        raise ValueError(f"{env_id}: unknown preset {name!r}; expected one of {entry.presets}")
    return entry.factory(name, **overrides)

"""A registry of environments under versioned ids such as ``rover-v0``.

Besides its factory and presets, an environment may register a scripted *heuristic* policy and
a *renderer*, so generic tools (``spacemarl render ENV --policy heuristic``, baselines in a
study) find them here instead of switching on the environment's name.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from spacemarl.core.env import MultiAgentEnv

_ID_PATTERN = re.compile(r"^[a-z][a-z0-9_-]*-v\d+$")

EnvFactory = Callable[..., tuple[MultiAgentEnv[Any, Any], Any]]
# heuristic(env, state, params) -> team actions (num_agents, …): a scripted policy that reads the
# true state (jit-safe)
Heuristic = Callable[[Any, Any, Any], Any]
# renderer(env, params, states) -> RGB frame (H, W, 3) uint8 of states[-1], drawn with the
# episode so far (states: the unbatched states from the episode's start; outside jit)
Renderer = Callable[[Any, Any, Sequence[Any]], Any]


@dataclass(frozen=True)
class EnvEntry:
    """One registered environment: its id, how to build it and its named presets.

    Attributes:
        env_id, factory, presets, default_preset, description: see :func:`register`.
        heuristic: the environment's scripted policy, or ``None``.
        renderer: a frame renderer that sees the episode so far (e.g. trajectories), or
            ``None`` (then ``env.render`` draws single states, where the environment can).
    """

    env_id: str
    factory: EnvFactory
    presets: tuple[str, ...]
    default_preset: str
    description: str
    heuristic: Heuristic | None = None
    renderer: Renderer | None = None


_REGISTRY: dict[str, EnvEntry] = {}


def register(
    env_id: str,
    factory: EnvFactory,
    presets: tuple[str, ...],
    default_preset: str,
    description: str,
    *,
    heuristic: Heuristic | None = None,
    renderer: Renderer | None = None,
) -> None:
    """Register ``factory(preset, **overrides) -> (env, params)`` under ``env_id`` (``name-vN``).

    Args:
        env_id: ``name-vN``.
        factory: builds the environment and its validated parameters.
        presets: the named scenarios; default_preset: one of them.
        description: one line for ``spacemarl envs``.
        heuristic: optional scripted policy ``heuristic(env, state, params) -> actions``.
        renderer: optional ``renderer(env, params, states) -> frame`` of the last state.
    """
    if not _ID_PATTERN.match(env_id):
        raise ValueError(f"environment id {env_id!r} must look like 'name-v0'")
    if env_id in _REGISTRY and _REGISTRY[env_id].factory is not factory:
        raise ValueError(f"environment id {env_id!r} is already registered")
    if default_preset not in presets:
        raise ValueError(f"default preset {default_preset!r} is not one of {presets}")
    for name, hook in (("heuristic", heuristic), ("renderer", renderer)):
        if hook is not None and not callable(hook):
            raise TypeError(f"register({env_id!r}): {name} must be callable, got {hook!r}")
    _REGISTRY[env_id] = EnvEntry(
        env_id, factory, presets, default_preset, description, heuristic, renderer
    )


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

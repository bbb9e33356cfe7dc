"""A single-agent Gymnasium view of one-agent spacemarl environments, with registered ids.

:class:`SpacemarlGymEnv` is a ``gymnasium.Env`` over the PettingZoo adapter of an environment
with one agent (``eos-v0``'s ``single`` preset, ``point-goal-v0:single`` …): same observations,
rewards, key schedule and action checks (``invalid_action`` included), the action mask in
``info["action_mask"]`` (``np.int8``, discrete actions) and in ``action_masks()`` (``bool``, for
sb3-contrib's ``MaskablePPO``).

:func:`register_gymnasium_envs` (run when :mod:`spacemarl.interop` is imported) registers
``spacemarl/{name}-{preset}-v{N}`` for every one-agent preset of every registered environment,
e.g. ``gymnasium.make("spacemarl/eos-single-v0")``; keyword arguments of ``gymnasium.make``
go to :func:`make_gymnasium_env` (settings overrides, ``render_mode``, ``invalid_action``).
"""

from __future__ import annotations

import re
import warnings
from typing import Any

import gymnasium
import numpy as np

from spacemarl.interop.pettingzoo import SpacemarlParallelEnv, make_parallel_env

NAMESPACE = "spacemarl"


class SpacemarlGymEnv(gymnasium.Env[np.ndarray, Any]):
    """``gymnasium.Env`` of a one-agent spacemarl environment (through its PettingZoo adapter).

    ``reset(seed)`` and ``step(action)`` return the agent's values: observation ``(obs_dim,)
    float32``, reward ``float``, ``terminated`` (the task ended or the agent failed),
    ``truncated`` (the time limit) and the agent's info.

    Args:
        adapter: a :class:`SpacemarlParallelEnv` whose environment has exactly one agent.

    Raises:
        ValueError: the environment has more than one agent.
    """

    def __init__(self, adapter: SpacemarlParallelEnv) -> None:
        if len(adapter.possible_agents) != 1:
            raise ValueError(
                f"SpacemarlGymEnv needs a one-agent environment; {adapter.env.name} has "
                f"{len(adapter.possible_agents)} agents (use the PettingZoo adapter)"
            )
        self.adapter = adapter
        self.agent = adapter.possible_agents[0]
        self.observation_space = adapter.observation_space(self.agent)
        self.action_space = adapter.action_space(self.agent)
        self.render_mode = adapter.render_mode
        self.metadata = {"render_modes": adapter.metadata["render_modes"], "render_fps": 4}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (``seed`` as in the adapter; ``None`` draws one).

        Raises:
            RuntimeError: the agent is dead at the start (``dead_at_start_prob``).
        """
        super().reset(seed=seed)
        if seed is None:
            # Gymnasium seeds the env's np_random once; later unseeded resets follow it
            seed = int(self.np_random.integers(0, 2**63 - 1))
        obs, infos = self.adapter.reset(seed=seed, options=options)
        if self.agent not in obs:
            raise RuntimeError(f"{self.agent} is dead at the start of this episode (seed {seed})")
        return obs[self.agent], infos[self.agent]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Act; see the class docstring. Raises the adapter's ``ValueError`` for an invalid
        action (``invalid_action="raise"``) and ``RuntimeError`` after the episode ended."""
        if not self.adapter.agents:
            raise RuntimeError("step() called after the episode ended (or before reset()); reset")
        obs, rewards, terms, truncs, infos = self.adapter.step({self.agent: action})
        a = self.agent
        return obs[a], rewards[a], terms[a], truncs[a], infos[a]

    def action_masks(self) -> np.ndarray:
        """``(n,) bool``: the current action mask (what ``MaskablePPO`` asks for)."""
        return self.adapter.action_masks()[0].astype(bool)

    def render(self) -> Any:
        """The adapter's frame (``rgb_array``) or ``None``."""
        return self.adapter.render()

    def close(self) -> None:
        """Release the episode."""
        self.adapter.close()


def make_gymnasium_env(
    env_id: str,
    preset: str | None = None,
    render_mode: str | None = None,
    invalid_action: str = "raise",
    noop_action: int | None = None,
    **overrides: Any,
) -> SpacemarlGymEnv:
    """A registered one-agent environment as a ``gymnasium.Env`` (arguments as
    :func:`~spacemarl.interop.pettingzoo.make_parallel_env`)."""
    return SpacemarlGymEnv(
        make_parallel_env(
            env_id,
            preset,
            render_mode=render_mode,
            invalid_action=invalid_action,
            noop_action=noop_action,
            **overrides,
        )
    )


def gymnasium_id(env_id: str, preset: str) -> str:
    """``"eos-v0", "single"`` → ``"spacemarl/eos-single-v0"``."""
    match = re.fullmatch(r"(.+)-v(\d+)", env_id)
    if match is None:
        raise ValueError(f"environment id {env_id!r} does not end in -vN")
    return f"{NAMESPACE}/{match.group(1)}-{preset}-v{match.group(2)}"


def register_gymnasium_envs() -> list[str]:
    """Register every one-agent (environment, preset) with Gymnasium; returns the ids.

    Re-running it registers nothing twice (an environment registered later is added).
    """
    import spacemarl.envs  # noqa: F401  (registers the built-in environments)
    from spacemarl.core.registry import make, registered

    ids: list[str] = []
    for entry in registered():
        for preset in entry.presets:
            try:
                env, _ = make(entry.env_id, preset)  # cheap: nothing is compiled
            except (ValueError, TypeError, KeyError) as err:  # one broken preset: not the rest
                warnings.warn(
                    f"register_gymnasium_envs: {entry.env_id}:{preset} not registered ({err})",
                    stacklevel=2,
                )
                continue
            if env.num_agents != 1:
                continue
            gym_id = gymnasium_id(entry.env_id, preset)
            if gym_id not in gymnasium.registry:
                gymnasium.register(
                    id=gym_id,
                    entry_point="spacemarl.interop.gymnasium_env:make_gymnasium_env",
                    kwargs={"env_id": entry.env_id, "preset": preset},
                    max_episode_steps=None,
                    disable_env_checker=True,  # the adapter checks actions itself
                )
            ids.append(gym_id)
    return ids

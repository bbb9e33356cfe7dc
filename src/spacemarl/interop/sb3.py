"""Action masks through SuperSuit's vector environments, for sb3-contrib's ``MaskablePPO``.

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` turn a PettingZoo
``ParallelEnv`` into one vector environment whose entries are the agents of every copy; it
forwards each agent's ``info`` (where the adapter puts ``action_mask``) but hides the adapters
themselves (and, with ``num_cpus > 0``, runs them in other processes). The wrappers here read
the masks from those infos after every ``reset`` and ``step``, so they work whatever SuperSuit
does with the copies:

* :class:`ActionMaskVecEnv` wraps a ``base_class="gymnasium"`` vector env and adds
  ``action_masks() -> (num_envs, n) bool``;
* :func:`maskable_vec_env` wraps a ``base_class="stable_baselines3"`` one as an SB3
  ``VecEnvWrapper`` that answers ``env_method("action_masks")`` and ``has_attr``, which is
  where ``MaskablePPO`` looks. It imports ``stable_baselines3`` (and so torch) only when called.

An entry whose info has no mask (a removed agent under SuperSuit's ``black_death``) allows
every action; SuperSuit ignores that entry's action.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def masks_from_infos(infos: Sequence[dict[str, Any]], n: int) -> np.ndarray:
    """``(len(infos), n) bool``: each entry's ``info["action_mask"]`` (all True where absent).

    Raises:
        ValueError: a mask is not of shape ``(n,)``.
    """
    out = np.ones((len(infos), n), dtype=bool)
    for i, info in enumerate(infos):
        mask = info.get("action_mask") if isinstance(info, dict) else None
        if mask is None:
            continue
        arr = np.asarray(mask)
        if arr.shape != (n,):
            raise ValueError(f"infos[{i}]['action_mask'] has shape {arr.shape}, expected ({n},)")
        out[i] = arr.astype(bool)
    return out


def _n_actions(space: Any) -> int:
    n = getattr(space, "n", None)
    if n is None:
        raise TypeError(f"action masks need a Discrete action space, got {space!r}")
    return int(n)


class ActionMaskVecEnv:
    """A SuperSuit gymnasium vector env with ``action_masks()`` (see the module docstring).

    Attribute access falls through to the wrapped vector env.

    Args:
        venv: ``concat_vec_envs_v1(…, base_class="gymnasium")`` (or ``pettingzoo_env_to_vec_env_v1``
            alone) over a spacemarl adapter with a ``Discrete`` action space.
    """

    def __init__(self, venv: Any) -> None:
        self.venv = venv
        space = getattr(venv, "single_action_space", None) or venv.action_space
        self.n_actions = _n_actions(space)
        self._masks: np.ndarray | None = None

    def reset(self, seed: Any = None, options: Any = None) -> tuple[Any, list[dict[str, Any]]]:
        """``venv.reset``; keeps the masks of the new episodes."""
        obs, infos = self.venv.reset(seed=seed, options=options)
        self._masks = masks_from_infos(infos, self.n_actions)
        return obs, infos

    def step(self, actions: Any) -> tuple[Any, ...]:
        """``venv.step``; keeps the masks of the states reached (after auto-resets: the new
        episodes', which SuperSuit merges into the infos)."""
        obs, rewards, terms, truncs, infos = self.venv.step(actions)
        self._masks = masks_from_infos(infos, self.n_actions)
        return obs, rewards, terms, truncs, infos

    def action_masks(self) -> np.ndarray:
        """``(num_envs, n) bool``: the current mask of every entry.

        Raises:
            RuntimeError: ``reset`` has not been called.
        """
        if self._masks is None:
            raise RuntimeError("action_masks() called before reset()")
        return self._masks.copy()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.venv, name)


def maskable_vec_env(venv: Any) -> Any:
    """Wrap a SuperSuit ``concat_vec_envs_v1(…, base_class="stable_baselines3")`` vector env
    so that sb3-contrib's ``MaskablePPO`` finds ``action_masks`` (see the module docstring).

    Returns:
        A ``stable_baselines3.common.vec_env.VecEnvWrapper``.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class MaskableVecEnv(VecEnvWrapper):
        """SB3 view of the masks SuperSuit forwards in its infos."""

        def __init__(self, inner: Any) -> None:
            super().__init__(inner)
            self.n_actions = _n_actions(inner.action_space)
            self._masks = np.ones((inner.num_envs, self.n_actions), dtype=bool)

        def reset(self) -> Any:
            obs = self.venv.reset()
            self._masks = masks_from_infos(getattr(self.venv, "reset_infos", []), self.n_actions)
            return obs

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            self._masks = masks_from_infos(infos, self.n_actions)
            return obs, rewards, dones, infos

        def action_masks(self) -> np.ndarray:
            return self._masks.copy()

        def has_attr(self, attr_name: str) -> bool:
            if attr_name == "action_masks":
                return True
            try:  # SuperSuit's SB3 wrapper passes has_attr to a vector env without it
                return bool(self.venv.has_attr(attr_name))
            except AttributeError:
                return False

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            if attr_name == "action_masks":
                return [self.action_masks] * self.num_envs
            if attr_name == "render_mode":  # SuperSuit's SB3 wrapper has no get_attr for it
                return [getattr(self.venv, "render_mode", None)] * self.num_envs
            return list(self.venv.get_attr(attr_name, indices))

        def env_method(
            self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
        ) -> list[Any]:
            if method_name == "action_masks":
                rows = self.action_masks()
                picked = range(self.num_envs) if indices is None else indices
                return [rows[i] for i in ([picked] if isinstance(picked, int) else picked)]
            return list(self.venv.env_method(method_name, *args, indices=indices, **kwargs))

    return MaskableVecEnv(venv)

"""Interoperability: PettingZoo and Gymnasium adapters, a JAX vector view, SB3 helpers.

Importing this package turns JAX's persistent compilation cache on
(:mod:`spacemarl.interop.compile_cache`) and registers the Gymnasium ids of the one-agent
presets (``spacemarl/eos-single-v0`` …, :mod:`spacemarl.interop.gymnasium_env`).
"""

from spacemarl.interop.compile_cache import enable_compile_cache
from spacemarl.interop.gymnasium_env import (
    SpacemarlGymEnv,
    gymnasium_id,
    make_gymnasium_env,
    register_gymnasium_envs,
)
from spacemarl.interop.gymnasium_spaces import to_gymnasium
from spacemarl.interop.jax_vector import JaxVectorEnv, make_vector_env
from spacemarl.interop.pettingzoo import SpacemarlParallelEnv, make_parallel_env, to_python
from spacemarl.interop.sb3 import ActionMaskVecEnv, maskable_vec_env, masks_from_infos

GYMNASIUM_IDS = register_gymnasium_envs()

__all__ = [
    "GYMNASIUM_IDS",
    "ActionMaskVecEnv",
    "JaxVectorEnv",
    "SpacemarlGymEnv",
    "SpacemarlParallelEnv",
    "enable_compile_cache",
    "gymnasium_id",
    "make_gymnasium_env",
    "make_parallel_env",
    "make_vector_env",
    "maskable_vec_env",
    "masks_from_infos",
    "register_gymnasium_envs",
    "to_gymnasium",
    "to_python",
]

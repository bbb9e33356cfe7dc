"""Interoperability: PettingZoo and Gymnasium adapters, Gymnasium spaces, SB3 helpers.

Importing this package turns JAX's persistent compilation cache on
(:mod:`spacemarl.interop.compile_cache`).
"""

from spacemarl.interop.compile_cache import enable_compile_cache
from spacemarl.interop.gymnasium_spaces import to_gymnasium
from spacemarl.interop.pettingzoo import SpacemarlParallelEnv, make_parallel_env, to_python

__all__ = [
    "SpacemarlParallelEnv",
    "enable_compile_cache",
    "make_parallel_env",
    "to_gymnasium",
    "to_python",
]

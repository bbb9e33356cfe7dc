"""Interoperability: a PettingZoo ``ParallelEnv`` adapter and Gymnasium spaces."""

from spacemarl.interop.gymnasium_spaces import to_gymnasium
from spacemarl.interop.pettingzoo import SpacemarlParallelEnv, make_parallel_env, to_python

__all__ = ["SpacemarlParallelEnv", "make_parallel_env", "to_gymnasium", "to_python"]

"""spacemarl: JAX multi-agent RL for teams of space robots and satellites."""

from spacemarl import envs as envs
from spacemarl.core import check_env, make, registered

__version__ = "0.1.0"

__all__ = ["__version__", "check_env", "envs", "make", "registered"]

"""One module per reproduction; :data:`REPRODUCTIONS` maps each name to its module."""

from types import ModuleType

from spacemarl.experiments import rover_rewards

REPRODUCTIONS: dict[str, ModuleType] = {rover_rewards.NAME: rover_rewards}

__all__ = ["REPRODUCTIONS"]

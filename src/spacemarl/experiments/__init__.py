"""One module per reproduction; :data:`REPRODUCTIONS` maps each name to its module."""

from types import ModuleType

from spacemarl.experiments import eos, rover_alignment, rover_coupling, rover_rewards

REPRODUCTIONS: dict[str, ModuleType] = {
    rover_rewards.NAME: rover_rewards,
    rover_alignment.NAME: rover_alignment,
    rover_coupling.NAME: rover_coupling,
    eos.NAME: eos,
}

__all__ = ["REPRODUCTIONS"]

"""spacemarl's environments; importing this package registers them."""

from spacemarl.core.registry import register
from spacemarl.envs.rover import PRESETS as ROVER_PRESETS
from spacemarl.envs.rover import make_rover

register(
    "rover-v0",
    make_rover,
    ROVER_PRESETS,
    "paper-fig4",
    "continuous rover domain: N rovers observe POIs (seed 000)",
)

__all__ = ["make_rover"]

"""spacemarl's environments; importing this package registers them."""

from spacemarl.core.registry import register
from spacemarl.envs.eos import PRESETS as EOS_PRESETS
from spacemarl.envs.eos import make_eos
from spacemarl.envs.rover import PRESETS as ROVER_PRESETS
from spacemarl.envs.rover import make_rover
from spacemarl.envs.toy import BANDIT_PRESETS, CORRIDOR_PRESETS, make_bandit, make_corridor

register(
    "rover-v0",
    make_rover,
    ROVER_PRESETS,
    "paper-fig4",
    "continuous rover domain: N rovers observe POIs (seed 000)",
)
register("bandit-v0", make_bandit, BANDIT_PRESETS, "single", "one-step bandit, known best arm")
register("corridor-v0", make_corridor, CORRIDOR_PRESETS, "default", "1-D corridor, known optimum")

register(
    "eos-v0",
    make_eos,
    EOS_PRESETS,
    "single",
    "Earth-observation constellation: memory, downlink, transfers (seed 001)",
)

__all__ = ["make_eos", "make_rover"]

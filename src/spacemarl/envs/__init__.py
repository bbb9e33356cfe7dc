"""spacemarl's environments; importing this package registers them."""

from collections.abc import Sequence
from typing import Any

from spacemarl.core.registry import register
from spacemarl.envs.eos import PRESETS as EOS_PRESETS
from spacemarl.envs.eos import heuristic_policy as eos_heuristic
from spacemarl.envs.eos import make_eos
from spacemarl.envs.push import PRESETS as PUSH_PRESETS
from spacemarl.envs.push import heuristic_policy as push_heuristic
from spacemarl.envs.push import make_push
from spacemarl.envs.rover import PRESETS as ROVER_PRESETS
from spacemarl.envs.rover import heuristic_policy as rover_heuristic
from spacemarl.envs.rover import make_rover
from spacemarl.envs.scouts import PRESETS as SCOUTS_PRESETS
from spacemarl.envs.scouts import heuristic_policy as scouts_heuristic
from spacemarl.envs.scouts import make_scouts
from spacemarl.envs.ship_tracking import PRESETS as SHIP_TRACKING_PRESETS
from spacemarl.envs.ship_tracking import heuristic_policy as ship_tracking_heuristic
from spacemarl.envs.ship_tracking import make_ship_tracking
from spacemarl.envs.toy import (
    BANDIT_PRESETS,
    CORRIDOR_PRESETS,
    hidden_offset,
    make_bandit,
    make_corridor,
    matrix_game,
    point_goal,
    posthumous,
    two_step,
)


def _rover_frame(env: Any, params: Any, states: Sequence[Any]) -> Any:
    """The rover renderer (trajectories so far), imported on first use: matplotlib is slow
    to import and most users of the environments never draw."""
    from spacemarl.envs.rover.render import render_frame

    return render_frame(env, params, states)


register(
    "rover-v0",
    make_rover,
    ROVER_PRESETS,
    "paper-fig4",
    "continuous rover domain: N rovers observe POIs (seed 000)",
    heuristic=rover_heuristic,
    renderer=_rover_frame,
)
register("bandit-v0", make_bandit, BANDIT_PRESETS, "single", "one-step bandit, known best arm")
register("corridor-v0", make_corridor, CORRIDOR_PRESETS, "default", "1-D corridor, known optimum")
register(
    "matrix-game-v0",
    matrix_game.make_matrix_game,
    matrix_game.PRESETS,
    "climbing",
    "one-shot cooperative matrix game (climbing, penalty), known optimum",
    heuristic=matrix_game.optimal_policy,
)
register(
    "two-step-v0",
    two_step.make_two_step,
    two_step.PRESETS,
    "default",
    "QMIX paper's two-step game (optimum 8), global and team state",
    heuristic=two_step.optimal_policy,
)
register(
    "point-goal-v0",
    point_goal.make_point_goal,
    point_goal.PRESETS,
    "single",
    "continuous points to goals (Box actions), exact optimal return",
    heuristic=point_goal.optimal_policy,
)
register(
    "hidden-offset-v0",
    hidden_offset.make_hidden_offset,
    hidden_offset.PRESETS,
    "default",
    "match own cues; a reward offset only the global state shows (centralised critic)",
    heuristic=hidden_offset.optimal_policy,
)
register(
    "posthumous-v0",
    posthumous.make_posthumous,
    posthumous.PRESETS,
    "default",
    "pioneers decide, die, and the team is paid later: posthumous credit",
    heuristic=posthumous.optimal_policy,
)

register(
    "eos-v0",
    make_eos,
    EOS_PRESETS,
    "single",
    "Earth-observation constellation: memory, downlink, transfers (seed 001)",
    heuristic=eos_heuristic,
)


def _ship_tracking_frame(env: Any, params: Any, states: Sequence[Any]) -> Any:
    """The ship-tracking renderer (map, ship and its wake, footprints, ground tracks),
    imported on first use like the rover's."""
    from spacemarl.envs.ship_tracking.render import render_frame

    return render_frame(env, params, states)


register(
    "ship-tracking-v0",
    make_ship_tracking,
    SHIP_TRACKING_PRESETS,
    "exp1",
    "LEO satellites tilt cameras to track a ship between ports (seed 004)",
    heuristic=ship_tracking_heuristic,
    renderer=_ship_tracking_frame,
)


def _scouts_frame(env: Any, params: Any, states: Sequence[Any]) -> Any:
    """The scouts renderer (the field with the tracks so far, beside the team's map),
    imported on first use like the rover's."""
    from spacemarl.envs.scouts.render import render_frame

    return render_frame(env, params, states)


register(
    "scouts-v0",
    make_scouts,
    SCOUTS_PRESETS,
    "seed",
    "lunar mining scouts map resource clusters from a noisy satellite prior (seed 002)",
    heuristic=scouts_heuristic,
    renderer=_scouts_frame,
)


def _push_frame(env: Any, params: Any, states: Sequence[Any]) -> Any:
    """The push renderer (arena, goals, targets, robots and their tracks), imported on first
    use like the rover's."""
    from spacemarl.envs.push.render import render_frame

    return render_frame(env, params, states)


register(
    "push-v0",
    make_push,
    PUSH_PRESETS,
    "push-heavy-15",
    "robots push targets too heavy for one of them to a goal (seed 003)",
    heuristic=push_heuristic,
    renderer=_push_frame,
)

__all__ = ["make_eos", "make_push", "make_rover", "make_scouts", "make_ship_tracking"]

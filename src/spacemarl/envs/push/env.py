"""push-v0: disc robots push quasi-static targets to goal regions in a walled arena (seed 003).

World: the square ``[0, L]²`` (``L = arena_size``) with walls on its four sides; ``N`` disc
robots (radius ``r``) with unicycle motion; ``M`` axis-aligned rectangular targets that never
rotate; ``G`` axis-aligned rectangular goal regions.

One step, in order (every entity at once, no Python loop over robots or targets):

1. Control: robot ``i`` acting (``alive``) takes ``(forward, turn) ∈ [−1, 1]²``; its heading
   turns by ``turn · turn_rate`` and it proposes the move ``forward · robot_speed`` along the new
   heading. Robots that are down after a fall, or removed by a fault, do not act.
2. Pushes: a robot whose proposed disc touches a target (penetration above
   ``−contact_margin``) pushes it along the contact normal ``n`` (robot → target) with force
   ``max(0, forward · (heading · n))`` in units of one robot's full push ``f_max``. A target
   moves only when the summed push ``|F|`` exceeds its static friction ``target_friction``
   (in units of ``f_max``; ``(n − ½)`` for a target that needs ``n`` robots), at speed
   ``min(robot_speed, target_mobility · robot_speed · (|F| − friction))`` along ``F``: no
   momentum, so it stops when the pushing stops. A target stays inside the walls, and a move
   that would make it overlap another target is cancelled (targets do not push targets).
3. Contacts: ``contact_iterations`` rounds of positional correction, each separating
   overlapping robots (half the overlap each), moving robots out of targets (targets stay
   put) and clipping robots to the walls.
4. Falls: an acting robot falls when it drives into another robot faster than
   ``fall_speed · robot_speed`` (the rammer falls, not the one rammed), when it is still
   pinned deeper than ``pin_depth`` after the corrections, or at random with probability
   ``stumble_prob``. A fallen robot is put back at its start pose of the episode and is down
   (``alive`` False) for ``fall_downtime`` steps.
5. Faults: the shared fault model (:mod:`spacemarl.core.faults`) removes a robot for good
   (``dead_at_start_prob``, ``failure_prob``); a removed robot leaves the arena's contacts.
6. Deliveries: a target whose rectangle overlaps a goal region is delivered; it respawns
   uniformly in ``spawn_box`` (``respawn_targets=True``) or is removed, and the episode
   terminates when every target is delivered. With ``attach=True`` (the seed's ball to goal)
   a robot that touches a free target carries it: the target follows the robot's centre until
   it is delivered or the robot falls.

Falls and the learner contract: the step on which robot ``i`` falls is the end of its
trajectory; ``TimeStep.alive[i]`` is False for the ``fall_downtime ≥ 1`` steps it is down and
True again from its respawn on. So a learner sees ``alive`` True on the step it acts and
falls, and ``final_alive`` False after it: MA-POCA's posthumous case (its bootstrap from the
team's value), and for independent learners the end of that agent's trajectory. No core field
is added.

Rewards (``reward=``): the seed's group reward (``"group"``, every robot receives the same)

    r = −fall_penalty · (falls this step) + shaping_scale · mean_acting(s_i)
        + delivery_reward · (deliveries this step)

and its per-agent variant (``"individual"``, the seed's PPO runs): robot ``i`` receives
``−fall_penalty · fell_i + shaping_scale · s_i + delivery_reward · deliveries``. The shaping
term of an acting robot is the seed's facing × velocity-matching product in ``[0, 1]``:

    s_i = (cos(heading_i, u_i) + 1) / 2 · (1 − (min(|v_i − v*_i|, |v*|) / |v*|)²)²

with ``u_i`` the unit vector from the robot to its aim point (the centre of the nearest
target not yet delivered; a carrier aims at its nearest goal), ``v*_i = goal_speed ·
robot_speed · u_i`` and ``v_i`` the robot's displacement over the step.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from spacemarl.core.env import MultiAgentEnv, agent_specific_state
from spacemarl.core.faults import FaultParams, corrupt_readings, sample_faults, still_alive
from spacemarl.core.params import check_choice, check_int, param, validate_fields
from spacemarl.core.spaces import Box
from spacemarl.core.types import TimeStep

Array = jax.Array

REWARDS: tuple[str, ...] = ("group", "individual")
SPAWN_GRID = 4  # targets start in distinct cells of a 4 × 4 grid over spawn_box
MAX_TARGETS = SPAWN_GRID * SPAWN_GRID
OWN_FEATURES = 6  # x / L, y / L, cos θ, sin θ, forward and lateral velocity / robot_speed
TARGET_FEATURES = 6  # target offset (2), target → goal offset (2), robots needed / N, active
MATE_FEATURES = 5  # teammate offset (2), relative heading cos, sin, alive
STATE_OWN = 7  # x / L, y / L, cos θ, sin θ, velocity / robot_speed (2), alive
NEEDED_CLIP = 2.0  # observed robots needed / N (a target needing more than 2 N shows as 2)
VELOCITY_CLIP = 3.0  # observed velocities in robot speeds (contacts can shove a robot faster)
EPS = 1e-9
ARRAY_FIELDS = (
    "target_size",
    "target_friction",
    "spawn_box",
    "goal_rects",
    "goal_shift",
    "start_poses",
)


@struct.dataclass
class PushParams(FaultParams):
    """Numeric parameters of push-v0 (every field vmappable; ranges checked on creation).

    Lengths are arena units (the seed's arena is 100 × 100), speeds are per step, forces are in
    units of one robot's full push ``f_max``. Array fields have one row per robot (``N``),
    target (``M``) or goal (``G``). The fault fields come from
    :class:`~spacemarl.core.faults.FaultParams`. Build them with :meth:`PushEnv.make_params`.
    """

    arena_size: float = param(100.0, "side L of the walled square arena", low=10.0)
    robot_radius: float = param(2.5, "radius r of a robot's disc", low=0.0, low_open=True)
    robot_speed: float = param(
        1.0, "distance a robot drives in one step at forward = 1", low=0.0, low_open=True
    )
    turn_rate: float = param(
        0.25, "heading change (rad) in one step at turn = ±1", low=0.0, high=math.pi
    )
    target_size: Any = param(
        np.array([[20.0, 1.0]], np.float32), "(M, 2) width and height of each target", low=0.1
    )
    target_friction: Any = param(
        np.array([1.5], np.float32),
        "(M,) static friction of each target in robot pushes (n − 1/2: n robots move it)",
        low=0.0,
    )
    target_mobility: float = param(
        2.0,
        "target speed per unit of push above friction, in robot speeds (capped at 1)",
        low=0.0,
        low_open=True,
    )
    spawn_box: Any = param(
        np.array([15.0, 10.0, 85.0, 90.0], np.float32),
        "(4,) x0, y0, x1, y1 of the box target centres are drawn in",
        low=0.0,
    )
    goal_rects: Any = param(
        np.array([[0.0, 0.0, 100.0, 5.0], [0.0, 95.0, 100.0, 100.0]], np.float32),
        "(G, 4) x0, y0, x1, y1 of each goal region before its shift",
        low=0.0,
    )
    goal_shift: Any = param(
        np.zeros((2, 2), np.float32),
        "(G, 2) each goal moves by a uniform offset in ±this (x, y) per episode",
        low=0.0,
    )
    goal_mirror_prob: float = param(
        0.0, "probability the goals are mirrored left-right for an episode", low=0.0, high=1.0
    )
    start_poses: Any = param(
        np.array([[40.0, 50.0, 0.0], [60.0, 50.0, math.pi]], np.float32),
        "(N, 3) x, y, heading of each robot's start pose (also where a fallen robot respawns)",
        low=-10.0 * math.pi,
    )
    start_jitter: float = param(
        0.0, "start positions move by a uniform offset in ±this per episode", low=0.0
    )
    heading_jitter: float = param(
        0.0, "start headings turn by a uniform angle in ±this (rad) per episode", low=0.0
    )
    contact_margin: float = param(
        0.25, "a robot within this gap of a target touches (and can push) it", low=0.0
    )
    fall_speed: float = param(
        0.75,
        "a robot driving into another faster than this (in robot speeds) falls",
        low=0.0,
        high=math.inf,
    )
    pin_depth: float = param(
        0.5,
        "a robot overlapping a body by more than this after the contacts falls",
        low=0.0,
        high=math.inf,
    )
    stumble_prob: float = param(
        0.0, "probability an acting robot falls at random in a step", low=0.0, high=1.0
    )
    fall_downtime: int = param(
        1, "steps a fallen robot is down (alive False) before it acts again", low=1, high=10_000
    )
    fall_penalty: float = param(1.0, "reward −this per fall (the seed's −1)", low=0.0)
    delivery_reward: float = param(100.0, "reward per delivered target (the seed's +100)", low=0.0)
    shaping_scale: float = param(
        1.0, "weight of the facing × velocity-matching shaping term", low=0.0
    )
    goal_speed: float = param(
        1.0,
        "speed of the velocity goal, in robot speeds (the seed's target walking speed)",
        low=0.0,
        low_open=True,
    )


@struct.dataclass
class PushState:
    """State of one episode.

    Attributes:
        pose: ``(N, 3) float32`` x, y, heading of each robot.
        velocity: ``(N, 2) float32`` each robot's displacement over the last step (0 at reset
            and after a respawn).
        start: ``(N, 3) float32`` this episode's start poses (where fallen robots respawn).
        working: ``(N,) bool`` not removed by a fault (removal is for good).
        fail_step: ``(N,) int32`` the fault model's failure step.
        down_until: ``(N,) int32`` a fallen robot acts again from this time on.
        targets: ``(M, 2) float32`` target centres.
        active: ``(M,) bool`` targets still in the arena (False once delivered and removed).
        carrier: ``(M,) int32`` the robot carrying each target (``attach``), −1 for none.
        goals: ``(G, 4) float32`` this episode's goal regions (x0, y0, x1, y1).
        deliveries: ``() int32`` targets delivered this episode.
        falls: ``() int32`` falls this episode.
        time: ``() int32`` steps taken.
    """

    pose: Array
    velocity: Array
    start: Array
    working: Array
    fail_step: Array
    down_until: Array
    targets: Array
    active: Array
    carrier: Array
    goals: Array
    deliveries: Array
    falls: Array
    time: Array


@struct.dataclass
class PushMetrics:
    """Per-step metrics; on the step that ends an episode they describe that episode.

    Attributes:
        deliveries: ``() int32`` targets delivered so far this episode.
        falls: ``() int32`` robot falls so far this episode.
        delivered: ``() bool`` at least one target was delivered this episode.
        targets_left: ``() int32`` targets still in the arena.
        robots_working: ``() int32`` robots not removed by a fault.
    """

    deliveries: Array
    falls: Array
    delivered: Array
    targets_left: Array
    robots_working: Array


# -- geometry (pure functions, shared by the step, the heuristic and the tests) ---------------
# Each is jitted: inside a jitted step it is inlined, and called eagerly (check_env's eager
# step) it runs as one compiled program instead of dozens of dispatched operations.


def symmetric_draw(key: Array, shape: tuple[int, ...], scale: Array | float) -> Array:
    """``shape`` offsets uniform in ``±scale`` (``scale`` broadcast to ``shape``); zeros without
    a draw when every scale is 0 (a ``cond`` on unbatched parameters skips the random bits,
    the step's main cost after the physics)."""

    def draw(k: Array) -> Array:
        return jax.random.uniform(k, shape, minval=-1.0, maxval=1.0) * scale

    def zeros(k: Array) -> Array:
        return jnp.zeros(shape, jnp.float32)

    return jax.lax.cond(jnp.any(jnp.asarray(scale) > 0), draw, zeros, key)


def bernoulli_draw(key: Array, shape: tuple[int, ...], prob: Array | float) -> Array:
    """``shape`` booleans True with probability ``prob``; all False without a draw when
    ``prob`` is 0."""

    def draw(k: Array) -> Array:
        return jax.random.uniform(k, shape) < prob

    def never(k: Array) -> Array:
        return jnp.zeros(shape, bool)

    return jax.lax.cond(jnp.asarray(prob) > 0, draw, never, key)


@jax.jit
def disc_rect_contact(
    centres: Array, radius: Array | float, rect_centres: Array, half: Array
) -> tuple[Array, Array]:
    """Contact of discs with axis-aligned rectangles.

    Args:
        centres: ``(N, 2)`` disc centres; radius: ``()`` their radius.
        rect_centres: ``(M, 2)``; half: ``(M, 2)`` half width and height.

    Returns:
        ``penetration (N, M)`` (radius minus the gap; > 0 overlapping) and ``normal (N, M, 2)``
        the unit vector from the rectangle towards the disc (for a centre inside the
        rectangle, out through the nearest side).
    """
    d = centres[:, None, :] - rect_centres[None, :, :]  # (N, M, 2)
    closest = jnp.clip(d, -half[None], half[None])
    gap = d - closest
    dist = jnp.linalg.norm(gap, axis=-1)
    outside = dist > 1e-6
    depth = half[None] - jnp.abs(d)  # (N, M, 2) distance to each pair of sides, inside
    x_side = depth[..., 0] <= depth[..., 1]
    sign = jnp.where(d >= 0, 1.0, -1.0)
    inside_normal = jnp.where(
        x_side[..., None],
        jnp.stack([sign[..., 0], jnp.zeros_like(dist)], -1),
        jnp.stack([jnp.zeros_like(dist), sign[..., 1]], -1),
    )
    normal = jnp.where(outside[..., None], gap / jnp.maximum(dist, EPS)[..., None], inside_normal)
    penetration = jnp.where(outside, radius - dist, radius + jnp.min(depth, axis=-1))
    return penetration, normal


@jax.jit
def disc_overlaps(centres: Array, radius: Array | float, present: Array) -> tuple[Array, Array]:
    """Pairwise overlaps of equal discs.

    Args:
        centres: ``(N, 2)``; radius: ``()``; present: ``(N,) bool`` discs that take part.

    Returns:
        ``overlap (N, N)`` (``2r − distance``, 0 where apart, absent or ``i = j``) and
        ``direction (N, N, 2)`` the unit vector from disc ``j`` to disc ``i`` (coincident
        centres: ±x by index, so the pair still separates).
    """
    n = centres.shape[0]
    d = centres[:, None, :] - centres[None, :, :]
    dist = jnp.linalg.norm(d, axis=-1)
    idx = jnp.arange(n)
    fallback = jnp.sign(idx[:, None] - idx[None, :]).astype(jnp.float32)
    direction = jnp.where(
        (dist > 1e-6)[..., None],
        d / jnp.maximum(dist, EPS)[..., None],
        jnp.stack([fallback, jnp.zeros_like(fallback)], -1),
    )
    pair = present[:, None] & present[None, :] & ~jnp.eye(n, dtype=bool)
    overlap = jnp.where(pair, jnp.maximum(2.0 * radius - dist, 0.0), 0.0)
    return overlap, direction


@jax.jit
def rects_overlap(c1: Array, h1: Array, c2: Array, h2: Array) -> Array:
    """``(A, B) bool`` rectangles ``c1 (A, 2), h1 (A, 2)`` and ``c2 (B, 2), h2 (B, 2)`` (centres
    and half sizes) overlap with positive area."""
    gap = jnp.abs(c1[:, None] - c2[None]) - (h1[:, None] + h2[None])
    return jnp.all(gap < 0.0, axis=-1)


@jax.jit
def goal_point(points: Array, goals: Array) -> Array:
    """``(K, 2)`` the point of the nearest goal region (``goals (G, 4)``) to each of
    ``points (K, 2)``."""
    lo, hi = goals[None, :, :2], goals[None, :, 2:]
    near = jnp.clip(points[:, None], lo, hi)  # (K, G, 2)
    dist = jnp.linalg.norm(near - points[:, None], axis=-1)
    best = jnp.argmin(dist, axis=-1)
    return jnp.take_along_axis(near, best[:, None, None], axis=1)[:, 0]


@jax.jit
def shaping_reward(heading: Array, velocity: Array, aim: Array, goal_speed: Array | float) -> Array:
    """The seed's per-robot shaping ``facing × velocity match`` in ``[0, 1]``.

    Args:
        heading: ``(N, 2)`` unit heading vectors.
        velocity: ``(N, 2)`` actual velocities (per step).
        aim: ``(N, 2)`` unit vectors towards each robot's aim point.
        goal_speed: ``()`` the velocity goal's speed (per step, > 0).

    Returns:
        ``(N,)``: ``(cos + 1) / 2 · (1 − (min(|v − v*|, |v*|) / |v*|)²)²`` with
        ``v* = goal_speed · aim``.
    """
    facing = (jnp.sum(heading * aim, axis=-1) + 1.0) / 2.0
    delta = jnp.linalg.norm(velocity - goal_speed * aim, axis=-1)
    delta = jnp.clip(delta, 0.0, goal_speed) / goal_speed
    return facing * (1.0 - delta**2) ** 2


def robots_needed(friction: Array) -> Array:
    """``(M,)`` the fewest robots whose full pushes (``1`` each) exceed ``friction``."""
    return jnp.floor(friction) + 1.0


class PushEnv(MultiAgentEnv[PushState, PushParams]):
    """Robots push targets too heavy for one of them to goal regions (seed 003); see the
    module docstring for the physics, the falls and the rewards.

    Args:
        num_agents: robots N.
        n_targets: targets M (at most 16: they start in distinct cells of a 4 × 4 grid).
        n_goals: goal regions G.
        max_steps: the episode's time limit.
        reward: ``"group"`` (one team reward, the seed's MA-POCA runs) or ``"individual"``
            (each robot its own fall and shaping terms, the seed's PPO runs).
        respawn_targets: a delivered target respawns in ``spawn_box`` (True) or is removed,
            the episode ending when all are delivered (False).
        attach: a touched target attaches to the robot and follows it (the seed's ball to
            goal).
        contact_iterations: rounds of positional correction per step.

    Observation of robot ``i`` (``6 + 6 M + 5 (N − 1)``, offsets in its own frame, / L):
    ``[x / L, y / L, cos θ, sin θ, forward and lateral velocity / robot_speed]``, then per
    target ``[offset to its centre (2), offset from it to its nearest goal point (2),
    robots needed / N (at most 2), active]`` (zeros for a delivered one), then per teammate
    ``[offset (2), cos and sin of its heading relative to i's, alive]``. Actions:
    ``(forward, turn) ∈ [−1, 1]²``.
    """

    name = "push"
    supports_render = True

    def __init__(
        self,
        num_agents: int = 2,
        n_targets: int = 1,
        n_goals: int = 2,
        max_steps: int = 500,
        reward: str = "group",
        respawn_targets: bool = True,
        attach: bool = False,
        contact_iterations: int = 4,
    ) -> None:
        check_int("PushEnv", "num_agents", num_agents, 1, 64)
        check_int("PushEnv", "n_targets", n_targets, 1, MAX_TARGETS)
        check_int("PushEnv", "n_goals", n_goals, 1, 64)
        check_int("PushEnv", "max_steps", max_steps, 1, 1_000_000)
        check_choice("PushEnv", "reward", reward, REWARDS)
        check_choice("PushEnv", "respawn_targets", respawn_targets, (True, False))
        check_choice("PushEnv", "attach", attach, (True, False))
        check_int("PushEnv", "contact_iterations", contact_iterations, 1, 64)
        self.num_agents = num_agents
        self.n_targets = n_targets
        self.n_goals = n_goals
        self.max_steps = max_steps
        self.reward = reward
        self.respawn_targets = bool(respawn_targets)
        self.attach = bool(attach)
        self.contact_iterations = contact_iterations

    # -- parameters ------------------------------------------------------------------------
    def default_params(self) -> PushParams:
        """Default parameters for this environment's sizes (see :func:`default_fields`)."""
        return self.make_params()

    def make_params(self, **fields: Any) -> PushParams:
        """Validated ``PushParams``: :func:`default_fields` for this environment's sizes, then
        ``fields``.

        Raises:
            ValueError: an unknown field, a value outside its range, or an array field of
                the wrong shape (named).
        """
        names = {f.name for f in dataclasses.fields(PushParams)}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(
                f"PushParams has no field(s) {sorted(unknown)}; fields: {sorted(names)}"
            )
        merged = {**default_fields(self.num_agents, self.n_targets, self.n_goals), **fields}
        # checked in float64 (a value beyond float32's range is refused by name, not cast to
        # inf first), then stored as float32
        for name in ARRAY_FIELDS:
            if name in merged:
                merged[name] = np.asarray(merged[name], np.float64)
        params = PushParams(**merged)
        self.validate_params(params)
        arrays: dict[str, Any] = {
            name: np.asarray(getattr(params, name), np.float32) for name in ARRAY_FIELDS
        }
        return dataclasses.replace(params, **arrays)

    def validate_params(self, params: PushParams) -> None:
        """Raise ``ValueError`` naming the field, value and allowed range of a bad parameter."""
        validate_fields(params)
        n, m, g = self.num_agents, self.n_targets, self.n_goals
        shapes = {
            "target_size": (m, 2),
            "target_friction": (m,),
            "spawn_box": (4,),
            "goal_rects": (g, 4),
            "goal_shift": (g, 2),
            "start_poses": (n, 3),
        }
        for name, want in shapes.items():
            got = np.shape(getattr(params, name))
            if got != want:
                raise ValueError(f"PushParams.{name} has shape {got}; expected {want}")
        size = float(params.arena_size)
        box = np.asarray(params.spawn_box)
        if not (0 <= box[0] <= box[2] <= size and 0 <= box[1] <= box[3] <= size):
            raise ValueError(
                f"PushParams.spawn_box = {box.tolist()} must satisfy 0 ≤ x0 ≤ x1 ≤ L and "
                f"0 ≤ y0 ≤ y1 ≤ L (arena_size L = {size:g})"
            )
        rects = np.asarray(params.goal_rects)
        shift = np.asarray(params.goal_shift)
        lo, hi = rects[:, :2] - shift, rects[:, 2:] + shift
        if np.any(rects[:, 2:] <= rects[:, :2]) or np.any(lo < 0) or np.any(hi > size):
            raise ValueError(
                f"PushParams.goal_rects = {rects.tolist()} with goal_shift = {shift.tolist()}: "
                f"each goal needs x0 < x1, y0 < y1 and must stay inside [0, {size:g}]² when "
                "shifted"
            )
        starts = np.asarray(params.start_poses)[:, :2]
        radius = float(params.robot_radius)
        if np.any(starts < radius) or np.any(starts > size - radius):
            raise ValueError(
                f"PushParams.start_poses = {starts.tolist()}: every start must lie in "
                f"[r, L − r]² = [{radius:g}, {size - radius:g}]²"
            )
        largest = np.asarray(params.target_size).max(axis=0)
        if np.any(largest >= size):
            raise ValueError(
                f"PushParams.target_size = {np.asarray(params.target_size).tolist()}: a target "
                f"must be smaller than the arena (arena_size {size:g})"
            )

    # -- specs -----------------------------------------------------------------------------
    @property
    def obs_dim(self) -> int:
        """Width of one robot's observation: ``6 + 6 M + 5 (N − 1)``."""
        return (
            OWN_FEATURES + TARGET_FEATURES * self.n_targets + MATE_FEATURES * (self.num_agents - 1)
        )

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-entry ``(low, high)`` of one observation, ``(obs_dim,)`` each."""
        own_lo = [0.0, 0.0, -1.0, -1.0, -VELOCITY_CLIP, -VELOCITY_CLIP]
        own_hi = [1.0, 1.0, 1.0, 1.0, VELOCITY_CLIP, VELOCITY_CLIP]
        target_lo = [-2.0, -2.0, -2.0, -2.0, 0.0, 0.0]
        target_hi = [2.0, 2.0, 2.0, 2.0, NEEDED_CLIP, 1.0]
        mate_lo, mate_hi = [-2.0, -2.0, -1.0, -1.0, 0.0], [2.0, 2.0, 1.0, 1.0, 1.0]
        low = own_lo + target_lo * self.n_targets + mate_lo * (self.num_agents - 1)
        high = own_hi + target_hi * self.n_targets + mate_hi * (self.num_agents - 1)
        return np.array(low, np.float32), np.array(high, np.float32)

    def observation_spec(self, params: PushParams) -> Box:
        """``Box`` of one robot's observation ``(obs_dim,)`` (see the class docstring)."""
        low, high = self.observation_bounds()
        return Box(low, high, (self.obs_dim,))

    def action_spec(self, params: PushParams) -> Box:
        """``(forward, turn) ∈ [−1, 1]²``."""
        return Box(-1.0, 1.0, (2,))

    def alive(self, state: PushState) -> Array:
        """``(N,) bool`` robots that act on ``state``: working and not down after a fall."""
        return state.working & (state.time >= state.down_until)

    def global_state(self, state: PushState, params: PushParams) -> Array:
        """``(N, 7 + 6 N + 6 M + 4 G + 1)``: robot ``i``'s own ``[x / L, y / L, cos θ, sin θ,
        velocity / robot_speed (2), alive]``, then, shared by every row, each robot's ``[x / L,
        y / L, cos θ, sin θ, alive, working]``, each target's ``[x / L, y / L, width / L,
        height / L, robots needed / N, active]``, each goal's ``[x0, y0, x1, y1] / L`` and the
        elapsed share of the time limit."""
        size = params.arena_size
        alive = self.alive(state).astype(jnp.float32)
        trig = jnp.stack([jnp.cos(state.pose[:, 2]), jnp.sin(state.pose[:, 2])], -1)
        vel = jnp.clip(state.velocity / params.robot_speed, -VELOCITY_CLIP, VELOCITY_CLIP)
        own = jnp.concatenate([state.pose[:, :2] / size, trig, vel, alive[:, None]], -1)
        robots = jnp.concatenate(
            [state.pose[:, :2] / size, trig, alive[:, None], state.working[:, None]], -1
        )
        needed = robots_needed(params.target_friction) / self.num_agents
        targets = jnp.concatenate(
            [
                state.targets / size,
                params.target_size / size,
                needed[:, None],
                state.active[:, None],
            ],
            -1,
        )
        shared = jnp.concatenate(
            [
                robots.reshape(-1),
                targets.reshape(-1),
                (state.goals / size).reshape(-1),
                (state.time / self.max_steps)[None],
            ]
        ).astype(jnp.float32)
        return agent_specific_state(own.astype(jnp.float32), shared)

    def team_state(self, global_state: Array, params: PushParams) -> Array:
        """``(6 N + 6 M + 4 G + 1,)``: the shared part of the rows (every row repeats it)."""
        return global_state[0, STATE_OWN:]

    # -- episodes --------------------------------------------------------------------------
    def spawn_targets(self, key: Array, params: PushParams) -> Array:
        """``(M, 2)`` target centres: one target uniform in ``spawn_box``; several in distinct
        cells of a 4 × 4 grid over it (uniform within the part of the cell a target fits in),
        so targets never start overlapping when each fits its cell."""
        if self.n_targets == 1:
            return self._respawn(key, params)
        k_cell, k_jit = jax.random.split(key)
        box = params.spawn_box
        cells = jax.random.permutation(k_cell, MAX_TARGETS)[: self.n_targets]
        cell_size = (box[2:] - box[:2]) / SPAWN_GRID
        ij = jnp.stack([cells % SPAWN_GRID, cells // SPAWN_GRID], -1).astype(jnp.float32)
        centre = box[:2] + (ij + 0.5) * cell_size
        room = jnp.maximum(cell_size - params.target_size, 0.0) / 2.0
        offset = jax.random.uniform(k_jit, (self.n_targets, 2), minval=-1.0, maxval=1.0)
        return self._inside(centre + offset * room, params)

    def _inside(self, centres: Array, params: PushParams) -> Array:
        """Target centres clipped so each rectangle lies inside the walls."""
        half = params.target_size / 2.0
        return jnp.clip(centres, half, params.arena_size - half)

    def reset_env(self, key: Array, params: PushParams) -> tuple[PushState, TimeStep]:
        """Start poses (jittered), goals (shifted, maybe mirrored), targets in distinct
        cells, faults drawn; nobody is down."""
        k_faults, k_start, k_turn, k_goal, k_mirror, k_targets, k_obs = jax.random.split(key, 7)
        n = self.num_agents
        working, fail_step = sample_faults(k_faults, params, n, self.max_steps)
        size, radius = params.arena_size, params.robot_radius
        jitter = symmetric_draw(k_start, (n, 2), params.start_jitter)
        xy = jnp.clip(params.start_poses[:, :2] + jitter, radius, size - radius)
        turn = symmetric_draw(k_turn, (n,), params.heading_jitter)
        start = jnp.concatenate([xy, (params.start_poses[:, 2] + turn)[:, None]], -1)
        start = start.astype(jnp.float32)
        shift = jnp.tile(symmetric_draw(k_goal, (self.n_goals, 2), params.goal_shift), (1, 2))
        goals = params.goal_rects + shift
        mirror = bernoulli_draw(k_mirror, (), params.goal_mirror_prob)
        mirrored = jnp.stack([size - goals[:, 2], goals[:, 1], size - goals[:, 0], goals[:, 3]], -1)
        goals = jnp.where(mirror, mirrored, goals).astype(jnp.float32)
        state = PushState(
            pose=start,
            velocity=jnp.zeros((n, 2), jnp.float32),
            start=start,
            working=working,
            fail_step=fail_step,
            down_until=jnp.zeros((n,), jnp.int32),
            targets=self.spawn_targets(k_targets, params).astype(jnp.float32),
            active=jnp.ones((self.n_targets,), bool),
            carrier=jnp.full((self.n_targets,), -1, jnp.int32),
            goals=goals,
            deliveries=jnp.int32(0),
            falls=jnp.int32(0),
            time=jnp.int32(0),
        )
        reward = jnp.zeros((n,), jnp.float32)
        return state, self._timestep(k_obs, state, reward, jnp.asarray(False), params)

    # -- dynamics --------------------------------------------------------------------------
    def target_pushes(
        self, proposed: Array, heading: Array, forward: Array, state: PushState, params: PushParams
    ) -> Array:
        """``(M, 2)`` the summed push on each target (in robot pushes) from robots at their
        proposed positions: ``Σ_i max(0, forward_i · heading_i · n_ik) n_ik`` over robots
        touching target ``k`` (``n_ik`` the unit normal from robot ``i`` into ``k``)."""
        half = params.target_size / 2.0
        pen, normal = disc_rect_contact(proposed, params.robot_radius, state.targets, half)
        free = state.active & (state.carrier < 0)
        touch = (pen > -params.contact_margin) & state.working[:, None] & free[None]
        into = -normal  # robot → target
        push = jnp.maximum(forward[:, None] * jnp.sum(heading[:, None] * into, -1), 0.0)
        push = jnp.where(touch, push, 0.0)
        return jnp.sum(push[..., None] * into, axis=0)

    def move_targets(self, force: Array, state: PushState, params: PushParams) -> Array:
        """``(M, 2)`` target centres after the pushes ``force (M, 2)``: quasi-static motion
        above the static friction, inside the walls, a move onto another target cancelled."""
        magnitude = jnp.linalg.norm(force, axis=-1)
        excess = jnp.maximum(magnitude - params.target_friction, 0.0)
        speed = jnp.minimum(params.target_mobility * excess, 1.0) * params.robot_speed
        moved = state.targets + (speed / jnp.maximum(magnitude, EPS))[:, None] * force
        moved = self._inside(moved, params)
        half = params.target_size / 2.0
        others = (
            state.active[:, None] & state.active[None, :] & ~jnp.eye(self.n_targets, dtype=bool)
        )
        before = rects_overlap(state.targets, half, state.targets, half) & others
        after = rects_overlap(moved, half, state.targets, half) & others
        blocked = jnp.any(after & ~before, axis=-1)
        moved = jnp.where(blocked[:, None], state.targets, moved)
        return jnp.where((state.active & (state.carrier < 0))[:, None], moved, state.targets)

    def resolve_contacts(
        self,
        positions: Array,
        present: Array,
        targets: Array,
        solid: Array,
        params: PushParams,
    ) -> tuple[Array, Array]:
        """Positional correction of the ``present (N,)`` robots at ``positions (N, 2)``
        against each other, the ``solid (M,)`` targets at ``targets (M, 2)`` and the walls,
        ``contact_iterations`` rounds; returns the positions and ``(N,)`` each robot's deepest
        remaining overlap (0 for absent robots, which are not moved)."""
        radius, size = params.robot_radius, params.arena_size
        half = params.target_size / 2.0

        def robot_contacts(pos: Array) -> tuple[Array, Array]:
            return disc_overlaps(pos, radius, present)

        def target_contacts(pos: Array) -> tuple[Array, Array]:
            pen, normal = disc_rect_contact(pos, radius, targets, half)
            pen = jnp.where(solid[None, :] & present[:, None], jnp.maximum(pen, 0.0), 0.0)
            return pen, normal

        def one_round(_round: int, pos: Array) -> Array:
            rr, direction = robot_contacts(pos)
            pos = pos + 0.5 * jnp.sum(rr[..., None] * direction, axis=1)
            pen, normal = target_contacts(pos)
            pos = pos + jnp.sum(pen[..., None] * normal, axis=1)
            return jnp.where(present[:, None], jnp.clip(pos, radius, size - radius), pos)

        positions = jax.lax.fori_loop(0, self.contact_iterations, one_round, positions)
        rr, _ = robot_contacts(positions)
        pen, _ = target_contacts(positions)
        deepest = jnp.maximum(jnp.max(rr, axis=1, initial=0.0), jnp.max(pen, axis=1, initial=0.0))
        return positions, deepest

    def step_env(
        self, key: Array, state: PushState, actions: Array, params: PushParams
    ) -> tuple[PushState, TimeStep]:
        """One step: control, pushes, contacts, falls, faults, deliveries (module docstring)."""
        k_stumble, k_spawn, k_obs = jax.random.split(key, 3)
        time = state.time + 1
        acting = self.alive(state)
        act = jnp.clip(actions.astype(jnp.float32), -1.0, 1.0)
        forward = jnp.where(acting, act[:, 0], 0.0)
        turn = jnp.where(acting, act[:, 1], 0.0)
        theta = state.pose[:, 2] + turn * params.turn_rate
        theta = jnp.mod(theta + jnp.pi, 2.0 * jnp.pi) - jnp.pi
        heading = jnp.stack([jnp.cos(theta), jnp.sin(theta)], -1)
        old = state.pose[:, :2]
        proposed = old + heading * (forward * params.robot_speed)[:, None]

        # pushes move the targets first (quasi-static: the robots' intent decides)
        force = self.target_pushes(proposed, heading, forward, state, params)
        targets = self.move_targets(force, state, params)
        solid = state.active & (state.carrier < 0)
        positions, deepest = self.resolve_contacts(proposed, state.working, targets, solid, params)

        # falls: ramming a teammate, pinned, or a random stumble
        rr_now, _ = disc_overlaps(proposed, params.robot_radius, state.working)
        toward = old[None, :, :] - old[:, None, :]  # (N, N, 2) i → j
        toward = toward / jnp.maximum(jnp.linalg.norm(toward, axis=-1), EPS)[..., None]
        approach = forward[:, None] * jnp.sum(heading[:, None] * toward, -1)
        rams = jnp.any((rr_now > 0.0) & (approach > params.fall_speed), axis=1)
        pinned = deepest > params.pin_depth
        stumble = bernoulli_draw(k_stumble, (self.num_agents,), params.stumble_prob)
        working = still_alive(state.working, state.fail_step, time)
        fell = acting & working & (rams | pinned | stumble)

        velocity = positions - old
        new_pose = jnp.concatenate([positions, theta[:, None]], -1)
        new_pose = jnp.where(fell[:, None], state.start, new_pose)
        new_velocity = jnp.where(fell[:, None], 0.0, velocity)
        down_until = jnp.where(fell, time + params.fall_downtime, state.down_until)

        # carrying (attach): pick up on touch, drop when the carrier falls or is removed
        carrier = state.carrier
        if self.attach:
            half = params.target_size / 2.0
            pen, _ = disc_rect_contact(positions, params.robot_radius, targets, half)
            touch = (pen > -params.contact_margin) & (acting & ~fell)[:, None]
            first = jnp.argmax(touch, axis=0).astype(jnp.int32)
            pick = state.active & (carrier < 0) & jnp.any(touch, axis=0)
            carrier = jnp.where(pick, first, carrier)
            safe = jnp.maximum(carrier, 0)
            keeps = (carrier >= 0) & working[safe] & ~fell[safe]
            targets = jnp.where(keeps[:, None], positions[safe], targets)
            carrier = jnp.where(keeps, carrier, -1)

        # deliveries
        half = params.target_size / 2.0
        g_centre = (state.goals[:, :2] + state.goals[:, 2:]) / 2.0
        g_half = (state.goals[:, 2:] - state.goals[:, :2]) / 2.0
        on_goal = jnp.any(rects_overlap(targets, half, g_centre, g_half), axis=-1)
        delivered = state.active & on_goal
        if self.attach:  # the seed's ball counts only once it is carried to the goal
            delivered = delivered & (carrier >= 0)
        n_delivered = jnp.sum(delivered).astype(jnp.int32)

        # rewards (before delivered targets leave: the aim is where the robot was heading)
        aim = self.aim_points(positions, targets, state.active, carrier, state.goals)
        to_aim = aim - positions
        unit = to_aim / jnp.maximum(jnp.linalg.norm(to_aim, axis=-1), EPS)[:, None]
        shaping = shaping_reward(heading, velocity, unit, params.goal_speed * params.robot_speed)
        shaping = jnp.where(acting, shaping, 0.0)
        n_fell = jnp.sum(fell).astype(jnp.int32)
        bonus = params.delivery_reward * n_delivered
        if self.reward == "group":
            mean_shaping = jnp.sum(shaping) / jnp.maximum(jnp.sum(acting), 1)
            team = -params.fall_penalty * n_fell + params.shaping_scale * mean_shaping + bonus
            reward = jnp.full((self.num_agents,), team)
        else:
            reward = -params.fall_penalty * fell + params.shaping_scale * shaping + bonus

        if self.respawn_targets:
            fresh = self._respawn(k_spawn, params)
            targets = jnp.where(delivered[:, None], fresh, targets)
            active = state.active
        else:
            active = state.active & ~delivered
        carrier = jnp.where(delivered, -1, carrier)

        new = PushState(
            pose=new_pose.astype(jnp.float32),
            velocity=new_velocity.astype(jnp.float32),
            start=state.start,
            working=working,
            fail_step=state.fail_step,
            down_until=down_until.astype(jnp.int32),
            targets=targets.astype(jnp.float32),
            active=active,
            carrier=carrier.astype(jnp.int32),
            goals=state.goals,
            deliveries=state.deliveries + n_delivered,
            falls=state.falls + n_fell,
            time=time,
        )
        terminated = ~jnp.any(active)
        return new, self._timestep(k_obs, new, reward.astype(jnp.float32), terminated, params)

    def _respawn(self, key: Array, params: PushParams) -> Array:
        """``(M, 2)`` fresh centres uniform in ``spawn_box`` (for delivered targets)."""
        box = params.spawn_box
        u = jax.random.uniform(key, (self.n_targets, 2))
        return self._inside(box[:2] + u * (box[2:] - box[:2]), params)

    def aim_points(
        self, positions: Array, targets: Array, active: Array, carrier: Array, goals: Array
    ) -> Array:
        """``(N, 2)`` each robot's aim point for the shaping reward: the centre of the nearest
        active target that it does not carry; a carrier's nearest goal point (with no target
        left, the robot's own position: no facing term to earn)."""
        dist = jnp.linalg.norm(positions[:, None] - targets[None], axis=-1)  # (N, M)
        mine = carrier[None, :] == jnp.arange(self.num_agents)[:, None]
        free = active[None, :] & ~mine
        dist = jnp.where(free, dist, jnp.inf)
        nearest = jnp.argmin(dist, axis=-1)
        aim = targets[nearest]
        carrying = jnp.any(mine & active[None, :], axis=-1)
        aim = jnp.where(carrying[:, None], goal_point(positions, goals), aim)
        return jnp.where(jnp.any(free, axis=-1)[:, None] | carrying[:, None], aim, positions)

    # -- observations ----------------------------------------------------------------------
    def readings(self, state: PushState, params: PushParams) -> Array:
        """``(N, obs_dim)`` noise-free observations (see the class docstring)."""
        n, size = self.num_agents, params.arena_size
        theta = state.pose[:, 2]
        cos, sin = jnp.cos(theta), jnp.sin(theta)

        def ego(vec: Array) -> Array:
            """World vectors ``(N, K, 2)`` in each robot's frame (forward, left)."""
            fwd = vec[..., 0] * cos[:, None] + vec[..., 1] * sin[:, None]
            left = -vec[..., 0] * sin[:, None] + vec[..., 1] * cos[:, None]
            return jnp.stack([fwd, left], -1)

        vel = ego(state.velocity[:, None])[:, 0] / params.robot_speed
        own = jnp.concatenate(
            [
                state.pose[:, :2] / size,
                jnp.stack([cos, sin], -1),
                jnp.clip(vel, -VELOCITY_CLIP, VELOCITY_CLIP),
            ],
            -1,
        )
        pos = state.pose[:, :2]
        to_target = ego(
            jnp.broadcast_to(state.targets[None] - pos[:, None], (n, self.n_targets, 2))
        )
        to_goal = goal_point(state.targets, state.goals) - state.targets  # (M, 2)
        to_goal = ego(jnp.broadcast_to(to_goal[None], (n, self.n_targets, 2)))
        needed = jnp.minimum(robots_needed(params.target_friction) / n, NEEDED_CLIP)
        needed = jnp.broadcast_to(needed, (n, self.n_targets))
        active = jnp.broadcast_to(state.active.astype(jnp.float32), (n, self.n_targets))
        rows = jnp.concatenate(
            [to_target / size, to_goal / size, needed[..., None], active[..., None]], -1
        )
        rows = rows * active[..., None]
        others = (jnp.arange(n)[:, None] + jnp.arange(1, n)[None, :]) % n  # (N, N − 1)
        offset = ego(pos[others] - pos[:, None]) / size
        rel = theta[others] - theta[:, None]
        alive = self.alive(state).astype(jnp.float32)[others]
        mates = jnp.concatenate(
            [offset, jnp.cos(rel)[..., None], jnp.sin(rel)[..., None], alive[..., None]], -1
        )
        return jnp.concatenate([own, rows.reshape(n, -1), mates.reshape(n, -1)], -1).astype(
            jnp.float32
        )

    def _timestep(
        self, key: Array, state: PushState, reward: Array, terminated: Array, params: PushParams
    ) -> TimeStep:
        n = self.num_agents
        low, high = self.observation_bounds()
        alive = self.alive(state)
        obs = corrupt_readings(key, self.readings(state, params), alive, params, low, high)
        mask = jnp.ones((n, 1), bool)
        info = PushMetrics(
            deliveries=state.deliveries,
            falls=state.falls,
            delivered=state.deliveries > 0,
            targets_left=jnp.sum(state.active).astype(jnp.int32),
            robots_working=jnp.sum(state.working).astype(jnp.int32),
        )
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward,
            terminated=jnp.asarray(terminated),
            truncated=jnp.asarray(False),
            alive=alive,
            action_mask=mask,
            final_action_mask=mask,
            info=info,
        )

    def render(self, state: PushState, params: PushParams) -> np.ndarray:
        """An RGB frame ``(H, W, 3) uint8`` of ``state`` (outside jit)."""
        from spacemarl.envs.push.render import render_frame

        return render_frame(self, params, [state])


def default_fields(num_agents: int, n_targets: int, n_goals: int) -> dict[str, Any]:
    """Array parameters that fit the sizes: starts spread on a horizontal line across the
    middle facing up, targets of the seed's bar (20 × 1, two robots needed), goal strips at
    the bottom and top (more goals: further strips stacked between them)."""
    xs = np.linspace(20.0, 80.0, num_agents) if num_agents > 1 else np.array([50.0])
    starts = np.stack([xs, np.full(num_agents, 50.0), np.full(num_agents, math.pi / 2)], -1)
    strips = [[0.0, 0.0, 100.0, 5.0], [0.0, 95.0, 100.0, 100.0]]
    extra = np.linspace(20.0, 75.0, max(n_goals - 2, 0))
    strips += [[0.0, float(y), 100.0, float(y) + 5.0] for y in extra]
    return {
        "target_size": np.tile(np.array([[20.0, 1.0]], np.float32), (n_targets, 1)),
        "target_friction": np.full((n_targets,), 1.5, np.float32),
        "goal_rects": np.array(strips[:n_goals], np.float32),
        "goal_shift": np.zeros((n_goals, 2), np.float32),
        "start_poses": starts.astype(np.float32),
    }

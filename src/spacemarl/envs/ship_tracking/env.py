"""Ship tracking by a constellation of LEO satellites that can only tilt their cameras
(seed 004; SPEC §5).

A ship sails between ports of a ``W × H`` sea/land grid, one cell per step along a shortest
8-neighbour sea path (:mod:`~spacemarl.envs.ship_tracking.maps`). Each satellite's nadir moves
along a straight ground track at one cell per step; tracks wrap around the grid, which the
satellites see as a torus. A satellite cannot change its orbit: it only tilts its camera by
``(dx, dy) ∈ [−T, T]²`` cells, and its footprint is the square of half-width ``h`` around
``nadir + tilt`` (distances wrap, as the tracks do): it sees the ship when the ship's cell lies
in it (a cell only partly inside, on the rim of a footprint with fractional ``h`` or tilt, is
seen with the probability of the covered share). Coverage is the share of steps in which some
satellite sees the ship.

One step, in order: each alive satellite changes its tilt (discrete: stay, ±x or ±y by
``tilt_rate``; continuous: ``Δtilt = tilt_rate · clip(a, −1, 1)`` per axis), clipped to ``[−T, T]``;
the ship takes one hop towards its port (on reaching it, it picks the next port: the other one
when shuttling, a uniform other port in the random-ports experiment, and leaves on the next
step); the nadirs advance; cameras that are up and whose footprint holds the ship see it. The
team shares one reward: 1 if the ship is seen, less ``redundancy_cost`` per satellite beyond
the first that sees it and ``tilt_cost`` per cell of tilt change (L1, summed over the team).
Episodes end by truncation at ``max_steps`` (50, the seed's).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from spacemarl.core.env import MultiAgentEnv, agent_specific_state
from spacemarl.core.faults import FaultParams, corrupt_readings, sample_faults, still_alive
from spacemarl.core.params import check_choice, check_int, param, validate_fields
from spacemarl.core.spaces import Box, Discrete, ObservationEntities
from spacemarl.core.types import TimeStep
from spacemarl.envs.ship_tracking.maps import (
    DEFAULT_MAP,
    DEFAULT_SHUTTLE_PORTS,
    ShipMap,
    parse_map,
    random_map,
    routing_table,
)

Array = jax.Array

ACTION_TYPES = ("discrete", "continuous")
SHIP_ROUTES = ("shuttle", "random")
STAY, PLUS_X, MINUS_X, PLUS_Y, MINUS_Y = range(5)
ACTIONS: tuple[str, ...] = ("stay", "+x", "-x", "+y", "-y")
# tilt change (dx, dy) of each discrete action, in units of tilt_rate
TILT_MOVES = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], np.float32)

# Calibrated as SPEC §5 says (docs/envs/ship-tracking.md, calibrate.py): the tilt limit first
# (the oracle covers ≥ 95 % in exp. 1), then the footprint (random tilting 50.1 % ± 2 points).
CALIBRATED_TILT_LIMIT = 2.0
CALIBRATED_FOOTPRINT = 2.65


@struct.dataclass
class ShipTrackingParams(FaultParams):
    """Numeric parameters of ship tracking (every field vmappable).

    ``track_start`` and ``track_velocity`` default to the staggered constellation of
    :func:`default_tracks`; build parameters with :meth:`ShipTrackingEnv.make_params`, which
    fills them in and validates everything. The fault fields come from the shared
    :class:`~spacemarl.core.faults.FaultParams`: a failed satellite's camera sees nothing and it
    observes zeros; ``sensor_dropout`` and ``observation_noise`` act on the readings (never on
    the flags), a noisy reading clipped to the observation spec's range.
    """

    tilt_limit: float = param(
        CALIBRATED_TILT_LIMIT, "T: largest camera tilt per axis, in cells", low=0.0
    )
    footprint_half_width: float = param(
        CALIBRATED_FOOTPRINT,
        "h: the footprint is the square of cells within h of nadir + tilt (per axis)",
        low=0.0,
    )
    tilt_rate: float = param(
        1.0, "tilt change per unit action and step, in cells", low=0.0, low_open=True
    )
    redundancy_cost: float = param(
        0.0, "cost per satellite beyond the first that sees the ship in a step", low=0.0
    )
    tilt_cost: float = param(
        0.0, "cost per cell of tilt change (L1, summed over the team)", low=0.0
    )
    camera_dropout: float = param(
        0.0, "probability a satellite's camera is out for a step (sees nothing)", low=0.0, high=1.0
    )
    track_start: Any = param(
        np.zeros((0, 2), np.int32),
        "(N, 2) nadir cell (x, y) of each satellite at step 0 (default: staggered)",
        low=0,
    )
    track_velocity: Any = param(
        np.zeros((0, 2), np.int32),
        "(N, 2) ground-track velocity (dx, dy) in cells per step, entries in {-1, 0, 1}",
        low=-1,
        high=1,
    )


@struct.dataclass
class ShipTrackingState:
    """State of one episode.

    Attributes:
        ship: ``() int32`` the ship's cell ``y · W + x``.
        target: ``() int32`` the port the ship sails to.
        tilt: ``(N, 2) float32`` camera tilt ``(dx, dy)`` in cells.
        sees: ``(N,) bool`` satellites whose camera sees the ship in this state.
        map_index: ``() int32`` the episode's map (0 unless maps are random).
        report: ``(2,) int32`` the ship's cell ``(x, y)`` when last seen by any satellite.
        report_time: ``() int32`` the step of that report (−1: never seen).
        covered_steps: ``() int32`` steps so far in which the ship was seen.
        alive: ``(N,) bool``; fail_step: ``(N,) int32`` the shared fault model's draws.
        time: ``() int32`` steps taken.
    """

    ship: Array
    target: Array
    tilt: Array
    sees: Array
    map_index: Array
    report: Array
    report_time: Array
    covered_steps: Array
    alive: Array
    fail_step: Array
    time: Array


@struct.dataclass
class ShipTrackingMetrics:
    """Per-step metrics; on the step that ends an episode they describe that episode.

    Attributes:
        coverage: ``() float32`` share of the steps so far in which some satellite saw the
            ship (the seed's coverage once the episode ends; 0 at reset).
        covered: ``() bool`` the ship is seen in this state.
        watchers: ``() int32`` satellites seeing the ship in this state.
        covered_steps: ``() int32`` steps so far in which the ship was seen.
        length: ``() int32`` steps so far.
    """

    coverage: Array
    covered: Array
    watchers: Array
    covered_steps: Array
    length: Array


def default_tracks(num_agents: int, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The staggered default constellation: ``(N, 2)`` start nadirs and velocities.

    Two orbital planes (one for a single satellite), each a ground track running east along a
    row, the rows ``H / 2`` apart; the ``k`` satellites of a plane are ``W / k`` apart in phase
    and the second plane is shifted by half that spacing. For 4 satellites on 18 × 18: starts
    (0, 4), (9, 4), (4, 13), (13, 13), all moving (1, 0).
    """
    planes = 1 if num_agents == 1 else 2
    per_plane = -(-num_agents // planes)
    start = np.zeros((num_agents, 2), np.int32)
    for i in range(num_agents):
        plane, slot = i // per_plane, i % per_plane
        row = int(height / (2 * planes) + plane * height / planes)
        phase = int(slot * width / per_plane + plane * width / (2 * per_plane))
        start[i] = (phase % width, row % height)
    velocity = np.tile(np.array([[1, 0]], np.int32), (num_agents, 1))
    return start, velocity


def wrapped_offset(target: Any, centre: Any, size: Any) -> Array:
    """``target − centre`` on a torus of ``size`` cells per axis, in ``[−size/2, size/2)``.

    Shapes broadcast (e.g. ``(…, 2)`` coordinates with ``size = (W, H)``).
    """
    half = jnp.asarray(size, jnp.float32) / 2.0
    return jnp.mod(target - centre + half, jnp.asarray(size, jnp.float32)) - half


class ShipTrackingEnv(MultiAgentEnv[ShipTrackingState, ShipTrackingParams]):
    """Satellites tilt cameras to keep a ship in view (static settings as arguments).

    Args:
        num_agents: satellites N (the seed: 4).
        ship_route: ``shuttle`` (exp. 1: between the two ``shuttle_ports``, starting at the
            first) or ``random`` (exp. 2: from the red port, then a uniform other port each time
            it arrives).
        action_type: ``discrete`` (``Discrete(5)``: stay, +x, −x, +y, −y tilt) or
            ``continuous`` (``Box(−1, 1, (2,))``: the tilt change in units of ``tilt_rate``).
        communication: append to each observation the last ship position any satellite
            reported (a known flag, the position and the report's age).
        map_layout: ``default`` (the hand-made 18 × 18 map), ``random`` (each episode draws one
            of ``n_maps`` maps generated at construction from ``map_seed``) or the rows of a
            map (``.`` sea, ``#`` land, ``P`` port, ``R`` red port).
        n_maps, map_seed, map_size, n_ports: the random maps' pool size, seed, side and ports.
        shuttle_ports: the two ports of ``shuttle`` (default: the default map's exp-1 pair,
            ports 0 and 1 of other maps).
        max_steps: episode length (the seed: 50); episodes end only by truncation.
    """

    name = "ship_tracking"
    supports_render = True

    def __init__(
        self,
        num_agents: int = 4,
        ship_route: str = "shuttle",
        action_type: str = "discrete",
        communication: bool = False,
        map_layout: str | Sequence[str] = "default",
        n_maps: int = 16,
        map_seed: int = 0,
        map_size: int = 18,
        n_ports: int = 6,
        shuttle_ports: tuple[int, int] | None = None,
        max_steps: int = 50,
    ) -> None:
        owner = "ShipTrackingEnv"
        check_int(owner, "num_agents", num_agents, 1, 256)
        check_choice(owner, "ship_route", ship_route, SHIP_ROUTES)
        check_choice(owner, "action_type", action_type, ACTION_TYPES)
        check_choice(owner, "communication", communication, (True, False))
        check_int(owner, "max_steps", max_steps, 1, 1_000_000)
        if isinstance(map_layout, str):
            check_choice(owner, "map_layout", map_layout, ("default", "random"))
        if map_layout == "random":
            check_int(owner, "n_maps", n_maps, 1, 4096)
            check_int(owner, "map_size", map_size, 4, 128)
            check_int(owner, "n_ports", n_ports, 2, 64)
            rng = np.random.default_rng(map_seed)
            maps = [random_map(rng, map_size, map_size, n_ports) for _ in range(n_maps)]
        else:
            rows = DEFAULT_MAP if map_layout == "default" else tuple(map_layout)
            try:
                maps = [parse_map(rows)]
            except ValueError as err:
                raise ValueError(f"{owner}.map_layout: {err}") from err
        n_port = len(maps[0].ports)
        if shuttle_ports is None:
            shuttle_ports = DEFAULT_SHUTTLE_PORTS if map_layout == "default" else (0, 1)
        shuttle = tuple(shuttle_ports)
        if len(shuttle) != 2 or shuttle[0] == shuttle[1]:
            raise ValueError(
                f"{owner}.shuttle_ports = {shuttle_ports!r}: expected two different ports"
            )
        for p in shuttle:
            check_int(owner, "shuttle_ports[i]", p, 0, n_port - 1)
        self.num_agents = num_agents
        self.ship_route = ship_route
        self.action_type = action_type
        self.communication = communication
        self.map_layout = map_layout if isinstance(map_layout, str) else "custom"
        self.maps: tuple[ShipMap, ...] = tuple(maps)
        self.width, self.height = maps[0].width, maps[0].height
        self.n_ports = n_port
        self.shuttle_ports = (int(shuttle[0]), int(shuttle[1]))
        self.max_steps = max_steps
        # routing tables of every map, stacked (n_maps, P, H·W): the step is a look-up
        self.next_hop = np.stack([routing_table(m) for m in maps]).astype(np.int32)
        self.port_cells = np.stack([m.port_cells for m in maps]).astype(np.int32)
        self.land = np.stack([m.land.reshape(-1) for m in maps])
        n = num_agents
        self._peers = np.array([[j for j in range(n) if j != i] for i in range(n)], np.int32)
        self._peers = self._peers.reshape(n, n - 1)
        self._jit_reset = jax.jit(self._reset_impl)
        self._jit_step = jax.jit(self._step_impl)
        self._jit_global_state = jax.jit(self._global_state_impl)

    # -- parameters ------------------------------------------------------------------------
    def default_params(self) -> ShipTrackingParams:
        """The calibrated defaults (T, h) and the staggered constellation."""
        return self.make_params()

    def make_params(self, **fields: Any) -> ShipTrackingParams:
        """Validated parameters: ``ShipTrackingParams(**fields)`` with the default tracks."""
        names = {f.name for f in dataclasses.fields(ShipTrackingParams)}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(
                f"ShipTrackingParams has no field(s) {sorted(unknown)}; fields: {sorted(names)}"
            )
        start, velocity = default_tracks(self.num_agents, self.width, self.height)
        base: dict[str, Any] = {"track_start": start, "track_velocity": velocity}
        base.update(fields)
        for name in ("track_start", "track_velocity"):
            base[name] = np.asarray(base[name])
        params = ShipTrackingParams(**base)
        self.validate_params(params)
        return params

    def validate_params(self, params: ShipTrackingParams) -> None:
        """Raise ``ValueError`` naming the field, value and allowed range of any bad parameter."""
        validate_fields(params)
        size = (self.width, self.height)
        for name in ("track_start", "track_velocity"):
            value = np.asarray(getattr(params, name))
            if value.shape != (self.num_agents, 2):
                raise ValueError(
                    f"ShipTrackingParams.{name} has shape {value.shape}; expected "
                    f"({self.num_agents}, 2), one (x, y) row per satellite"
                )
            if not np.all(value == np.round(value)):
                raise ValueError(f"ShipTrackingParams.{name} = {value.tolist()} must be integers")
        start = np.asarray(params.track_start)
        for axis, (label, limit) in enumerate(zip("xy", size, strict=True)):
            bad = start[:, axis] >= limit
            if np.any(bad):
                raise ValueError(
                    f"ShipTrackingParams.track_start {label} = {start[bad, axis].tolist()} is "
                    f"outside the grid; allowed [0, {limit - 1}]"
                )

    # -- specs -----------------------------------------------------------------------------
    @property
    def own_dim(self) -> int:
        """Own features: nadir (2), tilt (2), seen flag, ship offset (2), and with
        ``communication`` the report (known flag, x, y, age)."""
        return 7 + (4 if self.communication else 0)

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-entry ``(low, high)`` of one observation, ``(obs_dim,)`` each."""
        own_low = [0.0, 0.0, -1.0, -1.0, 0.0, -1.0, -1.0] + [0.0] * (self.own_dim - 7)
        own_high = [1.0] * self.own_dim
        peers = self.num_agents - 1
        low = np.array(own_low + [0.0] * (3 * peers), np.float32)
        high = np.array(own_high + [1.0] * (3 * peers), np.float32)
        return low, high

    def observation_spec(self, params: ShipTrackingParams) -> Box:
        """``Box`` of one satellite's observation, ``(own_dim + 3 (N − 1),)``.

        Entries: own nadir ``x / W, y / H``; tilt ``/ T``; seen flag; the ship's offset from the
        footprint centre ``/ max(h, 1)`` (0 unless seen); with ``communication`` the known flag,
        the reported ``x / W, y / H`` and its age ``/ max_steps``; then per other satellite its
        nadir ``x / W, y / H`` and alive flag.
        """
        low, high = self.observation_bounds()
        return Box(low, high, low.shape)

    def observation_entities(self, params: ShipTrackingParams) -> ObservationEntities | None:
        """One row per other satellite: nadir ``(x / W, y / H)`` and its alive flag (column 2,
        the presence flag). ``None`` for a single satellite."""
        del params
        if self.num_agents == 1:
            return None
        return ObservationEntities(
            self_dim=self.own_dim, n_entities=self.num_agents - 1, entity_dim=3, presence_index=2
        )

    def action_spec(self, params: ShipTrackingParams) -> Discrete | Box:
        """``Discrete(5)`` (stay, +x, −x, +y, −y) or ``Box(−1, 1, (2,))`` (tilt change)."""
        if self.action_type == "discrete":
            return Discrete(len(ACTIONS))
        return Box(-1.0, 1.0, (2,))

    # -- geometry --------------------------------------------------------------------------
    @property
    def size(self) -> np.ndarray:
        """``(2,) float32`` grid size ``(W, H)``."""
        return np.array([self.width, self.height], np.float32)

    def nadirs(self, time: Array | int, params: ShipTrackingParams) -> Array:
        """``(N, 2) int32`` nadir cells at step ``time``: ``start + velocity · time`` wrapped."""
        start = jnp.asarray(params.track_start, jnp.int32)
        velocity = jnp.asarray(params.track_velocity, jnp.int32)
        size = jnp.array([self.width, self.height], jnp.int32)
        return jnp.mod(start + velocity * jnp.asarray(time, jnp.int32), size)

    def ship_xy(self, cell: Array) -> Array:
        """``(…, 2) int32`` ``(x, y)`` of cell indices ``cell``."""
        cell = jnp.asarray(cell, jnp.int32)
        return jnp.stack([cell % self.width, cell // self.width], axis=-1)

    def footprint_share(self, ship_xy: Array, centre: Array, params: ShipTrackingParams) -> Array:
        """``(N,) float32``: the share of the ship's cell inside each footprint.

        A footprint is the square of side ``2h + 1`` cells around ``centre (N, 2)`` (distances
        wrapped on the torus); the ship's cell is the unit square around ``ship_xy``. Per axis
        the covered part of the cell is ``clip(h + 1 − |offset|, 0, 1)``, so a cell within
        ``h`` of the centre is wholly inside and one ``h + 1`` or more away is outside; a cell
        on the rim of a footprint with fractional ``h`` (or fractional tilt) is partly inside.
        """
        offset = wrapped_offset(jnp.asarray(ship_xy, jnp.float32), centre, self.size)
        inside = jnp.clip(params.footprint_half_width + 1.0 - jnp.abs(offset), 0.0, 1.0)
        return jnp.prod(inside, axis=-1)

    def in_footprint(self, ship_xy: Array, centre: Array, params: ShipTrackingParams) -> Array:
        """``(N,) bool``: the ship's cell lies wholly in each footprint (within ``h`` of
        ``centre (N, 2)`` per axis, wrapped)."""
        return self.footprint_share(ship_xy, centre, params) >= 1.0

    def footprint_centres(self, state: ShipTrackingState, params: ShipTrackingParams) -> Array:
        """``(N, 2) float32`` nadir + tilt of every satellite (not wrapped)."""
        return self.nadirs(state.time, params).astype(jnp.float32) + state.tilt

    def tilt_change(self, actions: Array, params: ShipTrackingParams) -> Array:
        """``(N, 2) float32`` requested tilt change of team ``actions`` (before the limit)."""
        if self.action_type == "discrete":
            index = jnp.clip(jnp.asarray(actions, jnp.int32).reshape(self.num_agents), 0, 4)
            return jnp.asarray(TILT_MOVES)[index] * params.tilt_rate
        moves = jnp.clip(jnp.asarray(actions, jnp.float32).reshape(self.num_agents, 2), -1, 1)
        return moves * params.tilt_rate

    # -- dynamics --------------------------------------------------------------------------
    def reset_env(
        self, key: Array, params: ShipTrackingParams
    ) -> tuple[ShipTrackingState, TimeStep]:
        """Cameras at nadir; the ship at its first port (exp. 1: the first shuttle port;
        exp. 2: the red port, bound for a uniform other port)."""
        return self._jit_reset(key, params)

    def step_env(
        self, key: Array, state: ShipTrackingState, actions: Array, params: ShipTrackingParams
    ) -> tuple[ShipTrackingState, TimeStep]:
        """Tilt, move the ship, advance the nadirs, look (see the module docstring)."""
        return self._jit_step(key, state, jnp.asarray(actions), params)

    # one jitted kernel each: an eager call compiles once instead of op by op (inside an outer
    # jit or vmap they simply inline)
    def _reset_impl(
        self, key: Array, params: ShipTrackingParams
    ) -> tuple[ShipTrackingState, TimeStep]:
        k_map, k_port, k_faults, k_camera, k_obs = jax.random.split(key, 5)
        n = self.num_agents
        map_index = jax.random.randint(k_map, (), 0, len(self.maps), dtype=jnp.int32)
        ports = jnp.asarray(self.port_cells)[map_index]
        if self.ship_route == "shuttle":
            start, target = self.shuttle_ports
            ship, target_port = ports[start], jnp.int32(target)
        else:
            ship = ports[0]
            target_port = jax.random.randint(k_port, (), 1, self.n_ports, dtype=jnp.int32)
        alive, fail_step = sample_faults(k_faults, params, n, self.max_steps)
        tilt = jnp.zeros((n, 2), jnp.float32)
        time = jnp.int32(0)
        sees = self._look(k_camera, ship, self.nadirs(time, params), tilt, alive, params)
        state = ShipTrackingState(
            ship=ship.astype(jnp.int32),
            target=target_port,
            tilt=tilt,
            sees=sees,
            map_index=map_index,
            report=jnp.where(jnp.any(sees), self.ship_xy(ship), jnp.zeros(2, jnp.int32)),
            report_time=jnp.where(jnp.any(sees), time, jnp.int32(-1)),
            covered_steps=jnp.int32(0),
            alive=alive,
            fail_step=fail_step,
            time=time,
        )
        reward = jnp.zeros((n,), jnp.float32)
        return state, self._timestep(k_obs, state, reward, params)

    def _step_impl(
        self, key: Array, state: ShipTrackingState, actions: Array, params: ShipTrackingParams
    ) -> tuple[ShipTrackingState, TimeStep]:
        k_port, k_camera, k_obs = jax.random.split(key, 3)
        n = self.num_agents
        time = state.time + 1
        alive = still_alive(state.alive, state.fail_step, time)
        # a failed satellite's camera stays where it was
        change = self.tilt_change(actions, params) * state.alive[:, None]
        limit = params.tilt_limit
        tilt = jnp.clip(state.tilt + change, -limit, limit)
        moved = jnp.sum(jnp.abs(tilt - state.tilt))

        target, ship = self.move_ship(k_port, state, params)
        sees = self._look(k_camera, ship, self.nadirs(time, params), tilt, alive, params)
        covered = jnp.any(sees)
        watchers = jnp.sum(sees).astype(jnp.int32)
        reward = (
            covered.astype(jnp.float32)
            - params.redundancy_cost * jnp.maximum(watchers - 1, 0).astype(jnp.float32)
            - params.tilt_cost * moved
        )
        new = ShipTrackingState(
            ship=ship,
            target=target,
            tilt=tilt,
            sees=sees,
            map_index=state.map_index,
            report=jnp.where(covered, self.ship_xy(ship), state.report),
            report_time=jnp.where(covered, time, state.report_time),
            covered_steps=state.covered_steps + covered.astype(jnp.int32),
            alive=alive,
            fail_step=state.fail_step,
            time=time,
        )
        team = jnp.full((n,), reward, jnp.float32)
        return new, self._timestep(k_obs, new, team, params)

    def move_ship(
        self, key: Array, state: ShipTrackingState, params: ShipTrackingParams
    ) -> tuple[Array, Array]:
        """``(target, ship)`` after one ship step: a new port if it sits at its port, then one
        hop along the shortest sea path towards the port."""
        del params
        ports = jnp.asarray(self.port_cells)[state.map_index]
        arrived = state.ship == ports[state.target]
        if self.ship_route == "shuttle":
            first, second = self.shuttle_ports
            other = jnp.where(state.target == first, second, first)
        else:
            # uniform over the other ports: draw from P − 1 and skip the current one
            draw = jax.random.randint(key, (), 0, self.n_ports - 1, dtype=jnp.int32)
            other = draw + (draw >= state.target).astype(jnp.int32)
        target = jnp.where(arrived, other, state.target).astype(jnp.int32)
        hop = jnp.asarray(self.next_hop)[state.map_index, target, state.ship]
        return target, hop.astype(jnp.int32)

    def _look(
        self,
        key: Array,
        ship: Array,
        nadirs: Array,
        tilt: Array,
        alive: Array,
        params: ShipTrackingParams,
    ) -> Array:
        """``(N,) bool``: alive satellites with a working camera that see the ship.

        A camera sees the ship with probability equal to the share of the ship's cell inside
        its footprint (:meth:`footprint_share`): always when the cell is wholly inside (every
        case with integer ``h`` and tilt), never outside.
        """
        k_drop, k_rim = jax.random.split(key)
        camera_up = jax.random.uniform(k_drop, (self.num_agents,)) >= params.camera_dropout
        share = self.footprint_share(self.ship_xy(ship), nadirs.astype(jnp.float32) + tilt, params)
        # uniform draws lie in [0, 1): a share of 1 always sees, a share of 0 never does
        inside = jax.random.uniform(k_rim, (self.num_agents,)) < share
        return inside & camera_up & alive

    def _timestep(
        self,
        key: Array,
        state: ShipTrackingState,
        reward: Array,
        params: ShipTrackingParams,
    ) -> TimeStep:
        obs = self._observe(key, state, params)
        width = len(ACTIONS) if self.action_type == "discrete" else 1
        mask = jnp.ones((self.num_agents, width), bool)
        covered = jnp.any(state.sees)
        steps = jnp.maximum(state.time, 1).astype(jnp.float32)
        info = ShipTrackingMetrics(
            coverage=(state.covered_steps / steps).astype(jnp.float32),
            covered=covered,
            watchers=jnp.sum(state.sees).astype(jnp.int32),
            covered_steps=state.covered_steps,
            length=state.time,
        )
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward.astype(jnp.float32),
            terminated=jnp.asarray(False),
            truncated=jnp.asarray(False),  # the base class truncates at max_steps
            alive=state.alive,
            action_mask=mask,
            final_action_mask=mask,
            info=info,
        )

    # -- observations ----------------------------------------------------------------------
    def flag_columns(self) -> tuple[int, ...]:
        """Observation columns holding 0/1 flags (kept out of observation noise)."""
        own = (4, 7) if self.communication else (4,)
        rows = tuple(self.own_dim + 3 * k + 2 for k in range(self.num_agents - 1))
        return own + rows

    def sense(self, state: ShipTrackingState, params: ShipTrackingParams) -> Array:
        """Noise-free observations ``(N, obs_dim) float32`` (see :meth:`observation_spec`)."""
        n = self.num_agents
        size = jnp.asarray(self.size)
        nadir = self.nadirs(state.time, params).astype(jnp.float32)
        centre = nadir + state.tilt
        offset = wrapped_offset(self.ship_xy(state.ship).astype(jnp.float32), centre, size)
        seen = state.sees.astype(jnp.float32)
        limit = params.tilt_limit
        tilt = jnp.where(limit > 0, state.tilt / jnp.maximum(limit, 1e-12), 0.0)
        scale = jnp.maximum(params.footprint_half_width, 1.0)
        shown = jnp.clip(offset / scale, -1.0, 1.0) * seen[:, None]
        own = [nadir / size, tilt, seen[:, None], shown]
        if self.communication:
            known = state.report_time >= 0
            report = state.report.astype(jnp.float32) / size * known
            age = jnp.where(known, (state.time - state.report_time) / self.max_steps, 0.0)
            comm = jnp.concatenate([known[None].astype(jnp.float32), report, age[None]])
            own.append(jnp.broadcast_to(comm, (n, 4)))
        peers = jnp.concatenate([nadir / size, state.alive.astype(jnp.float32)[:, None]], axis=-1)[
            jnp.asarray(self._peers)
        ].reshape(n, -1)
        return jnp.concatenate([*own, peers], axis=-1).astype(jnp.float32)

    def _observe(self, key: Array, state: ShipTrackingState, params: ShipTrackingParams) -> Array:
        """The readings through the shared fault model; the flags stay exact (0 for a satellite
        that is not alive)."""
        clean = self.sense(state, params)
        low, high = self.observation_bounds()
        obs = corrupt_readings(key, clean, state.alive, params, low, high)
        flags = jnp.asarray(self.flag_columns())
        return obs.at[:, flags].set(clean[:, flags] * state.alive[:, None])

    # -- central critic input --------------------------------------------------------------
    @property
    def global_own_dim(self) -> int:
        """Own features at the front of each global-state row."""
        return 6

    def global_state(self, state: ShipTrackingState, params: ShipTrackingParams) -> Array:
        """``(N, 6 + 8 + 6N) float32``: own (nadir, tilt / T, alive, sees), then the ship
        ``(x / W, y / H)``, its port ``(x / W, y / H)``, the report (known, x / W, y / H, age),
        and every satellite's (nadir, tilt / T, alive, sees)."""
        return self._jit_global_state(state, params)

    def _global_state_impl(self, state: ShipTrackingState, params: ShipTrackingParams) -> Array:
        size = jnp.asarray(self.size)
        nadir = self.nadirs(state.time, params).astype(jnp.float32) / size
        limit = params.tilt_limit
        tilt = jnp.where(limit > 0, state.tilt / jnp.maximum(limit, 1e-12), 0.0)
        flags = jnp.stack([state.alive, state.sees], axis=-1).astype(jnp.float32)
        per_sat = jnp.concatenate([nadir, tilt, flags], axis=-1)  # (N, 6)
        port = jnp.asarray(self.port_cells)[state.map_index, state.target]
        known = state.report_time >= 0
        age = jnp.where(known, (state.time - state.report_time) / self.max_steps, 0.0)
        shared = jnp.concatenate(
            [
                self.ship_xy(state.ship).astype(jnp.float32) / size,
                self.ship_xy(port).astype(jnp.float32) / size,
                known[None].astype(jnp.float32),
                state.report.astype(jnp.float32) / size * known,
                age[None],
                per_sat.reshape(-1),
            ]
        )
        return agent_specific_state(per_sat, shared)

    def team_state(self, global_state: Array, params: ShipTrackingParams) -> Array:
        """``(8 + 6N,) float32``: the shared part of the rows (every row repeats it)."""
        del params
        return global_state[..., 0, self.global_own_dim :]

    # -- rendering -------------------------------------------------------------------------
    def render(self, state: ShipTrackingState, params: ShipTrackingParams) -> Any:
        """RGB frame ``(H, W, 3) uint8`` of ``state``."""
        from spacemarl.envs.ship_tracking.render import render_frame

        return render_frame(self, params, [state])

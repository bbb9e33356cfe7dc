"""Earth-observation satellite constellation resource management (seed 001; SPEC §2).

Satellites ride immutable orbits, one position per step. Orbit positions may hold a target
("image") that costs memory to capture; one ground station (GS) is reachable from a window of
positions, where a satellite can downlink all its stored images and so free its memory.
Satellites may pass images to a neighbour (left = index − 1, right = index + 1); the amount is
``min(sender's stored data, receiver's free memory)``. Actions (``Discrete(5)``): capture,
downlink, transfer-left, transfer-right, noop; which ones each satellite has is a static
per-satellite action mask (heterogeneous teams are masks, not classes).

Within a step every satellite acts at its current position — captures, then downlinks, then
transfers, all from the same memory snapshot — then every satellite advances one position.
Targets that are captured (or expire) disappear; a segment whose target count falls below
``min_coverage · L`` is refilled to a count drawn in the coverage range. The episode terminates
when every live satellite is starved (free memory below one image); it is truncated when the
team has captured ``capture_cap_factor × total initial memory`` images or at ``max_steps``.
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
from spacemarl.core.faults import FaultParams, corrupt_readings, still_alive
from spacemarl.core.params import check_choice, check_int, param, validate_fields
from spacemarl.core.spaces import Box, Discrete, ObservationEntities
from spacemarl.core.types import TimeStep
from spacemarl.envs.eos.generator import (
    ALL_SENSORS,
    coverage_counts,
    draw_attributes,
    fill_targets,
    sample_start,
    station_cells,
)

Array = jax.Array
INF = math.inf

CAPTURE, DOWNLINK, TRANSFER_LEFT, TRANSFER_RIGHT, NOOP = range(5)
ACTIONS: tuple[str, ...] = ("capture", "downlink", "transfer_left", "transfer_right", "noop")
BASIC_ACTIONS: tuple[str, ...] = ("capture", "downlink", "noop")
LAYOUTS = ("parallel", "single")
OBSERVATIONS = ("independent", "partial", "full")
REWARDS = ("r1", "r2", "r3", "r3_literal")
DEFAULT_CAP_FACTOR = 20.0
MAX_STEPS_SLACK = 4


@struct.dataclass
class EOSParams(FaultParams):
    """Numeric parameters of the EOS constellation (every field vmappable).

    ``gs_segment``, ``gs_offset`` and ``satellite_sensors`` default to values that depend on the
    environment (the middle segment, the segment's centre, every sensor); build parameters with
    :meth:`EOSEnv.make_params`, which fills them in and validates everything. The fault fields
    (``dead_at_start_prob``, ``failure_prob``, ``sensor_dropout``, ``observation_noise``) come
    from the shared :class:`~spacemarl.core.faults.FaultParams`; a noisy observation is clipped
    to the observation spec's range.
    """

    memory_capacity: int = param(10, "M0: memory of each satellite, in memory units", low=1)
    image_cost: int = param(1, "memory cost of an image (the smallest, with variable sizes)", low=1)
    image_cost_max: int = param(
        1, "largest image cost; above image_cost, costs are uniform in between", low=1
    )
    min_coverage: float = param(
        0.125, "a segment is refilled when its target fraction falls below this", low=0.0, high=1.0
    )
    max_coverage: float = param(
        0.25, "highest target fraction of a segment (counts drawn in between)", low=0.0, high=1.0
    )
    gs_segment: int = param(0, "segment holding the ground station (default: the middle)", low=0)
    gs_offset: int = param(
        50, "position of the ground station in its segment (default: the centre)", low=0
    )
    gs_window: int = param(10, "positions from which the ground station is reachable", low=1)
    capture_cap_factor: float = param(
        DEFAULT_CAP_FACTOR,
        "episodes are truncated at this × the team's initial memory in captures",
        low=0.0,
        low_open=True,
    )
    r3_midpoint: float = param(
        0.2, "R3: free memory (fraction of M0) at which the capture discount is half", low=0.0
    )
    r3_steepness: float = param(2.0, "R3: slope k of the sigmoid discount", low=0.0, low_open=True)
    priority_high: float = param(
        1.0, "target priorities uniform in [1, priority_high]; a capture pays its priority", low=1.0
    )
    target_lifetime: int = param(
        0, "steps a target lasts before it expires (0 = targets never expire)", low=0
    )
    sensor_types: int = param(
        1, "sensor types; each target needs one, uniform over the types", low=1, high=8
    )
    satellite_sensors: Any = param(
        np.zeros((0,), np.int32),
        "(n_satellites,) bitmask of the sensor types each satellite carries (default: all)",
        low=1,
        high=ALL_SENSORS,
    )
    downlink_failure_prob: float = param(
        0.0, "probability a downlink fails (nothing is sent)", low=0.0, high=1.0
    )
    transfer_failure_prob: float = param(
        0.0, "probability an inter-satellite transfer fails (nothing is sent)", low=0.0, high=1.0
    )
    cloud_prob: float = param(
        0.0, "weather occlusion: probability a satellite's capture is blocked", low=0.0, high=1.0
    )


INT_FIELDS = (
    "memory_capacity",
    "image_cost",
    "image_cost_max",
    "gs_segment",
    "gs_offset",
    "gs_window",
    "target_lifetime",
    "sensor_types",
)


@struct.dataclass
class EOSState:
    """State of one EOS episode (N satellites, C = n_segments · L orbit cells).

    Attributes:
        position: ``(N,) int32`` cell under each satellite.
        stored: ``(N,) int32`` memory in use (free memory is ``memory_capacity − stored``).
        targets: ``(C,) bool`` cells holding a target.
        target_cost: ``(C,) int32`` memory cost of each cell's target.
        target_priority: ``(C,) float32`` priority of each cell's target.
        target_sensor: ``(C,) int32`` sensor type each cell's target needs.
        target_expiry: ``(C,) int32`` step at which each cell's target expires.
        alive: ``(N,) bool``; fail_step: ``(N,) int32`` step at which a satellite fails.
        captured, downlinked, transferred: ``(N,) int32`` episode totals (images captured,
            memory units downlinked, memory units sent to a neighbour).
        held_by_origin: ``(N, N) int32`` memory in use by origin: row ``i``, column ``j`` are
            the units in satellite ``i``'s memory that satellite ``j`` captured (each row sums
            to ``stored``); a transfer sends the sender's received units before its own.
        relayed_downlinked: ``(N,) int32`` episode total of units each satellite downlinked
            that another satellite captured (useful transfers, credited to the downlinker).
        stored_sum: ``(N,) int32`` memory in use after each step, summed over the episode.
        time: ``() int32`` steps taken.
    """

    position: Array
    stored: Array
    targets: Array
    target_cost: Array
    target_priority: Array
    target_sensor: Array
    target_expiry: Array
    alive: Array
    fail_step: Array
    captured: Array
    downlinked: Array
    transferred: Array
    held_by_origin: Array
    relayed_downlinked: Array
    stored_sum: Array
    time: Array


@struct.dataclass
class EOSMetrics:
    """Per-step metrics: the episode's totals so far (on the last step, the episode's).

    Attributes:
        captured: ``(N,) int32`` images captured by each satellite.
        downlinked: ``(N,) int32`` memory units each satellite downlinked (= images at cost 1).
        transferred: ``(N,) int32`` memory units each satellite sent to a neighbour.
        captured_total, downlinked_total, transferred_total: ``() int32`` team sums.
        relayed_downlinked: ``(N,) int32`` units each satellite downlinked that another
            satellite had captured: transfers that paid off. A unit passed back to the
            satellite that captured it and downlinked there is not counted, however often it
            was passed (``transferred`` counts every pass).
        relayed_downlinked_total: ``() int32`` team sum (the useful transfers).
        stored_sum: ``(N,) int32`` memory units in use after each step, summed over the
            episode's steps: ``stored_sum / (length · memory_capacity)`` is the mean share of
            its memory a satellite keeps filled.
        starved: ``() bool`` the episode ended in starvation (every live satellite full).
        length: ``() int32`` steps of the episode so far.
        coverage: ``() float32`` fraction of orbit positions holding a target.
    """

    captured: Array
    downlinked: Array
    transferred: Array
    captured_total: Array
    downlinked_total: Array
    transferred_total: Array
    relayed_downlinked: Array
    relayed_downlinked_total: Array
    stored_sum: Array
    starved: Array
    length: Array
    coverage: Array


def derive_max_steps(
    layout: str, n_segments: int, segment_length: int, cap_factor: float = DEFAULT_CAP_FACTOR
) -> int:
    """SPEC's default time limit: 4 × the fewest steps in which the capture cap is reachable.

    Memory is freed only at station passes, so a satellite captures at most M0 per orbit period
    and the cap ``cap_factor · n · M0`` needs about ``cap_factor`` periods; the period is ``L``
    for ``parallel`` and ``n_segments · L`` for ``single``.
    """
    period = segment_length if layout == "parallel" else n_segments * segment_length
    return int(MAX_STEPS_SLACK * math.ceil(cap_factor) * period)


def action_mask_of(allowed: Any, n_satellites: int) -> np.ndarray:
    """Static action mask ``(N, 5) bool`` from ``allowed`` (see :class:`EOSEnv`).

    A transfer towards a missing neighbour (left of satellite 0, right of the last) is masked.
    """
    if isinstance(allowed, str):
        check_choice("EOSEnv", "allowed_actions", allowed, ("basic", "all"))
        names = BASIC_ACTIONS if allowed == "basic" else ACTIONS
        per_sat: tuple[tuple[str, ...], ...] = (names,) * n_satellites
    else:
        per_sat = tuple(tuple(a) for a in allowed)
        if len(per_sat) != n_satellites:
            raise ValueError(
                f"EOSEnv.allowed_actions has {len(per_sat)} entries; expected one per satellite "
                f"({n_satellites})"
            )
    mask = np.zeros((n_satellites, len(ACTIONS)), bool)
    for i, names in enumerate(per_sat):
        for name in names:
            check_choice("EOSEnv", f"allowed_actions[{i}]", name, ACTIONS)
            mask[i, ACTIONS.index(name)] = True
    mask[0, TRANSFER_LEFT] = False
    mask[-1, TRANSFER_RIGHT] = False
    mask[:, NOOP] = True  # noop is always available, so no satellite is left without an action
    return mask


class EOSEnv(MultiAgentEnv[EOSState, EOSParams]):
    """The EOS constellation with static layout, observation mode and reward.

    Args:
        n_satellites: N.
        layout: ``parallel`` (satellite i loops its own segment i; only the GS segment has the
            GS) or ``single`` (the segments form one orbit of ``n_segments · L`` positions and
            satellite i starts at the start of segment i).
        n_segments: orbit segments (default N; ``parallel`` needs exactly N, ``single`` ≥ N).
        segment_length: L, positions per segment.
        observation: ``independent`` (c, a, g), ``partial`` (+ every peer's free memory) or
            ``full`` (+ every peer's c, a, g).
        normalised: scale memory readings to [0, 1] (raw mode keeps the seed's integers).
        reward: ``r1``, ``r2``, ``r3`` (sigmoid discount) or ``r3_literal`` (the seed's formula).
        shared_reward: give every satellite the team's summed reward.
        allowed_actions: ``basic`` (capture, downlink, noop), ``all`` (the five actions), or one
            tuple of action names per satellite.
        observe_target_details: append the target's priority and remaining lifetime fraction.
        max_steps: time limit (default: :func:`derive_max_steps`).
    """

    name = "eos"
    early_truncation = True  # the capture cap ends an episode as a truncation
    supports_render = True

    def __init__(
        self,
        n_satellites: int = 1,
        layout: str = "single",
        n_segments: int | None = None,
        segment_length: int = 100,
        observation: str = "independent",
        normalised: bool = False,
        reward: str = "r1",
        shared_reward: bool = False,
        allowed_actions: Any = "basic",
        observe_target_details: bool = False,
        max_steps: int | None = None,
    ) -> None:
        check_int("EOSEnv", "n_satellites", n_satellites, 1, 64)
        check_choice("EOSEnv", "layout", layout, LAYOUTS)
        segments = n_satellites if n_segments is None else n_segments
        if layout == "parallel":
            check_int("EOSEnv", "n_segments", segments, n_satellites, n_satellites)
        else:
            check_int("EOSEnv", "n_segments", segments, n_satellites, 64)
        check_int("EOSEnv", "segment_length", segment_length, 2, 100_000)
        check_choice("EOSEnv", "observation", observation, OBSERVATIONS)
        check_choice("EOSEnv", "normalised", normalised, (True, False))
        check_choice("EOSEnv", "reward", reward, REWARDS)
        check_choice("EOSEnv", "shared_reward", shared_reward, (True, False))
        check_choice("EOSEnv", "observe_target_details", observe_target_details, (True, False))
        if max_steps is None:
            max_steps = derive_max_steps(layout, segments, segment_length)
        check_int("EOSEnv", "max_steps", max_steps, 1, 100_000_000)
        self.num_agents = n_satellites
        self.layout = layout
        self.n_segments = segments
        self.segment_length = segment_length
        self.n_cells = segments * segment_length
        self.observation = observation
        self.normalised = normalised
        self.reward = reward
        self.shared_reward = shared_reward
        self.observe_target_details = observe_target_details
        self.max_steps = max_steps
        self.mask = action_mask_of(allowed_actions, n_satellites)
        self.allowed_actions = tuple(
            tuple(ACTIONS[a] for a in np.flatnonzero(row)) for row in self.mask
        )
        self._jit_reset = jax.jit(self._reset_impl)
        self._jit_step = jax.jit(self._step_impl)
        n = n_satellites
        self._peers = np.array(
            [[j for j in range(n) if j != i] for i in range(n)], np.int32
        ).reshape(n, n - 1)

    # -- parameters ------------------------------------------------------------------------
    def default_params(self) -> EOSParams:
        """The seed's defaults: M0 = 10, cost 1, coverage 12.5–25 %, a 10-position GS window."""
        return self.make_params()

    def make_params(self, **fields: Any) -> EOSParams:
        """Validated parameters: ``EOSParams(**fields)`` with environment-dependent defaults."""
        names = {f.name for f in dataclasses.fields(EOSParams)}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(
                f"EOSParams has no field(s) {sorted(unknown)}; fields: {sorted(names)}"
            )
        base: dict[str, Any] = {
            "gs_segment": self.n_segments // 2,
            "gs_offset": self.segment_length // 2,
            "satellite_sensors": np.full((self.num_agents,), ALL_SENSORS, np.int32),
        }
        base.update(fields)
        base["satellite_sensors"] = np.asarray(base["satellite_sensors"])
        params = EOSParams(**base)
        self.validate_params(params)
        return params

    def validate_params(self, params: EOSParams) -> None:
        """Raise ``ValueError`` naming the field, value and allowed range of any bad parameter."""
        validate_fields(params)
        for name in INT_FIELDS:
            value = getattr(params, name)
            if isinstance(value, bool) or float(value) != int(value):
                raise ValueError(f"EOSParams.{name} = {value!r} must be an integer")
        sensors = np.asarray(params.satellite_sensors)
        if sensors.shape != (self.num_agents,) or not np.issubdtype(sensors.dtype, np.integer):
            raise ValueError(
                f"EOSParams.satellite_sensors has shape {sensors.shape} and dtype {sensors.dtype}; "
                f"expected ({self.num_agents},) integers"
            )

        def bounded(name: str, value: float, low: float, high: float) -> None:
            if not low <= value <= high:
                raise ValueError(
                    f"EOSParams.{name} = {value!r} is out of range; allowed [{low:g}, {high:g}]"
                )

        capacity = int(params.memory_capacity)
        bounded("image_cost", int(params.image_cost), 1, capacity)
        bounded("image_cost_max", int(params.image_cost_max), int(params.image_cost), capacity)
        bounded("max_coverage", float(params.max_coverage), float(params.min_coverage), 1.0)
        bounded("gs_segment", int(params.gs_segment), 0, self.n_segments - 1)
        length = self.segment_length
        bounded("gs_window", int(params.gs_window), 1, length)
        half = int(params.gs_window) // 2
        bounded("gs_offset", int(params.gs_offset), half, length - int(params.gs_window) + half)

    # -- specs -----------------------------------------------------------------------------
    @property
    def own_dim(self) -> int:
        """Width of a satellite's own features: (c, a, g) and, with details, 2 more."""
        return 3 + (2 if self.observe_target_details else 0)

    def obs_dim(self) -> int:
        """Observation width for the observation mode."""
        peers = self.num_agents - 1
        extra = {"independent": 0, "partial": peers, "full": 3 * peers}[self.observation]
        return self.own_dim + extra

    def observation_spec(self, params: EOSParams) -> Box:
        """``(obs_dim,)``: own (c, a, g[, priority, lifetime left]), then the peers' readings.

        c is −1 inside the GS window, the target's memory cost where a target this satellite
        can sense lies, else 0; a is free memory (÷ M0 when normalised); g the in-window flag.
        """
        return Box(-1.0, float(self.observation_high(params)), (self.obs_dim(),))

    def observation_high(self, params: EOSParams) -> Array:
        """``()`` the largest observation entry: free memory (1 normalised), the largest image
        cost or the highest priority, at least 1."""
        memory = 1.0 if self.normalised else params.memory_capacity
        return jnp.maximum(
            jnp.maximum(memory, params.image_cost_max), jnp.maximum(params.priority_high, 1.0)
        )

    def observation_entities(self, params: EOSParams) -> ObservationEntities | None:
        """``partial`` and ``full`` observations as entities: after the satellite's own
        ``own_dim`` features, one row per peer (the other satellites in index order) holding
        its free memory a (``partial``) or its (c, a, g) (``full``). There is no presence flag:
        a failed peer's readings still appear. ``None`` (flat) for ``independent`` observations
        and a single satellite."""
        del params
        peers = self.num_agents - 1
        if self.observation == "independent" or peers == 0:
            return None
        width = 1 if self.observation == "partial" else 3
        return ObservationEntities(self_dim=self.own_dim, n_entities=peers, entity_dim=width)

    def action_spec(self, params: EOSParams) -> Discrete:
        """``Discrete(5)``: capture, downlink, transfer-left, transfer-right, noop."""
        return Discrete(len(ACTIONS))

    # -- geometry --------------------------------------------------------------------------
    def advance(self, position: Array) -> Array:
        """Cells ``(N,) int32`` one step further along each satellite's orbit."""
        length = self.segment_length
        if self.layout == "parallel":
            return (position // length) * length + (position % length + 1) % length
        return (position + 1) % self.n_cells

    def in_window(self, position: Array, params: EOSParams) -> Array:
        """``(N,) bool``: satellites inside the ground-station window."""
        lo = params.gs_offset - params.gs_window // 2
        offset = position % self.segment_length
        return (
            (position // self.segment_length == params.gs_segment)
            & (offset >= lo)
            & (offset < lo + params.gs_window)
        )

    def reaches_station(self, params: EOSParams) -> Array:
        """``(N,) bool``: satellites whose orbit passes the ground station."""
        if self.layout == "single":
            return jnp.ones((self.num_agents,), bool)
        return jnp.arange(self.num_agents) == params.gs_segment

    def senses(self, state: EOSState, params: EOSParams) -> Array:
        """``(N,) bool``: each satellite carries the sensor its cell's target needs."""
        need = state.target_sensor[state.position]
        sensors = jnp.asarray(params.satellite_sensors, jnp.int32)
        return ((sensors >> need) & 1) == 1

    # -- dynamics --------------------------------------------------------------------------
    def reset_env(self, key: Array, params: EOSParams) -> tuple[EOSState, TimeStep]:
        """Satellites at the start of their segments with empty memory; targets drawn."""
        return self._jit_reset(key, params)

    def step_env(
        self, key: Array, state: EOSState, actions: Array, params: EOSParams
    ) -> tuple[EOSState, TimeStep]:
        """Capture, downlink and transfer from one memory snapshot, refill targets, advance.

        A masked action, or any action of a dead satellite, is a noop.
        """
        return self._jit_step(key, state, jnp.asarray(actions), params)

    # one jitted kernel each: an eager call compiles once instead of op by op (inside an outer
    # jit or vmap they simply inline)
    def _reset_impl(self, key: Array, params: EOSParams) -> tuple[EOSState, TimeStep]:
        k_start, k_obs = jax.random.split(key)
        start = sample_start(
            k_start, params, self.num_agents, self.n_segments, self.segment_length, self.max_steps
        )
        zeros = jnp.zeros((self.num_agents,), jnp.int32)
        state = EOSState(
            **start,
            captured=zeros,
            downlinked=zeros,
            transferred=zeros,
            held_by_origin=jnp.zeros((self.num_agents, self.num_agents), jnp.int32),
            relayed_downlinked=zeros,
            stored_sum=zeros,
            time=jnp.int32(0),
        )
        obs = self._observe(k_obs, state, params)
        ts = TimeStep(
            obs=obs,
            final_obs=obs,
            reward=jnp.zeros((self.num_agents,), jnp.float32),
            terminated=jnp.asarray(False),
            truncated=jnp.asarray(False),
            alive=state.alive,
            action_mask=jnp.asarray(self.mask),
            final_action_mask=jnp.asarray(self.mask),
            info=self._metrics(state, jnp.asarray(False)),
        )
        return state, ts

    def _step_impl(
        self, key: Array, state: EOSState, actions: Array, params: EOSParams
    ) -> tuple[EOSState, TimeStep]:
        k_cloud, k_down, k_fill, k_attr, k_obs = jax.random.split(key, 5)
        n = self.num_agents
        t = state.time + 1
        alive = still_alive(state.alive, state.fail_step, t)
        actions = jnp.asarray(actions, jnp.int32).reshape(n)
        allowed = jnp.asarray(self.mask)[jnp.arange(n), jnp.clip(actions, 0, len(ACTIONS) - 1)]
        act = jnp.where(allowed & alive & (actions >= 0) & (actions < len(ACTIONS)), actions, NOOP)

        capacity = params.memory_capacity
        stored = state.stored
        free = capacity - stored
        here = state.targets[state.position]
        cost = state.target_cost[state.position]
        window = self.in_window(state.position, params)

        # fault draws are tiny (N,) and always made, so the default trajectory is one stream
        k_dl, k_tr = jax.random.split(k_down)
        cloudy = jax.random.uniform(k_cloud, (n,)) < params.cloud_prob
        downlink_failed = jax.random.uniform(k_dl, (n,)) < params.downlink_failure_prob
        transfer_failed = jax.random.uniform(k_tr, (n,)) < params.transfer_failure_prob

        capture = (act == CAPTURE) & here & self.senses(state, params) & (free >= cost) & ~cloudy
        capture_cost = jnp.where(capture, cost, 0)
        downlinked = jnp.where((act == DOWNLINK) & window & ~downlink_failed, stored, 0)
        # transfers: a receiver's room is its snapshot free memory less its own capture; the
        # left neighbour's transfer is served before the right neighbour's
        room = jnp.where(alive, free - capture_cost, 0)
        to_right = jnp.where((act == TRANSFER_RIGHT) & ~transfer_failed, stored, 0)
        to_left = jnp.where((act == TRANSFER_LEFT) & ~transfer_failed, stored, 0)
        zero = jnp.zeros((1,), jnp.int32)
        from_left = jnp.concatenate([zero, to_right[:-1]])  # receiver j from j − 1
        from_right = jnp.concatenate([to_left[1:], zero])  # receiver j from j + 1
        got_left = jnp.minimum(from_left, room)
        got_right = jnp.minimum(from_right, room - got_left)
        sent = jnp.concatenate([got_left[1:], zero]) + jnp.concatenate([zero, got_right[:-1]])
        new_stored = stored + capture_cost - downlinked - sent + got_left + got_right
        held, relayed = self._track_origins(
            state.held_by_origin, capture_cost, downlinked, sent, act == TRANSFER_RIGHT
        )

        reward = self._reward(state, capture, cost, free - capture_cost, downlinked, params)
        if self.shared_reward:
            reward = jnp.full((n,), jnp.sum(reward), jnp.float32)

        # targets: captured and expired ones vanish, thin segments are refilled
        cells = jnp.arange(self.n_cells)
        taken = jnp.any((state.position[:, None] == cells[None, :]) & capture[:, None], axis=0)
        targets = state.targets & ~taken & (state.target_expiry > t)
        targets, cost_map, prio_map, sensor_map, expiry_map = self._refill(
            k_fill, k_attr, targets, state, params, t
        )
        captured = state.captured + capture.astype(jnp.int32)
        new_state = EOSState(
            position=self.advance(state.position),
            stored=new_stored.astype(jnp.int32),
            targets=targets,
            target_cost=cost_map,
            target_priority=prio_map,
            target_sensor=sensor_map,
            target_expiry=expiry_map,
            alive=alive,
            fail_step=state.fail_step,
            captured=captured,
            downlinked=state.downlinked + downlinked.astype(jnp.int32),
            transferred=state.transferred + sent.astype(jnp.int32),
            held_by_origin=held,
            relayed_downlinked=state.relayed_downlinked + relayed,
            stored_sum=state.stored_sum + new_stored.astype(jnp.int32),
            time=t,
        )
        starved = jnp.all(~alive | (capacity - new_stored < params.image_cost))
        capped = jnp.sum(captured) >= params.capture_cap_factor * n * capacity
        obs = self._observe(k_obs, new_state, params)
        ts = TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward.astype(jnp.float32),
            terminated=starved,
            truncated=capped & ~starved,
            alive=alive,
            action_mask=jnp.asarray(self.mask),
            final_action_mask=jnp.asarray(self.mask),
            info=self._metrics(new_state, starved),
        )
        return new_state, ts

    def _track_origins(
        self,
        held: Array,
        capture_cost: Array,
        downlinked: Array,
        sent: Array,
        sends_right: Array,
    ) -> tuple[Array, Array]:
        """Memory by origin after one step, and the relayed units downlinked on it.

        Args:
            held: ``(N, N) int32`` the snapshot's ``held_by_origin``.
            capture_cost: ``(N,) int32`` units each satellite captured on the step.
            downlinked: ``(N,) int32`` units each satellite downlinked (its whole snapshot).
            sent: ``(N,) int32`` units each satellite sent to a neighbour.
            sends_right: ``(N,) bool`` the sender's neighbour is to the right (else left).

        Returns:
            ``held (N, N) int32`` after the step and ``relayed (N,) int32``: units downlinked
            that another satellite captured. Units are interchangeable within one origin; a
            sender sends what it received (lowest origin index first) before its own captures,
            so an image handed back to its capturer returns as that capturer's own.
        """
        n = self.num_agents
        own = jnp.eye(n, dtype=bool)
        downlinking = downlinked > 0
        relayed = jnp.where(downlinking, jnp.sum(jnp.where(own, 0, held), axis=1), 0)
        # send order per row: foreign origins by index, then the satellite's own (key n)
        order = jnp.where(own, n, jnp.arange(n)[None, :])
        earlier = order[:, None, :] < order[:, :, None]  # [i, j, k]: k is sent before j
        before = jnp.sum(jnp.where(earlier, held[:, None, :], 0), axis=2)
        out = jnp.clip(sent[:, None] - before, 0, held)  # (N, N) units leaving by origin
        zero = jnp.zeros((1, n), jnp.int32)
        right_out = jnp.where(sends_right[:, None], out, 0)
        left_out = jnp.where(sends_right[:, None], 0, out)
        received = jnp.concatenate([zero, right_out[:-1]]) + jnp.concatenate([left_out[1:], zero])
        held = jnp.where(downlinking[:, None], 0, held) - out + received
        held = held + jnp.where(own, capture_cost[:, None], 0)
        return held.astype(jnp.int32), relayed.astype(jnp.int32)

    def _refill(
        self,
        k_fill: Array,
        k_attr: Array,
        targets: Array,
        state: EOSState,
        params: EOSParams,
        t: Array,
    ) -> tuple[Array, Array, Array, Array, Array]:
        """Refill segments below the minimum coverage; new targets get fresh attributes."""
        shape = (self.n_segments, self.segment_length)
        grid = targets.reshape(shape)
        eligible = ~station_cells(params, self.n_segments, self.segment_length).reshape(shape)
        low, high = coverage_counts(params, eligible, self.segment_length)
        count = jnp.sum(grid, axis=-1)
        refill = count < params.min_coverage * self.segment_length
        k_count, k_place = jax.random.split(k_fill)
        wanted = jax.random.randint(k_count, (self.n_segments,), low, high + 1)
        filled = fill_targets(k_place, grid, eligible, jnp.maximum(wanted, count), refill)
        filled = filled.reshape(-1)
        new = filled & ~targets
        cost, prio, sensor, expiry = draw_attributes(k_attr, params, self.n_cells, t)
        return (
            filled,
            jnp.where(new, cost, state.target_cost),
            jnp.where(new, prio, state.target_priority),
            jnp.where(new, sensor, state.target_sensor),
            jnp.where(new, expiry, state.target_expiry),
        )

    def capture_value(self, free_after: Array, priority: Array, params: EOSParams) -> Array:
        """Reward ``(N,) float32`` of a successful capture leaving ``free_after`` free memory.

        R1: the priority (1 by default). R2: −1 instead when exactly one image of memory is
        left. R3: priority × (1 − sigmoid(k · (x_mid − x))), x_mid = r3_midpoint · M0.
        ``r3_literal``: priority × (1 − 5 / (1 − e^(M0 − x))), the seed's formula with M0 = 10
        (x = M0 cannot follow a capture; it would pay 0).
        """
        x = free_after.astype(jnp.float32)
        m0 = jnp.asarray(params.memory_capacity, jnp.float32)
        if self.reward == "r1":
            return priority
        if self.reward == "r2":
            return jnp.where(free_after == params.image_cost, -1.0, priority)
        if self.reward == "r3":
            midpoint = params.r3_midpoint * m0
            return priority * (1.0 - jax.nn.sigmoid(params.r3_steepness * (midpoint - x)))
        denominator = 1.0 - jnp.exp(m0 - x)
        safe = jnp.where(denominator == 0, 1.0, denominator)
        return jnp.where(denominator == 0, 0.0, priority * (1.0 - 5.0 / safe))

    def _reward(
        self,
        state: EOSState,
        capture: Array,
        cost: Array,
        free_after: Array,
        downlinked: Array,
        params: EOSParams,
    ) -> Array:
        priority = state.target_priority[state.position]
        value = self.capture_value(free_after, priority, params)
        return jnp.where(capture, value, 0.0) + downlinked.astype(jnp.float32)

    def readings(self, state: EOSState, params: EOSParams) -> tuple[Array, Array, Array]:
        """Noise-free (c, a, g), each ``(N,) float32`` (a in memory units, or ÷ M0 normalised)."""
        window = self.in_window(state.position, params)
        here = state.targets[state.position] & self.senses(state, params)
        cost = state.target_cost[state.position].astype(jnp.float32)
        c = jnp.where(window, -1.0, jnp.where(here, cost, 0.0))
        free = (params.memory_capacity - state.stored).astype(jnp.float32)
        if self.normalised:
            free = free / params.memory_capacity
        return c, free, window.astype(jnp.float32)

    def sense(self, state: EOSState, params: EOSParams) -> Array:
        """Noise-free observations ``(N, obs_dim) float32`` for the observation mode."""
        c, a, g = self.readings(state, params)
        own = [c, a, g]
        if self.observe_target_details:
            here = state.targets[state.position]
            priority = jnp.where(here, state.target_priority[state.position], 0.0)
            lifetime = jnp.maximum(jnp.asarray(params.target_lifetime, jnp.float32), 1.0)
            left = (state.target_expiry[state.position] - state.time).astype(jnp.float32)
            timed = here & (params.target_lifetime > 0)
            own += [priority, jnp.where(timed, jnp.clip(left / lifetime, 0.0, 1.0), 0.0)]
        parts = [jnp.stack(own, axis=-1)]
        peers = jnp.asarray(self._peers)
        if self.observation == "partial":
            parts.append(a[peers])
        elif self.observation == "full":
            cag = jnp.stack([c, a, g], axis=-1)  # (N, 3)
            parts.append(cag[peers].reshape(self.num_agents, -1))
        return jnp.concatenate(parts, axis=-1).astype(jnp.float32)

    def _observe(self, key: Array, state: EOSState, params: EOSParams) -> Array:
        """Observations ``(N, obs_dim)``: the readings through the fault model, a noisy entry
        clipped to the observation spec's range (a satellite that is not alive observes
        zeros)."""
        high = self.observation_high(params)
        return corrupt_readings(key, self.sense(state, params), state.alive, params, -1.0, high)

    def _metrics(self, state: EOSState, starved: Array) -> EOSMetrics:
        return EOSMetrics(
            captured=state.captured,
            downlinked=state.downlinked,
            transferred=state.transferred,
            captured_total=jnp.sum(state.captured).astype(jnp.int32),
            downlinked_total=jnp.sum(state.downlinked).astype(jnp.int32),
            transferred_total=jnp.sum(state.transferred).astype(jnp.int32),
            relayed_downlinked=state.relayed_downlinked,
            relayed_downlinked_total=jnp.sum(state.relayed_downlinked).astype(jnp.int32),
            stored_sum=state.stored_sum,
            starved=jnp.asarray(starved, bool),
            length=state.time,
            coverage=jnp.mean(state.targets.astype(jnp.float32)),
        )

    # -- central critic input --------------------------------------------------------------
    def global_state(self, state: EOSState, params: EOSParams) -> Array:
        """``(N, 5 + 4N + C) float32``: own (c, a/M0, g, position/C, alive), every satellite's
        (free/M0, position/C, in-window, alive), then the target map."""
        c, _, g = self.readings(state, params)
        free = (params.memory_capacity - state.stored) / params.memory_capacity
        where = state.position / self.n_cells
        alive = state.alive.astype(jnp.float32)
        own = jnp.stack([c, free, g, where, alive], axis=-1)
        shared = jnp.concatenate(
            [jnp.stack([free, where, g, alive], axis=-1).reshape(-1), state.targets]
        )
        return agent_specific_state(own, shared)

    def render(self, state: EOSState, params: EOSParams) -> Any:
        """RGB frame ``(H, W, 3) uint8`` of ``state``."""
        from spacemarl.envs.eos.render import render_frame

        return render_frame(self, params, state)

"""Lunar mining scouts (seed 002; SPEC §3): a team maps a resource-concentration grid.

The world is a ``G × G`` grid of unit cells (cell ``(i, j)`` covers ``[i, i + 1) × [j, j + 1)``;
``G = 64`` by default). The ground truth is ``n_real`` resource clusters: each cluster's centre
is uniform in the disc of radius ``cluster_spread`` around the map centre, and the cluster is a
sum of 3–5 anisotropic Gaussian lobes (:mod:`~spacemarl.envs.scouts.generator`) whose mean
diameter is ``4 × cluster_size`` cells; a cluster's concentration is cut to 0 below 5 % of its
peak. Cells are sampled at their centres.

The satellite prior lists ``n_real + n_fake`` *suspected* resource sites: each real cluster's
centre plus Gaussian position noise (``prior_noise`` cells per axis), and ``n_fake`` fake
centres drawn as real ones are but with no resource. A suspected site is *cleared* once the
cell holding it has been drilled. A *frontier* cell is an unchecked cell 4-adjacent to a
checked cell that held resource.

Scouts have a pose ``(x, y, θ)``. High-level control (``control="high"``, the seed's): one step
is one decision per scout from ``Discrete(5)``: 0–2 move towards the 1st–3rd nearest uncleared
suspected site, 3 moves towards the nearest frontier cell, 4 drills the current cell. A move
advances at most ``speed × ticks_per_decision`` units (stopping on the target) and turns the
scout to face it; drilling takes the whole decision. Moves whose target does not exist are
masked (and are a no-op if taken anyway); drilling is always allowed. Low-level control
(``control="low"``): one step is one tick, actions ``Box(−1, 1, (3,))`` = (thrust, turn,
drill): the scout turns by ``turn_rate × turn``, then drills the cell if ``drill > 0`` or else
moves ``speed × max(thrust, 0)`` forward. The episode lasts ``episode_ticks`` ticks
(``episode_ticks // ticks_per_decision`` decisions at high level) and ends early once every
resource cell is checked.

Reward (``reward="sparse"``, the seed's): 0 until the episode's last step, where every scout gets
``R = Σ found concentration / Σ total concentration``. ``reward="dense"`` pays each step the
increase of ``R`` (so the episode's rewards sum to the same ``R``).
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
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep
from spacemarl.envs.scouts.generator import cell_centres, sample_field, sample_prior

Array = jax.Array

CONTROLS = ("high", "low")
REWARDS = ("sparse", "dense")
N_NEAREST = 3  # the seed's "nearest three" suspected resources
MOVE_1, MOVE_2, MOVE_3, FRONTIER, DRILL = range(5)
ACTIONS: tuple[str, ...] = ("suspected-1", "suspected-2", "suspected-3", "frontier", "drill")
SEED_FEATURES = 8  # d(s1), d(s2), d(s3), d(agent), x, y, drilled, d(frontier)
LOW_FEATURES = 6  # cos θ, sin θ, bearing to s1, s2, s3 and the frontier (/ π)


@struct.dataclass
class ScoutsParams(FaultParams):
    """Numeric parameters of the scouts (every field vmappable; ranges checked on creation).

    The fault fields come from :class:`~spacemarl.core.faults.FaultParams`: the seed's *sensor
    failure* is ``sensor_dropout`` (each reading returns 0 with that probability) and its
    *agent failure* is ``dead_at_start_prob`` (a scout dead from the start). Build them with
    :meth:`ScoutsEnv.make_params`.
    """

    cluster_size: float = param(
        1.0, "size: mean cluster diameter is 4 x size cells (seed 0.5-2.0)", low=0.1, high=4.0
    )
    cluster_spread: float = param(
        20.0, "spread: max distance of a cluster centre from the map centre", low=0.0, high=32.0
    )
    prior_noise: float = param(
        0.5, "std of the satellite prior's position noise per axis, in cells", low=0.0, high=16.0
    )
    speed: float = param(1.0, "distance a scout moves per tick", low=0.0, high=8.0, low_open=True)
    turn_rate: float = param(
        math.pi / 4, "low-level control: largest turn per tick, radians", low=0.0, high=math.pi
    )


@struct.dataclass
class ScoutsState:
    """One episode of the scouts.

    Attributes:
        pose: ``(N, 3) float32`` each scout's ``(x, y, θ)``.
        concentration: ``(G, G) float32`` the true resource concentration, indexed ``[x, y]``.
        checked: ``(G, G) bool`` cells drilled so far (the team's map is their concentration).
        suspected: ``(S, 2) float32`` the satellite prior's suspected sites, ``S = n_real +
            n_fake`` (real ones first).
        suspected_real: ``(S,) bool`` which suspected sites are real clusters.
        alive: ``(N,) bool``; fail_step: ``(N,) int32`` the shared fault model's draws.
        time: ``() int32`` steps taken.
    """

    pose: Array
    concentration: Array
    checked: Array
    suspected: Array
    suspected_real: Array
    alive: Array
    fail_step: Array
    time: Array


@struct.dataclass
class ScoutsMetrics:
    """Per-step metrics; on the step that ends an episode they describe that episode.

    Attributes:
        found: ``() float32`` Σ concentration of the checked cells.
        total: ``() float32`` Σ concentration of the field.
        map_quality: ``() float32`` ``found / total``, the seed's R (the share of the resource
            map filled in).
        cells_checked: ``() int32`` cells drilled so far.
        resource_cells_found: ``() int32`` checked cells that hold resource.
        resource_cells: ``() int32`` cells that hold resource.
        objective: ``() float32`` the system objective, the seed's R again (``map_quality``):
            what evolution's fitness and the pipeline's default score read.
    """

    found: Array
    total: Array
    map_quality: Array
    cells_checked: Array
    resource_cells_found: Array
    resource_cells: Array
    objective: Array


def binary_id_bits(num_agents: int) -> int:
    """Bits of the binary agent id: ``max(1, ⌈log2 N⌉)`` (5 bits at 20 scouts)."""
    return max(1, math.ceil(math.log2(num_agents))) if num_agents > 1 else 1


def binary_ids(num_agents: int) -> np.ndarray:
    """``(N, bits) float32``: agent ``i``'s id in binary, least significant bit first."""
    bits = binary_id_bits(num_agents)
    ids = np.arange(num_agents)[:, None]
    return ((ids >> np.arange(bits)[None, :]) & 1).astype(np.float32)


def frontier_cells(checked: Array, concentration: Array) -> Array:
    """``(G, G) bool``: unchecked cells 4-adjacent to a checked cell that held resource."""
    rich = checked & (concentration > 0)
    padded = jnp.pad(rich, 1)
    near = padded[:-2, 1:-1] | padded[2:, 1:-1] | padded[1:-1, :-2] | padded[1:-1, 2:]
    return near & ~checked


class ScoutsEnv(MultiAgentEnv[ScoutsState, ScoutsParams]):
    """Lunar mining scouts (static settings as constructor arguments; see the module doc).

    Args:
        num_agents: scouts N (1..64).
        n_real: real resource clusters (the seed: 5).
        n_fake: fake groups in the satellite prior (the seed: 0..20).
        grid_size: side G of the square world, in cells.
        episode_ticks: the episode's budget in ticks.
        ticks_per_decision: ticks one high-level decision may spend moving.
        control: ``high`` (``Discrete(5)`` decisions) or ``low`` (thrust, turn, drill).
        agent_id: append each scout's id in binary to its observation (not a sensor: never
            dropped).
        reward: ``sparse`` (R at the episode's end, the seed's) or ``dense`` (R's increase
            each step).
        max_cluster_size: the largest ``ScoutsParams.cluster_size`` these parameters may hold
            (0.1..4; larger is refused by :meth:`validate_params`): the field is drawn on a
            window of that many cells around each cluster
            (:func:`~spacemarl.envs.scouts.generator.field_window`), which is what makes a reset
            cheap; the field's values do not depend on it. :func:`make_scouts` sets it to the
            parameters' own size.
    """

    name = "scouts"
    supports_render = True

    def __init__(
        self,
        num_agents: int = 6,
        n_real: int = 5,
        n_fake: int = 0,
        grid_size: int = 64,
        episode_ticks: int = 400,
        ticks_per_decision: int = 4,
        control: str = "high",
        agent_id: bool = False,
        reward: str = "sparse",
        max_cluster_size: float = 4.0,
    ) -> None:
        owner = "ScoutsEnv"
        check_int(owner, "num_agents", num_agents, 1, 64)
        check_int(owner, "n_real", n_real, 1, 64)
        check_int(owner, "n_fake", n_fake, 0, 256)
        check_int(owner, "grid_size", grid_size, 4, 256)
        check_int(owner, "ticks_per_decision", ticks_per_decision, 1, 1000)
        check_int(owner, "episode_ticks", episode_ticks, ticks_per_decision, 1_000_000)
        check_choice(owner, "control", control, CONTROLS)
        check_choice(owner, "agent_id", agent_id, (True, False))
        check_choice(owner, "reward", reward, REWARDS)
        if (
            isinstance(max_cluster_size, bool)
            or not isinstance(max_cluster_size, int | float)
            or not 0.1 <= max_cluster_size <= 4.0
        ):
            raise ValueError(
                f"{owner}.max_cluster_size = {max_cluster_size!r} is not allowed; expected a "
                "number in [0.1, 4] (the range of ScoutsParams.cluster_size)"
            )
        self.max_cluster_size = float(max_cluster_size)
        self.num_agents = num_agents
        self.n_real, self.n_fake = n_real, n_fake
        self.n_suspected = n_real + n_fake
        self.grid_size = grid_size
        self.episode_ticks, self.ticks_per_decision = episode_ticks, ticks_per_decision
        self.control, self.agent_id, self.reward = control, bool(agent_id), reward
        self.max_steps = episode_ticks // ticks_per_decision if control == "high" else episode_ticks
        self.id_bits = binary_id_bits(num_agents) if self.agent_id else 0
        self._ids = binary_ids(num_agents)
        self._centres = cell_centres(grid_size)  # (G·G, 2), flat [x, y] order
        self._jit_reset = jax.jit(self._reset_impl)
        self._jit_step = jax.jit(self._step_impl)
        self._jit_global_state = jax.jit(self._global_state_impl)

    # -- parameters ------------------------------------------------------------------------
    def default_params(self) -> ScoutsParams:
        """The seed's defaults (faults off), with the spread and the cluster size brought
        within what this environment allows (``grid_size / 2``, ``max_cluster_size``)."""
        defaults = ScoutsParams()
        return self.make_params(
            cluster_spread=min(float(defaults.cluster_spread), self.grid_size / 2),
            cluster_size=min(float(defaults.cluster_size), self.max_cluster_size),
        )

    def make_params(self, **fields: Any) -> ScoutsParams:
        """Validated ``ScoutsParams(**fields)``.

        Raises:
            ValueError: an unknown field, or a value outside its range (named).
        """
        names = {f.name for f in dataclasses.fields(ScoutsParams)}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(
                f"ScoutsParams has no field(s) {sorted(unknown)}; fields: {sorted(names)}"
            )
        params = ScoutsParams(**fields)
        self.validate_params(params)
        return params

    def validate_params(self, params: ScoutsParams) -> None:
        """Raise ``ValueError`` naming the field, value and allowed range of any bad parameter."""
        validate_fields(params)
        if float(params.cluster_size) > self.max_cluster_size:
            raise ValueError(
                f"ScoutsParams.cluster_size = {params.cluster_size} exceeds this environment's "
                f"max_cluster_size = {self.max_cluster_size:g} (the window the field is drawn "
                f"on); allowed [0.1, {self.max_cluster_size:g}], or build the environment with "
                "a larger max_cluster_size"
            )
        half = self.grid_size / 2
        if float(params.cluster_spread) > half:
            raise ValueError(
                f"ScoutsParams.cluster_spread = {params.cluster_spread} puts cluster centres off "
                f"the {self.grid_size}-cell map; allowed [0, {half}] (grid_size / 2)"
            )

    # -- specs -----------------------------------------------------------------------------
    @property
    def sensor_dim(self) -> int:
        """Sensor readings per scout (the seed's 8, plus 6 heading features at low level)."""
        return SEED_FEATURES + (LOW_FEATURES if self.control == "low" else 0)

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-entry ``(low, high)`` of one observation, ``(obs_dim,)`` each."""
        low = [0.0] * SEED_FEATURES + [-1.0] * (LOW_FEATURES if self.control == "low" else 0)
        low += [0.0] * self.id_bits
        high = [1.0] * len(low)
        return np.array(low, np.float32), np.array(high, np.float32)

    def observation_spec(self, params: ScoutsParams) -> Box:
        """``Box`` of one scout's observation ``(sensor_dim + id_bits,)``, every entry in
        ``[0, 1]`` (the low-level heading features in ``[−1, 1]``).

        Entries: distances to the 1st–3rd nearest uncleared suspected site, to the nearest
        other alive scout, own ``x``, ``y`` (distances and positions divided by the map's
        diagonal ``G √2`` and side ``G``; a missing target reads 1), whether the current cell
        is drilled, the distance to the nearest frontier cell; at low level ``cos θ, sin θ``
        and the bearing (relative to the heading, ``/ π``; 0 when missing) of the three
        suspected sites and the frontier; with ``agent_id`` the id bits.
        """
        low, high = self.observation_bounds()
        return Box(low, high, low.shape)

    def action_spec(self, params: ScoutsParams) -> Discrete | Box:
        """``Discrete(5)`` (suspected 1–3, frontier, drill) or ``Box(−1, 1, (3,))`` (thrust,
        turn, drill)."""
        if self.control == "high":
            return Discrete(len(ACTIONS))
        return Box(-1.0, 1.0, (3,))

    # -- geometry --------------------------------------------------------------------------
    def cell_of(self, xy: Array) -> Array:
        """``(…,) int32`` flat cell index ``x · G + y`` of positions ``xy (…, 2)``."""
        g = self.grid_size
        ij = jnp.clip(jnp.floor(xy).astype(jnp.int32), 0, g - 1)
        return ij[..., 0] * g + ij[..., 1]

    def targets(self, state: ScoutsState, fresh: bool = False) -> tuple[Array, Array, Array]:
        """Each scout's candidate targets.

        ``fresh=True`` where no cell is checked yet (a reset): there is no frontier, so the
        search over every cell is skipped (the same values).

        Returns:
            ``(points (N, 4, 2), exists (N, 4) bool, distance (N, 4))``: the 1st–3rd nearest
            uncleared suspected sites and the nearest frontier cell's centre; distances are
            ``inf`` where the target does not exist.
        """
        xy = state.pose[:, :2]
        cleared = state.checked.reshape(-1)[self.cell_of(state.suspected)]
        d_sus = jnp.linalg.norm(state.suspected[None] - xy[:, None], axis=-1)  # (N, S)
        d_sus = jnp.where(cleared[None], jnp.inf, d_sus)
        if self.n_suspected < N_NEAREST:
            d_sus = jnp.pad(
                d_sus, ((0, 0), (0, N_NEAREST - self.n_suspected)), constant_values=jnp.inf
            )
        # the three nearest by repeated argmin (compiles far faster than a sort; ties go to
        # the lower index, as a stable sort's would)
        picks, nearest = [], []
        rest = d_sus
        for _ in range(N_NEAREST):
            best = jnp.argmin(rest, axis=-1)
            picks.append(best)
            # the distance from `rest`: inf once fewer sites than picks are left
            nearest.append(jnp.min(rest, axis=-1))
            rest = rest.at[jnp.arange(self.num_agents), best].set(jnp.inf)
        order = jnp.stack(picks, axis=-1)  # (N, 3)
        d_near = jnp.stack(nearest, axis=-1)
        padded = jnp.concatenate([state.suspected, jnp.zeros((N_NEAREST, 2), jnp.float32)])
        p_near = padded[order]  # (N, 3, 2)
        centres = jnp.asarray(self._centres)
        if fresh:
            # no frontier: what the search over an empty frontier gives (argmin of all-inf: 0)
            points = jnp.concatenate(
                [p_near, jnp.broadcast_to(centres[0], (self.num_agents, 1, 2))], axis=1
            )
            d_none = jnp.full((self.num_agents, 1), jnp.inf, jnp.float32)
            distance = jnp.concatenate([d_near, d_none], axis=1)
            return points, jnp.isfinite(distance), distance
        frontier = frontier_cells(state.checked, state.concentration).reshape(-1)
        # squared distances to every cell (a square root only for the nearest: this is the
        # step's largest array)
        d2_cells = jnp.sum((centres[None] - xy[:, None]) ** 2, axis=-1)  # (N, G·G)
        d2_cells = jnp.where(frontier[None], d2_cells, jnp.inf)
        best = jnp.argmin(d2_cells, axis=-1)
        d_front = jnp.sqrt(jnp.min(d2_cells, axis=-1))
        points = jnp.concatenate([p_near, centres[best][:, None]], axis=1)
        distance = jnp.concatenate([d_near, d_front[:, None]], axis=1)
        return points, jnp.isfinite(distance), distance

    # -- dynamics --------------------------------------------------------------------------
    def reset_env(self, key: Array, params: ScoutsParams) -> tuple[ScoutsState, TimeStep]:
        """Draw the field and the prior; scouts start within a cell of the map centre, facing
        uniform headings."""
        return self._jit_reset(key, params)

    def step_env(
        self, key: Array, state: ScoutsState, actions: Array, params: ScoutsParams
    ) -> tuple[ScoutsState, TimeStep]:
        """Move or drill (see the module docstring); pay the reward."""
        return self._jit_step(key, state, jnp.asarray(actions), params)

    def _reset_impl(self, key: Array, params: ScoutsParams) -> tuple[ScoutsState, TimeStep]:
        k_field, k_prior, k_pose, k_faults, k_obs = jax.random.split(key, 5)
        n, g = self.num_agents, self.grid_size
        concentration, centres = sample_field(
            k_field, params, self.n_real, g, self.max_cluster_size
        )
        suspected, real = sample_prior(k_prior, centres, params, self.n_fake, g)
        u = jax.random.uniform(k_pose, (n, 3), minval=-1.0, maxval=1.0)
        xy, heading = g / 2 + u[:, :2], jnp.pi * u[:, 2]
        alive, fail_step = sample_faults(k_faults, params, n, self.max_steps)
        state = ScoutsState(
            pose=jnp.concatenate([xy, heading[:, None]], axis=-1).astype(jnp.float32),
            concentration=concentration,
            checked=jnp.zeros((g, g), bool),
            suspected=suspected,
            suspected_real=real,
            alive=alive,
            fail_step=fail_step,
            time=jnp.int32(0),
        )
        zero = jnp.zeros((n,), jnp.float32)
        return state, self._timestep(k_obs, state, zero, params, fresh=True)

    def _step_impl(
        self, key: Array, state: ScoutsState, actions: Array, params: ScoutsParams
    ) -> tuple[ScoutsState, TimeStep]:
        n = self.num_agents
        time = state.time + 1
        if self.control == "high":
            pose, drill = self._decide(state, actions, params)
        else:
            pose, drill = self._control(state, actions, params)
        drill = drill & state.alive
        # a dead scout stays where it is
        pose = jnp.where(state.alive[:, None], pose, state.pose)
        cells = self.cell_of(state.pose[:, :2])
        flat = state.checked.reshape(-1).astype(jnp.int8)
        flat = flat.at[cells].max(drill.astype(jnp.int8))  # max: scouts sharing a cell
        checked = flat.reshape(state.checked.shape).astype(bool)
        alive = still_alive(state.alive, state.fail_step, time)
        new = dataclasses.replace(state, pose=pose, checked=checked, alive=alive, time=time)
        before = self.map_quality(state)
        after = self.map_quality(new)
        if self.reward == "dense":
            reward = after - before
        else:
            end = self.all_found(new) | (time >= self.max_steps)
            reward = jnp.where(end, after, 0.0)
        team = jnp.full((n,), reward, jnp.float32)
        return new, self._timestep(key, new, team, params)

    def _decide(
        self, state: ScoutsState, actions: Array, params: ScoutsParams
    ) -> tuple[Array, Array]:
        """High level: ``(pose (N, 3), drill (N,) bool)`` after one decision per scout."""
        action = jnp.clip(jnp.asarray(actions, jnp.int32).reshape(self.num_agents), 0, DRILL)
        points, exists, _ = self.targets(state)
        xy = state.pose[:, :2]
        pick = jnp.minimum(action, FRONTIER)
        goal = jnp.take_along_axis(points, pick[:, None, None], axis=1)[:, 0]
        valid = jnp.take_along_axis(exists, pick[:, None], axis=1)[:, 0] & (action != DRILL)
        gap = jnp.where(valid[:, None], goal - xy, 0.0)
        dist = jnp.linalg.norm(gap, axis=-1)
        reach = params.speed * self.ticks_per_decision
        scale = jnp.where(dist > reach, reach / jnp.maximum(dist, 1e-12), 1.0)
        new_xy = xy + gap * scale[:, None]
        heading = jnp.where(dist > 0, jnp.arctan2(gap[:, 1], gap[:, 0]), state.pose[:, 2])
        pose = jnp.concatenate([self._clip_xy(new_xy), heading[:, None]], axis=-1)
        return pose, action == DRILL

    def _control(
        self, state: ScoutsState, actions: Array, params: ScoutsParams
    ) -> tuple[Array, Array]:
        """Low level: ``(pose (N, 3), drill (N,) bool)`` after one tick of (thrust, turn,
        drill)."""
        a = jnp.clip(jnp.asarray(actions, jnp.float32).reshape(self.num_agents, 3), -1.0, 1.0)
        heading = state.pose[:, 2] + params.turn_rate * a[:, 1]
        heading = jnp.mod(heading + jnp.pi, 2 * jnp.pi) - jnp.pi
        drill = a[:, 2] > 0
        thrust = jnp.where(drill, 0.0, params.speed * jnp.maximum(a[:, 0], 0.0))
        step = thrust[:, None] * jnp.stack([jnp.cos(heading), jnp.sin(heading)], axis=-1)
        xy = self._clip_xy(state.pose[:, :2] + step)
        return jnp.concatenate([xy, heading[:, None]], axis=-1), drill

    def _clip_xy(self, xy: Array) -> Array:
        # keep scouts strictly inside the map, so floor() names a cell of the grid
        return jnp.clip(xy, 0.0, self.grid_size - 1e-3)

    # -- the map and the reward ------------------------------------------------------------
    def found(self, state: ScoutsState) -> Array:
        """``() float32`` Σ concentration of the checked cells."""
        return jnp.sum(jnp.where(state.checked, state.concentration, 0.0))

    def map_quality(self, state: ScoutsState) -> Array:
        """``() float32`` the seed's ``R = Σ found / Σ total`` of ``state``."""
        total = jnp.sum(state.concentration)
        return (self.found(state) / jnp.maximum(total, 1e-12)).astype(jnp.float32)

    def all_found(self, state: ScoutsState) -> Array:
        """``() bool``: every cell holding resource is checked."""
        return ~jnp.any((state.concentration > 0) & ~state.checked)

    def team_map(self, state: ScoutsState) -> Array:
        """``(G, G) float32`` the map the team built: the concentration of checked cells and
        −1 where unmapped (the seed's Fig. 2)."""
        return jnp.where(state.checked, state.concentration, -1.0)

    # -- observations ----------------------------------------------------------------------
    def sense(
        self,
        state: ScoutsState,
        params: ScoutsParams,
        targets: tuple[Array, Array, Array] | None = None,
    ) -> Array:
        """Noise-free readings ``(N, sensor_dim) float32`` (see :meth:`observation_spec`);
        ``targets`` is :meth:`targets` of ``state`` where the caller has it."""
        del params
        g = self.grid_size
        diagonal = g * math.sqrt(2.0)
        xy = state.pose[:, :2]
        points, exists, distance = self.targets(state) if targets is None else targets
        d = jnp.where(exists, jnp.minimum(distance / diagonal, 1.0), 1.0)
        gaps = jnp.linalg.norm(xy[:, None] - xy[None], axis=-1)
        others = state.alive[None, :] & ~jnp.eye(self.num_agents, dtype=bool)
        d_agent = jnp.min(jnp.where(others, gaps, jnp.inf), axis=-1)
        d_agent = jnp.where(jnp.isfinite(d_agent), jnp.minimum(d_agent / diagonal, 1.0), 1.0)
        drilled = state.checked.reshape(-1)[self.cell_of(xy)].astype(jnp.float32)
        readings = [d[:, :N_NEAREST], d_agent[:, None], xy / g, drilled[:, None], d[:, 3:]]
        if self.control == "low":
            heading = state.pose[:, 2]
            gap = points - xy[:, None]
            bearing = jnp.arctan2(gap[..., 1], gap[..., 0]) - heading[:, None]
            bearing = jnp.mod(bearing + jnp.pi, 2 * jnp.pi) - jnp.pi
            bearing = jnp.where(exists & (distance > 0), bearing / jnp.pi, 0.0)
            readings += [jnp.cos(heading)[:, None], jnp.sin(heading)[:, None], bearing]
        return jnp.clip(jnp.concatenate(readings, axis=-1), -1.0, 1.0).astype(jnp.float32)

    def _observe(
        self,
        key: Array,
        state: ScoutsState,
        params: ScoutsParams,
        targets: tuple[Array, Array, Array],
    ) -> Array:
        clean = self.sense(state, params, targets)
        low, high = self.observation_bounds()
        obs = corrupt_readings(
            key, clean, state.alive, params, low[: self.sensor_dim], high[: self.sensor_dim]
        )
        if self.agent_id:
            # the id is not a sensor: it is never dropped (a dead scout still observes zeros)
            ids = jnp.asarray(self._ids) * state.alive[:, None]
            obs = jnp.concatenate([obs, ids], axis=-1)
        return obs

    def action_mask(self, state: ScoutsState, exists: Array | None = None) -> Array:
        """``(N, 5) bool`` at high level: a move is allowed where its target exists; drilling
        always. ``(N, 1)`` all True at low level. ``exists`` is :meth:`targets`' where known."""
        if self.control == "low":
            return jnp.ones((self.num_agents, 1), bool)
        if exists is None:
            _, exists, _ = self.targets(state)
        return jnp.concatenate([exists, jnp.ones((self.num_agents, 1), bool)], axis=-1)

    def metrics(self, state: ScoutsState) -> ScoutsMetrics:
        """The typed metrics of ``state``."""
        rich = state.concentration > 0
        quality = self.map_quality(state)
        return ScoutsMetrics(
            found=self.found(state).astype(jnp.float32),
            total=jnp.sum(state.concentration).astype(jnp.float32),
            map_quality=quality,
            cells_checked=jnp.sum(state.checked).astype(jnp.int32),
            resource_cells_found=jnp.sum(state.checked & rich).astype(jnp.int32),
            resource_cells=jnp.sum(rich).astype(jnp.int32),
            objective=quality,
        )

    def _timestep(
        self,
        key: Array,
        state: ScoutsState,
        reward: Array,
        params: ScoutsParams,
        fresh: bool = False,
    ) -> TimeStep:
        targets = self.targets(state, fresh)
        obs = self._observe(key, state, params, targets)
        mask = self.action_mask(state, targets[1])
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward.astype(jnp.float32),
            terminated=self.all_found(state),
            truncated=jnp.asarray(False),  # the base class truncates at max_steps
            alive=state.alive,
            action_mask=mask,
            final_action_mask=mask,
            info=self.metrics(state),
        )

    # -- central critic input --------------------------------------------------------------
    @property
    def global_own_dim(self) -> int:
        """Own features at the front of each global-state row: x / G, y / G, cos θ, sin θ,
        alive."""
        return 5

    def global_state(self, state: ScoutsState, params: ScoutsParams) -> Array:
        """``(N, 5 + 5N + 3S + 2) float32``: own (x / G, y / G, cos θ, sin θ, alive), then every
        scout's same five, every suspected site's (x / G, y / G, cleared), R so far and the
        time ``/ max_steps``."""
        return self._jit_global_state(state, params)

    def _global_state_impl(self, state: ScoutsState, params: ScoutsParams) -> Array:
        del params
        g = self.grid_size
        heading = state.pose[:, 2]
        per_scout = jnp.concatenate(
            [
                state.pose[:, :2] / g,
                jnp.cos(heading)[:, None],
                jnp.sin(heading)[:, None],
                state.alive[:, None].astype(jnp.float32),
            ],
            axis=-1,
        )
        cleared = state.checked.reshape(-1)[self.cell_of(state.suspected)].astype(jnp.float32)
        sites = jnp.concatenate([state.suspected / g, cleared[:, None]], axis=-1)
        shared = jnp.concatenate(
            [
                per_scout.reshape(-1),
                sites.reshape(-1),
                self.map_quality(state)[None],
                (state.time / self.max_steps)[None].astype(jnp.float32),
            ]
        )
        return agent_specific_state(per_scout, shared)

    def team_state(self, global_state: Array, params: ScoutsParams) -> Array:
        """The shared part of the rows (every row repeats it)."""
        del params
        return global_state[..., 0, self.global_own_dim :]

    # -- rendering -------------------------------------------------------------------------
    def render(self, state: ScoutsState, params: ScoutsParams) -> Any:
        """RGB frame ``(H, W, 3) uint8``: the field (Fig. 1) beside the team's map (Fig. 2)."""
        from spacemarl.envs.scouts.render import render_frame

        return render_frame(self, params, [state])

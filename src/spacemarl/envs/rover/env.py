"""The continuous rover domain (seed 000; SPEC §1 and ROVER DETAILS).

N rovers on a bounded plane observe M points of interest (POIs). Each rover senses, per body-
frame sector, a rover density and a POI density; it outputs ``(dx, dy)`` in ``[−1, 1]²`` (dy
forward, dx lateral) and turns to face its displacement. The reward structure (G, P, D, D(PO),
D++) is a constructor argument; per-step rewards telescope to the episodic credit because the
environment keeps every counterfactual's running best value per POI.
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
from spacemarl.core.spaces import Box
from spacemarl.core.types import TimeStep
from spacemarl.credit.structures import (
    REWARD_STRUCTURES,
    counterfactuals,
    credit_from_values,
)
from spacemarl.envs.rover.generator import sample_start
from spacemarl.envs.rover.objective import (
    Participation,
    RoverSummary,
    closed_form_copies_values,
    closed_form_step_values,
    metric_distance,
    objective,
    participation_of,
    weighted_step_values,
)

Array = jax.Array
INF = math.inf


@struct.dataclass
class RoverParams(FaultParams):
    """Numeric parameters of the rover domain (every field vmappable).

    The fault fields (``dead_at_start_prob``, ``failure_prob``, ``sensor_dropout``,
    ``observation_noise``) come from the shared :class:`~spacemarl.core.faults.FaultParams`; a
    noisy reading is clipped at 0 (densities are non-negative).
    """

    world_width: float = param(40.0, "width of the world (x extent)", low=0.0, low_open=True)
    world_height: float = param(40.0, "height of the world (y extent)", low=0.0, low_open=True)
    delta_min: float = param(
        1.0, "δ_min: distances below it count as δ_min", low=0.0, low_open=True
    )
    observation_radius: float = param(INF, "r_obs: a POI is observed only within it", low=0.0)
    communication_radius: float = param(
        INF, "r_c: rovers sensed (and D(PO)'s team) within it", low=0.0
    )
    poi_sensing_radius: float = param(INF, "r_s: POIs sensed (and D(PO)'s POIs) within it", low=0.0)
    step_scale: float = param(1.0, "distance moved per unit action", low=0.0, low_open=True)
    start_radius: float = param(2.0, "rovers start uniformly in a disc of this radius", low=0.0)
    start_x: float = param(20.0, "x of the start disc's centre", low=0.0)
    start_y: float = param(20.0, "y of the start disc's centre", low=0.0)
    poi_positions: Any = param(
        np.zeros((0, 2), np.float32), "(n_pois, 2) fixed POI layout", low=0.0
    )
    poi_values: Any = param(np.zeros((0,), np.float32), "(n_pois,) fixed POI values", low=0.0)
    poi_value_low: float = param(1.0, "lowest POI value of a random layout", low=0.0)
    poi_value_high: float = param(10.0, "highest POI value of a random layout", low=0.0)


@struct.dataclass
class RoverState:
    """State of one rover episode.

    Attributes:
        positions: ``(n_rovers, 2)``; headings: ``(n_rovers,)`` radians.
        alive: ``(n_rovers,) bool``; fail_step: ``(n_rovers,) int32`` step at which a rover fails.
        poi_positions: ``(n_pois, 2)``; poi_values: ``(n_pois,)``.
        best_objective: ``(n_pois,)`` the whole team's best value per POI so far (G's terms).
        best: ``(C, n_pois)`` each counterfactual's best value per POI so far.
        credit: ``(n_rovers,)`` each rover's episodic credit so far (the credit of ``best``,
            kept so that a step computes the credit once, not again for the previous state).
        time: ``() int32`` steps taken.
    """

    positions: Array
    headings: Array
    alive: Array
    fail_step: Array
    poi_positions: Array
    poi_values: Array
    best_objective: Array
    best: Array
    credit: Array
    time: Array


@struct.dataclass
class RoverMetrics:
    """Per-step metrics; on an episode's last step they are the episode's.

    Attributes:
        objective: ``()`` the team objective G over the episode so far.
        pois_observed: ``() int32`` POIs with a non-zero value so far.
        credit: ``(n_rovers,)`` each rover's episodic credit so far under the reward structure.
    """

    objective: Array
    pois_observed: Array
    credit: Array


class RoverEnv(MultiAgentEnv[RoverState, RoverParams]):
    """Continuous rover domain with a configurable reward structure.

    Args:
        n_rovers: team size N.
        n_pois: number of POIs M.
        max_steps: episode length T.
        coupling: k, rovers needed at once to observe a POI.
        n_sectors: body-frame sensor sectors (4 = the seed's quadrants).
        reward: ``global`` (G), ``local`` (P), ``difference`` (D), ``difference_po`` (D(PO)),
            ``dpp`` (D++).
        distance_metric: ``squared`` (the seed's) or ``linear``.
        bounded: clip positions to the world.
        poi_layout: ``fixed`` (the params' layout) or ``random`` (redrawn every episode).
    """

    name = "rover"
    supports_render = True

    def __init__(
        self,
        n_rovers: int = 8,
        n_pois: int = 13,
        max_steps: int = 40,
        coupling: int = 1,
        n_sectors: int = 4,
        reward: str = "difference",
        distance_metric: str = "squared",
        bounded: bool = True,
        poi_layout: str = "fixed",
    ) -> None:
        check_int("RoverEnv", "n_rovers", n_rovers, 1, 1024)
        check_int("RoverEnv", "n_pois", n_pois, 1, 100_000)
        check_int("RoverEnv", "max_steps", max_steps, 1, 1_000_000)
        check_int("RoverEnv", "coupling", coupling, 1, n_rovers)
        check_int("RoverEnv", "n_sectors", n_sectors, 1, 360)
        check_choice("RoverEnv", "reward", reward, REWARD_STRUCTURES)
        check_choice("RoverEnv", "distance_metric", distance_metric, ("squared", "linear"))
        check_choice("RoverEnv", "bounded", bounded, (True, False))
        check_choice("RoverEnv", "poi_layout", poi_layout, ("fixed", "random"))
        if reward == "dpp" and n_rovers < 2:
            raise ValueError("RoverEnv.reward = 'dpp' needs n_rovers >= 2")
        self.num_agents = n_rovers
        self.n_pois = n_pois
        self.max_steps = max_steps
        self.coupling = coupling
        self.n_sectors = n_sectors
        self.reward = reward
        self.distance_metric = distance_metric
        self.bounded = bounded
        self.poi_layout = poi_layout
        weights, viewer, local = counterfactuals(reward, n_rovers)
        self._weights = weights
        self._viewer = viewer
        self._local = local

    # -- parameters ------------------------------------------------------------------------
    def default_params(self) -> RoverParams:
        """Defaults: a 40 × 40 world with POIs on a ring around the start (fixed layout)."""
        angles = np.linspace(0, 2 * np.pi, self.n_pois, endpoint=False)
        ring = np.stack([20 + 12 * np.cos(angles), 20 + 12 * np.sin(angles)], -1)
        return self.make_params(
            poi_positions=ring.astype(np.float32), poi_values=np.ones(self.n_pois, np.float32)
        )

    def make_params(self, **fields: Any) -> RoverParams:
        """Validated parameters: ``RoverParams(**fields)`` checked against this environment."""
        names = {f.name for f in dataclasses.fields(RoverParams)}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(
                f"RoverParams has no field(s) {sorted(unknown)}; fields: {sorted(names)}"
            )
        if "poi_positions" in fields:
            fields["poi_positions"] = np.asarray(fields["poi_positions"], np.float32)
        if "poi_values" in fields:
            fields["poi_values"] = np.asarray(fields["poi_values"], np.float32)
        params = RoverParams(**fields)
        self.validate_params(params)
        return params

    def validate_params(self, params: RoverParams) -> None:
        """Raise ``ValueError`` naming the field, value and allowed range of any bad parameter."""
        validate_fields(params)
        pos = np.asarray(params.poi_positions)
        vals = np.asarray(params.poi_values)
        if self.poi_layout == "fixed":
            if pos.shape != (self.n_pois, 2):
                raise ValueError(
                    f"RoverParams.poi_positions has shape {pos.shape}; expected ({self.n_pois}, 2)"
                )
            if vals.shape != (self.n_pois,):
                raise ValueError(
                    f"RoverParams.poi_values has shape {vals.shape}; expected ({self.n_pois},)"
                )
        if float(params.poi_value_low) > float(params.poi_value_high):
            raise ValueError(
                f"RoverParams.poi_value_low = {params.poi_value_low} exceeds poi_value_high = "
                f"{params.poi_value_high}"
            )
        width, height = float(params.world_width), float(params.world_height)
        if not (0 <= float(params.start_x) <= width and 0 <= float(params.start_y) <= height):
            raise ValueError(
                f"RoverParams.start_x/start_y = ({params.start_x}, {params.start_y}) lies outside "
                f"the world [0, {width}] × [0, {height}]"
            )

    # -- specs -----------------------------------------------------------------------------
    def observation_spec(self, params: RoverParams) -> Box:
        """``(2 · n_sectors,)``: rover densities per sector, then POI densities per sector."""
        return Box(0.0, INF, (2 * self.n_sectors,))

    def action_spec(self, params: RoverParams) -> Box:
        """``(2,)`` = (dx lateral, dy forward) in ``[−1, 1]``."""
        return Box(-1.0, 1.0, (2,))

    # -- dynamics --------------------------------------------------------------------------
    def reset_env(self, key: Array, params: RoverParams) -> tuple[RoverState, TimeStep]:
        """Rovers in the start disc with random headings; POIs fixed or redrawn."""
        positions, headings, alive, fail_step, poi_pos, poi_val = sample_start(
            key, params, self.num_agents, self.n_pois, self.max_steps, self.poi_layout
        )
        state = RoverState(
            positions=positions,
            headings=headings,
            alive=alive,
            fail_step=fail_step,
            poi_positions=poi_pos,
            poi_values=poi_val,
            best_objective=jnp.zeros((self.n_pois,), jnp.float32),
            best=jnp.zeros((len(self._weights), self.n_pois), jnp.float32),
            # the credit of no value yet is 0 under every structure (D++'s rule included)
            credit=jnp.zeros((self.num_agents,), jnp.float32),
            time=jnp.int32(0),
        )
        obs = self._observe(jax.random.fold_in(key, 1), state, params)
        zeros = jnp.zeros((self.num_agents,), jnp.float32)
        ts = TimeStep(
            obs=obs,
            final_obs=obs,
            reward=zeros,
            terminated=jnp.asarray(False),
            truncated=jnp.asarray(False),
            alive=alive,
            action_mask=jnp.ones((self.num_agents, 1), bool),
            final_action_mask=jnp.ones((self.num_agents, 1), bool),
            info=RoverMetrics(jnp.float32(0.0), jnp.int32(0), zeros),
        )
        return state, ts

    def step_env(
        self, key: Array, state: RoverState, actions: Array, params: RoverParams
    ) -> tuple[RoverState, TimeStep]:
        """Move, score the new positions against every counterfactual, then sense."""
        t = state.time + 1
        alive = still_alive(state.alive, state.fail_step, t)
        positions, headings = self.move(state.positions, state.headings, actions, alive, params)
        moved = dataclasses.replace(
            state, positions=positions, headings=headings, alive=alive, time=t
        )
        team_values, step_values = self._step_values(moved, params)  # (M,), (C, M)
        best = jnp.maximum(state.best, step_values)
        best_objective = jnp.maximum(state.best_objective, team_values)
        n = self.num_agents
        new_credit = credit_from_values(self.reward, jnp.sum(best, -1), n).astype(jnp.float32)
        new_state = dataclasses.replace(
            moved, best=best, best_objective=best_objective, credit=new_credit
        )
        obs = self._observe(key, new_state, params)
        ts = TimeStep(
            obs=obs,
            final_obs=obs,
            reward=new_credit - state.credit,
            terminated=jnp.asarray(False),
            truncated=jnp.asarray(False),
            alive=alive,
            action_mask=jnp.ones((n, 1), bool),
            final_action_mask=jnp.ones((n, 1), bool),
            info=RoverMetrics(
                objective=jnp.sum(best_objective),
                pois_observed=jnp.sum(best_objective > 0).astype(jnp.int32),
                credit=new_credit,
            ),
        )
        return new_state, ts

    def move(
        self, positions: Array, headings: Array, actions: Array, alive: Array, params: RoverParams
    ) -> tuple[Array, Array]:
        """Motion model: ``positions (N, 2)``, ``headings (N,)``, ``actions (N, 2)`` → new pose."""
        action = jnp.clip(actions.astype(jnp.float32), -1.0, 1.0)
        lateral, forward = action[:, 0], action[:, 1]
        cos, sin = jnp.cos(headings), jnp.sin(headings)
        scale = params.step_scale * alive.astype(jnp.float32)
        dx = (cos * forward - sin * lateral) * scale
        dy = (sin * forward + cos * lateral) * scale
        new_positions = positions + jnp.stack([dx, dy], axis=-1)
        if self.bounded:
            upper = jnp.stack([params.world_width, params.world_height])
            new_positions = jnp.clip(new_positions, 0.0, upper)
        moved = (dx != 0) | (dy != 0)
        new_headings = jnp.where(moved, jnp.arctan2(dy, dx), headings)
        return new_positions, new_headings

    def _poi_geometry(self, state: RoverState, params: RoverParams) -> tuple[Array, Array]:
        """Squared rover–POI distances ``(M, N)`` and metric δ ``(M, N)``."""
        dx = state.poi_positions[:, None, 0] - state.positions[None, :, 0]
        dy = state.poi_positions[:, None, 1] - state.positions[None, :, 1]
        d2 = dx * dx + dy * dy
        return d2, metric_distance(d2, params.delta_min, self.distance_metric)

    def _step_values(self, state: RoverState, params: RoverParams) -> tuple[Array, Array]:
        """The team's per-POI values ``(M,)`` and each counterfactual's ``(C, M)`` at this step."""
        d2, delta = self._poi_geometry(state, params)
        eligible = (d2 <= jnp.square(params.observation_radius)) & state.alive[None, :]
        full, removed, alone = closed_form_step_values(
            delta, eligible, state.poi_values, self.coupling
        )
        if self.reward == "global":
            return full, full[None, :]
        if self.reward == "local":
            return full, alone.T
        if self.reward == "difference":
            return full, jnp.concatenate([full[None, :], removed.T], axis=0)
        if self.reward == "dpp":
            # full team, each rover removed, rover i with n extra copies (counterfactuals' order)
            copies = closed_form_copies_values(
                delta, eligible, state.poi_values, self.coupling, full
            )
            n = self.num_agents
            rows = copies.reshape(n * (n - 1), -1)
            return full, jnp.concatenate([full[None, :], removed.T, rows], axis=0)
        weights = jnp.asarray(self._weights)
        # difference_po: viewer v sees rovers within r_c and POIs within r_s of itself
        rd2 = self._rover_d2(state.positions)
        sees_rover = rd2 <= jnp.square(params.communication_radius)
        sees_rover = sees_rover | jnp.eye(self.num_agents, dtype=bool)
        sees_poi = d2 <= jnp.square(params.poi_sensing_radius)  # (M, N): POI j seen by viewer

        def po_value(w: Array, v: Array) -> Array:
            mask = eligible & sees_rover[v][None, :] & sees_poi[:, v][:, None]
            return weighted_step_values(delta, mask, state.poi_values, w, self.coupling)

        return full, jax.vmap(po_value)(weights, jnp.asarray(self._viewer))

    @staticmethod
    def _rover_d2(positions: Array) -> Array:
        dx = positions[:, None, 0] - positions[None, :, 0]
        dy = positions[:, None, 1] - positions[None, :, 1]
        return dx * dx + dy * dy

    def sense(self, state: RoverState, params: RoverParams) -> Array:
        """Noise-free sensor readings ``(N, 2 · n_sectors)``: rover then POI density per sector."""
        px, py = state.positions[:, 0], state.positions[:, 1]
        cos, sin = jnp.cos(state.headings)[:, None], jnp.sin(state.headings)[:, None]

        def relative(ex: Array, ey: Array) -> tuple[Array, Array, Array]:
            # entity k seen from rover i: squared distance and body-frame coordinates (N, K)
            dx = ex[None, :] - px[:, None]
            dy = ey[None, :] - py[:, None]
            return dx * dx + dy * dy, cos * dx + sin * dy, -sin * dx + cos * dy

        rd2, rx, ry = relative(px, py)
        others = (~jnp.eye(self.num_agents, dtype=bool)) & state.alive[None, :]
        rover_weight = jnp.where(
            others & (rd2 <= jnp.square(params.communication_radius)),
            1.0 / metric_distance(rd2, params.delta_min, self.distance_metric),
            0.0,
        )
        pd2, qx, qy = relative(state.poi_positions[:, 0], state.poi_positions[:, 1])
        poi_weight = jnp.where(
            pd2 <= jnp.square(params.poi_sensing_radius),
            state.poi_values[None, :]
            / metric_distance(pd2, params.delta_min, self.distance_metric),
            0.0,
        )

        def per_sector(weight: Array, x_b: Array, y_b: Array) -> Array:
            if self.n_sectors != 4:
                return jnp.einsum("nk,nks->ns", weight, self.sectors(x_b, y_b))
            # sign-test masks summed by one variadic reduce (no one-hot contraction)
            return sum_where_reduce(weight, sector_masks(x_b, y_b))

        return jnp.concatenate(
            [per_sector(rover_weight, rx, ry), per_sector(poi_weight, qx, qy)], axis=-1
        )

    def sectors(self, x_b: Array, y_b: Array) -> Array:
        """One-hot sector membership ``(…, n_sectors)`` of body-frame points (none at the origin).

        Four sectors follow SPEC's rule exactly (0 front-left, 1 back-left, 2 back-right,
        3 front-right, boundaries included as SPEC assigns them); other counts split the full
        turn counter-clockwise from the heading into equal angles.
        """
        if self.n_sectors == 4:
            return jnp.stack(sector_masks(x_b, y_b), axis=-1).astype(jnp.float32)
        angle = jnp.mod(jnp.arctan2(y_b, x_b), 2 * jnp.pi)
        index = jnp.minimum(jnp.floor(angle / (2 * jnp.pi / self.n_sectors)), self.n_sectors - 1)
        at_origin = (x_b == 0) & (y_b == 0)
        one_hot = jax.nn.one_hot(index.astype(jnp.int32), self.n_sectors)
        return jnp.where(at_origin[..., None], 0.0, one_hot)

    def _observe(self, key: Array, state: RoverState, params: RoverParams) -> Array:
        """Observations ``(N, 2 · n_sectors)``: the sensed densities through the fault model
        (a noisy density is clipped at 0; a rover that is not alive observes zeros)."""
        return corrupt_readings(key, self.sense(state, params), state.alive, params, 0.0, INF)

    # -- central critic input --------------------------------------------------------------
    def global_state(self, state: RoverState, params: RoverParams) -> Array:
        """``(N, 5 + 5N + 3M)``: own pose, then every rover's pose and alive flag, POIs and values.

        Positions are divided by the world size; headings enter as (cos, sin).
        """
        scale = jnp.stack([params.world_width, params.world_height])
        pose = jnp.concatenate(
            [
                state.positions / scale,
                jnp.cos(state.headings)[:, None],
                jnp.sin(state.headings)[:, None],
                state.alive[:, None].astype(jnp.float32),
            ],
            axis=-1,
        )  # (N, 5)
        pois = jnp.concatenate([state.poi_positions / scale, state.poi_values[:, None]], -1)
        shared = jnp.concatenate([pose.reshape(-1), pois.reshape(-1)])
        return agent_specific_state(pose, shared)

    # -- the credit hook -------------------------------------------------------------------
    def summary(
        self,
        positions: Array,
        alive: Array,
        poi_positions: Array,
        poi_values: Array,
        params: RoverParams,
    ) -> RoverSummary:
        """Summary of an episode from ``positions (T, N, 2)``, ``alive (T, N)`` and the POIs."""
        poi_diff = poi_positions[None, :, None, :] - positions[:, None, :, :]
        pd2 = jnp.sum(poi_diff * poi_diff, axis=-1)  # (T, M, N)
        rover_diff = positions[:, :, None, :] - positions[:, None, :, :]
        rd2 = jnp.sum(rover_diff * rover_diff, axis=-1)
        return RoverSummary(
            delta=metric_distance(pd2, params.delta_min, self.distance_metric),
            poi_distance=jnp.sqrt(pd2),
            rover_distance=jnp.sqrt(rd2),
            alive=alive,
            poi_values=poi_values,
            observation_radius=jnp.asarray(params.observation_radius, jnp.float32),
            communication_radius=jnp.asarray(params.communication_radius, jnp.float32),
            poi_sensing_radius=jnp.asarray(params.poi_sensing_radius, jnp.float32),
        )

    def objective(
        self,
        summary: RoverSummary,
        agent_weights: Array,
        participation: Participation | None = None,
    ) -> Array:
        """System objective G of the episode for the weighted team ``agent_weights (N,)``."""
        return objective(summary, agent_weights, participation, self.coupling)

    def local_objective(self, summary: RoverSummary, agent_weights: Array) -> Array:
        """Objective of a rover alone: coupling treated as 1 (a lone rover could never score)."""
        return objective(summary, agent_weights, None, 1)

    def participation(self, summary: RoverSummary, viewer: Array) -> Participation:
        """What rover ``viewer`` senses (for D(PO))."""
        return participation_of(summary, viewer)

    def render(self, state: RoverState, params: RoverParams) -> Any:
        """RGB frame ``(H, W, 3) uint8`` of ``state``."""
        from spacemarl.envs.rover.render import render_frame

        return render_frame(self, params, [state])


def sector_masks(xb: Array, yb: Array) -> tuple[Array, Array, Array, Array]:
    """SPEC's four body-frame sectors (front-left, back-left, back-right, front-right)."""
    return ((xb > 0) & (yb >= 0), (xb <= 0) & (yb > 0), (xb < 0) & (yb <= 0), (xb >= 0) & (yb < 0))


def sum_where_reduce(weights: Array, masks: tuple[Array, ...]) -> Array:
    """``stack([sum(where(m, weights, 0), -1) for m in masks], -1)`` as ONE variadic reduce."""
    zero = jnp.zeros((), weights.dtype)
    terms = tuple(jnp.where(m, weights, zero) for m in masks)
    out = jax.lax.reduce(
        terms,
        (zero,) * len(terms),
        lambda a, b: tuple(x + y for x, y in zip(a, b, strict=True)),
        (weights.ndim - 1,),
    )
    return jnp.stack(out, axis=-1)

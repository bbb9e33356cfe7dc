"""An independent plain-NumPy reference of the rover domain, written from SPEC's ROVER DETAILS.

Nothing here imports spacemarl. Everything is float64 and deliberately literal: a team is a
*list of rover trajectories*, so "remove rover i" deletes an entry and "n extra copies of rover
i" appends n copies of its entry before the objective is recomputed from scratch. The only
vectorisation is over steps and POIs; the k smallest distances at a step are found by sorting.

Conventions (SPEC): steps t = 1..T are the positions *after* each move, the start does not
count; ``positions (T, N, 2)``, ``alive (T, N) bool`` (a dead rover counts in no objective at that
step), ``poi_positions (M, 2)``, ``poi_values (M,)``.
"""

from __future__ import annotations

import math

import numpy as np

INF = math.inf


# -- distance metric --------------------------------------------------------------------------
def delta(
    a: np.ndarray, b: np.ndarray, metric: str = "squared", delta_min: float = 1.0
) -> np.ndarray:
    """δ(a, b) = max(‖a − b‖², δ_min²) (squared) or max(‖a − b‖, δ_min) (linear), broadcast."""
    diff = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    d2 = np.sum(diff * diff, axis=-1)
    if metric == "squared":
        return np.maximum(d2, delta_min**2)
    if metric == "linear":
        return np.maximum(np.sqrt(d2), delta_min)
    raise ValueError(metric)


def euclid(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """‖a − b‖, broadcast over leading axes."""
    diff = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    return np.sqrt(np.sum(diff * diff, axis=-1))


# -- the system objective on a list of rover entries ------------------------------------------
class Scenario:
    """An episode: trajectories, alive masks, POIs and the objective's settings."""

    def __init__(
        self,
        positions: np.ndarray,
        alive: np.ndarray,
        poi_positions: np.ndarray,
        poi_values: np.ndarray,
        *,
        coupling: int = 1,
        r_obs: float = INF,
        r_c: float = INF,
        r_s: float = INF,
        metric: str = "squared",
        delta_min: float = 1.0,
    ) -> None:
        self.positions = np.asarray(positions, np.float64)  # (T, N, 2)
        self.alive = np.asarray(alive, bool)  # (T, N)
        self.poi_positions = np.asarray(poi_positions, np.float64)  # (M, 2)
        self.poi_values = np.asarray(poi_values, np.float64)  # (M,)
        self.k = int(coupling)
        self.r_obs, self.r_c, self.r_s = float(r_obs), float(r_c), float(r_s)
        self.metric, self.delta_min = metric, float(delta_min)

    @property
    def n(self) -> int:
        return self.positions.shape[1]

    @property
    def t(self) -> int:
        return self.positions.shape[0]

    def entries(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The team as a list of (trajectory (T, 2), alive (T,)) — one entry per rover."""
        return [(self.positions[:, i], self.alive[:, i]) for i in range(self.n)]

    def prefix(self, steps: int) -> Scenario:
        """The same episode cut after ``steps`` steps (for the running objective)."""
        out = Scenario.__new__(Scenario)
        out.__dict__.update(self.__dict__)
        out.positions = self.positions[:steps]
        out.alive = self.alive[:steps]
        return out


def team_value(
    sc: Scenario,
    entries: list[tuple[np.ndarray, np.ndarray]],
    k: int | None = None,
    take_part: list[np.ndarray] | None = None,
    targets: np.ndarray | None = None,
) -> float:
    """G of the team ``entries``.

    At step t POI j is observed only if at least k (alive, taking-part) entries are within r_obs
    of it; its value is then V_j / mean of the k smallest δ at t; per POI the best step counts.
    ``take_part[e] (T,) bool`` restricts entry e to some steps; ``targets (T, M) bool`` the POIs.
    """
    k = sc.k if k is None else k
    m = len(sc.poi_values)
    if not entries:
        return 0.0
    traj = np.stack([e[0] for e in entries], axis=-2)  # (T, E, 2)
    ok = np.stack([e[1] for e in entries], axis=-1)  # (T, E)
    if take_part is not None:
        ok = ok & np.stack(take_part, axis=-1)
    steps = traj.shape[0]
    if steps == 0:
        return 0.0
    d = delta(sc.poi_positions[None, :, None, :], traj[:, None, :, :], sc.metric, sc.delta_min)
    dist = euclid(sc.poi_positions[None, :, None, :], traj[:, None, :, :])  # (T, M, E)
    eligible = ok[:, None, :] & (dist <= sc.r_obs)
    if targets is not None:
        eligible = eligible & targets[:, :, None]
    total = 0.0
    for j in range(m):
        best = 0.0
        for t in range(steps):
            ds = np.sort(d[t, j][eligible[t, j]])
            if len(ds) >= k:
                best = max(best, sc.poi_values[j] / float(np.mean(ds[:k])))
        total += best
    return total


def g_loose_literal(sc: Scenario) -> float:
    """SPEC's k = 1 form: G = Σ_j V_j / min_t min_i δ(L_j, L_{i,t}) over pairs within r_obs."""
    total = 0.0
    for j in range(len(sc.poi_values)):
        best = INF
        for t in range(sc.t):
            for i in range(sc.n):
                if not sc.alive[t, i]:
                    continue
                if euclid(sc.poi_positions[j], sc.positions[t, i]) <= sc.r_obs:
                    best = min(
                        best,
                        float(
                            delta(sc.poi_positions[j], sc.positions[t, i], sc.metric, sc.delta_min)
                        ),
                    )
        if math.isfinite(best):
            total += sc.poi_values[j] / best
    return total


def G(sc: Scenario) -> float:
    """The team objective of the whole team."""
    return team_value(sc, sc.entries())


def G_without(sc: Scenario, i: int) -> float:
    """G(z_−i): rover i's whole trajectory removed."""
    ents = sc.entries()
    del ents[i]
    return team_value(sc, ents)


def P(sc: Scenario, i: int) -> float:
    """P_i: G with rover i alone (coupling treated as 1)."""
    return team_value(sc, [sc.entries()[i]], k=1)


def D(sc: Scenario, i: int) -> float:
    """D_i = G(z) − G(z_−i)."""
    return G(sc) - G_without(sc, i)


def D_po(sc: Scenario, i: int) -> float:
    """D(PO)_i: the difference computed from what rover i senses.

    At each step only rovers within r_c of rover i (rover i always) take part, and only POIs
    within r_s of rover i count, in both G(z) and G(z_−i).
    """
    me = sc.positions[:, i]  # (T, 2)
    ents = sc.entries()
    take = [euclid(sc.positions[:, e], me) <= sc.r_c for e in range(sc.n)]
    take[i] = np.ones(sc.t, bool)
    targets = euclid(sc.poi_positions[None, :, :], me[:, None, :]) <= sc.r_s  # (T, M)
    with_i = team_value(sc, ents, take_part=take, targets=targets)
    without = team_value(
        sc, ents[:i] + ents[i + 1 :], take_part=take[:i] + take[i + 1 :], targets=targets
    )
    return with_i - without


def D_pp_n(sc: Scenario, i: int, n: int) -> float:
    """D++_i(n) = [G(z with n extra copies of rover i's trajectory) − G(z)] / n."""
    ents = sc.entries()
    return (team_value(sc, ents + [ents[i]] * n) - team_value(sc, ents)) / n


def D_pp(sc: Scenario, i: int) -> float:
    """SPEC's selection: D if D++(N−1) ≤ D, else the first D++(n) that exceeds D."""
    d = D(sc, i)
    if sc.n < 2:
        return d
    top = D_pp_n(sc, i, sc.n - 1)
    if top <= d:
        return d
    for n in range(1, sc.n):
        v = D_pp_n(sc, i, n)
        if v > d:
            return v
    raise AssertionError("unreachable: top > d")


def credit(sc: Scenario, structure: str) -> np.ndarray:
    """Each rover's episodic credit under ``structure``."""
    if structure == "global":
        return np.full(sc.n, G(sc))
    fn = {"local": P, "difference": D, "difference_po": D_po, "dpp": D_pp}[structure]
    return np.array([fn(sc, i) for i in range(sc.n)])


def running_credit(sc: Scenario, structure: str) -> np.ndarray:
    """``(T, N)``: the credit of the running objective over steps 1..t."""
    return np.stack([credit(sc.prefix(t + 1), structure) for t in range(sc.t)])


def per_step_rewards(sc: Scenario, structure: str) -> np.ndarray:
    """``(T, N)``: r_t = F(1..t) − F(1..t−1) of the running objective."""
    run = running_credit(sc, structure)
    return np.diff(np.concatenate([np.zeros((1, sc.n)), run]), axis=0)


# -- sensors --------------------------------------------------------------------------------
def body_frame(d: np.ndarray, theta: float) -> tuple[float, float]:
    """Displacement ``d (2,)`` in the body frame of heading θ: (x_b forward, y_b left)."""
    x_b = math.cos(theta) * d[0] + math.sin(theta) * d[1]
    y_b = -math.sin(theta) * d[0] + math.cos(theta) * d[1]
    return x_b, y_b


def quadrant(x_b: float, y_b: float) -> int | None:
    """SPEC's rule: 0 front-left, 1 back-left, 2 back-right, 3 front-right; None at the origin."""
    if x_b > 0 and y_b >= 0:
        return 0
    if x_b <= 0 and y_b > 0:
        return 1
    if x_b < 0 and y_b <= 0:
        return 2
    if x_b >= 0 and y_b < 0:
        return 3
    return None


def sense(
    positions: np.ndarray,
    headings: np.ndarray,
    alive: np.ndarray,
    poi_positions: np.ndarray,
    poi_values: np.ndarray,
    *,
    r_c: float = INF,
    r_s: float = INF,
    metric: str = "squared",
    delta_min: float = 1.0,
) -> np.ndarray:
    """``(N, 8)`` readings [rover q0..q3, POI q0..q3] (no noise, no dropout).

    Rover sensor: Σ over other (alive) rovers in q within r_c of 1 / δ; POI sensor: Σ over POIs
    in q within r_s of V_j / δ. A dead rover reads all zeros.
    """
    positions = np.asarray(positions, np.float64)
    n = positions.shape[0]
    out = np.zeros((n, 8))
    for i in range(n):
        if not alive[i]:
            continue
        for o in range(n):
            if o == i or not alive[o]:
                continue
            d = positions[o] - positions[i]
            if euclid(positions[o], positions[i]) > r_c:
                continue
            q = quadrant(*body_frame(d, float(headings[i])))
            if q is not None:
                out[i, q] += 1.0 / float(delta(positions[o], positions[i], metric, delta_min))
        for j in range(len(poi_values)):
            d = np.asarray(poi_positions[j], np.float64) - positions[i]
            if euclid(poi_positions[j], positions[i]) > r_s:
                continue
            q = quadrant(*body_frame(d, float(headings[i])))
            if q is not None:
                out[i, 4 + q] += poi_values[j] / float(
                    delta(poi_positions[j], positions[i], metric, delta_min)
                )
    return out


# -- motion ---------------------------------------------------------------------------------
def move(
    position: np.ndarray,
    heading: float,
    action: np.ndarray,
    *,
    step_scale: float = 1.0,
    bounded: bool = True,
    world: tuple[float, float] = (40.0, 40.0),
    alive: bool = True,
) -> tuple[np.ndarray, float]:
    """One rover's move: displacement R(θ)·(dy, dx)·step_scale; heading = its direction.

    ``action = (dx, dy)`` clipped to [−1, 1]²; a dead rover does not move; a zero displacement
    keeps the heading; the position is clipped to [0, W] × [0, H] when ``bounded``.
    """
    dx, dy = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
    if not alive:
        return np.asarray(position, np.float64).copy(), float(heading)
    c, s = math.cos(heading), math.sin(heading)
    # R(θ) applied to (forward, lateral) = (dy, dx)
    disp = np.array([c * dy - s * dx, s * dy + c * dx]) * step_scale
    new = np.asarray(position, np.float64) + disp
    if bounded:
        new = np.clip(new, [0.0, 0.0], list(world))
    if disp[0] == 0 and disp[1] == 0:
        return new, float(heading)
    return new, math.atan2(disp[1], disp[0])

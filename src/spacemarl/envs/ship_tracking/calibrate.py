"""Calibration of the tilt limit T and the footprint half-width h (SPEC §5).

In this order: the tilt limit first — the oracle (a central planner that knows the ship's
position) must cover ≥ 95 % of the steps in exp. 1 — then the footprint, so that random tilting
(a uniform discrete action each step) covers 50.1 % ± 2 points in exp. 1, the seed's figure.
Both knobs act on both policies (a larger footprint helps the oracle too), so the search walks
the tilt limits upwards (whole cells) and, for each, finds by bisection the footprint at which
random tilting covers 50.1 %; the first (smallest) tilt limit whose pair also gives the oracle
≥ 95 % is the calibration.

Run ``python -m spacemarl.envs.ship_tracking.calibrate`` to print the grid and the choice; the
chosen values are the defaults of :class:`~spacemarl.envs.ship_tracking.env.ShipTrackingParams`
and are recorded with the measured coverages in ``docs/envs/ship-tracking.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.envs.ship_tracking.env import ShipTrackingEnv, ShipTrackingParams
from spacemarl.envs.ship_tracking.heuristics import SCRIPTED_POLICIES, ScriptedPolicy

Array = jax.Array

SEED_RANDOM_COVERAGE = 0.501  # the seed's random camera motion, exp. 1
RANDOM_BAND = 0.02  # ± 2 points (SPEC §5)
ORACLE_FLOOR = 0.95  # the oracle's coverage the tilt limit must allow (SPEC §5)
CALIBRATION_SEED = 2024  # the fixed key of every calibration measurement
CALIBRATION_EPISODES = 1000


@functools.lru_cache(maxsize=64)
def _coverage_kernel(env: ShipTrackingEnv, policy: ScriptedPolicy) -> Any:
    """The jitted ``(params, keys) -> (E,)`` coverage of ``policy`` on ``env`` (compiled once
    per environment and policy; ``params`` is traced, so a calibration grid reuses it)."""

    def one(params: ShipTrackingParams, key: Array) -> Array:
        k_reset, k_run = jax.random.split(key)
        state, _ = env.reset(k_reset, params)

        def body(state: Any, k: Array) -> tuple[Any, Array]:
            k_act, k_step = jax.random.split(k)
            state, ts = env.step_once(k_step, state, policy(env, state, params, k_act), params)
            return state, ts.info.coverage

        _, coverage = jax.lax.scan(body, state, jax.random.split(k_run, env.max_steps))
        return coverage[-1]

    return jax.jit(jax.vmap(one, in_axes=(None, 0)))


def episode_coverage(
    env: ShipTrackingEnv,
    params: ShipTrackingParams,
    policy: str | ScriptedPolicy,
    keys: Array,
) -> Array:
    """Coverage ``(E,) float32`` of one episode per key, played by a scripted policy.

    Args:
        env, params: the environment.
        policy: a name of :data:`SCRIPTED_POLICIES` or ``policy(env, state, params, key)``.
        keys: ``(E, 2)`` PRNG keys; episode ``e`` resets from ``split(keys[e])[0]`` and draws
            its actions and transitions from the rest.
    """
    act = SCRIPTED_POLICIES[policy] if isinstance(policy, str) else policy
    return _coverage_kernel(env, act)(params, keys)


def mean_coverage(
    env: ShipTrackingEnv,
    params: ShipTrackingParams,
    policy: str | ScriptedPolicy,
    episodes: int = CALIBRATION_EPISODES,
    seed: int = CALIBRATION_SEED,
) -> float:
    """Mean coverage of ``policy`` over ``episodes`` episodes of the fixed keys of ``seed``."""
    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    return float(jnp.mean(episode_coverage(env, params, policy, keys)))


@dataclasses.dataclass(frozen=True)
class Calibration:
    """The calibration's result.

    Attributes:
        tilt_limit, footprint_half_width: the chosen T and h (``None`` when no T qualified).
        grid: one row per tilt limit tried: ``(T, h, random coverage, oracle coverage)`` with
            the h that puts random tilting at 50.1 %.
    """

    tilt_limit: float | None
    footprint_half_width: float | None
    grid: tuple[tuple[float, float, float, float], ...]


def footprint_for(
    env: ShipTrackingEnv,
    params: ShipTrackingParams,
    target: float = SEED_RANDOM_COVERAGE,
    low: float = 0.0,
    high: float = 8.0,
    tolerance: float = 0.005,
    episodes: int = CALIBRATION_EPISODES,
    seed: int = CALIBRATION_SEED,
) -> float:
    """The footprint half-width h (to ``tolerance`` cells) at which random tilting covers
    ``target`` with ``params``' tilt limit, by bisection.

    On the fixed keys the random actions do not depend on h and a larger footprint holds every
    cell a smaller one holds (rim draws included), so the coverage rises with h episode by
    episode and bisection applies. The result is rounded to 2 decimals.
    """

    def random_at(half: float) -> float:
        trial = dataclasses.replace(params, footprint_half_width=half)
        return mean_coverage(env, trial, "random", episodes, seed)

    while high - low > tolerance:
        middle = 0.5 * (low + high)
        if random_at(middle) < target:
            low = middle
        else:
            high = middle
    return round(0.5 * (low + high), 2)


def calibrate(
    env: ShipTrackingEnv,
    base: ShipTrackingParams,
    tilt_limits: Sequence[float] = (1.0, 2.0, 3.0, 4.0),
    episodes: int = CALIBRATION_EPISODES,
    seed: int = CALIBRATION_SEED,
) -> Calibration:
    """Walk the tilt limits upwards; for each, the h that puts random tilting at 50.1 %
    (:func:`footprint_for`); the first T whose pair gives the oracle ≥ 95 % is chosen (every
    tilt limit is measured, for the record)."""
    grid: list[tuple[float, float, float, float]] = []
    chosen: tuple[float, float] | None = None
    for limit in tilt_limits:
        with_limit = dataclasses.replace(base, tilt_limit=float(limit))
        half = footprint_for(env, with_limit, episodes=episodes, seed=seed)
        params = dataclasses.replace(with_limit, footprint_half_width=half)
        random = mean_coverage(env, params, "random", episodes, seed)
        oracle = mean_coverage(env, params, "oracle", episodes, seed)
        grid.append((float(limit), half, random, oracle))
        qualifies = abs(random - SEED_RANDOM_COVERAGE) <= RANDOM_BAND and oracle >= ORACLE_FLOOR
        if chosen is None and qualifies:
            chosen = (float(limit), half)
    if chosen is None:
        return Calibration(None, None, tuple(grid))
    return Calibration(chosen[0], chosen[1], tuple(grid))


def main(argv: Sequence[str] | None = None) -> int:
    """Print the calibration grid of exp. 1 and the chosen (T, h)."""
    from spacemarl.envs.ship_tracking.presets import make_ship_tracking

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=CALIBRATION_EPISODES)
    parser.add_argument("--seed", type=int, default=CALIBRATION_SEED)
    args = parser.parse_args(argv)
    env, params = make_ship_tracking("exp1")
    result = calibrate(env, params, episodes=args.episodes, seed=args.seed)
    print("| T | h | random | oracle |\n| ---: | ---: | ---: | ---: |")
    for limit, half, random, oracle in result.grid:
        print(f"| {limit:g} | {half:g} | {100 * random:.1f} % | {100 * oracle:.1f} % |")
    print(f"chosen: T = {result.tilt_limit}, h = {result.footprint_half_width}")
    if result.tilt_limit is not None and result.footprint_half_width is not None:
        chosen = dataclasses.replace(
            params, tilt_limit=result.tilt_limit, footprint_half_width=result.footprint_half_width
        )
        for preset in ("exp1", "exp2"):
            for action_type in ("discrete", "continuous"):
                for communication in (False, True):
                    env_p, _ = make_ship_tracking(
                        preset, action_type=action_type, communication=communication
                    )
                    scores = {
                        name: mean_coverage(env_p, chosen, name, args.episodes, args.seed)
                        for name in ("random", "heuristic", "oracle")
                    }
                    line = ", ".join(f"{n} {100 * v:.1f} %" for n, v in scores.items())
                    comm = "communication" if communication else "no communication"
                    print(f"{preset}, {action_type}, {comm}: {line}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

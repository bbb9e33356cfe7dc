"""Reproduction ``eos`` (seed 001): DQN and A2C on the Earth-observation constellation.

Three parts, as in the document's chapter 4:

- **single** — environment tuning: one satellite (R1), DQN against A2C at the three coverage
  settings (75 %, 12.5–25 %, 25–50 %). The document reports that A2C reaches the 200-capture cap
  after about 2000 episodes at 12.5–25 % while DQN stalls (its ε reaches the floor too early).
- **indirect** — two satellites on one orbit with capture / downlink / noop, A2C independent
  learners, observation ``independent`` / ``partial`` / ``full`` × reward R1, R2, R3. The
  document reports that R2 learns fastest.
- **direct** — A2C with R2 on ``direct-2-heterogeneous``, ``direct-3-homogeneous`` (reports:
  never 600 captures, transfers drop to 0) and ``direct-3-heterogeneous`` (reports: 50–60
  captures per episode with very few transfers — "lazy agents").

One runner cell trains one algorithm on one setting with the seeds vmapped
(:func:`train_cell`); it logs, every ``log_every`` updates, the mean images captured,
transferred and downlinked, the length and the team return of the training episodes that
finished in that interval (:class:`EpisodeLog` counts them inside the jitted run), evaluates the
greedy policies and the heuristic on fixed evaluation keys, and saves the trained parameters.
:func:`run` builds the grid, the figures, the claims table and ``report.md``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from tqdm.auto import tqdm

from spacemarl.algos.a2c import A2C, A2CConfig
from spacemarl.algos.dqn import DQN, DQNConfig
from spacemarl.analysis import plots
from spacemarl.analysis.provenance import provenance_markdown
from spacemarl.analysis.report import (
    figures_markdown,
    format_ci,
    iqm_summary,
    markdown_table,
    write_csv,
)
from spacemarl.analysis.stats import paired_difference, running_average
from spacemarl.core.types import TimeStep
from spacemarl.core.wrappers import Wrapper
from spacemarl.envs.eos import EOSEnv, EOSParams, heuristic_policy, make_eos
from spacemarl.experiments.runs import begin_run
from spacemarl.runner import Cell, run_grid
from spacemarl.storage import save_pytree, write_text_atomic

Array = jax.Array
NAME = "eos"
CELL_FN = "spacemarl.experiments.eos:train_cell"
COVERAGES: tuple[str, ...] = ("75", "12.5-25", "25-50")
OBSERVATIONS: tuple[str, ...] = ("independent", "partial", "full")
REWARDS: tuple[str, ...] = ("r1", "r2", "r3")
DIRECT: tuple[str, ...] = (
    "direct-2-heterogeneous",
    "direct-3-homogeneous",
    "direct-3-heterogeneous",
)
CURVE_METRICS: tuple[str, ...] = ("captured", "transferred", "downlinked", "length", "team_return")
EVAL_KEY_SEED = 10_001  # evaluation keys: the same for every cell, never used for training
FINAL_FRACTION = 0.1  # "final" training level: the last 10 % of the log points
INITIAL_FRACTION = 0.1  # "initial" training level: the first 10 % (after the first episodes)
REACH_CAP_FRACTION = 0.95  # "reaches the cap": the IQM's lower bound ≥ 95 % of the cap
LAZY_TRANSFER_RATIO = 0.1  # "few transfers": transferred < 10 % of captured
STOP_TRANSFER_RATIO = 0.1  # "stop transferring": final transfers ≤ 10 % of the initial level
SEED_BAND = (50.0, 60.0)  # direct-3-heterogeneous captures per episode, the document's range


# -- episode statistics inside the jitted run ------------------------------------------------
@struct.dataclass
class EpisodeLogState:
    """Wrapper state: the EOS state and running totals over the episodes finished so far.

    Attributes:
        env_state: the wrapped :class:`~spacemarl.envs.eos.EOSState`.
        episodes: ``() int32`` episodes finished.
        captured, transferred, downlinked: ``() int32`` team totals summed over those episodes.
        length: ``() int32`` their summed lengths; capped: ``() int32`` how many reached the
            capture cap; starved: ``() int32`` how many ended in starvation.
        team_return: ``() float32`` their summed team returns.
        running_return: ``() float32`` team return of the episode in progress.
    """

    env_state: Any
    episodes: Array
    captured: Array
    transferred: Array
    downlinked: Array
    length: Array
    capped: Array
    starved: Array
    team_return: Array
    running_return: Array

    @property
    def time(self) -> Array:
        """Steps taken in the current episode."""
        return self.env_state.time


class EpisodeLog(Wrapper):
    """Counts, inside the training state, what every finished EOS episode captured.

    On the auto-resetting ``step`` path the EOS time step's ``info`` still holds the finished
    episode's :class:`~spacemarl.envs.eos.EOSMetrics` (the reset replaces only observations,
    masks and liveness), so each finished episode adds its totals to the running sums; the
    difference of two snapshots divided by the episodes between them is the mean per episode.
    """

    def __init__(self, env: EOSEnv, params: EOSParams) -> None:
        super().__init__(env)
        self.cap = capture_cap(env, params)

    def wrap_reset(
        self, key: Array, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[EpisodeLogState, TimeStep]:
        """Zeroed totals around the inner state."""
        del key, params
        env_state, ts = inner
        zero, fzero = jnp.int32(0), jnp.float32(0.0)
        state = EpisodeLogState(env_state, zero, zero, zero, zero, zero, zero, zero, fzero, fzero)
        return state, ts

    def wrap_step(
        self, state: EpisodeLogState, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[EpisodeLogState, TimeStep]:
        """Add a finished episode's totals (on ``step_env`` the time limit counts as an end)."""
        del params
        env_state, ts = inner
        info = ts.info
        done = ts.done | (env_state.time >= self.max_steps)
        ended = done.astype(jnp.int32)
        ret = state.running_return + jnp.sum(ts.reward)
        new = EpisodeLogState(
            env_state=env_state,
            episodes=state.episodes + ended,
            captured=state.captured + ended * info.captured_total,
            transferred=state.transferred + ended * info.transferred_total,
            downlinked=state.downlinked + ended * info.downlinked_total,
            length=state.length + ended * info.length,
            capped=state.capped + ended * (info.captured_total >= self.cap).astype(jnp.int32),
            starved=state.starved + ended * info.starved.astype(jnp.int32),
            team_return=state.team_return + jnp.where(done, ret, 0.0),
            running_return=jnp.where(done, 0.0, ret),
        )
        return new, ts

    def unwrap_state(self, state: EpisodeLogState) -> Any:
        """The EOS state inside."""
        return state.env_state


@struct.dataclass
class LogPoint:
    """Snapshot of one seed's run after a block of ``log_every`` updates.

    Attributes:
        env_steps: ``() int32`` team transitions collected so far.
        episodes, captured, transferred, downlinked, length, capped, starved: ``() int32``
            running totals summed over the ``num_envs`` environments.
        team_return: ``() float32`` summed team returns of the finished episodes.
        diagnostic: ``() float32`` A2C: mean policy entropy over the block; DQN: ε in use.
    """

    env_steps: Array
    episodes: Array
    captured: Array
    transferred: Array
    downlinked: Array
    length: Array
    capped: Array
    starved: Array
    team_return: Array
    diagnostic: Array


def capture_cap(env: EOSEnv, params: EOSParams) -> int:
    """The team's capture cap: ``capture_cap_factor · N · M0`` (200, 400, 600 by default)."""
    memory = env.num_agents * int(params.memory_capacity)
    return math.ceil(float(params.capture_cap_factor) * memory)


# -- what one cell trains ---------------------------------------------------------------------
@dataclass(frozen=True)
class CellSpec:
    """One algorithm on one EOS setting (the JSON kwargs of a runner cell).

    Attributes:
        part: ``single``, ``indirect`` or ``direct``.
        algo: ``a2c`` or ``dqn``.
        preset: an EOS preset; overrides: ``make_eos`` overrides (coverage, reward).
        config: fields of :class:`A2CConfig` / :class:`DQNConfig`.
        updates: training updates; log_every: updates between log points.
        seeds: seeds vmapped in the cell; seed: the base key; eval_episodes: evaluation
            episodes per seed (the same keys for every cell).
    """

    part: str
    algo: str
    preset: str
    overrides: dict[str, Any]
    config: dict[str, Any]
    updates: int
    log_every: int
    seeds: int
    seed: int
    eval_episodes: int

    @property
    def key(self) -> str:
        """File-safe cell key, e.g. ``single-12.5-25-a2c`` or ``indirect-partial-r2-a2c``."""
        if self.part == "single":
            return f"single-{self.overrides['coverage']}-{self.algo}"
        if self.part == "indirect":
            return f"{self.preset}-{self.overrides['reward']}-{self.algo}"
        return f"{self.preset}-{self.algo}"

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (lists for tuples)."""
        return json.loads(json.dumps(asdict(self)))

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> CellSpec:
        """Inverse of :meth:`to_json` (tuple-valued config fields restored)."""
        config = {k: tuple(v) if isinstance(v, list) else v for k, v in data["config"].items()}
        return cls(**{**data, "config": config})


def make_algo(spec: CellSpec, env: EpisodeLog) -> A2C | DQN:
    """The learner of ``spec`` on the wrapped environment."""
    if spec.algo == "a2c":
        return A2C(env, A2CConfig(**spec.config))
    if spec.algo == "dqn":
        config = DQNConfig(**{"total_updates": spec.updates, **spec.config})
        return DQN(env, config)
    raise ValueError(f"{NAME}: algo = {spec.algo!r} is not allowed; expected 'a2c' or 'dqn'")


def train_keys(seed: int, seeds: int) -> Array:
    """``(seeds, 2)`` training keys: seed ``i`` of every cell gets the same key (pairing)."""
    return jax.random.split(jax.random.PRNGKey(seed), seeds)


def eval_keys(n: int) -> Array:
    """``(n, 2)`` fixed evaluation keys, shared by every cell and the heuristic."""
    return jax.random.split(jax.random.PRNGKey(EVAL_KEY_SEED), n)


def _snapshot(state: Any, diagnostic: Array) -> LogPoint:
    log: EpisodeLogState = state.env_state  # leaves (num_envs,)
    return LogPoint(
        env_steps=state.env_steps,
        episodes=jnp.sum(log.episodes),
        captured=jnp.sum(log.captured),
        transferred=jnp.sum(log.transferred),
        downlinked=jnp.sum(log.downlinked),
        length=jnp.sum(log.length),
        capped=jnp.sum(log.capped),
        starved=jnp.sum(log.starved),
        team_return=jnp.sum(log.team_return),
        diagnostic=diagnostic,
    )


def make_trainer(algo: A2C | DQN, log_every: int) -> Any:
    """``advance(states, n_points) -> (states, LogPoint)``, vmapped over seeds and jitted.

    Each log point runs ``log_every`` updates (``lax.scan``) and snapshots the episode totals;
    the returned leaves are ``(seeds, n_points)``.
    """

    def block(state: Any, _: None) -> tuple[Any, LogPoint]:
        metrics: Any
        state, metrics = jax.lax.scan(lambda s, _: algo.update(s), state, None, length=log_every)
        diagnostic = jnp.mean(metrics.entropy) if isinstance(algo, A2C) else metrics.epsilon[-1]
        return state, _snapshot(state, diagnostic)

    def advance(state: Any, n_points: int) -> tuple[Any, LogPoint]:
        return jax.lax.scan(block, state, None, length=n_points)

    def advance_seeds(states: Any, n_points: int) -> tuple[Any, LogPoint]:
        return jax.vmap(lambda s: advance(s, n_points))(states)

    return jax.jit(advance_seeds, static_argnums=1)


def per_episode(totals: np.ndarray, episodes: np.ndarray) -> np.ndarray:
    """Mean per finished episode in each log interval from running totals.

    Args:
        totals: ``(seeds, T)`` running sums (e.g. images captured over finished episodes).
        episodes: ``(seeds, T)`` running count of finished episodes.

    Returns:
        ``(seeds, T)`` float64: ``Δtotal / Δepisodes`` for each interval; an interval in which
        no episode finished repeats the previous value, and intervals before the first finished
        episode take the first measured value (0 if none ever finished).
    """
    totals = np.asarray(totals, np.float64)
    episodes = np.asarray(episodes, np.float64)
    d_total = np.diff(totals, axis=-1, prepend=0.0)
    d_eps = np.diff(episodes, axis=-1, prepend=0.0)
    out = np.full(totals.shape, np.nan)
    np.divide(d_total, d_eps, out=out, where=d_eps > 0)
    for row in out:
        finite = np.flatnonzero(np.isfinite(row))
        if finite.size == 0:
            row[:] = 0.0
            continue
        row[: finite[0]] = row[finite[0]]
        for t in range(finite[0] + 1, row.shape[0]):
            if not np.isfinite(row[t]):
                row[t] = row[t - 1]
    return out


# -- evaluation -------------------------------------------------------------------------------
def evaluate_episodes(env: EOSEnv, params: EOSParams, act: Any, keys: Array) -> dict[str, Array]:
    """Play one episode per key with ``act(state, ts, key) -> (N,) int32`` until every ends.

    Args:
        env, params: the (unwrapped) EOS environment.
        act: the team's policy; sees the true state (for the heuristic) and the time step.
        keys: ``(E, 2)`` evaluation keys.

    Returns:
        ``captured``, ``transferred``, ``downlinked``, ``length`` ``(E,) int32`` team totals of
        each episode, ``team_return`` ``(E,) float32`` and ``starved`` ``(E,) bool``.
    """

    def reset(key: Array) -> Any:
        k_reset, k_run = jax.random.split(key)
        state, ts = env.reset(k_reset, params)
        return state, ts, k_run

    states, timesteps, run_keys = jax.vmap(reset)(keys)
    n = keys.shape[0]
    metrics = timesteps.info
    carry = (
        states,
        timesteps,
        run_keys,
        jnp.zeros((n,), bool),
        jnp.zeros((n,), jnp.float32),
        metrics,
        jnp.int32(0),
    )

    def one_step(state: Any, ts: TimeStep, key: Array) -> tuple[Any, TimeStep, Array]:
        key, k_act, k_step = jax.random.split(key, 3)
        state, nxt = env.step(k_step, state, act(state, ts, k_act), params)
        return state, nxt, key

    def cond(c: Any) -> Array:
        return (~jnp.all(c[3])) & (c[6] < env.max_steps)

    def body(c: Any) -> Any:
        state, ts, key, done, ret, final, t = c
        state, nxt, key = jax.vmap(one_step)(state, ts, key)
        live = ~done
        ret = ret + jnp.where(live, jnp.sum(nxt.reward, axis=-1), 0.0)
        ending = live & nxt.done
        final = jax.tree_util.tree_map(
            lambda new, old: jnp.where(ending.reshape((-1,) + (1,) * (new.ndim - 1)), new, old),
            nxt.info,
            final,
        )
        return state, nxt, key, done | nxt.done, ret, final, t + 1

    _, _, _, _, ret, final, _ = jax.lax.while_loop(cond, body, carry)
    return {
        "captured": final.captured_total,
        "transferred": final.transferred_total,
        "downlinked": final.downlinked_total,
        "length": final.length,
        "team_return": ret,
        "starved": final.starved,
    }


def evaluate_learned(
    algo: A2C | DQN, states: Any, env: EOSEnv, params: EOSParams, keys: Array
) -> dict[str, np.ndarray]:
    """Greedy evaluation of every seed's policy on ``keys``: leaves ``(seeds, E)``."""

    def one(state: Any) -> dict[str, Array]:
        policy = algo.policy(state)

        def act(env_state: Any, ts: TimeStep, key: Array) -> Array:
            del env_state
            return policy(ts.obs, key, ts.action_mask)

        return evaluate_episodes(env, params, act, keys)

    out = jax.jit(jax.vmap(one))(states)
    return {k: np.asarray(v) for k, v in out.items()}


def evaluate_heuristic(env: EOSEnv, params: EOSParams, keys: Array) -> dict[str, np.ndarray]:
    """The scripted heuristic (``envs/eos/heuristics.py``) on ``keys``: leaves ``(E,)``."""

    def act(state: Any, ts: TimeStep, key: Array) -> Array:
        del ts, key
        return heuristic_policy(env, state, params)

    out = jax.jit(lambda k: evaluate_episodes(env, params, act, k))(keys)
    return {k: np.asarray(v) for k, v in out.items()}


def _lists(values: Any) -> Any:
    return np.asarray(values, dtype=np.float64).tolist()


def train_cell(cell_dir: Path, spec: dict[str, Any], progress: bool = False) -> dict[str, Any]:
    """Train one algorithm on one EOS setting (seeds vmapped), evaluate, save the parameters.

    Args:
        cell_dir: the cell's artefact folder (``params.msgpack``, ``policy.json``).
        spec: a :meth:`CellSpec.to_json` dict.
        progress: draw a progress bar over blocks of log points.

    Returns:
        JSON: ``spec``; ``cap``; ``env_steps`` ``(T,)``; ``episodes`` ``(seeds, T)`` finished
        training episodes; per-episode training curves ``curves[metric]`` ``(seeds, T)`` for
        ``captured``, ``transferred``, ``downlinked``, ``length``, ``team_return`` and
        ``reached_cap`` (fraction of the interval's episodes at the cap); ``diagnostic``
        ``(seeds, T)`` (A2C entropy / DQN ε); ``eval[metric]`` ``(seeds, E)`` greedy evaluation
        totals; ``heuristic[metric]`` ``(E,)``; ``seconds``; the parameter file's name.
    """
    cell = CellSpec.from_json(spec)
    env, params = make_eos(cell.preset, **cell.overrides)
    wrapped = EpisodeLog(env, params)
    algo = make_algo(cell, wrapped)
    if isinstance(algo, DQN):
        algo.check_memory(cell.seeds)
    if cell.updates % cell.log_every:
        raise ValueError(
            f"{NAME}: updates = {cell.updates} must be a multiple of log_every = {cell.log_every}"
        )
    n_points = cell.updates // cell.log_every
    started = time.perf_counter()
    states = jax.jit(jax.vmap(algo.init, in_axes=(0, None)))(
        train_keys(cell.seed, cell.seeds), params
    )
    advance = make_trainer(algo, cell.log_every)
    block = max(1, n_points // 10)
    pieces: list[LogPoint] = []
    bar = tqdm(total=n_points, desc=cell.key, disable=not progress, leave=False)
    done = 0
    while done < n_points:
        n = min(block, n_points - done)
        states, points = advance(states, n)
        pieces.append(jax.device_get(points))
        done += n
        bar.update(n)
    bar.close()
    log = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=1), *pieces)
    train_seconds = time.perf_counter() - started

    keys = eval_keys(cell.eval_episodes)
    final = evaluate_learned(algo, states, env, params, keys)
    heuristic = evaluate_heuristic(env, params, keys)
    cap = capture_cap(env, params)
    final["reached_cap"] = (final["captured"] >= cap).astype(np.float64)
    heuristic["reached_cap"] = (heuristic["captured"] >= cap).astype(np.float64)

    cell_dir.mkdir(parents=True, exist_ok=True)
    save_pytree(cell_dir / "params.msgpack", states.params)
    description = {"spec": cell.to_json(), "layout": "params leaves stacked (seeds, ...)"}
    write_text_atomic(cell_dir / "policy.json", json.dumps(description, indent=2))

    episodes = np.asarray(log.episodes)
    curves = {
        metric: per_episode(getattr(log, metric), episodes).tolist() for metric in CURVE_METRICS
    }
    curves["reached_cap"] = per_episode(log.capped, episodes).tolist()
    return {
        "spec": cell.to_json(),
        "cap": cap,
        "env_steps": np.asarray(log.env_steps[0]).astype(np.int64).tolist(),
        "episodes": episodes.astype(np.int64).tolist(),
        "curves": curves,
        "diagnostic": _lists(log.diagnostic),
        "eval": {k: _lists(v) for k, v in final.items()},
        "heuristic": {k: _lists(v) for k, v in heuristic.items()},
        "train_seconds": train_seconds,
        "seconds": time.perf_counter() - started,
        "params": "params.msgpack",
    }


# -- sizes and the grid -----------------------------------------------------------------------
SMALL_A2C: dict[str, Any] = {
    "num_envs": 32,
    "rollout_length": 5,
    "learning_rate": 1e-3,
    "trunk_sizes": (64, 64),
    "trunk_activations": ("relu", "tanh"),
}
SMALL_DQN: dict[str, Any] = {
    "num_envs": 32,
    "batch_size": 128,
    "learning_starts": 512,
    "hidden_sizes": (64, 64),
}


@dataclass(frozen=True)
class Size:
    """How big a run of this reproduction is.

    Attributes:
        seeds: seeds per cell (vmapped; the same keys in every cell).
        eval_episodes: greedy evaluation episodes per seed.
        points: log points per cell.
        single_updates: A2C updates of a single-agent cell; dqn_updates: DQN updates.
        multi_updates: A2C updates of a two- or three-satellite cell.
        a2c, dqn: config fields for every A2C / DQN cell (defaults: the seed's).
        coverages: single-agent coverage settings; observations, rewards: the indirect grid;
            direct: the direct-cooperation presets.
    """

    seeds: int
    eval_episodes: int
    points: int
    single_updates: int
    dqn_updates: int
    multi_updates: int
    a2c: dict[str, Any] = field(default_factory=dict)
    dqn: dict[str, Any] = field(default_factory=dict)
    coverages: tuple[str, ...] = COVERAGES
    observations: tuple[str, ...] = OBSERVATIONS
    rewards: tuple[str, ...] = REWARDS
    direct: tuple[str, ...] = DIRECT


SIZES: dict[str, Size] = {
    # the pipeline in seconds: every part, tiny networks and budgets
    "smoke": Size(
        seeds=2,
        eval_episodes=2,
        points=4,
        single_updates=8,
        dqn_updates=8,
        multi_updates=8,
        a2c={**SMALL_A2C, "num_envs": 4, "trunk_sizes": (8,), "trunk_activations": ("tanh",)},
        dqn={
            **SMALL_DQN,
            "num_envs": 4,
            "batch_size": 16,
            "learning_starts": 16,
            "hidden_sizes": (8,),
        },
        coverages=("12.5-25",),
        observations=("partial",),
        rewards=("r1", "r2"),
        direct=("direct-3-heterogeneous",),
    ),
    # minutes on 2 cores: the single-agent claim at a size where A2C is expected to reach the
    # cap (480 k team steps per seed; two scratch seeds of this config were at the cap by
    # ≈ 2000 updates), plus one observation mode of the indirect grid and the two
    # three-satellite scenarios at a short budget
    "quick": Size(
        seeds=3,
        eval_episodes=4,
        points=100,
        single_updates=3000,
        dqn_updates=9000,
        multi_updates=600,
        a2c=SMALL_A2C,
        dqn=SMALL_DQN,
        coverages=("12.5-25",),
        observations=("partial",),
        direct=("direct-3-homogeneous", "direct-3-heterogeneous"),
    ),
    # every cell of the grid, small networks (≈ 40 min on the 2 shared cores the quick run
    # took 10.5 min on; ≈ 15–20 min on 2 unshared cores — estimated from its cell timings)
    "medium": Size(
        seeds=3,
        eval_episodes=8,
        points=100,
        single_updates=3000,
        dqn_updates=9000,
        multi_updates=1000,
        a2c=SMALL_A2C,
        dqn=SMALL_DQN,
    ),
    # the document's scale: its networks and hyper-parameters (A2C 1024 ReLU → 512 tanh,
    # lr 3e-4, 16 envs × 5 steps, 8–24 M team steps per cell; DQN Table 3.1 with one env,
    # 500 k steps); a GPU run
    "full": Size(
        seeds=10,
        eval_episodes=16,
        points=500,
        single_updates=100_000,
        dqn_updates=500_000,
        multi_updates=300_000,
        a2c={"num_envs": 16, "rollout_length": 5},
        dqn={"num_envs": 1},  # Table 3.1: one gradient step per environment step
    ),
}


def cells_for(size: Size, seed: int = 0) -> list[CellSpec]:
    """Every cell of the grid at ``size``: single (DQN and A2C × coverage), indirect, direct."""

    def spec(part: str, algo: str, preset: str, overrides: dict[str, Any]) -> CellSpec:
        updates = (
            size.dqn_updates
            if algo == "dqn"
            else (size.single_updates if part == "single" else size.multi_updates)
        )
        return CellSpec(
            part=part,
            algo=algo,
            preset=preset,
            overrides=overrides,
            config=dict(size.dqn if algo == "dqn" else size.a2c),
            updates=updates,
            log_every=max(1, updates // size.points),
            seeds=size.seeds,
            seed=seed,
            eval_episodes=size.eval_episodes,
        )

    cells = [
        spec("single", algo, "single", {"coverage": coverage})
        for coverage in size.coverages
        for algo in ("dqn", "a2c")
    ]
    cells += [
        spec("indirect", "a2c", f"indirect-{obs}", {"reward": reward})
        for obs in size.observations
        for reward in size.rewards
    ]
    cells += [spec("direct", "a2c", preset, {}) for preset in size.direct]
    return cells


# -- claims -------------------------------------------------------------------------------------
def _final_level(curve: np.ndarray) -> np.ndarray:
    """``(seeds,)`` mean of the last :data:`FINAL_FRACTION` of a ``(seeds, T)`` curve."""
    t = curve.shape[1]
    return curve[:, t - max(1, round(FINAL_FRACTION * t)) :].mean(axis=1)


def _initial_level(curve: np.ndarray) -> np.ndarray:
    """``(seeds,)`` mean of the first :data:`INITIAL_FRACTION` of a ``(seeds, T)`` curve."""
    t = curve.shape[1]
    return curve[:, : max(1, round(INITIAL_FRACTION * t))].mean(axis=1)


def _level_row(claim: str, document: str, values: np.ndarray, rule: str, holds: Any) -> dict:
    summary = iqm_summary(values)
    return {
        "claim": claim,
        "document": document,
        "statistic": "IQM over seeds",
        "estimate": summary["iqm"],
        "mean_difference": summary["iqm"],
        "ci_low": summary["ci_low"],
        "ci_high": summary["ci_high"],
        "rule": rule,
        "holds": bool(holds(summary)),
        "n_seeds": summary["n"],
        "per_seed": np.asarray(values, np.float64).tolist(),
    }


def _diff_row(claim: str, document: str, a: np.ndarray, b: np.ndarray, rule: str) -> dict:
    diff = paired_difference(a, b)
    return {
        "claim": claim,
        "document": document,
        "statistic": "paired difference by seed (mean)",
        "estimate": diff.mean,
        "mean_difference": diff.mean,
        "ci_low": diff.low,
        "ci_high": diff.high,
        "rule": rule,
        "holds": bool(diff.low > 0),
        "n_seeds": diff.n,
        "per_seed": (np.asarray(a, np.float64) - np.asarray(b, np.float64)).tolist(),
    }


def _not_run(claim: str, document: str) -> dict[str, Any]:
    nan = float("nan")
    return {
        "claim": claim,
        "document": document,
        "statistic": "not run at this size",
        "estimate": nan,
        "mean_difference": nan,
        "ci_low": nan,
        "ci_high": nan,
        "rule": "",
        "holds": False,
        "n_seeds": 0,
        "per_seed": [],
    }


def learning_auc(result: dict[str, Any]) -> np.ndarray:
    """``(seeds,)`` learning speed: mean captured per episode over the whole training run ÷ cap.

    The area under the per-episode captured curve against env steps (all cells of a comparison
    share the step grid), normalised to [0, 1]: a method that rises earlier scores higher.
    """
    return np.asarray(result["curves"]["captured"], np.float64).mean(axis=1) / result["cap"]


def claims_table(results: dict[str, dict[str, Any]], size: Size) -> list[dict[str, Any]]:
    """The document's claims (one row each) against what the cells measured."""
    rows: list[dict[str, Any]] = []
    a2c, dqn = results.get("single-12.5-25-a2c"), results.get("single-12.5-25-dqn")
    doc1 = "single satellite, 12.5–25 %: A2C reaches the 200 cap after ~2000 episodes (Fig. 4.5)"
    doc2 = "DQN stalls: running average 50–130 captures per training episode (Fig. 4.3)"
    doc3 = "DQN stalls because ε reaches its floor too early: a poor Q-function (§4.1)"
    if a2c is None or dqn is None:
        rows += [
            _not_run("A2C reaches the cap", doc1),
            _not_run("A2C > DQN in training (DQN stalls)", doc2),
            _not_run("A2C > DQN greedy (poor Q-function)", doc3),
        ]
    else:
        cap = float(a2c["cap"])
        floor = REACH_CAP_FRACTION * cap
        a2c_eval = np.asarray(a2c["eval"]["captured"]).mean(axis=1)
        dqn_eval = np.asarray(dqn["eval"]["captured"]).mean(axis=1)
        rows.append(
            _level_row(
                "A2C reaches the cap",
                doc1,
                a2c_eval,
                f"greedy evaluation captures: the IQM's 95 % CI lies at or above "
                f"{REACH_CAP_FRACTION:.0%} of the cap ({floor:g})",
                lambda s: s["ci_low"] >= floor,
            )
        )
        a2c_train = _final_level(np.asarray(a2c["curves"]["captured"], np.float64))
        dqn_train = _final_level(np.asarray(dqn["curves"]["captured"], np.float64))
        row = _diff_row(
            "A2C > DQN in training (DQN stalls)",
            doc2,
            a2c_train,
            dqn_train,
            f"captures per training episode (exploring policies) over the last "
            f"{FINAL_FRACTION:.0%}, A2C − DQN: 95 % CI above 0, and DQN's IQM below "
            f"{floor:g}",
        )
        row["dqn_iqm"] = iqm_summary(dqn_train)["iqm"]
        row["holds"] = bool(row["holds"] and row["dqn_iqm"] < floor)
        rows.append(row)
        row = _diff_row(
            "A2C > DQN greedy (poor Q-function)",
            doc3,
            a2c_eval,
            dqn_eval,
            f"greedy evaluation captures, A2C − DQN: 95 % CI above 0, and DQN's IQM below "
            f"{floor:g}",
        )
        row["dqn_iqm"] = iqm_summary(dqn_eval)["iqm"]
        row["holds"] = bool(row["holds"] and row["dqn_iqm"] < floor)
        rows.append(row)

    doc_r2 = {
        "independent": "R2 starts learning before 200 episodes, R1 ~350, R3 unstable (4.7–4.9)",
        "partial": "R2 improves from the start, stable by ~400 episodes; R1, R3 after 3000",
        "full": "R2 improves before 150 episodes; R1 ~8000, R3 ~4000 (4.13–4.15)",
    }
    for obs in OBSERVATIONS:
        keys = {r: f"indirect-{obs}-{r}-a2c" for r in REWARDS}
        claim = f"R2 learns fastest ({obs})"
        if not all(k in results for k in keys.values()):
            rows.append(_not_run(claim, doc_r2[obs]))
            continue
        auc = {r: learning_auc(results[k]) for r, k in keys.items()}
        best_other = np.maximum(auc["r1"], auc["r3"])
        row = _diff_row(
            claim,
            doc_r2[obs],
            auc["r2"],
            best_other,
            "area under the captured curve ÷ cap, R2 − max(R1, R3) per seed: 95 % CI above 0",
        )
        row.update({f"auc_{r}": float(np.mean(v)) for r, v in auc.items()})
        rows.append(row)

    homo = results.get("direct-3-homogeneous-a2c")
    doc4 = "3 homogeneous: transfers fall from > 80 per episode to 0 (Fig. 4.18)"
    doc5 = "3 homogeneous never reach 600 captures (Fig. 4.17)"
    if homo is None:
        rows += [
            _not_run("3 homogeneous stop transferring", doc4),
            _not_run("3 homogeneous stay below 600", doc5),
        ]
    else:
        transferred = np.asarray(homo["curves"]["transferred"], np.float64)
        initial, final = _initial_level(transferred), _final_level(transferred)
        row = _diff_row(
            "3 homogeneous stop transferring",
            doc4,
            initial,
            final,
            f"training transfers per episode, first − last {FINAL_FRACTION:.0%} of training: "
            f"95 % CI above 0, and the final IQM ≤ {STOP_TRANSFER_RATIO:.0%} of the initial",
        )
        init_iqm, final_iqm = iqm_summary(initial)["iqm"], iqm_summary(final)["iqm"]
        row["holds"] = bool(row["holds"] and final_iqm <= STOP_TRANSFER_RATIO * init_iqm)
        row["initial_iqm"], row["final_iqm"] = init_iqm, final_iqm
        rows.append(row)
        cap = float(homo["cap"])
        rows.append(
            _level_row(
                "3 homogeneous stay below 600",
                doc5,
                np.asarray(homo["eval"]["captured"]).mean(axis=1),
                f"greedy evaluation captures: the IQM's 95 % CI lies below the cap ({cap:g})",
                lambda s: s["ci_high"] < cap,
            )
        )

    hetero = results.get("direct-3-heterogeneous-a2c")
    doc6 = "3 heterogeneous average 50–60 captures per episode (Fig. 4.20)"
    doc7 = "3 heterogeneous transfer very few images: lazy agents (Figs. 4.21, 4.22)"
    if hetero is None:
        rows += [
            _not_run("3 heterogeneous: 50–60 captures", doc6),
            _not_run("3 heterogeneous: few transfers", doc7),
        ]
    else:
        captured = _final_level(np.asarray(hetero["curves"]["captured"], np.float64))
        transferred = _final_level(np.asarray(hetero["curves"]["transferred"], np.float64))
        low, high = SEED_BAND
        rows.append(
            _level_row(
                "3 heterogeneous: 50–60 captures",
                doc6,
                captured,
                f"training captures per episode over the last {FINAL_FRACTION:.0%}: the IQM's "
                f"95 % CI overlaps [{low:g}, {high:g}]",
                lambda s: s["ci_low"] <= high and s["ci_high"] >= low,
            )
        )
        rows.append(
            _level_row(
                "3 heterogeneous: few transfers",
                doc7,
                transferred / np.maximum(captured, 1e-9),
                f"transferred ÷ captured over the last {FINAL_FRACTION:.0%}: the IQM's 95 % CI "
                f"lies below {LAZY_TRANSFER_RATIO:g}",
                # vacuous when nothing is captured: few transfers of nothing is no evidence
                lambda s: s["ci_high"] < LAZY_TRANSFER_RATIO and float(np.median(captured)) > 0,
            )
        )
    del size
    return rows


# -- the reproduction ---------------------------------------------------------------------------
@dataclass
class Outcome:
    """What a run produced: the folder, every cell's result and the claims rows."""

    run_dir: Path
    results: dict[str, dict[str, Any]]
    claims: list[dict[str, Any]]


def run(
    size_name: str = "quick",
    out_root: str | Path = "runs",
    *,
    progress: bool = True,
    command: list[str] | None = None,
    backend: str = "inprocess",
    workers: int | None = None,
    run_dir: str | Path | None = None,
) -> Outcome:
    """Run the reproduction at ``size_name`` and write ``<out_root>/eos/<timestamp>/``.

    ``run_dir`` continues an earlier run folder instead (finished cells are not rerun).
    """
    size, folder, info = begin_run(
        NAME, SIZES, size_name, out_root, run_dir=run_dir, command=command, backend=backend
    )
    specs = cells_for(size)
    cells = [Cell(s.key, CELL_FN, {"spec": s.to_json()}) for s in specs]
    config = {
        "name": NAME,
        "size": size_name,
        "settings": json.loads(json.dumps(asdict(size))),
        "cells": [c.to_json() for c in cells],
        "rules": {
            "final_fraction": FINAL_FRACTION,
            "initial_fraction": INITIAL_FRACTION,
            "reach_cap_fraction": REACH_CAP_FRACTION,
            "lazy_transfer_ratio": LAZY_TRANSFER_RATIO,
            "stop_transfer_ratio": STOP_TRANSFER_RATIO,
            "seed_band": SEED_BAND,
            "eval_key_seed": EVAL_KEY_SEED,
        },
        "provenance": info,
    }
    write_text_atomic(folder / "config.json", json.dumps(config, indent=2))
    started = time.perf_counter()
    results = run_grid(cells, folder, backend=backend, workers=workers, progress=progress)
    elapsed = time.perf_counter() - started
    claims = claims_table(results, size)
    _write_results(folder, results, claims)
    figures = _figures(folder, results)
    report = _report(info, size_name, size, results, claims, figures, folder, elapsed)
    write_text_atomic(folder / "report.md", report)
    return Outcome(folder, results, claims)


def _write_results(run_dir: Path, results: dict[str, dict[str, Any]], claims: list[dict]) -> None:
    out = run_dir / "results"
    curve_rows = []
    final_rows = []
    for key, result in results.items():
        steps = result["env_steps"]
        episodes = np.asarray(result["episodes"])
        curves = {m: np.asarray(v) for m, v in result["curves"].items()}
        for seed in range(episodes.shape[0]):
            for t, step in enumerate(steps):
                curve_rows.append(
                    [key, seed, step, int(episodes[seed, t])]
                    + [float(curves[m][seed, t]) for m in (*CURVE_METRICS, "reached_cap")]
                )
        evals = {m: np.asarray(v) for m, v in result["eval"].items()}
        for seed in range(evals["captured"].shape[0]):
            for episode in range(evals["captured"].shape[1]):
                final_rows.append(
                    [key, "learned", seed, episode]
                    + [float(evals[m][seed, episode]) for m in EVAL_COLUMNS]
                )
        heur = {m: np.asarray(v) for m, v in result["heuristic"].items()}
        for episode in range(heur["captured"].shape[0]):
            final_rows.append(
                [key, "heuristic", -1, episode] + [float(heur[m][episode]) for m in EVAL_COLUMNS]
            )
    write_csv(
        out / "curves.csv",
        ["cell", "seed", "env_steps", "episodes", *CURVE_METRICS, "reached_cap"],
        curve_rows,
    )
    write_csv(
        out / "evaluation.csv", ["cell", "policy", "seed", "episode", *EVAL_COLUMNS], final_rows
    )
    write_text_atomic(out / "claims.json", json.dumps(claims, indent=2))


EVAL_COLUMNS: tuple[str, ...] = (
    "captured",
    "transferred",
    "downlinked",
    "length",
    "team_return",
    "starved",
    "reached_cap",
)


def _window(t: int) -> int:
    return max(1, t // 10)


def _figures(run_dir: Path, results: dict[str, dict[str, Any]]) -> dict[str, Path]:
    fig_dir = run_dir / "figures"
    figures: dict[str, Path] = {}
    for key, result in results.items():
        spec = result["spec"]
        x = np.asarray(result["episodes"], np.float64).mean(axis=0)
        metrics = ["captured"] + (["transferred"] if spec["part"] == "direct" else [])
        for metric in metrics:
            curve = np.asarray(result["curves"][metric], np.float64)
            w = _window(curve.shape[1])
            heuristic = float(np.mean(result["heuristic"][metric]))
            refs = {f"heuristic ({heuristic:.0f})": heuristic}
            if metric == "captured":
                refs[f"cap ({result['cap']})"] = float(result["cap"])
            figures[f"{key}: {metric}"] = plots.learning_curves(
                {
                    "per log point": curve,
                    f"running average ({w} points)": running_average(curve, w),
                },
                x,
                fig_dir / f"{key}_{metric}.png",
                title=f"{key}: images {metric} per episode",
                xlabel="training episodes (mean over seeds)",
                ylabel=f"images {metric} per episode",
                reference_lines=refs,
            )
    # the reward comparison of each observation mode, on the shared env-step axis
    for obs in OBSERVATIONS:
        keys = {r: f"indirect-{obs}-{r}-a2c" for r in REWARDS}
        present = {r.upper(): results[k] for r, k in keys.items() if k in results}
        if len(present) < 2:
            continue
        first = next(iter(present.values()))
        x = np.asarray(first["env_steps"], np.float64)
        curves = {}
        for name, result in present.items():
            curve = np.asarray(result["curves"]["captured"], np.float64)
            curves[name] = running_average(curve, _window(curve.shape[1]))
        figures[f"indirect-{obs}: R1 / R2 / R3"] = plots.learning_curves(
            curves,
            x,
            fig_dir / f"indirect-{obs}_rewards.png",
            title=f"indirect-{obs}: captured per episode (running average)",
            xlabel="team env steps",
            ylabel="images captured per episode",
            reference_lines={f"cap ({first['cap']})": float(first["cap"])},
        )
    return figures


def _report(
    info: dict[str, Any],
    size_name: str,
    size: Size,
    results: dict[str, dict[str, Any]],
    claims: list[dict[str, Any]],
    figures: dict[str, Path],
    run_dir: Path,
    elapsed: float,
) -> str:
    lines = [f"# {NAME} — DQN and A2C on the EOS constellation, seed 001 ({size_name})", ""]
    lines.append(provenance_markdown(info))
    lines += [
        "## Setting",
        "",
        f"- {size.seeds} seeds per cell (the same training keys in every cell, so comparisons "
        f"are paired by seed); {size.eval_episodes} greedy evaluation episodes per seed on fixed "
        "keys shared by every cell and by the heuristic",
        f"- A2C config {_config_text(size.a2c)}; DQN config {_config_text(size.dqn)} (the rest: "
        "defaults, i.e. the seed's hyper-parameters; DQN keeps the seed's ε ×0.999 per gradient "
        "step to 0.15)",
        f"- updates per cell: single-agent A2C {size.single_updates}, DQN {size.dqn_updates}, "
        f"multi-agent A2C {size.multi_updates}; {size.points} log points per cell",
        "- training curves: mean over the training episodes that finished in each log interval "
        "(all parallel environments); x = training episodes finished (mean over seeds)",
        f"- wall-clock for all cells: {elapsed:.1f} s",
        "",
        "## Cells",
        "",
    ]
    rows = []
    for key, result in results.items():
        cap = result["cap"]
        evals = np.asarray(result["eval"]["captured"], np.float64).mean(axis=1)
        s = iqm_summary(evals)
        final_train = _final_level(np.asarray(result["curves"]["captured"], np.float64))
        transfers = _final_level(np.asarray(result["curves"]["transferred"], np.float64))
        heuristic = float(np.mean(result["heuristic"]["captured"]))
        episodes = float(np.mean(np.asarray(result["episodes"])[:, -1]))
        rows.append(
            [
                key,
                cap,
                f"{s['iqm']:.1f} [{s['ci_low']:.1f}, {s['ci_high']:.1f}]",
                f"{np.mean(result['eval']['reached_cap']):.2f}",
                f"{iqm_summary(final_train)['iqm']:.1f}",
                f"{iqm_summary(transfers)['iqm']:.1f}",
                f"{heuristic:.1f}",
                f"{result['env_steps'][-1]}",
                f"{episodes:.0f}",
                f"{result['seconds']:.0f}",
            ]
        )
    lines += markdown_table(
        [
            "cell",
            "cap",
            "greedy eval captured (IQM [95 % CI])",
            "eval at cap",
            "final training captured",
            "final training transferred",
            "heuristic captured",
            "team env steps",
            "episodes",
            "seconds",
        ],
        rows,
    )
    lines += [
        "",
        "## Claims: the document reports / we measured",
        "",
        "| claim | the document reports | we measured (estimate [95 % CI]) | rule | holds |",
        "| --- | --- | --- | --- | --- |",
    ]
    for row in claims:
        if row["n_seeds"] == 0:
            measured = "not run at this size"
        elif row["statistic"].startswith("paired"):
            measured = (
                f"{row['statistic']}: "
                f"{format_ci(row['estimate'], row['ci_low'], row['ci_high'], digits=3)}"
            )
        else:
            measured = (
                f"{row['statistic']}: "
                f"{row['estimate']:.3f} [{row['ci_low']:.3f}, {row['ci_high']:.3f}]"
            )
        holds = "—" if row["n_seeds"] == 0 else ("yes" if row["holds"] else "no")
        lines.append(
            f"| {row['claim']} | {row['document']} | {measured} | {row['rule']} | {holds} |"
        )
    lines += [
        "",
        "Every rule is fixed before the run (module constants of `spacemarl.experiments.eos`) "
        "and the table is reported as it comes out, also where it disagrees with the document.",
        "",
        "## Figures",
        "",
        *figures_markdown(figures, run_dir),
        "## Files",
        "",
        "- `config.json` — settings of every cell, the decision rules and the provenance",
        "- `results/<cell>.json` — each cell's curves, evaluations and timings",
        "- `results/curves.csv`, `results/evaluation.csv`, `results/claims.json`",
        "- `cells/<cell>/params.msgpack` — the trained parameters (leaves stacked over seeds; "
        "read with `algos.common.checkpoint.load_pytree`), `cells/<cell>/policy.json` its spec",
        "",
    ]
    return "\n".join(lines)


def _config_text(config: dict[str, Any]) -> str:
    if not config:
        return "(defaults)"
    return ", ".join(f"{k}={v}" for k, v in config.items())

"""Training runs shared by the command line and the reproductions: train, save, load, evaluate.

A trained run is a folder with ``policies/<name>.msgpack`` (the champion teams of every seed,
flax msgpack) beside ``policies/<name>.json`` (everything needed to rebuild the environment and
the learner), so ``spacemarl eval`` and ``spacemarl render`` can load it back.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.ccea import CCEA, CCEAConfig, CCEAMetrics, CCEAState
from spacemarl.algos.common.driver import run_chunked
from spacemarl.algos.common.rollout import record_episode, team_act
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int
from spacemarl.core.registry import make
from spacemarl.storage import load_pytree, save_pytree, write_text_atomic

Array = jax.Array


@dataclass(frozen=True)
class TrainSpec:
    """One training cell: an environment setting, CCEA settings and the seeds to vmap."""

    env_id: str = "rover-v0"
    preset: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    config: CCEAConfig = field(default_factory=CCEAConfig)
    seeds: int = 4
    generations: int = 100
    chunk: int = 25
    seed: int = 0

    def __post_init__(self) -> None:
        check_int("TrainSpec", "seeds", self.seeds, 1, 100_000)
        check_int("TrainSpec", "generations", self.generations, 1, 10_000_000)
        check_int("TrainSpec", "chunk", self.chunk, 1, 10_000_000)
        check_int("TrainSpec", "seed", self.seed, 0, 2**31 - 1)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready description (overrides with arrays become lists)."""
        out = dataclasses.asdict(self)
        out["overrides"] = {k: np.asarray(v).tolist() for k, v in self.overrides.items()}
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TrainSpec:
        """Inverse of :meth:`to_json`."""
        data = dict(data)
        data["config"] = CCEAConfig(**data["config"])
        return cls(**data)


@dataclass
class TrainResult:
    """A finished cell: the environment, the learner and the final state batched over seeds."""

    spec: TrainSpec
    env: MultiAgentEnv[Any, Any]
    params: Any
    algo: CCEA
    state: CCEAState
    metrics: CCEAMetrics  # each field (seeds, generations, …)

    def champion_teams(self) -> Array:
        """``(seeds, n_agents, num_params)``: row 0 of every population, per seed."""
        return self.state.populations[:, :, 0]


def build(spec: TrainSpec) -> tuple[MultiAgentEnv[Any, Any], Any, CCEA]:
    """The environment, its parameters and the learner of ``spec``."""
    env, params = make(spec.env_id, spec.preset, **spec.overrides)
    return env, params, CCEA(env, spec.config)


CHECKPOINT = "checkpoint.msgpack"


def train(
    spec: TrainSpec,
    *,
    progress: bool = True,
    description: str | None = None,
    checkpoint_dir: str | Path | None = None,
    checkpoint_every: int = 1,
    resume: bool = False,
    max_chunks: int | None = None,
) -> TrainResult:
    """Train CCEA on ``spec``'s environment, all seeds vmapped in one jitted computation.

    Args:
        spec: the cell to train.
        progress: draw a progress bar.
        description: its label.
        checkpoint_dir: where to keep ``checkpoint.msgpack`` — the whole training state
            (populations, keys, counters, environment parameters) and the metrics so far, in
            one atomically written file.
        checkpoint_every: write the checkpoint every this many chunks (and after the last).
        resume: continue from the checkpoint in ``checkpoint_dir`` if there is one; the result
            is bit-identical to an uninterrupted run (same chunks, same keys).
        max_chunks: run at most this many chunks in this call (the rest on a later resume).
    """
    check_int("train", "checkpoint_every", checkpoint_every, 1)
    env, params, algo = build(spec)
    keys = jax.random.split(jax.random.PRNGKey(spec.seed), spec.seeds)
    state = jax.vmap(algo.init, in_axes=(0, None))(keys, params)
    compiled: dict[int, Any] = {}

    def run(s: CCEAState, n: int) -> tuple[CCEAState, CCEAMetrics]:
        if n not in compiled:
            compiled[n] = jax.jit(jax.vmap(lambda x: algo._run(x, n)))
        return compiled[n](s)

    ckpt = Path(checkpoint_dir) / CHECKPOINT if checkpoint_dir is not None else None
    done = 0
    history: list[Any] = []
    if resume:
        if ckpt is None:
            raise ValueError("train: resume=True needs a checkpoint_dir")
        if ckpt.exists():
            state, history, done = _load_checkpoint(ckpt, spec, state, run)
    chunks_seen = [0]

    def on_chunk(finished: int, s: CCEAState, metrics: Any) -> None:
        history.append(metrics)
        chunks_seen[0] += 1
        last = finished >= spec.generations
        if ckpt is not None and (last or chunks_seen[0] % checkpoint_every == 0):
            merged = _concat(history)
            # the spec first: a checkpoint that exists always has its spec beside it
            write_text_atomic(ckpt.with_suffix(".json"), json.dumps(spec.to_json(), indent=2))
            save_pytree(ckpt, {"state": s, "metrics": merged, "done": np.int64(finished)})

    label = description or f"{spec.env_id} {spec.overrides.get('reward', '')}".strip()
    state, _ = run_chunked(
        run,
        state,
        spec.generations,
        spec.chunk,
        description=label,
        progress=progress,
        on_chunk=on_chunk,
        update_axis=1,
        start=done,
        max_chunks=max_chunks,
    )
    return TrainResult(spec, env, params, algo, state, _concat(history))


def _concat(history: list[Any]) -> Any:
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=1), *history)


def _load_checkpoint(
    path: Path, spec: TrainSpec, state: CCEAState, run: Any
) -> tuple[CCEAState, list[Any], int]:
    saved_spec = json.loads(path.with_suffix(".json").read_text())
    if saved_spec != json.loads(json.dumps(spec.to_json())):
        raise ValueError(f"{path}: the checkpoint belongs to another training spec: {saved_spec}")
    raw = serialization.msgpack_restore(path.read_bytes())
    done = int(raw["done"])
    metrics_shape = jax.eval_shape(lambda s: run_shape(run, s, done), state)
    template = {"state": state, "metrics": metrics_shape, "done": np.int64(0)}
    restored = serialization.from_state_dict(template, raw)
    return restored["state"], [jax.tree_util.tree_map(np.asarray, restored["metrics"])], done


def run_shape(run: Any, state: CCEAState, n: int) -> Any:
    """The metrics that ``run(state, n)`` returns (traced only, for shapes)."""
    return run(state, n)[1]


def evaluate_teams(algo: CCEA, params: Any, teams: Array) -> np.ndarray:
    """Mean objective ``(seeds,)`` of ``teams (seeds, n_agents, num_params)`` on the fixed keys."""
    keys = algo.evaluation_keys()
    objective = jax.jit(jax.vmap(lambda t: algo.evaluate_team(t, params, keys)[1]))(teams)
    return np.asarray(objective)


def save_policies(directory: str | Path, name: str, result: TrainResult) -> Path:
    """Write ``policies/<name>.msgpack`` and ``.json`` under ``directory``; return the JSON."""
    base = Path(directory) / "policies"
    save_pytree(base / f"{name}.msgpack", {"teams": result.champion_teams()})
    meta = {"name": name, "algorithm": "ccea", "spec": result.spec.to_json()}
    return write_text_atomic(base / f"{name}.json", json.dumps(meta, indent=2))


@dataclass
class LoadedPolicies:
    """Policies read back from a run folder."""

    name: str
    spec: TrainSpec
    env: MultiAgentEnv[Any, Any]
    params: Any
    algo: CCEA
    teams: Array  # (seeds, n_agents, num_params)


def load_policies(json_path: str | Path) -> LoadedPolicies:
    """Rebuild the environment and learner of a saved policy file and load its teams."""
    path = Path(json_path)
    meta = json.loads(path.read_text())
    if meta.get("algorithm") != "ccea":
        raise ValueError(f"{path}: algorithm {meta.get('algorithm')!r} is not supported here")
    spec = TrainSpec.from_json(meta["spec"])
    env, params, algo = build(spec)
    template = {"teams": jnp.zeros((spec.seeds, env.num_agents, algo.network.num_params))}
    teams = load_pytree(path.with_suffix(".msgpack"), template)["teams"]
    return LoadedPolicies(meta["name"], spec, env, params, algo, jnp.asarray(teams))


def find_policies(run_dir: str | Path) -> list[Path]:
    """Every policy description in a run folder, each name once: ``policies/*.json``, then the
    runner's ``cells/*/policies/*.json`` not already copied there (sorted)."""
    base = Path(run_dir)
    found = {p.name: p for p in sorted(base.glob("cells/*/policies/*.json"))}
    found.update({p.name: p for p in sorted(base.glob("policies/*.json"))})
    if not found:
        raise FileNotFoundError(f"{run_dir}: no policies/*.json — is this a spacemarl run folder?")
    return sorted(found.values())


def record_team(algo: CCEA, params: Any, team: Array, seed: int = 0) -> list[Any]:
    """The states of one evaluation episode of ``team`` as a list (for rendering)."""
    key = algo.evaluation_keys()[seed % algo.config.eval_episodes]
    states, _ = jax.jit(
        lambda k: record_episode(algo.env, params, team_act(algo.team_policy(team)), k)
    )(key)
    n = int(np.asarray(states.time).shape[0])
    return [jax.tree_util.tree_map(lambda x, t=t: x[t], states) for t in range(n)]

"""The CCEA-only training API of before the pipeline, kept as a thin layer over it.

Everything here delegates to :mod:`spacemarl.pipeline` (a ``TrainSpec`` is a ``RunSpec`` of
``ccea``: ``generations`` updates, CCEA's own evaluation keys as the run's) and keeps the old
names and return types until the last callers move: new code uses the pipeline directly.
Policies are written and read in the pipeline's format, so ``spacemarl eval`` / ``render``
load them like any other learner's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import numpy as np

from spacemarl.algos.api import config_to_dict
from spacemarl.algos.ccea import CCEA, CCEAConfig, CCEAMetrics, CCEAState
from spacemarl.algos.common.rollout import record_episode
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int
from spacemarl.pipeline import RunSpec, evaluate_policies
from spacemarl.pipeline import find_policies as find_policies
from spacemarl.pipeline import load_policies as load_run_policies
from spacemarl.pipeline import save_policies as save_run_policies
from spacemarl.pipeline import train as train_run
from spacemarl.pipeline.evaluate import evaluation_keys
from spacemarl.pipeline.policies import episode_states
from spacemarl.pipeline.spec import build as build_run
from spacemarl.pipeline.train import CHECKPOINT as CHECKPOINT

Array = jax.Array


@dataclass(frozen=True)
class TrainSpec:
    """One CCEA training cell: an environment setting, CCEA settings and the seeds to vmap."""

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

    def run_spec(self) -> RunSpec:
        """The pipeline's :class:`RunSpec` of this cell: its final evaluation uses CCEA's own
        evaluation keys (``config.eval_seed``, ``config.eval_episodes``), as before."""
        return RunSpec(
            env_id=self.env_id,
            algo="ccea",
            preset=self.preset,
            overrides=self.overrides,
            config=config_to_dict(self.config),
            seeds=self.seeds,
            updates=self.generations,
            chunk=self.chunk,
            seed=self.seed,
            eval_episodes=self.config.eval_episodes,
            eval_seed=self.config.eval_seed,
        )

    @classmethod
    def from_run_spec(cls, spec: RunSpec) -> TrainSpec:
        """The ``TrainSpec`` of a CCEA :class:`RunSpec` (``ValueError`` for another learner)."""
        if spec.algo != "ccea":
            raise ValueError(f"TrainSpec holds CCEA runs only, not {spec.algo!r}")
        return cls(
            env_id=spec.env_id,
            preset=spec.preset,
            overrides=dict(spec.overrides),
            config=spec.learner_config(),
            seeds=spec.seeds,
            generations=spec.updates,
            chunk=spec.chunk,
            seed=spec.seed,
        )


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


def _ccea(algo: Any) -> CCEA:
    if not isinstance(algo, CCEA):
        raise TypeError(f"expected the CCEA learner, got {type(algo).__name__}")
    return algo


def build(spec: TrainSpec) -> tuple[MultiAgentEnv[Any, Any], Any, CCEA]:
    """The environment, its parameters and the learner of ``spec``."""
    env, params, algo = build_run(spec.run_spec())
    return env, params, _ccea(algo)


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
    """:func:`spacemarl.pipeline.train` of ``spec.run_spec()`` (``checkpoint_dir`` is its run
    folder); the metrics are CCEA's own diagnostics ``(seeds, generations, …)``."""
    if resume and checkpoint_dir is None:
        raise ValueError("train: resume=True needs a checkpoint_dir")
    result = train_run(
        spec.run_spec(),
        checkpoint_dir,
        progress=progress,
        resume=resume,
        checkpoint_every=checkpoint_every,
        max_chunks=max_chunks,
        description=description,
    )
    return TrainResult(
        spec, result.env, result.params, _ccea(result.algo), result.state, result.metrics.learner
    )


def evaluate_teams(algo: CCEA, params: Any, teams: Array) -> np.ndarray:
    """Mean objective ``(seeds,)`` of ``teams (seeds, n_agents, num_params)`` on CCEA's fixed
    evaluation keys (the pipeline's evaluation protocol)."""
    evaluation = evaluate_policies(
        algo,
        params,
        teams,
        eval_seed=algo.config.eval_seed,
        episodes=algo.config.eval_episodes,
    )
    return np.asarray(evaluation.means["info"]["objective"])


def save_policies(directory: str | Path, name: str, result: TrainResult) -> Path:
    """Write ``policies/<name>.msgpack`` and ``.json`` under ``directory`` (the pipeline's
    format); return the JSON's path."""
    return save_run_policies(directory, name, result.spec.run_spec(), result.champion_teams())


@dataclass
class LoadedPolicies:
    """CCEA policies read back from a run folder."""

    name: str
    spec: TrainSpec
    env: MultiAgentEnv[Any, Any]
    params: Any
    algo: CCEA
    teams: Array  # (seeds, n_agents, num_params)


def load_policies(json_path: str | Path) -> LoadedPolicies:
    """Rebuild the environment and learner of a saved CCEA policy file and load its teams."""
    loaded = load_run_policies(json_path)
    spec = TrainSpec.from_run_spec(loaded.spec)
    return LoadedPolicies(
        loaded.name, spec, loaded.env, loaded.params, _ccea(loaded.algo), loaded.policies
    )


def record_team(algo: CCEA, params: Any, team: Array, seed: int = 0) -> list[Any]:
    """The states of evaluation episode ``seed`` (modulo their number) of ``team``, from the
    reset to the episode's end (for rendering)."""
    keys = evaluation_keys(algo.config.eval_seed, algo.config.eval_episodes)
    key = keys[seed % algo.config.eval_episodes]
    act = algo.make_policy(team)
    states, steps = jax.jit(lambda k: record_episode(algo.env, params, act, k))(key)
    return episode_states(states, steps)

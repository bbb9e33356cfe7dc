"""The runner cell every study and reproduction shares: train a RunSpec, evaluate, save.

``spec_cell(key, spec)`` makes the :class:`~spacemarl.runner.Cell`; the runner calls
:func:`run_cell` (in-process, in a spawned pool worker or as a Ray task), which trains the
spec's seeds vmapped (checkpointing in the cell folder, so a cell rerun after a crash resumes
bit-identically), evaluates every seed's greedy policy by the one evaluation protocol, saves
the policies as ``policies/<name>.{msgpack,json}`` under the cell's folder, and returns plain
JSON (see :func:`run_cell` for its layout).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from spacemarl.core.registry import spec as env_entry
from spacemarl.pipeline.evaluate import evaluate_heuristic, evaluate_policies
from spacemarl.pipeline.policies import save_policies
from spacemarl.pipeline.spec import RunSpec
from spacemarl.pipeline.train import CHECKPOINT, train
from spacemarl.runner import Cell

RUN_CELL = "spacemarl.pipeline.cell:run_cell"
RESULT_FORMAT = "spacemarl.run-result/1"


def spec_cell(key: str, spec: RunSpec, **options: Any) -> Cell:
    """The cell that trains ``spec`` (its JSON form travels to the worker).

    ``options`` are :func:`run_cell`'s keyword arguments (``name``, ``stochastic``,
    ``heuristic``, ``checkpoint_every``, ``keep_checkpoint``).
    """
    return Cell(key, RUN_CELL, {"spec": spec.to_json(), **options})


def run_cell(
    cell_dir: Path,
    spec: dict[str, Any],
    progress: bool = False,
    name: str | None = None,
    stochastic: bool = False,
    heuristic: bool = False,
    checkpoint_every: int = 1,
    keep_checkpoint: bool = False,
) -> dict[str, Any]:
    """Train ``spec`` (a :meth:`RunSpec.to_json` dict), evaluate, save the policies.

    Args:
        cell_dir: the cell's folder: ``spec.json``, ``metrics.json``, the checkpoint while
            training, ``policies/<name>.{msgpack,json}``.
        spec: the run.
        progress: draw a progress bar.
        name: the policy name (default: the cell folder's name, i.e. the cell key).
        stochastic: also evaluate the learner's stochastic policy.
        heuristic: also evaluate the environment's registered heuristic on the same episodes.
        checkpoint_every: checkpoint every this many chunks.
        keep_checkpoint: keep ``checkpoint.msgpack`` after the cell finished (by default it is
            removed: the policies and curves are saved, and a replay buffer can be large).

    Returns:
        Plain JSON (``S`` seeds, ``P`` curve points)::

            {"format": "spacemarl.run-result/1",
             "spec": {... RunSpec.to_json() ...},
             "algorithm": "ccea",
             "evaluation": {                       # greedy, the fixed evaluation episodes
                 "deterministic": true, "eval_seed": 1234, "episodes": 8,
                 "return": [S],                    # mean over agents and episodes
                 "return_per_agent": [S][num_agents],
                 "length": [S], "forbidden_actions": [S] (totals),
                 "info": {"objective": [S], ...}},  # every info field's mean
             "evaluation_stochastic": {...},       # only with stochastic=True
             "heuristic": {... one seed ...},      # only with heuristic=True
             "curves": {
                 "log_every": k, "updates": [P],    # update count at each block's end
                 "episodes": {"returns": [S][P], "lengths": [S][P], "finished": [S][P],
                              "info": {"objective": [S][P], ...}},
                 "learner": {"champion_objective": [S][P], ...}},
             "policies": "policies/<name>.json",    # relative to cell_dir
             "train_seconds": float, "seconds": float}
    """
    started = time.perf_counter()
    run = RunSpec.from_json(spec)
    folder = Path(cell_dir)
    result = train(
        run,
        folder,
        progress=progress,
        resume=True,  # a rerun of a crashed cell continues where it stopped
        checkpoint_every=checkpoint_every,
    )
    train_seconds = time.perf_counter() - started
    policies = result.policies()

    def evaluation(deterministic: bool) -> dict[str, Any]:
        return evaluate_policies(
            result.algo,
            result.params,
            policies,
            eval_seed=run.eval_seed,
            episodes=run.eval_episodes,
            deterministic=deterministic,
        ).summary()

    out: dict[str, Any] = {
        "format": RESULT_FORMAT,
        "spec": run.to_json(),
        "algorithm": run.algo,
        "evaluation": evaluation(True),
    }
    if stochastic:
        out["evaluation_stochastic"] = evaluation(False)
    if heuristic:
        scripted = env_entry(run.env_id).heuristic
        if scripted is None:
            raise ValueError(f"{run.env_id} registers no heuristic to evaluate (heuristic=True)")
        out["heuristic"] = evaluate_heuristic(
            result.env,
            result.params,
            scripted,
            eval_seed=run.eval_seed,
            episodes=run.eval_episodes,
        ).summary()
    out["curves"] = result.curves()
    saved = save_policies(folder, name or folder.name, run, policies)
    out["policies"] = saved.relative_to(folder).as_posix()
    if not keep_checkpoint:
        (folder / CHECKPOINT).unlink(missing_ok=True)
    out["train_seconds"] = train_seconds
    out["seconds"] = time.perf_counter() - started
    return out

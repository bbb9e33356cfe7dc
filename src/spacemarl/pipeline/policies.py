"""Saved policies of any learner: write, find, load, and record an episode for rendering.

A trained run keeps ``policies/<name>.msgpack`` — every seed's ``policy_params`` (the
smallest pytree that acts: a champion team, the online network), leaves stacked
``(seeds, …)``, flax msgpack — beside ``policies/<name>.json``, which holds the
:class:`~spacemarl.pipeline.spec.RunSpec` and the learner's name. Loading rebuilds the
environment and the learner from the spec and reads the parameters into the learner's
``policy_template``, so ``spacemarl eval RUN`` and ``spacemarl render RUN`` work for every
learner without its training state.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from spacemarl.algos.api import Act, Algorithm
from spacemarl.algos.common.rollout import record_episode
from spacemarl.core.env import MultiAgentEnv
from spacemarl.pipeline.evaluate import Evaluation, evaluate_policies, evaluation_keys
from spacemarl.pipeline.spec import RunSpec, build
from spacemarl.storage import load_pytree, read_json, save_pytree, write_json_atomic

POLICY_FORMAT = "spacemarl.policies/1"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.=+,-]*$")


def check_policy_name(name: str) -> str:
    """``name`` if it is a file-safe policy name (letters, digits, ``_.=+,-``)."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"policy name {name!r} is not allowed; expected letters, digits and _.=+,- "
            "(a file name), starting with a letter or digit"
        )
    return name


def save_policies(directory: str | Path, name: str, spec: RunSpec, policies: Any) -> Path:
    """Write ``<directory>/policies/<name>.msgpack`` and ``.json``; return the JSON's path.

    Args:
        directory: the run (or cell) folder.
        name: the policy name (file-safe).
        spec: the run that trained them.
        policies: every seed's ``policy_params``, leaves ``(spec.seeds, …)``.
    """
    base = Path(directory) / "policies"
    check_policy_name(name)
    save_pytree(base / f"{name}.msgpack", {"policies": policies})
    meta = {
        "format": POLICY_FORMAT,
        "name": name,
        "algorithm": spec.algo,
        "seeds": spec.seeds,
        "parameters": f"{name}.msgpack",
        "spec": spec.to_json(),
    }
    return write_json_atomic(base / f"{name}.json", meta)


@dataclass
class LoadedPolicies:
    """Policies read back from a run folder.

    Attributes:
        name: the policy name; path: its ``.json``.
        spec: the run that trained them; env, params, algo: rebuilt from it.
        policies: every seed's ``policy_params`` (leaves ``(seeds, …)``).
    """

    name: str
    path: Path
    spec: RunSpec
    env: MultiAgentEnv[Any, Any]
    params: Any
    algo: Algorithm[Any]
    policies: Any

    @property
    def seeds(self) -> int:
        """How many seeds' policies are stored."""
        return self.spec.seeds

    def seed_policy(self, seed: int) -> Any:
        """The ``policy_params`` of seed ``seed``."""
        if not 0 <= seed < self.seeds:
            raise ValueError(f"{self.name}: seed = {seed} is out of range [0, {self.seeds})")
        return jax.tree_util.tree_map(lambda x: x[seed], self.policies)

    def act(self, seed: int, deterministic: bool = True) -> Act:
        """Seed ``seed``'s team policy (greedy or the learner's stochastic one)."""
        return self.algo.make_policy(self.seed_policy(seed), deterministic)

    def evaluate(
        self,
        *,
        deterministic: bool = True,
        episodes: int | None = None,
        eval_seed: int | None = None,
    ) -> Evaluation:
        """Every seed on the fixed evaluation episodes (the spec's unless given)."""
        return evaluate_policies(
            self.algo,
            self.params,
            self.policies,
            eval_seed=self.spec.eval_seed if eval_seed is None else eval_seed,
            episodes=self.spec.eval_episodes if episodes is None else episodes,
            deterministic=deterministic,
        )


def load_policies(json_path: str | Path) -> LoadedPolicies:
    """Rebuild the environment and learner of a saved policy file and load its parameters.

    Raises:
        ValueError: a file of another format (e.g. written before this pipeline) or whose
            parameters do not fit the learner (names the leaf).
    """
    path = Path(json_path)
    meta = read_json(path)
    if meta.get("format") != POLICY_FORMAT:
        raise ValueError(
            f"{path}: not a {POLICY_FORMAT} policy file (format {meta.get('format')!r}); "
            "it was written by an older spacemarl — train it again"
        )
    spec = RunSpec.from_json(meta["spec"])
    if meta.get("algorithm") != spec.algo:
        raise ValueError(f"{path}: algorithm {meta.get('algorithm')!r} != spec.algo {spec.algo!r}")
    env, params, algo = build(spec)
    one = algo.policy_template(params)
    template = jax.tree_util.tree_map(lambda s: np.zeros((spec.seeds, *s.shape), s.dtype), one)
    loaded = load_pytree(path.with_name(meta["parameters"]), {"policies": template})["policies"]
    for (where, want), got in zip(
        jax.tree_util.tree_flatten_with_path(template)[0],
        jax.tree_util.tree_leaves(loaded),
        strict=True,
    ):
        if np.shape(got) != want.shape:
            raise ValueError(
                f"{path}: parameter {jax.tree_util.keystr(where)} has shape {np.shape(got)}; "
                f"{spec.algo} on this spec expects {want.shape}"
            )
    policies = jax.tree_util.tree_map(jnp.asarray, loaded)
    return LoadedPolicies(str(meta["name"]), path, spec, env, params, algo, policies)


def find_policies(run_dir: str | Path) -> list[Path]:
    """Every policy description in a run folder, each name once: ``policies/*.json``, then the
    runner's ``cells/*/policies/*.json`` not already copied there (sorted)."""
    base = Path(run_dir)
    found = {p.name: p for p in sorted(base.glob("cells/*/policies/*.json"))}
    found.update({p.name: p for p in sorted(base.glob("policies/*.json"))})
    if not found:
        raise FileNotFoundError(f"{run_dir}: no policies/*.json — is this a spacemarl run folder?")
    return sorted(found.values())


def episode_states(states: Any, steps: Any) -> list[Any]:
    """Cut a recorded episode at its end: the unbatched states from the reset to the step that
    ended it (``states`` leaves ``(T + 1, …)``, ``steps`` leaves ``(T, …)`` as
    :func:`~spacemarl.algos.common.rollout.record_episode` returns them)."""
    done = np.asarray(steps.terminated) | np.asarray(steps.truncated)
    total = done.shape[0]
    length = int(np.argmax(done)) + 1 if done.any() else total
    host = jax.device_get(states)
    return [jax.tree_util.tree_map(lambda x, t=t: x[t], host) for t in range(length + 1)]


def record_policy_episode(
    loaded: LoadedPolicies, seed: int, episode: int = 0, deterministic: bool = True
) -> list[Any]:
    """The states of evaluation episode ``episode`` (of the spec's fixed keys, modulo their
    number) played by seed ``seed``'s policy, from the reset to the episode's end."""
    keys = evaluation_keys(loaded.spec.eval_seed, loaded.spec.eval_episodes)
    key = keys[episode % loaded.spec.eval_episodes]
    act = loaded.act(seed, deterministic)
    carry = loaded.algo.init_carry()
    states, steps = jax.jit(lambda k: record_episode(loaded.env, loaded.params, act, k, carry))(key)
    return episode_states(states, steps)


def best_seed(scores: Sequence[np.ndarray]) -> tuple[int, int]:
    """``(policy index, seed)`` of the highest per-seed score among ``scores`` (one ``(S,)``
    array per policy file); ties go to the first policy and the lowest seed."""
    best = max(
        ((float(np.max(s)), -i, int(np.argmax(s))) for i, s in enumerate(scores)),
        default=None,
    )
    if best is None:
        raise ValueError("best_seed: no policies")
    return -best[1], best[2]

"""The one evaluation protocol: fixed keys, the same episodes for every method and seed.

Every policy — any learner's, greedy or stochastic, feed-forward or recurrent, or a scripted
heuristic — plays the episodes of ``evaluation_keys(eval_seed, eval_episodes)``: episode ``e``
starts from the reset of key ``e`` and draws its transition and action keys from it, so two
methods evaluated with the same ``(eval_seed, eval_episodes)`` face the same start states and
the same environment randomness. The evaluation keys are never used for training (training
keys come from ``RunSpec.seed``).

Per seed the protocol reports the episodes' returns, lengths, forbidden actions and the final
typed ``info`` of each episode; :meth:`Evaluation.summary` gives the per-seed means (``info``
fields averaged over episodes and over any agent axis), computed in ``float32`` inside the
jitted evaluation exactly as the learners' own evaluation (CCEA's champion objective) does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from spacemarl.algos.api import Algorithm
from spacemarl.algos.common.evaluation import EvalResult, evaluate
from spacemarl.algos.common.rollout import play_episode, stateless_actor
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.registry import Heuristic

Array = jax.Array
RETURN = "return"


def evaluation_keys(eval_seed: int, episodes: int) -> Array:
    """The fixed evaluation keys ``(episodes, 2)`` of ``eval_seed``.

    The same split as the evolution learners' own evaluation keys
    (:func:`spacemarl.algos.common.evolution.evaluation_keys`), so a CCEA champion's training
    curve and its final evaluation use one set of episodes when the seeds agree.
    """
    return jax.random.split(jax.random.PRNGKey(eval_seed), episodes)


def _key_name(key: Any) -> str:
    for attr in ("name", "key", "idx"):
        if hasattr(key, attr):
            return str(getattr(key, attr))
    return str(key)


def info_fields(tree: Any) -> dict[str, Any]:
    """The leaves of a typed ``info`` (or diagnostics) pytree by field name.

    ``RoverMetrics(objective=…, credit=…)`` → ``{"objective": …, "credit": …}``; nested
    fields are joined with dots (``"a.b"``).
    """
    flat = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {".".join(_key_name(k) for k in path): leaf for path, leaf in flat}


def _episode_means(result: EvalResult) -> dict[str, Any]:
    """Per-seed means over the episode axis (axis 0 here, before the vmap over seeds)."""

    def mean(x: Array) -> Array:
        x = jnp.asarray(x, jnp.float32)
        # episodes first, then any agent axes: one number per seed
        return jnp.mean(jnp.mean(x, axis=0)) if x.ndim > 1 else jnp.mean(x, axis=0)

    return {
        "return": mean(result.returns),
        "return_per_agent": jnp.mean(jnp.asarray(result.returns, jnp.float32), axis=0),
        "length": mean(result.lengths),
        "forbidden_actions": jnp.sum(result.forbidden_actions),
        "info": {name: mean(leaf) for name, leaf in info_fields(result.info).items()},
        # per-agent fields (episodes, agents) also kept per agent: each satellite's captures
        "info_per_agent": {
            name: jnp.mean(jnp.asarray(leaf, jnp.float32), axis=0)
            for name, leaf in info_fields(result.info).items()
            if jnp.ndim(leaf) == 2 and jnp.shape(leaf)[1] == jnp.shape(result.returns)[-1]
        },
    }


@dataclass(frozen=True)
class Evaluation:
    """The evaluation of ``S`` policies (seeds) on ``E`` fixed episodes.

    Attributes:
        returns: ``(S, E, num_agents)`` undiscounted episode returns.
        lengths: ``(S, E) int32`` episode lengths.
        forbidden_actions: ``(S, E) int32`` actions the mask forbade that alive agents took.
        info: the environment's final info of every episode (leaves ``(S, E, …)``).
        means: per-seed means, see :meth:`summary`.
        deterministic: greedy (True) or the learner's stochastic acting policy.
        eval_seed, episodes: the evaluation keys used.
    """

    returns: np.ndarray
    lengths: np.ndarray
    forbidden_actions: np.ndarray
    info: Any
    means: dict[str, Any]
    deterministic: bool
    eval_seed: int
    episodes: int

    def summary(self) -> dict[str, Any]:
        """Plain-JSON per-seed summary.

        Returns:
            ``return`` ``(S,)`` mean return over agents and episodes; ``return_per_agent``
            ``(S, num_agents)``; ``length`` ``(S,)`` mean episode length; ``forbidden_actions``
            ``(S,)`` total over the episodes; ``info`` ``{field: (S,)}`` each info field's mean
            over episodes (and agents, for per-agent fields); ``info_per_agent``
            ``{field: (S, num_agents)}`` the per-agent fields' means over episodes only;
            ``deterministic``,
            ``eval_seed``, ``episodes``.
        """
        means = self.means
        return {
            "deterministic": self.deterministic,
            "eval_seed": self.eval_seed,
            "episodes": self.episodes,
            "return": _floats(means["return"]),
            "return_per_agent": _floats(means["return_per_agent"]),
            "length": _floats(means["length"]),
            "forbidden_actions": np.asarray(means["forbidden_actions"]).astype(int).tolist(),
            "info": {name: _floats(v) for name, v in means["info"].items()},
            "info_per_agent": {name: _floats(v) for name, v in means["info_per_agent"].items()},
        }

    def score(self, name: str) -> np.ndarray:
        """``(S,)`` per-seed score: ``"return"`` or the mean of an info field (``"objective"``)."""
        return scores(self.summary(), name)


def _floats(values: Any) -> Any:
    return np.asarray(values, dtype=np.float64).tolist()


def scores(summary: dict[str, Any], name: str) -> np.ndarray:
    """``(S,)`` per-seed score of an :meth:`Evaluation.summary`: ``"return"`` or an info field.

    Raises:
        ValueError: naming the fields available when ``name`` is neither.
    """
    if name == RETURN:
        return np.asarray(summary["return"], dtype=np.float64)
    if name in summary["info"]:
        return np.asarray(summary["info"][name], dtype=np.float64)
    raise ValueError(
        f"score {name!r} is neither 'return' nor an info field; the environment reports "
        f"{sorted(summary['info'])}"
    )


def default_score(summary: dict[str, Any]) -> str:
    """The system objective ``"objective"`` where the environment reports one, else ``"return"``."""
    return "objective" if "objective" in summary["info"] else RETURN


def _to_evaluation(
    raw: tuple[EvalResult, dict[str, Any]], deterministic: bool, eval_seed: int, episodes: int
) -> Evaluation:
    result, means = jax.device_get(raw)
    return Evaluation(
        returns=np.asarray(result.returns),
        lengths=np.asarray(result.lengths),
        forbidden_actions=np.asarray(result.forbidden_actions),
        info=jax.tree_util.tree_map(np.asarray, result.info),
        means=means,
        deterministic=deterministic,
        eval_seed=eval_seed,
        episodes=episodes,
    )


def evaluate_policies(
    algo: Algorithm[Any],
    params: Any,
    policies: Any,
    *,
    eval_seed: int,
    episodes: int,
    deterministic: bool = True,
) -> Evaluation:
    """Evaluate every seed's trained policy on the fixed evaluation episodes.

    Args:
        algo: the learner (its ``make_policy`` and ``init_carry``); ``algo.env`` is played.
        params: the environment parameters.
        policies: ``policy_params`` of every seed, leaves stacked ``(S, …)``.
        eval_seed, episodes: the evaluation keys (:func:`evaluation_keys`).
        deterministic: the greedy policy (True) or the learner's stochastic one.
    """
    keys = evaluation_keys(eval_seed, episodes)
    env = algo.env

    def one(policy_params: Any) -> tuple[EvalResult, dict[str, Any]]:
        act = algo.make_policy(policy_params, deterministic)
        result = evaluate(env, params, act, keys, algo.init_carry())
        return result, _episode_means(result)

    raw = jax.jit(jax.vmap(one))(policies)
    return _to_evaluation(raw, deterministic, eval_seed, episodes)


def evaluate_heuristic(
    env: MultiAgentEnv[Any, Any],
    params: Any,
    heuristic: Heuristic,
    *,
    eval_seed: int,
    episodes: int,
) -> Evaluation:
    """A scripted ``heuristic(env, state, params)`` on the same fixed episodes (one "seed").

    The heuristic reads the true state and uses no key; its leaves have ``S = 1``.
    """
    return evaluate_scripted(
        env,
        params,
        lambda env, state, params, key: heuristic(env, state, params),
        eval_seed=eval_seed,
        episodes=episodes,
    )


def evaluate_scripted(
    env: MultiAgentEnv[Any, Any],
    params: Any,
    policy: Callable[[Any, Any, Any, Array], Any],
    *,
    eval_seed: int,
    episodes: int,
) -> Evaluation:
    """A scripted ``policy(env, state, params, key)`` that may draw (random actions) on the
    same fixed episodes (one "seed"); its key comes from the episode's, like a learner's."""
    keys = evaluation_keys(eval_seed, episodes)
    actor = stateless_actor(lambda state, ts, key: policy(env, state, params, key))

    def run(keys: Array) -> tuple[EvalResult, dict[str, Any]]:
        out = jax.vmap(lambda k: play_episode(env, params, actor, k))(keys)
        result = EvalResult(
            returns=out.returns,
            lengths=out.length,
            forbidden_actions=out.forbidden,
            info=out.info,
        )
        return jax.tree_util.tree_map(lambda x: x[None], (result, _episode_means(result)))

    raw = jax.jit(run)(keys)
    return _to_evaluation(raw, True, eval_seed, episodes)

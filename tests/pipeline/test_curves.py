"""Learning curves: block means weighted by finished episodes, worked out by hand."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from pipeline.tiny import corridor_a2c
from spacemarl.algos.api import EpisodeMetrics, Metrics
from spacemarl.pipeline import learning_curves, train
from spacemarl.pipeline.curves import (
    backfill_unfinished,
    block_ends,
    block_means,
    repeat_unmeasured,
)


def test_block_means_by_hand() -> None:
    values = np.array([[1.0, 2.0, 3.0, 4.0, 5.0]])
    np.testing.assert_allclose(block_means(values, 2), [[1.5, 3.5, 5.0]])
    np.testing.assert_allclose(block_means(values, 5), [[3.0]])
    np.testing.assert_allclose(block_means(values, 1), values)
    # weights: block 1 → (1·1 + 2·0) / 1 = 1; block 2 → (3·3 + 4·1) / 4 = 3.25;
    # block 3 has no weight → its plain mean 5
    weights = np.array([[1.0, 0.0, 3.0, 1.0, 0.0]])
    np.testing.assert_allclose(block_means(values, 2, weights), [[1.0, 3.25, 5.0]])
    assert block_ends(5, 2) == [2, 4, 5] and block_ends(4, 2) == [2, 4]


@struct.dataclass
class _Info:
    objective: np.ndarray  # (S, U)
    captured: np.ndarray  # (S, U, N)


@struct.dataclass
class _Learner:
    loss: np.ndarray  # (S, U)
    fitness: np.ndarray  # (S, U, N)


def test_learning_curves_layout_and_values() -> None:
    # one seed, 4 updates, 2 agents, log_every 2
    finished = np.array([[2, 0, 1, 3]])
    returns = np.array([[[1.0, 3.0], [9.0, 9.0], [0.0, 2.0], [4.0, 4.0]]])  # agent means 2,9,1,4
    metrics = Metrics(
        episodes=EpisodeMetrics(
            returns=returns,
            lengths=np.array([[10.0, 99.0, 6.0, 2.0]]),
            finished=finished,
            info=_Info(
                objective=np.array([[0.5, 7.0, 1.0, 0.0]]),
                captured=np.array([[[1, 3], [0, 0], [2, 2], [4, 6]]]),
            ),
        ),
        learner=_Learner(
            loss=np.array([[1.0, 3.0, 5.0, 7.0]]),
            fitness=np.array([[[0.0, 2.0], [2.0, 4.0], [1.0, 1.0], [3.0, 3.0]]]),
        ),
    )
    curves = learning_curves(metrics, 2)
    assert curves["log_every"] == 2 and curves["updates"] == [2, 4]
    episodes = curves["episodes"]
    assert episodes["finished"] == [[2, 4]]
    # block 1: only update 1 finished episodes; block 2: (1·1 + 4·3) / 4 = 3.25
    np.testing.assert_allclose(episodes["returns"], [[2.0, 3.25]])
    np.testing.assert_allclose(episodes["lengths"], [[10.0, (6.0 + 3 * 2.0) / 4]])
    np.testing.assert_allclose(episodes["info"]["objective"], [[0.5, (1.0 + 0.0) / 4]])
    # per-agent info: averaged over agents first (2, 0, 2, 5), then weighted
    np.testing.assert_allclose(episodes["info"]["captured"], [[2.0, (2.0 + 3 * 5.0) / 4]])
    # learner diagnostics: plain block means (fitness over agents first: 1, 3, 1, 3)
    np.testing.assert_allclose(curves["learner"]["loss"], [[2.0, 6.0]])
    np.testing.assert_allclose(curves["learner"]["fitness"], [[2.0, 2.0]])


def test_curves_of_a_run_match_its_metrics() -> None:
    result = train(corridor_a2c(updates=6, chunk=6, log_every=3), progress=False)
    curves = result.curves()
    loss = np.asarray(result.metrics.learner.policy_loss, np.float64)
    np.testing.assert_allclose(curves["learner"]["policy_loss"], loss.reshape(2, 2, 3).mean(-1))
    finished = np.asarray(result.metrics.episodes.finished)
    assert curves["episodes"]["finished"] == finished.reshape(2, 2, 3).sum(-1).tolist()
    assert set(curves["learner"]) == {
        "policy_loss",
        "value_loss",
        "entropy",
        "grad_norm",
        "forbidden_actions",
        "env_steps",
    }
    assert set(curves["episodes"]["info"]) == {"at_goal", "forbidden_taken"}
    assert np.asarray(curves["episodes"]["returns"]).shape == (2, 2)
    with pytest.raises(ValueError, match="log_every = 0"):
        learning_curves(result.metrics, 0)


def test_backfill_unfinished_by_hand() -> None:
    values = [[0.0, 0.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0], [0.0, 0.0, 0.0, 0.0]]
    finished = [[0, 0, 2, 1], [1, 0, 0, 3], [0, 0, 0, 0]]
    out = backfill_unfinished(values, finished)
    np.testing.assert_array_equal(out[:2], [[3.0, 3.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]])
    np.testing.assert_array_equal(out[2], 0.0)  # never measured: keeps its zeros
    with pytest.raises(ValueError, match=r"\(seeds, points\)"):
        backfill_unfinished([1.0, 2.0], [1, 1])


def test_a_block_without_finished_episodes_repeats_the_previous_point() -> None:
    # one seed, 6 updates, log_every 2; updates 3-4 finish nothing and (by the metrics'
    # convention) repeat update 2's mean 4. Block 1: (2 + 4) / 2 = 3; block 2 measured nothing
    # and repeats block 1's 3 (not update 2's 4); block 3: (2·1 + 0·1) / 2 = 1
    returns = np.array([[2.0, 4.0, 4.0, 4.0, 1.0, 1.0]])
    metrics = Metrics(
        episodes=EpisodeMetrics(
            returns=jnp.asarray(returns[..., None]),
            lengths=jnp.asarray(returns),
            finished=jnp.array([[1, 1, 0, 0, 2, 0]]),
            info=_Info(objective=returns, captured=returns[..., None]),
        ),
        learner=_Learner(loss=returns, fitness=returns[..., None]),
    )
    curves = learning_curves(metrics, 2)
    assert curves["episodes"]["finished"] == [[2, 0, 2]]
    np.testing.assert_allclose(curves["episodes"]["returns"], [[3.0, 3.0, 1.0]])
    np.testing.assert_allclose(curves["episodes"]["info"]["objective"], [[3.0, 3.0, 1.0]])
    np.testing.assert_allclose(curves["learner"]["loss"], [[3.0, 4.0, 1.0]])  # plain means
    # before a seed's first finished episode the zeros stay (backfill_unfinished fills them)
    points = np.array([[0.0, 0.0, 5.0, 9.0]])
    np.testing.assert_array_equal(
        repeat_unmeasured(points, np.array([[0, 0, 1, 0]])), [[0, 0, 5, 5]]
    )

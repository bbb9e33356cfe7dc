"""Simulated annealing: Metropolis rule and cooling by hand, the contract, a learning threshold."""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl
from spacemarl.algos.annealing import (
    AnnealingConfig,
    SimulatedAnnealing,
    geometric_temperature,
    metropolis_accept,
)
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.core.params import field_docs


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("hidden_size", 0),
        ("hidden_size", 2.5),
        ("activation", "relu"),
        ("init_std", 0.0),
        ("mutation_prob", 1.5),
        ("mutation_std", -0.1),
        ("initial_temperature", 0.0),
        ("cooling", 0.0),
        ("cooling", 1.5),
        ("min_temperature", -1e-3),
        ("proposals", 0),
        ("episodes_per_evaluation", 0),
        ("eval_episodes", 0),
        ("eval_seed", -1),
        ("eval_seed", True),
    ],
)
def test_config_rejects_bad_values_naming_the_field(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name) as info:
        AnnealingConfig(**{name: value})  # type: ignore[arg-type]
    assert repr(value) in str(info.value) or str(value) in str(info.value)


def test_config_rejects_a_floor_above_the_start_temperature() -> None:
    with pytest.raises(ValueError, match=r"min_temperature.*initial_temperature"):
        AnnealingConfig(initial_temperature=0.01, min_temperature=0.1)


def test_every_config_field_is_documented() -> None:
    docs = field_docs(AnnealingConfig)
    assert set(docs) == {
        "hidden_size",
        "activation",
        "init_std",
        "mutation_prob",
        "mutation_std",
        "initial_temperature",
        "cooling",
        "min_temperature",
        "proposals",
        "episodes_per_evaluation",
        "eval_episodes",
        "eval_seed",
    }
    assert all(doc for doc, _, _ in docs.values())
    defaults = AnnealingConfig()
    assert (defaults.hidden_size, defaults.activation, defaults.proposals) == (10, "sigmoid", 1)
    assert (defaults.mutation_prob, defaults.mutation_std, defaults.cooling) == (0.1, 0.2, 0.995)


def test_metropolis_accepts_improvements_and_exp_delta_over_t_of_worse() -> None:
    key = jax.random.PRNGKey(0)
    n = 200_000
    # Δ ≥ 0 always passes, whatever the temperature (0 included)
    for temperature in (0.0, 1e-6, 0.5, 10.0):
        assert bool(jnp.all(metropolis_accept(key, jnp.full((n,), 0.3), temperature)))
        assert bool(jnp.all(metropolis_accept(key, jnp.zeros((n,)), temperature)))
    # Δ = −T: accepted with probability e^-1 ≈ 0.3679 (binomial std over 2e5 draws ≈ 0.0011)
    for temperature in (0.01, 2.0):
        rate = float(jnp.mean(metropolis_accept(key, jnp.full((n,), -temperature), temperature)))
        assert abs(rate - math.exp(-1.0)) < 0.006, rate
    # Δ = −2T: e^-2 ≈ 0.1353
    rate = float(jnp.mean(metropolis_accept(key, jnp.full((n,), -1.0), 0.5)))
    assert abs(rate - math.exp(-2.0)) < 0.006, rate
    # T → 0 rejects every worse proposal, however slightly worse; NaN is never accepted
    for temperature in (0.0, 1e-9):
        assert not bool(jnp.any(metropolis_accept(key, jnp.full((n,), -1e-3), temperature)))
    assert not bool(jnp.any(metropolis_accept(key, jnp.full((16,), jnp.nan), 1.0)))


def test_geometric_cooling_by_hand() -> None:
    # T_t = max(2 · 0.5^t, 0.3): 2, 1, 0.5, then floored at 0.3 (0.25, 0.125, …)
    temps = [float(geometric_temperature(t, 2.0, 0.5, 0.3)) for t in (0, 1, 2, 3, 4, 50)]
    np.testing.assert_allclose(temps, [2.0, 1.0, 0.5, 0.3, 0.3, 0.3], rtol=1e-6)
    # 0.995 per iteration halves the temperature after ln 2 / −ln 0.995 ≈ 138.3 iterations
    np.testing.assert_allclose(
        float(geometric_temperature(138, 1.0, 0.995, 0.0)), 0.995**138, rtol=1e-5
    )


@pytest.fixture(scope="module")
def two_rover_task() -> tuple[SimulatedAnnealing, object]:
    # two rovers, one POI each side; difference rewards, so each chain climbs its own credit
    env, params = spacemarl.make(
        "rover-v0",
        "paper-fig4",
        n_rovers=2,
        n_pois=2,
        max_steps=12,
        reward="difference",
        world_width=20.0,
        world_height=20.0,
        start_x=10.0,
        start_y=10.0,
        start_radius=0.5,
        poi_positions=[[4.0, 10.0], [16.0, 10.0]],
        poi_values=[1.0, 1.0],
    )
    # credits here are ~1/36 (POIs 6 away, δ squared), so T must be of the order of 1e-3 for
    # worse proposals to be rejected at all
    config = AnnealingConfig(
        initial_temperature=0.002, cooling=0.9, min_temperature=0.001, proposals=2, eval_episodes=3
    )
    return SimulatedAnnealing(env, config), params


@pytest.fixture(scope="module")
def tiny_runs(two_rover_task: tuple[SimulatedAnnealing, object]) -> dict[str, object]:
    """Two seeds run 6 iterations vmapped (twice), and seed 1 again one iteration at a time."""
    algo, params = two_rover_task
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    states = jax.vmap(algo.init, in_axes=(0, None))(keys, params)
    batched_run = jax.jit(jax.vmap(lambda s: algo.run(s, 6)))
    out_a, metrics_a = batched_run(states)
    out_b, _ = batched_run(states)
    run = jax.jit(algo.run, static_argnums=1)
    state = algo.init(keys[1], params)
    chunked_states, chunked_metrics = [state], []
    for _ in range(6):
        state, metrics = run(state, 1)
        chunked_states.append(state)
        chunked_metrics.append(metrics)
    return {
        "out_a": out_a,
        "out_b": out_b,
        "metrics_a": metrics_a,
        "chunked_states": chunked_states,
        "chunked_metrics": jax.tree_util.tree_map(
            lambda *xs: jnp.concatenate(xs), *chunked_metrics
        ),
    }


def test_run_is_deterministic_vmaps_over_seeds_and_resumes_exactly(
    tiny_runs: dict[str, Any],
) -> None:
    out_a, out_b = tiny_runs["out_a"], tiny_runs["out_b"]
    metrics_a = tiny_runs["metrics_a"].learner
    np.testing.assert_array_equal(np.asarray(out_a.team), np.asarray(out_b.team))
    # seed 1 of the vmapped run == the same seed run alone, one iteration per call
    single = tiny_runs["chunked_states"][-1]
    metrics_single = tiny_runs["chunked_metrics"].learner
    np.testing.assert_allclose(
        np.asarray(out_a.team[1]), np.asarray(single.team), rtol=1e-5, atol=1e-5
    )
    np.testing.assert_allclose(
        np.asarray(metrics_a.champion_objective[1]),
        np.asarray(metrics_single.champion_objective),
        rtol=1e-5,
    )
    assert metrics_a.champion_objective.shape == (2, 6)
    assert metrics_a.accepted.shape == (2, 6, 2)
    assert int(out_a.iteration[0]) == 6
    # the schedule in the run is the hand-computed one: max(0.002 · 0.9^t, 0.001)
    expected = np.maximum(0.002 * 0.9 ** np.arange(6), 0.001)
    np.testing.assert_allclose(np.asarray(metrics_single.temperature), expected, rtol=1e-5)
    # the episode part covers the iteration's team episodes: the current team and 2 proposals,
    # one episode each. Agent i's mean return is (current_i + c_i¹ + c_i²) / 3 where its best
    # proposal has max(c_i¹, c_i²) and D-credits are ≥ 0, so it lies between
    # (current_i + best_i) / 3 and (current_i + 2 best_i) / 3
    episodes = tiny_runs["chunked_metrics"].episodes
    np.testing.assert_array_equal(np.asarray(episodes.finished), np.full(6, 3))
    returns = np.asarray(episodes.returns)  # (6, 2)
    current = np.asarray(metrics_single.current_credit)
    best = np.asarray(metrics_single.proposed_credit)
    assert np.all(returns >= (current + best) / 3 - 1e-6)
    assert np.all(returns <= (current + 2 * best) / 3 + 1e-6)


def test_acceptance_in_the_run_follows_the_metropolis_rule(tiny_runs: dict[str, Any]) -> None:
    metrics = tiny_runs["metrics_a"].learner
    delta = np.asarray(metrics.proposed_credit - metrics.current_credit)
    accepted = np.asarray(metrics.accepted) > 0
    # every improvement (Δ ≥ 0) was accepted; rejections only ever hit worse proposals
    assert np.all(accepted[delta >= 0])
    assert np.all(delta[~accepted] < 0)
    assert accepted.any() and (~accepted).any()  # both branches were exercised
    np.testing.assert_allclose(
        np.asarray(metrics.acceptance_rate), accepted.mean(axis=-1), rtol=1e-6
    )
    # a rejected agent keeps its network exactly; the others take their proposal
    states, chunked = tiny_runs["chunked_states"], tiny_runs["chunked_metrics"].learner
    rejections = 0
    for t in range(6):
        kept = np.all(np.asarray(states[t + 1].team) == np.asarray(states[t].team), axis=-1)
        rejected = np.asarray(chunked.accepted[t]) == 0
        np.testing.assert_array_equal(kept[rejected], True)
        rejections += int(rejected.sum())
    assert rejections > 0


def test_champion_objective_is_the_policy_on_the_evaluation_keys(
    two_rover_task: tuple[SimulatedAnnealing, object], tiny_runs: dict[str, Any]
) -> None:
    algo, params = two_rover_task
    env, state = algo.env, tiny_runs["chunked_states"][-1]
    np.testing.assert_array_equal(np.asarray(algo.policy_params(state)), np.asarray(state.team))
    policy = algo.policy(state)
    results = jax.jit(lambda keys: evaluate(env, params, policy, keys))(algo.evaluation_keys())
    np.testing.assert_allclose(
        float(jnp.mean(results.info.objective)),
        float(tiny_runs["chunked_metrics"].learner.champion_objective[-1]),
        rtol=1e-5,
    )
    obs = jax.random.uniform(jax.random.PRNGKey(3), (env.num_agents, algo.network.sizes[0]))
    mask = jnp.ones((env.num_agents, 1), bool)
    actions, _ = policy(obs, jax.random.PRNGKey(1), mask, ())
    again, _ = policy(obs, jax.random.PRNGKey(2), mask, ())
    np.testing.assert_array_equal(np.asarray(actions), np.asarray(again))  # the key is unused
    sampled, _ = algo.policy(state, deterministic=False)(obs, jax.random.PRNGKey(1), mask, ())
    np.testing.assert_array_equal(np.asarray(actions), np.asarray(sampled))  # one policy
    assert actions.shape == (env.num_agents, 2)
    assert bool(jnp.all(jnp.abs(actions) <= 1.0))


def test_learning_threshold_on_paper_fig4_with_difference_rewards() -> None:
    # Measured (4 seeds each, defaults but 4 proposals, 60 iterations): first-3 → last-3 mean
    # champion G 1.09 → 3.69 (these seeds), 0.52 → 4.93, 0.44 → 3.13, 1.79 → 4.07,
    # 1.67 → 4.01, 0.40 → 0.97: ratios 2.3–9.5. Best-of-4 proposals: with one, a 60-iteration
    # chain on sparse D (half the rovers hold zero credit and drift) is too noisy for a short
    # test (at T_0 = 0.01 one 3-seed group of 150 such iterations did not improve at all).
    env, params = spacemarl.make("rover-v0", "paper-fig4", reward="difference")
    algo = SimulatedAnnealing(env, AnnealingConfig(proposals=4, eval_episodes=4))
    keys = jax.random.split(jax.random.PRNGKey(7), 4)
    states = jax.vmap(algo.init, in_axes=(0, None))(keys, params)
    _, metrics = jax.jit(jax.vmap(lambda s: algo.run(s, 60)))(states)
    curve = np.asarray(metrics.learner.champion_objective).mean(axis=0)  # mean over 4 seeds
    assert np.all(np.isfinite(curve))
    assert curve[-3:].mean() > 1.5 * curve[:3].mean(), curve

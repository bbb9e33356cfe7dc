"""Neuroevolution: the pair tournament by hand, agent ids, the contract, a learning threshold."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.algos.neuroevolution import (
    Neuroevolution,
    NeuroevolutionConfig,
    pair_tournament,
)
from spacemarl.core.params import field_docs


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("population_size", 1),
        ("population_size", 2.5),
        ("hidden_size", 0),
        ("activation", "relu"),
        ("init_std", 0.0),
        ("mutation_prob", -0.1),
        ("mutation_std", -0.1),
        ("agent_ids", 1),
        ("episodes_per_network", 0),
        ("eval_episodes", 0),
        ("eval_seed", -1),
    ],
)
def test_config_rejects_bad_values_naming_the_field(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name) as info:
        NeuroevolutionConfig(**{name: value})  # type: ignore[arg-type]
    assert repr(value) in str(info.value) or str(value) in str(info.value)


def test_every_config_field_is_documented() -> None:
    docs = field_docs(NeuroevolutionConfig)
    assert set(docs) == {
        "population_size",
        "hidden_size",
        "activation",
        "init_std",
        "mutation_prob",
        "mutation_std",
        "agent_ids",
        "episodes_per_network",
        "eval_episodes",
        "eval_seed",
    }
    assert all(doc for doc, _, _ in docs.values())
    assert NeuroevolutionConfig().population_size == 50


def test_pair_tournament_replaces_each_loser_by_a_copy_of_its_winner() -> None:
    size = 10
    population = jnp.arange(size, dtype=jnp.float32)[:, None] * jnp.ones((size, 3))
    fitness = jnp.array([3.0, 9.0, 0.0, 5.0, 1.0, 7.0, 2.0, 8.0, 4.0, 6.0])
    for seed in range(5):
        nxt, kept = pair_tournament(jax.random.PRNGKey(seed), population, fitness, 0.0, 0.3)
        rows, survived = np.asarray(nxt[:, 0]).astype(int), np.asarray(kept)
        assert survived.sum() == size // 2  # P/2 disjoint pairs: one survivor each
        np.testing.assert_array_equal(rows[survived], np.flatnonzero(survived))  # unchanged
        # without mutation every loser is an exact copy of a winner, and each winner is copied
        # exactly once (the pairs are disjoint)
        np.testing.assert_array_equal(np.asarray(nxt), np.asarray(population[rows]))
        np.testing.assert_array_equal(np.sort(rows[~survived]), np.flatnonzero(survived))
        # a loser's winner was fitter; the best member always survives, the worst never
        f = np.asarray(fitness)
        assert np.all(f[rows[~survived]] > f[~survived])
        assert survived[np.argmax(f)] and not survived[np.argmin(f)]


def test_pair_tournament_mutates_only_the_copies_and_handles_odd_sizes_and_ties() -> None:
    population = jax.random.normal(jax.random.PRNGKey(0), (7, 40))
    fitness = jnp.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])  # all tied: coin flips decide
    nxt, kept = pair_tournament(jax.random.PRNGKey(1), population, fitness, 1.0, 0.5)
    survived = np.asarray(kept)
    assert survived.sum() == 4  # three pairs and the unpaired member
    np.testing.assert_array_equal(np.asarray(nxt[survived]), np.asarray(population[survived]))
    # every copy differs from every original in every weight (mutation probability 1)
    changed = np.asarray(nxt[~survived])[:, None] != np.asarray(population)[None]
    assert changed.all()
    # each copy is its winner plus N(0, 0.5²): the closest original is about 0.5·√40 away
    distance = np.linalg.norm(
        np.asarray(nxt[~survived])[:, None] - np.asarray(population)[None], axis=-1
    )
    nearest = distance.argmin(axis=1)
    assert set(nearest.tolist()) <= set(np.flatnonzero(survived).tolist())
    assert np.all((distance.min(axis=1) > 1.5) & (distance.min(axis=1) < 5.0))


@pytest.fixture(scope="module")
def two_rover_task() -> tuple[Any, Any]:
    # two rovers, one POI each side, global reward: one shared network must split the team
    return spacemarl.make(
        "rover-v0",
        "paper-fig4",
        n_rovers=2,
        n_pois=2,
        max_steps=12,
        reward="global",
        world_width=20.0,
        world_height=20.0,
        start_x=10.0,
        start_y=10.0,
        start_radius=0.5,
        poi_positions=[[4.0, 10.0], [16.0, 10.0]],
        poi_values=[1.0, 1.0],
    )


def test_agent_ids_append_a_one_hot_to_each_observation(two_rover_task: tuple[Any, Any]) -> None:
    env, params = two_rover_task
    obs_dim = env.observation_spec(params).shape[0]
    plain = Neuroevolution(env, NeuroevolutionConfig(population_size=4))
    with_ids = Neuroevolution(env, NeuroevolutionConfig(population_size=4, agent_ids=True))
    assert plain.network.sizes == (obs_dim, 10, 2)
    assert with_ids.network.sizes == (obs_dim + env.num_agents, 10, 2)
    state = with_ids.init(jax.random.PRNGKey(0), params)
    theta = state.population[state.champion]
    # the trained policy is the champion copied to every agent
    team = with_ids.policy_params(state)
    assert team.shape == (env.num_agents, with_ids.network.num_params)
    np.testing.assert_array_equal(np.asarray(team), np.asarray(jnp.stack([theta, theta])))
    obs = jnp.full((env.num_agents, obs_dim), 0.3)  # both agents see the same thing
    mask = jnp.ones((env.num_agents, 1), bool)
    actions, _ = with_ids.policy(state)(obs, jax.random.PRNGKey(0), mask, ())
    for agent in range(env.num_agents):
        one_hot = jnp.zeros((env.num_agents,)).at[agent].set(1.0)
        out = with_ids.network.apply(theta, jnp.concatenate([obs[agent], one_hot]))
        np.testing.assert_allclose(np.asarray(actions[agent]), np.asarray(2 * out - 1), rtol=1e-5)
    assert not np.allclose(np.asarray(actions[0]), np.asarray(actions[1]))
    # without ids the homogeneous team acts identically on identical observations
    plain_state = plain.init(jax.random.PRNGKey(0), params)
    shared, _ = plain.policy(plain_state)(obs, jax.random.PRNGKey(0), mask, ())
    np.testing.assert_array_equal(np.asarray(shared[0]), np.asarray(shared[1]))
    # evolution's networks are deterministic: the stochastic variant is the same policy
    stochastic = plain.policy(plain_state, deterministic=False)
    sampled, _ = stochastic(obs, jax.random.PRNGKey(5), mask, ())
    np.testing.assert_array_equal(np.asarray(sampled), np.asarray(shared))


@pytest.fixture(scope="module")
def tiny_runs(two_rover_task: tuple[Any, Any]) -> dict[str, Any]:
    """Two seeds run 5 generations vmapped (twice), and seed 1 again one generation a call."""
    env, params = two_rover_task
    algo = Neuroevolution(env, NeuroevolutionConfig(population_size=8, eval_episodes=3))
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    states = jax.vmap(algo.init, in_axes=(0, None))(keys, params)
    batched_run = jax.jit(jax.vmap(lambda s: algo.run(s, 5)))
    out_a, metrics_a = batched_run(states)
    out_b, _ = batched_run(states)
    run = jax.jit(algo.run, static_argnums=1)
    state = algo.init(keys[1], params)
    chunked_states, chunked_metrics = [state], []
    for _ in range(5):
        state, metrics = run(state, 1)
        chunked_states.append(state)
        chunked_metrics.append(metrics)
    return {
        "algo": algo,
        "params": params,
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
    np.testing.assert_array_equal(np.asarray(out_a.population), np.asarray(out_b.population))
    single = tiny_runs["chunked_states"][-1]
    metrics_single = tiny_runs["chunked_metrics"].learner
    np.testing.assert_allclose(
        np.asarray(out_a.population[1]), np.asarray(single.population), rtol=1e-5, atol=1e-5
    )
    assert int(out_a.champion[1]) == int(single.champion)
    np.testing.assert_allclose(
        np.asarray(metrics_a.champion_objective[1]),
        np.asarray(metrics_single.champion_objective),
        rtol=1e-5,
    )
    assert metrics_a.champion_objective.shape == (2, 5)
    assert int(out_a.generation[0]) == 5
    # the episode part covers the generation's 8 networks' episodes (one each): its return
    # averaged over agents is the mean fitness, its objective the mean objective
    episodes = tiny_runs["chunked_metrics"].episodes
    np.testing.assert_array_equal(np.asarray(episodes.finished), np.full(5, 8))
    np.testing.assert_allclose(
        np.asarray(episodes.returns).mean(axis=-1), np.asarray(metrics_single.mean_fitness), 1e-5
    )
    np.testing.assert_allclose(
        np.asarray(episodes.info.objective), np.asarray(metrics_single.mean_objective), 1e-5
    )


def test_a_generation_keeps_the_winners_and_the_champion_is_the_fittest(
    tiny_runs: dict[str, Any],
) -> None:
    algo, params = tiny_runs["algo"], tiny_runs["params"]
    states, metrics = tiny_runs["chunked_states"], tiny_runs["chunked_metrics"].learner
    evaluate_network = jax.jit(lambda theta, keys: algo.evaluate_network(theta, params, keys))
    for t in range(5):
        before, after = states[t], states[t + 1]
        kept = np.all(np.asarray(after.population) == np.asarray(before.population), axis=-1)
        assert kept.sum() >= algo.config.population_size // 2  # every winner, unchanged
        champion = int(after.champion)
        assert kept[champion]
        # the champion's fitness on the generation's own episodes is the best fitness
        _, k_eval, _ = jax.random.split(before.key, 3)
        keys = jax.random.split(k_eval, algo.config.episodes_per_network)
        fitness, _ = evaluate_network(after.population[champion], keys)
        np.testing.assert_allclose(float(fitness), float(metrics.best_fitness[t]), rtol=1e-5)
    # champion_objective is the champion played by the whole team (the returned policy) on
    # the fixed evaluation keys
    env = algo.env
    policy = algo.policy(states[-1])
    results = jax.jit(lambda keys: evaluate(env, params, policy, keys))(algo.evaluation_keys())
    np.testing.assert_allclose(
        float(jnp.mean(results.info.objective)),
        float(metrics.champion_objective[-1]),
        rtol=1e-5,
    )


def test_learning_threshold_on_paper_fig4_with_the_global_reward() -> None:
    # Measured (4 seeds each, population 16, 60 generations): first-3 → last-3 champion G
    # 3.97 → 13.68 (these seeds), 4.73 → 12.08, 1.80 → 9.69, 8.49 → 14.73, 7.45 → 10.67,
    # 7.55 → 15.02: ratios 1.43–5.4. The first champion is already the best of 16 random
    # networks, which is why the ratio is smaller than the absolute gain.
    env, params = spacemarl.make("rover-v0", "paper-fig4", reward="global")
    algo = Neuroevolution(env, NeuroevolutionConfig(population_size=16, eval_episodes=4))
    keys = jax.random.split(jax.random.PRNGKey(7), 4)
    states = jax.vmap(algo.init, in_axes=(0, None))(keys, params)
    _, metrics = jax.jit(jax.vmap(lambda s: algo.run(s, 60)))(states)
    curve = np.asarray(metrics.learner.champion_objective).mean(axis=0)  # mean over 4 seeds
    assert np.all(np.isfinite(curve))
    assert curve[-3:].mean() > 1.3 * curve[:3].mean(), curve

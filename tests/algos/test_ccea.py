"""CCEA: operators by hand, the protocol (jit, vmap, determinism, policy, episode metrics) and
a learning threshold."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl
from spacemarl.algos.ccea import CCEA, CCEAConfig
from spacemarl.algos.common.evolution import (
    NetworkTeam,
    gaussian_mutation,
    tournament_with_elite,
)
from spacemarl.algos.common.networks import FlatMLP, output_to_action
from spacemarl.core.params import field_docs
from spacemarl.core.spaces import Box, Discrete


def test_flat_mlp_matches_manual_forward_pass() -> None:
    net = FlatMLP((3, 2, 1), "sigmoid", "linear")
    assert net.num_params == 3 * 2 + 2 + 2 * 1 + 1
    theta = jnp.arange(net.num_params, dtype=jnp.float32) / 10.0
    x = jnp.array([1.0, -1.0, 0.5])
    w1 = np.arange(6).reshape(3, 2) / 10.0
    b1 = np.array([6, 7]) / 10.0
    w2 = np.array([[8], [9]]) / 10.0
    b2 = np.array([10]) / 10.0
    hidden = 1 / (1 + np.exp(-(np.asarray(x) @ w1 + b1)))
    expected = hidden @ w2 + b2
    np.testing.assert_allclose(np.asarray(net.apply(theta, x)), expected, rtol=1e-6)


def test_sigmoid_output_maps_to_box_by_two_sigma_minus_one() -> None:
    box = Box(-1.0, 1.0, (2,))
    out = output_to_action(jnp.array([0.0, 0.75]), box, "sigmoid")
    np.testing.assert_allclose(np.asarray(out), [-1.0, 0.5])
    assert int(output_to_action(jnp.array([0.1, 0.9, 0.3]), Discrete(3), "sigmoid")) == 1


def test_flat_mlp_rejects_bad_sizes_and_activations() -> None:
    with pytest.raises(ValueError, match="sizes"):
        FlatMLP((3,))
    with pytest.raises(ValueError, match="hidden_activation"):
        FlatMLP((3, 2), "swish")


def test_mutation_probability_zero_and_one() -> None:
    theta = jnp.zeros((1000,))
    key = jax.random.PRNGKey(0)
    assert bool(jnp.all(gaussian_mutation(key, theta, 0.0, 1.0) == 0))
    mutated = gaussian_mutation(key, theta, 1.0, 0.2)
    assert bool(jnp.all(mutated != 0))
    assert abs(float(jnp.std(mutated)) - 0.2) < 0.03
    share = float(jnp.mean(gaussian_mutation(key, theta, 0.1, 1.0) != 0))
    assert 0.07 < share < 0.13


def test_tournament_keeps_elite_and_copies_winners() -> None:
    population = jnp.arange(5, dtype=jnp.float32)[:, None] * jnp.ones((5, 3))
    fitness = jnp.array([0.0, 4.0, 1.0, 3.0, 2.0])
    nxt = tournament_with_elite(jax.random.PRNGKey(3), population, fitness, 0.0, 0.1)
    np.testing.assert_array_equal(np.asarray(nxt[0]), [1.0, 1.0, 1.0])  # member 1 is the elite
    # without mutation every child is a copy of some member, never of the worst-but-one-pair loser
    rows = np.asarray(nxt[1:, 0])
    assert set(rows.tolist()) <= {0.0, 1.0, 2.0, 3.0, 4.0}
    # a tournament never picks the worst member (0) unless it met itself
    many = tournament_with_elite(
        jax.random.PRNGKey(4), jnp.arange(200.0)[:, None], jnp.arange(200.0), 0.0, 0.0
    )
    assert float(jnp.mean(many[1:, 0])) > 100  # winners skew to the fitter half


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("population_size", 1),
        ("hidden_size", 0),
        ("activation", "relu"),
        ("init_std", 0.0),
        ("mutation_prob", 1.5),
        ("mutation_std", -0.1),
        ("episodes_per_team", 0),
        ("eval_episodes", 0),
        ("eval_seed", -1),
        ("population_size", 2.5),
    ],
)
def test_config_rejects_bad_values_naming_the_field(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name) as info:
        CCEAConfig(**{name: value})  # type: ignore[arg-type]
    assert repr(value) in str(info.value) or str(value) in str(info.value)


def test_every_config_field_is_documented() -> None:
    docs = field_docs(CCEAConfig)
    assert set(docs) == {
        "population_size",
        "hidden_size",
        "activation",
        "init_std",
        "mutation_prob",
        "mutation_std",
        "episodes_per_team",
        "eval_episodes",
        "eval_seed",
    }
    assert all(doc for doc, _, _ in docs.values())


@pytest.fixture(scope="module")
def two_rover_task() -> tuple[CCEA, object]:
    # two rovers, one POI each side; G = 2 needs both POIs reached (δ_min = 1 caps each at 1)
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
    return CCEA(env, CCEAConfig(population_size=16, eval_episodes=4)), params


def test_run_is_deterministic_and_vmaps_over_seeds(two_rover_task: tuple[CCEA, object]) -> None:
    algo, params = two_rover_task
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    states = jax.vmap(algo.init, in_axes=(0, None))(keys, params)
    batched_run = jax.jit(jax.vmap(lambda s: algo.run(s, 3)))
    out_a, metrics_a = batched_run(states)
    out_b, _ = batched_run(states)
    np.testing.assert_array_equal(np.asarray(out_a.populations), np.asarray(out_b.populations))
    single, metrics_single = jax.jit(algo.run, static_argnums=1)(algo.init(keys[1], params), 3)
    np.testing.assert_allclose(
        np.asarray(out_a.populations[1]), np.asarray(single.populations), rtol=1e-5, atol=1e-5
    )
    np.testing.assert_allclose(
        np.asarray(metrics_a.learner.champion_objective[1]),
        np.asarray(metrics_single.learner.champion_objective),
        rtol=1e-5,
    )
    assert metrics_a.learner.champion_objective.shape == (2, 3)
    assert int(out_a.generation[0]) == 3
    # the episode part covers the generation's 16 team episodes (one each): its mean return is
    # every sub-population's mean fitness (a network's fitness is its agent's return in its
    # team), and its mean objective the teams' mean objective
    episodes, learner = metrics_single.episodes, metrics_single.learner
    np.testing.assert_array_equal(np.asarray(episodes.finished), [16, 16, 16])
    np.testing.assert_array_equal(np.asarray(episodes.lengths), [12.0, 12.0, 12.0])
    np.testing.assert_allclose(
        np.asarray(episodes.returns), np.asarray(learner.mean_fitness), rtol=1e-5, atol=1e-7
    )
    np.testing.assert_allclose(
        np.asarray(episodes.info.objective), np.asarray(learner.mean_objective), rtol=1e-5
    )
    # the weights' root-mean-square per sub-population, the diagnostic that shows NaN weights
    np.testing.assert_allclose(
        np.asarray(learner.weight_rms[-1]),
        np.sqrt(np.mean(np.asarray(single.populations) ** 2, axis=(1, 2))),
        rtol=1e-5,
    )
    # the trained policy is the champion team, row 0 of every population
    team = algo.policy_params(single)
    np.testing.assert_array_equal(np.asarray(team), np.asarray(single.populations[:, 0]))
    assert team.shape == (2, algo.network.num_params)


def test_policy_is_the_team_policy_and_both_variants_agree(
    two_rover_task: tuple[CCEA, object],
) -> None:
    algo, params = two_rover_task
    env = algo.env
    state = algo.init(jax.random.PRNGKey(3), params)
    team = algo.policy_params(state)
    obs = jax.random.uniform(jax.random.PRNGKey(4), (env.num_agents, algo.network.sizes[0]))
    mask = jnp.ones((env.num_agents, 1), bool)
    greedy, carry = algo.make_policy(team, deterministic=True)(obs, jax.random.PRNGKey(0), mask, ())
    sampled, _ = algo.make_policy(team, deterministic=False)(obs, jax.random.PRNGKey(1), mask, ())
    np.testing.assert_array_equal(np.asarray(greedy), np.asarray(sampled))
    assert carry == ()
    np.testing.assert_array_equal(
        np.asarray(greedy), np.asarray(algo.team_policy(team)(obs, jax.random.PRNGKey(0)))
    )
    # by hand: agent i's action is 2 σ(network_i(obs_i)) − 1
    for i in range(env.num_agents):
        out = algo.network.apply(team[i], obs[i])
        np.testing.assert_allclose(np.asarray(greedy[i]), np.asarray(2 * out - 1), rtol=1e-5)


def test_discrete_actions_take_the_best_allowed_output() -> None:
    env, _ = spacemarl.make("corridor-v0", "team")
    # the corridor reports no system objective: CCEA is refused there …
    with pytest.raises(ValueError, match=r"ccea on corridor .*info\.objective"):
        CCEA(env)
    # … but the shared team network maps outputs to the best allowed Discrete action
    team = NetworkTeam.for_env(env, hidden_size=4, activation="sigmoid")
    theta = jax.random.normal(jax.random.PRNGKey(0), (env.num_agents, team.network.num_params))
    obs = jax.random.uniform(jax.random.PRNGKey(1), (env.num_agents, team.network.sizes[0]))
    out = np.asarray(jax.vmap(team.network.apply)(theta, obs))  # (2, 3)
    top = out.argmax(axis=-1)
    mask = np.ones_like(out, bool)
    mask[np.arange(env.num_agents), top] = False  # forbid each agent's favourite
    actions, _ = team.act(theta)(obs, jax.random.PRNGKey(2), jnp.asarray(mask), ())
    np.testing.assert_array_equal(np.asarray(actions), np.where(mask, out, -np.inf).argmax(-1))
    unmasked = team.actions(theta, obs)
    np.testing.assert_array_equal(np.asarray(unmasked), top)


def test_learning_threshold_on_paper_fig4_with_difference_rewards() -> None:
    # random teams reach G ≈ 4-5 here; a few generations of CCEA with D reach clearly more
    env, params = spacemarl.make("rover-v0", "paper-fig4", reward="difference")
    algo = CCEA(env, CCEAConfig(population_size=12, eval_episodes=2))
    keys = jax.random.split(jax.random.PRNGKey(7), 3)
    states = jax.vmap(algo.init, in_axes=(0, None))(keys, params)
    _, metrics = jax.jit(jax.vmap(lambda s: algo.run(s, 20)))(states)
    curve = np.asarray(metrics.learner.champion_objective).mean(axis=0)  # mean over 3 seeds
    assert np.all(np.isfinite(curve))
    assert curve[-3:].mean() > 1.5 * curve[:3].mean(), curve
    assert curve[-1] > 7.0, curve

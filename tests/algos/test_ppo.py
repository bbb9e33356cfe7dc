"""PPO / IPPO / MAPPO: advantages and targets by hand (time-outs, deaths, value and advantage
normalisation), death masking, the first update's ratio of 1 (MLP, GRU, continuous), shared vs
per-agent parameters, the initialisation, the linear learning-rate decay, the protocol for the
GRU policy, MAPPO beating IPPO on hidden-offset-v0 and the command line."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos import algorithm_spec, make_algorithm
from spacemarl.algos.check import check_algorithm
from spacemarl.algos.common.collector import Transition, tree_nbytes
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.algos.ppo import MAPPO, PPO, PPOConfig, PPOExtras
from spacemarl.analysis.stats import paired_difference
from spacemarl.core import make

KEY = jax.random.PRNGKey(0)
TINY: dict[str, Any] = {
    "num_envs": 2,
    "rollout_length": 4,
    "num_epochs": 2,
    "hidden_sizes": (8,),
    "critic_hidden_sizes": (8,),
    "gru_size": 8,
}


def _algo(name: str, env_id: str = "hidden-offset-v0", **config: Any) -> Any:
    env, _ = make(env_id)
    return make_algorithm(name, env, {**TINY, **config})


def test_registered_names_share_one_config() -> None:
    assert algorithm_spec("ippo").cls is PPO and algorithm_spec("mappo").cls is MAPPO
    assert PPO.config_class is MAPPO.config_class is PPOConfig
    assert PPO.critic_kind == "local" and MAPPO.critic_kind == "central"
    assert MAPPO.requires.global_state and not PPO.requires.global_state
    with pytest.raises(ValueError, match="num_minibatches"):
        PPOConfig(num_envs=4, rollout_length=3, num_minibatches=5)
    with pytest.raises(ValueError, match="num_minibatches = 3 must divide num_envs = 4"):
        PPOConfig(num_envs=4, policy="gru", num_minibatches=3)


# -- advantages, targets, masks by hand ----------------------------------------------------------
def _constant_critic(params: Any, value: float) -> Any:
    """Critic parameters whose output is ``value`` everywhere: every kernel and hidden bias 0,
    the one-wide output bias ``value``."""

    def leaf(path: Any, x: jax.Array) -> jax.Array:
        output_bias = str(path[-1]).endswith("'bias']") and x.shape[-1] == 1
        return jnp.full_like(x, value) if output_bias else jnp.zeros_like(x)

    return jax.tree_util.tree_map_with_path(leaf, params)


def _hand_rollout(algo: Any, values: float) -> Transition:
    """T = 3 steps, E = 1 environment, N = 2 agents. Agent 1 dies on step 0 and is dead on
    step 1; the episode is truncated (a time-out) at step 1; step 2 starts a new episode with
    both alive and the rollout ends mid-episode."""
    env = algo.env
    t, e, n = 3, 1, 2
    obs_dim = env.observation_spec(env.default_params()).shape[0]
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(t, e, n, obs_dim)), jnp.float32)
    alive = jnp.array([[[True, True]], [[True, False]], [[True, True]]])
    final_alive = jnp.array([[[True, False]], [[True, False]], [[True, True]]])
    rewards = jnp.array([[[1.0, 2.0]], [[3.0, 4.0]], [[5.0, 6.0]]])
    masks = jnp.ones((t, e, n, env.n_cues), bool)
    gs_dim = env.global_state(env.reset(KEY, env.default_params())[0], env.default_params())
    gs = jnp.asarray(rng.normal(size=(t, e, n, gs_dim.shape[-1])), jnp.float32)
    return Transition(
        obs=obs,
        action_mask=masks,
        alive=alive,
        actions=jnp.zeros((t, e, n), jnp.int32),
        rewards=rewards,
        terminated=jnp.zeros((t, e), bool),
        truncated=jnp.array([[False], [True], [False]]),
        final_obs=obs + 1.0,
        final_alive=final_alive,
        final_action_mask=masks,
        extras=PPOExtras(log_prob=jnp.zeros((t, e, n)), value=jnp.full((t, e, n), values)),
        global_state=gs,
        final_global_state=gs + 1.0,
    )


def test_advantages_and_targets_by_hand() -> None:
    gamma, lam, c = 0.9, 0.8, 0.5
    algo = _algo(
        "ippo", gamma=gamma, gae_lambda=lam, normalize_values=False, normalize_advantages=False
    )
    state = algo.init(KEY, algo.env.default_params())
    state = dataclasses.replace(state, critic=_constant_critic(state.critic, c))
    norm, batch = algo.prepare(state, _hand_rollout(algo, c), ())
    adv = np.asarray(batch.advantages).reshape(3, 2)  # flattened (T·E, N)
    # agent 0: every step bootstraps V = c (the time-out at step 1 from final_obs, the last step
    # from the rollout's end); the episode boundary after step 1 cuts the trace
    d = [1.0 + gamma * c - c, 3.0 + gamma * c - c, 5.0 + gamma * c - c]
    a0 = [d[0] + gamma * lam * d[1], d[1], d[2]]
    # agent 1 dies on step 0: terminated there (no bootstrap, no trace into step 1)
    a1_0 = 2.0 - c
    a1_2 = 6.0 + gamma * c - c
    np.testing.assert_allclose(adv[:, 0], a0, rtol=1e-6)
    np.testing.assert_allclose(adv[[0, 2], 1], [a1_0, a1_2], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(batch.targets), np.asarray(batch.advantages) + c)
    np.testing.assert_array_equal(np.asarray(batch.old_values), c)
    assert float(norm.count) == 0.0  # no value normalisation: statistics untouched


def test_value_and_advantage_normalisation_over_alive_agents() -> None:
    c = 0.5
    algo = _algo("ippo", gamma=0.9, gae_lambda=0.8)
    state = algo.init(KEY, algo.env.default_params())
    state = dataclasses.replace(state, critic=_constant_critic(state.critic, c))
    rollout = _hand_rollout(algo, c)
    plain = _algo("ippo", gamma=0.9, gae_lambda=0.8, normalize_values=False)
    plain_state = dataclasses.replace(
        plain.init(KEY, plain.env.default_params()), critic=state.critic
    )
    _, reference = plain.prepare(plain_state, rollout, ())  # denormalize(c) = c at first
    norm, batch = algo.prepare(state, rollout, ())
    alive = np.asarray(rollout.alive).reshape(3, 2)
    returns = np.asarray(reference.targets)[alive]
    # the statistics saw the five alive returns only
    assert float(norm.count) == 5.0
    assert float(norm.mean) == pytest.approx(returns.mean(), rel=1e-5)
    assert float(norm.var) == pytest.approx(returns.var(), rel=1e-4)
    np.testing.assert_allclose(
        np.asarray(batch.targets)[alive],
        (returns - returns.mean()) / np.sqrt(returns.var() + 1e-8),
        rtol=1e-4,
        atol=1e-5,
    )
    # the regression's old values stay in the critic's own scale (the recorded outputs)
    np.testing.assert_array_equal(np.asarray(batch.old_values), c)
    adv = np.asarray(batch.advantages)[alive]
    assert abs(adv.mean()) < 1e-6 and adv.std() == pytest.approx(1.0, rel=1e-4)
    # the dead agent's entry is left out of the statistics (it is not at mean 0 / std 1 with them)
    raw = np.asarray(reference.advantages)
    np.testing.assert_allclose(
        np.asarray(batch.advantages),
        (raw - raw[alive].mean()) / (raw[alive].std() + 1e-8),
        rtol=1e-4,
    )


def test_mappo_critic_reads_the_death_masked_global_state() -> None:
    algo = _algo("mappo", normalize_values=False)
    state = algo.init(KEY, algo.env.default_params())
    rollout = _hand_rollout(algo, 0.0)
    _, batch = algo.prepare(state, rollout, ())
    gs = np.asarray(rollout.global_state).reshape(3, 2, -1)
    alive = np.asarray(rollout.alive).reshape(3, 2)
    want = np.where(alive[..., None], gs, 0.0)
    np.testing.assert_array_equal(np.asarray(batch.critic_input), want)
    # and the bootstrap reads the death-masked final global state: a death-masked row gives
    # the critic's value of zeros (with the agent id) — here agent 1's row after it died
    unmasked = _algo("mappo", normalize_values=False, death_masking=False)
    _, raw = unmasked.prepare(dataclasses.replace(state), rollout, ())
    np.testing.assert_array_equal(np.asarray(raw.critic_input), gs)
    ippo = _algo("ippo", normalize_values=False)
    _, local = ippo.prepare(ippo.init(KEY, ippo.env.default_params()), rollout, ())
    obs = np.asarray(rollout.obs).reshape(3, 2, -1)
    np.testing.assert_array_equal(
        np.asarray(local.critic_input), np.where(alive[..., None], obs, 0)
    )


# -- the first update: ratio 1 -------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "env_id", "policy"),
    [
        ("ippo", "hidden-offset-v0", "mlp"),
        ("mappo", "hidden-offset-v0", "gru"),
        ("mappo", "point-goal-v0", "mlp"),
        ("ippo", "posthumous-v0", "gru"),
    ],
)
def test_first_minibatch_reproduces_the_acting_policy(name: str, env_id: str, policy: str) -> None:
    # rollout length 12 spans several episodes of every task, so the GRU's resets matter
    algo = _algo(name, env_id, policy=policy, rollout_length=12)
    params = algo.env.default_params()
    state = algo.init(KEY, params)
    # weights × 5: a policy far from uniform (the 0.01 head gain makes the first one nearly
    # uniform, which would hide a wrong log-probability)
    state = dataclasses.replace(state, actor=jax.tree_util.tree_map(lambda x: 5 * x, state.actor))
    carry0 = state.loop.carry
    _, rollout = algo.collector.collect(
        state.loop, algo.sampler(state.actor, state.critic), params, 12
    )
    assert bool(jnp.any(rollout.done))
    assert algo.memory_bytes() == tree_nbytes(rollout)  # the memory guard's figure
    _, batch = algo.prepare(state, rollout, carry0)
    both = {"actor": state.actor, "critic": state.critic}
    _, (policy_loss, value_loss, _, kl, clip_fraction) = jax.jit(algo.loss)(both, batch)
    # the same parameters: every ratio is 1, the surrogate is −mean(normalised A) = 0
    assert float(kl) < 1e-7 and float(clip_fraction) == 0.0
    assert abs(float(policy_loss)) < 1e-5
    # the value loss is the Huber loss of target − old value over alive agent-steps
    err = np.asarray(batch.targets - batch.old_values)
    huber = np.where(np.abs(err) <= 10.0, 0.5 * err**2, 10.0 * (np.abs(err) - 5.0))
    alive = np.asarray(batch.alive)
    assert float(value_loss) == pytest.approx(float(huber[alive].mean()), rel=1e-4)
    if policy == "gru":
        # negative control: ignoring where episodes start breaks the reproduction
        broken = dataclasses.replace(batch, resets=jnp.zeros_like(batch.resets))
        _, (_, _, _, kl_broken, _) = jax.jit(algo.loss)(both, broken)
        assert float(kl_broken) > 1e-5  # the correct replay gives < 1e-7 (0.0 measured)
    if env_id == "point-goal-v0":
        assert bool(jnp.all(jnp.abs(rollout.actions) <= 1.0))


# -- networks ------------------------------------------------------------------------------------
def test_shared_and_per_agent_parameters() -> None:
    obs = jnp.ones((2, 4))  # the same observation for both agents
    per_agent = _algo("ippo", share_parameters=False)
    state = per_agent.init(KEY, per_agent.env.default_params())
    for leaf in jax.tree_util.tree_leaves((state.actor, state.critic)):
        assert leaf.shape[0] == 2
    logits = per_agent.actor.apply(state.actor, obs)
    assert not np.allclose(np.asarray(logits[0]), np.asarray(logits[1]))
    shared = _algo("ippo", share_parameters=True, agent_ids=False)
    s = shared.init(KEY, shared.env.default_params())
    logits = shared.actor.apply(s.actor, obs)
    np.testing.assert_array_equal(np.asarray(logits[0]), np.asarray(logits[1]))
    with_ids = _algo("ippo", share_parameters=True, agent_ids=True)
    s = with_ids.init(KEY, with_ids.env.default_params())
    assert with_ids.actor.input_dim == 4 + 2
    logits = with_ids.actor.apply(s.actor, obs)
    assert not np.allclose(np.asarray(logits[0]), np.asarray(logits[1]))


def test_orthogonal_initialisation_with_small_policy_head() -> None:
    algo = _algo("ippo", hidden_sizes=(16, 16))
    state = algo.init(KEY, algo.env.default_params())
    kernels = [
        np.asarray(x)
        for path, x in jax.tree_util.tree_leaves_with_path(state.actor)
        if str(path[-1]).endswith("'kernel']")
    ]
    hidden, final = kernels[1], kernels[-1]  # (16, 16) hidden, (16, 3) head
    np.testing.assert_allclose(np.linalg.svd(hidden, compute_uv=False), np.sqrt(2.0), rtol=1e-5)
    np.testing.assert_allclose(np.linalg.svd(final, compute_uv=False), 0.01, rtol=1e-4)
    for path, x in jax.tree_util.tree_leaves_with_path(state.actor):
        if str(path[-1]).endswith("'bias']"):
            np.testing.assert_array_equal(np.asarray(x), 0.0)


def test_linear_learning_rate_decay_stops_at_the_planned_update() -> None:
    algo = _algo("ippo", lr_schedule="linear", total_updates=2, num_epochs=1)
    state = algo.init(KEY, algo.env.default_params())
    update = jax.jit(algo.update)
    before = state.actor
    for _ in range(2):
        state, _ = update(state)
    moved = jax.tree_util.tree_leaves(
        jax.tree_util.tree_map(lambda a, b: jnp.any(a != b), before, state.actor)
    )
    assert any(bool(m) for m in moved)
    after_two = state.actor
    state, _ = update(state)  # learning rate 0 from the planned end on
    for a, b in zip(
        jax.tree_util.tree_leaves(after_two), jax.tree_util.tree_leaves(state.actor), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


# -- the protocol with a GRU policy --------------------------------------------------------------
def test_gru_policy_passes_check_algorithm() -> None:
    algo = _algo("mappo", policy="gru")
    assert algo.init_carry().shape == (2, 8)
    report = check_algorithm(algo, updates=4, requirements=False)
    assert report is not None


# -- MAPPO's centralised critic on hidden-offset-v0 ----------------------------------------------
# Pre-registered: paired seeds (the same key gives both learners the same environment draws),
# the same config, the stochastic policies' objective (mean share of right actions) after the
# budget; MAPPO − IPPO must have a 95 % bootstrap interval above zero.
COMPARISON: dict[str, Any] = {"num_envs": 8, "rollout_length": 8}  # default networks
COMPARISON_UPDATES = 40
COMPARISON_SEEDS = 8


def _objective(name: str) -> np.ndarray:
    env, params = make("hidden-offset-v0")
    algo = make_algorithm(name, env, COMPARISON)
    keys = jax.random.split(jax.random.PRNGKey(0), COMPARISON_SEEDS)
    states, _ = jax.jit(jax.vmap(lambda k: algo.run(algo.init(k, params), COMPARISON_UPDATES)))(
        keys
    )
    eval_keys = jax.random.split(jax.random.PRNGKey(999), 64)

    def score(state: Any) -> jax.Array:
        result = evaluate(env, params, algo.policy(state, False), eval_keys, algo.init_carry())
        return jnp.mean(result.info.objective)

    return np.asarray(jax.jit(jax.vmap(score))(states))


def test_mappo_beats_ippo_where_only_the_global_state_shows_the_offset() -> None:
    mappo, ippo = _objective("mappo"), _objective("ippo")
    diff = paired_difference(mappo, ippo, seed=0)
    print(f"hidden-offset: MAPPO {mappo.mean():.3f}, IPPO {ippo.mean():.3f}, {diff}")
    assert diff.low > 0.0, (mappo, ippo, diff)


# -- the command line ----------------------------------------------------------------------------
def test_train_eval_render_through_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from spacemarl.cli.main import main
    from spacemarl.storage import read_json

    args = ["train", "--algo", "mappo", "--env", "hidden-offset-v0", "--policy", "gru"]
    args += ["--num-envs", "2", "--rollout-length", "4", "--hidden-sizes", "8", "--gru-size", "4"]
    args += ["--critic-hidden-sizes", "8", "--seeds", "2", "--updates", "4", "--chunk", "2"]
    args += ["--eval-episodes", "2", "--no-progress", "--out", str(tmp_path)]
    assert main(args) == 0
    (run_dir,) = tmp_path.iterdir()
    evaluation = read_json(run_dir / "evaluation.json")
    assert evaluation["policy"] == "mappo" and len(evaluation["greedy"]["return"]) == 2
    capsys.readouterr()
    assert main(["eval", str(run_dir)]) == 0
    assert "mappo (mappo on hidden-offset-v0" in capsys.readouterr().out
    gif = tmp_path / "mappo.gif"
    assert main(["render", str(run_dir), "--out", str(gif)]) == 0
    assert gif.stat().st_size > 0

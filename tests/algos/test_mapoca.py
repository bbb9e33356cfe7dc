"""MA-POCA: the credit rule on hand-worked sequences and against a plain-NumPy per-agent
reference, the critic's two uses (masks, permutation invariance, the agent count), the loss
terms, configs, and the command line."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos import make_algorithm
from spacemarl.algos.common.critics import AttentionCritic
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.algos.mapoca import (
    MAPOCA,
    MAPOCAConfig,
    group_lambda_returns,
    team_rewards,
)
from spacemarl.analysis.stats import paired_difference
from spacemarl.cli.main import main
from spacemarl.core import make
from spacemarl.pipeline import load_policies

KEY = jax.random.PRNGKey(0)
GAMMA, LAM = 0.9, 0.5


def _returns(
    rewards: object,
    values: object,
    next_values: object,
    terminated: object,
    truncated: object,
    final_alive: object,
) -> np.ndarray:
    return np.asarray(
        group_lambda_returns(
            jnp.asarray(rewards, jnp.float32),
            jnp.asarray(values, jnp.float32),
            jnp.asarray(next_values, jnp.float32),
            jnp.asarray(terminated),
            jnp.asarray(truncated),
            jnp.asarray(final_alive),
            GAMMA,
            LAM,
        )
    )


# -- rewards ------------------------------------------------------------------------------------


def test_team_rewards_by_hand() -> None:
    rewards = jnp.array([[1.0, 2.0, 3.0], [4.0, 0.0, -1.0]])
    alive = jnp.array([[True, True, False], [True, True, True]])
    # own + alive team-mates': 1 + 2 (agent 2 did not act) and 4 + 0 − 1
    np.testing.assert_allclose(team_rewards(rewards, alive, "sum"), [[3, 3, 3], [3, 3, 3]])
    np.testing.assert_allclose(team_rewards(rewards, alive, "mean"), [[1.5] * 3, [1.0] * 3])
    np.testing.assert_array_equal(team_rewards(rewards, alive, "own"), rewards)
    with pytest.raises(ValueError, match="team_rewards: mode = 'all'"):
        team_rewards(rewards, alive, "all")


# -- the λ-return rule, by hand -----------------------------------------------------------------

# one environment, two agents, three steps; group values V(obs_t) and V(final_obs_t), with
# V(final_obs_t) = V(obs_{t+1}) while the episode goes on
VALUES = [0.2, 0.4, 0.6]
NEXT = [0.4, 0.6, 5.0]
PAID_AT_END = [[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]


def test_agent_that_dies_mid_episode_bootstraps_from_the_survivors_value() -> None:
    # agent 1 leaves after step 0; the episode terminates after step 2
    final_alive = [[True, False], [True, False], [True, False]]
    got = _returns(PAID_AT_END, VALUES, NEXT, [0, 0, 1], [0, 0, 0], final_alive)
    # agent 0: R2 = 1 (terminated: no bootstrap); R1 = 0.9 (0.5·0.6 + 0.5·1) = 0.72;
    #          R0 = 0.9 (0.5·0.4 + 0.5·0.72) = 0.504
    np.testing.assert_allclose(got[:, 0], [0.504, 0.72, 1.0], rtol=1e-6)
    # agent 1: its part ends at step 0 with the full bootstrap r0 + γ V(final_obs_0) = 0.9·0.4
    np.testing.assert_allclose(got[0, 1], 0.36, rtol=1e-6)


def test_time_out_bootstraps_and_termination_does_not() -> None:
    alive = [[True, True]] * 3
    timeout = _returns(PAID_AT_END, VALUES, NEXT, [0, 0, 0], [0, 0, 1], alive)
    # R2 = 1 + 0.9·5 = 5.5; R1 = 0.9 (0.3 + 2.75) = 2.745; R0 = 0.9 (0.2 + 1.3725) = 1.41525
    np.testing.assert_allclose(timeout[:, 0], [1.41525, 2.745, 5.5], rtol=1e-6)
    np.testing.assert_allclose(timeout[:, 1], timeout[:, 0])
    terminal = _returns(PAID_AT_END, VALUES, NEXT, [0, 0, 1], [0, 0, 0], alive)
    np.testing.assert_allclose(terminal[:, 0], [0.504, 0.72, 1.0], rtol=1e-6)


def test_whole_group_done_zeroes_the_bootstrap_and_episodes_do_not_mix() -> None:
    # step 1: both agents leave (nobody alive) without a termination: nothing to bootstrap
    rewards = [[0.0, 0.0], [2.0, 2.0], [3.0, 3.0]]
    gone = [[True, True], [False, False], [True, True]]
    got = _returns(rewards, VALUES, NEXT, [0, 0, 0], [0, 1, 0], gone)
    # R1 = 2 (empty group, even at a time-out); R0 = 0.9 (0.5·0.4 + 0.5·2) = 1.08;
    # step 2 starts a new episode: R2 = 3 + 0.9·5 = 7.5 (the rollout's end bootstraps)
    np.testing.assert_allclose(got[:, 0], [1.08, 2.0, 7.5], rtol=1e-6)
    np.testing.assert_allclose(got[:, 1], got[:, 0])


def _reference_returns(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    alive: np.ndarray,
    final_alive: np.ndarray,
) -> np.ndarray:
    """Plain NumPy, ML-Agents' way: each agent's trajectory is cut where it leaves or the
    episode ends, and ``lambda_return`` runs over each piece with its own last value."""
    steps, envs, agents = rewards.shape
    out = np.full(rewards.shape, np.nan)
    for e in range(envs):
        for j in range(agents):
            t = 0
            while t < steps:
                if not alive[t, e, j]:
                    t += 1
                    continue
                start = t
                while not (
                    terminated[t, e]
                    or truncated[t, e]
                    or not final_alive[t, e, j]
                    or t == steps - 1
                ):
                    t += 1
                end = t  # inclusive
                group_done = terminated[end, e] or not final_alive[end, e].any()
                last = 0.0 if group_done else next_values[end, e]
                r = rewards[start : end + 1, e, j]
                v = values[start : end + 1, e]
                ret = np.zeros_like(r)
                ret[-1] = r[-1] + GAMMA * last
                for k in range(len(r) - 2, -1, -1):
                    ret[k] = r[k] + GAMMA * ((1 - LAM) * v[k + 1] + LAM * ret[k + 1])
                out[start : end + 1, e, j] = ret
                t = end + 1
    return out


def test_returns_match_a_per_agent_numpy_reference_on_random_episodes() -> None:
    rng = np.random.default_rng(7)
    steps, envs, agents = 12, 5, 3
    alive = np.zeros((steps, envs, agents), bool)
    final_alive = np.zeros_like(alive)
    terminated = np.zeros((steps, envs), bool)
    truncated = np.zeros((steps, envs), bool)
    values = rng.normal(size=(steps, envs)).astype(np.float32)
    next_values = np.zeros_like(values)
    for e in range(envs):
        now = np.ones(agents, bool)
        for t in range(steps):
            alive[t, e] = now
            after = now & (rng.random(agents) > 0.25)  # agents leave at random
            final_alive[t, e] = after
            terminated[t, e] = rng.random() < 0.1
            truncated[t, e] = (not terminated[t, e]) and rng.random() < 0.1
            done = terminated[t, e] or truncated[t, e]
            if not done and t + 1 < steps:
                next_values[t, e] = values[t + 1, e]  # V(final_obs_t) = V(obs_{t+1})
            else:
                next_values[t, e] = rng.normal()  # the ending episode's own last state
            now = np.ones(agents, bool) if done else after
    rewards = rng.normal(size=(steps, envs, agents)).astype(np.float32)
    got = _returns(rewards, values, next_values, terminated, truncated, final_alive)
    want = _reference_returns(
        rewards, values, next_values, terminated, truncated, alive, final_alive
    )
    np.testing.assert_allclose(got[alive], want[alive], rtol=1e-5, atol=1e-5)
    assert alive.sum() > 60 and (alive & ~final_alive).sum() > 10  # the cases occur


# -- the critic ---------------------------------------------------------------------------------


def _critic_inputs(n: int = 4, d_obs: int = 3, n_actions: int = 2) -> tuple[jax.Array, ...]:
    obs = jax.random.normal(jax.random.PRNGKey(1), (n, d_obs))
    actions = jax.random.randint(jax.random.PRNGKey(2), (n,), 0, n_actions)
    alive = jnp.array([True, True, False, True])
    return obs, actions, alive


def _algo(env_id: str = "posthumous-v0", preset: str = "team", **config: object) -> MAPOCA:
    env, _ = make(env_id, preset)
    small = {
        "num_envs": 2,
        "rollout_length": 4,
        "num_minibatches": 2,
        "hidden_sizes": (8,),
        "critic_embed_dim": 8,
        "critic_heads": 2,
        "critic_hidden_sizes": (8,),
    }
    algo = make_algorithm("mapoca", env, {**small, **config})
    assert isinstance(algo, MAPOCA)
    return algo


def test_baselines_are_the_critic_on_own_obs_and_the_others_obs_actions() -> None:
    algo = _algo()
    critic = algo.init(KEY, make("posthumous-v0", "team")[1]).params["critic"]
    obs = jax.random.normal(jax.random.PRNGKey(1), (4, algo.obs_dim))
    actions = jnp.array([1, 0, 1, 1])
    alive = jnp.array([True, True, False, True])
    baselines = np.asarray(algo.baselines(critic, obs, actions, alive))
    obs_act = algo.obs_actions(obs, actions)
    for j in range(4):
        others = jnp.array([k for k in range(4) if k != j])
        direct = algo.critic.apply(
            critic, obs[j : j + 1], alive[j : j + 1], obs_act[others], alive[others]
        )
        np.testing.assert_allclose(baselines[j], np.asarray(direct), rtol=1e-5, atol=1e-6)
    value = float(algo.values(critic, obs, alive))
    # one pass of the critic gives the same value and baselines as the separate calls
    joint_value, joint_baselines = algo.value_and_baselines(critic, obs, actions, alive)
    np.testing.assert_allclose(float(joint_value), value, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(joint_baselines)[alive], baselines[alive], rtol=1e-5)
    # a dead agent's observation and action change nothing, even NaN
    dead = obs.at[2].set(jnp.nan)
    assert float(algo.values(critic, dead, alive)) == value
    dead_baselines = np.asarray(algo.baselines(critic, dead, actions.at[2].set(0), alive))
    np.testing.assert_array_equal(dead_baselines[alive], baselines[alive])
    # agent 0's own action is left out of its baseline, but enters every other alive agent's
    moved = np.asarray(algo.baselines(critic, obs, actions.at[0].set(0), alive))
    assert moved[0] == baselines[0]
    assert np.all(moved[[1, 3]] != baselines[[1, 3]])
    # the value sees every alive agent's observation: moving one moves it
    assert float(algo.values(critic, obs.at[1].add(1.0), alive)) != value


def test_value_and_baselines_are_permutation_invariant() -> None:
    algo = _algo()
    critic = algo.init(KEY, make("posthumous-v0", "team")[1]).params["critic"]
    obs = jax.random.normal(jax.random.PRNGKey(3), (4, algo.obs_dim))
    actions = jnp.array([0, 1, 1, 0])
    alive = jnp.array([True, False, True, True])
    perm = jnp.array([3, 1, 0, 2])
    value = float(algo.values(critic, obs, alive))
    np.testing.assert_allclose(float(algo.values(critic, obs[perm], alive[perm])), value, rtol=1e-5)
    baselines = np.asarray(algo.baselines(critic, obs, actions, alive))
    permuted = np.asarray(algo.baselines(critic, obs[perm], actions[perm], alive[perm]))
    np.testing.assert_allclose(permuted, baselines[np.asarray(perm)], rtol=1e-5, atol=1e-6)


def test_agent_count_input_tells_team_sizes_apart() -> None:
    # identical agents: the masked mean of the attention output is the same for 2 or 4 alive,
    # so only the count input can tell the two teams apart
    obs = jnp.ones((4, 3))
    two, four = jnp.array([True, True, False, False]), jnp.ones(4, bool)
    for max_agents, differ in ((0, False), (4, True)):
        critic = AttentionCritic(embed_dim=8, num_heads=2, hidden_sizes=(8,), max_agents=max_agents)
        params = critic.init(KEY, obs, four)
        v2 = float(np.asarray(critic.apply(params, obs, two)))
        v4 = float(np.asarray(critic.apply(params, obs, four)))
        assert (abs(v2 - v4) > 1e-6) == differ, (max_agents, v2, v4)


# -- configs and losses -------------------------------------------------------------------------


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"num_minibatches = 3 must divide the buffer"):
        MAPOCAConfig(num_envs=2, rollout_length=4, num_minibatches=3)
    with pytest.raises(ValueError, match=r"final_clip_eps = 0.5 must not exceed clip_eps"):
        MAPOCAConfig(final_clip_eps=0.5)
    with pytest.raises(ValueError, match=r"critic_heads = 3 must divide critic_embed_dim = 8"):
        MAPOCAConfig(critic_embed_dim=8, critic_heads=3)
    with pytest.raises(ValueError, match=r"MAPOCAConfig.team_reward"):
        MAPOCAConfig(team_reward="group")


def test_coefficients_decay_linearly_to_the_floors() -> None:
    algo = _algo(decay_updates=10)
    cfg = algo.config
    for step, frac in ((0, 0.0), (5, 0.5), (10, 1.0), (20, 1.0)):
        lr, eps, beta = (float(x) for x in algo.coefficients(jnp.int32(step)))
        np.testing.assert_allclose(
            lr, cfg.learning_rate + frac * (1e-10 - cfg.learning_rate), atol=1e-9
        )
        np.testing.assert_allclose(eps, 0.2 + frac * (0.1 - 0.2), rtol=1e-6)
        np.testing.assert_allclose(beta, 5e-3 + frac * (1e-5 - 5e-3), rtol=1e-5)
    constant = _algo(schedule="constant")
    assert [float(x) for x in constant.coefficients(jnp.int32(50))] == pytest.approx(
        [3e-4, 0.2, 5e-3]
    )


def test_loss_at_the_rollout_parameters_is_the_hand_combination() -> None:
    # at the parameters that collected the rollout: ratio 1, V = V_old, b = b_old, so
    # L_π = −mean(A), L_V = mean((R − V)²), L_b = mean((R − b)²) over alive agent-steps
    algo = _algo()
    state = algo.init(KEY, make("posthumous-v0", "team")[1])
    _, rollout = algo.collector.collect(
        state.loop, algo.sampler(state.params["actor"]), state.env_params, 4
    )
    batch = algo.prepare(state.params, rollout)
    total, (policy, value, baseline, entropy, kl, clipped) = algo.loss(
        state.params, batch, jnp.float32(0.2), jnp.float32(0.01)
    )
    w = np.asarray(batch.alive, np.float64)
    adv, ret = np.asarray(batch.advantages), np.asarray(batch.returns)
    v = np.broadcast_to(np.asarray(batch.old_value)[:, None], ret.shape)
    b = np.asarray(batch.old_baseline)
    np.testing.assert_allclose(float(policy), -np.sum(adv * w) / w.sum(), atol=1e-6)
    np.testing.assert_allclose(float(value), np.sum((ret - v) ** 2 * w) / w.sum(), rtol=1e-5)
    np.testing.assert_allclose(float(baseline), np.sum((ret - b) ** 2 * w) / w.sum(), rtol=1e-5)
    want = float(policy) + 0.5 * (float(value) + 0.5 * float(baseline)) - 0.01 * float(entropy)
    np.testing.assert_allclose(float(total), want, rtol=1e-6)
    assert float(kl) == pytest.approx(0.0, abs=1e-7) and float(clipped) == 0.0
    # normalised advantages over the alive agents: mean 0, std 1
    np.testing.assert_allclose(np.sum(adv * w) / w.sum(), 0.0, atol=1e-5)
    np.testing.assert_allclose(np.sqrt(np.sum(adv**2 * w) / w.sum()), 1.0, rtol=1e-4)
    # the pioneers (agents 0, 1) leave after the first step: they act on every first step only
    first = np.asarray(rollout.obs[..., 0, 0] == 1.0).reshape(-1)  # step one-hot at 0
    np.testing.assert_array_equal(np.asarray(batch.alive[:, :2]), np.stack([first, first], 1))


def test_continuous_actions_sample_in_the_box_with_exact_log_probs() -> None:
    algo = _algo("point-goal-v0", "team")
    state = algo.init(KEY, make("point-goal-v0", "team")[1])
    _, rollout = algo.collector.collect(
        state.loop, algo.sampler(state.params["actor"]), state.env_params, 4
    )
    log_prob, raw = rollout.extras
    assert rollout.actions.shape == (4, 2, 3, 2) and raw.shape == rollout.actions.shape
    assert np.all(np.abs(np.asarray(rollout.actions)) <= 1.0)
    dist = algo._distribution(state.params["actor"], rollout.obs, rollout.action_mask)
    np.testing.assert_allclose(np.asarray(dist.squash(raw)), np.asarray(rollout.actions))
    np.testing.assert_allclose(
        np.asarray(dist.log_prob_pre_squash(raw)), np.asarray(log_prob), rtol=1e-6
    )
    greedy = algo.policy(state, True)
    a1, _ = greedy(rollout.obs[0, 0], jax.random.PRNGKey(1), rollout.action_mask[0, 0], ())
    a2, _ = greedy(rollout.obs[0, 0], jax.random.PRNGKey(2), rollout.action_mask[0, 0], ())
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))


# -- the command line ---------------------------------------------------------------------------


def test_train_resume_eval_render_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [
        "train",
        *("--algo", "mapoca", "--env", "posthumous-v0", "--preset", "team"),
        *("--num-envs", "2", "--rollout-length", "4", "--num-minibatches", "2"),
        *("--hidden-sizes", "8", "--critic-embed-dim", "8", "--critic-heads", "2"),
        *("--critic-hidden-sizes", "8", "--seeds", "2", "--updates", "4", "--chunk", "2"),
        *("--eval-episodes", "2", "--no-progress"),
    ]
    assert main([*args, "--out", str(tmp_path / "split"), "--max-chunks", "1"]) == 0
    (run_dir,) = (tmp_path / "split").iterdir()
    assert "stopped after 2 of 4 updates" in capsys.readouterr().out
    assert main(["train", "--resume", str(run_dir), "--no-progress"]) == 0
    assert main([*args, "--out", str(tmp_path / "whole")]) == 0
    (whole,) = (tmp_path / "whole").iterdir()
    split_policy = load_policies(run_dir / "policies" / "mapoca.json").policies
    whole_policy = load_policies(whole / "policies" / "mapoca.json").policies
    for a, b in zip(
        jax.tree_util.tree_leaves(split_policy),
        jax.tree_util.tree_leaves(whole_policy),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    capsys.readouterr()
    assert main(["eval", str(run_dir)]) == 0
    assert "mapoca (mapoca on posthumous" in capsys.readouterr().out
    gif = tmp_path / "mapoca.gif"
    assert main(["render", str(run_dir), "--out", str(gif)]) == 0
    with Image.open(gif) as image:
        assert image.n_frames == 4 + 1  # the reset and the team preset's four steps


# -- the headline: posthumous credit ------------------------------------------------------------

# Fixed before either learner ran on the task. posthumous-v0 "team": 4 agents, the 2 pioneers
# decide on the first step and are removed; the survivors are paid the mean decision (payoffs
# 0 and 1) at the end. Both learners get the same sizes, updates and paired seeds, everything
# else their own defaults (MA-POCA's schedules decay over the run, as ML-Agents' over
# max_steps). The score is the team reward the pioneers' decisions earn (info.paid: 1 when both
# choose the better decision, 0.5 expected from pioneers that act at random), under each
# learner's stochastic policy on 64 fixed evaluation episodes. Claims: (1) MA-POCA credits the
# pioneers — its greedy decisions are optimal (paid ≥ 0.99; the next possible value is 0.5) on
# every seed; (2) MA-POCA beats MAPPO, whose dead agents are terminated (no credit reaches a
# pioneer): the paired difference's 95 % bootstrap interval lies above 0.
HEADLINE_SEEDS, HEADLINE_UPDATES = 6, 100
SIZES = {"num_envs": 16, "rollout_length": 8, "num_minibatches": 2, "hidden_sizes": (32,)}


def _train_and_score(name: str, config: dict[str, object]) -> tuple[np.ndarray, np.ndarray]:
    env, params = make("posthumous-v0", "team")
    algo = make_algorithm(name, env, config)
    keys = jax.random.split(jax.random.PRNGKey(2026), HEADLINE_SEEDS)
    states, _ = jax.jit(jax.vmap(lambda k: algo.run(algo.init(k, params), HEADLINE_UPDATES)))(keys)
    eval_keys = jax.random.split(jax.random.PRNGKey(99), 64)

    def paid(state: object, deterministic: bool) -> jax.Array:
        result = evaluate(env, params, algo.policy(state, deterministic), eval_keys)
        return jnp.mean(result.info.paid)

    score = jax.jit(jax.vmap(paid, in_axes=(0, None)), static_argnums=1)
    return np.asarray(score(states, True)), np.asarray(score(states, False))


def test_mapoca_credits_agents_that_died_and_beats_mappo_on_posthumous() -> None:
    poca_greedy, poca = _train_and_score(
        "mapoca",
        {
            **SIZES,
            "critic_embed_dim": 16,
            "critic_hidden_sizes": (32,),
            "decay_updates": HEADLINE_UPDATES,
        },
    )
    _, mappo = _train_and_score("mappo", {**SIZES, "critic_hidden_sizes": (32,)})
    print(f"paid per seed: MA-POCA greedy {poca_greedy.round(3).tolist()}")
    print(f"stochastic: MA-POCA {poca.round(3).tolist()}, MAPPO {mappo.round(3).tolist()}")
    diff = paired_difference(poca, mappo, n_boot=10_000)
    print(f"MA-POCA − MAPPO {diff.mean:.3f} [{diff.low:.3f}, {diff.high:.3f}]")
    assert np.all(poca_greedy >= 0.99), poca_greedy
    assert diff.low > 0.0, diff

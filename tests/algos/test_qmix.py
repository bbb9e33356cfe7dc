"""VDN and QMIX: the mixers (sum, monotonic hyper-network against a NumPy reference), masked
and double-Q bootstrap targets worked by hand, chunked sequence replay, the recurrent replay
reproducing the actor's hidden states, and the two-step game (QMIX optimal, VDN not)."""

from __future__ import annotations

import dataclasses
from typing import Any, cast

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos import algorithm_spec, make_algorithm
from spacemarl.algos.check import check_algorithm
from spacemarl.algos.common.evaluation import evaluate
from spacemarl.algos.common.mixers import QMixer, vdn_mix
from spacemarl.algos.common.recurrent import RecurrentTeamNetwork, episode_starts
from spacemarl.algos.common.replay import (
    replay_add,
    replay_init,
    sequence_sample,
    sequence_starts,
)
from spacemarl.algos.qmix import QMIX, QCarry, QMIXConfig, SequenceStep
from spacemarl.core import make


def build(name: str, env: Any, config: dict[str, Any] | None = None) -> QMIX:
    """``make_algorithm`` typed as the QMIX / VDN learner."""
    algo = make_algorithm(name, env, config)
    assert isinstance(algo, QMIX)
    return algo


# -- mixers ----------------------------------------------------------------------------------------
def test_vdn_is_the_sum() -> None:
    q = jnp.asarray([[1.0, -2.0, 4.5], [0.25, 0.25, 0.5]])
    np.testing.assert_allclose(vdn_mix(q), [3.5, 1.0])
    env, _ = make("corridor-v0", "team")
    algo = build("vdn", env, {"agent_network": "mlp"})
    assert algo.init_params(jax.random.PRNGKey(0))["mixer"] == {}
    np.testing.assert_allclose(algo.mix({}, q[:, :2], jnp.zeros((2, 4))), np.asarray([-1.0, 0.5]))


def numpy_qmix(p: Any, q: np.ndarray, s: np.ndarray, n: int, e: int) -> np.ndarray:
    """Q_tot = ELU(q·|W1(s)| + b1(s))·|W2(s)| + V(s), written out in NumPy."""

    def dense(name: str, x: np.ndarray) -> np.ndarray:
        return x @ np.asarray(p[name]["kernel"]) + np.asarray(p[name]["bias"])

    relu = lambda x: np.maximum(x, 0.0)  # noqa: E731
    w1 = np.abs(dense("hyper_w1_out", relu(dense("hyper_w1", s)))).reshape(-1, n, e)
    b1 = dense("hyper_b1", s)
    pre = np.einsum("bn,bne->be", q, w1) + b1
    hidden = np.where(pre > 0, pre, np.expm1(np.minimum(pre, 0.0)))
    w2 = np.abs(dense("hyper_w2_out", relu(dense("hyper_w2", s))))
    value = dense("state_value_out", relu(dense("state_value", s)))[:, 0]
    return (hidden * w2).sum(-1) + value


def test_qmix_mixer_matches_numpy_and_is_monotone() -> None:
    n, e, state_dim = 3, 8, 5
    mixer = QMixer(n, embed_dim=e, hypernet_hidden=16)
    key_q, key_s = jax.random.split(jax.random.PRNGKey(1))
    q = 3.0 * jax.random.normal(key_q, (64, n))
    s = jax.random.normal(key_s, (64, state_dim))
    for seed in range(4):
        params = mixer.init(jax.random.PRNGKey(seed), q[0], s[0])
        got = cast(jax.Array, mixer.apply(params, q, s))
        want = numpy_qmix(params["params"], np.asarray(q), np.asarray(s), n, e)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
        grads = jax.vmap(jax.grad(lambda qi, si, p=params: mixer.apply(p, qi, si)))(q, s)
        assert grads.shape == (64, n)
        assert float(jnp.min(grads)) >= 0.0
        # monotone: raising any agent's utility never lowers Q_tot
        raised = cast(jax.Array, mixer.apply(params, q + jnp.eye(n)[seed % n], s))
        assert bool(jnp.all(raised >= got - 1e-6))
    with pytest.raises(ValueError, match="QMixer: q"):
        mixer.apply(params, q[:, :2], s)


# -- bootstrap targets -----------------------------------------------------------------------------
def constant_agents(algo: Any, values: list[float]) -> Any:
    """Agent parameters whose Q-values are ``values`` for every input (zero kernels)."""
    params = algo.init_params(jax.random.PRNGKey(0))["agent"]
    zeroed = jax.tree_util.tree_map(jnp.zeros_like, params)
    layers = sorted(zeroed["params"])
    last = layers[-1]
    zeroed["params"][last]["bias"] = jnp.asarray(values, jnp.float32)
    return zeroed


def one_window(**fields: Any) -> SequenceStep:
    """A batch of one window of one step for the two-agent corridor (leaves ``(1, 1, …)``)."""
    base = {
        "obs": jnp.zeros((1, 1, 2, 5)),
        "carry": QCarry(hidden=(), last_action=-jnp.ones((1, 1, 2), jnp.int32)),
        "actions": jnp.asarray([[[0, 1]]], jnp.int32),
        "reward": jnp.asarray([[0.5]]),
        "terminated": jnp.asarray([[False]]),
        "done": jnp.asarray([[False]]),
        "alive": jnp.ones((1, 1, 2), bool),
        "final_alive": jnp.ones((1, 1, 2), bool),
        "final_obs": jnp.zeros((1, 1, 2, 5)),
        "final_action_mask": jnp.asarray([[[[True, False, True], [True, False, True]]]]),
        "team_state": jnp.zeros((1, 1, 4)),
        "final_team_state": jnp.zeros((1, 1, 4)),
    }
    return SequenceStep(**{**base, **fields})


@pytest.mark.parametrize("double_q", [True, False])
def test_vdn_target_masks_the_reached_state_by_hand(double_q: bool) -> None:
    env, _ = make("corridor-v0", "team")
    cfg = {"agent_network": "mlp", "sequence_length": 1, "burn_in": 0, "gamma": 0.5}
    algo = build("vdn", env, {**cfg, "double_q": double_q})
    online = {"agent": constant_agents(algo, [1.0, 5.0, 3.0]), "mixer": {}}
    target = {"agent": constant_agents(algo, [4.0, 9.0, 2.0]), "mixer": {}}
    # Q_tot = Q(a=0) + Q(a=1) = 1 + 5 = 6. Action 1 (value 9 in the target) is forbidden in the
    # reached state. Double Q: online argmax over {0, 2} is 2, the target values it 2 per agent;
    # plain: the target's masked max is 4 per agent. y = 0.5 + 0.5 · (2 + 2) or 0.5 + 0.5 · 8.
    next_value = 2.0 if double_q else 4.0
    loss, (q_tot, y) = algo.td_loss(online, target, one_window())
    assert float(q_tot) == 6.0
    assert float(y) == pytest.approx(0.5 + 0.5 * 2 * next_value)
    assert float(loss) == pytest.approx((6.0 - float(y)) ** 2)
    # a time-out (done, not terminated) bootstraps the same; a termination does not
    _, (_, y_timeout) = algo.td_loss(online, target, one_window(done=jnp.asarray([[True]])))
    assert float(y_timeout) == float(y)
    ended = one_window(done=jnp.asarray([[True]]), terminated=jnp.asarray([[True]]))
    assert float(algo.td_loss(online, target, ended)[1][1]) == 0.5
    # an agent dead in the reached state adds nothing; one dead on acting adds nothing either
    half = one_window(final_alive=jnp.asarray([[[True, False]]]))
    assert float(algo.td_loss(online, target, half)[1][1]) == pytest.approx(0.5 + 0.5 * next_value)
    dead = one_window(alive=jnp.asarray([[[False, True]]]))
    assert float(algo.td_loss(online, target, dead)[1][0]) == 5.0


# -- sequence replay -------------------------------------------------------------------------------
def test_sequence_sampling_returns_consecutive_steps_of_one_environment() -> None:
    buffer = replay_init(jnp.zeros((2,), jnp.int32), capacity=5)  # rows of 2 environments

    def rows(times: range) -> jax.Array:
        return jnp.asarray([[10 * t + env for env in range(2)] for t in times], jnp.int32)

    buffer = replay_add(buffer, rows(range(2)))
    assert int(sequence_starts(buffer, 3)) == 0
    assert int(sequence_starts(buffer, 2)) == 1
    buffer = replay_add(buffer, rows(range(2, 7)))  # wraps: steps 2..6 remain, oldest at row 2
    assert int(buffer.size) == 5 and int(buffer.position) == 2
    assert int(sequence_starts(buffer, 3)) == 3
    windows, where_ = sequence_sample(buffer, jax.random.PRNGKey(0), 300, 3)
    values, where = np.asarray(windows), np.asarray(where_)
    assert values.shape == (300, 3)
    times, envs = values // 10, values % 10
    np.testing.assert_array_equal(np.diff(times, axis=1), np.ones((300, 2)))
    assert (envs == envs[:, :1]).all()
    assert set(times[:, 0].tolist()) == {2, 3, 4}
    assert set(envs[:, 0].tolist()) == {0, 1}
    np.testing.assert_array_equal(where[:, 0] + 2, times[:, 0])
    np.testing.assert_array_equal(where[:, 1], envs[:, 0])
    with pytest.raises(ValueError, match="length = 6"):
        sequence_sample(buffer, jax.random.PRNGKey(0), 4, 6)


def test_replayed_gru_windows_rebuild_the_actors_hidden_states() -> None:
    """With the weights fixed (no gradient step yet), unrolling a stored window from its first
    stored carry, reset at episode starts, gives exactly the carries the actor stored."""
    env, params = make("corridor-v0", "team", max_steps=4)  # episodes end inside windows
    cfg = {
        "num_envs": 3,
        "steps_per_update": 6,
        "learning_starts": 10_000,
        "gru_size": 8,
        "hidden_sizes": (8,),
        "sequence_length": 12,
        "burn_in": 2,
        "total_updates": 4,
    }
    algo = build("qmix", env, cfg)
    agents = algo.agents
    assert isinstance(agents, RecurrentTeamNetwork)
    state, _ = jax.jit(lambda k: algo.run(algo.init(k, params), 4))(jax.random.PRNGKey(0))
    windows, _ = sequence_sample(state.buffer, jax.random.PRNGKey(1), 6, 12)
    w = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), windows)
    assert bool(jnp.any(w.done[:-1]))
    hidden = w.carry.hidden  # (L, B, N, H): the carry each step was acted from
    x = algo._inputs(w.obs, w.carry.last_action)
    resets = episode_starts(w.done)
    h = hidden[0]
    for t in range(11):
        h, _ = agents.apply(state.params["agent"], h, x[t], resets[t])
        expected = jnp.where(w.done[t][..., None, None], 0.0, h)  # the collector's reset
        np.testing.assert_allclose(hidden[t + 1], expected, rtol=1e-5, atol=1e-6)
    # the last action input is the previous step's action, −1 after an episode start
    want = jnp.where(w.done[:-1][..., None], -1, w.actions[:-1])
    np.testing.assert_array_equal(w.carry.last_action[1:], want)


def test_gru_qmix_passes_check_algorithm() -> None:
    env, _ = make("corridor-v0", "team", max_steps=6)
    cfg = {
        "num_envs": 2,
        "steps_per_update": 4,
        "learning_starts": 8,
        "batch_size": 4,
        "gru_size": 8,
        "hidden_sizes": (8,),
        "sequence_length": 4,
        "burn_in": 1,
        "total_updates": 8,
        "share_parameters": False,
    }
    report = check_algorithm(make_algorithm("qmix", env, cfg), updates=8, requirements=False)
    assert "policy round trip" in report.checks


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match="burn_in = 4 must be below sequence_length = 4"):
        QMIXConfig(sequence_length=4, burn_in=4)
    with pytest.raises(ValueError, match="epsilon_end"):
        QMIXConfig(epsilon_start=0.1, epsilon_end=0.5)
    with pytest.raises(ValueError, match="mixer"):
        QMIXConfig(mixer="qtran")


# -- the two-step game -----------------------------------------------------------------------------
def greedy_two_step_returns(name: str) -> np.ndarray:
    """Greedy return per seed after the registered two-step budget (QMIX's known answer)."""
    answer = algorithm_spec("qmix").known_answers[0]
    assert answer.env_id == "two-step-v0"
    env, params = make("two-step-v0")
    algo = make_algorithm(name, env, dict(answer.config))
    keys = jax.random.split(jax.random.PRNGKey(0), answer.seeds)
    states, _ = jax.jit(jax.vmap(lambda k: algo.run(algo.init(k, params), answer.updates)))(keys)
    eval_keys = jax.random.split(jax.random.PRNGKey(9), 4)
    out = []
    for i in range(answer.seeds):
        one = jax.tree_util.tree_map(lambda x, i=i: x[i], states)
        result = evaluate(env, params, algo.policy(one, True), eval_keys, algo.init_carry())
        out.append(float(np.mean(result.returns)))
    return np.asarray(out)


def test_two_step_qmix_reaches_8_and_vdn_settles_for_7() -> None:
    # pre-registered: the optimum is 8 (B, then (B, B)); VDN's additive fit of state 2B under
    # uniform joint actions peaks at 6.5 < 7, so it goes to 2A and scores exactly 7
    np.testing.assert_array_equal(greedy_two_step_returns("qmix"), [8.0, 8.0, 8.0])
    np.testing.assert_array_equal(greedy_two_step_returns("vdn"), [7.0, 7.0, 7.0])


def test_vdn_and_qmix_share_one_learner() -> None:
    env, _ = make("two-step-v0")
    vdn, qmix = make_algorithm("vdn", env), make_algorithm("qmix", env)
    assert type(vdn).__mro__[1] is type(qmix)
    assert vdn.config.mixer == "vdn" and qmix.config.mixer == "qmix"
    fields = {f.name for f in dataclasses.fields(vdn.config)}
    assert fields == {f.name for f in dataclasses.fields(qmix.config)}

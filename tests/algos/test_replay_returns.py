"""Shared learner pieces against hand-worked values and plain-NumPy references: n-step returns,
GAE, replay wrap-around, masked categorical, target updates, team networks, config checks."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.config import validate_config
from spacemarl.algos.common.distributions import (
    MaskedCategorical,
    forbidden_taken,
    masked_argmax,
    masked_max,
)
from spacemarl.algos.common.networks import MLP, ActorCritic
from spacemarl.algos.common.replay import (
    buffer_capacity,
    check_memory,
    memory_bytes,
    replay_add,
    replay_init,
    replay_sample,
)
from spacemarl.algos.common.returns import gae, lambda_returns, nstep_returns
from spacemarl.algos.common.targets import hard_update, soft_update, target_update
from spacemarl.algos.common.team import TeamNetwork
from spacemarl.algos.common.vec_env import EpisodeTracker, episode_metrics
from spacemarl.core.params import param
from spacemarl.core.types import TimeStep


# -- NumPy references ------------------------------------------------------------------------
def ref_nstep(r, nv, term, done, gamma, n):
    """Loop over t: sum up to n rewards, stop at an episode end or the rollout's end."""
    T = len(r)
    out = np.zeros_like(r)
    for t in range(T):
        g, disc = 0.0, 1.0
        for k in range(n):
            i = t + k
            g += disc * r[i]
            disc *= gamma
            if term[i]:
                break
            if done[i] or k == n - 1 or i == T - 1:
                g += disc * nv[i]
                break
        out[t] = g
    return out


def ref_gae(r, v, nv, term, done, gamma, lam):
    T = len(r)
    adv = np.zeros_like(r)
    last = 0.0
    for t in reversed(range(T)):
        delta = r[t] + gamma * (0.0 if term[t] else nv[t]) - v[t]
        last = delta + gamma * lam * (0.0 if done[t] else 1.0) * last
        adv[t] = last
    return adv


def _episode_data(seed: int, T: int = 12):
    rng = np.random.default_rng(seed)
    r = rng.normal(size=T).astype(np.float32)
    v = rng.normal(size=T).astype(np.float32)
    nv = rng.normal(size=T).astype(np.float32)
    term = np.zeros(T, bool)
    trunc = np.zeros(T, bool)
    term[3] = True  # a termination …
    trunc[7] = True  # … and a time-out inside the rollout
    done = trunc | term
    # within an episode the reached observation is the next one acted on: V'_t = V_{t+1}
    for t in range(T - 1):
        if not done[t]:
            v[t + 1] = nv[t]
    return r, v, nv, term, done


def test_returns_by_hand() -> None:
    # γ = 0.5; step 0 continues (so V_1 = V'_0 = 10), step 1 is truncated (bootstrap from
    # V'_1 = 20, not from the next episode's V_2), step 2 terminates (no bootstrap).
    r = jnp.array([1.0, 2.0, 3.0])
    v = jnp.array([0.0, 10.0, 0.0])
    nv = jnp.array([10.0, 20.0, 30.0])
    term = jnp.array([False, False, True])
    done = jnp.array([False, True, True])
    # 1-step: [1 + .5·10, 2 + .5·20, 3] ; 3-step: [1 + .5·2 + .25·20, 12, 3]
    np.testing.assert_allclose(nstep_returns(r, nv, term, done, 0.5, 1), [6.0, 12.0, 3.0])
    np.testing.assert_allclose(nstep_returns(r, nv, term, done, 0.5, 3), [7.0, 12.0, 3.0])
    adv, ret = gae(r, v, nv, term, done, 0.5, 1.0)
    np.testing.assert_allclose(ret, [7.0, 12.0, 3.0])
    np.testing.assert_allclose(adv, [7.0, 2.0, 3.0])
    # λ = 0: one-step TD advantages r + γ(1 − term)V' − V
    adv0, _ = gae(r, v, nv, term, done, 0.5, 0.0)
    np.testing.assert_allclose(adv0, [6.0, 2.0, 3.0])


@pytest.mark.parametrize("n", [1, 2, 3, 5, 12])
@pytest.mark.parametrize("seed", [0, 1])
def test_nstep_matches_numpy_loop(n: int, seed: int) -> None:
    r, _, nv, term, done = _episode_data(seed)
    got = nstep_returns(jnp.asarray(r), jnp.asarray(nv), term, done, 0.9, n)
    np.testing.assert_allclose(np.asarray(got), ref_nstep(r, nv, term, done, 0.9, n), rtol=1e-5)


@pytest.mark.parametrize("lam", [0.0, 0.5, 0.95, 1.0])
def test_gae_matches_numpy_loop_and_lambda_one_is_nstep(lam: float) -> None:
    r, v, nv, term, done = _episode_data(2)
    adv, ret = gae(jnp.asarray(r), jnp.asarray(v), jnp.asarray(nv), term, done, 0.9, lam)
    want = ref_gae(r, v, nv, term, done, 0.9, lam)
    np.testing.assert_allclose(np.asarray(adv), want, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(ret), want + v, rtol=1e-5, atol=1e-6)
    lr = lambda_returns(jnp.asarray(r), jnp.asarray(v), jnp.asarray(nv), term, done, 0.9, lam)
    np.testing.assert_allclose(np.asarray(lr), np.asarray(ret))
    if lam == 1.0:
        full = ref_nstep(r, nv, term, done, 0.9, len(r))
        np.testing.assert_allclose(np.asarray(ret), full, rtol=1e-5, atol=1e-6)


def test_truncation_bootstraps_and_termination_does_not() -> None:
    r = jnp.zeros((1,))
    nv = jnp.array([5.0])
    for term, done, want in [(False, True, 0.99 * 5.0), (True, True, 0.0)]:
        got = nstep_returns(r, nv, jnp.array([term]), jnp.array([done]), 0.99, 3)
        np.testing.assert_allclose(np.asarray(got), [want], rtol=1e-6)


def test_flags_broadcast_over_agent_axes() -> None:
    r, v, nv, term, done = _episode_data(3)
    agents = np.stack([r, 2 * r], axis=-1)[:, None, :]  # (T, E=1, N=2)
    values = np.stack([v, v], -1)[:, None, :]
    nvs = np.stack([nv, nv], -1)[:, None, :]
    adv, _ = gae(
        jnp.asarray(agents),
        jnp.asarray(values),
        jnp.asarray(nvs),
        term[:, None],
        done[:, None],
        0.9,
        0.8,
    )
    np.testing.assert_allclose(
        np.asarray(adv[:, 0, 1]),
        ref_gae(2 * r, v, nv, term, done, 0.9, 0.8),
        rtol=1e-5,
        atol=1e-6,
    )


# -- replay ----------------------------------------------------------------------------------
def test_replay_wraps_around() -> None:
    example = {"x": jnp.zeros((2,), jnp.float32), "a": jnp.int32(0)}
    buf = replay_init(example, 5)
    assert buf.capacity == 5 and int(buf.size) == 0
    items = lambda lo, hi: {  # noqa: E731
        "x": jnp.arange(lo, hi, dtype=jnp.float32)[:, None] * jnp.ones((1, 2)),
        "a": jnp.arange(lo, hi, dtype=jnp.int32),
    }
    buf = replay_add(buf, items(0, 3))
    assert (int(buf.position), int(buf.size)) == (3, 3)
    buf = jax.jit(replay_add)(buf, items(3, 7))  # 3, 4 fill slots 3, 4; 5, 6 overwrite 0, 1
    assert (int(buf.position), int(buf.size)) == (2, 5)
    np.testing.assert_array_equal(np.asarray(buf.data["a"]), [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(np.asarray(buf.data["x"][:, 0]), [5, 6, 2, 3, 4])
    with pytest.raises(ValueError, match="do not fit"):
        replay_add(buf, items(0, 6))


def test_replay_samples_only_stored_items() -> None:
    buf = replay_init({"a": jnp.int32(0)}, 100)
    buf = replay_add(buf, {"a": jnp.arange(1, 8, dtype=jnp.int32)})
    batch = jax.jit(replay_sample, static_argnums=2)(buf, jax.random.PRNGKey(0), 2000)
    seen = np.asarray(batch["a"])
    assert set(seen.tolist()) == set(range(1, 8))  # never an empty (zero) slot


def test_buffer_size_and_memory_estimate() -> None:
    assert buffer_capacity(1_000_000, 4_000) == 4_000
    assert buffer_capacity(1_000, 4_000) == 1_000
    example = {"obs": jnp.zeros((3, 4), jnp.float32), "mask": jnp.zeros((3, 5), bool)}
    assert memory_bytes(example, 10) == (3 * 4 * 4 + 3 * 5) * 10
    check_memory(100, "tiny", available=1000)
    with pytest.raises(MemoryError, match=r"big needs about 2\.0 KiB but only 1000 B"):
        check_memory(2048, "big", available=1000)


# -- distributions ---------------------------------------------------------------------------
def test_masked_categorical_matches_numpy() -> None:
    logits = np.array([[1.0, 2.0, 0.5, -1.0], [0.3, 0.3, 0.3, 0.3]], np.float32)
    mask = np.array([[True, False, True, True], [False, False, True, False]])
    dist = MaskedCategorical.create(jnp.asarray(logits), jnp.asarray(mask))
    z = np.where(mask, np.exp(logits), 0.0)
    p = z / z.sum(-1, keepdims=True)
    np.testing.assert_allclose(np.asarray(dist.probs), p, rtol=1e-6, atol=1e-7)
    actions = np.array([2, 2])
    np.testing.assert_allclose(
        np.asarray(dist.log_prob(jnp.asarray(actions))), np.log(p[[0, 1], actions]), rtol=1e-6
    )
    ent = -np.sum(np.where(mask, p * np.log(np.where(mask, p, 1.0)), 0.0), -1)
    np.testing.assert_allclose(np.asarray(dist.entropy()), ent, rtol=1e-6, atol=1e-7)
    assert float(dist.entropy()[1]) == 0.0  # one allowed action: no uncertainty
    np.testing.assert_array_equal(np.asarray(dist.greedy()), [0, 2])  # 2.0 is masked
    draws = jax.vmap(dist.sample)(jax.random.split(jax.random.PRNGKey(0), 3000))
    d = np.asarray(draws)
    assert not np.any(d[:, 0] == 1) and np.all(d[:, 1] == 2)
    freq = np.bincount(d[:, 0], minlength=4) / len(d)
    np.testing.assert_allclose(freq, p[0], atol=0.03)


def test_gradients_and_entropy_stay_finite_with_masks() -> None:
    mask = jnp.array([True, False, False])

    def f(logits: jax.Array) -> jax.Array:
        d = MaskedCategorical.create(logits, mask)
        return d.entropy() + d.log_prob(jnp.int32(0))

    grads = jax.grad(f)(jnp.array([0.1, 5.0, -2.0]))
    assert np.all(np.isfinite(np.asarray(grads)))
    # a row with nothing allowed (a dead agent) falls back to uniform, not NaN
    dead = MaskedCategorical.create(jnp.zeros(3), jnp.zeros(3, bool))
    np.testing.assert_allclose(float(dead.entropy()), np.log(3), rtol=1e-6)


def test_masked_max_and_argmax() -> None:
    q = jnp.array([[1.0, 5.0, 3.0], [2.0, 0.0, -1.0]])
    mask = jnp.array([[True, False, True], [False, False, False]])
    np.testing.assert_allclose(np.asarray(masked_max(q, mask)), [3.0, 0.0])
    np.testing.assert_array_equal(np.asarray(masked_argmax(q, mask[:1])), [2, 0])
    np.testing.assert_allclose(np.asarray(masked_max(q, None)), [5.0, 2.0])
    assert int(forbidden_taken(jnp.array([1, 0]), mask)) == 2
    assert int(forbidden_taken(jnp.array([1, 0]), mask, jnp.array([True, False]))) == 1


# -- target updates --------------------------------------------------------------------------
def test_soft_and_hard_updates() -> None:
    online = {"w": jnp.array([4.0, 8.0]), "b": jnp.array(2.0)}
    target = {"w": jnp.array([0.0, 4.0]), "b": jnp.array(10.0)}
    soft = soft_update(online, target, 0.25)  # 0.25·online + 0.75·target
    np.testing.assert_allclose(np.asarray(soft["w"]), [1.0, 5.0])
    np.testing.assert_allclose(float(soft["b"]), 8.0)
    kept = hard_update(online, target, jnp.int32(9), 10)
    copied = hard_update(online, target, jnp.int32(20), 10)
    np.testing.assert_array_equal(np.asarray(kept["w"]), [0.0, 4.0])
    np.testing.assert_array_equal(np.asarray(copied["w"]), [4.0, 8.0])
    np.testing.assert_allclose(
        np.asarray(
            target_update(online, target, jnp.int32(1), mode="soft", period=1, tau=1.0)["w"]
        ),
        [4.0, 8.0],
    )
    with pytest.raises(ValueError, match="mode"):
        target_update(online, target, jnp.int32(1), mode="polyak", period=1, tau=1.0)


# -- team networks and episode tracking ------------------------------------------------------
def test_team_network_shared_and_independent() -> None:
    obs = jax.random.normal(jax.random.PRNGKey(1), (7, 3, 4))  # (B, N, obs_dim)
    shared = TeamNetwork(MLP((8,), 2), 3, 4, share_parameters=True, agent_ids=True)
    p = shared.init(jax.random.PRNGKey(0))
    assert p["params"]["Dense_0"]["kernel"].shape == (4 + 3, 8)
    out = shared.apply(p, obs)
    assert out.shape == (7, 3, 2)
    same_obs = jnp.broadcast_to(obs[:, :1], obs.shape)
    ids_matter = shared.apply(p, same_obs)
    assert not np.allclose(np.asarray(ids_matter[:, 0]), np.asarray(ids_matter[:, 1]))
    independent = TeamNetwork(ActorCritic(2, (8,), ("tanh",)), 3, 4, False, False)
    q = independent.init(jax.random.PRNGKey(0))
    logits, value = independent.apply(q, obs)
    assert logits.shape == (7, 3, 2) and value.shape == (7, 3)
    # agent 1's output uses agent 1's weights only
    one = jax.tree_util.tree_map(lambda x: x[1], q)
    l1, v1 = ActorCritic(2, (8,), ("tanh",)).apply(one, obs[:, 1])
    np.testing.assert_allclose(np.asarray(logits[:, 1]), np.asarray(l1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(value[:, 1]), np.asarray(v1), rtol=1e-5, atol=1e-6)
    single_logits, _ = independent.apply(q, obs[0])  # unbatched (N, obs_dim)
    np.testing.assert_allclose(np.asarray(single_logits), np.asarray(logits[0]), rtol=1e-5)


def _vector_step(reward: list[list[float]], done: list[bool], score: list[float]) -> TimeStep:
    """A vectorised time step of 2 environments × 1 agent with an ``info`` of one ``score``."""
    r = jnp.asarray(reward, jnp.float32)
    zeros = jnp.zeros((*r.shape, 1), jnp.float32)
    ones = jnp.ones((*r.shape, 1), bool)
    return TimeStep(
        obs=zeros,
        final_obs=zeros,
        reward=r,
        terminated=jnp.asarray(done),
        truncated=jnp.zeros((r.shape[0],), bool),
        alive=ones[..., 0],
        action_mask=ones,
        final_action_mask=ones,
        info={"score": jnp.asarray(score, jnp.int32)},
    )


def test_episode_tracker_windows_by_hand() -> None:
    tr = EpisodeTracker.create(_vector_step([[0.0], [0.0]], [False, False], [0, 0]))
    # window 1: env 1 ends after one step (return 2, info 20), env 0 after two (1 + 3, info 30)
    tr = tr.update(_vector_step([[1.0], [2.0]], [False, True], [10, 20]))
    tr = tr.update(_vector_step([[3.0], [4.0]], [True, False], [30, 40]))
    np.testing.assert_allclose(np.asarray(tr.running_return[:, 0]), [0.0, 4.0])
    np.testing.assert_array_equal(np.asarray(tr.running_length), [0, 1])
    tr, m = tr.metrics()
    np.testing.assert_allclose(np.asarray(m.returns), [3.0])  # (4 + 2) / 2
    assert float(m.lengths) == 1.5 and int(m.finished) == 2
    assert float(m.info["score"]) == 25.0 and m.info["score"].dtype == jnp.float32
    # window 2: nothing ends; the last window's means are repeated with finished = 0
    tr = tr.update(_vector_step([[1.0], [1.0]], [False, False], [0, 0]))
    tr, m = tr.metrics()
    assert (float(m.returns[0]), float(m.lengths), int(m.finished)) == (3.0, 1.5, 0)
    assert float(m.info["score"]) == 25.0
    # window 3: env 1 ends its 3-step episode 4 + 1 + 2 = 7 (info 70)
    tr = tr.update(_vector_step([[0.0], [2.0]], [False, True], [0, 70]))
    tr, m = tr.metrics()
    assert (float(m.returns[0]), float(m.lengths), int(m.finished)) == (7.0, 3.0, 1)
    assert float(m.info["score"]) == 70.0
    assert int(tr.completed) == 3


def test_episode_metrics_of_whole_episodes() -> None:
    returns = jnp.array([[1.0, 2.0], [3.0, 6.0], [5.0, 1.0]])  # 3 episodes × 2 agents
    m = episode_metrics(returns, jnp.array([4, 5, 9]), {"captured": jnp.array([1, 2, 6])})
    np.testing.assert_allclose(np.asarray(m.returns), [3.0, 3.0])
    assert (float(m.lengths), int(m.finished), float(m.info["captured"])) == (6.0, 3, 3.0)


# -- config validation -----------------------------------------------------------------------
@dataclass(frozen=True)
class _Example:
    count: int = param(1, "a count", low=1)
    rate: float = param(0.5, "a rate", low=0.0, high=1.0)
    widths: tuple[int, ...] = param((4,), "widths", low=1)
    names: tuple[str, ...] = param(("a",), "names", choices=("a", "b"))
    flag: bool = param(True, "a flag")

    def __post_init__(self) -> None:
        validate_config(self)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("count", 2.0, r"_Example\.count = 2\.0 must be an integer in \[1, inf\)"),
        ("count", True, r"_Example\.count = True must be an integer"),
        ("rate", 1.5, r"_Example\.rate = 1\.5 is out of range; allowed \[0, 1\]"),
        ("rate", "x", r"_Example\.rate = 'x' must be a number"),
        ("rate", float("nan"), r"_Example\.rate = nan is NaN"),
        ("widths", (4, 0), r"_Example\.widths = 0 is out of range"),
        ("widths", [4], r"must be a non-empty tuple of int"),
        ("names", ("c",), r"_Example\.names = 'c' is not allowed"),
        ("flag", 0, r"_Example\.flag = 0 must be a bool"),
    ],
)
def test_validate_config_messages(field: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _Example(**{field: value})  # type: ignore[arg-type]

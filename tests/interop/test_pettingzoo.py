"""The PettingZoo ParallelEnv adapter and the Gymnasium space conversion."""

from __future__ import annotations

import re
import warnings
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

from spacemarl.core import Box, Discrete, EpisodeStatistics, MultiAgentEnv, MultiDiscrete, make
from spacemarl.envs.rover import PRESETS
from spacemarl.interop import SpacemarlParallelEnv, make_parallel_env, to_gymnasium, to_python

Array = jax.Array


# -- a small discrete environment: masks, termination, a failing agent ------------------------
@struct.dataclass
class ToyState:
    """Positions on a line, alive flags and the step count."""

    pos: Array
    alive: Array
    time: Array


@struct.dataclass
class ToyParams:
    """``noise`` scales a random observation feature; the last agent fails at ``death_step``."""

    noise: float = 1.0
    death_step: int = 2


@struct.dataclass
class ToyMetrics:
    """Team position sum and steps."""

    total: Array
    steps: Array


class ToyEnv(MultiAgentEnv[ToyState, ToyParams]):
    """Agents move by ``action − 1``; terminates at a step.

    With ``masked`` agent 0 may never pick action 2 (PettingZoo's parallel tests sample actions
    without looking at ``info["action_mask"]``, so they run on ``masked=False``).
    """

    name = "toy"

    def __init__(
        self,
        num_agents: int = 3,
        max_steps: int = 6,
        terminate_at: int = 4,
        kind: str = "discrete",
        masked: bool = True,
    ) -> None:
        self.masked = masked
        self.num_agents = num_agents
        self.max_steps = max_steps
        self.terminate_at = terminate_at
        self.kind = kind

    def default_params(self) -> ToyParams:
        """Noise 1, the last agent fails at step 2."""
        return ToyParams()

    def observation_spec(self, params: ToyParams) -> Box:
        """(position, time, noise)."""
        return Box(-np.inf, np.inf, (3,))

    def action_spec(self, params: ToyParams) -> Discrete | MultiDiscrete:
        """Three moves (or a MultiDiscrete whose first component is the move)."""
        return Discrete(3) if self.kind == "discrete" else MultiDiscrete((3, 2))

    def _mask(self) -> Array:
        if self.kind != "discrete":
            return jnp.ones((self.num_agents, 1), bool)
        mask = jnp.ones((self.num_agents, 3), bool)
        return mask.at[0, 2].set(False) if self.masked else mask

    def _ts(self, key: Array, state: ToyState, params: ToyParams, terminated: Array) -> Any:
        from spacemarl.core import TimeStep

        noise = params.noise * jax.random.uniform(key, (self.num_agents,))
        t = jnp.full((self.num_agents,), state.time, jnp.float32)
        obs = jnp.stack([state.pos, t, noise], -1).astype(jnp.float32)
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=state.pos.astype(jnp.float32),
            terminated=terminated,
            truncated=jnp.asarray(False),
            alive=state.alive,
            action_mask=self._mask(),
            final_action_mask=self._mask(),
            info=ToyMetrics(jnp.sum(state.pos), state.time),
        )

    def reset_env(self, key: Array, params: ToyParams) -> tuple[ToyState, Any]:
        """Everyone at 0, alive."""
        state = ToyState(
            jnp.zeros((self.num_agents,), jnp.float32),
            jnp.ones((self.num_agents,), bool),
            jnp.int32(0),
        )
        return state, self._ts(key, state, params, jnp.asarray(False))

    def step_env(
        self, key: Array, state: ToyState, actions: Array, params: ToyParams
    ) -> tuple[ToyState, Any]:
        """Move the live agents; the last one fails at ``death_step``."""
        t = state.time + 1
        move = actions if actions.ndim == 1 else actions[:, 0]
        alive = state.alive & ~(
            (jnp.arange(self.num_agents) == self.num_agents - 1) & (t >= params.death_step)
        )
        pos = state.pos + jnp.where(alive, move.astype(jnp.float32) - 1.0, 0.0)
        new = ToyState(pos, alive, t)
        return new, self._ts(key, new, params, t >= self.terminate_at)

    def global_state(self, state: ToyState, params: ToyParams) -> Array:
        """(position, alive) per agent."""
        return jnp.stack([state.pos, state.alive.astype(jnp.float32)], -1)


# -- fixtures -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rover_envs() -> dict[str, tuple[Any, Any]]:
    """One ``(env, params)`` per rover preset (adapters over one env share its compilation)."""
    return {preset: make("rover-v0", preset) for preset in PRESETS}


@pytest.fixture(scope="module")
def rover(rover_envs: dict[str, tuple[Any, Any]]) -> SpacemarlParallelEnv:
    env, params = rover_envs["paper-fig4"]
    return SpacemarlParallelEnv(env, params, render_mode="rgb_array")


@pytest.fixture(scope="module")
def toy_env() -> ToyEnv:
    return ToyEnv()


def random_actions(adapter: SpacemarlParallelEnv) -> dict[str, Any]:
    return {a: adapter.action_space(a).sample() for a in adapter.agents}


# -- Gymnasium spaces ----------------------------------------------------------------------------
def test_to_gymnasium_discrete() -> None:
    space = to_gymnasium(Discrete(5), seed=3)
    assert isinstance(space, gymnasium.spaces.Discrete)
    assert space.n == 5
    assert space.dtype == np.int32
    assert Discrete(5).contains(jnp.asarray(space.sample()))


def test_to_gymnasium_multidiscrete() -> None:
    space = to_gymnasium(MultiDiscrete((3, 4)))
    assert isinstance(space, gymnasium.spaces.MultiDiscrete)
    assert space.nvec.tolist() == [3, 4]
    MultiDiscrete((3, 4)).validate(space.sample())


def test_to_gymnasium_box_finite_and_infinite() -> None:
    space = to_gymnasium(Box(-1.0, 1.0, (2,)))
    assert isinstance(space, gymnasium.spaces.Box)
    assert space.shape == (2,)
    assert space.dtype == np.float32
    assert np.all(space.low == -1.0)
    assert np.all(space.high == 1.0)
    unbounded = to_gymnasium(Box(0.0, np.inf, (3, 2)))
    assert unbounded.shape == (3, 2)
    assert np.all(np.isinf(unbounded.high))  # type: ignore[attr-defined]
    assert unbounded.contains(unbounded.sample())


def test_to_gymnasium_seed_is_reproducible() -> None:
    a, b = to_gymnasium(Box(-1.0, 1.0, (4,)), seed=7), to_gymnasium(Box(-1.0, 1.0, (4,)), seed=7)
    np.testing.assert_array_equal(a.sample(), b.sample())
    a.seed(1)
    b.seed(1)
    np.testing.assert_array_equal(a.sample(), b.sample())


def test_to_gymnasium_rejects_other_objects() -> None:
    with pytest.raises(TypeError, match="spacemarl Discrete, Box or MultiDiscrete"):
        to_gymnasium(gymnasium.spaces.Discrete(3))


def test_to_python_converts_metrics() -> None:
    out = to_python(ToyMetrics(jnp.float32(1.5), jnp.arange(3)))
    assert out["total"] == 1.5
    assert isinstance(out["total"], float)
    assert isinstance(out["steps"], np.ndarray)
    assert out["steps"].tolist() == [0, 1, 2]


# -- PettingZoo's own tests ----------------------------------------------------------------------
@pytest.mark.parametrize("preset", PRESETS)
def test_parallel_api_rover(preset: str, rover_envs: dict[str, tuple[Any, Any]]) -> None:
    env, params = rover_envs[preset]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PettingZoo reports API problems as warnings
        parallel_api_test(SpacemarlParallelEnv(env, params), num_cycles=env.max_steps + 5)


@pytest.mark.parametrize("preset", PRESETS)
def test_parallel_seed_rover(preset: str, rover_envs: dict[str, tuple[Any, Any]]) -> None:
    env, params = rover_envs[preset]
    parallel_seed_test(lambda: SpacemarlParallelEnv(env, params))


@pytest.mark.parametrize("preset", PRESETS)
def test_render_rover(preset: str, rover_envs: dict[str, tuple[Any, Any]]) -> None:
    env, params = rover_envs[preset]
    modes = SpacemarlParallelEnv.metadata["render_modes"]

    assert modes == ["human", "rgb_array"]

    def env_fn(render_mode: str | None = None) -> Any:
        # render_test is written for AEC envs: convert
        return parallel_to_aec(SpacemarlParallelEnv(env, params, render_mode=render_mode))

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*render_mode='human'")
        render_test(env_fn)


def test_parallel_api_and_seed_toy() -> None:
    env = ToyEnv(masked=False)
    params = env.default_params()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(SpacemarlParallelEnv(env, params), num_cycles=20)
    parallel_seed_test(lambda: SpacemarlParallelEnv(env, params))
    multi = ToyEnv(kind="multidiscrete")
    parallel_api_test(SpacemarlParallelEnv(multi, multi.default_params()), num_cycles=20)


# -- outputs ---------------------------------------------------------------------------------------
def test_outputs_types_and_spaces(rover: SpacemarlParallelEnv) -> None:
    obs, infos = rover.reset(seed=0)
    assert rover.agents == [f"rover_{i}" for i in range(8)] == rover.possible_agents
    for agent in rover.agents:
        assert obs[agent].dtype == np.float32
        assert rover.observation_space(agent).contains(obs[agent])
        # continuous actions: no mask in info (PettingZoo's tests sample with info masks)
        assert set(infos[agent]) == {"objective", "pois_observed", "credit"}
        assert isinstance(infos[agent]["objective"], float)
        assert isinstance(infos[agent]["pois_observed"], int)
    assert rover.action_space("rover_0") is rover.action_space("rover_0")
    assert rover.action_space("rover_0") is not rover.action_space("rover_1")
    obs, rew, term, trunc, infos = rover.step(random_actions(rover))
    assert all(isinstance(r, float) for r in rew.values())
    assert not any(term.values())
    assert not any(trunc.values())
    assert rover.metadata["name"] == "rover"
    assert rover.metadata["is_parallelizable"] is True


def test_state_is_flat_global_state(rover: SpacemarlParallelEnv) -> None:
    rover.reset(seed=4)
    want = np.asarray(rover.env.global_state(rover.jax_state, rover.params)).reshape(-1)
    got = rover.state()
    assert got.dtype == np.float32
    assert got.shape == rover.state_space.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)


def test_render_modes(rover_envs: dict[str, tuple[Any, Any]]) -> None:
    env, params = rover_envs["paper-fig4"]
    quiet = SpacemarlParallelEnv(env, params)
    quiet.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert quiet.render() is None
    with pytest.warns(UserWarning, match="opens no windows"):
        human = SpacemarlParallelEnv(env, params, render_mode="human")
    human.reset(seed=0)
    assert human.render() is None
    with pytest.raises(ValueError, match="render_mode 'window' is not supported"):
        SpacemarlParallelEnv(env, params, render_mode="window")
    toy = ToyEnv()
    with pytest.raises(ValueError, match="does not render"):
        SpacemarlParallelEnv(toy, toy.default_params(), render_mode="rgb_array")
    with pytest.warns(UserWarning, match="opens no windows"):
        toy_human = SpacemarlParallelEnv(toy, toy.default_params(), render_mode="human")
    assert toy_human.metadata["render_modes"] == ["human"]


def test_step_before_reset_and_bad_seed(toy_env: ToyEnv) -> None:
    adapter = SpacemarlParallelEnv(toy_env, toy_env.default_params())
    with pytest.raises(RuntimeError, match="before reset"):
        adapter.step({})
    with pytest.raises(ValueError, match="outside"):
        adapter.reset(seed=-1)
    with pytest.raises(TypeError, match="seed must be an integer"):
        adapter.reset(seed=1.5)  # type: ignore[arg-type]


# -- action checks ---------------------------------------------------------------------------------
def _ok(adapter: SpacemarlParallelEnv) -> dict[str, Any]:
    spec = adapter.env.action_spec(adapter.params)
    return {a: np.zeros(spec.shape, np.dtype(spec.dtype)) for a in adapter.agents}


ROVER_BAD_ACTIONS = [
    ("missing", lambda acts: acts.pop("rover_3"), "rover_3", "missing action"),
    ("unknown", lambda acts: acts.update(rover_99=np.zeros(2)), "rover_99", "unknown agent"),
    ("shape", lambda acts: acts.update(rover_2=np.zeros(3)), "rover_2", "expected shape (2,)"),
    ("scalar", lambda acts: acts.update(rover_2=0.5), "rover_2", "expected shape (2,)"),
    ("dtype", lambda acts: acts.update(rover_1=np.array([True, False])), "rover_1", "dtype bool"),
    ("complex", lambda acts: acts.update(rover_1=np.array([1j, 0])), "rover_1", "dtype complex"),
    ("nan", lambda acts: acts.update(rover_4=np.array([np.nan, 0.0])), "rover_4", "NaN or inf"),
    ("inf", lambda acts: acts.update(rover_4=np.array([0.0, np.inf])), "rover_4", "NaN or inf"),
    ("bounds", lambda acts: acts.update(rover_5=np.array([0.0, 1.5])), "rover_5", "outside"),
    ("ragged", lambda acts: acts.update(rover_6=[[0.0], [1.0, 2.0]]), "rover_6", "array-like"),
]


@pytest.mark.parametrize(
    ("edit", "agent", "problem"),
    [case[1:] for case in ROVER_BAD_ACTIONS],
    ids=[case[0] for case in ROVER_BAD_ACTIONS],
)
def test_bad_rover_actions(
    rover: SpacemarlParallelEnv, edit: Any, agent: str, problem: str
) -> None:
    rover.reset(seed=1)
    rover.step(_ok(rover))
    time_before = int(rover.jax_state.time)
    actions = _ok(rover)
    edit(actions)
    with pytest.raises(ValueError, match=re.escape(agent)) as err:
        rover.step(actions)
    assert problem in str(err.value)
    assert int(rover.jax_state.time) == time_before, "a rejected step must not advance the env"
    rover.step(_ok(rover))  # the adapter stays usable
    assert int(rover.jax_state.time) == time_before + 1


def test_all_problems_reported_together(rover: SpacemarlParallelEnv) -> None:
    rover.reset(seed=1)
    actions = _ok(rover)
    del actions["rover_0"]
    actions["rover_7"] = np.array([2.0, 0.0])
    with pytest.raises(ValueError) as err:
        rover.step(actions)
    assert "rover_0: missing action" in str(err.value)
    assert "rover_7" in str(err.value)
    assert "outside" in str(err.value)


def test_actions_must_be_a_dict(rover: SpacemarlParallelEnv) -> None:
    rover.reset(seed=1)
    with pytest.raises(TypeError, match="dict keyed by agent"):
        rover.step(np.zeros((8, 2)))  # type: ignore[arg-type]


TOY_BAD_ACTIONS = [
    ("masked", {"toy_0": 2}, "toy_0", "action 2 is masked out (allowed actions [0, 1])"),
    ("range", {"toy_1": 3}, "toy_1", "outside Discrete(3)"),
    ("negative", {"toy_1": -1}, "toy_1", "outside Discrete(3)"),
    ("float", {"toy_2": 1.0}, "toy_2", "expected an integer action"),
    ("bool", {"toy_2": True}, "toy_2", "expected an integer action"),
    ("shape", {"toy_0": np.array([1])}, "toy_0", "expected a scalar action"),
]


@pytest.mark.parametrize(
    ("change", "agent", "problem"),
    [case[1:] for case in TOY_BAD_ACTIONS],
    ids=[case[0] for case in TOY_BAD_ACTIONS],
)
def test_bad_discrete_actions(
    toy_env: ToyEnv, change: dict[str, Any], agent: str, problem: str
) -> None:
    adapter = SpacemarlParallelEnv(toy_env, toy_env.default_params())
    _, infos = adapter.reset(seed=0)
    assert infos["toy_0"]["action_mask"].tolist() == [1, 1, 0]
    assert infos["toy_0"]["action_mask"].dtype == np.int8
    actions: dict[str, Any] = {a: 1 for a in adapter.agents}
    actions.update(change)
    with pytest.raises(ValueError, match=re.escape(agent)) as err:
        adapter.step(actions)
    assert problem in str(err.value)


def test_bad_multidiscrete_actions() -> None:
    env = ToyEnv(kind="multidiscrete")
    adapter = SpacemarlParallelEnv(env, env.default_params())
    adapter.reset(seed=0)
    actions: dict[str, Any] = {a: np.array([1, 1]) for a in adapter.agents}
    adapter.step(actions)
    actions["toy_1"] = np.array([1, 2])
    with pytest.raises(ValueError, match=re.escape("toy_1: components [1] out of range")):
        adapter.step(actions)


# -- dead agents and episode ends ------------------------------------------------------------------
def test_make_parallel_env_applies_overrides() -> None:
    adapter = make_parallel_env("rover-v0", "coupled", dead_at_start_prob=1.0, n_rovers=4)
    assert adapter.possible_agents == ["rover_0", "rover_1", "rover_2", "rover_3"]
    assert adapter.params.dead_at_start_prob == 1.0
    assert adapter.render_mode is None
    with pytest.raises(ValueError, match="unknown setting"):
        make_parallel_env("rover-v0", "coupled", no_such_setting=1)


def test_dead_at_start_agents_are_absent(rover_envs: dict[str, tuple[Any, Any]]) -> None:
    env, params = rover_envs["random"]
    adapter = SpacemarlParallelEnv(env, params.replace(dead_at_start_prob=1.0))
    obs, infos = adapter.reset(seed=0)
    assert adapter.agents == []
    assert obs == {}
    assert infos == {}
    assert adapter.step({}) == ({}, {}, {}, {}, {})
    with pytest.raises(ValueError, match="rover_0: not a live agent"):
        adapter.step({"rover_0": np.zeros(2, np.float32)})
    with pytest.warns(UserWarning, match="No agents present"):  # none ever appears
        parallel_api_test(adapter, num_cycles=5)


def test_failed_agents_are_removed(rover_envs: dict[str, tuple[Any, Any]]) -> None:
    env, params = rover_envs["paper-fig4"]
    # failure_prob = 1: every rover fails at a step in 1..T, so each leaves terminated
    adapter = SpacemarlParallelEnv(env, params.replace(failure_prob=1.0))
    adapter.reset(seed=3)
    assert len(adapter.agents) == 8
    removed: list[str] = []
    for _ in range(env.max_steps):
        before = list(adapter.agents)
        obs, rew, term, trunc, infos = adapter.step(random_actions(adapter))
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(before)
        for agent in before:
            if agent in adapter.agents:
                assert not term[agent] and not trunc[agent]
            else:
                assert term[agent] and not trunc[agent], f"{agent} left without terminating"
                assert not np.any(obs[agent]), "a failed rover observes nothing"
                removed.append(agent)
        if not adapter.agents:
            break
        if removed:
            with pytest.raises(ValueError, match=re.escape(f"{removed[0]}: not a live agent")):
                adapter.step({**random_actions(adapter), removed[0]: np.zeros(2, np.float32)})
    assert adapter.agents == []
    assert sorted(removed) == sorted(adapter.possible_agents)
    assert len(set(removed)) == len(removed), "an agent was reported dead twice"


def test_toy_termination_and_failure(toy_env: ToyEnv) -> None:
    adapter = SpacemarlParallelEnv(toy_env, toy_env.default_params())
    adapter.reset(seed=0)
    _, _, term, _, _ = adapter.step(dict.fromkeys(adapter.agents, 1))
    assert adapter.agents == ["toy_0", "toy_1", "toy_2"]
    assert not any(term.values())
    _, _, term, trunc, _ = adapter.step(dict.fromkeys(adapter.agents, 1))  # toy_2 fails at step 2
    assert term == {"toy_0": False, "toy_1": False, "toy_2": True}
    assert not any(trunc.values())
    assert adapter.agents == ["toy_0", "toy_1"]
    adapter.step(dict.fromkeys(adapter.agents, 1))
    obs, _, term, trunc, _ = adapter.step(dict.fromkeys(adapter.agents, 1))  # terminates at 4
    assert set(obs) == {"toy_0", "toy_1"}
    assert all(term.values())
    assert not any(trunc.values())
    assert adapter.agents == []


def test_truncation_through_an_auto_resetting_wrapper() -> None:
    # Wrapper.step_env steps the wrapped env without auto-reset; the adapter ends the episode
    # at max_steps, returns the true last observation, and the statistics are published.
    env = EpisodeStatistics(ToyEnv(max_steps=3, terminate_at=100))
    adapter = SpacemarlParallelEnv(env, env.default_params())
    adapter.reset(seed=0)
    for _ in range(3):
        obs, _, term, trunc, infos = adapter.step(dict.fromkeys(adapter.agents, 1))
    assert adapter.agents == []
    assert not any(term.values())
    assert all(trunc.values())
    assert obs["toy_0"][1] == 3.0  # the time feature of the last observation, not a reset one
    assert infos["toy_0"]["returned_episode"] is True


# -- seeding and equivalence with the JAX environment ----------------------------------------------
def test_fixed_seed_identical_across_adapters(rover_envs: dict[str, tuple[Any, Any]]) -> None:
    env, params = rover_envs["random"]
    a, b = SpacemarlParallelEnv(env, params), SpacemarlParallelEnv(env, params)
    obs_a, _ = a.reset(seed=123)
    obs_b, _ = b.reset(seed=123)
    rng = np.random.default_rng(0)
    for _ in range(5):
        for agent in a.possible_agents:
            np.testing.assert_array_equal(obs_a[agent], obs_b[agent])
        actions = {ag: rng.uniform(-1, 1, 2).astype(np.float32) for ag in a.agents}
        obs_a, rew_a, *_ = a.step(actions)
        obs_b, rew_b, *_ = b.step(actions)
        assert rew_a == rew_b
    np.testing.assert_array_equal(a.state(), b.state())
    other, _ = b.reset(seed=124)
    again, _ = a.reset(seed=123)
    fresh_1, _ = a.reset()
    fresh_2, _ = a.reset()
    first, _ = SpacemarlParallelEnv(env, params).reset(seed=123)
    assert not np.array_equal(first["rover_0"], other["rover_0"])
    assert not np.array_equal(fresh_1["rover_0"], fresh_2["rover_0"])
    np.testing.assert_array_equal(first["rover_0"], again["rover_0"])


def test_rollout_matches_jax_step_env(rover_envs: dict[str, tuple[Any, Any]]) -> None:
    env, params = rover_envs["coupled"]
    seed = 11
    adapter = SpacemarlParallelEnv(env, params)
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (env.max_steps, env.num_agents, 2)).astype(np.float32)
    names = adapter.possible_agents

    # the adapter's documented key schedule
    reset_fn, step_fn = jax.jit(env.reset_env), jax.jit(env.step_env)
    key = jax.random.PRNGKey(seed)
    key, k = jax.random.split(key)
    state, ts = reset_fn(k, params)

    obs, _ = adapter.reset(seed=seed)
    np.testing.assert_allclose(np.stack([obs[a] for a in names]), ts.obs, rtol=1e-5, atol=1e-5)
    for t in range(env.max_steps):
        key, k = jax.random.split(key)
        state, ts = step_fn(k, state, jnp.asarray(actions[t]), params)
        obs, rew, term, trunc, infos = adapter.step(dict(zip(names, actions[t], strict=True)))
        np.testing.assert_allclose(np.stack([obs[a] for a in names]), ts.obs, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose([rew[a] for a in names], ts.reward, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(infos["rover_0"]["objective"], ts.info.objective, rtol=1e-5)
        assert infos["rover_0"]["pois_observed"] == int(ts.info.pois_observed)
        last = t == env.max_steps - 1
        assert all(v == last for v in trunc.values())
        assert not any(term.values())
        assert int(adapter.jax_state.time) == int(state.time) == t + 1
    assert adapter.agents == []
    np.testing.assert_allclose(
        adapter.state(), np.asarray(env.global_state(state, params)).reshape(-1), atol=1e-6
    )


def test_masked_discrete_samples_only_the_current_allowed_actions() -> None:
    from spacemarl.interop.gymnasium_spaces import MaskedDiscrete

    current: list[np.ndarray | None] = [None]
    space = MaskedDiscrete(5, lambda: current[0], seed=0)
    assert {int(space.sample()) for _ in range(200)} == {0, 1, 2, 3, 4}  # before any reset
    current[0] = np.array([False, True, False, True, False])
    assert {int(space.sample()) for _ in range(200)} == {1, 3}
    explicit = np.array([1, 0, 0, 0, 0], dtype=np.int8)
    assert {int(space.sample(mask=explicit)) for _ in range(20)} == {0}
    as_bool = np.array([False, False, True, False, True])  # spacemarl's masks are bool
    assert {int(space.sample(mask=as_bool)) for _ in range(100)} == {2, 4}
    with pytest.raises(AssertionError):  # other dtypes still meet Gymnasium's own check
        space.sample(mask=np.array([1.0, 0, 0, 0, 0]))
    assert space.contains(np.int32(0)) and space.n == 5  # the mask is state, not space
    current[0] = np.zeros(5, dtype=bool)  # nothing allowed: fall back to the whole space
    assert 0 <= int(space.sample()) < 5


# -- masked actions for maskless learners (invalid_action) and action_masks() ---------------------
def test_invalid_action_noop_replaces_masked_actions(toy_env: ToyEnv) -> None:
    adapter = SpacemarlParallelEnv(
        toy_env, toy_env.default_params(), invalid_action="noop", noop_action=1
    )
    adapter.reset(seed=0)
    _, _, _, _, infos = adapter.step({"toy_0": 2, "toy_1": 2, "toy_2": 0})
    # toy_0's masked 2 became the no-op 1 (move 0); the others moved +1 and -1
    assert np.asarray(adapter.jax_state.pos).tolist() == [0.0, 1.0, -1.0]
    assert {a: info["action_replaced"] for a, info in infos.items()} == {
        "toy_0": True,
        "toy_1": False,
        "toy_2": False,
    }
    with pytest.raises(ValueError, match=re.escape("toy_1: action 3 is outside Discrete(3)")):
        adapter.step({"toy_0": 0, "toy_1": 3, "toy_2": 0})  # only masked actions are replaced


def test_invalid_action_noop_that_is_masked_is_an_error(toy_env: ToyEnv) -> None:
    adapter = SpacemarlParallelEnv(
        toy_env, toy_env.default_params(), invalid_action="noop", noop_action=2
    )
    adapter.reset(seed=0)
    with pytest.raises(ValueError, match=r"toy_0: action 2 is masked out .*noop_action 2"):
        adapter.step({"toy_0": 2, "toy_1": 1, "toy_2": 1})


def test_invalid_action_resample_is_allowed_and_seeded(toy_env: ToyEnv) -> None:
    params = toy_env.default_params()

    def first_move(seed: int) -> float:
        adapter = SpacemarlParallelEnv(toy_env, params, invalid_action="resample")
        adapter.reset(seed=seed)
        _, _, _, _, infos = adapter.step({"toy_0": 2, "toy_1": 1, "toy_2": 1})
        assert infos["toy_0"]["action_replaced"] and not infos["toy_1"]["action_replaced"]
        return float(np.asarray(adapter.jax_state.pos)[0])

    moves = [first_move(seed) for seed in range(24)]
    assert set(moves) == {-1.0, 0.0}  # actions 0 and 1, never the masked 2 (+1)
    assert moves == [first_move(seed) for seed in range(24)]  # same seed, same draw


def test_invalid_action_options_are_checked(
    toy_env: ToyEnv, rover_envs: dict[str, tuple[Any, Any]]
) -> None:
    params = toy_env.default_params()
    with pytest.raises(ValueError, match="invalid_action 'skip' is not one of"):
        SpacemarlParallelEnv(toy_env, params, invalid_action="skip")
    with pytest.raises(ValueError, match="needs noop_action"):
        SpacemarlParallelEnv(toy_env, params, invalid_action="noop")
    with pytest.raises(ValueError, match=re.escape("noop_action 3 is outside Discrete(3)")):
        SpacemarlParallelEnv(toy_env, params, invalid_action="noop", noop_action=3)
    env, rover_params = rover_envs["paper-fig4"]
    with pytest.raises(ValueError, match="replaces masked discrete actions"):
        SpacemarlParallelEnv(env, rover_params, invalid_action="resample")


def test_action_masks(toy_env: ToyEnv, rover: SpacemarlParallelEnv) -> None:
    adapter = SpacemarlParallelEnv(toy_env, toy_env.default_params())
    with pytest.raises(RuntimeError, match="before reset"):
        adapter.action_masks()
    _, infos = adapter.reset(seed=0)
    masks = adapter.action_masks()
    assert masks.dtype == np.int8
    assert masks.tolist() == [[1, 1, 0], [1, 1, 1], [1, 1, 1]]
    for agent, info in infos.items():
        np.testing.assert_array_equal(
            masks[adapter.possible_agents.index(agent)], info["action_mask"]
        )
    adapter.step(dict.fromkeys(adapter.agents, 1))
    adapter.step(dict.fromkeys(adapter.agents, 1))  # toy_2 fails at step 2
    assert adapter.action_masks().tolist() == [[1, 1, 0], [1, 1, 1], [0, 0, 0]]
    with pytest.raises(TypeError, match="not Discrete"):
        rover.action_masks()


def test_action_masks_through_supersuit() -> None:
    import supersuit

    from spacemarl.interop import ActionMaskVecEnv, masks_from_infos

    env = ToyEnv(terminate_at=3)
    params = ToyParams(death_step=100)  # SuperSuit wants a fixed team
    vec = supersuit.pettingzoo_env_to_vec_env_v1(SpacemarlParallelEnv(env, params))
    vec = ActionMaskVecEnv(supersuit.concat_vec_envs_v1(vec, 2, num_cpus=0))
    assert vec.num_envs == 6
    with pytest.raises(RuntimeError, match="before reset"):
        vec.action_masks()
    vec.reset(seed=0)
    want = np.array([[1, 1, 0], [1, 1, 1], [1, 1, 1]] * 2, dtype=bool)
    rng = np.random.default_rng(0)
    for _ in range(7):  # across two auto-resets (episodes of 3 steps)
        masks = vec.action_masks()
        np.testing.assert_array_equal(masks, want)
        actions = np.array([rng.choice(np.flatnonzero(row)) for row in masks], dtype=np.int32)
        vec.step(actions)  # an action outside a mask would raise
    assert masks_from_infos([{}, {"action_mask": np.array([0, 1], np.int8)}], 2).tolist() == [
        [True, True],
        [False, True],
    ]
    with pytest.raises(ValueError, match=re.escape("infos[0]['action_mask'] has shape (3,)")):
        masks_from_infos([{"action_mask": np.ones(3)}], 2)

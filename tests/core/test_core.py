"""The environment contract: spaces, parameter validation, registry, wrappers, auto-reset and
the conformance harness ``check_env`` (which must also *fail* on broken environments)."""

from __future__ import annotations

import dataclasses
import math
from functools import cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

import spacemarl.envs  # noqa: F401  (registers rover-v0)
from spacemarl.core import (
    AgentIds,
    Box,
    Discrete,
    EnvCheckError,
    EpisodeStatistics,
    GlobalState,
    MultiAgentEnv,
    MultiDiscrete,
    ObservationEntities,
    TimeStep,
    check_env,
    make,
    param,
    register,
    registered,
    spec,
    validate_fields,
)
from spacemarl.core import registry as registry_module
from spacemarl.core.params import describe_range
from spacemarl.envs.rover import RoverEnv, RoverParams, make_rover

# -- spaces ---------------------------------------------------------------------------------


def test_discrete_sample_contains_and_mask():
    space = Discrete(5)
    keys = jax.random.split(jax.random.PRNGKey(0), 400)
    samples = np.asarray(jax.vmap(space.sample)(keys))
    assert samples.dtype == np.int32 and space.shape == () and space.dtype == jnp.int32
    assert set(samples.tolist()) == {0, 1, 2, 3, 4}
    mask = jnp.asarray([False, True, False, True, False])
    masked = np.asarray(jax.vmap(lambda k: space.sample(k, mask))(keys))
    assert set(masked.tolist()) == {1, 3}
    assert bool(space.contains(jnp.int32(4))) and not bool(space.contains(jnp.int32(5)))
    assert not bool(space.contains(jnp.int32(-1)))
    assert not bool(space.contains(jnp.float32(1.0)))  # not an integer
    assert not bool(space.contains(jnp.asarray([1, 2])))  # not a scalar


def test_discrete_validate_messages():
    space = Discrete(3)
    space.validate(2)
    with pytest.raises(ValueError, match=r"act: action 3 is outside Discrete\(3\)"):
        space.validate(3, "act")
    with pytest.raises(ValueError, match="expected an integer action, got dtype float"):
        space.validate(1.0)
    with pytest.raises(ValueError, match=r"expected a scalar action, got shape \(2,\)"):
        space.validate([1, 2])


def test_multidiscrete():
    space = MultiDiscrete((2, 3, 4))
    assert space.shape == (3,)
    keys = jax.random.split(jax.random.PRNGKey(1), 300)
    s = np.asarray(jax.vmap(space.sample)(keys))
    assert s.shape == (300, 3) and s.dtype == np.int32
    assert (s >= 0).all() and (s < np.array([2, 3, 4])).all()
    assert [len(set(s[:, c])) for c in range(3)] == [2, 3, 4]
    assert bool(space.contains(jnp.asarray([1, 2, 3])))
    assert not bool(space.contains(jnp.asarray([2, 0, 0])))
    assert not bool(space.contains(jnp.asarray([1, 2])))
    space.validate(np.array([0, 0, 3]))
    with pytest.raises(ValueError, match=r"components \[1\] out of range"):
        space.validate(np.array([0, 3, 0]))
    with pytest.raises(ValueError, match=r"expected shape \(3,\), got \(2,\)"):
        space.validate(np.array([0, 0]))
    with pytest.raises(ValueError, match="expected integers"):
        space.validate(np.array([0.0, 0.0, 0.0]))


def test_box_sample_contains_validate():
    box = Box(-1.0, 2.0, (4,))
    s = np.asarray(jax.vmap(box.sample)(jax.random.split(jax.random.PRNGKey(2), 200)))
    assert s.shape == (200, 4) and s.dtype == np.float32
    assert s.min() >= -1.0 and s.max() <= 2.0 and s.min() < -0.9 and s.max() > 1.9
    assert bool(box.contains(jnp.zeros(4)))
    assert not bool(box.contains(jnp.full(4, 2.5)))
    assert not bool(box.contains(jnp.asarray([0.0, 0.0, 0.0, jnp.nan])))
    assert not bool(box.contains(jnp.zeros(3)))
    box.validate(np.zeros(4))
    with pytest.raises(ValueError, match=r"obs: expected shape \(4,\), got \(3,\)"):
        box.validate(np.zeros(3), "obs")
    with pytest.raises(ValueError, match="contains NaN or inf"):
        box.validate(np.array([0.0, np.inf, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"is outside \[-1.0, 2.0\]"):
        box.validate(np.array([0.0, 3.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="expected a real-valued array"):
        box.validate(np.array(["a", "b", "c", "d"]))


def test_box_unbounded_sample_is_finite_and_clipped():
    half = Box(0.0, math.inf, (1000,))
    s = np.asarray(half.sample(jax.random.PRNGKey(3)))
    assert np.isfinite(s).all() and s.min() == 0.0 and s.max() > 1.0
    assert np.mean(s == 0.0) == pytest.approx(0.5, abs=0.06)  # half the normals clipped at 0


# -- parameter validation ----------------------------------------------------------------
def _fields() -> dict[str, Any]:
    return {f.name: f for f in dataclasses.fields(RoverParams)}


BAD_PARAMS: dict[str, tuple[Any, str, str]] = {
    # field: (bad value, how the value is shown, allowed range)
    "world_width": (0.0, "0.0", "(0, inf)"),
    "world_height": (-1.0, "-1.0", "(0, inf)"),
    "delta_min": (0.0, "0.0", "(0, inf)"),
    "observation_radius": (-0.5, "-0.5", "[0, inf]"),
    "communication_radius": (-1.0, "-1.0", "[0, inf]"),
    "poi_sensing_radius": (-2.0, "-2.0", "[0, inf]"),
    "step_scale": (0.0, "0.0", "(0, inf)"),
    "start_radius": (-1.0, "-1.0", "[0, inf)"),
    "start_x": (-1.0, "-1.0", "[0, inf)"),
    "start_y": (-3.0, "-3.0", "[0, inf)"),
    "poi_positions": ("negative", "[-1.0]", "[0, inf)"),
    "poi_values": ("negative", "[-2.0]", "[0, inf)"),
    "poi_value_low": (-1.0, "-1.0", "[0, inf)"),
    "poi_value_high": (-1.0, "-1.0", "[0, inf)"),
    "dead_at_start_prob": (1.5, "1.5", "[0, 1]"),
    "failure_prob": (-0.1, "-0.1", "[0, 1]"),
    "sensor_dropout": (2.0, "2.0", "[0, 1]"),
    "observation_noise": (-0.25, "-0.25", "[0, inf)"),
}


def test_every_rover_param_has_a_bad_value_case():
    assert set(BAD_PARAMS) == set(_fields())


@cache
def _env() -> RoverEnv:
    return RoverEnv(n_rovers=3, n_pois=2, max_steps=5)


def _good_layout() -> dict[str, np.ndarray]:
    return {"poi_positions": np.ones((2, 2), np.float32), "poi_values": np.ones(2, np.float32)}


@pytest.mark.parametrize("name", sorted(BAD_PARAMS))
def test_bad_rover_param_names_field_value_and_range(name):
    value, shown, allowed = BAD_PARAMS[name]
    fields = _good_layout()
    if name == "poi_positions":
        value = np.array([[1.0, 1.0], [-1.0, 2.0]], np.float32)
    elif name == "poi_values":
        value = np.array([1.0, -2.0], np.float32)
    fields[name] = value
    with pytest.raises(ValueError) as err:
        _env().make_params(**fields)
    msg = str(err.value)
    assert f"RoverParams.{name} = {shown}" in msg, msg
    assert f"allowed {allowed}" in msg, msg
    # the same through the registry factory (overrides are routed to the parameters)
    with pytest.raises(ValueError, match=f"RoverParams.{name}"):
        make_rover("paper-fig4", **{name: value})


@pytest.mark.parametrize(
    "name", [n for n, f in _fields().items() if f.default is not dataclasses.MISSING]
)
def test_nan_rover_param_is_rejected(name):
    with pytest.raises(ValueError, match=rf"RoverParams\.{name} = nan is NaN; allowed"):
        _env().make_params(**_good_layout(), **{name: math.nan})


def test_rover_param_cross_field_checks():
    env = _env()
    with pytest.raises(ValueError, match=r"poi_value_low = 5.0 exceeds poi_value_high = 2.0"):
        env.make_params(**_good_layout(), poi_value_low=5.0, poi_value_high=2.0)
    with pytest.raises(ValueError, match=r"start_x/start_y = \(50.0, 20.0\) lies outside"):
        env.make_params(**_good_layout(), start_x=50.0)
    with pytest.raises(ValueError, match=r"poi_positions has shape \(3, 2\); expected \(2, 2\)"):
        env.make_params(poi_positions=np.ones((3, 2)), poi_values=np.ones(2))
    with pytest.raises(ValueError, match=r"poi_values has shape \(3,\); expected \(2,\)"):
        env.make_params(poi_positions=np.ones((2, 2)), poi_values=np.ones(3))
    with pytest.raises(ValueError, match=r"no field\(s\) \['speed'\]"):
        env.make_params(**_good_layout(), speed=1.0)
    with pytest.raises(ValueError, match="is not a number"):
        env.make_params(**_good_layout(), step_scale="fast")
    # the edges of closed ranges are allowed
    p = env.make_params(**_good_layout(), dead_at_start_prob=1.0, observation_radius=0.0)
    assert float(p.dead_at_start_prob) == 1.0


BAD_CONSTRUCTOR: dict[str, tuple[Any, str]] = {
    # argument: (bad value, a piece of the allowed range the message must show)
    "n_rovers": (0, "allowed [1, 1024]"),
    "n_pois": (0, "allowed [1, 100000]"),
    "max_steps": (0, "allowed [1,"),
    "coupling": (4, "allowed [1, 3]"),  # with n_rovers = 3
    "n_sectors": (0, "allowed [1, 360]"),
    "reward": ("gee", "expected one of ('global', 'local', 'difference'"),
    "distance_metric": ("manhattan", "expected one of ('squared', 'linear')"),
    "bounded": ("yes", "expected one of (True, False)"),
    "poi_layout": ("grid", "expected one of ('fixed', 'random')"),
}


def test_every_constructor_argument_has_a_bad_value_case():
    from spacemarl.envs.rover.presets import CONSTRUCTOR_ARGS

    assert set(BAD_CONSTRUCTOR) == set(CONSTRUCTOR_ARGS)


@pytest.mark.parametrize("name", sorted(BAD_CONSTRUCTOR))
def test_bad_constructor_argument_names_it(name):
    value, allowed = BAD_CONSTRUCTOR[name]
    kwargs = {"n_rovers": 3, "n_pois": 2, name: value}
    with pytest.raises(ValueError) as err:
        RoverEnv(**kwargs)
    msg = str(err.value)
    assert f"RoverEnv.{name} = {value!r}" in msg, msg
    assert allowed in msg, msg


def test_constructor_rejects_non_integers_and_dpp_alone():
    with pytest.raises(ValueError, match=r"RoverEnv.n_rovers = 2.5 must be an integer"):
        RoverEnv(n_rovers=2.5)
    with pytest.raises(ValueError, match=r"RoverEnv.max_steps = True must be an integer"):
        RoverEnv(max_steps=True)
    with pytest.raises(ValueError, match=r"dpp.*n_rovers >= 2"):
        RoverEnv(n_rovers=1, n_pois=1, reward="dpp")


@struct.dataclass
class Knobs:
    rate: float = param(0.5, "a probability", low=0.0, high=1.0, high_open=True)
    gain: float = param(1.0, "a positive gain", low=0.0, low_open=True)
    mode: str = param("a", "a mode", choices=("a", "b"), static=True)
    weights: Any = param(np.ones(3), "non-negative weights", low=0.0)
    free: float = param(-5.0, "unbounded")


def test_param_validation_generic():
    validate_fields(Knobs())
    validate_fields(Knobs(free=-1e9, rate=0.0))
    with pytest.raises(ValueError, match=r"Knobs.rate = 1.0 is out of range; allowed \[0, 1\)"):
        validate_fields(Knobs(rate=1.0))
    with pytest.raises(ValueError, match=r"Knobs.gain = 0.0 is out of range; allowed \(0, inf\)"):
        validate_fields(Knobs(gain=0.0))
    with pytest.raises(ValueError, match=r"Knobs.mode = 'c' is not allowed; expected one of"):
        validate_fields(Knobs(mode="c"))
    with pytest.raises(ValueError, match=r"Knobs.weights = \[-1.0, -3.0\] is out of range"):
        validate_fields(Knobs(weights=np.array([1.0, -1.0, -3.0])))
    # a traced value is skipped (it was checked while concrete)
    jax.jit(lambda r: validate_fields(Knobs(rate=r)) or r)(2.0)


@struct.dataclass
class Limits:
    radius: float = param(math.inf, "off by default: infinity is meaningful", low=0.0)
    clip: float = param(0.5, "a clip; inf turns it off", low=0.0, high=math.inf)
    width: float = param(10.0, "finite: no bound given", low=0.0, low_open=True)
    count: int = param(3, "a count", low=1)
    big: int = param(3, "a count with a declared 64-bit bound", low=1, high=10**12)


def test_ranges_are_finite_unless_infinity_is_declared_meaningful():
    # issue 16 case 3: an infinite default or an explicit inf bound allows inf, nothing else does
    validate_fields(Limits(radius=math.inf, clip=math.inf, big=10**11))
    assert describe_range(dict(_field(Limits, "radius").metadata)) == "[0, inf]"
    assert describe_range(dict(_field(Limits, "clip").metadata)) == "[0, inf]"
    assert describe_range(dict(_field(Limits, "width").metadata)) == "(0, inf)"
    with pytest.raises(ValueError, match=r"Limits.width = inf is not finite; allowed \(0, inf\)"):
        validate_fields(Limits(width=math.inf))
    with pytest.raises(ValueError, match=r"Limits.width = -inf is not finite"):
        validate_fields(Limits(width=-math.inf))
    with pytest.raises(ValueError, match=r"Limits.radius = nan is NaN"):
        validate_fields(Limits(radius=math.nan))
    # finite in float64 but infinite once JAX holds it as float32
    with pytest.raises(ValueError, match=r"Limits.width = 1e\+39 is beyond float32's range"):
        validate_fields(Limits(width=1e39))
    # a 32-bit integer unless the field declares a larger bound
    with pytest.raises(ValueError, match=r"Limits.count = 9223372036854775808 does not fit"):
        validate_fields(Limits(count=2**63))
    with pytest.raises(ValueError, match=r"Limits.big = 10000000000000 is out of range"):
        validate_fields(Limits(big=10**13))


def test_scalar_fields_refuse_strings_and_arrays_before_jax():
    # issue 16 case 9: a string or an array for a scalar parameter fails in validation
    with pytest.raises(ValueError, match=r"Limits.width = '3.0' is not a number; expected a"):
        validate_fields(Limits(width="3.0"))
    with pytest.raises(ValueError, match=r"Limits.width = \[1.0, 2.0\] must be a single float"):
        validate_fields(Limits(width=[1.0, 2.0]))
    with pytest.raises(ValueError, match=r"must be a single float, not a ndarray of shape \(2,\)"):
        validate_fields(Limits(width=np.ones(2)))
    validate_fields(Limits(width=np.float32(2.0)))  # a NumPy scalar is one value
    with pytest.raises(ValueError, match=r"RoverParams.step_scale = '2' is not a number"):
        make("rover-v0", step_scale="2")
    with pytest.raises(ValueError, match=r"RoverParams.world_width = \[40.0, 40.0\] must be a"):
        make("rover-v0", world_width=[40.0, 40.0])


def _field(cls: type, name: str) -> Any:
    return next(f for f in dataclasses.fields(cls) if f.name == name)


# -- registry -------------------------------------------------------------------------------
def test_registry_make_and_errors():
    ids = [e.env_id for e in registered()]
    assert "rover-v0" in ids and ids == sorted(ids)
    entry = spec("rover-v0")
    assert entry.default_preset == "paper-fig4"
    assert set(entry.presets) == {"paper-fig4", "random", "coupled"}
    env, params = make("rover-v0")
    assert env.num_agents == 8 and env.n_pois == 13 and np.asarray(params.poi_values).max() == 10
    env, _ = make("rover-v0", "coupled", reward="global", max_steps=7)
    assert env.coupling == 3 and env.max_steps == 7 and env.reward == "global"
    with pytest.raises(KeyError, match=r"unknown environment 'rovr-v0'; registered: .*rover-v0"):
        make("rovr-v0")
    with pytest.raises(ValueError, match=r"rover-v0: unknown preset 'bad'; expected one of"):
        make("rover-v0", "bad")


def test_register_validates_ids_and_presets():
    def factory(preset: str, **kw: Any) -> Any:
        return None

    with pytest.raises(ValueError, match="must look like 'name-v0'"):
        register("Rover", factory, ("a",), "a", "")
    with pytest.raises(ValueError, match="must look like 'name-v0'"):
        register("rover-v", factory, ("a",), "a", "")
    with pytest.raises(ValueError, match=r"default preset 'b' is not one of \('a',\)"):
        register("zz-test-v0", factory, ("a",), "b", "")
    try:
        register("zz-test-v0", factory, ("a",), "a", "toy")
        register("zz-test-v0", factory, ("a",), "a", "toy")  # same factory again: fine
        with pytest.raises(ValueError, match="already registered"):
            register("zz-test-v0", lambda p, **k: None, ("a",), "a", "other")
    finally:
        registry_module._REGISTRY.pop("zz-test-v0", None)


# -- a tiny environment to test the base class, wrappers and the harness ------------------
@struct.dataclass
class ToyState:
    time: jax.Array
    pos: jax.Array  # (n,)


@struct.dataclass
class ToyParams:
    speed: float = param(1.0, "units per unit action", low=0.0)


class Toy(MultiAgentEnv[ToyState, ToyParams]):
    """n agents on a line; obs = (position, time); reward = position; ``breaks`` injects bugs."""

    name = "toy"

    def __init__(self, n=2, max_steps=3, terminate_at=0, breaks=()):
        self.num_agents, self.max_steps = n, max_steps
        self.terminate_at = terminate_at
        self.breaks = set(breaks)

    def default_params(self):
        return ToyParams()

    def _ts(self, state, reward, terminated):
        obs = jnp.stack([state.pos, jnp.broadcast_to(state.time, state.pos.shape)], -1)
        obs = obs.astype(jnp.float32)
        if "obs_dtype" in self.breaks:
            obs = obs.astype(jnp.int32)
        n = self.num_agents
        if "reward_shape" in self.breaks:
            reward = jnp.zeros((n + 1,), jnp.float32)
        mask = jnp.ones((n, 1), bool)
        if "mask" in self.breaks:
            mask = jnp.zeros((n, 1), bool)
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward,
            terminated=jnp.asarray(terminated),
            truncated=jnp.asarray(False),
            alive=jnp.ones((n,), bool),
            action_mask=mask,
            final_action_mask=mask,
            info={"t": state.time},
        )

    def reset_env(self, key, params):
        pos = jax.random.uniform(key, (self.num_agents,), minval=0.0, maxval=1.0)
        time = jnp.int32(1 if "reset_time" in self.breaks else 0)
        state = ToyState(time=time, pos=pos)
        return state, self._ts(state, jnp.zeros((self.num_agents,), jnp.float32), False)

    def step_env(self, key, state, actions, params):
        step = 0 if "no_time" in self.breaks else (2 if "double_time" in self.breaks else 1)
        pos = state.pos + params.speed * actions[:, 0]
        if "impure" in self.breaks:  # a host-side random number: frozen under jit
            pos = pos + np.float32(np.random.default_rng().uniform())
        state = ToyState(time=state.time + step, pos=pos)
        reward = pos.astype(jnp.float32)
        if "nan" in self.breaks:
            reward = reward / 0.0 * 0.0
        terminated = (state.time >= self.terminate_at) if self.terminate_at else False
        return state, self._ts(state, reward, terminated)

    def observation_spec(self, params):
        if "obs_bounds" in self.breaks:
            return Box(0.0, 0.5, (2,))
        return Box(-math.inf, math.inf, (2,))

    def action_spec(self, params):
        return Box(-1.0, 1.0, (1,))

    def global_state(self, state, params):
        if "global_state" in self.breaks:
            return state.pos
        rows = jnp.broadcast_to(state.pos, (self.num_agents, self.num_agents))
        if "global_state_dtype" in self.breaks:
            return rows.astype(jnp.int32)
        if "global_state_nan" in self.breaks:
            return rows / 0.0 * 0.0
        return rows


def scan_steps(env, params, n_steps, key=0, action=0.5):
    """Public ``step`` (auto-reset) under jit for ``n_steps`` with constant actions."""

    @jax.jit
    def run(key):
        state, first = env.reset(key, params)
        actions = jnp.full((env.num_agents, 1), action, jnp.float32)

        def body(state, k):
            state, ts = env.step(k, state, actions, params)
            return state, (state.time, ts)

        _, out = jax.lax.scan(body, state, jax.random.split(key, n_steps))
        return first, out

    return run(jax.random.PRNGKey(key))


def test_auto_reset_truncates_exactly_at_max_steps():
    env = Toy(max_steps=3)
    _, (times, ts) = scan_steps(env, ToyParams(), 8)
    truncated = np.asarray(ts.truncated)
    assert truncated.tolist() == [False, False, True, False, False, True, False, False]
    assert not np.asarray(ts.terminated).any()
    assert np.asarray(times).tolist() == [1, 2, 0, 1, 2, 0, 1, 2]
    obs, final = np.asarray(ts.obs), np.asarray(ts.final_obs)
    # final_obs is the true last observation (time 3); obs belongs to the new episode (time 0)
    np.testing.assert_array_equal(final[truncated, :, 1], 3.0)
    np.testing.assert_array_equal(obs[truncated, :, 1], 0.0)
    np.testing.assert_array_equal(obs[~truncated], final[~truncated])
    # positions restart in [0, 1) after the reset, not at the moved position
    assert (final[truncated, :, 0] > 1.0).all() and (obs[truncated, :, 0] < 1.0).all()
    # info and reward describe the transition that ended the episode
    assert np.asarray(ts.info["t"])[truncated].tolist() == [3, 3]
    np.testing.assert_allclose(np.asarray(ts.reward)[truncated], final[truncated, :, 0])


def test_auto_reset_on_termination_is_not_truncation():
    env = Toy(max_steps=5, terminate_at=2)
    _, (times, ts) = scan_steps(env, ToyParams(), 5)
    assert np.asarray(ts.terminated).tolist() == [False, True, False, True, False]
    assert not np.asarray(ts.truncated).any()
    assert np.asarray(times).tolist() == [1, 0, 1, 0, 1]
    assert np.asarray(ts.done).tolist() == [False, True, False, True, False]


def test_wrappers_episode_statistics_agent_ids_global_state():
    env = GlobalState(AgentIds(EpisodeStatistics(Toy(n=3, max_steps=3))))
    params = ToyParams(speed=2.0)
    first, (times, ts) = scan_steps(env, params, 7)
    n = 3
    obs = np.asarray(ts.obs)
    assert obs.shape == (7, n, 2 + n) and np.asarray(first.obs).shape == (n, 2 + n)
    np.testing.assert_array_equal(obs[:, :, 2:], np.broadcast_to(np.eye(n), (7, n, n)))
    np.testing.assert_array_equal(np.asarray(ts.final_obs)[:, :, 2:], obs[:, :, 2:])
    assert env.observation_spec(params).shape == (2 + n,)
    gs = np.asarray(ts.info.global_state)
    assert gs.shape == (7, n, n)
    # the global state describes the state that obs describes (the new episode after a reset)
    np.testing.assert_allclose(gs[:, 0, :], obs[:, :, 0])
    stats = ts.info.env  # GlobalState → (AgentIds passes infos through) → EpisodeStatistics
    done = np.asarray(stats.returned_episode)
    assert done.tolist() == [False, False, True, False, False, True, False]
    rewards = np.asarray(ts.reward)
    np.testing.assert_allclose(np.asarray(stats.episode_return)[2], rewards[:3].sum(0), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(stats.episode_return)[5], rewards[3:6].sum(0), rtol=1e-6)
    assert np.asarray(stats.episode_length).tolist() == [0, 0, 3, 3, 3, 3, 3]
    # the raw per-step rewards: position after each move (speed 2 × action 0.5 per step)
    pos0 = np.asarray(first.obs)[:, 0]
    np.testing.assert_allclose(rewards[:3], pos0[None] + np.arange(1, 4)[:, None], rtol=1e-6)
    assert np.asarray(times).tolist() == [1, 2, 0, 1, 2, 0, 1]


def test_wrappers_on_the_step_env_path():
    """``step_env`` (no auto-reset, for drivers that manage episodes) is wrapped too."""
    env = GlobalState(AgentIds(EpisodeStatistics(Toy(n=2, max_steps=3))))
    params = ToyParams()
    state, first = env.reset_env(jax.random.PRNGKey(4), params)
    assert first.obs.shape == (2, 4) and int(first.info.env.episode_length) == 0
    actions = jnp.full((2, 1), 0.25, jnp.float32)
    rewards, flags = [], []
    for t in range(3):
        state, ts = env.step_env(jax.random.PRNGKey(t), state, actions, params)
        assert ts.obs.shape == (2, 4)
        np.testing.assert_array_equal(np.asarray(ts.obs)[:, 2:], np.eye(2))
        np.testing.assert_allclose(np.asarray(ts.info.global_state)[0], np.asarray(ts.obs)[:, 0])
        rewards.append(np.asarray(ts.reward))
        flags.append(bool(ts.info.env.returned_episode))
    assert flags == [False, False, True]  # the time limit ends the episode for the statistics
    np.testing.assert_allclose(np.asarray(ts.info.env.episode_return), np.sum(rewards, 0))
    assert int(ts.info.env.episode_length) == 3
    assert not bool(ts.truncated)  # no auto-reset on this path: the driver sees time == 3
    assert int(state.time) == 3


def test_check_env_passes_wrapped_toy():
    check_env(GlobalState(AgentIds(EpisodeStatistics(Toy()))), ToyParams())


def test_agent_ids_needs_flat_box():
    class DiscreteObs(Toy):
        def observation_spec(self, params):
            return Discrete(3)

    with pytest.raises(TypeError, match="flat Box"):
        AgentIds(DiscreteObs()).observation_spec(ToyParams())


def test_base_render_refuses():
    with pytest.raises(TypeError, match="does not render"):
        Toy().render(None, ToyParams())


def test_check_env_passes_a_correct_toy():
    check_env(Toy(), ToyParams())
    check_env(Toy(max_steps=4, terminate_at=2), ToyParams())


@pytest.mark.parametrize(
    ("breaks", "message"),
    [
        ("obs_dtype", "obs has dtype int32, expected float32"),
        ("reward_shape", r"reward has shape \(3,\), expected \(2,\)"),
        ("reset_time", "reset: state.time is 1, expected 0"),
        ("no_time", "state.time 0, expected 1"),
        ("double_time", "state.time 2, expected 1"),
        ("nan", "reward holds NaN or inf"),
        ("obs_bounds", "obs outside the observation spec"),
        ("mask", "an alive agent has no allowed action"),
        ("global_state", "global_state has shape"),
        ("global_state_dtype", "global_state has dtype int32, expected float32"),
        ("global_state_nan", r"global_state has shape \(2, 2\) or non-finite values"),
        ("impure", "jit step vs eager: values differ"),
    ],
)
def test_check_env_fails_on_broken_toys(breaks, message):
    with pytest.raises(EnvCheckError, match=message):
        check_env(Toy(breaks=(breaks,)), ToyParams())


def test_check_env_catches_wrong_final_obs():
    class NoFinalObs(Toy):
        def step(self, key, state, actions, params):  # an auto-reset that loses final_obs
            state, ts = super().step(key, state, actions, params)
            return state, ts.replace(final_obs=ts.final_obs + 1.0)

    with pytest.raises(EnvCheckError, match="final_obs differs from obs"):
        check_env(NoFinalObs(), ToyParams())


def test_final_action_mask_is_the_ending_states_and_action_mask_the_new_episodes():
    class TimeMasked(Toy):  # a mask that depends on the state: True only at even time
        def _ts(self, state, reward, terminated):
            ts = super()._ts(state, reward, terminated)
            mask = jnp.broadcast_to(state.time % 2 == 0, ts.action_mask.shape)
            return ts.replace(action_mask=mask, final_action_mask=mask)

    _, (_, ts) = scan_steps(TimeMasked(max_steps=3), ToyParams(), 6)
    truncated = np.asarray(ts.truncated)
    mask, final = np.asarray(ts.action_mask)[..., 0], np.asarray(ts.final_action_mask)[..., 0]
    # the episode ends at time 3 (odd: masked out); the reset state has time 0 (allowed)
    assert not final[truncated].any() and mask[truncated].all()
    np.testing.assert_array_equal(mask[~truncated], final[~truncated])


def test_check_env_catches_wrong_final_action_mask():
    class NoFinalMask(Toy):
        def step(self, key, state, actions, params):
            state, ts = super().step(key, state, actions, params)
            return state, ts.replace(final_action_mask=~ts.final_action_mask)

    with pytest.raises(EnvCheckError, match="final_action_mask differs from action_mask"):
        check_env(NoFinalMask(), ToyParams())


def test_check_env_catches_late_truncation():
    class LateTruncation(Toy):
        def step(self, key, state, actions, params):  # a base class that never truncates
            state, ts = self.step_env(jax.random.split(key)[0], state, actions, params)
            return state, self.complete(state, ts, params)

    with pytest.raises(EnvCheckError, match="no truncation at max_steps 3"):
        check_env(LateTruncation(), ToyParams())


# -- the core's fields: final_alive, global_state, final_global_state, team_state -------------
class MortalToy(Toy):
    """Agent 0 is down from time 2 on, so an episode ending at time 3 ends with it dead while
    the next episode starts with it alive."""

    def _ts(self, state, reward, terminated):
        ts = super()._ts(state, reward, terminated)
        alive = jnp.arange(self.num_agents) > 0
        return ts.replace(alive=jnp.where(state.time < 2, True, alive))


def test_core_fields_on_the_step_that_ends_an_episode():
    env = MortalToy(max_steps=3)
    first, (_, ts) = scan_steps(env, ToyParams(), 4)
    assert np.asarray(ts.truncated).tolist() == [False, False, True, False]
    alive, final_alive = np.asarray(ts.alive), np.asarray(ts.final_alive)
    np.testing.assert_array_equal(
        final_alive, [[True, True], [False, True], [False, True], [True, True]]
    )
    # the step that ends the episode: the new episode's alive set, the old one's final
    np.testing.assert_array_equal(alive[2], [True, True])
    gs, final_gs = np.asarray(ts.global_state), np.asarray(ts.final_global_state)
    obs, final_obs = np.asarray(ts.obs), np.asarray(ts.final_obs)
    # the toy's rows hold every position: the final rows the ending episode's (time 3), the
    # others the reset's (in [0, 1))
    np.testing.assert_allclose(final_gs[2], np.broadcast_to(final_obs[2, :, 0], (2, 2)))
    np.testing.assert_allclose(gs[2], np.broadcast_to(obs[2, :, 0], (2, 2)))
    assert (final_gs[2] > 1.0).all() and (gs[2] < 1.0).all()
    for t in (0, 1, 3):
        np.testing.assert_array_equal(gs[t], final_gs[t])
        np.testing.assert_array_equal(alive[t], final_alive[t])
    np.testing.assert_array_equal(first.final_alive, first.alive)
    # the default team state flattens the rows
    team = MortalToy().team_state(ts.global_state[2], ToyParams())
    np.testing.assert_array_equal(team, gs[2].reshape(-1))
    check_env(env, ToyParams())


def _broken_step(base, **change):
    """A subclass of ``base`` whose public step breaks one core field (``change``: field →
    function of the time step)."""

    class Broken(base):
        def step(self, key, state, actions, params):
            state, ts = super().step(key, state, actions, params)
            return state, ts.replace(**{name: f(ts) for name, f in change.items()})

    return Broken


@pytest.mark.parametrize(
    ("base", "change", "message"),
    [
        (Toy, {"final_alive": lambda ts: ~ts.final_alive}, "final_alive differs from alive"),
        (
            MortalToy,  # final_alive taken after the merge: the new episode's alive set
            {"final_alive": lambda ts: ts.alive},
            "final_alive after an auto-reset vs the alive set of the state step_once reached",
        ),
        (
            Toy,
            {"global_state": lambda ts: ts.global_state + 1.0},
            "global_state vs env.global_state of the returned state",
        ),
        (
            Toy,  # a global state that keeps the ending episode's after an auto-reset
            {"global_state": lambda ts: ts.final_global_state},
            "global_state vs env.global_state of the returned state",
        ),
        (
            Toy,  # the final global state computed after the merge (a wrapper's view)
            {"final_global_state": lambda ts: ts.global_state},
            "final_global_state after an auto-reset vs env.global_state of the state step_once",
        ),
        (
            Toy,
            {"final_global_state": lambda ts: ts.final_global_state * 2.0},
            "final_global_state differs from global_state although the episode goes on",
        ),
        (Toy, {"global_state": lambda ts: None}, "step: global_state is None"),
        (Toy, {"final_alive": lambda ts: None}, "step: final_alive is None"),
        (
            Toy,
            {"final_global_state": lambda ts: ts.final_global_state[:, :1]},
            r"step: final_global_state has shape \(2, 1\), expected \(2, 2\)",
        ),
        (
            Toy,
            {"final_alive": lambda ts: ts.final_alive.astype(jnp.int32)},
            "step: final_alive has dtype int32, expected bool",
        ),
    ],
    ids=lambda x: x.__name__ if isinstance(x, type) else str(x)[:40],
)
def test_check_env_catches_broken_core_fields(base, change, message):
    with pytest.raises(EnvCheckError, match=message):
        check_env(_broken_step(base, **change)(), ToyParams())


def test_check_env_catches_a_global_state_after_reset_that_is_not_resets():
    class StaleReset(Toy):  # the core's reset fields, but global_state of a moved state
        def reset(self, key, params):
            state, ts = super().reset(key, params)
            return state, ts.replace(global_state=ts.global_state + 1.0)

    with pytest.raises(EnvCheckError, match=r"reset: global_state vs env\.global_state"):
        check_env(StaleReset(), ToyParams())


class CompactTeam(Toy):
    """A team state of its own: every row repeats the positions, so one row is the team's."""

    def __init__(self, breaks=(), **kw):
        super().__init__(**kw)
        self.team_breaks = set(breaks)

    def team_state(self, global_state, params):
        team = global_state[0]
        if "shape" in self.team_breaks:
            return global_state
        if "nan" in self.team_breaks:
            return team / 0.0 * 0.0
        if "dtype" in self.team_breaks:
            return team.astype(jnp.int32)
        if "batched" in self.team_breaks and type(global_state).__name__ == "BatchTracer":
            return team + 1.0  # behaves differently under vmap
        return team


def test_check_env_passes_a_compact_team_state():
    env = CompactTeam()
    check_env(env, ToyParams())
    rows = jnp.asarray([[1.0, 2.0], [1.0, 2.0]])
    np.testing.assert_array_equal(env.team_state(rows, ToyParams()), [1.0, 2.0])
    # wrappers pass the environment's own team state through
    np.testing.assert_array_equal(AgentIds(env).team_state(rows, ToyParams()), [1.0, 2.0])


@pytest.mark.parametrize(
    ("breaks", "message"),
    [
        ("shape", r"reset: team_state has shape \(2, 2\), expected one vector"),
        ("nan", "reset: team_state holds NaN or inf"),
        ("dtype", "reset: team_state has dtype int32, expected float32"),
        ("batched", "batched team_state vs unbatched"),
    ],
)
def test_check_env_catches_broken_team_states(breaks, message):
    with pytest.raises(EnvCheckError, match=message):
        check_env(CompactTeam(breaks=(breaks,)), ToyParams())


# -- per-dimension observation bounds and entity layouts ------------------------------------
def test_check_env_reads_per_dimension_observation_bounds():
    class TimeBounded(Toy):  # obs = (position, time): time in [0, max_steps]
        def observation_spec(self, params):
            return Box([-math.inf, 0.0], [math.inf, float(self.max_steps)], (2,))

    class TooTight(Toy):
        def observation_spec(self, params):
            return Box([-math.inf, 0.0], [math.inf, 1.0], (2,))

    check_env(TimeBounded(), ToyParams())
    with pytest.raises(
        EnvCheckError, match=r"obs outside the observation spec: agent 0, entry 1 = 2 not in"
    ):
        check_env(TooTight(), ToyParams())


class EntityToy(MortalToy):
    """obs = (own position, time, then per teammate j ≠ i: (position_j − position_i, alive_j)),
    declared as entities: self_dim 2, n − 1 rows of 2 with the presence flag in column 1."""

    def __init__(self, layout=None, **kw):
        super().__init__(**kw)
        self.layout = layout

    def _ts(self, state, reward, terminated):
        ts = super()._ts(state, reward, terminated)
        n = self.num_agents
        others = np.array([[j for j in range(n) if j != i] for i in range(n)])
        offset = state.pos[others] - state.pos[:, None]  # (n, n − 1)
        present = ts.alive[others].astype(jnp.float32)
        rows = jnp.stack([offset, present], axis=-1).reshape(n, -1)
        obs = jnp.concatenate([ts.obs, rows], axis=-1).astype(jnp.float32)
        return ts.replace(obs=obs, final_obs=obs)

    def observation_spec(self, params):
        return Box(-math.inf, math.inf, (2 + 2 * (self.num_agents - 1),))

    def observation_entities(self, params):
        if self.layout is not None:
            return self.layout
        return ObservationEntities(
            self_dim=2, n_entities=self.num_agents - 1, entity_dim=2, presence_index=1
        )


def test_entity_toy_passes_and_its_rows_are_the_teammates():
    env = EntityToy(n=3, max_steps=3)
    check_env(env, ToyParams())
    check_env(GlobalState(AgentIds(env)), ToyParams())
    _, (_, ts) = scan_steps(env, ToyParams(), 2)
    layout = env.observation_entities(ToyParams())
    own, rows, present = layout.split(ts.obs[1])  # time 2: agent 0 is down
    pos = np.asarray(own)[:, 0]
    np.testing.assert_allclose(np.asarray(rows)[1, :, 0], [pos[0] - pos[1], pos[2] - pos[1]])
    np.testing.assert_array_equal(present, [[True, True], [False, True], [False, True]])


@pytest.mark.parametrize(
    ("layout", "message"),
    [
        (
            ObservationEntities(self_dim=2, n_entities=2, entity_dim=3),
            r"self_dim 2 \+ n_entities 2 × entity_dim 3 = 8, but the observation has 6 entries",
        ),
        (
            ObservationEntities(self_dim=2, n_entities=2, entity_dim=2, presence_index=0),
            r"reset: obs's entity presence flags \(column 0 of each entity row\) hold",
        ),
        ((2, 2, 2), r"observation_entities returned \(2, 2, 2\), not ObservationEntities"),
    ],
)
def test_check_env_catches_bad_entity_layouts(layout, message):
    with pytest.raises(EnvCheckError, match=message):
        check_env(EntityToy(layout=layout, n=3), ToyParams())


def test_check_env_needs_a_flat_box_for_entities():
    class Grid(EntityToy):
        def observation_spec(self, params):
            return Box(-math.inf, math.inf, (2, 3))

    with pytest.raises(EnvCheckError, match="observation_entities needs a flat Box observation"):
        check_env(Grid(n=3), ToyParams())


def test_split_settings_sorts_overrides_and_names_unknown_ones() -> None:
    from spacemarl.core.params import split_settings

    env_kwargs, param_kwargs = split_settings(
        "demo", {"a": 1, "x": 2.0, "b": 3}, ("a", "b"), ("x", "y")
    )
    assert env_kwargs == {"a": 1, "b": 3} and param_kwargs == {"x": 2.0}
    with pytest.raises(
        ValueError,
        match=r"demo: unknown setting 'z'; constructor arguments \('a',\), parameters \('x',\) "
        r"\(and coverage\)",
    ):
        split_settings("demo", {"z": 0}, ("a",), ("x",), also="coverage")

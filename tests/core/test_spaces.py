"""Per-dimension ``Box`` bounds and the observation entity layout (``ObservationEntities``)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.core import AgentIds, Box, GlobalState, MultiAgentEnv, ObservationEntities
from spacemarl.interop.gymnasium_spaces import to_gymnasium

INF = math.inf


# -- Box with per-dimension bounds ---------------------------------------------------------
def test_box_scalar_bounds_stay_scalars_and_sample_as_before():
    box = Box(-1.0, 2.0, (4,))
    assert box.low == -1.0 and isinstance(box.low, float) and not box.per_dimension
    np.testing.assert_array_equal(box.low_array, [-1.0] * 4)
    key = jax.random.PRNGKey(0)
    # the scalar path draws exactly what it drew before per-dimension bounds existed
    want = jax.random.uniform(key, (4,), jnp.float32, -1.0, 2.0)
    np.testing.assert_array_equal(np.asarray(box.sample(key)), np.asarray(want))


def test_box_per_dimension_bounds_are_broadcast_and_read_only():
    box = Box([0.0, -1.0, 5.0], 10.0, (3,))
    assert box.per_dimension and box.low.shape == (3,) and box.high == 10.0
    np.testing.assert_array_equal(box.high_array, [10.0, 10.0, 10.0])
    with pytest.raises(ValueError, match="read-only"):
        box.low[0] = 3.0
    # (d,) bounds broadcast over a (n, d) space
    grid = Box([0.0, -1.0], [1.0, 1.0], (2, 2))
    np.testing.assert_array_equal(grid.low, [[0.0, -1.0], [0.0, -1.0]])


def test_box_per_dimension_sample_stays_in_each_dimension():
    low, high = np.array([0.0, -1.0, 10.0]), np.array([1.0, -0.5, 10.0])
    box = Box(low, high, (3,))
    s = np.asarray(jax.vmap(box.sample)(jax.random.split(jax.random.PRNGKey(1), 2000)))
    assert s.shape == (2000, 3) and s.dtype == np.float32
    assert (s >= low.astype(np.float32)).all() and (s <= high.astype(np.float32)).all()
    # uniform in each interval: mean at the middle, spread over most of it
    np.testing.assert_allclose(s.mean(0), [0.5, -0.75, 10.0], atol=0.03)
    assert s[:, 0].min() < 0.02 and s[:, 0].max() > 0.98 and s[:, 1].max() > -0.51
    np.testing.assert_array_equal(s[:, 2], 10.0)  # a degenerate interval [10, 10]


def test_box_mixed_finite_and_infinite_bounds():
    box = Box([-1.0, 0.0, -INF], [1.0, INF, INF], (3,))
    s = np.asarray(jax.vmap(box.sample)(jax.random.split(jax.random.PRNGKey(2), 4000)))
    assert np.isfinite(s).all()
    # entry 0 uniform on [-1, 1] (variance 1/3); entry 1 a normal clipped at 0 (half at 0);
    # entry 2 a standard normal
    assert s[:, 0].min() >= -1.0 and s[:, 0].max() <= 1.0
    assert s[:, 0].var() == pytest.approx(1 / 3, abs=0.03)
    assert s[:, 1].min() == 0.0 and np.mean(s[:, 1] == 0.0) == pytest.approx(0.5, abs=0.03)
    assert s[:, 2].mean() == pytest.approx(0.0, abs=0.06) and s[:, 2].std() == pytest.approx(
        1.0, abs=0.05
    )
    # jit == eager, same key → same value
    key = jax.random.PRNGKey(3)
    np.testing.assert_array_equal(np.asarray(jax.jit(box.sample)(key)), np.asarray(box.sample(key)))


def test_box_per_dimension_contains_and_validate():
    box = Box([0.0, -1.0], [1.0, 0.0], (2,))
    assert bool(box.contains(jnp.asarray([0.5, -0.5])))
    assert bool(box.contains(jnp.asarray([1.0, -1.0])))  # the bounds themselves
    # each value is inside the other entry's range, not its own
    assert not bool(box.contains(jnp.asarray([-0.5, 0.5])))
    assert not bool(jax.jit(box.contains)(jnp.asarray([0.5, 0.5])))
    box.validate(np.array([0.25, -0.25]))
    with pytest.raises(ValueError, match=r"act: outside the per-dimension bounds \(entry 1: 0.5 "):
        box.validate(np.array([0.5, 0.5]), "act")
    with pytest.raises(ValueError, match=r"entry 0: -0.5 not in \[0, 1\]; entry 1: 0.5 not in"):
        box.validate(np.array([-0.5, 0.5]))
    grid = Box(np.zeros((2, 2)), np.array([[1.0, 2.0], [3.0, 4.0]]), (2, 2))
    with pytest.raises(ValueError, match=r"entry \(1, 0\): 3.5 not in \[0, 3\]"):
        grid.validate(np.array([[0.0, 0.0], [3.5, 0.0]]))


@pytest.mark.parametrize(
    ("low", "high", "shape", "message"),
    [
        ([0.0, 0.0], 1.0, (3,), r"Box.low has shape \(2,\), which does not broadcast to .*\(3,\)"),
        (0.0, np.ones((3, 2)), (2, 3), r"Box.high has shape \(3, 2\), which does not broadcast"),
        ([0.0, 2.0], [1.0, 1.0], (2,), r"bounds are empty \(low > high\) at entries \[1\]"),
        (1.0, 0.0, (2,), r"bounds are empty \(low > high\): low 1.0, high 0.0"),
        ([0.0, math.nan], 1.0, (2,), r"Box.low holds NaN: \[0.0, nan\]"),
        (0.0, math.nan, (2,), "Box.high holds NaN"),
        (INF, INF, (2,), r"bounds are empty \(low = \+inf\)"),
        (-INF, -INF, (2,), r"bounds are empty \(high = -inf\)"),
        ("a", 1.0, (2,), "Box.low = 'a' is not a real number or array"),
        (0.0, 1.0, (-1,), "negative dimension"),
    ],
)
def test_box_rejects_bad_bounds_when_built(low, high, shape, message):
    with pytest.raises(ValueError, match=message):
        Box(low, high, shape)


def test_box_equality_and_hash_compare_bounds_entry_by_entry():
    a = Box(0.0, 1.0, (2,))
    b = Box([0.0, 0.0], [1.0, 1.0], (2,))
    c = Box([0.0, -0.0], 1.0, (2,))
    assert a == b == c and hash(a) == hash(b) == hash(c)
    assert a != Box([0.0, 0.5], 1.0, (2,)) and a != Box(0.0, 1.0, (3,))
    assert len({a, b, c, Box(0.0, 2.0, (2,))}) == 2


class _Layout(MultiAgentEnv[Any, Any]):
    """Only the specs matter here: a (2,) observation with per-dimension bounds."""

    name, num_agents, max_steps = "layout", 3, 1

    def __init__(self, entities: ObservationEntities | None = None) -> None:
        self.entities = entities

    def default_params(self) -> None:
        return None

    def reset_env(self, key: Any, params: Any) -> Any:
        raise NotImplementedError

    def step_env(self, key: Any, state: Any, actions: Any, params: Any) -> Any:
        raise NotImplementedError

    def observation_spec(self, params: Any) -> Box:
        return Box([-INF, 0.0], [INF, 3.0], (2,))

    def action_spec(self, params: Any) -> Box:
        return Box(-1.0, 1.0, (1,))

    def global_state(self, state: Any, params: Any) -> Any:
        raise NotImplementedError

    def observation_entities(self, params: Any) -> ObservationEntities | None:
        return self.entities


def test_agent_ids_widens_per_dimension_bounds():
    spec = AgentIds(_Layout()).observation_spec(None)
    assert spec.shape == (5,)
    np.testing.assert_array_equal(spec.low, [-INF, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(spec.high, [INF, 3.0, 1.0, 1.0, 1.0])


def test_to_gymnasium_keeps_per_dimension_bounds():
    box = Box([0.0, -1.0, -INF], [1.0, 0.0, INF], (3,))
    space = to_gymnasium(box, seed=0)
    assert isinstance(space, gymnasium.spaces.Box) and space.shape == (3,)
    assert space.dtype == np.float32
    np.testing.assert_array_equal(space.low, np.array([0.0, -1.0, -INF], np.float32))
    np.testing.assert_array_equal(space.high, np.array([1.0, 0.0, INF], np.float32))
    # the two spaces agree on what they contain, entry by entry
    for value in ([0.5, -0.5, 7.0], [0.5, 0.5, 0.0], [-0.1, -0.5, 0.0]):
        x = np.asarray(value, np.float32)
        assert space.contains(x) == bool(box.contains(jnp.asarray(x)))
    for _ in range(20):
        assert bool(box.contains(jnp.asarray(space.sample())))
    # a (d,) bound broadcast over a (n, d) space converts to the full array
    grid = to_gymnasium(Box([0.0, 1.0], 2.0, (2, 2)))
    np.testing.assert_array_equal(grid.low, [[0.0, 1.0], [0.0, 1.0]])  # type: ignore[attr-defined]


# -- ObservationEntities ---------------------------------------------------------------------
def test_entities_split_hand_worked():
    # own (2) | 3 entities × (x, y, present) | nothing after
    layout = ObservationEntities(self_dim=2, n_entities=3, entity_dim=3, presence_index=2)
    assert layout.obs_dim == 11 and layout.start == 2
    obs = jnp.asarray([7.0, 8.0, 1.0, 2.0, 1.0, 3.0, 4.0, 0.0, 5.0, 6.0, 1.0])
    own, rows, present = layout.split(obs)
    np.testing.assert_array_equal(own, [7.0, 8.0])
    np.testing.assert_array_equal(rows, [[1.0, 2.0, 1.0], [3.0, 4.0, 0.0], [5.0, 6.0, 1.0]])
    np.testing.assert_array_equal(present, [True, False, True])
    # leading axes (agents, time) pass through; jit == eager
    team = jnp.stack([obs, obs + 1.0])
    own2, rows2, present2 = jax.jit(layout.split)(team)
    assert own2.shape == (2, 2) and rows2.shape == (2, 3, 3) and present2.shape == (2, 3)
    np.testing.assert_array_equal(rows2[1], np.asarray(rows) + 1.0)


def test_entities_without_presence_and_with_own_features_on_both_sides():
    # [own a | e0 (2) | e1 (2) | own b, own c]: the block starts at 1, self_dim 3
    layout = ObservationEntities(self_dim=3, n_entities=2, entity_dim=2, entity_start=1)
    obs = jnp.arange(7.0)
    own, rows, present = layout.split(obs)
    np.testing.assert_array_equal(own, [0.0, 5.0, 6.0])
    np.testing.assert_array_equal(rows, [[1.0, 2.0], [3.0, 4.0]])
    assert np.asarray(present).all()
    with pytest.raises(ValueError, match=r"observations have 6 features; the layout describes 7"):
        layout.split(jnp.arange(6.0))


def test_wrappers_keep_the_entity_layout_and_agent_ids_widen_the_own_part():
    layout = ObservationEntities(self_dim=1, n_entities=2, entity_dim=2, presence_index=1)
    assert _Layout().observation_entities(None) is None
    assert AgentIds(_Layout()).observation_entities(None) is None
    assert GlobalState(_Layout(layout)).observation_entities(None) == layout
    wide = AgentIds(_Layout(layout)).observation_entities(None)
    assert wide == ObservationEntities(
        self_dim=4, n_entities=2, entity_dim=2, presence_index=1, entity_start=1
    )
    # [own | e0 | e1 | three ids]: the ids join the own features, the rows are unchanged
    obs = jnp.asarray([9.0, 1.0, 1.0, 2.0, 0.0, 1.0, 0.0, 0.0])
    own, rows, present = wide.split(obs)
    np.testing.assert_array_equal(own, [9.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(rows, [[1.0, 1.0], [2.0, 0.0]])
    np.testing.assert_array_equal(present, [True, False])


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"self_dim": -1, "n_entities": 1, "entity_dim": 1}, r"self_dim = -1 must be an integer"),
        ({"self_dim": 0, "n_entities": 0, "entity_dim": 1}, r"n_entities = 0 must be an integer"),
        ({"self_dim": 0, "n_entities": 2, "entity_dim": 0}, r"entity_dim = 0 must be an integer"),
        ({"self_dim": 1.5, "n_entities": 2, "entity_dim": 1}, r"self_dim = 1.5 must be an integer"),
        (
            {"self_dim": 1, "n_entities": 2, "entity_dim": 3, "presence_index": 3},
            r"presence_index = 3 is not a column of an entity row; allowed None or \[0, 2\]",
        ),
        (
            {"self_dim": 1, "n_entities": 2, "entity_dim": 3, "entity_start": 2},
            r"entity_start = 2 is out of range; allowed \[0, 1\]",
        ),
    ],
)
def test_entities_reject_bad_layouts(fields, message):
    with pytest.raises(ValueError, match=message):
        ObservationEntities(**fields)

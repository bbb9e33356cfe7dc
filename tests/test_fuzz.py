"""Fuzz every declared field (issue 16): invalid values get a clear error naming the field, valid
ones a finite result — for every registered environment, learner and the run spec.

Fields and their ranges come from the registries and the ``param`` declarations, so an
environment or a learner registered later is fuzzed without touching this file. For each field
the values are: its declared bounds and a point inside (must be accepted), just outside each
bound, NaN, ±inf, beyond float32, a string and a list (must be refused, naming the field, unless
the declaration allows them). Validation only — nothing trains; every accepted environment
value is also played for one jitted step (one compilation per environment: the parameters are
traced), which must give finite observations and rewards.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spacemarl.algos  # registers the learners
import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.api import algorithm_spec, make_config, registered_algorithms
from spacemarl.core.params import FLOAT32_MAX, infinity_allowed
from spacemarl.core.registry import make, registered
from spacemarl.pipeline import RunSpec

ENV_IDS = [entry.env_id for entry in registered()]
LEARNERS = registered_algorithms()


def _annotation(field: dataclasses.Field[Any]) -> str:
    return str(field.type).replace(" ", "")


def _declared(cls: type) -> list[dataclasses.Field[Any]]:
    return [f for f in dataclasses.fields(cls) if "doc" in f.metadata]


def _scalar_cases(field: dataclasses.Field[Any]) -> tuple[list[Any], list[Any]]:
    """``(accepted, refused)`` values of a scalar numeric field, from its declaration."""
    meta = dict(field.metadata)
    kind = _annotation(field)
    low, high = meta.get("low"), meta.get("high")
    neg, pos = infinity_allowed(meta)
    integer = kind == "int"
    accepted: list[Any] = []
    refused: list[Any] = [math.nan, "1", [1, 2]]
    step = 1 if integer else 1e-3
    finite_low = low is not None and math.isfinite(low)
    finite_high = high is not None and math.isfinite(high)
    if finite_low:
        (refused if meta.get("low_open") else accepted).append(int(low) if integer else low)
        refused.append(int(low) - 1 if integer else low - max(abs(low), 1.0) * step)
    if finite_high:
        (refused if meta.get("high_open") else accepted).append(int(high) if integer else high)
        refused.append(int(high) + 1 if integer else high + max(abs(high), 1.0) * step)
    if finite_low and finite_high:
        middle = (low + high) / 2
        accepted.append(int(middle) if integer and int(middle) > low else middle)
    if not integer:
        refused += [] if pos else [math.inf]
        refused += [] if neg else [-math.inf]
        if not finite_high and not pos:
            refused.append(1e39)  # finite in float64, inf in float32
        if not finite_low and not neg:
            refused.append(-1e39)
    elif not finite_high:
        refused.append(2**40)  # beyond 32 bits without a declared bound
    accepted = [v for v in accepted if not (integer and isinstance(v, float))]
    return accepted, refused


def _refused_names_field(build: Any, name: str, value: Any) -> None:
    try:
        build(value)
    except (ValueError, TypeError) as error:
        assert name in str(error), f"{name} = {value!r}: the error does not name it: {error}"
    else:
        pytest.fail(f"{name} = {value!r} was accepted")


def _accepted_or_named(build: Any, name: str, value: Any, fields: Any = ()) -> bool:
    """In-range values may still meet a cross-field rule (``min ≤ max`` against the other
    field's default); then the error must name the field or the other field of the rule."""
    try:
        build(value)
    except (ValueError, TypeError) as error:
        named = [f for f in (name, *fields) if f in str(error)]
        assert named, f"{name} = {value!r}: the error names no field: {error}"
        return False
    return True


def _numeric(field: dataclasses.Field[Any]) -> bool:
    meta = field.metadata
    return meta.get("choices") is None and _annotation(field) in ("float", "int")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_environment_parameter(env_id: str) -> None:
    env, params = make(env_id)
    space = env.action_spec(params)
    reset = jax.jit(env.reset)
    step = jax.jit(env.step)
    key = jax.random.PRNGKey(0)
    actions = jax.vmap(lambda k: space.sample(k))(jax.random.split(key, env.num_agents))

    def finite_step(field: str, value: Any) -> None:
        _, params_v = make(env_id, **{field: value})
        if not all(f.metadata.get("pytree_node", True) for f in dataclasses.fields(params_v)):
            return  # a static field would recompile; its validation is what is fuzzed
        state, first = reset(key, params_v)
        _, ts = step(key, state, actions, params_v)
        for what, array in (("obs", first.obs), ("next obs", ts.obs), ("reward", ts.reward)):
            assert np.all(np.isfinite(np.asarray(array))), f"{field} = {value!r}: {what} not finite"

    fuzzed = 0
    for field in _declared(type(params)):
        name = field.name
        default = getattr(params, name)

        def build(value: Any, name: str = name) -> Any:
            return make(env_id, **{name: value})

        if field.metadata.get("choices") is not None:
            _refused_names_field(build, name, "not-a-choice")
            fuzzed += 1
            continue
        if np.ndim(default) > 0:  # an array field: one entry made invalid at a time
            if np.asarray(default).dtype == bool or np.asarray(default).size == 0:
                continue  # a mask has no range to leave
            base = np.asarray(default, np.float64)
            for bad in (math.nan, math.inf, -1e39):
                broken = base.copy()
                broken.flat[0] = bad
                meta = dict(field.metadata)
                if bad == math.inf and infinity_allowed(meta)[1]:
                    continue
                _refused_names_field(build, name, broken)
            fuzzed += 1
            continue
        if not _numeric(field):
            continue
        accepted, refused = _scalar_cases(field)
        for value in refused:
            _refused_names_field(build, name, value)
        others = [f.name for f in _declared(type(params))]
        for value in accepted:
            if _accepted_or_named(build, name, value, others):
                finite_step(name, value)
        fuzzed += 1
    assert fuzzed >= 1, f"{env_id}: no declared parameter to fuzz"


@pytest.mark.parametrize("algo", LEARNERS)
def test_every_learner_config_field(algo: str) -> None:
    cls = algorithm_spec(algo).cls.config_class
    fuzzed = 0
    for field in _declared(cls):
        name = field.name

        def build(value: Any, name: str = name) -> Any:
            return make_config(algo, {name: value})

        kind = _annotation(field)
        if field.metadata.get("choices") is not None:
            _refused_names_field(build, name, "not-a-choice")
        elif kind.startswith("tuple["):
            _refused_names_field(build, name, ())
            if "int" in kind or "float" in kind:
                _refused_names_field(build, name, (math.nan,))
        elif kind == "bool":
            _refused_names_field(build, name, "yes")
        elif _numeric(field):
            accepted, refused = _scalar_cases(field)
            for value in refused:
                _refused_names_field(build, name, value)
            for value in accepted:
                _accepted_or_named(build, name, value, [f.name for f in _declared(cls)])
        else:
            continue
        fuzzed += 1
    assert fuzzed >= 1, f"{algo}: no declared config field to fuzz"


def test_every_run_spec_field() -> None:
    for field in _declared(RunSpec):
        if not _numeric(field):
            _refused_names_field(lambda v, n=field.name: RunSpec(**{n: v}), field.name, 12345)
            continue
        accepted, refused = _scalar_cases(field)
        for value in refused:
            _refused_names_field(lambda v, n=field.name: RunSpec(**{n: v}), field.name, value)
        for value in accepted:
            _accepted_or_named(lambda v, n=field.name: RunSpec(**{n: v}), field.name, value)


def test_the_fuzz_draws_from_the_declarations() -> None:
    # the case generator itself, on hand-made declarations
    @dataclasses.dataclass(frozen=True)
    class Declared:
        rate: float = dataclasses.field(
            default=0.5,
            metadata={"doc": "d", "low": 0.0, "high": 1.0, "high_open": True, "inf_default": 0},
        )
        count: int = dataclasses.field(
            default=2, metadata={"doc": "d", "low": 1, "high": None, "inf_default": 0}
        )

    rate, count = dataclasses.fields(Declared)
    accepted, refused = _scalar_cases(rate)
    assert accepted == [0.0, 0.5]
    assert refused[3:] == [-1e-3, 1.0, 1.001, math.inf, -math.inf]
    accepted, refused = _scalar_cases(count)
    assert accepted == [1] and refused[3:] == [0, 2**40]
    assert FLOAT32_MAX < 1e39
    assert jnp.float32(1e39) == jnp.inf  # why 1e39 is refused for a float32 field

"""Typed, validated parameter dataclasses shared by every environment and config.

A parameter field carries its documentation and its allowed range in the dataclass field's
metadata, so validation, ``--help`` text and the docs all read the same declaration.
Validation runs on concrete values only (before any ``jit`` or stacking): a traced value is
skipped, because its range was checked when it was still concrete.

Ranges are finite unless infinity is meaningful: a numeric field accepts ``inf`` (``-inf``) only
where its declaration says so — an explicit ``high=math.inf`` (``low=-math.inf``), or an
infinite default (a radius that is off by default) — and a value that float32 cannot hold
(beyond ±3.4e38) is refused as well, since it would become infinite inside JAX. A field with no
upper bound is shown as ``[low, inf)``: any finite value. An integer value of a field without
an explicit upper bound must fit in 32 bits (JAX's default integers).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import numpy as np


def param(
    default: Any,
    doc: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    choices: Sequence[Any] | None = None,
    static: bool = False,
) -> Any:
    """Declare a documented, range-checked dataclass field.

    Args:
        default: default value (arrays are wrapped in a default factory).
        doc: one-line description, shown by ``--help`` and in the docs.
        low, high: inclusive bounds (open when ``low_open`` / ``high_open``); ``None``: no
            bound but finite. ``high=math.inf`` (``low=-math.inf``) declares that infinity is
            meaningful (e.g. "no limit"); an infinite default declares the same.
        choices: the allowed values for a categorical field.
        static: mark the field static for ``flax.struct`` (not a pytree leaf).
    """
    # an infinite default declares infinity meaningful on that side (a radius "off" by default)
    inf_default = 0
    if _numeric_default(default):
        values = np.asarray(default, dtype=np.float64)
        inf_default = 1 if np.any(values == math.inf) else -1 if np.any(values == -math.inf) else 0
    metadata = {
        "doc": doc,
        "inf_default": inf_default,
        "low": low,
        "high": high,
        "low_open": low_open,
        "high_open": high_open,
        "choices": tuple(choices) if choices is not None else None,
        "pytree_node": not static,
    }
    if isinstance(default, np.ndarray | list | tuple) and not isinstance(default, str):
        value = default
        return dataclasses.field(default_factory=lambda: value, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


FLOAT32_MAX = float(np.finfo(np.float32).max)
INT32_MAX = 2**31 - 1


def infinity_allowed(metadata: dict[str, Any]) -> tuple[bool, bool]:
    """Whether ``-inf`` / ``+inf`` are allowed values: an infinite bound declared on that side
    (inclusive), or an infinite default there (stored as ``inf_default`` by :func:`param`)."""
    low, high = metadata.get("low"), metadata.get("high")
    default = metadata.get("inf_default", 0)
    neg = (low is not None and low == -math.inf and not metadata.get("low_open")) or default < 0
    pos = (high is not None and high == math.inf and not metadata.get("high_open")) or default > 0
    return bool(neg), bool(pos)


def describe_range(metadata: dict[str, Any]) -> str:
    """Human-readable allowed range of a field, e.g. ``[0, 1)``, ``[0, inf]`` (infinity
    allowed), ``[0, inf)`` (any finite value ≥ 0) or ``one of ('a', 'b')``."""
    if metadata.get("choices") is not None:
        return f"one of {metadata['choices']}"
    low, high = metadata.get("low"), metadata.get("high")
    neg, pos = infinity_allowed(metadata)
    left = "(" if metadata.get("low_open") or (low is None and not neg) else "["
    right = ")" if metadata.get("high_open") or (high is None and not pos) else "]"
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{left}{lo}, {hi}{right}"


def _numeric_default(default: Any) -> bool:
    """Whether ``default`` is a number or an array of numbers (not a string or None)."""
    if default is None or isinstance(default, str | bool):
        return False
    try:
        np.asarray(default, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return True


def _is_traced(value: Any) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(value))


def check_value(owner: str, name: str, value: Any, metadata: dict[str, Any]) -> None:
    """Raise ``ValueError`` naming ``owner.name``, the value and its allowed range if out of range.

    Arrays are checked element-wise; NaN is always rejected for numeric fields.
    """
    if _is_traced(value):
        return
    choices = metadata.get("choices")
    if choices is not None:
        if value not in choices:
            raise ValueError(
                f"{owner}.{name} = {value!r} is not allowed; expected one of {choices}"
            )
        return
    low, high = metadata.get("low"), metadata.get("high")
    is_mask = isinstance(value, np.ndarray) and value.dtype == bool
    if isinstance(value, bool | np.bool_) or is_mask:
        return  # flags and masks have no range
    if low is None and high is None and not _numeric_default(value):
        return  # an undeclared-range field holding text (a name, a path)
    if isinstance(value, str | bytes) or (
        isinstance(value, np.ndarray) and not np.issubdtype(value.dtype, np.number)
    ):
        raise ValueError(
            f"{owner}.{name} = {value!r} is not a number; allowed {describe_range(metadata)}"
        )
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"{owner}.{name} = {value!r} is not a number") from err
    if np.any(np.isnan(arr)):
        raise ValueError(f"{owner}.{name} = {value!r} is NaN; allowed {describe_range(metadata)}")
    neg, pos = infinity_allowed(metadata)
    infinite = ((arr == -math.inf) & (not neg)) | ((arr == math.inf) & (not pos))
    if np.any(infinite):
        shown_inf = value if arr.ndim == 0 else arr[infinite].tolist()[:5]
        raise ValueError(
            f"{owner}.{name} = {shown_inf!r} is not finite; allowed {describe_range(metadata)} "
            "(infinity only where the field declares it meaningful)"
        )
    huge = np.isfinite(arr) & (np.abs(arr) > FLOAT32_MAX)
    if np.any(huge):
        shown_huge = value if arr.ndim == 0 else arr[huge].tolist()[:5]
        raise ValueError(
            f"{owner}.{name} = {shown_huge!r} is beyond float32's range (±{FLOAT32_MAX:.3g}); "
            f"allowed {describe_range(metadata)}"
        )
    bad = np.zeros(arr.shape, dtype=bool)
    if low is not None:
        bad |= (arr <= low) if metadata.get("low_open") else (arr < low)
    if high is not None:
        bad |= (arr >= high) if metadata.get("high_open") else (arr > high)
    if np.any(bad):
        shown = value if arr.ndim == 0 else arr[bad].tolist()[:5]
        raise ValueError(
            f"{owner}.{name} = {shown!r} is out of range; allowed {describe_range(metadata)}"
        )


SCALAR_ANNOTATIONS = ("float", "int", "bool")


def _annotation(field: dataclasses.Field[Any]) -> str:
    """The field's annotation as text (``from __future__ import annotations`` keeps strings)."""
    kind = field.type if isinstance(field.type, str) else getattr(field.type, "__name__", "")
    return str(kind).replace(" ", "")


def check_int32(owner: str, name: str, value: Any, metadata: dict[str, Any]) -> None:
    """Refuse an integer beyond 32 bits for a field without an explicit upper bound (JAX's
    integers are 32-bit; a larger seed or count would overflow there, not here)."""
    if metadata.get("high") is None and not _is_traced(value):
        arr = np.asarray(value)
        integer = np.issubdtype(arr.dtype, np.integer) or arr.dtype == object
        if integer and any(abs(int(v)) > INT32_MAX for v in np.ravel(arr)):
            raise ValueError(
                f"{owner}.{name} = {value!r} does not fit in a 32-bit integer (|value| ≤ "
                f"{INT32_MAX}); allowed {describe_range(metadata)}"
            )


def validate_fields(obj: Any) -> None:
    """Check every field of the dataclass ``obj`` declared with :func:`param`.

    A field annotated ``float``, ``int`` or ``bool`` must hold one value (not a list, an array
    with axes or a string), so a wrong type is refused here, naming the field, rather than
    failing later inside JAX.
    """
    owner = type(obj).__name__
    for field in dataclasses.fields(obj):
        if "doc" not in field.metadata:
            continue
        value = getattr(obj, field.name)
        if _annotation(field) in SCALAR_ANNOTATIONS and not _is_traced(value):
            if isinstance(value, str | bytes):
                raise ValueError(
                    f"{owner}.{field.name} = {value!r} is not a number; expected a single "
                    f"{_annotation(field)}"
                )
            if isinstance(value, list | tuple | dict) or np.ndim(value) != 0:
                raise ValueError(
                    f"{owner}.{field.name} = {value!r} must be a single "
                    f"{_annotation(field)}, not a {type(value).__name__}"
                    + (f" of shape {np.shape(value)}" if np.ndim(value) else "")
                )
        check_value(owner, field.name, value, dict(field.metadata))
        if _annotation(field) == "int" and isinstance(value, int | np.integer):
            check_int32(owner, field.name, value, dict(field.metadata))


def check_int(owner: str, name: str, value: Any, low: int, high: float = math.inf) -> None:
    """Raise ``ValueError`` unless ``value`` is an integer in ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{owner}.{name} = {value!r} must be an integer in [{low}, {high}]")
    if not low <= int(value) <= high:
        raise ValueError(f"{owner}.{name} = {value!r} is out of range; allowed [{low}, {high:g}]")


def check_choice(owner: str, name: str, value: Any, choices: Sequence[Any]) -> None:
    """Raise ``ValueError`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(
            f"{owner}.{name} = {value!r} is not allowed; expected one of {tuple(choices)}"
        )


def field_docs(cls: type) -> dict[str, tuple[str, Any, str]]:
    """Field name → (doc, default, allowed range) of a dataclass declared with :func:`param`."""
    out: dict[str, tuple[str, Any, str]] = {}
    for field in dataclasses.fields(cls):
        if "doc" not in field.metadata:
            continue
        if field.default is not dataclasses.MISSING:
            default: Any = field.default
        elif field.default_factory is not dataclasses.MISSING:
            default = field.default_factory()
        else:
            default = None
        out[field.name] = (field.metadata["doc"], default, describe_range(dict(field.metadata)))
    return out


def split_settings(
    env_name: str,
    overrides: Mapping[str, Any],
    constructor_args: Sequence[str],
    param_fields: Sequence[str],
    also: str = "",
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a factory's ``overrides`` into constructor arguments and parameter fields (the one
    rule every environment factory follows).

    Args:
        env_name: the name the error message starts with.
        overrides: setting name → value.
        constructor_args: the constructor's (static) settings.
        param_fields: the parameter dataclass's fields.
        also: names of further settings the factory accepts itself, for the message.

    Raises:
        ValueError: an unknown setting, listing both kinds (and ``also``).
    """
    env_kwargs: dict[str, Any] = {}
    param_kwargs: dict[str, Any] = {}
    for name, value in overrides.items():
        if name in constructor_args:
            env_kwargs[name] = value
        elif name in param_fields:
            param_kwargs[name] = value
        else:
            extra = f" (and {also})" if also else ""
            raise ValueError(
                f"{env_name}: unknown setting {name!r}; constructor arguments "
                f"{tuple(constructor_args)}, parameters {tuple(param_fields)}{extra}"
            )
    return env_kwargs, param_kwargs

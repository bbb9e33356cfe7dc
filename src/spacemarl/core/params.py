"""Typed, validated parameter dataclasses shared by every environment and config.

A parameter field carries its documentation and its allowed range in the dataclass field's
metadata, so validation, ``--help`` text and the docs all read the same declaration.
Validation runs on concrete values only (before any ``jit`` or stacking): a traced value is
skipped, because its range was checked when it was still concrete.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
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
        low, high: inclusive bounds (open when ``low_open`` / ``high_open``); ``inf`` allowed.
        choices: the allowed values for a categorical field.
        static: mark the field static for ``flax.struct`` (not a pytree leaf).
    """
    metadata = {
        "doc": doc,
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


def describe_range(metadata: dict[str, Any]) -> str:
    """Human-readable allowed range of a field, e.g. ``[0, 1)`` or ``one of ('a', 'b')``."""
    if metadata.get("choices") is not None:
        return f"one of {metadata['choices']}"
    low, high = metadata.get("low"), metadata.get("high")
    left = "(" if metadata.get("low_open") else "["
    right = ")" if metadata.get("high_open") else "]"
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{left}{lo}, {hi}{right}"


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
    if low is None and high is None:
        return
    if isinstance(value, bool):
        return
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{owner}.{name} = {value!r} is not a number") from err
    if np.any(np.isnan(arr)):
        raise ValueError(f"{owner}.{name} = {value!r} is NaN; allowed {describe_range(metadata)}")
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


def validate_fields(obj: Any) -> None:
    """Check every field of the dataclass ``obj`` declared with :func:`param`."""
    owner = type(obj).__name__
    for field in dataclasses.fields(obj):
        if "doc" in field.metadata:
            check_value(owner, field.name, getattr(obj, field.name), dict(field.metadata))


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

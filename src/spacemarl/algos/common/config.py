"""Validation of learner configs: every field's type and range, from its ``param`` declaration.

A learner's config is a frozen dataclass whose fields are declared with
:func:`spacemarl.core.params.param`. :func:`validate_config` reads each field's annotation
(``int``, ``float``, ``bool``, ``str``, ``tuple[int, ...]``, ``tuple[str, ...]``) and its metadata
(range or choices) and raises ``ValueError`` naming the field, the value and what is allowed.
Ranges are finite unless the declaration makes infinity meaningful (``high=math.inf`` or an
infinite default: ``max_grad_norm = inf`` is "no clip"), and integers without an explicit upper
bound must fit in 32 bits (:mod:`spacemarl.core.params`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from spacemarl.core.params import check_int32, check_value, describe_range


def _is_int(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def _check_scalar(owner: str, name: str, kind: str, value: Any, meta: dict[str, Any]) -> None:
    if kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"{owner}.{name} = {value!r} must be a bool (True or False)")
        return
    if kind == "int" and not _is_int(value):
        raise ValueError(f"{owner}.{name} = {value!r} must be an integer in {describe_range(meta)}")
    if kind == "float" and not _is_real(value):
        raise ValueError(f"{owner}.{name} = {value!r} must be a number in {describe_range(meta)}")
    if kind == "str" and not isinstance(value, str):
        raise ValueError(f"{owner}.{name} = {value!r} must be a string")
    check_value(owner, name, value, meta)
    if kind == "int":
        check_int32(owner, name, value, meta)


def validate_config(config: Any) -> None:
    """Raise ``ValueError`` for any field of ``config`` of the wrong type or out of its range.

    Tuple fields (``tuple[int, ...]``, ``tuple[str, ...]``) must be non-empty and every element
    must satisfy the field's range or choices.
    """
    owner = type(config).__name__
    for field in dataclasses.fields(config):
        meta = dict(field.metadata)
        if "doc" not in meta:
            continue
        kind = str(field.type).replace(" ", "")
        value = getattr(config, field.name)
        if kind.startswith("tuple["):
            inner = kind[len("tuple[") :].split(",")[0]
            if not isinstance(value, tuple) or len(value) == 0:
                raise ValueError(
                    f"{owner}.{field.name} = {value!r} must be a non-empty tuple of {inner}"
                )
            for element in value:
                _check_scalar(owner, field.name, inner, element, meta)
        else:
            _check_scalar(owner, field.name, kind, value, meta)


def optional_clip(max_grad_norm: float) -> bool:
    """Whether a gradient-norm clip is on (``max_grad_norm`` finite)."""
    return math.isfinite(max_grad_norm)

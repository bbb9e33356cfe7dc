"""Shared plumbing of the toy environments' factories: constructor settings vs parameters."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from spacemarl.core.params import validate_fields

P = TypeVar("P")


def split_settings(
    env_name: str,
    overrides: Mapping[str, Any],
    constructor_args: tuple[str, ...],
    params_class: type[Any],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a factory's ``overrides`` into constructor arguments and parameter fields.

    Raises ``ValueError`` naming an unknown setting and listing both kinds.
    """
    fields = tuple(sorted(f.name for f in dataclasses.fields(params_class)))
    env_kwargs: dict[str, Any] = {}
    param_kwargs: dict[str, Any] = {}
    for name, value in overrides.items():
        if name in constructor_args:
            env_kwargs[name] = value
        elif name in fields:
            param_kwargs[name] = value
        else:
            raise ValueError(
                f"{env_name}: unknown setting {name!r}; constructor arguments "
                f"{constructor_args}, parameters {fields}"
            )
    return env_kwargs, param_kwargs


def build_params(params_class: type[P], fields: Mapping[str, Any]) -> P:
    """``params_class(**fields)`` after refusing unknown fields, with every ``param`` range
    checked (:func:`~spacemarl.core.params.validate_fields`)."""
    names = {f.name for f in dataclasses.fields(params_class)}  # type: ignore[arg-type]
    unknown = sorted(set(fields) - names)
    if unknown:
        raise ValueError(
            f"{params_class.__name__} has no field(s) {unknown}; fields: {sorted(names)}"
        )
    params = params_class(**fields)
    validate_fields(params)
    return params

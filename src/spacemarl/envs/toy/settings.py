"""Shared plumbing of the toy environments' factories: constructor settings vs parameters."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from spacemarl.core.params import split_settings as core_split_settings
from spacemarl.core.params import validate_fields

P = TypeVar("P")


def split_settings(
    env_name: str,
    overrides: Mapping[str, Any],
    constructor_args: tuple[str, ...],
    params_class: type[Any],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a factory's ``overrides`` into constructor arguments and parameter fields
    (:func:`spacemarl.core.params.split_settings` with ``params_class``'s sorted fields).

    Raises ``ValueError`` naming an unknown setting and listing both kinds.
    """
    fields = tuple(sorted(f.name for f in dataclasses.fields(params_class)))
    return core_split_settings(env_name, overrides, constructor_args, fields)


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

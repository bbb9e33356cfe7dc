"""Command-line options generated from documented config dataclasses."""

from __future__ import annotations

import argparse
import dataclasses
import typing
from typing import Any

from spacemarl.core.params import describe_range


def _field_type(cls: type, field: dataclasses.Field[Any]) -> Any:
    hints = typing.get_type_hints(cls)
    hint = hints.get(field.name, str)
    origin = typing.get_origin(hint)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        hint = args[0] if args else str
    return hint


def _parse_bool(text: str) -> bool:
    lowered = text.strip().lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def add_config_arguments(parser: argparse.ArgumentParser, cls: type, prefix: str = "") -> None:
    """Add one ``--option`` per documented field of ``cls`` with its doc, default and range."""
    group = parser.add_argument_group(cls.__name__, (cls.__doc__ or "").strip().splitlines()[0])
    for field in dataclasses.fields(cls):
        if "doc" not in field.metadata:
            continue
        kind = _field_type(cls, field)
        default = field.default if field.default is not dataclasses.MISSING else None
        allowed = describe_range(dict(field.metadata))
        help_text = f"{field.metadata['doc']} (default: {default}; allowed: {allowed})"
        flag = f"--{prefix}{field.name.replace('_', '-')}"
        converter = _parse_bool if kind is bool else kind if kind in (int, float, str) else str
        group.add_argument(
            flag,
            dest=f"{prefix}{field.name}",
            type=converter,
            default=default,
            help=help_text,
            metavar=kind.__name__.upper() if isinstance(kind, type) else "X",
        )


def config_from_args(args: argparse.Namespace, cls: type, prefix: str = "") -> Any:
    """Build ``cls`` from the parsed options added by :func:`add_config_arguments`."""
    values = {
        f.name: getattr(args, f"{prefix}{f.name}")
        for f in dataclasses.fields(cls)
        if "doc" in f.metadata
    }
    return cls(**values)

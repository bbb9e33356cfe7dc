"""Command-line options generated from documented config dataclasses.

Every field declared with :func:`spacemarl.core.params.param` becomes one ``--field-name``
option whose help shows the field's doc, default and allowed range. Options are parsed by the
field's annotation: ``int``, ``float`` (``inf`` allowed), ``bool`` (true/false, yes/no, 1/0),
``str`` and tuples (``tuple[int, ...]``: ``64,64`` or ``[64, 64]``); the dataclass validates
the values. An option left out is not set, so only what the user gave is passed on
(:func:`given_fields`) and the dataclass's defaults fill in the rest.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from spacemarl.core.params import field_docs


def _field_type(cls: type, name: str) -> Any:
    """The annotation of field ``name`` of ``cls``, without ``| None``."""
    hint = typing.get_type_hints(cls).get(name, str)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        hint = args[0] if args else str
    return hint


def parse_bool(text: str) -> bool:
    """``true/false``, ``yes/no``, ``on/off``, ``1/0`` (any case)."""
    lowered = text.strip().lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def _tuple_parser(element: Callable[[str], Any]) -> Callable[[str], tuple[Any, ...]]:
    def parse(text: str) -> tuple[Any, ...]:
        stripped = text.strip()
        if stripped.startswith("["):
            try:
                items = json.loads(stripped)
            except json.JSONDecodeError as error:
                raise argparse.ArgumentTypeError(f"not a JSON list: {text!r} ({error})") from None
            if not isinstance(items, list):
                raise argparse.ArgumentTypeError(f"expected a list, got {text!r}")
            parts = [str(item) for item in items]
        else:
            parts = [part.strip() for part in stripped.split(",") if part.strip()]
        try:
            return tuple(element(part) for part in parts)
        except ValueError as error:
            raise argparse.ArgumentTypeError(f"{text!r}: {error}") from None

    return parse


def converter(cls: type, name: str) -> tuple[Callable[[str], Any], str]:
    """The string → value parser of field ``name`` and its metavar."""
    hint = _field_type(cls, name)
    if typing.get_origin(hint) is tuple:
        inner = typing.get_args(hint)[0] if typing.get_args(hint) else str
        element = parse_bool if inner is bool else inner if inner in (int, float, str) else str
        return _tuple_parser(element), f"{getattr(inner, '__name__', 'X').upper()},…"
    if hint is bool:
        return parse_bool, "BOOL"
    if hint in (int, float, str):
        return hint, hint.__name__.upper()
    return str, "X"


def option_name(field: str) -> str:
    """``--field-name`` of a field ``field_name``."""
    return f"--{field.replace('_', '-')}"


def add_config_arguments(
    parser: argparse.ArgumentParser,
    cls: type,
    *,
    dest_prefix: str = "",
    title: str | None = None,
    description: str | None = None,
    skip: Iterable[str] = (),
    names: Mapping[str, str] | None = None,
) -> argparse._ArgumentGroup:
    """Add one option per documented field of ``cls`` (doc, default and allowed range).

    Args:
        parser: where the options go (in one argument group).
        cls: a dataclass whose fields are declared with ``param``.
        dest_prefix: prepended to every destination (keeps two classes' fields apart).
        title, description: the group's heading (default: the class name and its docstring's
            first line).
        skip: fields not offered.
        names: option strings that replace ``--field-name`` for some fields (shorter names,
            or names that would clash with another group's).

    Options left out stay unset (``argparse.SUPPRESS``): see :func:`given_fields`.
    """
    docs = field_docs(cls)
    summary = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
    group = parser.add_argument_group(title or cls.__name__, description or summary)
    skipped, renamed = set(skip), dict(names or {})
    for field in dataclasses.fields(cls):
        if field.name not in docs or field.name in skipped:
            continue
        doc, default, allowed = docs[field.name]
        parse, metavar = converter(cls, field.name)
        group.add_argument(
            renamed.get(field.name, option_name(field.name)),
            dest=f"{dest_prefix}{field.name}",
            type=parse,
            default=argparse.SUPPRESS,
            help=_help(doc, default, allowed, dict(field.metadata)),
            metavar=metavar,
        )
    return group


def _help(doc: str, default: Any, allowed: str, metadata: dict[str, Any]) -> str:
    """``doc (default: D; allowed: R)``, leaving out a ``None`` default and an open range."""
    parts = []
    if default is not None:
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        parts.append(f"default: {shown}")
    constrained = any(metadata.get(k) is not None for k in ("low", "high", "choices"))
    if constrained:
        parts.append(f"allowed: {allowed}")
    return f"{doc} ({'; '.join(parts)})" if parts else doc


def given_fields(args: argparse.Namespace, cls: type, dest_prefix: str = "") -> dict[str, Any]:
    """The fields of ``cls`` the user gave on the command line (added by
    :func:`add_config_arguments`), as ``{field: value}``."""
    values = vars(args)
    return {
        f.name: values[f"{dest_prefix}{f.name}"]
        for f in dataclasses.fields(cls)
        if f"{dest_prefix}{f.name}" in values
    }


def config_from_args(args: argparse.Namespace, cls: type, dest_prefix: str = "") -> Any:
    """Build ``cls`` from the parsed options: the given ones over the class's defaults."""
    return cls(**given_fields(args, cls, dest_prefix))


__all__ = [
    "add_config_arguments",
    "config_from_args",
    "converter",
    "given_fields",
    "option_name",
    "parse_bool",
]

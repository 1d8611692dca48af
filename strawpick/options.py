"""Command-line options generated from config dataclasses, so defaults and help live in one place.

A CLI names the fields it exposes; :func:`add_options` adds one ``--field-name`` option per
field with the field's type, its default and the help of its :func:`~strawpick.config.spec`
(unit and default appended; a default of None is not shown, the help says what None means),
and :func:`values_of` hands the parsed values back by field name::

    SYNTH_OPTIONS = ("images", "seed")
    add_options(parser, SynthConfig, SYNTH_OPTIONS)        # --images N, --seed N
    cfg = SynthConfig(**values_of(parser.parse_args(), SYNTH_OPTIONS))

A ``bool`` field that defaults to False becomes the flag ``--name``; one that defaults to True
becomes ``--no-name``. ``Literal`` fields become choices, ``X | None`` fields options of type X,
``tuple[X, ...]`` fields ``nargs="+"`` options. ``flags`` names an option differently from its
field (``{"conf_threshold": "--conf"}``; for a bool field, the flag that flips it).

A CLI that lays its flags over a config file passes ``given_only=True``: an option not given
then parses as ``None``, so :func:`strawpick.config.overlay` keeps the file's value (or the
field's default), while the help still shows the field's default.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

_SCALARS = (int, float, str, Path)


def _field_type(annotation: Any) -> tuple[Any, dict[str, Any]]:
    """The argparse ``type`` and any extra keywords (choices, nargs) for a field annotation."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return _field_type(rest[0])
    if origin is typing.Literal:
        return type(args[0]), {"choices": args}
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis and args[0] in _SCALARS:
        return args[0], {"nargs": "+"}
    if annotation in _SCALARS:
        return annotation, {}
    raise TypeError(f"no command-line option for a field of type {annotation!r}")


def _help(field: dataclasses.Field[Any], default: Any) -> str:
    text, unit = field.metadata.get("help", ""), field.metadata.get("unit", "")
    shown = " ".join(map(str, default)) if isinstance(default, tuple) else default
    parts = [text, f"[{unit}]" if unit else "", "" if default is None else f"(default: {shown})"]
    return " ".join(p for p in parts if p).replace("%", "%%")


def add_options(
    parser: argparse._ActionsContainer,
    cls: type,
    names: Sequence[str],
    *,
    flags: Mapping[str, str] | None = None,
    given_only: bool = False,
) -> None:
    """Add ``--name`` for each field ``names`` of the dataclass ``cls`` (``dest`` the field)
    to ``parser`` (or an argument group of it); ``flags`` renames options, ``given_only``
    makes an option not given parse as ``None``."""
    hints = typing.get_type_hints(cls)
    by_name = {f.name: f for f in dataclasses.fields(cls)}
    flags = flags or {}
    unknown = sorted(set(flags) - set(by_name))
    if unknown:
        raise KeyError(f"{cls.__name__} has no field {unknown[0]!r} (in flags)")
    for name in names:
        if name not in by_name:
            raise KeyError(f"{cls.__name__} has no field {name!r}")
        field = by_name[name]
        if field.default is dataclasses.MISSING:
            raise ValueError(f"{cls.__name__}.{name} has no default to offer as an option")
        if hints[name] is bool:
            _add_switch(parser, field, flags.get(name), given_only)
            continue
        kind, extra = _field_type(hints[name])
        if name in flags and "choices" not in extra:  # --conf CONF, not --conf CONF_THRESHOLD
            extra["metavar"] = flags[name].lstrip("-").replace("-", "_").upper()
        parser.add_argument(
            flags.get(name, "--" + name.replace("_", "-")),
            dest=name,
            type=kind,
            default=None if given_only else field.default,
            help=_help(field, field.default),
            **extra,
        )


def _add_switch(
    parser: argparse._ActionsContainer,
    field: dataclasses.Field[Any],
    flag: str | None,
    given_only: bool,
) -> None:
    """The flag that flips a bool field from its default (``--name`` or ``--no-name``)."""
    on = bool(field.default)
    flag = flag or ("--no-" if on else "--") + field.name.replace("_", "-")
    text = field.metadata.get("help", "")
    on_off = "on; this flag turns it off" if on else "off"
    parser.add_argument(
        flag,
        dest=field.name,
        action="store_const",
        const=not on,
        default=None if given_only else on,
        help=f"{text} (default: {on_off})".strip().replace("%", "%%"),
    )


def values_of(args: argparse.Namespace, names: Sequence[str]) -> dict[str, Any]:
    """The parsed values of the options :func:`add_options` added, by field name; ``nargs``
    lists come back as tuples, as the config fields hold them."""
    values = {name: getattr(args, name) for name in names}
    return {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}

"""Command-line options built from settings: the argument types, help formatter and dataclass-field options.

Shared by every module that adds a ``hybridnav`` subcommand (:mod:`hybridnav.cli`, and the ``benchmark``
command that :mod:`eval.command` contributes through the ``hybridnav.commands`` entry-point group), so
that none of them imports another's command module.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from hybridnav.settings import field_docs

__all__ = [
    "Formatter",
    "add_fields",
    "add_parser",
    "field_error",
    "finite_float",
    "int_at_least",
    "name_list",
    "plain",
    "positive_float",
]


class Formatter(argparse.HelpFormatter):
    """Help that ends every option's text with its default (unless it has none: ``None``, a flag, empty)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        none = default is None or default is False or default == () or default == argparse.SUPPRESS
        if none or not action.option_strings or "%(default)" in text:
            return text
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        return f"{text} (default: {str(shown).replace('%', '%%')})"


def add_parser(subparsers: argparse._SubParsersAction, name: str, **kwargs: Any) -> argparse.ArgumentParser:
    return subparsers.add_parser(name, formatter_class=Formatter, **kwargs)


# ------------------------------------------------------------------ argument types
def int_at_least(low: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid int value: {text!r}; allowed: an integer >= {low}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value} is too small; allowed: an integer >= {low}")
        return value

    return parse


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid float value: {text!r}; allowed: a number > 0") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is invalid; allowed: a number > 0")
    return value


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"invalid float value: {text!r}; allowed: a finite number")
    return value


def name_list(choices: Sequence[str]) -> Callable[[str], tuple[str, ...]]:
    """A comma-separated list of names from ``choices``."""

    def parse(text: str) -> tuple[str, ...]:
        names = tuple(n.strip() for n in text.split(",") if n.strip())
        bad = [n for n in names if n not in choices]
        if bad or not names:
            raise argparse.ArgumentTypeError(
                f"{text!r} is invalid; allowed: comma-separated names from {list(choices)}"
            )
        return names

    return parse


def add_fields(
    parser: argparse.ArgumentParser,
    cls: type,
    names: Sequence[str],
    *,
    flags: Mapping[str, str] | None = None,
    choices: Mapping[str, Sequence[str]] | None = None,
    types: Mapping[str, Callable[[str], Any]] | None = None,
) -> None:
    """An option per field ``names`` of dataclass ``cls``: ``--<field-name>`` (or ``flags[name]``).

    Default: the field's. Help: its documentation (:func:`hybridnav.settings.field_docs`). Type: by
    the default's type (``int``, ``float``, ``str``; a ``bool`` is a flag, with ``--no-<name>`` where it is
    ``True``; a tuple a comma-separated list of ``choices[name]``) unless ``types`` gives one; ``choices[name]``
    limits a value.
    """
    docs, flags, choices, types = field_docs(cls), flags or {}, choices or {}, types or {}
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in names:
        f = fields[name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        flag = flags.get(name, "--" + name.replace("_", "-"))
        kwargs: dict[str, Any] = {"dest": name, "default": default, "help": plain(docs[name])}
        if isinstance(default, bool):  # a flag; one that is on by default also gets its --no-<name>
            kwargs["action"] = argparse.BooleanOptionalAction if default else "store_true"
        elif isinstance(default, tuple):
            kwargs |= {"type": name_list(choices[name]), "metavar": "A,B,..."}
        else:
            by_type = {int: int_at_least(0), float: finite_float}
            kwargs["type"] = types.get(name) or by_type.get(type(default), str)
            if name in choices:
                kwargs["choices"] = choices[name]
        parser.add_argument(flag, **kwargs)


_ROLE = re.compile(r"(?::\w+:`~?([^`]+)`|``([^`]+)``)")


def plain(text: str) -> str:
    """Documentation text without its reStructuredText markup (``code``, :role:`target`)."""
    return _ROLE.sub(lambda m: m.group(1) or m.group(2), text)


def field_error(message: str, cls: type) -> str:
    """A ``<Class>.<field>=... is invalid`` message of ``cls`` prefixed with the option of that field."""
    prefix = f"{cls.__name__}."
    if message.startswith(prefix):
        name = message[len(prefix) :].partition("=")[0]
        return f"argument --{name.replace('_', '-')}: {message}"
    return message

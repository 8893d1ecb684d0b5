"""Settings as dataclasses: their field names, their documentation, and checked constructors.

One source for a setting: its dataclass field holds the name, the type and
the default; its documentation is the ``Attributes:`` entry of the class
docstring or the string right after the field (:func:`field_docs`). The
command line builds its options from these (``hybridnav.cli``), and a
misspelled setting is refused naming the valid ones (:func:`check_names`,
:func:`checked_init`).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import re
import textwrap
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

__all__ = ["SettingError", "check_names", "checked_init", "field_docs", "setting_names"]

T = TypeVar("T", bound=type)


class SettingError(ValueError):
    """A setting that does not exist (a misspelling): the message lists the valid ones."""


def setting_names(cls: type) -> tuple[str, ...]:
    """The public fields of dataclass ``cls`` its constructor takes (names starting with ``_`` are internal)."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_"))


def check_names(owner: str, given: Iterable[str], allowed: Iterable[str]) -> None:
    """Raise :class:`SettingError` for the first of ``given`` that is not in ``allowed``, listing ``allowed``."""
    valid = sorted(allowed)
    for name in given:
        if name not in valid:
            raise SettingError(f"{owner} setting {name!r} is unknown; allowed: {valid}")


def checked_init(cls: T) -> T:
    """Class decorator for a dataclass: an unknown keyword argument raises :class:`SettingError` listing the fields.

    (A dataclass's own constructor raises a bare ``TypeError`` that does not say which names exist.)
    """
    init: Callable[..., None] = cls.__init__  # type: ignore[misc]
    allowed = setting_names(cls)

    @functools.wraps(init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        check_names(cls.__name__, kwargs, allowed)
        init(self, *args, **kwargs)

    cls.__init__ = __init__  # type: ignore[misc]
    return cls


_ENTRY = re.compile(r"^(\w+)(?: \([^)]*\))?:\s*(.*)$")


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """Each documented field of ``cls`` → its one-paragraph description.

    Read from the ``Attributes:`` section of the class docstring (Google style,
    ``name: text`` with indented continuation lines) and from the string
    literal that follows a field in the class body; the latter wins.
    """
    docs: dict[str, str] = {}
    lines = inspect.cleandoc(cls.__doc__ or "").splitlines()
    if "Attributes:" in lines:
        current = None
        for line in lines[lines.index("Attributes:") + 1 :]:
            if line and not line.startswith(" "):
                break  # the next section
            text = line.strip()
            match = _ENTRY.match(text) if line.startswith("    ") and not line.startswith("     ") else None
            if match:
                current = match.group(1)
                docs[current] = match.group(2)
            elif current and text:
                docs[current] += " " + text
    try:
        body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0]
    except (OSError, TypeError, SyntaxError):  # no source (a built or frozen class): the docstring only
        return docs
    assert isinstance(body, ast.ClassDef)
    for node, after in zip(body.body, body.body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[node.target.id] = " ".join(inspect.cleandoc(after.value.value).split())
    return docs

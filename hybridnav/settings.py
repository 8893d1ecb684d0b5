"""Settings as dataclasses: each field declares its default, unit, constraint and documentation once.

A configuration is a dataclass decorated with :func:`checked_init` whose fields are made with
:func:`setting`::

    @checked_init
    @dataclass(frozen=True)
    class RobotConfig:
        radius: float = setting(0.3, unit="m", check=number(gt=0), doc="body radius")

The constraint (a :class:`Check`: :func:`number`, :func:`integer`, :func:`one_of`, :func:`boolean`,
:func:`optional`, :func:`sequence`, :func:`pair`, :func:`names`, :func:`instance`, :func:`config`, or one of
its own) both
tests a value and says what it allows. The constructor refuses a misspelled setting listing the valid
ones, then checks every field, then the class's cross-field :class:`Rule` s, and raises
:class:`SettingError`, always in one style: ``RobotConfig.radius=-1.0 is invalid; allowed: a finite
number > 0 [m]``. The same metadata gives the command-line options (:mod:`hybridnav.options`) and
``docs/settings.md`` (:func:`markdown`; ``python -m hybridnav.settings > docs/settings.md`` writes it for
the configurations of the ``hybridnav.settings`` entry-point group).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import re
import reprlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from importlib.metadata import entry_points
from typing import Any, TypeVar

import numpy as np

__all__ = [
    "ENTRY_POINT_GROUP",
    "Check",
    "Rule",
    "Setting",
    "SettingError",
    "boolean",
    "check_names",
    "checked_init",
    "config",
    "instance",
    "integer",
    "invalid",
    "markdown",
    "names",
    "number",
    "one_of",
    "optional",
    "pair",
    "plain",
    "registered",
    "sequence",
    "setting",
    "setting_names",
    "settings_of",
    "shown",
    "validate",
]

T = TypeVar("T", bound=type)

ENTRY_POINT_GROUP = "hybridnav.settings"
"""Entry-point group of the configuration classes ``docs/settings.md`` documents (``name = "module:Class"``)."""
_KEY = "hybridnav.setting"  # the key of a field's metadata that holds its Setting


class SettingError(ValueError):
    """A setting that does not exist (the message lists the valid ones) or a value it does not allow.

    The message names the setting, the value and what is allowed: ``<Class>.<field>=<value> is invalid;
    allowed: <constraint> [<unit>]``.
    """


# ------------------------------------------------------------------ constraints
@dataclass(frozen=True)
class Check:
    """A constraint on a setting's value.

    Attributes:
        allowed: what it allows, in words (the end of an error message, the docs' "allowed" column).
        accepts: whether a value is allowed.
        choices: the allowed values, where they are a list (:func:`one_of`, :func:`names`): the command
            line's choices.
        convert: the stored form of an accepted value (a list as a tuple, a dict as its configuration).
        items: the constraint on each element, with ``labels`` naming them: an error names the first
            element refused (``state_yield[walking]=1.5``).
        labels: the names of the elements, in order.
    """

    allowed: str
    accepts: Callable[[Any], bool]
    choices: tuple[Any, ...] | None = None
    convert: Callable[[Any], Any] | None = None
    items: Check | None = None
    labels: tuple[str, ...] = ()


def _real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _bounds(gt: float | None, ge: float | None, lt: float | None, le: float | None) -> str:
    low = f"({gt:g}" if gt is not None else f"[{ge:g}" if ge is not None else None
    high = f"{lt:g})" if lt is not None else f"{le:g}]" if le is not None else None
    if low and high:
        return f" in {low}, {high}"
    if low:
        return f" > {gt:g}" if gt is not None else f" >= {ge:g}"
    if high:
        return f" < {lt:g}" if lt is not None else f" <= {le:g}"
    return ""


def _within(value: float, gt: float | None, ge: float | None, lt: float | None, le: float | None) -> bool:
    return (
        (gt is None or value > gt)
        and (ge is None or value >= ge)
        and (lt is None or value < lt)
        and (le is None or value <= le)
    )


def number(
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    inf: bool = False,
) -> Check:
    """A real number (not a bool) within the bounds given: finite, unless ``inf`` allows ``math.inf``."""

    def accepts(value: Any) -> bool:
        return (
            _real(value) and not math.isnan(value) and (inf or math.isfinite(value)) and _within(value, gt, ge, lt, le)
        )

    text = f"a {'' if inf else 'finite '}number{_bounds(gt, ge, lt, le)}" + (" (math.inf allowed)" if inf else "")
    return Check(text, accepts)


def integer(*, ge: int | None = None, le: int | None = None) -> Check:
    """An integer (not a bool) within the bounds given."""
    if ge is not None and le is not None:
        text = f"an integer in {ge}..{le}"
    else:
        text = "an integer" + _bounds(None, ge, None, le)

    def accepts(value: Any) -> bool:
        return (
            isinstance(value, numbers.Integral) and not isinstance(value, bool) and _within(value, None, ge, None, le)
        )

    return Check(text, accepts)


def one_of(choices: Iterable[Any]) -> Check:
    """One of ``choices``."""
    allowed = tuple(choices)
    return Check(f"one of {list(allowed)}", lambda value: value in allowed, choices=allowed)


def boolean() -> Check:
    """``True`` or ``False`` (a numpy bool too)."""
    return Check("True or False", lambda value: isinstance(value, (bool, np.bool_)))


def optional(check: Check) -> Check:
    """``None``, or what ``check`` allows."""
    convert = check.convert and (lambda value: None if value is None else check.convert(value))
    return Check(f"None or {check.allowed}", lambda value: value is None or check.accepts(value), convert=convert)


def _items(value: Any, n: int) -> list[Any] | None:
    """The ``n`` elements of a sequence (a numpy array too), or ``None`` for anything else."""
    if isinstance(value, (str, bytes, Mapping)):
        return None
    try:
        items = list(value)
    except TypeError:
        return None
    return items if len(items) == n else None


def sequence(check: Check, n: int | None = None, *, per: type[Enum] | None = None, what: str = "") -> Check:
    """``n`` values (or one per member of the enum ``per``, in its order), each allowed by ``check``.

    ``what`` names the values in the text (``"(x, y, theta)"``) instead of their count.
    """
    labels = tuple(m.name.lower() for m in per) if per is not None else ()
    count = len(labels) if per is not None else n
    assert count is not None, "sequence() needs n or per"
    head = what or f"{count} values" + (f" (one per {per.__name__})" if per is not None else "")

    def accepts(value: Any) -> bool:
        items = _items(value, count)
        return items is not None and all(check.accepts(v) for v in items)

    return Check(f"{head}, each {check.allowed}", accepts, items=check if labels else None, labels=labels)


def pair(check: Check) -> Check:
    """``(min, max)`` with ``min <= max``, each allowed by ``check``."""

    def accepts(value: Any) -> bool:
        items = _items(value, 2)
        return items is not None and all(check.accepts(v) for v in items) and items[0] <= items[1]

    return Check(f"(min, max) with min <= max, each {check.allowed}", accepts, convert=tuple)


def names(choices: Iterable[str], *, empty: bool = True) -> Check:
    """Distinct names from ``choices`` (stored as a tuple); at least one unless ``empty``."""
    allowed = tuple(choices)

    def accepts(value: Any) -> bool:
        if isinstance(value, str):
            return False
        try:
            given = list(value)
        except TypeError:
            return False
        return all(v in allowed for v in given) and len(set(given)) == len(given) and (empty or bool(given))

    text = f"{'' if empty else 'one or more '}distinct names from {list(allowed)}"
    return Check(text, accepts, choices=allowed, convert=tuple)


def instance(cls: type) -> Check:
    """An instance of ``cls`` (a runtime-checkable ``Protocol`` too)."""
    return Check(f"a {cls.__name__}", lambda value: isinstance(value, cls))


def config(cls: type) -> Check:
    """A ``cls`` (a configuration dataclass), or a dict of its settings (made into one)."""

    def convert(value: Any) -> Any:
        return cls(**value) if isinstance(value, Mapping) else value

    allowed = f"a {cls.__name__} or a dict of its settings"
    return Check(allowed, lambda value: isinstance(value, (cls, Mapping)), convert=convert)


# ------------------------------------------------------------------ fields and rules
@dataclass(frozen=True)
class Setting:
    """What a field of a configuration declares beside its type and default (its ``metadata``).

    Attributes:
        doc: what it is, one paragraph (reStructuredText markup allowed).
        unit: its unit (``"m"``, ``"m/s"``, ``"deg"``; ``None``: dimensionless or not a quantity).
        check: what values it allows (``None``: any).
    """

    doc: str
    unit: str | None = None
    check: Check | None = None


def setting(
    default: Any = dataclasses.MISSING,
    *,
    doc: str,
    unit: str | None = None,
    check: Check | None = None,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with its :class:`Setting`: ``dataclasses.field(default=..., metadata=...)``."""
    metadata = {_KEY: Setting(doc, unit, check)}
    return dataclasses.field(default=default, default_factory=default_factory, metadata=metadata)


@dataclass(frozen=True)
class Rule:
    """A constraint between fields: ``holds(obj)`` must be true, else ``field`` is refused as not ``allowed``.

    ``Rule("slow_distance", "> stop_distance", lambda s: s.slow_distance > s.stop_distance)``; the fields
    that ``allowed`` names are listed with their values in the error.
    """

    field: str
    allowed: str
    holds: Callable[[Any], bool]


def settings_of(cls: type) -> dict[str, Setting]:
    """Each field of dataclass ``cls`` declared with :func:`setting` → its :class:`Setting`, in field order."""
    return {f.name: f.metadata[_KEY] for f in dataclasses.fields(cls) if _KEY in f.metadata}


def setting_names(cls: type) -> tuple[str, ...]:
    """The public fields of dataclass ``cls`` its constructor takes (names starting with ``_`` are internal)."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_"))


def _unit(unit: str | None) -> str:
    return f" [{unit}]" if unit else ""


_SHOWN = reprlib.Repr()
for _attr in ("maxlist", "maxtuple", "maxdict", "maxset", "maxfrozenset", "maxdeque", "maxarray"):
    setattr(_SHOWN, _attr, 20)
_SHOWN.maxlevel, _SHOWN.maxstring, _SHOWN.maxlong, _SHOWN.maxother = 4, 400, 60, 400


def shown(value: Any) -> str:
    """``repr(value)`` as an error message shows it: shortened where it is long or deep (a list of a million
    values, an array nested 500 deep), so that a message stays one readable line."""
    try:
        return _SHOWN.repr(value)
    except Exception:  # a value whose repr fails
        return f"<{type(value).__name__}>"


def check_names(owner: str, given: Iterable[str], allowed: Iterable[str], kind: str = "setting") -> None:
    """Raise :class:`SettingError` for the first of ``given`` that is not in ``allowed``, listing ``allowed``:
    ``<owner> <kind> '<name>' is unknown; allowed: [...]`` (``kind``: what the names are, a protocol's "key")."""
    valid = sorted(allowed)
    for name in given:
        if name not in valid:
            raise SettingError(f"{owner} {kind} {name!r} is unknown; allowed: {valid}")


def invalid(where: str, value: Any, allowed: str, unit: str | None = None) -> SettingError:
    """The error of a value refused at ``where``, in the one style of every setting: ``<where>=<value> is
    invalid; allowed: <allowed> [<unit>]`` (the value shortened, :func:`shown`). :func:`validate` raises it for a
    :class:`Check`; a refusal that no single value's check decides (a label used twice) raises it directly."""
    return SettingError(f"{where}={shown(value)} is invalid; allowed: {allowed}{_unit(unit)}")


def validate(where: str, value: Any, check: Check, unit: str | None = None) -> Any:
    """``value`` in its stored form if ``check`` allows it, else :class:`SettingError` naming ``where`` and the value.

    ``where`` is the setting's name in the message (``"RobotConfig.radius"``); a refused element of a
    :func:`sequence` with labels is named by its label (``"AwarenessConfig.state_yield[walking]"``).
    """
    if check.accepts(value):
        return check.convert(value) if check.convert else value
    items = _items(value, len(check.labels)) if check.items is not None else None
    if items is not None:
        label, item = next((lb, v) for lb, v in zip(check.labels, items, strict=True) if not check.items.accepts(v))
        raise invalid(f"{where}[{label}]", item, check.items.allowed, unit)
    raise invalid(where, value, check.allowed, unit)


def _check(obj: Any, cls: type, declared: Mapping[str, Setting], rules: Sequence[Rule]) -> None:
    for name, s in declared.items():
        if s.check is not None:
            value = getattr(obj, name)
            stored = validate(f"{cls.__name__}.{name}", value, s.check, s.unit)
            if stored is not value:
                object.__setattr__(obj, name, stored)
    fields = tuple(declared)
    for r in rules:
        if not r.holds(obj):
            others = [n for n in fields if n != r.field and re.search(rf"\b{n}\b", r.allowed)]
            given = ", ".join(f"{n}={shown(getattr(obj, n))}" for n in others)
            value = getattr(obj, r.field)
            raise invalid(f"{cls.__name__}.{r.field}", value, r.allowed + (f" ({given})" if given else ""))


def checked_init(
    cls: T | None = None,
    *,
    rules: Sequence[Rule] = (),
    derive: Callable[[Any], Mapping[str, Any]] | None = None,
) -> Any:
    """Class decorator for a dataclass: a checked constructor.

    An unknown keyword argument raises :class:`SettingError` listing the fields (a dataclass's own
    constructor raises a bare ``TypeError`` that does not say which names exist); after construction
    (and the class's own ``__post_init__``, if any) every field's :class:`Check` runs, in field order,
    storing the value in its converted form, then the cross-field ``rules``. Use it bare
    (``@checked_init``) or with rules (``@checked_init(rules=[Rule(...)])``). ``derive``, a function of
    the checked configuration, gives fields whose values follow from others (``{"world": ...}``, a named
    robot's ``world``); they are stored last, after the rules.
    """

    def decorate(cls: T) -> T:
        init: Callable[..., None] = cls.__init__  # type: ignore[misc]
        allowed = setting_names(cls)
        declared = settings_of(cls)
        for r in rules:
            assert r.field in declared, f"{cls.__name__}: rule on unknown field {r.field!r}"

        @functools.wraps(init)
        def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
            check_names(cls.__name__, kwargs, allowed)
            init(self, *args, **kwargs)
            _check(self, cls, declared, rules)
            for name, value in (derive(self) if derive is not None else {}).items():
                assert name in declared, f"{cls.__name__}: derived value of unknown field {name!r}"
                object.__setattr__(self, name, value)

        cls.__init__ = __init__  # type: ignore[misc]
        cls._setting_rules = tuple(rules)  # type: ignore[attr-defined]  # for markdown()
        return cls

    return decorate if cls is None else decorate(cls)


# ------------------------------------------------------------------ docs/settings.md
def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        return repr(f.default)
    factory = f.default_factory
    return f"{factory.__name__}()" if isinstance(factory, type) else repr(factory())  # type: ignore[misc]


_ROLE = re.compile(r"(?::\w+:`~?([^`]+)`|``([^`]+)``)")


def plain(text: str) -> str:
    """Documentation text without its reStructuredText markup (``code``, :role:`target`): the command line's help."""
    return _ROLE.sub(lambda m: m.group(1) or m.group(2), text)


def _cell(text: str) -> str:
    """Documentation text as a Markdown table cell: markup as code spans, ``|`` escaped."""
    return _ROLE.sub(lambda m: f"`{m.group(1) or m.group(2)}`", text).replace("|", "\\|").replace("\n", " ")


def markdown(classes: Sequence[type]) -> str:
    """``docs/settings.md``: a table per configuration class (field, type, default, unit, allowed, doc)."""
    lines = [
        "<!-- Generated by `python -m hybridnav.settings > docs/settings.md`; do not edit by hand. -->",
        "",
        "# Settings",
        "",
        "Every configuration, its fields, their defaults, units and allowed values, generated from the fields'",
        "declarations (`hybridnav.settings.setting`). A value a field does not allow, or a misspelled field, is",
        "refused when the configuration is made, naming the field, the value and what is allowed.",
        "",
        " · ".join(f"[`{cls.__name__}`](#{cls.__name__.lower()})" for cls in classes),
    ]
    for cls in classes:
        rules: dict[str, list[str]] = {}
        for r in getattr(cls, "_setting_rules", ()):
            rules.setdefault(r.field, []).append(r.allowed)
        first = (cls.__doc__ or "").strip().splitlines()[0]
        lines += ["", f"## `{cls.__name__}`", "", f"`{cls.__module__}`: {_cell(first)}", ""]
        lines += ["| field | type | default | unit | allowed | doc |", "|---|---|---|---|---|---|"]
        declared = settings_of(cls)
        for f in dataclasses.fields(cls):
            if f.name not in declared:
                continue
            s = declared[f.name]
            allowed = "; ".join(([s.check.allowed] if s.check else []) + rules.get(f.name, [])) or "any"
            cells = [f"`{f.name}`", f"`{f.type}`", f"`{_default(f)}`", s.unit or "", allowed, s.doc]
            lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join([*lines, ""])


def registered() -> list[type]:
    """The configuration classes of the :data:`ENTRY_POINT_GROUP` entry points, by name."""
    return sorted((ep.load() for ep in entry_points(group=ENTRY_POINT_GROUP)), key=lambda cls: cls.__name__)


if __name__ == "__main__":
    print(markdown(registered()), end="")

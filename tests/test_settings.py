"""The settings layer: each constraint accepts and refuses, one error style, every configuration uses it.

``docs/settings.md`` is generated from the declarations; a test fails when it is stale.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import math
from enum import IntEnum
from pathlib import Path

import numpy as np
import pytest

from hybridnav.settings import (
    Rule,
    SettingError,
    boolean,
    checked_init,
    config,
    instance,
    integer,
    markdown,
    names,
    number,
    one_of,
    optional,
    pair,
    registered,
    sequence,
    setting,
    settings_of,
    validate,
)

ROOT = Path(__file__).resolve().parents[1]


class Colour(IntEnum):
    RED = 0
    GREEN = 1


@checked_init
@dataclasses.dataclass(frozen=True)
class Inner:
    """A nested configuration."""

    size: int = setting(1, check=integer(ge=1), doc="a size")


@checked_init(rules=[Rule("high", "> low", lambda c: c.high > c.low)])
@dataclasses.dataclass(frozen=True)
class Demo:
    """A configuration of every kind of field."""

    low: float = setting(0.5, unit="m", check=number(ge=0), doc="the low end")
    high: float = setting(1.0, unit="m", check=number(gt=0, inf=True), doc="the high end")
    mode: str = setting("a", check=one_of(("a", "b")), doc="the mode")
    levels: tuple[float, ...] = setting((0.1, 0.2), check=sequence(number(ge=0, le=1), per=Colour), doc="per colour")
    span: tuple[int, int] = setting((1, 2), check=pair(integer(ge=1)), doc="a range")
    tags: tuple[str, ...] = setting((), check=names(("x", "y")), doc="tags")
    inner: Inner = setting(default_factory=Inner, check=config(Inner), doc="the nested one")
    free: str = setting("anything", doc="no constraint")


# ------------------------------------------------------------------ the constraints
@pytest.mark.parametrize(
    ("check", "good", "bad", "allowed"),
    [
        (number(gt=0), [1, 0.5, np.float64(2.0)], [0, -1, math.inf, math.nan, True, "1", None], "a finite number > 0"),
        (number(ge=0), [0, 3.5], [-0.1, math.inf], "a finite number >= 0"),
        (number(le=0), [0, -2], [0.1], "a finite number <= 0"),
        (number(gt=0, le=360), [360, 1e-3], [0, 360.5], "a finite number in (0, 360]"),
        (number(ge=0, lt=1), [0, 0.99], [1, -0.1], "a finite number in [0, 1)"),
        (number(gt=0, inf=True), [math.inf, 2], [0, math.nan, -math.inf], "a number > 0 (math.inf allowed)"),
        (number(), [-1e9, 0, 1], [math.nan, math.inf, "x"], "a finite number"),
        (integer(ge=1), [1, np.int64(3)], [0, 1.0, True, "2"], "an integer >= 1"),
        (integer(ge=0, le=10), [0, 10], [-1, 11], "an integer in 0..10"),
        (one_of(("a", "b")), ["a", "b"], ["c", None, 1], "one of ['a', 'b']"),
        (boolean(), [True, False, np.bool_(True)], [1, 0, "yes", None], "True or False"),
        (optional(number(gt=0)), [None, 1.0], [0, "x"], "None or a finite number > 0"),
        (sequence(number(), 2, what="(x, y)"), [(1, 2), [0.0, 3.0], np.zeros(2)], [(1,), (1, 2, 3), "ab", 5], "(x, y)"),
        (sequence(boolean(), per=Colour), [(True, False)], [(True,), (1, 0)], "2 values (one per Colour), each True"),
        (pair(number(ge=0)), [(0, 0), (1, 2), [1, 2]], [(2, 1), (-1, 1), (1,), 3], "(min, max) with min <= max"),
        (names(("x", "y")), [(), ["x"], ("y", "x")], [("x", "x"), ("z",), "x", 3], "distinct names from ['x', 'y']"),
        (names(("x",), empty=False), [("x",)], [()], "one or more distinct names from ['x']"),
        (instance(Inner), [Inner()], [{"size": 2}, None], "a Inner"),
        (config(Inner), [Inner(), {"size": 2}], [None, 3], "a Inner or a dict of its settings"),
    ],
)
def test_a_constraint_accepts_refuses_and_says_what_it_allows(check, good, bad, allowed):
    assert allowed in check.allowed
    for value in good:
        assert check.accepts(value), value
    for value in bad:
        assert not check.accepts(value), value
        with pytest.raises(SettingError) as info:
            validate("Owner.field", value, check, "m")
        expected = f"Owner.field={value!r} is invalid; allowed: {check.allowed} [m]"
        if check.items is not None and len(value) == len(check.labels):  # the first refused element, by its label
            label, item = next((lb, v) for lb, v in zip(check.labels, value, strict=True) if not check.items.accepts(v))
            expected = f"Owner.field[{label}]={item!r} is invalid; allowed: {check.items.allowed} [m]"
        assert str(info.value) == expected


def test_the_error_names_the_field_the_value_and_what_is_allowed():
    with pytest.raises(SettingError, match=r"^Demo\.low=-1\.0 is invalid; allowed: a finite number >= 0 \[m\]$"):
        Demo(low=-1.0)
    with pytest.raises(SettingError, match=r"^Demo\.mode='c' is invalid; allowed: one of \['a', 'b'\]$"):
        Demo(mode="c")
    # an element of a per-enum sequence is named by its label
    with pytest.raises(SettingError, match=r"^Demo\.levels\[green\]=1\.5 is invalid; allowed: a finite number in"):
        Demo(levels=(0.0, 1.5))
    # a cross-field rule names the other field and its value
    with pytest.raises(SettingError, match=r"^Demo\.high=0\.25 is invalid; allowed: > low \(low=0\.5\)$"):
        Demo(high=0.25)
    # the nested configuration's own error
    with pytest.raises(SettingError, match=r"^Inner\.size=0 is invalid"):
        Demo(inner={"size": 0})
    assert issubclass(SettingError, ValueError)


def test_a_misspelled_setting_lists_the_valid_ones():
    with pytest.raises(SettingError, match=r"Demo setting 'lwo' is unknown; allowed: \['free', 'high', .*'low'"):
        Demo(lwo=1.0)


def test_accepted_values_are_stored_in_their_converted_form():
    d = Demo(span=[1, 3], tags=["y"], inner={"size": 4})
    assert d.span == (1, 3) and d.tags == ("y",) and d.inner == Inner(4)
    assert Demo().inner is not Demo().inner and Demo() == Demo()
    assert dataclasses.replace(Demo(), low=0.75).low == 0.75
    with pytest.raises(SettingError, match=r"Demo\.high"):
        dataclasses.replace(Demo(), low=2.0)


def test_settings_of_and_markdown_describe_the_fields():
    declared = settings_of(Demo)
    assert list(declared) == [f.name for f in dataclasses.fields(Demo)]
    assert declared["low"].unit == "m" and declared["free"].check is None
    text = markdown([Demo])
    assert "## `Demo`" in text
    assert "| `low` | `float` | `0.5` | m | a finite number >= 0 | the low end |" in text
    assert "| `high` | `float` | `1.0` | m | a number > 0 (math.inf allowed); > low | the high end |" in text
    assert "| `inner` | `Inner` | `Inner()` |  | a Inner or a dict of its settings | the nested one |" in text
    assert "| `free` | `str` | `'anything'` |  | any | no constraint |" in text


# ------------------------------------------------------------------ every configuration
def _checked_classes() -> list[type]:
    """Every class of hybridnav, baselines and eval decorated with ``checked_init`` that declares settings."""
    found = []
    for folder in ("hybridnav", "baselines", "eval"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in tree.body:
                decorators = [d.func if isinstance(d, ast.Call) else d for d in getattr(node, "decorator_list", [])]
                if isinstance(node, ast.ClassDef) and any(getattr(d, "id", "") == "checked_init" for d in decorators):
                    module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
                    cls = getattr(importlib.import_module(module), node.name)
                    if settings_of(cls):
                        found.append(cls)
    return found


CONFIGS = registered()


def test_every_configuration_is_registered_and_declares_every_field():
    """Every configuration is in the hybridnav.settings entry points (docs/settings.md) and documents each field."""
    assert sorted(c.__name__ for c in _checked_classes()) == [c.__name__ for c in CONFIGS], (
        "a configuration is missing from the hybridnav.settings entry points of pyproject.toml "
        "(reinstall with `pip install -e .` after changing them)"
    )
    for cls in CONFIGS:
        assert set(settings_of(cls)) == {n for n in (f.name for f in dataclasses.fields(cls)) if not n.startswith("_")}
        assert "__post_init__" not in vars(cls), f"{cls.__name__}: its checks belong in its fields' declarations"


_CANDIDATES = ("not-a-setting", -1, 0, math.nan, math.inf, -math.inf, 1e12, None, (), 12345, True, 0.5)


@pytest.mark.parametrize(
    ("cls", "name"),
    [(c, n) for c in CONFIGS for n, s in settings_of(c).items() if s.check is not None],
    ids=lambda x: x if isinstance(x, str) else x.__name__,
)
def test_an_invalid_value_of_any_field_raises_the_one_error_naming_it(cls: type, name: str):
    check = settings_of(cls)[name].check
    bad = next(v for v in _CANDIDATES if not check.accepts(v))
    with pytest.raises(SettingError) as info:
        cls(**{name: bad})
    assert str(info.value).startswith(f"{cls.__name__}.{name}") and f"allowed: {check.allowed}" in str(info.value)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_the_defaults_are_valid(cls: type):
    cls()


def test_docs_settings_md_is_generated_from_the_declarations():
    doc = ROOT / "docs" / "settings.md"
    assert doc.read_text(encoding="utf-8") == markdown(CONFIGS), (
        "docs/settings.md is stale: run `python -m hybridnav.settings > docs/settings.md`"
    )

"""Benchmark protocols: a TOML file describing the matrix (planners × cells × episodes), validated and expanded.

A protocol file (``eval/protocols/*.toml``) has these keys, and no others::

    name = "quick"                  # what the protocol is called (report, store)
    description = "..."             # optional, free text
    base_seed = 2021                # integer >= 0; every episode's seed derives from it
    timeout = 180.0                 # [s] an episode's time limit (simulated time), in TIMEOUT_RANGE
    planners = ["mpc", "ompl"]      # planner names (see hybridnav.planners.make_planner), or tables with settings:
    # planners = [{ name = "mpc", label = "mpc-h12", horizon = 12 }, "ompl"]
    # a composition's local planner takes its settings in `local`:
    # { name = "ompl+mpc", label = "ompl+mpc-ipopt", local = { solver = "ipopt" } }
    metrics = "all"                 # or a list of eval.metrics.METRICS names

    [[cells]]                       # one cell: a scenario, a task and a number of episodes
    label = "random"                # unique; names the cell in rows, keys and figures
    scenario = "random"             # hybridnav.scenarios.SCENARIOS
    task = "navigation"             # hybridnav.tasks.TASKS
    episodes = 500                  # integer in 1..MAX_EPISODES
    fixed = false                   # the map's fixed start and goal (qualitative figures)
    planners = ["ompl+mpc"]         # optional: this cell's planners instead of the protocol's (names, labels, tables);
    # a planner selected that no cell lists (select(planners=...), --planners) runs in this cell too
    description = "..."             # optional
    [cells.params]                  # passed to hybridnav.scenarios.make (map, n_pedestrians, speed, ...)
    n_pedestrians = 20
    robot = "walking"               # optional: a named robot (hybridnav.sim.robot.ROBOT_PROFILES); else the paper's

A cell's ``params.robot`` names the robot it runs (``"walking"``: 1.2 m/s, the accelerations of a real base;
``"paper"`` or none: the paper's 0.22 m/s robot); like every parameter it is checked when the file is loaded,
recorded in the store's metadata (:meth:`Protocol.to_dict`) and part of :attr:`Protocol.hash`.

A planner with settings is a table: ``name`` (what
:func:`~hybridnav.planners.make_planner` gets), ``label`` (what it is called
in rows, keys, tables and figures; required with settings, and not the name
of a planner) and its settings, checked against the planner's own before
anything runs (:func:`eval.runner.usable_planners`: a misspelled setting is
an error listing the valid ones). A label defined once may be used by name
elsewhere in the file. Settings are part of :attr:`Protocol.hash`.

:func:`load` reads and validates a file (or a built-in protocol by name) and
raises ``ValueError`` (a :class:`~hybridnav.settings.SettingError`, in the settings' one style) naming the
file, the key and the allowed values for anything wrong, before anything runs. :func:`select` turns a protocol into
its deterministic sequence of :class:`EpisodeSpec`, generated lazily
(:func:`expand`: the same as a list). An episode's seed depends only on
``(base_seed, cell label, episode index)`` (:func:`episode_seed`), never on
the planner, the worker count or the backend: every planner faces the
identical situation, and the first ``n`` episodes of a cell are the same
whatever its episode count.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import re
import tomllib
import zlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eval.metrics import METRICS
from hybridnav import scenarios
from hybridnav.planners import Planner, available_planners, composition, make_planner
from hybridnav.settings import (
    Check,
    Setting,
    SettingError,
    check_names,
    integer,
    invalid,
    number,
    one_of,
    validate,
)
from hybridnav.sim.rosmap import map_digest
from hybridnav.tasks import TASKS

__all__ = [
    "BUILTIN_PROTOCOLS",
    "MAX_CELLS",
    "MAX_DEPTH",
    "MAX_EPISODES",
    "MAX_FILE_BYTES",
    "TIMEOUT_RANGE",
    "Cell",
    "EpisodeSpec",
    "Episodes",
    "PlannerDef",
    "Protocol",
    "add_planners",
    "builtin_path",
    "episode_seed",
    "expand",
    "load",
    "parse",
    "parse_planners_text",
    "planner_defs",
    "planners_text",
    "select",
    "validate_planner_name",
]

BUILTIN_PROTOCOLS = ("quick", "paper", "agents", "real")
"""Protocols shipped in ``eval/protocols/`` (load them by name)."""
TIMEOUT_RANGE = (1.0, 3600.0)
"""[s] the allowed range of a protocol's ``timeout``: at least ten control steps, at most an hour of simulated time."""
MAX_EPISODES = 100_000
"""The most episodes a cell may have (the paper's cells have 500)."""
MAX_CELLS = 1_000
"""The most cells a protocol may have (each is checked by making its first scenario when the file is loaded)."""
MAX_FILE_BYTES = 10_000_000
"""[bytes] the largest protocol file :func:`load` reads (the paper's is 5 KB)."""

# Scenario parameters a protocol may set: the plain fields of ScenarioParams. ``task`` and ``fixed`` are cell
# keys; ``world`` and ``task_config`` are configuration objects, not plain values.
_PARAM_KEYS = tuple(
    f.name
    for f in dataclasses.fields(scenarios.ScenarioParams)
    if f.name not in ("task", "fixed", "world", "task_config")
)
_LABEL = re.compile(r"^[A-Za-z0-9_.-]+$")
_PLANNER_LABEL = re.compile(r"^[A-Za-z0-9_.+@-]+$")
_PLANNER_TABLE = "{ name = <planner name>, label = <its label>, <setting> = <value>, ... }"
_LIST = f"comma-separated planner names and tables {_PLANNER_TABLE}"


def _named(allowed: str, pattern: re.Pattern[str]) -> Check:
    return Check(allowed, lambda value: isinstance(value, str) and bool(pattern.match(value)))


_TEXT = Check("a string", lambda value: isinstance(value, str))
_PLANNERS = Check(
    f"a non-empty list of planner names or tables {_PLANNER_TABLE}",
    lambda value: isinstance(value, list) and bool(value) and all(isinstance(v, (str, Mapping)) for v in value),
)
_TOP_KEYS = {
    "name": Setting("the protocol's name", check=_named("letters, digits, '_', '-', '.'", _LABEL)),
    "description": Setting("free text (optional)", check=_TEXT),
    "base_seed": Setting("the root of every episode's seed", check=integer(ge=0)),
    "timeout": Setting(
        "an episode's time limit (simulated)", unit="s", check=number(ge=TIMEOUT_RANGE[0], le=TIMEOUT_RANGE[1])
    ),
    "planners": Setting("the cells' planners, unless a cell lists its own", check=_PLANNERS),
    "metrics": Setting(
        "the metric columns to store (optional; default all)",
        check=Check(
            f'"all" or a list of names from {list(METRICS)}',
            lambda value: value == "all" or (isinstance(value, list) and all(isinstance(m, str) for m in value)),
        ),
    ),
    "cells": Setting(
        "the matrix's cells",
        check=Check(
            "a non-empty array of [[cells]] tables",
            lambda value: isinstance(value, list) and bool(value) and all(isinstance(c, Mapping) for c in value),
        ),
    ),
}
"""A protocol's keys: what each is and allows (:class:`~hybridnav.settings.Setting`), as a configuration's fields."""
_CELL_KEYS = {
    "label": Setting(
        "the cell's unique name",
        check=_named("letters, digits, '_', '-', '.' (it is part of the episode keys)", _LABEL),
    ),
    "scenario": Setting("the scenario", check=one_of(scenarios.SCENARIOS)),
    "task": Setting("the task", check=one_of(TASKS)),
    "episodes": Setting("episodes per planner", check=integer(ge=1, le=MAX_EPISODES)),
    "fixed": Setting(
        "the map's fixed start and goal (optional)",
        check=Check("true or false", lambda value: isinstance(value, bool)),
    ),
    "params": Setting(
        "the scenario's parameters (optional)",
        check=Check(f"a table with keys from {list(_PARAM_KEYS)}", lambda value: isinstance(value, Mapping)),
    ),
    "planners": Setting("this cell's planners instead of the protocol's (optional)", check=_PLANNERS),
    "description": Setting("free text (optional)", check=_TEXT),
}
"""A cell's keys, as :data:`_TOP_KEYS`."""
_REQUIRED_TOP = ("name", "base_seed", "timeout", "planners", "cells")
_REQUIRED_CELL = ("label", "scenario", "task", "episodes")


@dataclass(frozen=True)
class PlannerDef:
    """A planner of a protocol: what :func:`~hybridnav.planners.make_planner` makes, and the label it goes by.

    Attributes:
        label: what the planner is called in episode keys, rows, tables and figures.
        name: the planner's name as :func:`~hybridnav.planners.make_planner` takes it.
        settings: keyword arguments of its constructor (``{}``: its defaults).
    """

    label: str
    name: str
    settings: Mapping[str, Any] = field(default_factory=dict)

    def make(self) -> Planner:
        """A new planner of this definition."""
        return make_planner(self.name, **_tuples(self.settings))

    def to_data(self) -> str | dict[str, Any]:
        """A plain name when there is nothing else to say, else the protocol table ``{name, label, settings...}``."""
        if self.label == self.name and not self.settings:
            return self.name
        return {"name": self.name, "label": self.label, **copy.deepcopy(dict(self.settings))}


@dataclass(frozen=True)
class Cell:
    """One cell of the matrix: a scenario and task, run ``episodes`` times by each of its planners.

    Attributes:
        label: unique name of the cell (rows' ``cell`` column).
        scenario: scenario name (:data:`hybridnav.scenarios.SCENARIOS`).
        task: task name (:data:`hybridnav.tasks.TASKS`).
        episodes: episodes per planner, >= 1.
        fixed: use the map's fixed start and goal (same situation in every episode but the crowd's seed).
        params: further keyword arguments of :func:`hybridnav.scenarios.make`.
        planners: this cell's planners; ``None``: the protocol's.
        description: free text.
        map_sha256: for a ROS map, SHA-256 of its yaml and image files when the cell was made
            (:func:`hybridnav.sim.rosmap.map_digest`; part of :attr:`Protocol.hash`); ``None`` for a
            built-in map, whose contents are code.
    """

    label: str
    scenario: str
    task: str
    episodes: int
    fixed: bool = False
    params: Mapping[str, Any] = field(default_factory=dict)
    planners: tuple[str, ...] | None = None
    description: str = ""
    map_sha256: str | None = None

    @property
    def map(self) -> str:
        """The map's name or path as given (``"open"`` by default)."""
        return str(self.params.get("map", "open"))

    def __post_init__(self) -> None:
        if self.map_sha256 is None and self.map.endswith((".yaml", ".yml")):
            object.__setattr__(self, "map_sha256", map_digest(self.map))

    def scenario_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`hybridnav.scenarios.make` besides the seed."""
        return {"task": self.task, "fixed": self.fixed, **_tuples(self.params)}

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "label": self.label,
            "scenario": self.scenario,
            "task": self.task,
            "episodes": self.episodes,
            "fixed": self.fixed,
            "params": copy.deepcopy(dict(self.params)),
        }
        if self.map_sha256 is not None:
            out["map_sha256"] = self.map_sha256
        if self.planners is not None:
            out["planners"] = list(self.planners)
        if self.description:
            out["description"] = self.description
        return out


@dataclass(frozen=True)
class Protocol:
    """A validated benchmark protocol (see the module docstring for the file format).

    Attributes:
        name: the protocol's name.
        base_seed: root of every episode's seed.
        timeout: an episode's time limit [s] (simulated).
        planners: the default planner list of the cells.
        metrics: metric columns to store (names of :data:`eval.metrics.METRICS`).
        cells: the matrix's cells, in file order.
        path: the file it was read from, or the built-in name.
        description: free text.
        configured: the planners that go by a label or have settings (each label once); every other
            planner label is a plain planner name.
    """

    name: str
    base_seed: int
    timeout: float
    planners: tuple[str, ...]
    metrics: tuple[str, ...]
    cells: tuple[Cell, ...]
    path: str = ""
    description: str = ""
    configured: tuple[PlannerDef, ...] = ()

    def definition(self, label: str) -> PlannerDef:
        """What the planner ``label`` is: its configured definition, else the plain planner of that name."""
        return next((d for d in self.configured if d.label == label), PlannerDef(label, label))

    def cell_planners(self, cell: Cell) -> tuple[str, ...]:
        """The planners of ``cell``: its own list, else the protocol's."""
        return cell.planners if cell.planners is not None else self.planners

    @property
    def all_planners(self) -> tuple[str, ...]:
        """Every planner some cell runs, in first-use order."""
        return tuple(dict.fromkeys(p for c in self.cells for p in self.cell_planners(c)))

    def to_dict(self) -> dict[str, Any]:
        """The protocol as plain data (JSON-serialisable), as stored in the results store's metadata."""
        cells = [c.to_dict() for c in self.cells]
        for cell in cells:
            if "planners" in cell:
                cell["planners"] = [self.definition(p).to_data() for p in cell["planners"]]
        return {
            "name": self.name,
            "path": self.path,
            "description": self.description,
            "base_seed": self.base_seed,
            "timeout": self.timeout,
            "planners": [self.definition(p).to_data() for p in self.planners],
            "metrics": list(self.metrics),
            "cells": cells,
        } | ({"configured": [d.to_data() for d in self.configured]} if self.configured else {})

    @property
    def hash(self) -> str:
        """SHA-256 (hex, 16 digits) of what decides an episode's result.

        That is the name, base seed, timeout, metric list, and each cell's
        label, scenario, task, ``fixed``, params and, for a ROS map, the
        contents of its yaml and image files (``Cell.map_sha256``, read when
        the protocol was loaded) in place of its path, so that a copied protocol folder resumes its
        store: not the episode counts or planner lists, so that a run may grow
        in the same store (more episodes, more planners, planner tables too) and stay comparable. What a
        configured planner's label stands for is checked by the store instead, label by label
        (:meth:`eval.store.Store.create`): a stored episode of ``mpc-h12`` is never resumed with other
        settings, and a new label may join.
        """
        cells = []
        for c in self.cells:
            cell: dict[str, Any] = {"label": c.label, "scenario": c.scenario, "task": c.task, "fixed": c.fixed}
            cell["params"] = dict(c.params)
            if c.map_sha256 is not None:  # only then: the hash of a protocol on built-in maps stays what it was
                cell["map_sha256"] = c.map_sha256
                del cell["params"]["map"]  # its contents are the digest; where the files lie is not the situation
            cells.append(cell)
        situations = {
            "name": self.name,
            "base_seed": self.base_seed,
            "timeout": self.timeout,
            "metrics": list(self.metrics),
            "cells": cells,
        }
        text = json.dumps(situations, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to run: a planner on a cell's situation with a seed. Plain data, picklable.

    Attributes:
        key: ``"<planner>|<cell>|<episode>"``, unique in a protocol.
        planner: the planner's label (its name, unless the protocol configured it).
        cell: the cell's label.
        scenario, task, fixed, params: what :func:`hybridnav.scenarios.make` gets.
        episode: index within the cell, from 0.
        seed: the scenario's seed (:func:`episode_seed`).
        timeout: the episode's time limit [s].
        metrics: metric columns to store.
        definition: what the planner is (:class:`PlannerDef`; its label is ``planner``).
    """

    key: str
    planner: str
    cell: str
    scenario: str
    task: str
    fixed: bool
    params: Mapping[str, Any]
    episode: int
    seed: int
    timeout: float
    metrics: tuple[str, ...]
    definition: PlannerDef

    @property
    def map(self) -> str:
        return str(self.params.get("map", "open"))

    def make_scenario(self) -> scenarios.Scenario:
        """The episode's scenario (the same object for every planner)."""
        return scenarios.make(self.scenario, seed=self.seed, task=self.task, fixed=self.fixed, **_tuples(self.params))


def episode_seed(base_seed: int, label: str, index: int) -> int:
    """The seed of episode ``index`` of cell ``label``: a function of these three only (uint32)."""
    seq = np.random.SeedSequence([int(base_seed), zlib.crc32(label.encode()), int(index)])
    return int(seq.generate_state(1)[0])


def builtin_path(name: str) -> Path:
    """The file of a built-in protocol (``quick``, ``paper``)."""
    return Path(__file__).with_name("protocols") / f"{name}.toml"


def load(source: str | Path) -> Protocol:
    """Read and validate a protocol: a built-in name (``quick``, ``paper``) or a ``.toml`` path.

    Raises ``ValueError`` naming the file, the key and the allowed values.
    """
    text = str(source)
    if text in BUILTIN_PROTOCOLS and not Path(text).exists():
        path, label = builtin_path(text), text
    else:
        path, label = Path(source), str(source)
        if not path.is_file():
            raise ValueError(
                f"protocol {label!r} not found; allowed: one of {list(BUILTIN_PROTOCOLS)} or a path to a .toml file"
            )
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ValueError(
                f"{path}: {path.stat().st_size} bytes is too large; allowed: a protocol of at most {MAX_FILE_BYTES}"
            )
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start}); allowed: a TOML file") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: not valid TOML: {err}") from None
    except RecursionError:
        raise ValueError(f"{path}: not valid TOML here: its tables or arrays are nested too deeply") from None
    except OSError as err:
        raise ValueError(f"{path}: cannot be read ({err.strerror or err})") from None
    return parse(data, source=label, where=str(path))


MAX_DEPTH = 16
"""The deepest a protocol's tables and arrays may nest (a cell's parameters and a planner's settings need 3)."""


_PLAIN = Check(
    "a string, a number, a boolean, an array or a table (a protocol holds no dates or times)",
    lambda value: isinstance(value, (str, bool, int, float, list, Mapping)),
)


def _plain(value: Any, key: str, where: str, depth: int = 0) -> None:
    """Refuse what a protocol never holds: a TOML date or time (no setting takes one), nesting beyond
    :data:`MAX_DEPTH`; ``key`` names the place (``cells[0].params.map``)."""
    if depth > MAX_DEPTH:
        raise SettingError(f"{where}: {key} is nested more than {MAX_DEPTH} tables or arrays deep; allowed: less")
    validate(f"{where}: {key}", value, _PLAIN)
    if isinstance(value, Mapping):
        for k, v in value.items():
            _plain(v, f"{key}.{k}" if key else str(k), where, depth + 1)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _plain(v, f"{key}[{i}]", where, depth + 1)


def _keys(table: Mapping[str, Any], keys: Mapping[str, Setting], required: Sequence[str], place: str) -> None:
    """Refuse a key of ``table`` that ``keys`` does not declare (listing those) and a ``required`` one missing;
    ``place`` names the table (``"<file>:"``, ``"<file>: cells[0]:"``)."""
    check_names(place, table, keys, kind="key")
    for key in required:
        if key not in table:
            raise SettingError(f"{place} key {key!r} is missing; allowed: {keys[key].check.allowed}")


def _value(table: Mapping[str, Any], keys: Mapping[str, Setting], key: str, place: str, default: Any = None) -> Any:
    """``table[key]`` (``default`` where it is absent), refused unless its :class:`~hybridnav.settings.Setting`
    in ``keys`` allows it: ``<place> <key>=<value> is invalid; allowed: ...``, the settings' one style."""
    setting = keys[key]
    return validate(f"{place} {key}", table.get(key, default), setting.check, setting.unit)


def parse(data: Mapping[str, Any], *, source: str = "<protocol>", where: str | None = None) -> Protocol:
    """Validate protocol data (a parsed TOML document) into a :class:`Protocol`.

    ``source`` is kept as the protocol's ``path``; ``where`` (default
    ``source``) names the file in error messages. Each key's value is checked by its
    :class:`~hybridnav.settings.Setting` (:data:`_TOP_KEYS`, :data:`_CELL_KEYS`) and refused as every setting
    is: ``<file>: <key>=<value> is invalid; allowed: ...`` (:class:`~hybridnav.settings.SettingError`).
    """
    where = where or source
    known: dict[str, PlannerDef] = {}  # every planner label of the file so far → its definition

    if not isinstance(data, Mapping):
        raise SettingError(f"{where}: a protocol must be a table of keys; allowed keys: {sorted(_TOP_KEYS)}")
    _plain(data, "", where)
    top = f"{where}:"
    _keys(data, _TOP_KEYS, _REQUIRED_TOP, top)
    name = _value(data, _TOP_KEYS, "name", top)
    base_seed = _value(data, _TOP_KEYS, "base_seed", top)
    timeout = _value(data, _TOP_KEYS, "timeout", top)
    planners = planner_defs(data["planners"], "planners", known, where)
    metrics_value = _value(data, _TOP_KEYS, "metrics", top, "all")
    if metrics_value == "all":
        metrics = tuple(METRICS)
    else:
        for i, m in enumerate(metrics_value):
            validate(f"{top} metrics[{i}]", m, one_of(METRICS))
        if len(set(metrics_value)) != len(metrics_value):
            raise invalid(f"{top} metrics", metrics_value, "each metric once")
        metrics = tuple(metrics_value)
    raw_cells = _value(data, _TOP_KEYS, "cells", top)
    if len(raw_cells) > MAX_CELLS:
        raise SettingError(f"{where}: key 'cells' has {len(raw_cells)} cells; allowed: at most {MAX_CELLS}")
    cells: list[Cell] = []
    for i, raw in enumerate(raw_cells):
        _keys(raw, _CELL_KEYS, _REQUIRED_CELL, f"{top} cells[{i}]:")
        label = _value(raw, _CELL_KEYS, "label", f"{top} cells[{i}]:")
        if any(c.label == label for c in cells):
            used = [c.label for c in cells]
            raise invalid(f"{top} cells[{i}]: label", label, f"a label not used by another cell (used: {used})")
        at = f"{top} cells[{i}] ({label}):"
        scenario, task = _value(raw, _CELL_KEYS, "scenario", at), _value(raw, _CELL_KEYS, "task", at)
        episodes = _value(raw, _CELL_KEYS, "episodes", at)
        fixed = _value(raw, _CELL_KEYS, "fixed", at, False)
        params = _value(raw, _CELL_KEYS, "params", at, {})
        check_names(f"{at} params:", params, _PARAM_KEYS, kind="key")
        key = f"cells[{i}] ({label}): planners"
        cell_planners = planner_defs(raw["planners"], key, known, where) if "planners" in raw else None
        description = _value(raw, _CELL_KEYS, "description", at, "")
        params = copy.deepcopy(dict(params))
        map_path = params.get("map")
        if isinstance(map_path, str) and map_path.endswith((".yaml", ".yml")) and Path(where).is_file():
            # A ROS map named in a protocol file is relative to that file.
            params["map"] = str((Path(where).parent / map_path).resolve())
        try:  # the parameters' own checks, once per cell, before anything runs (a ROS map's files are read)
            cell = Cell(label, scenario, task, episodes, fixed, params, cell_planners, description)
            scenarios.make(scenario, seed=episode_seed(base_seed, label, 0), **cell.scenario_kwargs())
        except FileNotFoundError as err:  # a ROS map's or a recording's file
            found = f"{err.filename!r} not found; allowed: the path of an existing file" if err.filename else str(err)
            raise SettingError(f"{at} params: {found}") from None
        except (ValueError, TypeError) as err:
            raise SettingError(f"{at} params: {err}") from None
        cells.append(cell)
    description = _value(data, _TOP_KEYS, "description", top, "")
    configured = tuple(d for d in known.values() if d.to_data() != d.label)
    return Protocol(name, base_seed, float(timeout), planners, metrics, tuple(cells), source, description, configured)


def planner_defs(value: Any, key: str, known: dict[str, PlannerDef], where: str = "<protocol>") -> tuple[str, ...]:
    """Validate a protocol's list of planners (names, labels defined before, tables); returns their labels.

    A table ``{ name = ..., label = ..., <settings> }`` (:class:`PlannerDef`) is added to ``known``
    (label → definition), which also resolves plain labels; a label defined twice must be the same
    planner. ``key`` and ``where`` (the file) name the place in error messages (``<where>: <key>[1].label=...``).
    """
    validate(f"{where}: {key}", value, _PLANNERS)
    labels = []
    for i, entry in enumerate(value):
        at = f"{where}: {key}[{i}]"
        if isinstance(entry, str):
            if entry not in known:
                try:
                    validate_planner_name(entry)
                except ValueError as err:
                    raise SettingError(f"{at}: {err}") from None
            labels.append(entry)
            continue
        settings = dict(entry)
        name, label = settings.pop("name", None), settings.pop("label", None)
        if not isinstance(name, str):
            raise invalid(f"{at}.name", name, "a planner name (every planner table needs one)")
        try:
            validate_planner_name(name)
        except ValueError as err:
            raise invalid(f"{at}.name", name, str(err).partition("allowed: ")[2] or str(err)) from None
        if label is None and settings:
            raise invalid(f"{at}.label", label, f"a label for planner {name!r} with settings {sorted(settings)}")
        label = name if label is None else label
        if not isinstance(label, str) or not _PLANNER_LABEL.match(label):
            allowed = "letters, digits, '_', '.', '+', '-', '@' (it is part of the episode keys)"
            raise invalid(f"{at}.label", label, allowed)
        if (label != name or settings) and _is_planner_name(label):
            raise invalid(f"{at}.label", label, f"a label that is not the name of a planner (e.g. '{name}-1')")
        definition = PlannerDef(label, name, settings)
        if known.get(label, definition) != definition:
            raise invalid(at, entry, f"one definition of label {label!r}: it is already {known[label].to_data()!r}")
        known[label] = definition
        labels.append(label)
    if len(set(labels)) != len(labels):
        raise invalid(f"{where}: {key}", value, "each planner once")
    return tuple(labels)


SELECTED = "the selected planners"
"""How errors of :func:`add_planners` name the place (``--planners``, ``run_protocol(planners=...)``)."""


def add_planners(protocol: Protocol, entries: Sequence[str | Mapping[str, Any]]) -> tuple[Protocol, tuple[str, ...]]:
    """``protocol`` with the planner tables among ``entries`` defined (a ``--planners`` list), and the labels.

    ``entries`` are validated as a protocol's ``planners`` list (names, the protocol's labels, tables).
    """
    known = {d.label: d for d in protocol.configured}
    _plain(list(entries), "planners", SELECTED)
    labels = planner_defs(list(entries), "planners", known, where=SELECTED)
    configured = tuple(d for d in known.values() if d.to_data() != d.label)
    return dataclasses.replace(protocol, configured=configured), labels


def parse_planners_text(text: str) -> list[str | dict[str, Any]]:
    """A ``--planners`` value: comma-separated names or labels, and TOML inline tables with settings.

    ``'mpc,{ name = "mpc", label = "mpc-h12", horizon = 12 }'`` → ``["mpc", {"name": "mpc", ...}]``
    (validated by :func:`add_planners`). Inverse of :func:`planners_text`. Nothing is dropped: a table
    whose braces or brackets do not close (or close unopened), a quote left open, or a part that is
    neither a name nor a table raises ``ValueError`` naming the text.
    """
    entries: list[str | dict[str, Any]] = []
    closing = {"{": "}", "[": "]"}
    stack: list[str] = []  # the brackets open at this point
    quote, start = "", 0
    for i, ch in enumerate(text + ","):
        if quote:  # inside a TOML string, brackets and commas are text
            quote = "" if ch == quote and text[i - 1 : i] != "\\" else quote
            continue
        if ch in "\"'" and stack:
            quote = ch
        elif ch in closing:
            stack.append(closing[ch])
        elif ch in "}]":
            if not stack or stack.pop() != ch:
                raise ValueError(f"{SELECTED}: {text!r}: {ch!r} at character {i + 1} closes nothing; allowed: {_LIST}")
        if ch != "," or stack:
            continue
        part, start = text[start:i].strip(), i + 1
        if part.startswith("{"):
            try:
                table = tomllib.loads(f"planner = {part}")["planner"]
            except (tomllib.TOMLDecodeError, RecursionError) as err:
                raise ValueError(
                    f"{SELECTED}: {part!r} is not a TOML inline table ({err}); allowed: {_PLANNER_TABLE}"
                ) from None
            if not isinstance(table, dict):
                raise ValueError(f"{SELECTED}: {part!r} is not a TOML inline table; allowed: {_PLANNER_TABLE}")
            entries.append(table)
        elif part and not re.fullmatch(r"[^\s{}\[\]\"'=]+", part):
            raise ValueError(f"{SELECTED}: {part!r} is neither a planner name nor a table; allowed: {_LIST}")
        elif part:
            entries.append(part)
    if quote or stack:
        open_ = f"a quote {quote}" if quote else f"{len(stack)} bracket(s) ({''.join(stack)[::-1]} missing)"
        raise ValueError(f"{SELECTED}: {text!r} ends with {open_} left open; allowed: {_LIST}")
    return entries


def planners_text(entries: Sequence[str | Mapping[str, Any]]) -> str:
    """Planner entries (names, labels, tables) as one ``--planners`` value (see :func:`parse_planners_text`)."""
    return ",".join(e if isinstance(e, str) else _toml(e) for e in entries)


def _toml(value: Any) -> str:
    """``value`` (a table, list, string, number or bool) as TOML inline text."""
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value)  # a string (TOML basic strings escape as JSON does) or a number


def _is_planner_name(text: str) -> bool:
    try:
        validate_planner_name(text)
    except ValueError:
        return False
    return True


def validate_planner_name(name: str) -> None:
    """Raise ``ValueError`` unless ``name`` is a planner :func:`~hybridnav.planners.make_planner` can resolve.

    Known names are :func:`~hybridnav.planners.available_planners`, compositions
    ``"<global>+<local>"`` of a known global planner and any such name (``"ompl+mpc"``,
    ``"ompl+my_planners:MyPlanner"``), and ``"package.module:ClassName"`` (imported only when the planner is made).
    """
    known = available_planners()
    allowed = (
        f"one of {[n for n in known if not n.endswith('+')]}, a composition "
        f"{[n + '<local>' for n in known if n.endswith('+')]} (<local>: any of these), or 'package.module:ClassName'"
    )
    outer, inner = composition(name)
    if inner:
        if outer + "+" in known:
            validate_planner_name(inner)
            return
        raise ValueError(f"planner {name!r} is unknown; allowed: {allowed}")
    if ":" in name:
        module, _, attr = name.partition(":")
        if module and attr.isidentifier() and all(part.isidentifier() for part in module.split(".")):
            return
        raise ValueError(f"planner {name!r} is malformed; allowed: {allowed}")
    if "+" in name:
        raise ValueError(f"planner {name!r} is unknown; allowed: {allowed}")
    if name in known and not name.endswith("+"):
        return
    raise ValueError(f"planner {name!r} is unknown; allowed: {allowed}")


class Episodes:
    """The episodes :func:`select` chose, generated one at a time: nothing is built before it is asked for.

    ``len`` counts them and ``key in episodes`` tells whether a key
    (``"<planner>|<cell>|<episode>"``) is one of them, both without building
    any; iterating yields the :class:`EpisodeSpec` in a fixed order: cell by
    cell, episode by episode, planner by planner.
    """

    def __init__(self, protocol: Protocol, plan: Sequence[tuple[Cell, tuple[str, ...], range]]):
        self.protocol = protocol
        self._plan = tuple(plan)  # (cell, its selected planners, its episode indices)
        self._by_label = {cell.label: (set(names), indices) for cell, names, indices in self._plan}

    def __len__(self) -> int:
        return sum(len(names) * len(indices) for _, names, indices in self._plan)

    def __contains__(self, key: object) -> bool:
        parts = str(key).rsplit("|", 2)
        if len(parts) != 3:
            return False
        planner, cell, index = parts
        names, indices = self._by_label.get(cell, (set(), range(0)))
        return planner in names and index.isdigit() and int(index) in indices

    def __iter__(self) -> Iterator[EpisodeSpec]:
        p = self.protocol
        for cell, names, indices in self._plan:
            for index in indices:
                seed = episode_seed(p.base_seed, cell.label, index)
                for planner in names:
                    yield EpisodeSpec(
                        key=f"{planner}|{cell.label}|{index}",
                        planner=planner,
                        cell=cell.label,
                        scenario=cell.scenario,
                        task=cell.task,
                        fixed=cell.fixed,
                        params=cell.params,
                        episode=index,
                        seed=seed,
                        timeout=p.timeout,
                        metrics=p.metrics,
                        definition=p.definition(planner),
                    )

    @property
    def planners(self) -> list[str]:
        """The planners of these episodes, in first-use order."""
        return list(dict.fromkeys(name for _, names, indices in self._plan if indices for name in names))


def select(
    protocol: Protocol, *, episodes: int | None = None, planners: Sequence[str] | None = None, first: int = 0
) -> Episodes:
    """The protocol's episodes (or a selection of them), generated lazily; see :class:`Episodes`.

    Args:
        episodes: at most this many episodes per cell (the first ones from ``first`` on: same seeds as the
            full protocol).
        first: the index of each cell's first episode to run (0: from the start). Episode ``i`` has the same
            seed and key whatever ``first`` is, so a selection from 100 on adds to a store of the first 100
            and pairs with other stores' episodes 100 and up; a cell with no more than ``first`` episodes
            runs none.
        planners: run only these of each cell's planners (``None``: all of them); a planner that no cell
            lists (a planner of your own, ``"package.module:ClassName"``, ``"ompl+my_planners:MyPlanner"``, a
            table with settings) joins every cell, those with a planner list of their own too: it is compared
            with each cell's planners everywhere.
    """
    if episodes is not None and (isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1):
        raise ValueError(f"episodes={episodes!r} is invalid; allowed: an integer >= 1 or None")
    validate("first", first, integer(ge=0))
    chosen = None if planners is None else list(dict.fromkeys(planners))
    extra = [] if chosen is None else [p for p in chosen if p not in protocol.all_planners]
    plan = []
    for cell in protocol.cells:
        names = [p for p in protocol.cell_planners(cell) if chosen is None or p in chosen] + extra
        stop = cell.episodes if episodes is None else min(first + episodes, cell.episodes)
        plan.append((cell, tuple(names), range(min(first, stop), stop)))
    return Episodes(protocol, plan)


def expand(
    protocol: Protocol, *, episodes: int | None = None, planners: Sequence[str] | None = None, first: int = 0
) -> list[EpisodeSpec]:
    """The protocol's episodes as a list: ``list(select(...))`` (arguments as :func:`select`).

    Builds every spec at once; :func:`eval.runner.run_protocol` iterates
    :func:`select` instead, so that a large protocol never is in memory whole.
    """
    return list(select(protocol, episodes=episodes, planners=planners, first=first))


def _tuples(params: Mapping[str, Any]) -> dict[str, Any]:
    """TOML arrays as tuples (``start``, ``goal``, ``group_size``, ... are tuples in ScenarioParams)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}

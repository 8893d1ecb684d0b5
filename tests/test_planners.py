"""The planner interface: the Protocol, the registry, loading by "module:Class", "x+y" composition."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav import planners, scenarios
from hybridnav.episode import Episode
from hybridnav.planners import (
    Command,
    Planner,
    ReferencePlanner,
    available_planners,
    make_planner,
    register_planner,
)


@pytest.fixture(autouse=True)
def clean_registry():
    """Leave the planner registry as the test found it."""
    saved = dict(planners._REGISTRY)
    yield
    planners._REGISTRY.clear()
    planners._REGISTRY.update(saved)


class Plain:
    """A planner that inherits nothing: it only has reset and act."""

    def __init__(self, speed: float = 0.1):
        self.speed = speed
        self.info = None

    def reset(self, info) -> None:
        self.info = info

    def act(self, obs) -> Command:
        return Command(self.speed, 0.0)


class NoAct:
    def reset(self, info) -> None:
        pass


class Wrapper:
    """A dummy global planner: hands everything to its local planner."""

    def __init__(self, local, gain: float = 1.0):
        self.local = local
        self.gain = gain

    def reset(self, info) -> None:
        self.local.reset(info)

    def act(self, obs) -> Command:
        return self.local.act(obs)


def test_reference_planner_by_name():
    p = make_planner("reference")
    assert isinstance(p, ReferencePlanner)
    assert isinstance(p, Planner)
    assert "reference" in available_planners()
    assert make_planner("reference", turn_gain=2.0).turn_gain == 2.0


def test_unknown_name_lists_allowed_names():
    with pytest.raises(ValueError, match="nope") as err:
        make_planner("nope")
    message = str(err.value)
    assert "allowed" in message
    for name in available_planners():
        assert repr(name) in message
    assert "package.module:ClassName" in message


def test_load_by_module_and_class():
    assert isinstance(make_planner("hybridnav.planners:ReferencePlanner"), ReferencePlanner)
    p = make_planner(f"{__name__}:Plain", speed=0.2)
    assert isinstance(p, Plain) and p.speed == 0.2


@pytest.mark.parametrize("name", ["hybridnav.no_such_module:X", "hybridnav.planners:NoSuchClass"])
def test_bad_module_or_class_is_a_value_error(name):
    with pytest.raises(ValueError, match="cannot load"):
        make_planner(name)


def test_register_and_overwrite_protection():
    register_planner("plain-test", Plain)
    assert "plain-test" in available_planners()
    assert isinstance(make_planner("plain-test"), Plain)
    assert make_planner("plain-test", speed=0.05).speed == 0.05
    with pytest.raises(ValueError, match="already registered"):
        register_planner("plain-test", ReferencePlanner)
    with pytest.raises(ValueError, match="already registered"):
        register_planner("reference", Plain)
    assert isinstance(make_planner("plain-test"), Plain)  # unchanged
    register_planner("plain-test", ReferencePlanner, overwrite=True)
    assert isinstance(make_planner("plain-test"), ReferencePlanner)


def test_registry_is_restored_between_tests():
    # clean_registry removed what the previous test registered
    assert "plain-test" not in available_planners()


def test_class_without_act_is_rejected():
    register_planner("no-act", NoAct)
    with pytest.raises(ValueError, match=r"reset.*act"):
        make_planner("no-act")
    with pytest.raises(ValueError, match=r"reset.*act"):
        make_planner(f"{__name__}:NoAct")


def test_protocol_needs_no_inheritance():
    assert isinstance(Plain(), Planner)
    assert not isinstance(NoAct(), Planner)
    assert not issubclass(Plain, ReferencePlanner)


def test_composition_calls_the_plus_factory_with_local():
    calls = []

    def wrap_factory(local, **kwargs):
        calls.append((local, kwargs))
        return Wrapper(local, **kwargs)

    register_planner("wrap+", wrap_factory)
    p = make_planner("wrap+reference", gain=3.0)
    assert isinstance(p, Wrapper) and p.gain == 3.0
    assert len(calls) == 1
    local, kwargs = calls[0]
    assert isinstance(local, ReferencePlanner) and p.local is local
    assert kwargs == {"gain": 3.0}
    # nested and module-path locals
    register_planner("plain-test", Plain)
    assert isinstance(make_planner("wrap+plain-test").local, Plain)
    inner = make_planner("wrap+wrap+reference")
    assert isinstance(inner.local, Wrapper) and isinstance(inner.local.local, ReferencePlanner)


def test_a_module_path_planner_goes_behind_a_global_planner():
    """``"ompl+mine:Planner"`` was read as the module ``ompl+mine`` (refused): a user's planner could not
    take OMPL's path."""
    register_planner("wrap+", Wrapper)
    p = make_planner("wrap+tests.test_planners:Plain", local={"speed": 0.3}, gain=2.0)
    assert isinstance(p, Wrapper) and type(p.local).__name__ == "Plain" and (p.local.speed, p.gain) == (0.3, 2.0)
    ompl = make_planner("ompl+tests.test_planners:Plain", local={"speed": 0.2})
    assert type(ompl).__name__ == "OMPLGlobalPlanner" and ompl.local.speed == 0.2
    assert planners.registered_factories("wrap+tests.test_planners:Plain") == {"wrap+": Wrapper}
    assert planners.composition("ompl+a.b:C") == ("ompl", "a.b:C") and planners.composition("a.b:C") == ("a.b:C", "")


def test_composition_with_unknown_parts():
    with pytest.raises(ValueError, match="nope\\+"):
        make_planner("nope+reference")
    register_planner("wrap+", lambda local: Wrapper(local))
    with pytest.raises(ValueError, match="nope"):
        make_planner("wrap+nope")


def test_reference_planner_heads_for_the_subgoal():
    sc = scenarios.make("random", seed=4, n_pedestrians=0)
    ep = Episode(sc)
    p = make_planner("reference")
    p.reset(ep.info)
    cmd = p.act(ep.observe())
    assert isinstance(cmd, Command)
    assert math.isfinite(cmd.v) and math.isfinite(cmd.w)
    x, y, theta = ep.world.robot.pose
    error = math.atan2(sc.goal[1] - y, sc.goal[0] - x) - theta
    error = (error + math.pi) % (2 * math.pi) - math.pi
    assert np.sign(cmd.w) == np.sign(error)  # turns towards the goal
    assert 0.0 <= cmd.v <= ep.info.robot.v_max


def test_registered_factories_of_a_global_planner_name_end():
    """Regression: ``"ompl+<local>"`` recursed forever on its ``"ompl+"`` part (every benchmark with an ompl+ cell)."""
    from hybridnav.planners import register_planner, registered_factories

    assert registered_factories("ompl+") == {} and registered_factories("ompl+mpc") == {}
    register_planner("test-local", lambda **kw: None)
    assert list(registered_factories("ompl+test-local")) == ["test-local"]


def test_the_benchmark_finds_the_factories_of_every_builtin_protocol_planner():
    from eval import protocol as protocols
    from eval.runner import _registered

    for name in protocols.BUILTIN_PROTOCOLS:
        proto = protocols.load(name)
        assert _registered(proto, proto.all_planners) == {}  # shipped planners: the workers know them

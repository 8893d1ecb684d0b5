"""The short-range reflex (SocialForceConfig.reflex_time): nobody walks into a robot standing in view on their
course, whatever their state; only the ``oblivious`` crowd does."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybridnav.scenarios import fitted_social_force
from hybridnav.sim import maps
from hybridnav.sim.pedestrians import BODY_RADIUS, MOVING_STATES, Pedestrians, PedType, SocialForceConfig
from hybridnav.sim.world import World, WorldConfig

ROBOT = (7.0, 10.0)


def _closest_gap(
    state: int, behaviour: str, reflex_time: float, speed: float = 1.3, offset: float = 0.0, fitted: bool = False
) -> float:
    """Smallest surface gap [m] of a walker heading at a standing robot 5 m ahead of it, over 15 s (``fitted``: in
    the fitted crowd's social force)."""
    peds = Pedestrians.create([[2.0, 10.0 + offset]], [speed], [PedType.ADULT], [state], goal=[[18.0, 10.0 + offset]])
    peds.vel[0] = [speed, 0.0]
    force = fitted_social_force() if fitted else SocialForceConfig()
    config = WorldConfig(social_force=dataclasses.replace(force, reflex_time=reflex_time))
    w = World(maps.open_room(20, 20), (*ROBOT, math.pi / 2), peds, np.random.default_rng(0), config, behaviour)
    gap = math.inf
    for _ in range(150):
        w.step(0.0, 0.0)
        gap = min(gap, math.dist(w.peds.pos[0], ROBOT) - BODY_RADIUS[PedType.ADULT] - w.robot.config.radius)
    return gap


@pytest.mark.parametrize("fitted", [False, True], ids=["paper force", "fitted force"])
@pytest.mark.parametrize("behaviour", ["aware", "attentive"])
@pytest.mark.parametrize("state", sorted(MOVING_STATES))
def test_a_walker_avoids_a_standing_robot_on_its_course_in_every_state(behaviour, state, fitted):
    assert _closest_gap(int(state), behaviour, reflex_time=1.0, fitted=fitted) > 0.1


@pytest.mark.parametrize("fitted", [False, True], ids=["paper force", "fitted force"])
@pytest.mark.parametrize("offset", [-0.5, -0.2, 0.0, 0.3])
@pytest.mark.parametrize("speed", [0.5, 1.3, 1.8])
def test_the_reflex_holds_off_centre_and_at_any_pace(offset, speed, fitted):
    assert _closest_gap(int(sorted(MOVING_STATES)[-1]), "aware", 1.0, speed=speed, offset=offset, fitted=fitted) > 0.1


@pytest.mark.parametrize("fitted", [False, True], ids=["paper force", "fitted force"])
@pytest.mark.parametrize("state", sorted(MOVING_STATES))
def test_the_oblivious_crowd_walks_into_it(state, fitted):
    assert _closest_gap(int(state), "oblivious", reflex_time=1.0, fitted=fitted) < 0.0


def test_without_the_reflex_a_distracted_walker_walks_into_it():
    """What the reflex is for: under the aware preset of the paper's cells (no reflex) someone walks into it."""
    gaps = [_closest_gap(int(s), "aware", reflex_time=0.0) for s in sorted(MOVING_STATES)]
    assert min(gaps) < 0.0


@pytest.mark.parametrize("behaviour", ["aware", "oblivious"])
def test_two_walkers_head_on_step_aside_in_the_fitted_crowd(behaviour):
    """People on a collision course avoid each other by the reflex (the fitted repulsion alone is too weak to),
    also in the oblivious preset, whose people ignore only the robot."""

    def closest(reflex_time: float) -> float:
        peds = Pedestrians.create(
            [[2.0, 10.0], [18.0, 10.05]], [1.3, 1.3], [PedType.ADULT] * 2, [0, 0], goal=[[18.0, 10.0], [2.0, 10.05]]
        )
        peds.vel[:] = [[1.3, 0.0], [-1.3, 0.0]]
        force = dataclasses.replace(fitted_social_force(), reflex_time=reflex_time)
        far = (10.0, 1.0, 0.0)  # the robot out of the way
        w = World(
            maps.open_room(20, 20), far, peds, np.random.default_rng(0), WorldConfig(social_force=force), behaviour
        )
        gap = math.inf
        for _ in range(150):
            w.step(0.0, 0.0)
            gap = min(gap, math.dist(w.peds.pos[0], w.peds.pos[1]) - 2 * BODY_RADIUS[PedType.ADULT])
        return gap

    assert closest(1.0) >= 0.0  # they pass, at most brushing shoulders
    assert closest(0.0) < -0.1  # without the reflex they walk into each other


@pytest.mark.parametrize("kind", [PedType.ADULT, PedType.SERVICEROBOT, PedType.CHILD])
def test_a_standing_robot_in_view_is_solid_when_the_push_is_not_enough(kind):
    """The reflex's last resort: however weak its push (here next to none; in the fitted crowd a slow service robot
    braking on it, a child pulled on by its group), a walker who sees the standing robot does not step into it."""
    peds = Pedestrians.create([[2.0, 10.0]], [0.3], [kind], [sorted(MOVING_STATES)[0]], goal=[[18.0, 10.0]])
    peds.vel[0] = [0.3, 0.0]
    force = dataclasses.replace(fitted_social_force(), reflex_time=1.0, reflex_strength=1e-3)
    w = World(
        maps.open_room(20, 20), (*ROBOT, math.pi / 2), peds, np.random.default_rng(0), WorldConfig(social_force=force)
    )
    gaps = []
    for _ in range(300):
        w.step(0.0, 0.0)
        gaps.append(math.dist(w.peds.pos[0], ROBOT) - w.crowd.radius[0] - w.robot.config.radius)
    assert min(gaps) >= 0.0 and min(gaps) < 0.1  # it came up to the robot, and stopped there

"""Robot awareness (hybridnav.sim.awareness): who notices the robot, when, and how each one gives way.

Scripted two-body situations in a 20 × 10 m room: a robot stands at
(10, 5) facing -x, a pedestrian walks at it along y = 5 + offset from x = 2.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybridnav import scenarios
from hybridnav.sim import maps
from hybridnav.sim.awareness import CROWD_BEHAVIOURS, AwarenessConfig
from hybridnav.sim.pedestrians import Pedestrians, PedType, SocialState
from hybridnav.sim.world import World, WorldConfig

ROOM = maps.open_room(20.0, 10.0)
ROBOT = (10.0, 5.0, np.pi)
EXACT = AwarenessConfig(delay_spread=0.0)  # delays exactly as the table says


def encounter(
    state=SocialState.WALKING,
    kind=PedType.ADULT,
    behaviour="aware",
    the_map=ROOM,
    offset=0.3,
    steps=300,
    awareness=EXACT,
    seed=0,
):
    """Walk one pedestrian at the standing robot; returns its track, when it noticed (s, or None), min gap."""
    peds = Pedestrians.create([[2.0, 5.0 + offset]], [0.3], [kind], [state], goal=[[18.0, 5.0 + offset]])
    config = WorldConfig(awareness=awareness)
    w = World(the_map, ROBOT, peds, np.random.default_rng(seed), config, crowd_behaviour=behaviour)
    track, noticed_at, min_gap = [], None, np.inf
    for _ in range(steps):
        w.step(0.0, 0.0)
        track.append(w.peds.pos[0].copy())
        if noticed_at is None and w.awareness is not None and w.awareness.noticed[0]:
            noticed_at = w.time
        min_gap = min(min_gap, w.clearances()[0])
    return np.array(track), noticed_at, min_gap


def test_a_walker_on_a_collision_course_notices_the_robot_and_turns_aside():
    track, noticed_at, gap = encounter()
    assert noticed_at is not None
    # It notices inside its 4 m range, after its 0.8 s delay: at most 4 m minus 0.8 s of walking away.
    x_at_notice = track[round(noticed_at / 0.1) - 1, 0]
    assert 10.0 - 4.0 - 0.32 - 0.01 <= x_at_notice <= 10.0 - 4.0 + 0.3 * 0.8 + 0.05
    assert np.abs(track[:, 1] - 5.3).max() > 0.3  # it stepped aside
    assert gap > 0.0  # and did not walk into the robot
    # The oblivious crowd walks on into it.
    _, never, gap_oblivious = encounter(behaviour="oblivious")
    assert never is None and gap_oblivious < 0.0


def test_a_distracted_walker_notices_late_and_barely_gives_way():
    walker, t_walker, gap_walker = encounter()
    talker, t_talker, gap_talker = encounter(state=SocialState.TALKING_AND_WALKING)
    assert t_walker is not None and t_talker is not None
    # Range 3 m instead of 4, delay 2 s instead of 0.8: later by at least (1 m / 0.3 m/s) + 1.2 s.
    assert t_talker - t_walker >= 1.0 / 0.3 + 1.2 - 0.5
    assert np.abs(talker[:, 1] - 5.3).max() < np.abs(walker[:, 1] - 5.3).max()
    assert gap_talker < gap_walker


def looker(the_map, robot, facing=(1.0, 0.0)):
    """A waiting adult at (3, 5) looking along ``facing`` (range 6 m, 180° cone, 1 s delay)."""
    peds = Pedestrians.create([[3.0, 5.0]], [0.3], [PedType.ADULT], [SocialState.WAITING])
    w = World(the_map, robot, peds, np.random.default_rng(0), WorldConfig(awareness=EXACT))
    w.awareness.facing[0] = facing
    return w


def noticed_after(w: World, steps: int, v: float = 0.0, w_cmd: float = 0.0) -> float | None:
    for _ in range(steps):
        w.step(v, w_cmd)
        if w.awareness.noticed[0]:
            return w.time
    return None


def test_walls_and_pillars_hide_the_robot_and_so_does_the_back_of_the_head():
    robot = (7.0, 5.0, np.pi)
    assert noticed_after(looker(ROOM, robot), 30) == pytest.approx(1.0)
    assert noticed_after(looker(ROOM, robot, facing=(-1.0, 0.0)), 100) is None  # behind its back
    pillar = maps.Map("pillar", ROOM.bounds, ROOM.segments, circles=[[5.0, 5.0, 0.5]])
    assert noticed_after(looker(pillar, robot), 100) is None
    wall = maps.Map("wall", ROOM.bounds, np.vstack([ROOM.segments, [[5.0, 0.0, 5.0, 10.0]]]))
    assert noticed_after(looker(wall, robot), 100) is None


def test_a_robot_coming_out_from_behind_a_wall_is_noticed_once_seen_plus_the_delay():
    # A wall at x = 5 from y = 3 to 7; the robot drives from (7, 5) along +y at 0.22 m/s. The line of sight
    # from (3, 5) clears the wall's end once the robot is past y = 9, after 4 / 0.22 = 18.2 s; 1 s later it
    # is noticed (5.7 m away, 45° off the gaze: inside range and cone).
    wall = maps.Map("short wall", ROOM.bounds, np.vstack([ROOM.segments, [[5.0, 3.0, 5.0, 7.0]]]))
    t = noticed_after(looker(wall, (7.0, 5.0, np.pi / 2)), 300, v=0.22)
    assert t is not None and 18.2 + 1.0 - 0.15 <= t <= 18.2 + 1.0 + 0.25


def test_machines_brake_for_the_robot_but_hold_their_course():
    # A forklift drives at the robot 0.3 m off its centre line: a walker would step aside, the forklift stops.
    peds = Pedestrians.create([[2.0, 5.3]], [0.3], [PedType.FORKLIFT], [SocialState.DRIVING], goal=[[18.0, 5.3]])
    w = World(ROOM, ROBOT, peds, np.random.default_rng(0), WorldConfig(awareness=EXACT))
    goal = w.peds.goal[0].copy()
    track = []
    while np.array_equal(w.peds.goal[0], goal) and w.time < 60.0:  # until it gives up and drives elsewhere
        w.step(0.0, 0.0)
        track.append(w.peds.pos[0].copy())
        assert w.clearances()[0] > 0.0
    track = np.array(track)
    assert w.awareness.noticed[0]
    np.testing.assert_allclose(track[:, 1], 5.3, atol=1e-9)  # never swerves
    assert track[-1, 0] < 10.0 - 0.7 - 0.3  # stopped in front of the robot
    assert np.linalg.norm(w.peds.vel[0]) < 0.05


def test_children_give_way_erratically_and_elders_late():
    config = WorldConfig()
    n = 400
    kinds = np.array([PedType.CHILD] * n + [PedType.ELDER] * n + [PedType.ADULT] * n)
    pos = np.column_stack([np.tile(np.linspace(0.5, 19.5, 40), 30)[: 3 * n], np.repeat(np.linspace(0.5, 9.5, 30), 40)])
    peds = Pedestrians.create(pos, np.zeros(3 * n), kinds, np.zeros(3 * n, dtype=int))
    w = World(ROOM, ROBOT, peds, np.random.default_rng(1), config)
    y = w.awareness.yield_factor
    child, elder, adult = y[:n], y[n : 2 * n], y[2 * n :]
    assert child.min() >= 0.2 - 1e-12 and child.max() <= 1.0 and child.std() > 0.15
    np.testing.assert_allclose(elder, 0.6)
    np.testing.assert_allclose(adult, 1.0)
    d = w.awareness.delay_factor
    assert np.median(d[n : 2 * n]) > 1.4 * np.median(d[2 * n :])  # elders 1.6 × the adults' delay
    assert np.median(d[:n]) > 1.6 * np.median(d[2 * n :])  # children 1.8 ×


def test_aware_worlds_replay_bit_for_bit_and_presets_share_the_waypoints():
    def run(behaviour: str) -> np.ndarray:
        sc = scenarios.make("crowd", seed=4, n_pedestrians=30, crowd_behaviour=behaviour)
        w = sc.build_world()
        out = []
        for _ in range(200):
            w.step(0.2, 0.1)
            out.append(w.peds.pos.copy())
        return np.array(out)

    np.testing.assert_array_equal(run("aware"), run("aware"))
    assert not np.array_equal(run("aware"), run("attentive"))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"state_yield": (1.5, *AwarenessConfig().state_yield[1:])}, r"state_yield\[walking\]=1.5.*\[0, 1\]"),
        ({"type_yield": (1.0, -0.1, 1, 1, 1, 1)}, r"type_yield\[child\]=-0.1.*\[0, 1\]"),
        (
            {"state_delay": (-1.0, *AwarenessConfig().state_delay[1:])},
            r"state_delay\[walking\]=-1.0 is invalid; allowed: a finite number >= 0 \[s\]",
        ),
        ({"type_delay": (1.0, 1.0)}, r"type_delay=.*6 values \(one per PedType\)"),
        ({"state_fov_deg": (400.0,) * 15}, r"state_fov_deg\[walking\]=400.0.*\(0, 360\]"),
        ({"forget_time": -1.0}, r"forget_time=-1.0.*>= 0"),
        ({"type_brakes": (True,) * 5}, r"type_brakes=.*6 values \(one per PedType\), each True or False"),
    ],
)
def test_bad_awareness_settings_are_refused_with_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AwarenessConfig(**kwargs)


def test_unknown_presets_are_refused_with_the_allowed_ones():
    with pytest.raises(ValueError, match=r"crowd_behaviour='careful' is invalid; allowed: one of \['aware'"):
        scenarios.make("random", crowd_behaviour="careful")
    with pytest.raises(ValueError, match=r"crowd_behaviour='x'.*'oblivious'"):
        World(ROOM, ROBOT, Pedestrians.empty(), np.random.default_rng(0), crowd_behaviour="x")
    with pytest.raises(ValueError, match=r"distracted_share=1.5.*\[0, 1\]"):
        scenarios.make("random", distracted_share=1.5)
    assert CROWD_BEHAVIOURS == ("aware", "attentive", "oblivious")


def test_config_is_a_dataclass_with_one_value_per_state_and_type():
    c = AwarenessConfig()
    for f in dataclasses.fields(c):
        if f.name.startswith("state_"):
            assert len(getattr(c, f.name)) == len(SocialState)
        elif f.name.startswith("type_"):
            assert len(getattr(c, f.name)) == len(PedType)

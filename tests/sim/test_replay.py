"""Recorded people in a world (hybridnav.sim.replay, the ``recorded`` scenario): exact replay is the recording;
a reactive person steps around a standing robot and returns to its track."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from hybridnav import scenarios
from hybridnav.episode import Episode
from hybridnav.sim.pedestrians import BODY_RADIUS, PedType
from hybridnav.sim.recordings import load
from hybridnav.sim.replay import ENTRY_CLEARANCE


def _two_walkers(tmp_path) -> str:
    """A recording: person 1 walks from (0, 5) to (16, 5) at 1 m/s; person 2 stands at (2, 15) all along."""
    lines = []
    for k in range(41):
        lines.append(f"{10 * k} 1 {0.4 * k:.2f} 5.0")
        lines.append(f"{10 * k} 2 2.0 15.0")
    path = tmp_path / "two.txt"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_exact_replay_is_the_recording_at_every_step():
    sc = scenarios.make("recorded", seed=4, recording="students003", replay="exact", window=20.0)
    w, r = sc.build_world(), sc.replay
    worst = 0.0
    for k in range(1, r.steps):
        w.step(0.2, 0.3)
        here = r.present[k]
        worst = max(worst, float(np.abs(w.peds.pos[: r.people][here] - r.pos[k, here]).max(initial=0.0)))
    assert worst < 0.01


def test_exact_replay_hits_the_recorded_samples():
    """At the recording's own sample times the replayed people stand where it says (within 1 cm)."""
    rec = load("biwi_hotel")
    sc = scenarios.make("recorded", seed=1, recording="biwi_hotel", replay="exact", window=30.0)
    w, r = sc.build_world(), sc.replay
    checked = 0
    for k in range(1, r.steps):
        w.step(0.0, 0.0)
        t = r.times[k]
        if abs(t / rec.sample_period - round(t / rec.sample_period)) > 1e-6:
            continue
        for j in np.flatnonzero(r.present[k]):
            for track in rec.tracks:
                hit = np.flatnonzero(np.isclose(track.times, t, atol=1e-6))
                if track.id == r.ids[j] and len(hit):
                    assert np.linalg.norm(w.peds.pos[j] - track.positions[hit[0]]) < 0.01
                    checked += 1
    assert checked > 100


def test_people_enter_where_their_tracks_begin_and_are_parked_out_of_the_scene():
    """Out of the scene is parked; in it is where the track is on entering; a track that begins (or resumes)
    near the (standing) robot waits out of the scene and enters where it is once it has left the robot's reach."""
    sc = scenarios.make("recorded", seed=2, recording="students001", replay="reactive", window=30.0)
    w, r = sc.build_world(), sc.replay
    xmin, ymin, xmax, ymax = sc.map.bounds
    robot = w.robot.position
    before = r.present[0].copy()
    held = 0
    for k in range(1, r.steps):
        w.step(0.0, 0.0)
        pos = w.peds.pos[: r.people]
        inside = (pos[:, 0] >= xmin) & (pos[:, 0] <= xmax) & (pos[:, 1] >= ymin) & (pos[:, 1] <= ymax)
        assert not (inside & ~r.present[k]).any()  # nobody is in the scene off their track's time
        waiting = r.present[k] & ~inside
        held += int(waiting.sum())
        assert (np.linalg.norm(r.pos[k, waiting] - robot, axis=1) < ENTRY_CLEARANCE).all()
        assert not (waiting & before).any()  # only someone entering waits
        entering = inside & ~before
        np.testing.assert_allclose(pos[entering], r.pos[k, entering], atol=1e-9)
        before = inside
    assert held  # this window has someone whose track begins by the robot


def test_a_reactive_crowd_with_no_robot_near_keeps_to_its_tracks():
    sc = scenarios.make("recorded", seed=3, recording="students003", replay="reactive", window=40.0)
    w, r = sc.build_world(), sc.replay
    w.robot.x, w.robot.y = sc.map.bounds[0] - 100.0, sc.map.bounds[1]  # far from everyone
    deviations = []
    for k in range(1, r.steps):
        w.step(0.0, 0.0)
        here = r.present[k]
        deviations.extend(np.linalg.norm(w.peds.pos[: r.people][here] - r.pos[k, here], axis=1))
    assert np.median(deviations) < 0.3


@pytest.mark.parametrize("replay", ["exact", "reactive"])
def test_a_reactive_person_steps_around_a_standing_robot_and_returns_to_its_track(tmp_path, replay):
    """On its track stands the robot: exact replay walks through it; reactive steps around and returns."""
    sc = scenarios.make(
        "recorded",
        recording=_two_walkers(tmp_path),
        replay=replay,
        start=(8.0, 5.0, 1.57),
        goal=(8.0, 14.0),
    )
    w, r = sc.build_world(), sc.replay
    gap, off_track, back = math.inf, 0.0, math.inf
    for k in range(1, r.steps):
        w.step(0.0, 0.0)
        p = w.peds.pos[0]
        gap = min(gap, math.dist(p, (8.0, 5.0)) - BODY_RADIUS[PedType.ADULT] - w.robot.config.radius)
        off_track = max(off_track, abs(p[1] - 5.0))
        if p[0] > 12.5:
            back = min(back, float(np.linalg.norm(p - r.pos[k, 0])))
    if replay == "exact":
        assert gap < 0.0  # the robot is invisible to a replayed track
    else:
        assert gap > 0.0 and off_track > 0.3  # it stepped aside
        assert back < 0.3  # and returned to its track


def test_a_recorded_scenario_names_its_mistakes():
    with pytest.raises(ValueError, match="recording"):
        scenarios.make("recorded", recording="zara01")
    with pytest.raises(ValueError, match="replay"):
        scenarios.make("recorded", recording="students003", replay="loose")
    with pytest.raises(ValueError, match="'recorded' scenario"):
        scenarios.make("random", recording="students003")
    with pytest.raises(ValueError, match="map='station' is invalid for the 'recorded' scenario"):
        scenarios.make("recorded", recording="students003", map="station")
    with pytest.raises(ValueError, match="fixed=True is invalid"):
        scenarios.make("recorded", recording="students003", fixed=True)


def test_recorded_start_and_goal_lie_on_walked_ground_apart():
    rec = load("students003")
    walked = rec.walked()
    for seed in range(5):
        sc = scenarios.make("recorded", seed=seed, recording="students003", task="guiding")
        assert math.dist(sc.start[:2], sc.goal) >= sc.params.min_goal_distance
        assert walked.contains(np.array([sc.start[:2], sc.goal])).all()
        assert sc.vip == sc.replay.people  # the VIP: one more, simulated, row


def test_without_a_recording_the_seed_picks_a_shipped_one():
    names = {scenarios.make("recorded", seed=seed).replay.name for seed in range(12)}
    assert len(names) >= 3


@pytest.mark.parametrize("recording", ["students003", "biwi_hotel"])
def test_following_a_recorded_person(recording):
    """The VIP is a recorded person walking on; the robot starts behind them; the goal is where they go."""
    for seed in range(3):
        sc = scenarios.make(
            "recorded", seed=seed, recording=recording, task="following", replay="exact", robot="walking"
        )
        r, j = sc.replay, sc.vip
        assert j < r.people and r.present[0, j]
        # A VIP the robot can keep up with (they do not wait for it), followed from closer than the paper's 4 m.
        moving = np.linalg.norm(np.nan_to_num(r.vel[:, j]), axis=1)[r.present[:, j]]
        assert moving.mean() <= 1.1 * 1.2 and sc.params.task_config.follow_distance == 1.5
        assert 1.5 - 1e-9 <= math.dist(sc.start[:2], r.pos[0, j]) <= 3.0 + 1e-9
        assert math.dist(r.pos[0, j], sc.goal) >= sc.params.min_goal_distance
        assert sc.params.task_config.subgoal_distance == (0.0, 0.0)
        w = sc.build_world()
        w.step(0.0, 0.0)
        np.testing.assert_allclose(w.peds.pos[j], r.pos[1, j])  # the task's VIP walks its track


def test_nobody_fits_a_follower_too_slow_for_recorded_people():
    with pytest.raises(ValueError, match=re.escape("no faster than 1.1 × the robot's 0.22 m/s")):
        scenarios.make("recorded", seed=0, recording="biwi_hotel", task="following")


def test_the_follower_starts_inside_the_scene():
    """A VIP who enters at the scene's edge leaves no room behind them: the robot's start is inside the walls
    (biwi_hotel's seeds 21, 22, 25 and students003's 17 once started it in a wall)."""
    for recording, seeds in (("biwi_hotel", (21, 22, 25)), ("students003", (17,))):
        for seed in seeds:
            sc = scenarios.make("recorded", seed=seed, recording=recording, task="following", robot="walking")
            episode = Episode(sc, 60.0)
            assert not episode.done, (recording, seed, episode.reason)


def test_nobody_enters_the_scene_on_the_robot():
    """A track begins where its annotation does, often mid-scene: behind a VIP who has just come in lies the way
    others come in, and 7 of the first 40 episodes of real.toml's hotel-following-exact had someone appear within
    1 m of the robot's start in the first 3 s. Now a person entering near the robot waits out of the scene until
    it is 2 m away (ENTRY_CLEARANCE); the robot here stands where it started."""
    entered_near = 0
    for seed in range(12):
        sc = scenarios.make("recorded", seed=seed, recording="biwi_hotel", task="following", robot="walking")
        episode = Episode(sc, 60.0)
        world, robot = episode.world, episode.world.robot.position.copy()
        inside = np.abs(world.peds.pos[:, 0]) < 500
        for _ in range(40):
            world.step(0.0, 0.0)
            now = np.abs(world.peds.pos[:, 0]) < 500
            entering = now & ~inside
            entered_near += int((np.linalg.norm(world.peds.pos[entering] - robot, axis=1) < ENTRY_CLEARANCE).sum())
            inside = now
    assert entered_near == 0


def test_a_span_keeps_the_windows_inside_its_part_of_the_recording():
    rec = load("students001")
    for span in ((0.0, 0.6), (0.6, 0.8), (0.8, 1.0)):
        for seed in range(6):
            r = scenarios.make("recorded", seed=seed, recording="students001", span=span, window=30.0).replay
            first, last = r.start, r.start + (r.steps - 1) * r.dt
            assert span[0] * rec.duration - 1e-9 <= first and last <= span[1] * rec.duration + rec.sample_period
    # The whole recording (the default) draws the windows it drew before spans existed.
    assert [scenarios.make("recorded", seed=s, recording="students001").replay.start for s in range(3)] == [
        pytest.approx(94.0),
        pytest.approx(1.6),
        pytest.approx(28.8),
    ]
    with pytest.raises(ValueError, match="span"):
        scenarios.make("recorded", recording="students001", span=(0.5, 0.5))


def test_the_follower_of_a_recorded_vip_closes_in_where_the_papers_would_wait():
    sc = scenarios.make("recorded", seed=4, recording="biwi_eth", task="following", robot="walking")
    paper = dataclasses.replace(sc, params=dataclasses.replace(
        sc.params, task_config=dataclasses.replace(sc.params.task_config, follow_distance=None)
    ))  # fmt: skip
    for scenario, follows in ((sc, True), (paper, False)):
        episode = Episode(scenario, 60.0)
        episode.step(0.0, 0.0)
        world = episode.world
        assert 1.5 < np.linalg.norm(world.peds.pos[sc.vip] - world.robot.position) < 4.0
        target = world.peds.pos[sc.vip] if follows else world.robot.position
        np.testing.assert_allclose(episode.subgoal, target)

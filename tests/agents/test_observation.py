"""Tests for hybridnav.agents.observation: layout, hand-computed blocks, ordering, fills, variants, history."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hybridnav import scenarios
from hybridnav.agents.observation import (
    BLOCK_FIELDS,
    BLOCK_SIZE,
    INVALID,
    N_BEAMS,
    OBS_SIZE,
    SLICES,
    VARIANTS,
    VIP_FIELDS,
    ObservationEncoder,
    index_table,
    markdown_table,
)
from hybridnav.episode import Episode
from hybridnav.planners import EpisodeInfo, Humans, Observation
from hybridnav.sim import catalog
from hybridnav.sim.pedestrians import BODY_RADIUS, SAFETY_RADIUS, STATE_FACTOR, PedType, SocialState
from hybridnav.sim.robot import RobotConfig

A, C, E = PedType.ADULT, PedType.CHILD, PedType.ELDER
FORK, SERVICE, RANDOM = PedType.FORKLIFT, PedType.SERVICEROBOT, PedType.RANDOMROBOT
WALK, RUN, DRIVE, TALK = SocialState.WALKING, SocialState.RUNNING, SocialState.DRIVING, SocialState.TALKING
COL = {f.name: i for i, f in enumerate(BLOCK_FIELDS)}
VCOL = {f.name: i for i, f in enumerate(VIP_FIELDS)}
SELF = slice(0, 9)
OBSTACLE = slice(9, BLOCK_SIZE)
ROBOT_R = 0.3


def info(max_time: float = 180.0, dt: float = 0.1) -> EpisodeInfo:
    return EpisodeInfo("random", "navigation", 0, catalog.get("open"), np.zeros(2), dt, max_time, RobotConfig())


def humans(*rows) -> Humans:
    """Humans from ``(x, y, vx, vy, kind, state)`` rows; radius and safety distance from the type tables."""
    a = np.array(rows, dtype=float).reshape(-1, 6)
    kind, state = a[:, 4].astype(np.int64), a[:, 5].astype(np.int64)
    return Humans(
        pos=a[:, :2].copy(),
        vel=a[:, 2:4].copy(),
        radius=BODY_RADIUS[kind],
        kind=kind,
        state=state,
        safety_distance=SAFETY_RADIUS[kind] * STATE_FACTOR[state],
        id=np.arange(len(a)),
    )


def observation(
    pose=(1.0, 2.0, math.pi / 2),
    velocity=(0.2, 0.1),
    subgoal=(1.0, 6.0),
    people: Humans | None = None,
    vip: int | None = None,
    flag: int = 0,
    step: int = 90,
    ranges: np.ndarray | None = None,
) -> Observation:
    ranges = np.linspace(0.5, 8.0, N_BEAMS) if ranges is None else ranges
    return Observation(
        time=step * 0.1,
        step=step,
        robot_pose=np.array(pose, dtype=float),
        robot_velocity=np.array(velocity, dtype=float),
        robot_radius=ROBOT_R,
        goal=np.array([10.0, 10.0]),
        subgoal=np.array(subgoal, dtype=float),
        flag=flag,
        lidar_ranges=ranges,
        lidar_angles=np.radians(np.arange(len(ranges), dtype=float)),
        lidar_range_max=8.0,
        humans=people if people is not None else humans(),
        vip=vip,
    )


def encode(obs: Observation, variant: str = "complete", history: int = 1) -> np.ndarray:
    enc = ObservationEncoder(variant, history=history)
    enc.reset(info())
    return enc.encode(obs)


def blocks(vec: np.ndarray, segment: str) -> np.ndarray:
    return vec[SLICES[segment]].reshape(-1, BLOCK_SIZE)


# ------------------------------------------------------------------ layout
def test_the_layout_has_the_papers_504_values_in_order():
    assert OBS_SIZE == 504 and BLOCK_SIZE == 19 and len(VIP_FIELDS) == 9
    expected = {
        "time": (0, 1),
        "flag": (1, 2),
        "vip": (2, 11),
        "lidar": (11, 371),
        "human": (371, 466),
        "robot_obstacle": (466, 504),
    }
    assert {k: (s.start, s.stop) for k, s in SLICES.items()} == expected


@pytest.mark.parametrize("history", [1, 2, 8])
@pytest.mark.parametrize("variant", VARIANTS)
def test_the_vector_has_the_encoders_size_and_float32(variant, history):
    enc = ObservationEncoder(variant, history=history)
    enc.reset(info())
    vec = enc.encode(observation(people=humans((3, 2, 0, 0, A, WALK))))
    assert enc.size == OBS_SIZE * history
    assert vec.shape == (enc.size,) and vec.dtype == np.float32
    assert enc.low.shape == enc.high.shape == (enc.size,) and enc.low.dtype == np.float32
    assert np.all(enc.low <= vec) and np.all(vec <= enc.high)


def test_index_table_lists_every_value_once_from_the_layout():
    table = index_table()
    assert [row["index"] for row in table] == list(range(OBS_SIZE))
    assert len({row["name"] for row in table}) == OBS_SIZE
    assert table[0]["name"] == "time" and table[1]["name"] == "flag"
    assert table[SLICES["lidar"].start]["name"] == "lidar[0]"
    assert table[SLICES["human"].start + COL["rho"]]["name"] == "human[0].rho"
    assert table[SLICES["robot_obstacle"].stop - 1]["name"] == "robot_obstacle[1].social_state"
    for row in table:
        assert set(row) >= {"index", "name", "unit", "range", "masked"}
        assert row["range"][0] <= row["range"][1]


def test_the_index_table_and_the_encoder_mask_the_same_values():
    obs = observation(people=humans((3, 2, 0.1, 0.2, A, WALK), (4, 1, 0, 0, FORK, DRIVE)), vip=0)
    full = encode(obs, "complete")
    for variant in VARIANTS:
        vec = encode(obs, variant)
        masked = np.array([row["masked"] for row in index_table(variant)])
        assert np.all(vec[masked] == INVALID), variant
        np.testing.assert_array_equal(vec[~masked], full[~masked])


def test_docs_observation_md_is_the_generated_table():
    doc = Path(__file__).resolve().parents[2] / "docs" / "observation.md"
    assert doc.read_text(encoding="utf-8") == markdown_table(), (
        "docs/observation.md is stale: run `python -m hybridnav.agents.observation > docs/observation.md`"
    )


# ------------------------------------------------------------------ hand-computed values
def test_time_flag_and_lidar():
    ranges = np.linspace(0.5, 8.0, N_BEAMS)
    vec = encode(observation(step=90, flag=3, ranges=ranges))
    assert vec[0] == pytest.approx(90 / 1800)
    assert vec[1] == 3.0
    np.testing.assert_array_equal(vec[SLICES["lidar"]], ranges.astype(np.float32))


def test_a_block_holds_the_robot_state_and_the_obstacle_in_the_goal_direction_frame():
    # Robot at (1, 2) heading north (+y), goal 4 m straight ahead: the goal direction is north.
    # A running child 2 m east of the robot, walking north at 0.5 m/s.
    obs = observation(people=humans((3.0, 2.0, 0.0, 0.5, C, RUN)))
    b = blocks(encode(obs), "human")[0]
    sd = 1.2 * 1.4
    expected = {
        "robot_x": 1.0,
        "robot_y": 2.0,
        "robot_vx": 0.2,  # all of the robot's speed is along the goal direction
        "robot_vy": 0.0,
        "robot_theta": math.pi / 2,
        "robot_w": 0.1,
        "robot_radius": ROBOT_R,
        "goal_rho": 4.0,
        "goal_theta": 0.0,
        "rho": 2.0,
        "theta": -math.pi / 2,  # on the robot's right
        "px": 0.0,  # east is across the northward goal direction ...
        "py": -2.0,  # ... on its right (negative)
        "vx": 0.5,  # walking along the goal direction
        "vy": 0.0,
        "safety_distance": sd,
        "radius": 0.25,
        "safety_margin": 0.25 + sd + ROBOT_R,
        "social_state": float(SocialState.RUNNING),
    }
    for name, value in expected.items():
        assert b[COL[name]] == pytest.approx(value, abs=1e-6), name


def test_an_oblique_goal_direction_rotates_velocities_and_positions():
    # Robot at the origin heading east at 0.2 m/s; goal at (3, 3): goal direction 45° left.
    obs = observation(
        pose=(0.0, 0.0, 0.0), velocity=(0.2, 0.0), subgoal=(3.0, 3.0), people=humans((2, 0, 0, 1, A, WALK))
    )
    b = blocks(encode(obs), "human")[0]
    h = math.sqrt(0.5)
    assert b[COL["goal_rho"]] == pytest.approx(3 * math.sqrt(2), abs=1e-5)
    assert b[COL["goal_theta"]] == pytest.approx(math.pi / 4, abs=1e-6)
    assert b[COL["robot_vx"]] == pytest.approx(0.2 * h, abs=1e-6)
    assert b[COL["robot_vy"]] == pytest.approx(-0.2 * h, abs=1e-6)  # heading right of the goal direction
    assert b[COL["theta"]] == pytest.approx(0.0, abs=1e-6)
    assert b[COL["px"]] == pytest.approx(2 * h, abs=1e-6)
    assert b[COL["py"]] == pytest.approx(-2 * h, abs=1e-6)
    assert b[COL["vx"]] == pytest.approx(h, abs=1e-6)
    assert b[COL["vy"]] == pytest.approx(h, abs=1e-6)


def test_a_waiting_task_has_no_goal_direction_the_robot_frame_is_used():
    obs = observation(
        pose=(1.0, 2.0, 0.5), velocity=(0.2, 0.0), subgoal=(1.0, 2.0), people=humans((2, 2, 0, 0, A, WALK))
    )
    b = blocks(encode(obs), "human")[0]
    assert b[COL["goal_rho"]] == 0.0 and b[COL["goal_theta"]] == 0.0
    assert b[COL["robot_vx"]] == pytest.approx(0.2) and b[COL["robot_vy"]] == pytest.approx(0.0, abs=1e-7)
    assert b[COL["px"]] == pytest.approx(math.cos(0.5), abs=1e-6)
    assert b[COL["py"]] == pytest.approx(-math.sin(0.5), abs=1e-6)


def test_the_vip_block_relative_to_the_vip():
    # VIP 3 m ahead of the robot (north), walking towards it at 0.3 m/s.
    people = humans((3, 2, 0, 0, A, WALK), (1.0, 5.0, 0.0, -0.3, A, SocialState.REQUESTING_GUIDE))
    vec = encode(observation(people=people, vip=1, flag=1))
    vip = vec[SLICES["vip"]]
    expected = {
        "x": -3.0,  # the robot is 3 m behind the VIP along the goal direction
        "y": 0.0,
        "vx": 0.5,  # robot 0.2 north − VIP 0.3 south
        "vy": 0.0,
        "theta": math.pi / 2,
        "w": 0.1,
        "robot_radius": ROBOT_R,
        "rho": 3.0,
        "theta_vip": 0.0,
    }
    for name, value in expected.items():
        assert vip[VCOL[name]] == pytest.approx(value, abs=1e-6), name


def test_without_a_vip_the_vip_block_is_invalid():
    vec = encode(observation(people=humans((3, 2, 0, 0, A, WALK)), vip=None))
    assert np.all(vec[SLICES["vip"]] == INVALID)


def test_the_vip_stays_in_the_human_blocks_with_its_state_token():
    people = humans((1.0, 5.0, 0.0, 0.0, A, SocialState.REQUESTING_GUIDE))
    hb = blocks(encode(observation(people=people, vip=0)), "human")
    assert np.all(hb[:, COL["rho"]] == pytest.approx(3.0))
    assert np.all(hb[:, COL["social_state"]] == float(SocialState.REQUESTING_GUIDE))


# ------------------------------------------------------------------ ordering and fills
def test_blocks_are_nearest_first_people_and_machines_apart():
    rng = np.random.default_rng(0)
    dist = np.array([4.0, 1.0, 6.0, 2.5, 3.0, 7.0, 5.0])  # 7 people
    angle = rng.uniform(-math.pi, math.pi, size=7)
    kinds = [A, C, E, A, C, E, A]
    rows = [
        (1 + d * math.cos(a), 2 + d * math.sin(a), 0, 0, k, WALK) for d, a, k in zip(dist, angle, kinds, strict=True)
    ]
    rows += [
        (1.5, 2.0, 0, 0, FORK, DRIVE),
        (1.0, 4.0, 0, 0, SERVICE, DRIVE),
        (1.0, 0.8, 0, 0, RANDOM, DRIVE),
    ]  # nearer machines
    order = rng.permutation(len(rows))
    vec = encode(observation(people=humans(*[rows[i] for i in order])))
    hb, rb = blocks(vec, "human"), blocks(vec, "robot_obstacle")
    np.testing.assert_allclose(hb[:, COL["rho"]], [1.0, 2.5, 3.0, 4.0, 5.0], atol=1e-5)
    np.testing.assert_allclose(hb[:, COL["radius"]], BODY_RADIUS[[C, A, C, A, A]], atol=1e-6)
    np.testing.assert_allclose(rb[:, COL["rho"]], [0.5, 1.2], atol=1e-5)
    np.testing.assert_allclose(rb[:, COL["radius"]], BODY_RADIUS[[FORK, RANDOM]], atol=1e-6)


def test_fewer_obstacles_than_blocks_repeat_in_order():
    people = humans((3, 2, 0, 0, A, WALK), (1, 3, 0, 0, C, TALK), (5, 5, 0, 0, FORK, DRIVE))
    vec = encode(observation(people=people))
    hb, rb = blocks(vec, "human"), blocks(vec, "robot_obstacle")
    nearest, second = hb[0], hb[1]
    assert nearest[COL["rho"]] == pytest.approx(1.0) and second[COL["rho"]] == pytest.approx(2.0)
    for slot, expected in enumerate([nearest, second, nearest, second, nearest]):
        np.testing.assert_array_equal(hb[slot], expected)
    np.testing.assert_array_equal(rb[0], rb[1])
    assert rb[0][COL["rho"]] == pytest.approx(5.0)


def test_no_obstacle_fills_the_obstacle_values_and_keeps_the_robot_state():
    vec = encode(observation(people=humans((3, 2, 0, 0, A, WALK))))  # a person, no machine
    rb, hb = blocks(vec, "robot_obstacle"), blocks(vec, "human")
    assert np.all(rb[:, OBSTACLE] == INVALID)
    np.testing.assert_array_equal(rb[:, SELF], hb[:2, SELF])
    assert rb[0, COL["goal_rho"]] == pytest.approx(4.0)
    empty = encode(observation(people=humans()))
    assert np.all(blocks(empty, "human")[:, OBSTACLE] == INVALID)
    np.testing.assert_array_equal(blocks(empty, "human")[:, SELF], hb[:, SELF])


# ------------------------------------------------------------------ variants
def names_of(variant: str) -> set[str]:
    return {row["name"] for row in index_table(variant) if row["masked"]}


def block_names(fields_: list[str]) -> set[str]:
    out = {f"human[{i}].{f}" for i in range(5) for f in fields_}
    return out | {f"robot_obstacle[{i}].{f}" for i in range(2) for f in fields_}


def test_what_each_variant_masks():
    obstacle = [f.name for f in BLOCK_FIELDS[9:]]
    assert names_of("complete") == set()
    assert names_of("safe") == block_names(["social_state"])
    assert names_of("nosafe") == block_names(["safety_distance", "safety_margin"])
    assert names_of("raw") == block_names(obstacle) | {f"vip.{f.name}" for f in VIP_FIELDS}


def test_raw_keeps_time_flag_lidar_and_the_goal():
    obs = observation(people=humans((3, 2, 0, 0, A, WALK)), vip=0, flag=2)
    raw, full = encode(obs, "raw"), encode(obs, "complete")
    for seg in ("time", "flag", "lidar"):
        np.testing.assert_array_equal(raw[SLICES[seg]], full[SLICES[seg]])
    np.testing.assert_array_equal(blocks(raw, "human")[:, SELF], blocks(full, "human")[:, SELF])
    assert np.all(blocks(raw, "human")[:, OBSTACLE] == INVALID)
    assert np.all(raw[SLICES["vip"]] == INVALID)


# ------------------------------------------------------------------ history and errors
def test_history_is_newest_first_and_starts_with_copies_of_the_first_frame():
    enc = ObservationEncoder("complete", history=3)
    enc.reset(info())
    f0 = enc.encode(observation(step=0)).reshape(3, OBS_SIZE)
    assert np.all(f0 == f0[0])
    f1 = enc.encode(observation(step=1)).reshape(3, OBS_SIZE)
    assert f1[0][0] == pytest.approx(1 / 1800)
    np.testing.assert_array_equal(f1[1], f0[0])
    np.testing.assert_array_equal(f1[2], f0[0])
    f2 = enc.encode(observation(step=2)).reshape(3, OBS_SIZE)
    np.testing.assert_array_equal(f2[1], f1[0])
    np.testing.assert_array_equal(f2[2], f1[1])
    enc.reset(info())
    g = enc.encode(observation(step=0)).reshape(3, OBS_SIZE)
    assert np.all(g == g[0])


def test_the_returned_vector_is_not_reused():
    enc = ObservationEncoder("complete", history=2)
    enc.reset(info())
    a = enc.encode(observation(step=0))
    saved = a.copy()
    enc.encode(observation(step=5))
    np.testing.assert_array_equal(a, saved)


def test_max_steps_is_max_time_over_dt():
    enc = ObservationEncoder()
    enc.reset(info(max_time=20.0, dt=0.1))
    assert enc.max_steps == 200
    assert enc.encode(observation(step=50))[0] == pytest.approx(0.25)


def test_another_beam_count_is_refused_naming_it():
    with pytest.raises(ValueError, match=r"180 beams.*360"):
        encode(observation(ranges=np.full(180, 8.0)))


def test_errors():
    with pytest.raises(ValueError, match="variant"):
        ObservationEncoder("semantic")
    with pytest.raises(ValueError, match="history"):
        ObservationEncoder(history=0)
    with pytest.raises(RuntimeError, match="reset"):
        ObservationEncoder().encode(observation())
    with pytest.raises(ValueError, match="lidar_range"):
        enc = ObservationEncoder(lidar_range=3.5)
        enc.reset(info())
        enc.encode(observation())


def test_inconsistent_humans_are_refused():
    one = humans((3, 2, 0, 0, A, WALK))
    with pytest.raises(ValueError, match="vip"):
        encode(observation(people=one, vip=1))
    short = Humans(one.pos, one.vel, one.radius[:0], one.kind, one.state, one.safety_distance, one.id)
    with pytest.raises(ValueError, match="one row per agent"):
        encode(observation(people=short))
    alien = Humans(one.pos, one.vel, one.radius, np.array([17]), one.state, one.safety_distance, one.id)
    with pytest.raises(ValueError, match="PedType"):
        encode(observation(people=alien))


# ------------------------------------------------------------------ with the simulation
def test_a_hand_made_world_through_episode_observe():
    sc = scenarios.make("random", seed=0, n_pedestrians=4, task="guiding", start=(5.0, 5.0, 0.0), goal=(15.0, 15.0))
    episode = Episode(sc, perception_range=50.0)
    p = episode.world.peds
    others = [i for i in range(4) if i != sc.vip]
    p.pos[sc.vip] = (11.0, 5.0)
    p.pos[others] = [(5.0, 7.0), (8.0, 5.0), (5.0, 3.5)]
    p.vel[:] = 0.0
    p.kind[others] = [E, FORK, A]
    p.state[others] = [TALK, DRIVE, WALK]
    episode.flag, episode.subgoal = episode.task.flag_and_subgoal(episode.world)
    enc = ObservationEncoder()
    enc.reset(episode.info)
    vec = enc.encode(episode.observe())
    hb, rb = blocks(vec, "human"), blocks(vec, "robot_obstacle")
    assert vec[1] == 1.0  # approaching the requesting VIP
    np.testing.assert_allclose(hb[:3, COL["rho"]], [1.5, 2.0, 6.0], atol=1e-5)
    np.testing.assert_allclose(hb[:3, COL["social_state"]], [WALK, TALK, SocialState.REQUESTING_GUIDE])
    np.testing.assert_allclose(hb[:, COL["goal_rho"]], 6.0, atol=1e-5)  # the VIP is the goal
    assert rb[0, COL["rho"]] == pytest.approx(3.0) and rb[0, COL["safety_distance"]] == pytest.approx(1.8 * 1.4)
    assert vec[SLICES["vip"]][VCOL["rho"]] == pytest.approx(6.0)


@pytest.mark.parametrize("task", ["navigation", "guiding", "following"])
@pytest.mark.parametrize("scenario", scenarios.SCENARIOS)
def test_encodes_of_running_episodes_stay_in_bounds(scenario, task):
    episode = Episode(scenarios.make(scenario, seed=3, n_pedestrians=20, task=task), max_time=20.0)
    rng = np.random.default_rng(1)
    encoders = [ObservationEncoder(v) for v in VARIANTS]
    for enc in encoders:
        enc.reset(episode.info)
    while not episode.done:
        obs = episode.observe()
        for enc in encoders:
            vec = enc.encode(obs)
            assert np.all(np.isfinite(vec))
            assert np.all(enc.low <= vec) and np.all(vec <= enc.high)
        episode.step(rng.uniform(0.0, 0.22), rng.uniform(-1.0, 1.0))

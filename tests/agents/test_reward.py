"""Tests for hybridnav.agents.reward: each term in isolation, the task conditions, and terms summing to the total."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybridnav import scenarios
from hybridnav.agents.reward import TERMS, Reward, RewardConfig
from hybridnav.episode import Episode
from hybridnav.sim.pedestrians import PedType, SocialState

STEP = 0.22 * 0.1  # [m] one forward step at full speed
FIRST = 0.018 * math.exp(1 - 1 / 1800)  # positive progress at step 1 of 1800
PAPER = RewardConfig(smooth_w=0.0, smooth_v=0.0)  # the paper's terms alone (the smoothness term: its own tests)


def navigation(start=(5.0, 5.0, 0.0), goal=(15.0, 5.0), n: int = 0, task: str = "navigation") -> Episode:
    return Episode(scenarios.make("random", seed=0, n_pedestrians=n, task=task, start=start, goal=goal))


def started(episode: Episode, config: RewardConfig | None = None) -> Reward:
    reward = Reward(config if config is not None else PAPER)
    reward.reset(episode)
    return reward


def check_sum(total: float, terms: dict[str, float]) -> None:
    assert tuple(terms) == TERMS
    assert total == sum(terms.values())


def only(terms: dict[str, float], **nonzero: float) -> None:
    """The named terms have these values, the others are zero."""
    for name in TERMS:
        assert terms[name] == pytest.approx(nonzero.get(name, 0.0), abs=1e-12), name


def away_from_the_robot(episode: Episode) -> None:
    """Park every pedestrian far from the robot, at rest."""
    p = episode.world.peds
    p.pos[:] = (18.0, 18.0) + np.arange(len(p))[:, None] * np.array([-1.2, 0.0])
    p.vel[:] = 0.0
    p.goal[:] = p.pos


def place(episode: Episode, robot_xy, flag: int, subgoal, vip_xy=None) -> None:
    """Put the robot (and the VIP) somewhere and set the task's flag and subgoal, without stepping."""
    world = episode.world
    world.robot.x, world.robot.y = robot_xy
    if vip_xy is not None:
        world.peds.pos[episode.task.vip] = vip_xy
    episode.flag, episode.subgoal = flag, np.array(subgoal, dtype=float)


# ------------------------------------------------------------------ progress
def test_approaching_the_goal():
    episode = navigation()
    reward = started(episode)
    assert reward.initial_distance == pytest.approx(10.0)
    episode.step(0.22, 0.0)
    total, terms = reward(episode)
    check_sum(total, terms)
    only(terms, progress=FIRST)


def test_standing_still_and_turning_on_the_spot_are_unchanged():
    episode = navigation()
    reward = started(episode)
    for v, w in ((0.0, 0.0), (0.0, 1.0)):
        episode.step(v, w)
        total, terms = reward(episode)
        check_sum(total, terms)
        only(terms, progress=-0.03)


def test_moving_away():
    episode = navigation(start=(5.0, 5.0, math.pi))
    reward = started(episode)
    episode.step(0.22, 0.0)
    total, terms = reward(episode)
    check_sum(total, terms)
    only(terms, progress=-0.014)
    code = started(episode, RewardConfig(progress_away=-0.05 * math.e))
    episode.step(0.22, 0.0)
    assert code(episode)[1]["progress"] == pytest.approx(-0.05 * math.e)


def test_progress_decays_with_time():
    episode = navigation()
    reward = started(episode)
    episode.world.steps = 899  # the next step is step 900 of 1800: t = 0.5
    episode.step(0.22, 0.0)
    assert reward(episode)[1]["progress"] == pytest.approx(0.018 * math.exp(0.5))


def test_a_subgoal_switch_causes_no_spike():
    episode = navigation(n=1, task="guiding")
    away_from_the_robot(episode)
    reward = started(episode)
    # The subgoal jumps from the VIP (far) to the goal while the robot stands still: unchanged.
    place(episode, (5.0, 5.0), 2, (5.0, 15.0), vip_xy=(6.0, 5.0))
    assert reward(episode)[1]["progress"] == pytest.approx(-0.03)
    # A subgoal that walks towards a standing robot is no progress of the robot either.
    place(episode, (5.0, 5.0), 1, (8.0, 5.0), vip_xy=(8.0, 5.0))
    reward(episode)
    place(episode, (5.0, 5.0), 1, (7.5, 5.0), vip_xy=(7.5, 5.0))
    assert reward(episode)[1]["progress"] == pytest.approx(-0.03)


# ------------------------------------------------------------------ task conditions
GUIDING_CASES = [
    # flag, VIP position (robot moves from (5, 5) to (5 + STEP, 5) towards the subgoal), positive?
    (1, (10.0, 5.0), True),  # approaching the VIP, ρ = 5 ≥ 3
    (1, (7.5, 5.0), False),  # ρ = 2.5 < 3: too close for a reward
    (2, (2.0, 5.0), True),  # leading, the VIP 3 m behind: ρ ≤ 4
    (2, (0.8, 5.0), False),  # the VIP 4.2 m behind: ρ > 4
]


@pytest.mark.parametrize(("flag", "vip_xy", "positive"), GUIDING_CASES)
def test_guiding_conditions(flag, vip_xy, positive):
    episode = navigation(n=1, task="guiding")
    away_from_the_robot(episode)
    subgoal = vip_xy if flag == 1 else (15.0, 5.0)
    place(episode, (5.0, 5.0), flag, subgoal, vip_xy)
    reward = started(episode)
    place(episode, (5.0 + STEP, 5.0), flag, subgoal, vip_xy)
    episode.world.steps = 1
    total, terms = reward(episode)
    check_sum(total, terms)
    assert terms["progress"] == pytest.approx(FIRST if positive else -0.014)


FOLLOWING_CASES = [
    (3, (10.0, 5.0), (10.0, 5.0), True),  # approaching the requesting VIP, ρ ≥ 4
    (4, (10.0, 5.0), (10.0, 5.0), True),  # following it, ρ ≥ 4
    (5, (15.0, 5.0), (12.0, 5.0), True),  # it clears the goal, robot stays 4 m or more behind it
    (5, (15.0, 5.0), (8.0, 5.0), False),  # ... but not closer: ρ = 3 < 4
]


@pytest.mark.parametrize(("flag", "subgoal", "vip_xy", "positive"), FOLLOWING_CASES)
def test_following_conditions(flag, subgoal, vip_xy, positive):
    episode = navigation(n=1, task="following")
    away_from_the_robot(episode)
    place(episode, (5.0, 5.0), flag, subgoal, vip_xy)
    reward = started(episode)
    place(episode, (5.0 + STEP, 5.0), flag, subgoal, vip_xy)
    episode.world.steps = 1
    assert reward(episode)[1]["progress"] == pytest.approx(FIRST if positive else -0.014)


@pytest.mark.parametrize(
    ("flag", "subgoal", "positive"),
    [
        (3, (8.0, 5.0), True),  # approaching the requesting VIP, 1.5 ≤ ρ = 3 < 4
        (4, (8.0, 5.0), True),  # following it
        (5, (15.0, 5.0), False),  # it clears the goal: still 4 m or more behind it
    ],
)
def test_a_task_that_has_the_robot_follow_closer_pays_approaching_down_to_its_distance(flag, subgoal, positive):
    """A recorded VIP, who does not wait, is followed within 1.5 m (``TaskConfig.follow_distance``): closing from
    3 m on it pays, where the paper's 4 m charges it (the first case of ``test_following_conditions`` at ρ = 3)."""
    episode = navigation(n=1, task="following")
    away_from_the_robot(episode)
    rewards = []
    for follow in (None, 1.5):
        episode.task.config = dataclasses.replace(episode.task.config, follow_distance=follow)
        place(episode, (5.0, 5.0), flag, subgoal, vip_xy=(8.0, 5.0))
        reward = started(episode)
        place(episode, (5.0 + STEP, 5.0), flag, subgoal, vip_xy=(8.0, 5.0))
        episode.world.steps = 1
        rewards.append(reward(episode)[1]["progress"])
    assert rewards == pytest.approx([-0.014, FIRST if positive else -0.014])


@pytest.mark.parametrize("flag", [3, 4])
def test_waiting_for_the_vip_is_neither_rewarded_nor_punished(flag):
    episode = navigation(n=1, task="following")
    away_from_the_robot(episode)
    place(episode, (5.0, 5.0), flag, (5.0, 5.0), vip_xy=(8.0, 5.0))
    reward = started(episode)
    place(episode, (5.0 + STEP, 5.0), flag, (5.0 + STEP, 5.0), vip_xy=(8.0, 5.0))
    assert reward(episode)[1]["progress"] == 0.0
    assert started(episode, RewardConfig(wait_progress=-0.01))(episode)[1]["progress"] == -0.01


def test_the_task_conditions_in_a_real_guiding_episode():
    """Driving at the requesting VIP: positive progress while ρ ≥ 3 (flag 1)."""
    episode = navigation(start=(5.0, 5.0, 0.0), goal=(5.0, 15.0), n=1, task="guiding")
    away_from_the_robot(episode)
    vip = episode.task.vip
    episode.world.peds.pos[vip] = episode.world.peds.goal[vip] = (12.0, 5.0)
    episode.flag, episode.subgoal = episode.task.flag_and_subgoal(episode.world)
    assert episode.flag == 1
    reward = started(episode)
    episode.step(0.22, 0.0)
    assert episode.flag == 1
    assert reward(episode)[1]["progress"] == pytest.approx(FIRST)


# ------------------------------------------------------------------ safety zones
SAFETY_CASES = [
    # kind, state, centre distance, intrudes?
    (PedType.ADULT, SocialState.WALKING, 0.8, True),  # 1.0 × 1.1
    (PedType.ADULT, SocialState.TALKING, 0.8, False),  # 1.0 × 0.6
    (PedType.CHILD, SocialState.RUNNING, 1.5, True),  # 1.2 × 1.4
    (PedType.ELDER, SocialState.REQUESTING_GUIDE, 0.7, True),  # 1.5 × 0.5
    (PedType.ELDER, SocialState.REQUESTING_GUIDE, 0.8, False),
    (PedType.ADULT, SocialState.FOLLOWING_GUIDE, 1.9, True),  # 1.0 × 2.0
    (PedType.FORKLIFT, SocialState.DRIVING, 2.4, True),  # 1.8 × 1.4
    (PedType.SERVICEROBOT, SocialState.DRIVING, 2.4, False),  # 1.6 × 1.4
]


def one_agent(kind, state, distance) -> Episode:
    episode = navigation(n=1)
    p = episode.world.peds
    p.kind[0], p.state[0] = kind, state
    p.pos[0] = (5.0, 5.0 + distance)
    p.vel[0] = 0.0
    return episode


@pytest.mark.parametrize(("kind", "state", "distance", "intrudes"), SAFETY_CASES)
def test_safety_zone_by_type_and_state(kind, state, distance, intrudes):
    episode = one_agent(kind, state, distance)
    d_safe = episode.world.peds.safety_distance[0]
    reward = started(episode)
    total, terms = reward(episode)
    check_sum(total, terms)
    expected = -0.08 * math.exp(1 - distance / d_safe) if intrudes else 0.0
    assert terms["safety"] == pytest.approx(expected)
    assert terms["progress"] == pytest.approx(-0.03) and terms["goal"] == terms["collision"] == 0.0


YIELD_ZONE_CASES = [
    # kind, state, centre distance, d_safe with the paper's factors, with "yield" (None: no intrusion)
    (PedType.ADULT, SocialState.WALKING, 0.8, 1.1, 1.1),  # yields fully: the same zone
    (PedType.ADULT, SocialState.TALKING_AND_WALKING, 1.5, None, 1.98),  # yields 0.2: 0.9 -> 2 - 0.2 times 1.1
    (PedType.CHILD, SocialState.RUNNING, 1.5, 1.68, 1.2 * 1.87),  # yields 0.3
    (PedType.ADULT, SocialState.FOLLOWING_GUIDE, 1.9, 2.0, 2.0),  # the VIP's states keep the paper's factors
]


@pytest.mark.parametrize(("kind", "state", "distance", "paper", "yielding"), YIELD_ZONE_CASES)
def test_the_yield_zone_grows_as_the_state_gives_way_less(kind, state, distance, paper, yielding):
    for zone, d_safe in (("paper", paper), ("yield", yielding)):
        episode = one_agent(kind, state, distance)
        terms = started(episode, RewardConfig(smooth_w=0.0, smooth_v=0.0, safety_zone=zone))(episode)[1]
        expected = -0.08 * math.exp(1 - distance / d_safe) if d_safe and distance < d_safe else 0.0
        assert terms["safety"] == pytest.approx(expected), zone


CONTACT_CASES = [
    # the person's offset from the robot [m] and velocity [m/s]; the robot stands. None: no contact ahead.
    ((0.0, 1.0), (0.0, -0.5), lambda reach: (1.0 - reach) / 0.5),  # walks straight at it
    ((0.0, 1.0), (0.0, 0.5), None),  # walks away
    ((1.0, 0.0), (0.0, 0.5), None),  # passes beside, farther than the two radii
    ((0.0, 3.0), (0.0, -0.5), None),  # on course, but beyond the 2 s horizon
    ((0.0, 0.4), (0.0, 0.0), lambda reach: 0.0),  # touching already
]


@pytest.mark.parametrize(("offset", "velocity", "contact_time"), CONTACT_CASES)
def test_the_contact_term_prices_a_person_on_course_to_touch_the_robot(offset, velocity, contact_time):
    episode = one_agent(PedType.ADULT, SocialState.WALKING, 0.0)
    p, robot = episode.world.peds, episode.world.robot
    p.pos[0] = (robot.x + offset[0], robot.y + offset[1])
    p.vel[0] = velocity
    reach = float(p.radius[0]) + robot.config.radius
    plain = started(episode, PAPER)(episode)[1]["safety"]
    priced = started(episode, RewardConfig(smooth_w=0.0, smooth_v=0.0, contact_weight=0.2))(episode)[1]["safety"]
    expected = 0.0 if contact_time is None else -0.2 * (1.0 - contact_time(reach) / 2.0)
    assert priced - plain == pytest.approx(expected)


def test_the_contact_term_leaves_the_vip_out():
    episode = navigation(n=3, task="guiding")
    away_from_the_robot(episode)
    p, robot, vip = episode.world.peds, episode.world.robot, episode.task.vip
    p.pos[vip], p.vel[vip] = (robot.x, robot.y + 1.0), (0.0, -0.5)
    config = RewardConfig(smooth_w=0.0, smooth_v=0.0, contact_weight=0.2)
    assert started(episode, config)(episode)[1]["safety"] == started(episode, PAPER)(episode)[1]["safety"]


def test_robots_can_be_left_out_of_the_safety_term():
    episode = one_agent(PedType.FORKLIFT, SocialState.DRIVING, 2.0)
    assert started(episode)(episode)[1]["safety"] < 0
    assert started(episode, RewardConfig(safety_includes_robots=False))(episode)[1]["safety"] == 0.0


def test_the_authors_code_form_of_the_safety_term():
    episode = one_agent(PedType.CHILD, SocialState.WALKING, 1.0)
    episode.world.robot.v = 0.2
    config = RewardConfig(safety_weight=0.0, safety_weight_per_metre=0.07, safety_speed_weight=0.2)
    d_safe = 1.2 * 1.1
    expected = -(0.07 * d_safe * math.exp(1 - 1.0 / d_safe) + 0.2 * 0.2)
    assert started(episode, config)(episode)[1]["safety"] == pytest.approx(expected)


def test_every_intruded_agent_counts():
    episode = navigation(n=3)
    p = episode.world.peds
    p.kind[:], p.state[:] = PedType.ADULT, SocialState.WALKING
    p.pos[:] = [(5.0, 5.8), (5.0, 4.0), (4.0, 5.0)]
    p.vel[:] = 0.0
    expected = -0.08 * sum(math.exp(1 - d / 1.1) for d in (0.8, 1.0, 1.0))
    assert started(episode)(episode)[1]["safety"] == pytest.approx(expected)


# ------------------------------------------------------------------ episode ends and near obstacles
def test_too_close_to_a_wall():
    episode = navigation(start=(0.4, 5.0, math.pi / 2), goal=(10.0, 15.0))
    reward = started(episode)
    episode.step(0.0, 0.0)
    assert episode.world.scan().min() == pytest.approx(0.4)
    total, terms = reward(episode)
    check_sum(total, terms)
    only(terms, too_close=-0.15, progress=-0.03)


def test_collision():
    episode = navigation(n=1)
    p = episode.world.peds
    p.kind[0], p.state[0] = PedType.ADULT, SocialState.WALKING
    p.pos[0] = p.goal[0] = (5.3, 5.0)  # overlapping the robot
    p.vel[0] = 0.0
    reward = started(episode)
    episode.step(0.22, 0.0)
    assert episode.outcome == "collision"
    total, terms = reward(episode)
    check_sum(total, terms)
    assert terms["collision"] == -4.0 and terms["goal"] == 0.0
    assert terms["too_close"] == -0.15 and terms["safety"] < 0


def test_goal():
    episode = navigation(goal=(5.52, 5.0))
    reward = started(episode)
    episode.step(0.22, 0.0)
    assert episode.outcome == "success"
    total, terms = reward(episode)
    check_sum(total, terms)
    only(terms, goal=2.0, progress=FIRST)


@pytest.mark.parametrize("lost", [0.0, -4.0])
def test_losing_the_vip_costs_what_the_config_says(lost):
    """The paper's reward ends an episode whose VIP was lost for free; ``lost`` prices it, in the goal term."""
    episode = navigation(n=1, task="guiding")
    away_from_the_robot(episode)
    episode.task.started = True
    episode.world.peds.pos[episode.task.vip] = (5.0 + episode.task.config.lost_distance + 1.0, 5.0)
    reward = started(episode, dataclasses.replace(PAPER, lost=lost))
    episode.step(0.0, 0.0)
    assert episode.outcome == "vip_lost"
    total, terms = reward(episode)
    check_sum(total, terms)
    only(terms, goal=lost, progress=terms["progress"])


def test_no_goal_reward_without_success():
    episode = navigation(goal=(5.52, 5.0))
    reward = started(episode, RewardConfig(goal=5.0))
    episode.step(0.0, 0.0)
    assert episode.outcome is None and reward(episode)[1]["goal"] == 0.0


# ------------------------------------------------------------------ whole episodes, config
@pytest.mark.parametrize("task", ["navigation", "guiding", "following"])
def test_terms_sum_to_the_total_over_an_episode(task):
    episode = Episode(scenarios.make("crowd", seed=2, n_pedestrians=20, task=task), max_time=30.0)
    reward = started(episode)
    rng = np.random.default_rng(0)
    while not episode.done:
        episode.step(rng.choice([0.0, 0.22]), rng.choice([-1.0, 0.0, 1.0]))
        total, terms = reward(episode)
        check_sum(total, terms)
        assert math.isfinite(total)
        assert terms["goal"] in (0.0, 2.0) and terms["collision"] in (0.0, -4.0)


def test_reward_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        Reward()(navigation())


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("goal", -1.0),
        ("collision", 4.0),
        ("too_close_factor", 0.0),
        ("safety_weight", -0.08),
        ("progress", math.nan),
        ("safety_zone", "wide"),
        ("contact_weight", -0.1),
        ("contact_horizon", 0.0),
        ("lost", 1.0),
    ],
)
def test_config_is_validated_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"RewardConfig.{field}"):
        RewardConfig(**{field: value})


def test_config_is_frozen():
    with pytest.raises(AttributeError):
        RewardConfig().goal = 3.0  # type: ignore[misc]


# ------------------------------------------------------------------ smoothness (beyond the paper)
def smooth_terms(commands: list[tuple[float, float]], config: RewardConfig | None = None) -> list[float]:
    """The smoothness term after each of the scripted commands, from a standing start."""
    episode = navigation()
    reward = Reward(config)
    reward.reset(episode)
    out = []
    for v, w in commands:
        episode.step(v, w)
        out.append(reward(episode)[1]["smooth"])
    return out


def test_smoothness_penalises_command_changes_and_nothing_else():
    limits = navigation().world.robot.config
    # Zig-zag between the paper's "left" and "right" (0.15 m/s, ±0.5 rad/s): every flip costs 0.05 × 1 / w_max.
    zigzag = smooth_terms([(0.15, 0.5), (0.15, -0.5)] * 5)
    assert zigzag[0] == pytest.approx(-(0.05 * 0.5 / limits.w_max + 0.05 * 0.15 / limits.v_max))
    assert all(x == pytest.approx(-0.05 * 1.0 / limits.w_max) for x in zigzag[1:])
    # Holding a command costs nothing after the first step; the paper's reward has no such term.
    steady = smooth_terms([(0.15, 0.5)] * 10)
    assert steady[0] < 0 and all(x == 0.0 for x in steady[1:])
    assert smooth_terms([(0.15, 0.5), (0.15, -0.5)] * 3, PAPER) == [0.0] * 6
    # A zig-zag episode pays more in total than a steady one.
    assert sum(zigzag) < sum(steady) - 0.1


def test_a_flip_of_the_turn_from_one_side_to_the_other_costs_smooth_flip_alone():
    limits = navigation().world.robot.config
    flips = RewardConfig(smooth_flip=0.05)
    zigzag = smooth_terms([(0.15, 0.5), (0.15, -0.5)] * 3, flips)
    assert all(x == pytest.approx(-0.05 * 1.0 / limits.w_max - 0.05) for x in zigzag[1:])
    # Turning, then straight, then turning the same way: changes of command, but no flip.
    calm = smooth_terms([(0.15, 0.5), (0.22, 0.0), (0.15, 0.5), (0.15, 0.5)], flips)
    assert calm == pytest.approx(smooth_terms([(0.15, 0.5), (0.22, 0.0), (0.15, 0.5), (0.15, 0.5)]))
    assert smooth_terms([(0.15, 0.5), (0.15, -0.5)], PAPER) == [0.0, 0.0]  # off by default


def test_smoothness_weights_are_validated():
    with pytest.raises(ValueError, match=r"RewardConfig.smooth_w=-0.1 is invalid; allowed: a finite number >= 0"):
        RewardConfig(smooth_w=-0.1)


def test_progress_per_metre_pays_the_distance_gained_not_the_steps():
    """Beyond the paper: with progress_per_metre the positive progress is proportional to the metres gained."""
    per_metre = RewardConfig(progress_per_metre=1.5, progress_away_per_metre=3.0)
    gains = {}
    for v in (0.22, 0.15):
        episode = navigation()
        reward = started(episode, per_metre)
        episode.step(v, 0.0)
        gains[v] = reward(episode)[1]["progress"]
    assert gains[0.22] == pytest.approx(1.5 * 0.22 * 0.1) and gains[0.15] == pytest.approx(1.5 * 0.15 * 0.1)
    episode = navigation(start=(5.0, 5.0, math.pi))  # facing away from the goal
    reward = started(episode, per_metre)
    episode.step(0.22, 0.0)
    assert reward(episode)[1]["progress"] == pytest.approx(-3.0 * 0.022)  # metres lost cost per metre too
    episode = navigation(start=(5.0, 5.0, 0.0))
    reward = started(episode, per_metre)
    episode.step(0.0, 1.0)
    assert reward(episode)[1]["progress"] == pytest.approx(-0.03)  # turning on the spot: unchanged
    episode = navigation()
    reward = started(episode, RewardConfig())
    episode.step(0.15, 0.0)
    assert reward(episode)[1]["progress"] == pytest.approx(FIRST)  # the paper's: the same for any gain

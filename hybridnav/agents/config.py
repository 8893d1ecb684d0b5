"""The settings of a training run, :class:`TrainConfig`: importable without torch (the command line reads it).

:mod:`hybridnav.agents.train` runs it; ``hybridnav train`` has an option per field.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hybridnav import scenarios
from hybridnav.agents.observation import HISTORY, OBS_SIZE, VARIANTS
from hybridnav.settings import Check, Rule, boolean, checked_init, integer, names, number, one_of, setting
from hybridnav.tasks import TASKS

__all__ = [
    "DEMONSTRATION_NOISE",
    "DEMONSTRATION_TEACHER",
    "MAX_ENVS",
    "MAX_ROLLOUT_BYTES",
    "NETWORKS",
    "TRAINING_WORLDS",
    "VALIDATION_EPISODES",
    "TrainConfig",
]

NETWORKS = ("sarl", "mlp")
"""The agents' network kinds (:func:`hybridnav.agents.policy.policy_kwargs`)."""
TRAINING_WORLDS = ("paper", "real")
"""The worlds a run trains in (``hybridnav.agents.train.WORLDS``): the paper's (people at 0.3 m/s, the 0.22 m/s
robot) or people as they really move (the fitted crowd and recorded replays, the robot at walking pace)."""
VALIDATION_EPISODES = 180
"""Episodes on which a run's ``best`` and ``final`` weights are validated before one ships (``hybridnav ship``):
30 per held-out condition (``hybridnav.agents.train.HELD_OUT``), about ±0.07 on a rate near 0.6."""

DEMONSTRATION_TEACHER = "ompl+mpc"
"""The planner the agents' behaviour cloning imitates by default (``hybridnav demonstrate --teacher``)."""
DEMONSTRATION_NOISE = 0.2
"""Share of the demonstrations' steps on which a random action is executed instead of the teacher's (its
label stays the teacher's). Without it the clone copies its last command: the observation holds the last
turn rate and the teacher's actions come in runs, so "repeat the last turn" fits nearly every label
(docs/results.md). Executed noise puts a label that differs
from the last command in a fifth of the steps, and shows the teacher recovering (DART, Laskey et al. 2017)."""

MAX_ENVS = 1024
"""The most sub-environments a run may step (each is a world of its own in memory)."""
MAX_ROLLOUT_BYTES = 4e9
"""[bytes] the largest rollout buffer a run may ask for: ``n_envs × n_steps × history`` frames of ``OBS_SIZE``
float32 values, checked before anything is allocated."""

_PATH = Check("a file path, or empty", lambda value: isinstance(value, str))
_REWARD = Check("a dict of RewardConfig settings", lambda value: isinstance(value, Mapping))


@checked_init(
    rules=[
        Rule("workers", "<= n_envs", lambda c: c.workers <= c.n_envs),
        Rule(
            "n_steps",
            f"n_envs × n_steps × history × {OBS_SIZE} float32 values (the rollout buffer) <= {MAX_ROLLOUT_BYTES:g} B",
            lambda c: c.n_envs * c.n_steps * c.history * OBS_SIZE * 4 <= MAX_ROLLOUT_BYTES,
        ),
        Rule(
            "demonstrations",
            "empty unless history is 1 (they hold one frame a step)",
            lambda c: not c.demonstrations or c.history == 1,
        ),
        Rule("critic_warmup", "0 unless demonstrations are given", lambda c: not c.critic_warmup or c.demonstrations),
        Rule(
            "imitation_weight",
            "0 unless demonstrations are given",
            lambda c: not c.imitation_weight or c.demonstrations,
        ),
    ]
)
@dataclass(frozen=True)
class TrainConfig:
    """One training run. Defaults are the authors' PPO settings where they gave them.

    ``hybridnav train`` has an option for each plain field (``--eval-every`` for ``eval_every``).
    """

    agent: str = setting("complete", check=one_of(VARIANTS), doc="observation variant")
    steps: int = setting(
        2_000_000, check=integer(ge=1), doc="environment steps (actions) in total (the shipped agents' budget)"
    )
    seed: int = setting(0, check=integer(ge=0), doc="seed of the environments and of the network initialisation")
    n_envs: int = setting(16, check=integer(ge=1, le=MAX_ENVS), doc="sub-environments of the batched env")
    workers: int = setting(1, check=integer(ge=1), doc="processes the batched env is split over (1: in this process)")
    world: str = setting(
        "paper",
        check=one_of(TRAINING_WORLDS),
        doc="the world trained in and judged on: its curriculum, held-out conditions and robot "
        "(hybridnav.agents.train.WORLDS: 'paper', the paper's; 'real', the fitted crowd and recorded replays with "
        "the robot at walking pace)",
    )
    scenarios: tuple[str, ...] = setting(
        (),
        check=names(scenarios.SCENARIOS),
        doc="scenarios to train on: every curriculum stage uses these instead of its own (empty: the curriculum's)",
    )
    tasks: tuple[str, ...] = setting(
        TASKS, check=names(TASKS, empty=False), doc="tasks the episodes draw from, and the held-out evaluation runs"
    )
    history: int = setting(
        1,
        unit="frames",
        check=HISTORY,
        doc="observation frames the policy sees, the newest last (the paper's: 1; the network encodes each alike)",
    )
    action_repeat: int = setting(
        3,
        unit="world steps",
        check=integer(ge=1),
        doc="beyond the paper: world steps (0.1 s) each action is held for (hybridnav.agents.env.CrowdEnv; the "
        "shipped agent holds its commands as long; the shipped agents': 3); 1: the paper's, an action every 0.1 s",
    )
    n_steps: int = setting(128, unit="steps", check=integer(ge=1), doc="rollout length per sub-environment")
    batch_size: int = setting(512, unit="transitions", check=integer(ge=1), doc="PPO minibatch size")
    learning_rate: float = setting(3e-4, check=number(gt=0), doc="Adam learning rate")
    lr_anneal: float = setting(
        0.0,
        check=number(ge=0, le=1),
        doc="beyond the paper: the last fraction of `steps` over which the learning rate (PPO's and the "
        "rehearsal's) falls linearly to zero, so that the final weights settle (hybridnav.agents.train."
        "learning_rate); 0: constant",
    )
    gamma: float = setting(0.98, check=number(gt=0, le=1), doc="discount factor per step")
    gae_lambda: float = setting(0.95, check=number(ge=0, le=1), doc="GAE lambda")
    clip_range: float = setting(0.2, check=number(gt=0), doc="PPO clip range of the probability ratio")
    ent_coef: float = setting(
        0.01,
        check=number(ge=0),
        doc="entropy bonus (the authors' 1e-4, and 0.005 with the per-metre progress, collapsed to one action within "
        "100 k steps in our runs)",
    )
    vf_coef: float = setting(0.2, check=number(ge=0), doc="weight of the value loss")
    n_epochs: int = setting(3, check=integer(ge=1), doc="PPO epochs per rollout")
    network: str = setting("sarl", check=one_of(NETWORKS), doc="sarl (the paper's) or mlp (the authors' plain MLP)")
    max_time: float = setting(
        180.0,
        unit="s",
        check=number(gt=0),
        doc="episode time limit (the paper's; shorter limits make guiding and following infeasible)",
    )
    reward: dict = setting(
        default_factory=lambda: {
            "progress_away": -0.05 * np.e,
            "progress_per_metre": 1.5,
            "progress_away_per_metre": 3.0,
            "smooth_flip": 0.05,
        },
        check=_REWARD,
        doc="RewardConfig overrides: the code's away penalty, since the paper's (-0.014) pays less than standing "
        "still; progress paid per metre (1.5/m gained: about the paper's per-step reward at full speed; 3/m lost), "
        "since the paper's per-step reward pays creeping; a left/right flip costs 0.05 more (smooth_flip), so that "
        "it costs more than the 0.02 either turn gains (hybridnav.agents.reward; the trials behind each: "
        "docs/results.md)",
    )
    advance: float = setting(
        0.65,
        check=number(ge=0, le=1),
        doc="rolling success rate to advance a stage (authors: 0.9 for navigation alone; over mixed tasks, where "
        "even the reference planner fails a third of the following episodes, 0.9 is out of reach; at 0.8 twelve "
        "runs of 3 M steps stalled on the second stage at 0.6-0.7)",
    )
    fall_back: float = setting(
        0.3, check=number(ge=0, le=1), doc="rolling success rate to go back a stage (authors: 0.3)"
    )
    stage_steps: int = setting(
        500_000,
        unit="steps",
        check=integer(ge=0),
        doc="beyond the paper: stage k starts after k × this many steps at the latest, whatever the rolling "
        "success, and the fall-back goes no lower (0: success alone decides), so that a run trains on the last "
        "stage's conditions (docs/results.md)",
    )
    window: int = setting(200, unit="episodes", check=integer(ge=1), doc="episodes in the rolling success rate")
    eval_every: int = setting(
        200_000, unit="steps", check=integer(ge=1), doc="evaluate on held-out seeds every this many steps"
    )
    eval_episodes: int = setting(
        60,
        check=integer(ge=1),
        doc="held-out episodes per evaluation, split over the held-out conditions (hybridnav.agents.train.HELD_OUT; "
        "fewer, more often, select on noise: docs/results.md)",
    )
    waypoints: bool = setting(
        True,
        check=boolean(),
        doc="beyond the paper: the agent sees (and is rewarded for progress towards) the next waypoint of a route on "
        "the static map where walls hide the task's subgoal (hybridnav.agents.observation.ObservationEncoder)",
    )
    lookahead: bool = setting(
        False,
        check=boolean(),
        doc="beyond the paper: train with the agents' lookahead in the loop, replacing an action it would not take "
        "by the nearest one it takes (hybridnav.agents.env.CrowdEnv); the run's evaluations and validation then "
        "judge the policy with its check, the system it learned in",
    )
    demonstrations: str = setting(
        "",
        check=_PATH,
        doc="beyond the paper: a file of a teacher's demonstrations (hybridnav demonstrate) to clone the policy from "
        "before PPO starts (hybridnav.agents.imitation); empty: PPO from a random start, the paper's",
    )
    imitation_epochs: int = setting(10, check=integer(ge=1), doc="epochs of behaviour cloning on the demonstrations")
    critic_warmup: int = setting(
        0,
        unit="steps",
        check=integer(ge=0),
        doc="beyond the paper: after cloning, this many steps of PPO in which only the value function learns (the "
        "policy's parameters frozen), so that the clone's first policy updates follow a trained critic "
        "(docs/results.md)",
    )
    imitation_weight: float = setting(
        0.0,
        check=number(ge=0),
        doc="beyond the paper: after each PPO update, as many minibatches of behaviour cloning on the demonstrations "
        "as the update had, at this fraction of the learning rate (hybridnav.agents.imitation.Rehearsal); 0: the "
        "clone is only where PPO starts",
    )
    imitation_decay: int = setting(
        0,
        unit="steps",
        check=integer(ge=0),
        doc="imitation_weight falls linearly to 0 over this many steps (0: it stays)",
    )
    rehearsal_tasks: tuple[str, ...] = setting(
        TASKS,
        check=names(TASKS, empty=False),
        doc="the tasks whose demonstration steps the rehearsal (imitation_weight) keeps up; cloning uses them all",
    )

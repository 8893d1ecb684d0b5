"""The gymnasium environment of the semantic DRL agents: :class:`CrowdEnv`.

A thin layer (docs/design.md, section 1: one step is defined once): an :class:`~hybridnav.episode.Episode`
(world + task, the one definition of a simulation step), the observation
encoder and the reward. Registered as ``hybridnav/Crowd-v0`` when this module is imported
(``import hybridnav`` alone does not import gymnasium):

>>> import gymnasium, hybridnav.agents.env
>>> env = gymnasium.make("hybridnav/Crowd-v0", scenario="random", task="following", observation="complete")
>>> obs, info = env.reset(seed=0)

For many environments stepped together in one process see
:class:`hybridnav.agents.vec_env.CrowdVecEnv`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import traceback
from collections.abc import Mapping, Sequence
from multiprocessing.connection import Connection
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hybridnav import scenarios
from hybridnav.agents.lookahead import Lookahead
from hybridnav.agents.observation import N_BEAMS, VARIANTS, ObservationEncoder, encode_batch
from hybridnav.agents.reward import TERMS, Reward, RewardConfig, follow_distance, outcome_code, reward_batch
from hybridnav.episode import MAX_TIME, Episode
from hybridnav.sim.batch import Stacks
from hybridnav.sim.lidar import cast_rays_batch
from hybridnav.sim.robot import RobotConfig
from hybridnav.sim.world import crowd_step_batch, kernel_list
from hybridnav.tasks import TASKS

__all__ = [
    "ACTIONS",
    "ACTION_NAMES",
    "DISCRETE_ACTIONS",
    "ENV_ID",
    "NEAREST_ACTIONS",
    "CrowdEnv",
    "EnvBatch",
    "action_table",
    "serve_batch",
]

ACTION_NAMES = ("forward", "stop", "left", "right", "strong_left", "strong_right")
"""Names of the discrete actions, in action-index order (paper: six discrete actions)."""

DISCRETE_ACTIONS = np.array(
    [
        [0.22, 0.0],  # forward       [m/s, rad/s]
        [0.0, 0.0],  # stop
        [0.15, 0.5],  # left
        [0.15, -0.5],  # right
        [0.0, 1.0],  # strong left: turn on the spot
        [0.0, -1.0],  # strong right
    ]
)
"""``(v [m/s], w [rad/s])`` of each discrete action; row ``i`` is action ``i`` (see :data:`ACTION_NAMES`)."""
DISCRETE_ACTIONS.flags.writeable = False
TABLE_SPEED = float(DISCRETE_ACTIONS[:, 0].max())
"""[m/s] the table's top speed: the paper robot's ``v_max``."""


def action_table(robot: RobotConfig) -> np.ndarray:
    """The ``(v [m/s], w [rad/s])`` of each discrete action on ``robot`` (read-only): the paper's table with its
    speeds scaled by ``robot.v_max / 0.22``, its turn rates as they are, both within the robot's bounds. The
    paper's robot gets :data:`DISCRETE_ACTIONS` itself."""
    v, w = DISCRETE_ACTIONS[:, 0] * (robot.v_max / TABLE_SPEED), DISCRETE_ACTIONS[:, 1]
    if np.array_equal(v, DISCRETE_ACTIONS[:, 0]) and np.abs(w).max() <= robot.w_max:
        return DISCRETE_ACTIONS
    table = np.column_stack([np.clip(v, robot.v_min, robot.v_max), np.clip(w, -robot.w_max, robot.w_max)])
    table.flags.writeable = False
    return table


_CHANGE = np.abs(DISCRETE_ACTIONS[:, None, :] - DISCRETE_ACTIONS[None, :, :]) / np.ptp(DISCRETE_ACTIONS, axis=0)
NEAREST_ACTIONS = -_CHANGE.sum(axis=2)
"""Row ``a``: the preference over the actions of an env whose lookahead replaces action ``a`` (``CrowdEnv(lookahead=
True)``): minus the change of command from ``a`` (``|Δv|`` and ``|Δw|`` over the table's ranges), so ``a`` itself
first, then the nearest commands (ties in table order)."""
NEAREST_ACTIONS.flags.writeable = False

ACTIONS = ("discrete", "continuous")
"""Action space kinds of :class:`CrowdEnv`."""

MIXED = "mixed"
"""``scenario`` / ``task`` value that samples among all of them per episode."""

_MAX_SEED = 2**31 - 1  # scenario seeds are drawn in [0, _MAX_SEED)
_START_TRIES = 20  # draws of a scenario until one does not start in collision


def _names(
    value: str | Sequence[str], allowed: Sequence[str], what: str, mixed: Sequence[str] | None = None
) -> tuple[str, ...]:
    """Validate a name or a tuple of names (``"mixed"``: all of ``mixed``, default ``allowed``)."""
    names = tuple(mixed or allowed) if value == MIXED else (value,) if isinstance(value, str) else tuple(value)
    bad = [n for n in names if n not in allowed]
    if not names or bad:
        raise ValueError(
            f"CrowdEnv {what}={value!r} is invalid; allowed: one of {list(allowed)}, a non-empty tuple of them, "
            f"or {MIXED!r}"
        )
    return names


class CrowdEnv(gym.Env):
    """A robot navigating a crowd: point-to-point navigation, guiding a VIP or following a VIP.

    ## Description

    The world of :mod:`hybridnav.sim` (social-force pedestrians with types
    and social states, walls, a differential-drive robot with a 360-beam
    lidar) stepped at 10 Hz together with one of the tasks of
    :mod:`hybridnav.tasks`. Each episode is a new scenario of
    :func:`hybridnav.scenarios.make` (``random``, ``crowd`` or ``running``),
    its name, task and seed drawn from the environment's generator, so that
    ``reset(seed=s)`` always gives the same episode.

    ## Action Space

    ``actions="discrete"`` (default): ``Discrete(6)``, the paper's actions
    (:data:`DISCRETE_ACTIONS`), ``(v [m/s], w [rad/s])``, on the paper's robot:

    ===  ============  ======  ======
    0    forward       0.22     0.0
    1    stop          0.0      0.0
    2    left          0.15     0.5
    3    right         0.15    -0.5
    4    strong left   0.0      1.0
    5    strong right  0.0     -1.0
    ===  ============  ======  ======

    On another robot (``scenario_params={"robot": "walking"}``) their speeds are scaled by its ``v_max / 0.22``
    and their turn rates kept (:func:`action_table`; the env's :attr:`actions`), as
    :class:`~hybridnav.agents.policy.SDRLPlanner` scales them.

    ``actions="continuous"``: ``Box([v_min, -w_max], [v_max, w_max])`` from
    the robot's :class:`~hybridnav.sim.robot.RobotConfig` (defaults
    ``[0, 0.22] × [-2.84, 2.84]``; pass ``scenario_params={"world":
    WorldConfig(robot=RobotConfig(v_max=0.7, w_max=0.524))}`` for the
    authors' code limits). The world clips commands to these limits.

    ## Observation Space

    ``Box(enc.low, enc.high, (enc.size,), float32)`` of
    :class:`~hybridnav.agents.observation.ObservationEncoder`: the 504-value
    vector of docs/design.md section 4 (docs/observation.md) per frame (``history`` frames), in the
    ``observation`` variant (``raw``, ``nosafe``, ``safe``, ``complete``).

    ## Rewards

    The paper's dense reward (:class:`~hybridnav.agents.reward.Reward`,
    configured by ``reward_config``): goal, collision, too-close and
    safety-zone terms and the task-conditioned progress term, plus a
    penalty on command changes beyond the paper (``smooth``; off with
    ``smooth_w = smooth_v = 0``). Its terms are in ``info["reward_terms"]``
    and sum to the reward.

    ## Starting State

    The scenario's: random robot start and goal at least
    ``min_goal_distance`` apart, a crowd placed collision-free, the VIP (for
    guiding and following) standing and requesting its service. A draw that
    starts in collision is replaced by the next draw.

    ## Episode End

    ``terminated`` when the episode ends for another reason than its time
    limit: success, collision, VIP lost (``info["outcome"]`` and
    ``info["reason"]`` say which). ``truncated`` at ``max_time`` (180 s =
    1800 steps by default, the same step as the ``TimeLimit`` of the
    registration; pass ``max_episode_steps=ceil(max_time / 0.1)`` to
    ``gymnasium.make`` with another ``max_time``).

    ## Arguments

    * ``scenario``: ``"random"``, ``"crowd"``, ``"running"``, ``"recorded"``, a tuple
      of them or ``"mixed"`` (the paper's three); sampled uniformly per episode.
    * ``task``: ``"navigation"``, ``"guiding"``, ``"following"``, a tuple of them
      or ``"mixed"`` (all three, as in training); sampled uniformly per episode.
    * ``observation``: the observation variant.
    * ``history``: frames stacked in the observation (>= 1).
    * ``actions``: ``"discrete"`` or ``"continuous"``.
    * ``action_repeat``: world steps (0.1 s each) one action is held for (>= 1; the paper's: 1). The
      observation is encoded after every world step (the encoder's state is the planner's, which holds
      its command as long: :class:`~hybridnav.agents.policy.SDRLPlanner`), the rewards of the held steps
      are summed (and their terms), and an episode that ends during them ends the step. Beyond the
      paper: a command lasts at least ``action_repeat × 0.1`` s, and a learner's discount and
      advantage horizons (per action) span that many times more of the world's time.
    * ``max_time``: episode time limit [s].
    * ``reward_config``: a :class:`~hybridnav.agents.reward.RewardConfig`, a dict
      of its fields, or ``None`` for the defaults.
    * ``scenario_params``: keyword arguments of :func:`hybridnav.scenarios.make`
      (``n_pedestrians``, ``map``, ``world``, ...), except ``task`` and ``seed``.
    * ``render_mode``: ``None`` or ``"rgb_array"`` (a matplotlib drawing of the
      world, see :mod:`hybridnav.sim.render`).
    * ``maps``: map names every episode draws one of (``("open", "indoor")``:
      the open room or a generated floor), instead of ``scenario_params["map"]``; a ``recorded`` episode's map
      is its recording's scene.
    * ``waypoints``: beyond the paper: the observation's goal is the next
      waypoint of a route to the task's subgoal where walls hide it, and the
      progress reward is towards it (:class:`~hybridnav.agents.observation.ObservationEncoder`).
    * ``lookahead``: beyond the paper: the agents' check in the loop (discrete actions only). Before an
      action is executed, :class:`~hybridnav.agents.lookahead.Lookahead` (its defaults, predicting the people
      the observation variant sees: none for ``raw``, as :class:`~hybridnav.agents.policy.SDRLPlanner` does)
      replaces one it would not take by the nearest one it takes (:data:`NEAREST_ACTIONS`); the learner is
      trained in the world its planner acts in. ``info["overridden"]`` says when. Off by default.

    ``reset(options=...)`` takes ``"scenario"``, ``"task"`` and
    ``"scenario_seed"`` to run one particular episode (evaluation).

    ``info``: ``reward_terms``, ``outcome`` (``None`` while running),
    ``reason``, ``flag`` (the task flag), ``is_success``; ``reset`` also gives
    ``scenario``, ``task`` and ``scenario_seed``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str | Sequence[str] = "random",
        task: str | Sequence[str] = "navigation",
        observation: str = "complete",
        history: int = 1,
        actions: str = "discrete",
        action_repeat: int = 1,
        max_time: float = MAX_TIME,
        reward_config: RewardConfig | Mapping[str, Any] | None = None,
        scenario_params: Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        maps: Sequence[str] | None = None,
        waypoints: bool = False,
        lookahead: bool = False,
    ) -> None:
        self.scenarios = _names(scenario, scenarios.SCENARIOS, "scenario", scenarios.PAPER_SCENARIOS)
        self.tasks = _names(task, TASKS, "task")
        if observation not in VARIANTS:
            raise ValueError(f"CrowdEnv observation={observation!r} is invalid; allowed: one of {list(VARIANTS)}")
        if actions not in ACTIONS:
            raise ValueError(f"CrowdEnv actions={actions!r} is invalid; allowed: one of {list(ACTIONS)}")
        if isinstance(max_time, bool) or not (
            isinstance(max_time, numbers.Real) and math.isfinite(max_time) and max_time > 0
        ):
            raise ValueError(f"CrowdEnv max_time={max_time!r} is invalid; allowed: a time > 0 s")
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, numbers.Integral) or action_repeat < 1:
            raise ValueError(f"CrowdEnv action_repeat={action_repeat!r} is invalid; allowed: an integer >= 1")
        if not isinstance(lookahead, bool) or (lookahead and actions != "discrete"):
            raise ValueError(
                f"CrowdEnv lookahead={lookahead!r} is invalid; allowed: True (with discrete actions) or False"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"CrowdEnv render_mode={render_mode!r} is invalid; allowed: None or {self.metadata['render_modes']}"
            )
        params = dict(scenario_params or {})
        self.maps = self._maps(maps, params)
        for key in ("task", "seed"):
            if key in params:
                raise ValueError(
                    f"CrowdEnv scenario_params must not contain {key!r}; allowed: the other arguments of "
                    f"scenarios.make ({key} is the env's {'task argument' if key == 'task' else 'reset seed'})"
                )
        allowed = {f.name for f in dataclasses.fields(scenarios.ScenarioParams)} - {"task"}
        unknown = sorted(set(params) - allowed)
        if unknown:
            raise ValueError(f"CrowdEnv scenario_params {unknown[0]!r} is unknown; allowed: {sorted(allowed)}")
        # Validate the parameters now rather than at the first reset.
        world = scenarios.ScenarioParams(task="navigation", **params).world
        if isinstance(reward_config, Mapping):
            reward_config = RewardConfig(**reward_config)

        self.observation_variant = observation
        self.history = history
        self.action_kind = actions
        self.action_repeat = int(action_repeat)
        self.max_time = float(max_time)
        self.scenario_params = params
        self.render_mode = render_mode
        self.robot_config = world.robot
        #: The ``(v, w)`` of each discrete action on this robot (:func:`action_table`).
        self.actions = action_table(world.robot)
        self._commands = tuple((float(v), float(w)) for v, w in self.actions)  # the same, for a fast lookup
        #: The observation encoder and the reward (reset with every episode).
        self.encoder = ObservationEncoder(
            variant=observation, history=history, lidar_range=world.lidar.range_max, waypoints=waypoints
        )
        self.reward_function = Reward(reward_config if reward_config is not None else RewardConfig())
        #: The check that replaces actions before they are executed (``lookahead=True``), else ``None``.
        self.lookahead = Lookahead(people=observation != "raw") if lookahead else None
        self.observation_space = spaces.Box(
            low=np.asarray(self.encoder.low, dtype=np.float32),
            high=np.asarray(self.encoder.high, dtype=np.float32),
            shape=(self.encoder.size,),
            dtype=np.float32,
        )
        if actions == "discrete":
            self.action_space: spaces.Space = spaces.Discrete(len(self.actions))
        else:
            rc = self.robot_config
            self.action_space = spaces.Box(
                low=np.array([rc.v_min, -rc.w_max], dtype=np.float32),
                high=np.array([rc.v_max, rc.w_max], dtype=np.float32),
                dtype=np.float32,
            )
        self.episode: Episode | None = None

    @staticmethod
    def _maps(maps: Sequence[str] | None, params: Mapping[str, Any]) -> tuple[str, ...]:
        """The maps episodes draw from (one: the scenario parameters' own)."""
        if maps is None:
            return ()
        names = (maps,) if isinstance(maps, str) else tuple(maps)
        if not names or "map" in params or not all(isinstance(m, str) for m in names):
            raise ValueError(
                f"CrowdEnv maps={maps!r} is invalid; allowed: a non-empty sequence of map names, "
                "and no 'map' in scenario_params"
            )
        for name in names:
            scenarios.scenario_map(name, 0)  # a bad name fails here, with the map's own message
        return names

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenario", "task", "scenario_seed"})
        if unknown:
            raise ValueError(
                f"CrowdEnv.reset option {unknown[0]!r} is unknown; allowed: 'scenario', 'task', 'scenario_seed'"
            )
        rng = self.np_random
        for _ in range(_START_TRIES):
            # Always the same draws in the same order, whatever the options, so
            # that the generator's stream does not depend on them.
            name = (
                self.scenarios[int(rng.integers(len(self.scenarios)))] if len(self.scenarios) > 1 else self.scenarios[0]
            )
            task = self.tasks[int(rng.integers(len(self.tasks)))] if len(self.tasks) > 1 else self.tasks[0]
            sc_seed = int(rng.integers(_MAX_SEED))
            the_map = self.maps[int(rng.integers(len(self.maps)))] if len(self.maps) > 1 else None
            the_map = self.maps[0] if len(self.maps) == 1 else the_map
            name = options.get("scenario", name)
            task = options.get("task", task)
            sc_seed = int(options.get("scenario_seed", sc_seed))
            params = (
                self.scenario_params
                if the_map is None or name == "recorded"
                else {**self.scenario_params, "map": the_map}
            )
            sc = scenarios.make(name, sc_seed, task=task, **params)
            episode = Episode(sc, self.max_time)
            if not episode.done or "scenario_seed" in options:
                break
        if episode.done:
            raise RuntimeError(
                f"CrowdEnv.reset: scenario {name!r} (task {task!r}, seed {sc_seed}) starts in collision: "
                f"{episode.reason}"
            )
        self.episode = episode
        self.encoder.reset(episode.info)
        self.reward_function.reset(episode)
        obs = self.encoder.encode(episode.observe())
        return obs, {"scenario": name, "task": task, "scenario_seed": sc_seed, "flag": int(episode.flag)}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        episode = self.running()
        command, overridden = self.executed(action)
        total = Held()
        for _ in range(self.action_repeat):
            obs, reward, terms = self.world_step(command)
            total.add(reward, terms)
            if episode.done:
                break
        info = step_info(episode, total.terms(), overridden)
        truncated = episode.outcome == "timeout"
        terminated = episode.done and not truncated
        return obs, total.reward, terminated, truncated, info

    def world_step(self, command: tuple[float, float]) -> tuple[np.ndarray, float, dict[str, float]]:
        """One world step of the running episode with ``command``: its observation, reward and reward terms."""
        episode = self.episode
        episode.step(*command)
        obs = self.encoder.encode(episode.observe())
        reward, terms = self.reward_function(episode, self.encoder.subgoal)
        return obs, float(reward), terms

    @property
    def reward_config(self) -> RewardConfig:
        """The reward's constants; set a :class:`~hybridnav.agents.reward.RewardConfig` or a dict of its fields to
        change them from the next step on (a curriculum stage's, :mod:`hybridnav.agents.train`)."""
        return self.reward_function.config

    @reward_config.setter
    def reward_config(self, config: RewardConfig | Mapping[str, Any]) -> None:
        self.reward_function.configure(RewardConfig(**config) if isinstance(config, Mapping) else config)

    def running(self) -> Episode:
        """The running episode (``RuntimeError`` before :meth:`reset` and after its end)."""
        episode = self.episode
        if episode is None:
            raise RuntimeError("CrowdEnv.step called before reset")
        if episode.done:
            raise RuntimeError(f"CrowdEnv.step called after the episode ended ({episode.outcome}); call reset")
        return episode

    def command(self, action: Any) -> tuple[float, float]:
        """The ``(v [m/s], w [rad/s])`` of an action (before the world clips it to the robot's limits)."""
        if self.action_kind == "discrete":
            a = np.asarray(action).reshape(-1)  # an int, a NumPy integer, or a one-element array (SB3)
            if (
                a.shape != (1,)
                or a.dtype.kind not in "iuf"
                or not float(a[0]).is_integer()
                or not 0 <= a[0] < len(self._commands)
            ):
                raise ValueError(
                    f"CrowdEnv action {action!r} is invalid; allowed: an integer 0..{len(self._commands) - 1} "
                    f"(a non-integral value is refused, never rounded)"
                )
            return self._commands[int(a[0])]
        try:
            a = np.asarray(action, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            a = np.full(0, np.nan)
        if a.shape != (2,) or not np.isfinite(a).all():
            raise ValueError(f"CrowdEnv action {action!r} is invalid; allowed: (v, w), shape (2,), finite numbers")
        return float(a[0]), float(a[1])

    def executed(self, action: Any) -> tuple[tuple[float, float], bool]:
        """The command the running episode executes for ``action``, and whether the lookahead replaced it."""
        command = self.command(action)
        if self.lookahead is None:
            return command, False
        proposed = int(np.asarray(action).reshape(-1)[0])
        obs = self.running().observe()
        chosen = self.lookahead.choose(NEAREST_ACTIONS[proposed], obs, self.actions, self.robot_config)
        return self._commands[chosen], chosen != proposed

    def render(self) -> np.ndarray | None:
        """An RGB image ``(H, W, 3)`` uint8 of the world now (``render_mode="rgb_array"``), else ``None``."""
        if self.render_mode != "rgb_array":
            return None
        if self.episode is None:
            raise RuntimeError("CrowdEnv.render called before reset")
        # Imported here: only rendering needs matplotlib.
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from hybridnav.sim import render as drawing

        e = self.episode
        frame = drawing.Frame.from_world(e.world, goal=e.task.goal, subgoal=e.subgoal, vip=e.task.vip)
        w, h = e.world.map.size
        fig = Figure(figsize=(6.0, min(max(6.0 * h / w, 2.0), 8.0)), dpi=80)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.1, 0.1, 0.85, 0.82))
        drawing.draw_frame(ax, e.world.map, frame, legend=False)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class Held:
    """The reward of one action over the world steps it is held for (``action_repeat``): summed in step
    order, terms too (so that they still sum to it); one step's alone, unchanged."""

    def __init__(self) -> None:
        self.reward, self._terms = 0.0, [0.0] * len(TERMS)

    def add(self, reward: float, terms: Mapping[str, float]) -> None:
        self.reward += reward
        self._terms = [a + terms[name] for a, name in zip(self._terms, TERMS, strict=True)]

    def terms(self) -> dict[str, float]:
        return dict(zip(TERMS, self._terms, strict=True))


def step_info(episode: Episode, terms: dict[str, float], overridden: bool) -> dict[str, Any]:
    """The ``info`` of :meth:`CrowdEnv.step` after ``episode`` stepped, with the reward ``terms``, and whether the
    lookahead replaced the action (``overridden``)."""
    outcome = episode.outcome
    return {
        "reward_terms": terms,
        "outcome": outcome,
        "reason": episode.reason,
        "flag": int(episode.flag),
        "is_success": outcome == "success",
        "overridden": overridden,
    }


class EnvBatch:
    """``n`` :class:`CrowdEnv` stepped together with SB3's auto-reset, their observations written into ``obs``.

    The core of :class:`hybridnav.agents.vec_env.CrowdVecEnv`; it lives here
    so that the vec env's worker processes (:func:`serve_batch`) need not
    import stable-baselines3 (and torch).

    ``batched=True`` (default): the crowds of all envs step in one numba call
    (:func:`~hybridnav.sim.world.crowd_step_batch`, between each episode's
    ``begin_step`` and ``end_step``), then the lidar, the observation and the
    reward of all of them are one numba call each over stacked arrays
    (:func:`~hybridnav.sim.lidar.cast_rays_batch`,
    :func:`~hybridnav.agents.observation.encode_batch`,
    :func:`~hybridnav.agents.reward.reward_batch`): the envs' own arrays are
    views of those stacks (:class:`~hybridnav.sim.batch.Stacks`), and each
    stage runs the single env's own kernel per row, so the result is
    :meth:`CrowdEnv.step`'s, bit for bit. ``batched=False`` calls
    :meth:`CrowdEnv.step` of each env in a loop (the reference the batch
    is measured and tested against).
    """

    def __init__(self, n: int, obs: np.ndarray, env_kwargs: dict[str, Any], batched: bool = True) -> None:
        self.envs = [CrowdEnv(**env_kwargs) for _ in range(n)]
        self.obs = obs
        self.rewards = np.zeros(n, dtype=np.float32)
        self.dones = np.zeros(n, dtype=bool)
        self.batched = batched
        self._stacks = Stacks(n)
        # Per env: the task after the step, and its episode's constants.
        self._events = np.zeros(n, dtype=np.bool_)
        self._kernel: Any = None  # the worlds' kernel_list, for crowd_step_batch; None: to be gathered
        self._flag = np.zeros(n, dtype=np.int64)
        self._subgoal = np.zeros((n, 2))
        self._steps = np.zeros(n, dtype=np.int64)
        self._outcome = np.zeros(n, dtype=np.int64)
        self._vip = np.full(n, -1, dtype=np.int64)
        self._follow = np.full(n, np.inf)  # the task's follow distance (reward.follow_distance)
        self._max_steps = np.ones(n, dtype=np.int64)  # the episode's
        self._encoder_steps = np.ones(n, dtype=np.int64)  # the encoder's (time = step / this)
        self._perception = np.zeros(n)
        self._limits = np.zeros((3, n))  # robot radius, v_max, w_max
        self._reward = np.zeros(n)
        self._terms = np.zeros((n, len(TERMS)))
        self._scans = np.zeros((n, N_BEAMS))

    def reset(self, seeds: Sequence[int | None], options: Sequence[dict]) -> list[dict]:
        infos = []
        for i, env in enumerate(self.envs):
            self.obs[i], info = env.reset(seed=seeds[i], options=options[i] or None)
            self._bind(i)
            infos.append(info)
        return infos

    def _bind(self, i: int) -> None:
        """Env ``i``'s new episode into row ``i`` of the stacks (its arrays become views of them)."""
        if not self.batched:
            return
        env = self.envs[i]
        episode = env.episode
        world, s = episode.world, self._stacks
        s.bind_fields(i, world, "crowd")
        s.bind("robot_state", i, world, "robot_state")
        s.put("segments", i, world.map.segments)
        s.put("circles", i, world.map.circles)
        self._kernel = None  # gathered afresh at the next step (this world's arrays are new)
        s.bind("frames", i, env.encoder, "_frames")
        s.bind("prev", i, env.reward_function, "_prev")
        s.bind("prev_command", i, env.reward_function, "_prev_command")
        self._vip[i] = -1 if episode.task.vip is None else episode.task.vip
        self._follow[i] = follow_distance(episode.task.config)
        self._max_steps[i] = episode.max_steps
        self._encoder_steps[i] = env.encoder.max_steps
        self._perception[i] = episode.perception_range
        rc = world.robot.config
        self._limits[:, i] = rc.radius, rc.v_max, rc.w_max

    def step(self, actions: np.ndarray) -> tuple[list[dict], dict[int, dict]]:
        """Step every env with its action, resetting those that end; returns ``(infos, reset_infos)``.

        Batched, an action held for ``action_repeat`` world steps is that many batched world steps while
        every env runs; once one has ended, the others finish their held steps one env at a time
        (:meth:`CrowdEnv.world_step`, the same kernels on the same stacked arrays).
        """
        if not self.batched:
            results = [env.step(actions[i]) for i, env in enumerate(self.envs)]
            return self._finish([r[0] for r in results], [r[1] for r in results], [r[4] for r in results])
        episodes = [env.running() for env in self.envs]
        executed = [env.executed(actions[i]) for i, env in enumerate(self.envs)]
        commands = [command for command, _ in executed]
        # The held steps' sums, as Held sums them (in step order, from 0.0).
        reward, terms = np.zeros(len(self.envs)), np.zeros((len(self.envs), len(TERMS)))
        running = list(range(len(self.envs)))
        for _ in range(self.envs[0].action_repeat):
            if len(running) == len(self.envs):
                self._world_step(episodes, commands)
                reward += self._reward
                terms += self._terms
            else:
                for i in running:
                    self.obs[i], r, step_terms = self.envs[i].world_step(commands[i])
                    reward[i] += r
                    terms[i] += [step_terms[name] for name in TERMS]
            running = [i for i in running if not episodes[i].done]
            if not running:
                break
        infos = [
            step_info(e, dict(zip(TERMS, t, strict=True)), overridden)
            for e, t, (_, overridden) in zip(episodes, terms.tolist(), executed, strict=True)
        ]
        return self._finish(None, reward, infos)

    def _world_step(self, episodes: list[Episode], commands: list[tuple[float, float]]) -> None:
        """One world step of every env, batched: observations into :attr:`obs`, rewards and terms into
        ``_reward`` and ``_terms``."""
        for e, command in zip(episodes, commands, strict=True):
            e.begin_step(*command)
        s, counts, scans = self._stacks.arrays, self._stacks.counts, self._scans
        world = episodes[0].world  # one config: the envs share their arguments
        if self._kernel is None:
            self._kernel = kernel_list([e.world for e in episodes])
        crowd_step_batch(self._events, self._kernel)
        for e, events in zip(episodes, self._events.tolist(), strict=True):
            e.end_step(events)
        self._flag[:] = [e.flag for e in episodes]
        self._subgoal[:] = [
            env.encoder.target(e.world.robot.pose[:2], e.subgoal) for env, e in zip(self.envs, episodes, strict=True)
        ]
        self._steps[:] = [e.world.steps for e in episodes]
        self._outcome[:] = [outcome_code(e.outcome) for e in episodes]
        lidar = world.config.lidar
        cast_rays_batch(
            scans,
            s["robot_state"],
            math.radians(lidar.angle_min_deg),
            lidar.increment,
            lidar.range_max,
            s["pos"],
            s["radius"],
            counts["pos"],
            s["circles"],
            counts["circles"],
            s["segments"],
            counts["segments"],
        )
        for e, ranges in zip(episodes, scans, strict=True):
            e.world.take_scan(ranges)
        encode_batch(
            self.obs,
            s["frames"],
            self._steps,
            self._encoder_steps,
            self._flag,
            s["robot_state"],
            self._limits[0],
            self._subgoal,
            scans,
            counts["pos"],
            s["pos"],
            s["vel"],
            s["radius"],
            s["kind"],
            s["state"],
            s["segments"],
            counts["segments"],
            s["circles"],
            counts["circles"],
            self._perception,
            self._vip,
            self.envs[0].encoder.mask,
        )
        reward_batch(
            self._reward,
            self._terms,
            self.envs[0].reward_function.params,
            self._outcome,
            scans,
            s["robot_state"],
            self._limits[0],
            self._limits[1],
            self._limits[2],
            s["prev"],
            s["prev_command"],
            counts["pos"],
            s["pos"],
            s["vel"],
            s["radius"],
            s["kind"],
            s["state"],
            self._subgoal,
            self._flag,
            self._vip,
            self._follow,
            self._steps,
            self._max_steps,
        )

    def _finish(
        self, obs: list[np.ndarray] | None, rewards: Any, infos: list[dict]
    ) -> tuple[list[dict], dict[int, dict]]:
        """Store the step's observations (``None``: already in :attr:`obs`), rewards and ends; reset the ended envs."""
        reset_infos = {}
        self.rewards[:] = rewards
        for i, env in enumerate(self.envs):
            info = infos[i]
            truncated = info["outcome"] == "timeout"
            done = info["outcome"] is not None
            self.dones[i] = done
            info["TimeLimit.truncated"] = truncated
            o = self.obs[i] if obs is None else obs[i]
            if done:
                info["terminal_observation"] = o.copy() if obs is None else o
                o, reset_infos[i] = env.reset()
                self._bind(i)
            self.obs[i] = o
        return infos, reset_infos

    def call(self, what: str, name: str, indices: Sequence[int], args: tuple, kwargs: dict) -> list[Any]:
        envs = [self.envs[i] for i in indices]
        if what == "get_attr":
            return [getattr(env, name) for env in envs]
        if what == "set_attr":
            for env in envs:
                setattr(env, name, args[0])
            return [None] * len(envs)
        if what == "env_method":
            return [getattr(env, name)(*args, **kwargs) for env in envs]
        if what == "env_is_wrapped":
            from stable_baselines3.common.env_util import is_wrapped

            return [is_wrapped(env, args[0]) for env in envs]
        raise ValueError(f"unknown call {what!r}")

    def close(self) -> None:
        for env in self.envs:
            env.close()


def serve_batch(
    conn: Connection, shared: Any, rows: tuple[int, int], size: int, env_kwargs: dict[str, Any], batched: bool = True
) -> None:
    """A worker process of ``CrowdVecEnv``: an :class:`EnvBatch` of rows ``[lo, hi)`` of a shared observation batch.

    Commands come through ``conn`` as ``(command, payload)``: ``step``,
    ``reset``, ``call`` and ``close``; every answer is ``("ok", result)`` or
    ``("error", message)``.
    """
    lo, hi = rows
    obs = np.frombuffer(shared, dtype=np.float32).reshape(-1, size)[lo:hi]
    batch = None
    try:
        batch = EnvBatch(hi - lo, obs, env_kwargs, batched)
        conn.send(("ok", None))
        while True:
            cmd, payload = conn.recv()
            try:
                if cmd == "step":
                    infos, reset_infos = batch.step(payload)
                    result: Any = (batch.rewards, batch.dones, infos, reset_infos)
                elif cmd == "reset":
                    result = batch.reset(*payload)
                elif cmd == "call":
                    result = batch.call(*payload)
                elif cmd == "close":
                    batch.close()
                    conn.send(("ok", None))
                    return
                else:
                    raise ValueError(f"unknown command {cmd!r}")
            except Exception as err:
                conn.send(("error", f"{type(err).__name__}: {err}\n{traceback.format_exc()}"))
            else:
                conn.send(("ok", result))
    except (EOFError, KeyboardInterrupt):
        pass
    except Exception as err:  # construction failed: tell the parent
        conn.send(("error", f"{type(err).__name__}: {err}\n{traceback.format_exc()}"))
    finally:
        conn.close()


ENV_ID = "hybridnav/Crowd-v0"
"""The gymnasium id of :class:`CrowdEnv`, registered when this module is imported."""
if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="hybridnav.agents.env:CrowdEnv",
        # The env's own time limit: MAX_TIME = 180 s at dt = 0.1 s (Episode ends with "timeout" at the same step).
        max_episode_steps=1800,
    )

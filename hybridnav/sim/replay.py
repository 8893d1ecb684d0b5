"""Recorded people in a world: a :class:`Replayer` moves a world's recorded rows along a recording's window.

Two modes (:data:`REPLAY_MODES`):

- ``exact``: each person is where the recording has them at every step, and
  the robot is invisible to them (as SocNavBench and CrowdNav's real-data
  setups replay people). Their rows are ``scripted``
  (:class:`~hybridnav.sim.crowd.Crowd`): no force moves them; the world's
  other people (a guiding task's VIP) react to them as to anyone.
- ``reactive``: each person pursues its own track as a moving target, the
  point ``lead`` seconds ahead on it, at the pace that reaches it in that
  time: through the social force and the crowd's awareness model, so that
  they steer around the robot and the others when they must and return to
  their tracks.

In both, a person enters the scene where their track begins (placed there
with the recorded velocity) and leaves it where it ends; out of the scene a
row is parked far outside the map, scripted, where nothing sees or touches it.
A recording's track begins where its annotation does, often mid-scene: a
person whose track would begin (or resume after a gap) within
:data:`ENTRY_CLEARANCE` of the robot waits out of the scene until the robot
is farther, and enters where their track is by then, instead of appearing on
the robot (those present at the window's start are there from the start).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.settings import number, one_of, validate
from hybridnav.sim.crowd import Crowd
from hybridnav.sim.recordings import Replay

__all__ = ["ENTRY_CLEARANCE", "MAX_PURSUIT_SPEED", "REPLAY_MODE", "REPLAY_MODES", "Replayer", "parking"]

REPLAY_MODES = ("exact", "reactive")
REPLAY_MODE = one_of(REPLAY_MODES)
MAX_PURSUIT_SPEED = 2.5
"""[m/s] the fastest a reactive person walks to catch up with its track."""
ENTRY_CLEARANCE = 2.0
"""[m] a recorded person enters the scene no closer than this to the robot's centre (a second's walk from it)."""
_PARK_DISTANCE = 1000.0  # [m] beyond the map's corner, farther than any sensor or force reaches


def parking(bounds: tuple[float, float, float, float], n: int) -> np.ndarray:
    """``(n, 2)`` spots [m] for rows out of the scene: far beyond the map's lower-left corner, 2 m apart."""
    xmin, ymin = bounds[0], bounds[1]
    spots = np.zeros((n, 2))
    spots[:, 0] = xmin - _PARK_DISTANCE - 2.0 * np.arange(n)
    spots[:, 1] = ymin - _PARK_DISTANCE
    return spots


class Replayer:
    """Moves rows ``rows`` of a world's crowd along ``replay`` (step ``k`` of the world is step ``k`` of the replay).

    Args:
        replay: the recording's window, at the world's step.
        mode: one of :data:`REPLAY_MODES`.
        rows: ``(N,)`` the crowd's rows of the replay's people, in its column order.
        bounds: the map's bounds (where rows out of the scene are parked).
        lead: [s] how far ahead on its track a reactive person aims.
    """

    def __init__(
        self,
        replay: Replay,
        mode: str,
        rows: np.ndarray,
        bounds: tuple[float, float, float, float],
        lead: float = 1.0,
    ) -> None:
        self.replay = replay
        self.mode = validate("replay", mode, REPLAY_MODE)
        self.rows = np.asarray(rows, dtype=np.int64)
        if self.rows.shape != (replay.people,):
            raise ValueError(f"Replayer rows: {self.rows.shape[0]} rows for {replay.people} recorded people")
        self.lead_steps = max(1, round(validate("Replayer lead", lead, number(gt=0), "s") / replay.dt))
        self._lead = self.lead_steps * replay.dt
        self._park = parking(bounds, replay.people)
        self._was_present = np.zeros(replay.people, dtype=bool)
        # (T, N): each person's latest step in the scene up to every step (pursuit targets never pass it).
        steps = np.arange(replay.steps)[:, None]
        self._last_seen = np.maximum.accumulate(np.where(replay.present, steps, -1), axis=0)

    def apply(self, crowd: Crowd, k: int, robot: np.ndarray) -> None:
        """Set the replayed rows of ``crowd`` for the step that ends at replay step ``k`` (beyond the window's
        end, everyone has left), the robot at ``robot`` ``(x, y, ...)``."""
        r = self.replay
        _apply(
            crowd,
            float(robot[0]),
            float(robot[1]),
            self.rows,
            r.pos,
            r.vel,
            r.present,
            self._last_seen,
            self._park,
            self._was_present,
            k,
            self.mode == "exact",
            self.lead_steps,
            self._lead,
        )


@njit(cache=True)
def _apply(crowd, rx, ry, rows, pos, vel, present, last_seen, park, was_present, k, exact, lead_steps, lead):
    """:meth:`Replayer.apply`'s kernel: ``was_present`` ``(N,)`` is updated to step ``k``'s presence (a person
    held out of the scene near the robot, :data:`ENTRY_CLEARANCE`, is not present yet)."""
    steps = pos.shape[0]
    ahead = min(k + lead_steps, steps - 1)
    for j in range(rows.shape[0]):
        i = rows[j]
        here = k < steps and present[k, j]
        if here and k > 0 and not was_present[j]:  # entering: not on the robot
            here = (pos[k, j, 0] - rx) ** 2 + (pos[k, j, 1] - ry) ** 2 >= ENTRY_CLEARANCE**2
        if not here:  # out of the scene: parked, still
            crowd.scripted[i] = True
            crowd.pos[i, 0], crowd.pos[i, 1] = park[j, 0], park[j, 1]
            crowd.vel[i, 0], crowd.vel[i, 1] = 0.0, 0.0
            crowd.goal[i, 0], crowd.goal[i, 1] = park[j, 0], park[j, 1]
            crowd.speed[i] = 0.0
        elif exact or not was_present[j]:
            # Exact: where the recording has them. Reactive and entering: placed where the track begins (the
            # steps are theirs from the next one on).
            crowd.scripted[i] = True
            crowd.pos[i, 0], crowd.pos[i, 1] = pos[k, j, 0], pos[k, j, 1]
            crowd.vel[i, 0], crowd.vel[i, 1] = vel[k, j, 0], vel[k, j, 1]
            crowd.goal[i, 0], crowd.goal[i, 1] = pos[ahead, j, 0], pos[ahead, j, 1]
            if not present[ahead, j]:
                crowd.goal[i, 0], crowd.goal[i, 1] = pos[last_seen[ahead, j], j, 0], pos[last_seen[ahead, j], j, 1]
        else:
            # The target: lead steps ahead on the track, no later than the person's last step in the scene.
            t = ahead if present[ahead, j] else last_seen[ahead, j]
            crowd.scripted[i] = False
            crowd.goal[i, 0], crowd.goal[i, 1] = pos[t, j, 0], pos[t, j, 1]
            gap = math.sqrt((pos[t, j, 0] - crowd.pos[i, 0]) ** 2 + (pos[t, j, 1] - crowd.pos[i, 1]) ** 2)
            crowd.speed[i] = min(gap / lead, MAX_PURSUIT_SPEED)
        was_present[j] = here

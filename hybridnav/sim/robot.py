"""The differential-drive robot: unicycle kinematics and limits, defined once.

:func:`unicycle_step` is the only definition of the robot's motion model.
The world steps the robot with it, and the MPC baseline builds its casadi
prediction model from the same function by passing casadi's ``sin``/``cos``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.settings import checked_init, number, setting

__all__ = ["Robot", "RobotConfig", "unicycle_step", "wrap_angle"]


def wrap_angle(a: Any) -> Any:
    """Wrap an angle (scalar or array) [rad] into ``[-pi, pi)``."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def unicycle_step(
    x: Any,
    y: Any,
    theta: Any,
    v: Any,
    w: Any,
    dt: float,
    sin: Callable[[Any], Any] = math.sin,
    cos: Callable[[Any], Any] = math.cos,
) -> tuple[Any, Any, Any]:
    """Advance a unicycle by ``dt`` [s] at linear speed ``v`` [m/s] and turn rate ``w`` [rad/s].

    Second-order (midpoint heading) integration: exact for straight motion
    and for turning on the spot, error O((w dt)^2) on arcs; smooth in all
    arguments, so that symbolic callers (casadi) can use it. ``theta`` is not
    wrapped here (the caller decides). Pass ``sin``/``cos`` of another
    algebra (``numpy``, ``casadi``) to evaluate it there.
    """
    heading = theta + 0.5 * w * dt
    return x + v * dt * cos(heading), y + v * dt * sin(heading), theta + w * dt


@checked_init
@dataclass(frozen=True)
class RobotConfig:
    """Robot body and command limits.

    Defaults are the paper's robot (TurtleBot3 Burger class): max 0.22 m/s,
    radius 0.3 m (authors' code), turn rate up to 2.84 rad/s (Burger spec).
    """

    radius: float = setting(0.3, unit="m", check=number(gt=0), doc="body radius")
    v_min: float = setting(0.0, unit="m/s", check=number(le=0), doc="most negative linear speed (0: no reversing)")
    v_max: float = setting(0.22, unit="m/s", check=number(gt=0), doc="largest linear speed")
    w_max: float = setting(2.84, unit="rad/s", check=number(gt=0), doc="symmetric turn-rate limit")

    def clip(self, v: float, w: float) -> tuple[float, float, bool]:
        """Clip a command to the limits; returns ``(v, w, clipped)``."""
        vc = min(self.v_max, max(self.v_min, v))
        wc = min(self.w_max, max(-self.w_max, w))
        return vc, wc, (vc != v) or (wc != w)


class Robot:
    """Robot state: pose ``(x, y, theta)`` [m, m, rad] and the last applied command ``(v, w)``."""

    def __init__(self, config: RobotConfig, pose: tuple[float, float, float]) -> None:
        self.config = config
        self.x, self.y, self.theta = (float(c) for c in pose)
        self.v = 0.0
        self.w = 0.0

    @property
    def pose(self) -> np.ndarray:
        """``(x, y, theta)`` [m, m, rad]."""
        return np.array([self.x, self.y, self.theta])

    @property
    def position(self) -> np.ndarray:
        """``(x, y)`` [m]."""
        return np.array([self.x, self.y])

    @property
    def velocity(self) -> np.ndarray:
        """World-frame velocity ``(vx, vy)`` [m/s]."""
        return np.array([self.v * math.cos(self.theta), self.v * math.sin(self.theta)])

    def step(self, v: float, w: float, dt: float) -> bool:
        """Apply a command for ``dt`` [s] after clipping it; returns whether it was clipped."""
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"robot command must be finite, got v={v}, w={w}")
        v, w, clipped = self.config.clip(v, w)
        x, y, theta = unicycle_step(self.x, self.y, self.theta, v, w, dt)
        self.x, self.y, self.theta = x, y, float(wrap_angle(theta))
        self.v, self.w = v, w
        return clipped

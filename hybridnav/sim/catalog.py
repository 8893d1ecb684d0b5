"""Maps by name: the one place that knows every kind of map (built-in rooms, generated floors, ROS map files).

:func:`get` uses :mod:`hybridnav.sim.maps` (``Map``, the built-in rooms),
:mod:`hybridnav.sim.indoor` and :mod:`hybridnav.sim.rosmap`; none of those
imports this module, so the map modules form no circle.
"""

from __future__ import annotations

import re
from pathlib import Path

from hybridnav.sim.indoor import indoor
from hybridnav.sim.maps import MAPS, Map, open_room
from hybridnav.sim.rosmap import load_ros_map

__all__ = ["get"]


def get(name: str | Path | Map, seed: int = 0) -> Map:
    """A map by name, a ROS ``.yaml`` path, or a :class:`Map` (returned as it is).

    Names: ``"open"``, ``"open WxH"``, ``"station"``, and the generated
    ``"indoor"`` / ``"indoor WxH"`` (:func:`hybridnav.sim.indoor.indoor`),
    whose layout is drawn from ``seed``.
    """
    if isinstance(name, Map):
        return name
    text = str(name)
    if text in MAPS:
        return MAPS[text]()
    number = r"((?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"  # what f"{x:g}" writes: 20, 12.5, 1e+06
    sized = re.fullmatch(f"(open|indoor) {number}x{number}", text)
    if text == "indoor" or (sized and sized[1] == "indoor"):
        return indoor(seed, *((float(sized[2]), float(sized[3])) if sized else ()))
    if sized:  # the name an open_room(width, height) carries
        return open_room(float(sized[2]), float(sized[3]))
    if text.endswith((".yaml", ".yml")):
        return load_ros_map(text)
    raise ValueError(
        f"map: unknown map {text!r}; allowed: {sorted([*MAPS, 'indoor'])}, 'open WxH', 'indoor WxH' (W, H in m) "
        f"or a path to a ROS map .yaml file"
    )

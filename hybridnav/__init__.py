"""hybridnav: crowd navigation for mobile service robots.

>>> from hybridnav import scenarios, run_episode
>>> from hybridnav.planners import make_planner
>>> res = run_episode(scenarios.make("random", seed=3), make_planner("reference"))
"""

from hybridnav import scenarios
from hybridnav.episode import EpisodeResult, run_episode

__all__ = ["EpisodeResult", "run_episode", "scenarios"]
__version__ = "0.1.0"

# Gymnasium registration of the agents' environment (gymnasium is the optional "rl" extra).
try:
    import gymnasium as _gymnasium
except ImportError:
    _gymnasium = None
if _gymnasium is not None and "hybridnav/Crowd-v0" not in _gymnasium.registry:
    _gymnasium.register(
        id="hybridnav/Crowd-v0",
        entry_point="hybridnav.agents.env:CrowdEnv",
        # The env's own time limit: MAX_TIME = 180 s at dt = 0.1 s (Episode ends with "timeout" at the same step).
        max_episode_steps=1800,
    )

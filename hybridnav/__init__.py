"""hybridnav: crowd navigation for mobile service robots.

>>> from hybridnav import scenarios, run_episode
>>> from hybridnav.planners import make_planner
>>> res = run_episode(scenarios.make("random", seed=3), make_planner("reference"))
"""

from hybridnav import scenarios
from hybridnav.episode import EpisodeResult, run_episode

__all__ = ["EpisodeResult", "run_episode", "scenarios"]
__version__ = "0.1.0"

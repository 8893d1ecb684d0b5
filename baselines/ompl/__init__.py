"""OMPL baselines: a global path on the static map, the ``ompl`` planner and the ``ompl+<local>`` hybrid.

The pieces, from the bottom up, one module each (:mod:`.settings` holds their settings):

* :class:`~hybridnav.sim.clearance.ClearanceGrid` (in the world package, shared with
  the crowd's routing) — the distance from every cell of a grid over the map to
  its nearest solid, looked up by the validity checks.
* :class:`~baselines.ompl.paths.OMPLPathPlanner` (:mod:`.paths`) — collision-free 2D paths ``(K, 2)`` on the
  static map with OMPL (a ``RealVectorStateSpace(2)``: a round robot needs no
  heading to plan), robot radius + margin as the clearance, optional
  keep-out discs (pedestrians) on top, configurable planner (RRTConnect,
  RRT*, informed RRT*, PRM, BIT*), a time budget, path simplification and
  seeded, reproducible sampling. ``None`` when there is no path.
* :class:`~baselines.ompl.planner.OMPLPlanner` (:mod:`.planner`, ``make_planner("ompl")``) — plans from the robot to
  the task's subgoal, replans when pedestrians (inflated discs at their
  predicted positions) block the path, when the subgoal moves, when the robot
  strays or periodically, and follows the path with pure pursuit, slowing
  and stopping for a pedestrian on the path ahead.
     :class:`~baselines.ompl.planner.OMPLGlobalPlanner` (``make_planner("ompl+<local>")``, e.g.
  ``"ompl+mpc"``) — the hybrid stack: an OMPL path on the static map whose
  next waypoint becomes the subgoal handed to any local planner.

Reproducibility: OMPL draws from one process-wide seed generator. Every
:meth:`~baselines.ompl.paths.OMPLPathPlanner.plan` reseeds it from ``(seed, call number)`` and
builds its planner objects afresh, so that a planner's paths depend on its
seed and its own history only. A solve ends on an iteration budget
(``PathSettings.max_iterations``), not on the clock (``time_limit`` is a safety
net well beyond it), and the simplifier runs to convergence (``simplifyMax``):
paths do not depend on the machine's speed or load (under a wall-clock limit
a hard solve ends wherever the clock stops it, and the same episode comes out
differently on a loaded machine: ``docs/results.md``). The asymptotically optimal planners are reproducible
as long as the budget stops them before ``time_limit`` does. ``"prm"`` grows its
roadmap in a second thread and is not reproducible. Planning from several
threads at once is not supported (the seed generator is shared).
"""

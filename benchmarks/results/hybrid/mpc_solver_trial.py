"""One-off (issue 31, the turn flips): ``benchmarks/hybrid_design.py`` with the real-time MPC's solver changed.

    python benchmarks/results/hybrid/mpc_solver_trial.py [--warm JSON] [--shift nearest] -- HYBRID_DESIGN_ARGS

``--warm``: options merged into the warm-started (real-time) ``sqpmethod`` of ``baselines.mpc`` (e.g.
``{"max_iter": 3, "max_iter_ls": 3}``, ``{"convexify_strategy": "regularize"}``, or a ``qpsol_options`` of its
own); ``--shift nearest``: the previous plan, the warm start, shifted to its nearest step (the code: its step
begun). The rest goes to hybrid_design.py as it is.
"""

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import casadi as ca
import hybrid_design

import baselines.mpc as mpc

parser = argparse.ArgumentParser()
parser.add_argument("--warm", type=json.loads, default={})
parser.add_argument("--shift", choices=("begun", "nearest"), default="begun")
args, rest = parser.parse_known_args()
original = mpc._solvers


def solvers(c, problem):
    cold, warm = original(c, problem)
    if c.solver != "rti" or not args.warm:
        return cold, warm
    base = mpc._QUIET | {
        "qpsol": "hpipm",
        "qpsol_options": {"hpipm": mpc._HPIPM, "error_on_fail": False},
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "max_iter": c.max_iter,
        "tol_pr": c.tol,
        "tol_du": c.tol,
    }
    options = base | {"max_iter": c.rti_iterations, "max_iter_ls": 0} | args.warm
    return cold, ca.nlpsol("mpc_warm", "sqpmethod", problem, options)


mpc._solvers = solvers
if args.shift == "nearest":
    mpc._Plan.index = lambda self, dt: int(self.elapsed / dt + 0.5 + 1e-9)
sys.argv = ["hybrid_design.py", *(a for a in rest if a != "--")]
hybrid_design.main()

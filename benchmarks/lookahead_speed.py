"""The agents' lookahead: the cost of a decision, against the full contact tables, and its share of an episode.

Usage::

    python benchmarks/lookahead_speed.py [--episodes 4] [--json out.json]

Runs the shipped ``sdrl-complete`` (its lookahead on, the default) on ``--episodes`` navigation episodes in each
of the random, crowd and running scenarios (seeds 0, 1, ...) and records every decision's policy preference and
observation. Then, on those decisions, in one process:

* ``choose``: the check's decision (the policy's action alone is checked first; the full tables only where it is
  not clear);
* the full tables: every first action × continuation against people at constant velocity over the horizon and
  turned over the turn horizon (``contact_steps`` twice), which ``choose`` computed on every decision before
  2026-12-18's change;

and reports milliseconds per decision (mean, median), their ratio, and how many decisions kept the policy's
action. Last, the episodes' wall time per step with the check against the policy alone (``lookahead=0``), the
same episodes (per step: their outcomes, and so their lengths, differ where the check changes a decision).

Markdown goes to stdout; ``--json FILE`` writes every number.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from hybridnav import scenarios
from hybridnav.agents.env import DISCRETE_ACTIONS
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.episode import run_episode

SCENARIOS = ("random", "crowd", "running")


def per_call_ms(fn, items) -> list[float]:
    times = []
    for item in items:
        t = time.perf_counter()
        fn(*item)
        times.append(1e3 * (time.perf_counter() - t))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4, help="episodes per scenario")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    cases = [(name, seed) for name in SCENARIOS for seed in range(args.episodes)]

    planner = SDRLPlanner("sdrl-complete")
    look = planner._lookahead
    decisions = []

    def recording_run(planner: SDRLPlanner) -> tuple[float, int]:
        """Wall time [s] and steps of the episodes."""
        start, steps = time.perf_counter(), 0
        for name, seed in cases:
            steps += run_episode(scenarios.make(name, seed=seed, task="navigation"), planner).steps
        return time.perf_counter() - start, steps

    class Recorder:  # the planner's check, recording what it is asked
        def choose(self, logits, obs, actions):
            decisions.append((logits.copy(), obs))
            return look.choose(logits, obs, actions)

    planner._lookahead = Recorder()
    recording_run(planner)
    planner._lookahead = look

    turned = type(look)(horizon=look.turn_horizon)
    choose = per_call_ms(lambda logits, obs: look.choose(logits, obs, DISCRETE_ACTIONS), decisions)

    def full_tables(logits, obs):
        look.contact_steps(obs, DISCRETE_ACTIONS)
        turned.contact_steps(obs, DISCRETE_ACTIONS, turn=look.turn)

    full = per_call_ms(full_tables, decisions)
    kept = sum(look.choose(lg, obs, DISCRETE_ACTIONS) == int(np.argmax(lg)) for lg, obs in decisions)
    (with_check, steps_check), (alone, steps_alone) = (
        recording_run(planner),
        recording_run(SDRLPlanner("sdrl-complete", lookahead=0.0)),
    )
    step_check, step_alone = 1e3 * with_check / steps_check, 1e3 * alone / steps_alone
    result = {
        "decisions": len(decisions),
        "kept_policy_action": kept,
        "choose_ms_mean": statistics.fmean(choose),
        "choose_ms_median": statistics.median(choose),
        "full_tables_ms_mean": statistics.fmean(full),
        "full_tables_ms_median": statistics.median(full),
        "ratio_mean": statistics.fmean(choose) / statistics.fmean(full),
        "episodes": len(cases),
        "episodes_s_with_check": with_check,
        "episodes_steps_with_check": steps_check,
        "episodes_s_policy_alone": alone,
        "episodes_steps_policy_alone": steps_alone,
        "step_ms_with_check": step_check,
        "step_ms_policy_alone": step_alone,
        "ratio_step": step_check / step_alone,
    }
    print(f"{len(decisions)} decisions of {len(cases)} episodes; the policy's action kept on {kept}\n")
    print("| per decision [ms] | mean | median |\n|---|---|---|")
    print(f"| choose | {result['choose_ms_mean']:.3f} | {result['choose_ms_median']:.3f} |")
    print(f"| full tables | {result['full_tables_ms_mean']:.3f} | {result['full_tables_ms_median']:.3f} |")
    print(f"\nratio (mean): {result['ratio_mean']:.2f}")
    print(
        f"episodes: {step_check:.3f} ms per step with the check ({steps_check} steps), {step_alone:.3f} ms the policy "
        f"alone ({steps_alone} steps): × {step_check / step_alone:.2f}"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()

"""The agent as a planner (``hybridnav.agents.policy.SDRLPlanner``): how it runs its policy."""

from __future__ import annotations

import pytest
import torch

from hybridnav import run_episode, scenarios
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.settings import SettingError


@pytest.mark.parametrize(("threads", "inside"), [(1, 1), (None, 2)])
def test_the_policy_runs_on_its_own_torch_threads_and_restores_the_callers(threads, inside):
    planner = SDRLPlanner("sdrl-complete@real", threads=threads)
    seen: list[int] = []
    planner.policy.action_net.register_forward_hook(lambda *_: seen.append(torch.get_num_threads()))
    caller = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        result = run_episode(scenarios.make("random", seed=1, n_pedestrians=5, robot="walking"), planner, max_time=3)
        assert result.steps > 3 and seen and set(seen) == {inside} and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(caller)


def test_a_thread_count_below_one_is_refused():
    with pytest.raises(SettingError, match=r"SDRLPlanner.threads=0 is invalid; allowed: an integer >= 1"):
        SDRLPlanner("sdrl-complete@real", threads=0)

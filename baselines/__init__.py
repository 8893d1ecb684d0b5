"""Classical baselines the paper's agents are compared against (planners outside hybridnav)."""

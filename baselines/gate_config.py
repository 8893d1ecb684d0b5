"""The settings of a gate's training run, :class:`GateConfig`: importable without torch (the command line reads it).

:mod:`baselines.gate_training` runs it; ``hybridnav train-gate`` has an option per field.
"""

from __future__ import annotations

from dataclasses import dataclass

from hybridnav.settings import Check, Rule, checked_init, integer, number, one_of, setting, validate

__all__ = [
    "GATE_HOLDS",
    "GATE_PARTNERS",
    "GATE_REWARDS",
    "PARTNER_HOLD",
    "GateConfig",
    "check_partner",
    "partner_holds",
]

GATE_HOLDS = ("period", "episode")
"""How long a gate's decision holds: ``period`` seconds, decided again and again (``"period"``), or the whole
episode, decided once at its start (``"episode"``: then the chosen part drives alone, as it would without the gate,
and each training decision is an episode)."""

GATE_PARTNERS = ("mpc", "sdrl+mpc")
"""What a gate chooses against its agent: the MPC (``"mpc"``), or the hybrid of the agent and the MPC
(``"sdrl+mpc"``, :class:`~baselines.hybrid.HybridPlanner` at its default weight, the agent's check off). The hybrid
is chosen for a whole episode only (``hold="episode"``): its own agent instance decides from its first step."""

GATE_REWARDS = ("agent", "outcome")
"""What a gate learns from: the agent's own training reward summed over each period (``"agent"``), or the
episode's outcome alone (``"outcome"``: +1 at a success, -1 at a collision or a lost VIP, else 0), which is what
the benchmark judges and favours neither part."""

PARTNER_HOLD = "'mpc' where hold is 'period' (another partner drives whole episodes: hold 'episode')"
"""What :func:`partner_holds` allows, as the error says it."""


def partner_holds(partner: str, hold: str) -> bool:
    """Whether a gate may choose ``partner`` with ``hold``: the MPC with either, another only once an episode."""
    return partner == "mpc" or hold == "episode"


def check_partner(name: str, partner: str, hold: str) -> None:
    """``partner``, refused with ``ValueError`` naming it ``name`` where it is not of :data:`GATE_PARTNERS` or not
    with ``hold`` (:func:`partner_holds`)."""
    validate(name, partner, one_of(GATE_PARTNERS))
    if not partner_holds(partner, hold):
        raise ValueError(f"{name}={partner!r} with hold={hold!r} is invalid; allowed: {PARTNER_HOLD}")


_NAME = Check("an agent's name or the path of its files", lambda value: isinstance(value, str) and bool(value))


@checked_init(rules=[Rule("partner", PARTNER_HOLD, lambda c: partner_holds(c.partner, c.hold))])
@dataclass(frozen=True)
class GateConfig:
    """One gate's training run: PPO over which part drives, one decision per ``period`` or per episode (``hold``),
    in the agent's world.

    The world is the last stage of the agent's curriculum, with its reward and episode limit. The defaults are the
    shipped gates' recipe: one decision an episode, learnt from the outcome (a contextual bandit of 512 episodes);
    a gate deciding every second (``hold="period"``) needs far more decisions (docs/results.md, "The gate").

    ``hybridnav train-gate`` has an option for each field (``--checkpoint-every`` for ``checkpoint_every``).
    """

    agent: str = setting(
        "sdrl-complete@real", check=_NAME, doc="the agent the gate switches for (the partner is the other)"
    )
    partner: str = setting(
        "mpc", check=one_of(GATE_PARTNERS), doc="what the gate chooses against the agent (GATE_PARTNERS)"
    )
    seed: int = setting(0, check=integer(ge=0), doc="seed of the environments and of the network initialisation")
    decisions: int = setting(512, check=integer(ge=1), doc="gate decisions in total (environment steps)")
    period: float = setting(1.0, unit="s", check=number(gt=0), doc='how long a decision holds (hold "period")')
    hold: str = setting(
        "episode", check=one_of(GATE_HOLDS), doc="a decision per period or one per episode (GATE_HOLDS)"
    )
    reward: str = setting("outcome", check=one_of(GATE_REWARDS), doc="what the gate learns from (GATE_REWARDS)")
    n_envs: int = setting(4, check=integer(ge=1, le=64), doc="environments stepped in turn (one process)")
    n_steps: int = setting(16, unit="decisions", check=integer(ge=1), doc="rollout length per environment")
    batch_size: int = setting(64, unit="transitions", check=integer(ge=1), doc="PPO minibatch size")
    learning_rate: float = setting(1e-3, check=number(gt=0), doc="Adam learning rate")
    gamma: float = setting(0.95, check=number(gt=0, le=1), doc="discount factor per decision")
    gae_lambda: float = setting(0.95, check=number(ge=0, le=1), doc="GAE lambda")
    ent_coef: float = setting(0.01, check=number(ge=0), doc="entropy bonus")
    n_epochs: int = setting(10, check=integer(ge=1), doc="PPO epochs per rollout")
    checkpoint_every: int = setting(
        64, unit="decisions", check=integer(ge=1), doc="how often the run is saved to resume from"
    )

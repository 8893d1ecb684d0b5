"""Trained agents as files, and as planners.

An agent is two files side by side: ``<name>.pt``, the policy's state dict
(tensors only; loaded with ``torch.load(weights_only=True)``, which never
unpickles code; a file that cannot be read, does not fit its network or
holds a non-finite value is refused, naming it), and ``<name>.json``, its metadata (observation variant,
network settings, training run, evaluation numbers). :class:`SDRLPlanner`
runs such an agent behind the :class:`~hybridnav.interface.Planner` interface.

An agent runs on the robot of the episode (``EpisodeInfo.robot``, e.g. the
``"walking"`` profile at 1.2 m/s, or the paper's at 0.22 m/s) with the actions
of that robot (:func:`~hybridnav.agents.env.action_table`: the paper's table,
its speeds scaled by ``v_max / 0.22``, its turn rates kept within ``±w_max``),
as it was trained (:class:`~hybridnav.agents.env.CrowdEnv` does the same). On a
robot faster or slower than the one it was trained on (its metadata's
``robot_v_max``, absent meaning the paper's 0.22 m/s) the policy sees its own
speed divided by the ratio of the two ``v_max``, in the units it was trained
in; the people, the lidar and the goal it sees as they are. Where the
robot's accelerations are limited, the world ramps the table's steps (counted
as clipped) and the lookahead predicts that ramp.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

from hybridnav.agents.config import NETWORKS
from hybridnav.agents.env import DISCRETE_ACTIONS, TABLE_SPEED, action_table
from hybridnav.agents.lookahead import Lookahead
from hybridnav.agents.network import SARLExtractor
from hybridnav.agents.observation import HISTORY, VARIANTS, ObservationEncoder
from hybridnav.interface import Command, EpisodeInfo, Observation
from hybridnav.settings import boolean, checked_init, integer, one_of, validate
from hybridnav.sim.robot import RobotConfig

__all__ = [
    "WEIGHTS_DIR",
    "SDRLPlanner",
    "load_policy",
    "load_state",
    "make_policy",
    "read_files",
    "save_policy",
    "shipped_agent",
    "shipped_path",
]

WEIGHTS_DIR = Path(__file__).parent / "weights"
"""Where the shipped agents live."""
_METADATA_BYTES = 10_000_000  # [bytes] the largest agent metadata file read (a shipped one is 20 KB)


def policy_kwargs(network: str) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of a network kind: ``sarl`` (the paper's) or ``mlp`` (the authors' plain MLP)."""
    if network == "sarl":
        return {"features_extractor_class": SARLExtractor, "net_arch": {"pi": [128, 64], "vf": [128, 64]}}
    if network == "mlp":
        return {"net_arch": {"pi": [256, 128, 64], "vf": [256, 128, 64]}}
    raise ValueError(f"network {network!r} is unknown; allowed: {list(NETWORKS)}")


def make_policy(obs_size: int, network: str) -> ActorCriticPolicy:
    """A fresh policy for ``obs_size`` inputs and the six discrete actions."""
    obs_space = spaces.Box(-np.inf, np.inf, shape=(obs_size,), dtype=np.float32)
    return ActorCriticPolicy(obs_space, spaces.Discrete(len(DISCRETE_ACTIONS)), lambda _: 0.0, **policy_kwargs(network))


def save_policy(policy: ActorCriticPolicy, path: Path, metadata: dict[str, Any]) -> None:
    """Write ``path.pt`` (state dict) and ``path.json`` (metadata, which must name variant, history, network)."""
    for key in ("variant", "history", "network"):
        if key not in metadata:
            raise ValueError(f"save_policy: metadata must contain {key!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({k: v.detach().cpu() for k, v in policy.state_dict().items()}, path.with_suffix(".pt"))
    path.with_suffix(".json").write_text(json.dumps(metadata, indent=2, sort_keys=True, default=str) + "\n")


def shipped_path(name: str | Path, folder: Path) -> Path:
    """The files of ``name``: a bare name (no folder, no suffix) is a shipped pair's in ``folder``, anything else
    a path."""
    path = Path(name)
    return folder / path if not path.suffix and not path.parent.parts else path


def read_files(
    path: str | Path, what: str, needed: set[str], shipped: Path, writer: str
) -> tuple[dict[str, Any], dict]:
    """The state dict and the metadata of a ``.pt``/``.json`` pair (an agent's, a gate's), checked as files.

    ``what`` names the pair in messages (``"agent"``), ``needed`` the metadata's required keys; a missing pair's
    message lists the names shipped in ``shipped`` and the command that writes one (``writer``). The weights are
    read with ``torch.load(weights_only=True)``.

    Raises:
        FileNotFoundError: the ``.json`` or the ``.pt`` file is missing.
        ValueError: naming the file: metadata that is not a readable JSON object or lacks a ``needed`` key;
            weights that cannot be read (truncated, not a state dict of tensors) or hold a non-finite value.
    """
    path = Path(path)
    meta_file, weights_file = path.with_suffix(".json"), path.with_suffix(".pt")
    for f in (meta_file, weights_file):
        if not f.exists():
            names = sorted(p.stem for p in shipped.glob("*.json"))
            raise FileNotFoundError(
                f"{what} {str(path)!r} not found (no {f.name}); allowed: a shipped {what}'s name {names} or the path "
                f"of a .pt/.json pair ({writer} writes one)"
            )
        if not f.is_file():
            raise ValueError(f"{what} {path}: {f} is not a file; allowed: the {what}'s .pt and .json files")
    if meta_file.stat().st_size > _METADATA_BYTES:
        raise ValueError(f"{what} metadata {meta_file}: too large; allowed: at most {_METADATA_BYTES} bytes")
    try:
        meta = json.loads(meta_file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise ValueError(f"{what} metadata {meta_file}: not valid JSON ({type(err).__name__}: {err})") from None
    except OSError as err:
        raise ValueError(f"{what} metadata {meta_file}: cannot be read ({err.strerror or err})") from None
    if not isinstance(meta, dict) or not needed <= set(meta):
        missing = sorted(needed - set(meta)) if isinstance(meta, dict) else sorted(needed)
        raise ValueError(f"{what} metadata {meta_file}: lacks {missing}; allowed: a JSON object with {sorted(needed)}")
    try:
        state = torch.load(weights_file, weights_only=True)
        if not isinstance(state, Mapping) or not all(isinstance(t, torch.Tensor) for t in state.values()):
            raise TypeError(f"a {type(state).__name__}, not a state dict of tensors")
    except Exception as err:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for a bad file
        detail = " ".join(str(err).split())[:300]  # torch's messages run over many lines
        raise ValueError(
            f"{what} weights {weights_file}: cannot be loaded ({type(err).__name__}: {detail}); the file may be "
            f"truncated or not {'an' if what[0] in 'aeiou' else 'a'} {what}'s weights"
        ) from None
    bad = [name for name, tensor in state.items() if not torch.isfinite(tensor).all()]
    if bad:
        raise ValueError(f"{what} weights {weights_file}: non-finite values (NaN or inf) in {bad}; refusing to load")
    return dict(state), meta


def load_state(module: torch.nn.Module, state: Mapping[str, Any], path: str | Path, what: str, described: str) -> None:
    """Load ``state`` (read by :func:`read_files` from ``path``) into ``module``; a misfit is a ``ValueError``
    naming the weights file and the network its metadata ``described``."""
    path = Path(path)
    try:
        module.load_state_dict(state)
    except Exception as err:
        detail = " ".join(str(err).split())[:300]
        raise ValueError(
            f"{what} weights {path.with_suffix('.pt')}: cannot be loaded into the {described} network that "
            f"{path.with_suffix('.json')} describes ({type(err).__name__}: {detail}); the file may be truncated or "
            f"of another {what}"
        ) from None


def load_policy(path: str | Path) -> tuple[ActorCriticPolicy, dict[str, Any]]:
    """Read an agent written by :func:`save_policy`; returns the policy (eval mode) and its metadata.

    Everything is checked before the network is built: the files (:func:`read_files`), then the metadata's
    fields (``history`` at most :data:`~hybridnav.agents.observation.MAX_HISTORY` frames); then the network is
    made and the weights loaded into it.

    Raises:
        FileNotFoundError: the ``.json`` or the ``.pt`` file is missing.
        ValueError: naming the file: metadata that is not a readable JSON object, lacks ``variant``,
            ``history`` or ``network`` or misstates one of them (or ``waypoints``, ``action_repeat``);
            weights that cannot be read (truncated, not a state dict) or do not fit the network the
            metadata describes; a weight that is not finite (NaN or infinite).
    """
    path = Path(path)
    state, meta = read_files(path, "agent", {"variant", "history", "network"}, WEIGHTS_DIR, "`hybridnav train`")
    fields = {
        "variant": (one_of(VARIANTS), None),
        "history": (HISTORY, "frames"),
        "network": (one_of(NETWORKS), None),
        "waypoints": (boolean(), None),
        "action_repeat": (integer(ge=1), "world steps"),
    }
    for key, (check, unit) in fields.items():
        if key in meta:
            validate(f"agent metadata {path.with_suffix('.json')}: {key}", meta[key], check, unit)
    policy = make_policy(ObservationEncoder(meta["variant"], meta["history"]).size, meta["network"])
    load_state(policy, state, path, "agent", repr(meta["network"]))
    policy.set_training_mode(False)
    return policy, meta


@checked_init
@dataclass
class SDRLPlanner:
    """A trained semantic DRL agent as a planner.

    Args:
        agent: a shipped agent's name (``sdrl-complete``, ``sdrl-safe``,
            ``sdrl-nosafe``, ``sdrl-raw``) or the path of a ``.pt``/``.json`` pair.
        deterministic: take the most likely action (else sample).
        policy, variant, history, waypoints, action_repeat, robot_v_max: a live policy instead of a file
            (training's evaluation); ``robot_v_max`` [m/s]: the top speed of the robot it was trained on (an agent
            file says in its metadata, absent meaning the paper robot's 0.22 m/s); ``waypoints``: its
            observation's (:class:`~hybridnav.agents.observation.ObservationEncoder`; an agent file says in its
            metadata, absent meaning no); ``action_repeat``: the policy decides on
            the steps ``0, k, 2k, ...`` of the episode (``obs.step``) and holds its command in between, as in training
            (:class:`~hybridnav.agents.env.CrowdEnv`; an agent file says, absent meaning 1). Every call's
            observation is encoded, held or not, as the env encodes every world step.
        lookahead: the horizon [s] of the :class:`~hybridnav.agents.lookahead.Lookahead` that replaces a
            decision predicted to run into a person or an obstacle (beyond the paper), or a mapping of its
            settings (``{"horizon": 6.0, "turn": 0.0}``; a protocol table: ``lookahead = { turn = 0 }``);
            0: the policy's decision alone, as in the paper. It predicts the people the variant's
            observation sees: none for ``raw`` (its lidar returns, people's included, count as static).
        threads: torch's intra-op threads for the policy's forward pass, the caller's own restored after it;
            ``None``: the caller's. One thread is the default: the network is small, and a second thread costs
            more than it gains (``benchmarks/planner_speed.py``'s ``sdrl-complete@real-threads`` row).
    """

    agent: str | Path = "sdrl-complete"
    deterministic: bool = True
    policy: ActorCriticPolicy | None = field(default=None, repr=False)
    variant: str | None = None
    history: int = 1
    waypoints: bool = False
    action_repeat: int = 1
    robot_v_max: float = TABLE_SPEED
    lookahead: float | Mapping[str, Any] = 6.0
    threads: int | None = 1

    def __post_init__(self) -> None:
        if self.policy is None:
            self.policy, self.metadata = load_policy(shipped_path(self.agent, WEIGHTS_DIR))
            self.variant, self.history = self.metadata["variant"], self.metadata["history"]
            self.waypoints = bool(self.metadata.get("waypoints", False))
            self.action_repeat = int(self.metadata.get("action_repeat", 1))
            self.robot_v_max = float(self.metadata.get("robot_v_max", TABLE_SPEED))
        elif self.variant is None:
            raise ValueError("SDRLPlanner: a live policy needs its observation variant")
        if isinstance(self.action_repeat, bool) or not isinstance(self.action_repeat, int) or self.action_repeat < 1:
            raise ValueError(f"SDRLPlanner action_repeat={self.action_repeat!r} is invalid; allowed: an integer >= 1")
        if self.threads is not None:
            validate("SDRLPlanner.threads", self.threads, integer(ge=1))
        v_max = self.robot_v_max
        if isinstance(v_max, bool) or not isinstance(v_max, int | float) or not (math.isfinite(v_max) and v_max > 0):
            raise ValueError(f"SDRLPlanner robot_v_max={v_max!r} is invalid; allowed: a speed > 0 [m/s]")
        look = self.lookahead
        people = self.variant != "raw"
        if isinstance(look, Mapping):
            if "people" in look:
                raise ValueError("SDRLPlanner lookahead 'people' is the variant's to say (raw: off), not a setting")
            self._lookahead = Lookahead(**look, people=people)
        elif isinstance(look, bool) or not isinstance(look, int | float) or not (math.isfinite(look) and look >= 0):
            raise ValueError(
                f"SDRLPlanner lookahead={look!r} is invalid; allowed: a finite horizon >= 0 [s], 0 off, or a mapping "
                "of Lookahead settings"
            )
        else:
            self._lookahead = Lookahead(horizon=float(look), people=people) if look > 0 else None
        self.encoder = ObservationEncoder(self.variant, self.history, waypoints=self.waypoints)
        self._held = Command(0.0, 0.0)
        self._limits = RobotConfig()
        self._actions = DISCRETE_ACTIONS
        self._speed_scale = 1.0  # the robot's v_max over the trained robot's

    def reset(self, info: EpisodeInfo) -> None:
        self.encoder.reset(info)
        self._limits = info.robot
        self._actions = action_table(info.robot)
        self._speed_scale = info.robot.v_max / self.robot_v_max

    def act(self, obs: Observation) -> Command:
        seen = obs
        if self._speed_scale != 1.0:  # the policy sees its own speed in the units of the robot it was trained on
            v, w = obs.robot_velocity
            seen = dataclasses.replace(obs, robot_velocity=np.array([v / self._speed_scale, w]))
        x = torch.as_tensor(self.encoder.encode(seen)).unsqueeze(0)
        if obs.step % self.action_repeat:
            return self._held
        # The policy's modules called directly: SB3's predict() costs ~2 ms of
        # bookkeeping per single observation, this path ~0.3 ms.
        p = self.policy
        with torch.inference_mode(), _torch_threads(self.threads):
            latent = p.mlp_extractor.forward_actor(p.extract_features(x, p.pi_features_extractor))
            logits = p.action_net(latent)[0]
            if not self.deterministic:  # the sampled action first, then the others in the policy's order
                logits[int(torch.distributions.Categorical(logits=logits).sample())] = math.inf
        if self._lookahead is None:
            action = int(torch.argmax(logits))
        else:
            action = self._lookahead.choose(logits.numpy(), obs, self._actions, self._limits)
        v, w = self._actions[action]
        self._held = Command(float(v), float(w))
        return self._held


@contextlib.contextmanager
def _torch_threads(threads: int | None) -> Iterator[None]:
    """torch's intra-op threads set to ``threads`` inside, the caller's restored after (``None``: unchanged)."""
    before = torch.get_num_threads()
    if threads is None or threads == before:
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def shipped_agent(name: str) -> Callable[..., SDRLPlanner]:
    """A planner factory for the shipped agent ``name`` (in :data:`WEIGHTS_DIR`): ``factory(**kwargs)``.

    ``agent=<path>`` runs another training of the same agent (another seed: a protocol table
    ``{ name = "sdrl-complete", label = "sdrl-complete.seed1", agent = "<path>" }``, pooled by :mod:`eval.ablation`).
    """

    def factory(**kwargs: Any) -> SDRLPlanner:
        return SDRLPlanner(**{"agent": name, **kwargs})

    factory.__doc__ = f"The shipped agent {name!r} as a planner (``make_planner({name!r})``)."
    return factory


# The hybridnav.planners entry points of the shipped semantic agents (pyproject.toml).
sdrl_complete = shipped_agent("sdrl-complete")
sdrl_safe = shipped_agent("sdrl-safe")
sdrl_nosafe = shipped_agent("sdrl-nosafe")
# The fourth generation: trained among people as they really move (TrainConfig.world = "real").
sdrl_complete_real = shipped_agent("sdrl-complete@real")
sdrl_safe_real = shipped_agent("sdrl-safe@real")
sdrl_nosafe_real = shipped_agent("sdrl-nosafe@real")

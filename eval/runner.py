"""Run a benchmark protocol: expand the matrix, run its episodes in parallel, store each row as it arrives.

>>> from eval.runner import run_protocol
>>> summary = run_protocol("quick", "runs/quick", workers=2)          # doctest: +SKIP
>>> summary = run_protocol("paper", "runs/paper", backend="ray", address="auto")  # doctest: +SKIP

The parent process selects the protocol's episodes (:func:`eval.protocol.select`, generated lazily),
checks once that each planner can be made, opens the run folder's store
(:class:`eval.store.Store`; a rerun skips the episodes already there) and
hands the remaining :class:`~eval.protocol.EpisodeSpec` to a backend:

* ``"local"``: ``workers`` processes (``spawn``), each fed one spec at a time
  over a pipe. An episode that runs longer than the wall-clock limit has its
  worker killed and replaced, and is recorded with outcome ``error`` and a
  reason starting with ``"wall-clock limit"``; a worker that dies is recorded
  the same way with the exit code. A worker ends when the benchmark process
  dies, even by ``kill -9`` while its planner hangs (:mod:`eval.backends.local`).
* ``"ray"``: one Ray task per episode on a local instance
  (``num_cpus=workers``) or the cluster at ``address``; no more tasks in
  flight than the cluster has CPUs, so the wall-clock limit measures running
  time; an overdue task is cancelled with ``ray.cancel(force=True)``.

A planner registered with :func:`hybridnav.planners.register_planner` in the
calling process is handed to the workers (pickled: a class or function at the
top level of a module or of the script; a lambda, a nested function or one
defined in an interactive session is refused before anything runs, saying
what to do). The workers inherit the parent's ``sys.path``, so a
``"module:Class"`` planner importable in the parent is importable in them.

Both backends (:mod:`eval.backends`) run the same function, :func:`eval.worker.run_spec`, in their workers: it
builds the scenario from the spec's seed, runs
:func:`hybridnav.run_episode`, computes :func:`eval.metrics.episode_metrics`
and returns the row and the encoded trajectory. A planner's failure is a
result (``run_episode`` records it as ``error``); so is an episode whose
scenario cannot be made for its seed (an ``error`` row whose reason starts
with :data:`eval.worker.HARNESS_ERROR`, see :func:`eval.worker.run_spec`). Any other failure of the
harness itself (metrics, a bug) stops the run with its traceback, and a
rerun resumes once it is fixed. The stored numbers do not depend on the backend
or the worker count (only ``wall_s`` does).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import math
import os
import pickle
import re
import sys
import threading
import time
from collections.abc import Callable, Sequence, Set
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from eval import protocol as protocols
from eval.backends.local import run_local
from eval.backends.ray import run_ray
from eval.protocol import Protocol
from eval.store import Store
from eval.worker import KILLED
from hybridnav.episode import WALL_LIMIT_FACTOR
from hybridnav.settings import SettingError, integer, validate

__all__ = [
    "BACKENDS",
    "MAX_WORKERS",
    "RETRIES",
    "WALL_LIMIT_FACTOR",
    "RunSummary",
    "default_workers",
    "run_protocol",
    "usable_planners",
]

BACKENDS = ("local", "ray")
MAX_WORKERS = 1024
"""The most worker processes (or Ray CPUs of a local instance) a run may ask for."""
RETRIES = 2
"""How many times a rerun retries an episode whose worker was killed from outside (:data:`eval.worker.KILLED`:
a signal such as the OOM killer's, not the planner's own exit), by default (``run_protocol(retries=...)``,
``hybridnav benchmark --retries``); after that its error stays."""
_ATTEMPT = re.compile(r"\(attempt (\d+) of \d+")


@dataclass
class RunSummary:
    """What :func:`run_protocol` did.

    Attributes:
        out_dir: the run folder (the store is ``out_dir / "results.sqlite"``).
        total: episodes of the (selected) protocol.
        done_before: of those, already in the store when the run began.
        ran: episodes run and stored now.
        errors: of those, episodes with outcome ``error``.
        planners: the planners run.
        skipped: planners left out, with the reason.
        wall_s: wall-clock duration of the run [s].
    """

    out_dir: Path
    total: int
    done_before: int
    ran: int
    errors: int
    planners: list[str]
    skipped: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def store_path(self) -> Path:
        return self.out_dir / "results.sqlite"


def default_workers() -> int:
    """The CPUs this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def run_protocol(
    protocol: Protocol | str | Path,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    episodes: int | None = None,
    first_episode: int = 0,
    planners: Sequence[str] | None = None,
    progress: bool = True,
    episode_wall_limit: float | None = None,
    force: bool = False,
    retries: int = RETRIES,
    log: Callable[[str], None] = print,
) -> RunSummary:
    """Run ``protocol`` (a :class:`~eval.protocol.Protocol`, a built-in name or a ``.toml`` path) into ``out_dir``.

    Args:
        workers: worker processes (local) or CPUs of the local Ray instance; default: this machine's CPUs.
        backend: ``"local"`` (process pool) or ``"ray"``.
        address: Ray cluster address (``"auto"``, ``"ray://host:10001"``); ``None``: a local Ray instance.
        episodes: at most this many episodes per cell (the first ones of the protocol from ``first_episode`` on).
        first_episode: the index of each cell's first episode to run (0: from the start); episode ``i``
            keeps its seed and key, so a later run from 100 on extends a store of the first 100 (or fills
            a new one that pairs with it; :func:`eval.protocol.select`).
        planners: run only these planners: names, labels of the protocol, or tables with settings as in a
            protocol file (``{"name": "mpc", "label": "mpc-h12", "horizon": 12}``). Planners a cell does not
            list join the cells that use the protocol's planner list. ``None``: every planner of the protocol
            that can be made here; the ones whose weights or dependencies are missing are skipped with a note.
        progress: show a progress bar (done/total, rate, ETA) on stderr.
        episode_wall_limit: wall-clock seconds after which an episode is stopped and recorded as ``error``;
            default :data:`WALL_LIMIT_FACTOR` × the protocol's timeout.
        force: discard a store of another protocol or code version in ``out_dir`` instead of refusing.
        retries: how many times a rerun retries an episode whose worker was killed from outside (a signal
            such as the OOM killer's ``SIGKILL``); it is stored as ``error`` with a reason starting
            :data:`eval.worker.KILLED` that says the attempt, and replaced when it is run again.
        log: where notes go (skipped planners, the resume count).

    Raises:
        ValueError: a bad protocol, planner name or argument (before anything runs).
        eval.store.StoreError: the folder's store cannot be used (see :meth:`eval.store.Store.create`).
    """
    t0 = time.perf_counter()
    proto = protocol if isinstance(protocol, Protocol) else protocols.load(protocol)
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is unknown; allowed: {list(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ValueError(f"address={address!r} needs backend='ray', got backend={backend!r}")
    workers = default_workers() if workers is None else workers
    validate("workers", workers, integer(ge=1, le=MAX_WORKERS))
    limit = WALL_LIMIT_FACTOR * proto.timeout if episode_wall_limit is None else float(episode_wall_limit)
    if not (math.isfinite(limit) and limit > 0):
        raise ValueError(f"episode_wall_limit={episode_wall_limit!r} is invalid; allowed: seconds > 0")
    validate("retries", retries, integer(ge=0))
    in_file = {d.label: d for d in proto.configured}
    if planners is not None:
        proto, planners = protocols.add_planners(proto, planners)
    selected = {d.label for d in proto.configured if in_file.get(d.label) != d}  # tables of `planners`
    chosen, skipped = usable_planners(proto, planners, limit=limit, selected=selected)
    factories = _registered(proto, chosen)
    payload = _pickled(factories) if backend == "local" else b""
    for name, why in skipped.items():
        log(f"note: skipping planner {name!r}: {why}")
    specs = protocols.select(proto, episodes=episodes, planners=chosen, first=first_episode)  # generated lazily
    total = len(specs)
    if not total and first_episode and any(len(proto.cell_planners(c)) for c in proto.cells):
        most = max(c.episodes for c in proto.cells)
        raise ValueError(
            f"first_episode={first_episode} selects nothing: protocol {proto.name!r} has at most {most} episodes "
            f"per cell; allowed: 0..{most - 1}"
        )
    if not total:
        raise ValueError(f"nothing to run: no cell of protocol {proto.name!r} has any of the planners {chosen}")

    store = Store.create(out_dir, protocol=proto.to_dict(), protocol_hash=proto.hash, force=force)
    try:
        attempts = {key: _attempts(reason) for key, reason in store.reasons(KILLED).items()}
        retry = {key for key, n in attempts.items() if n <= retries and key in specs}
        done = store.done_keys() - retry
        done_before = sum(key in specs for key in done)
        todo = (s for s in specs if s.key not in done)
        to_run = total - done_before
        if done_before or retry:
            again = f" ({len(retry)} of them again: their worker was killed from outside)" if retry else ""
            log(f"resuming {store.path}: {done_before} of {total} episodes already stored, {to_run} to run{again}")
        store.add_run(
            {
                "started": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
                "backend": backend,
                "address": address,
                "workers": workers,
                "episodes": episodes,
                "planners": specs.planners,
                # what was asked for (eval.report.reproduce_command rebuilds the command from these)
                "options": {
                    "episodes": episodes,
                    "first_episode": first_episode,
                    "planners": None if planners is None else [proto.definition(p).to_data() for p in planners],
                    "episode_wall_limit": episode_wall_limit,
                    "retries": retries,
                },
                "skipped": skipped,
                "episode_wall_limit": limit,
                "to_run": to_run,
            }
        )
        if backend == "local":
            run = run_local(todo, to_run, workers, limit, payload)
        else:
            run = run_ray(todo, to_run, workers, limit, address, factories)
        ran = errors = 0
        bar = tqdm(total=total, initial=done_before, disable=not progress, unit="ep", desc=proto.name, smoothing=0.05)
        with contextlib.closing(run), bar:  # closing: the workers stop at once on an error or Ctrl-C
            for _, row, blob in run:
                key = row["key"]
                if str(row["reason"]).startswith(KILLED):  # how often it has been tried, and whether it will be again
                    n = attempts.get(key, 0) + 1
                    then = "a rerun retries it" if n <= retries else "not retried again"
                    row = {**row, "reason": f"{row['reason']} (attempt {n} of {retries + 1}; {then})"}
                store.add(row, blob, replace=key in retry)
                ran += 1
                errors += row["outcome"] == "error"
                bar.update()
                if errors:
                    bar.set_postfix(errors=errors, refresh=False)
    finally:
        store.close()
    return RunSummary(Path(out_dir), total, done_before, ran, errors, specs.planners, skipped, time.perf_counter() - t0)


def _attempts(reason: str) -> int:
    """How many times a stored episode of :data:`~eval.worker.KILLED` was tried (its reason says so)."""
    found = _ATTEMPT.search(reason)
    return int(found[1]) if found else 1


# ---------------------------------------------------------------------- planners
def _made_within(definition: protocols.PlannerDef, seconds: float | None) -> None:
    """Make ``definition``'s planner once, in a thread given ``seconds`` (``None``: no limit) to finish.

    A constructor that runs longer raises ``TimeoutError`` here (its thread is left to itself, a daemon); one
    that raises anything (``SystemExit`` too) raises it as an ``Exception``.
    """
    outcome: dict[str, BaseException] = {}

    def make() -> None:
        try:
            definition.make()
        except BaseException as err:  # reported below, in the calling thread
            outcome["error"] = err

    if seconds is None:
        make()
    else:
        thread = threading.Thread(target=make, daemon=True, name=f"hybridnav-make-{definition.label}")
        thread.start()
        thread.join(seconds)
        if thread.is_alive():
            raise TimeoutError(f"its constructor ran longer than the wall-clock limit of {seconds:g} s")
    err = outcome.get("error")
    if err is not None:
        raise err if isinstance(err, Exception) else RuntimeError(f"its constructor raised {type(err).__name__}")


def usable_planners(
    proto: Protocol, planners: Sequence[str] | None, *, limit: float | None = None, selected: Set[str] = frozenset()
) -> tuple[list[str], dict[str, str]]:
    """The planners to run and the ones skipped, with why: each is made once here to find out.

    ``planners`` are labels (:meth:`~eval.protocol.Protocol.definition`: a
    configured planner's label, or a planner name). ``planners=None`` means
    every planner of the protocol, skipping with a note those that cannot be
    made (missing dependencies or weights, a corrupt weights file, a
    constructor that raises or runs past ``limit`` seconds, a name that is not a planner); an explicit list
    raises ``ValueError`` for such a planner instead. A setting the planner
    does not have (:class:`~hybridnav.settings.SettingError`) is an error
    either way, naming the planner, the valid settings and where it was defined: ``selected`` are the labels
    that the selection (``planners``, ``--planners``) defined, the others the protocol's file.
    """
    explicit = planners is not None
    names = list(dict.fromkeys(planners)) if explicit else list(proto.all_planners)
    if explicit and not names:
        raise ValueError("planners=[] selects nothing; allowed: a non-empty list of planner names, or None")
    configured = {d.label for d in proto.configured}
    for name in names:
        if name not in configured:
            protocols.validate_planner_name(name)
    chosen, skipped = [], {}
    for name in names:
        try:
            _made_within(proto.definition(name), limit)
        except SettingError as err:
            where = f"{protocols.SELECTED}: " if name in selected else f"{proto.path}: " if proto.path else ""
            raise ValueError(f"{where}planner {name!r} of protocol {proto.name!r}: {err}") from None
        except Exception as err:  # whatever a planner's constructor raises: that planner cannot run here
            why = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
            if explicit:
                raise ValueError(f"planner {name!r} cannot be made here: {why}") from None
            skipped[name] = why
            continue
        chosen.append(name)
    return chosen, skipped


def _registered(proto: Protocol, labels: Sequence[str]) -> dict[str, Callable[..., Any]]:
    """The :func:`~hybridnav.planners.register_planner` factories the planners ``labels`` are made from."""
    from hybridnav.planners import registered_factories

    return {k: f for label in labels for k, f in registered_factories(proto.definition(label).name).items()}


def _pickled(factories: dict[str, Callable[..., Any]]) -> bytes:
    """``factories`` pickled for the local workers; ``ValueError`` (saying what to do) for one that cannot go.

    A spawned worker imports a pickled class or function by module and name: one defined in the main
    script is found (the worker imports the script as ``__mp_main__``), one of an interactive session
    (``python -c``, stdin, a notebook: no file) or nested in a function is not.
    """
    main_file = getattr(sys.modules.get("__main__"), "__file__", None)  # "<stdin>" for `python -`
    for name, factory in factories.items():
        problem = None
        if getattr(factory, "__module__", None) == "__main__" and not (main_file and os.path.isfile(main_file)):
            problem = "it is defined in an interactive session (no script file), which worker processes cannot import"
        else:
            try:
                pickle.dumps(factory)
            except Exception as err:  # pickle raises PicklingError, AttributeError or TypeError for these
                problem = f"it cannot be sent to worker processes ({type(err).__name__}: {err})"
        if problem:
            raise ValueError(
                f"planner {name!r} (registered with register_planner as {factory!r}): {problem}; define its class "
                f"or factory at the top level of a module or script file (not a lambda or a nested function) and "
                f"register it there, or name it 'module:ClassName' instead"
            )
    return pickle.dumps(factories)

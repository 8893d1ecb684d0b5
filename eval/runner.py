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
  dies, even by ``kill -9`` while its planner hangs (:func:`_exit_with_parent`).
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

Both backends run the same function, :func:`run_spec`, in their workers: it
builds the scenario from the spec's seed, runs
:func:`hybridnav.run_episode`, computes :func:`eval.metrics.episode_metrics`
and returns the row and the encoded trajectory. A planner's failure is a
result (``run_episode`` records it as ``error``); so is an episode whose
scenario cannot be made for its seed (an ``error`` row whose reason starts
with :data:`HARNESS_ERROR`, see :func:`run_spec`). Any other failure of the
harness itself (metrics, a bug) stops the run with its traceback, and a
rerun resumes once it is fixed. The stored numbers do not depend on the backend
or the worker count (only ``wall_s`` does).
"""

from __future__ import annotations

import contextlib
import ctypes
import datetime as _dt
import functools
import math
import multiprocessing as mp
import os
import pickle
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from tqdm import tqdm

from eval import protocol as protocols
from eval.protocol import EpisodeSpec, Protocol
from eval.store import Store, encode_trajectory
from hybridnav.settings import SettingError

__all__ = [
    "BACKENDS",
    "HARNESS_ERROR",
    "WALL_LIMIT_FACTOR",
    "HarnessError",
    "RunSummary",
    "default_workers",
    "run_protocol",
    "run_spec",
    "usable_planners",
]

BACKENDS = ("local", "ray")
WALL_LIMIT_FACTOR = 10.0
"""Default wall-clock limit of an episode: this many times the protocol's (simulated) timeout."""
_POLL = 0.5  # [s] longest wait between checks of the wall-clock limits
_PARENT_POLL = 1.0  # [s] how often a local worker checks that the benchmark process is alive
_PR_SET_PDEATHSIG = 1  # prctl option (linux/prctl.h): the signal a process gets when its parent dies
_ORPHAN_EXIT = 70  # exit code of a worker whose benchmark process died
_UNPICKLABLE_HINT = (
    "A planner registered with register_planner could not be loaded in a worker process: define its class or "
    "factory at the top level of a module or of the script (not under `if __name__ == '__main__':`), or name it "
    "'module:ClassName'."
)
HARNESS_ERROR = "harness error:"
"""How the reason of an ``error`` row begins when the benchmark (not the planner) could not run the episode."""

Result = tuple[EpisodeSpec, dict[str, Any], bytes | None]


class HarnessError(RuntimeError):
    """The benchmark itself (not a planner) failed in a worker; the run stops."""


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
    planners: Sequence[str] | None = None,
    progress: bool = True,
    episode_wall_limit: float | None = None,
    force: bool = False,
    log: Callable[[str], None] = print,
) -> RunSummary:
    """Run ``protocol`` (a :class:`~eval.protocol.Protocol`, a built-in name or a ``.toml`` path) into ``out_dir``.

    Args:
        workers: worker processes (local) or CPUs of the local Ray instance; default: this machine's CPUs.
        backend: ``"local"`` (process pool) or ``"ray"``.
        address: Ray cluster address (``"auto"``, ``"ray://host:10001"``); ``None``: a local Ray instance.
        episodes: at most this many episodes per cell (the first ones of the protocol).
        planners: run only these planners: names, labels of the protocol, or tables with settings as in a
            protocol file (``{"name": "mpc", "label": "mpc-h12", "horizon": 12}``). Planners a cell does not
            list join the cells that use the protocol's planner list. ``None``: every planner of the protocol
            that can be made here; the ones whose weights or dependencies are missing are skipped with a note.
        progress: show a progress bar (done/total, rate, ETA) on stderr.
        episode_wall_limit: wall-clock seconds after which an episode is stopped and recorded as ``error``;
            default :data:`WALL_LIMIT_FACTOR` × the protocol's timeout.
        force: discard a store of another protocol or code version in ``out_dir`` instead of refusing.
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
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={workers!r} is invalid; allowed: an integer >= 1")
    limit = WALL_LIMIT_FACTOR * proto.timeout if episode_wall_limit is None else float(episode_wall_limit)
    if not (math.isfinite(limit) and limit > 0):
        raise ValueError(f"episode_wall_limit={episode_wall_limit!r} is invalid; allowed: seconds > 0")
    if planners is not None:
        proto, planners = protocols.add_planners(proto, planners)
    chosen, skipped = usable_planners(proto, planners)
    factories = _registered(proto, chosen)
    payload = _pickled(factories) if backend == "local" else b""
    for name, why in skipped.items():
        log(f"note: skipping planner {name!r}: {why}")
    specs = protocols.select(proto, episodes=episodes, planners=chosen)  # generated as they are handed out
    total = len(specs)
    if not total:
        raise ValueError(f"nothing to run: no cell of protocol {proto.name!r} has any of the planners {chosen}")

    store = Store.create(out_dir, protocol=proto.to_dict(), protocol_hash=proto.hash, force=force)
    try:
        done = store.done_keys()
        done_before = sum(key in specs for key in done)
        todo = (s for s in specs if s.key not in done)
        to_run = total - done_before
        if done_before:
            log(f"resuming {store.path}: {done_before} of {total} episodes already stored, {to_run} to run")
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
                    "planners": None if planners is None else [proto.definition(p).to_data() for p in planners],
                    "episode_wall_limit": episode_wall_limit,
                },
                "skipped": skipped,
                "episode_wall_limit": limit,
                "to_run": to_run,
            }
        )
        if backend == "local":
            run = _run_local(todo, to_run, workers, limit, payload)
        else:
            run = _run_ray(todo, to_run, workers, limit, address, factories)
        ran = errors = 0
        bar = tqdm(total=total, initial=done_before, disable=not progress, unit="ep", desc=proto.name, smoothing=0.05)
        with contextlib.closing(run), bar:  # closing: the workers stop at once on an error or Ctrl-C
            for _, row, blob in run:
                store.add(row, blob)
                ran += 1
                errors += row["outcome"] == "error"
                bar.update()
                if errors:
                    bar.set_postfix(errors=errors, refresh=False)
    finally:
        store.close()
    return RunSummary(Path(out_dir), total, done_before, ran, errors, specs.planners, skipped, time.perf_counter() - t0)


# ---------------------------------------------------------------------- planners
def usable_planners(proto: Protocol, planners: Sequence[str] | None) -> tuple[list[str], dict[str, str]]:
    """The planners to run and the ones skipped, with why: each is made once here to find out.

    ``planners`` are labels (:meth:`~eval.protocol.Protocol.definition`: a
    configured planner's label, or a planner name). ``planners=None`` means
    every planner of the protocol, skipping with a note those that cannot be
    made (missing dependencies or weights, a corrupt weights file, a
    constructor that raises, a name that is not a planner); an explicit list
    raises ``ValueError`` for such a planner instead. A setting the planner
    does not have (:class:`~hybridnav.settings.SettingError`) is an error
    either way, naming the planner and the valid settings.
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
            proto.definition(name).make()
        except SettingError as err:
            raise ValueError(f"planner {name!r} of protocol {proto.name!r}: {err}") from None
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


_PLANNERS: dict[str, Any] = {}  # a worker process's planners by label, made once


def _planner(definition: protocols.PlannerDef) -> Any:
    """The worker process's planner of ``definition``, made once and reset for every episode."""
    if definition.label not in _PLANNERS:
        _PLANNERS[definition.label] = definition.make()
        if "torch" in sys.modules:  # a learned planner: one thread each, the workers already use every core
            sys.modules["torch"].set_num_threads(1)
    return _PLANNERS[definition.label]


def _register(factories: dict[str, Callable[..., Any]]) -> None:
    """Register in this (worker) process the factories the benchmark process registered."""
    from hybridnav.planners import register_planner

    for name, factory in factories.items():
        register_planner(name, factory, overwrite=True)


@functools.cache
def _init_worker() -> None:
    """Once per worker process: one thread for torch, should a planner import it.

    Importing torch takes seconds; it is not imported for planners that do
    not need it, so the thread count is set through the environment here and
    with ``torch.set_num_threads(1)`` once a planner has imported it.
    """
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


# ---------------------------------------------------------------------- one episode
def run_spec(spec: EpisodeSpec) -> tuple[dict[str, Any], bytes | None]:
    """Run one episode in this process: its row (base columns and metrics) and its encoded trajectory.

    An episode whose scenario cannot be made (``scenarios.make`` raises ``ValueError``: no start and goal
    ``min_goal_distance`` apart, no room for the crowd, for this episode's seed) is a result too: outcome
    ``error``, a reason starting with :data:`HARNESS_ERROR`, no trajectory. Being a function of the seed,
    it fails the same way on every rerun; recording it lets the rest of the protocol run.
    """
    from eval.metrics import episode_metrics
    from hybridnav.episode import run_episode

    _init_worker()
    tried = time.perf_counter()
    try:
        scenario = spec.make_scenario()
    except ValueError as err:
        reason = f"{HARNESS_ERROR} the scenario of episode {spec.key!r} (seed {spec.seed}) cannot be made: {err}"
        return _error_row(spec, reason, time.perf_counter() - tried), None
    # The parent made this planner once already: failing here is the worker's environment, not a result.
    planner = _planner(spec.definition)
    t0 = time.perf_counter()
    result = run_episode(scenario, planner, spec.timeout)
    wall = time.perf_counter() - t0
    world = scenario.params.world
    metrics = episode_metrics(
        result.trajectory,
        task=spec.task,
        dt=world.dt,
        robot_radius=world.robot.radius,
        start=scenario.start,
        outcome=result.outcome,
        goal_radius=scenario.params.task_config.goal_radius,
    )
    row = _base_row(spec) | {
        "outcome": result.outcome,
        "reason": result.reason,
        "time": float(result.time),
        "steps": int(result.steps),
        "path_length": float(result.path_length),
        "wall_s": wall,
    }
    # A metric of a base column's name (path_length) is the same quantity: the episode's own value stays.
    row |= {m: float(metrics[m]) for m in spec.metrics if m not in row}
    return row, encode_trajectory({**result.trajectory, "start": scenario.start})


def _base_row(spec: EpisodeSpec) -> dict[str, Any]:
    return {
        "key": spec.key,
        "planner": spec.planner,
        "cell": spec.cell,
        "scenario": spec.scenario,
        "task": spec.task,
        "map": spec.map,
        "fixed": spec.fixed,
        "episode": spec.episode,
        "seed": spec.seed,
    }


def _error_row(spec: EpisodeSpec, reason: str, wall_s: float) -> dict[str, Any]:
    """The row of an episode that produced no result (stopped at the wall-clock limit, or its worker died)."""
    nan = math.nan
    row = _base_row(spec) | {"outcome": "error", "reason": reason, "time": nan, "steps": None, "path_length": nan}
    return row | {"wall_s": wall_s} | {m: nan for m in spec.metrics if m not in row}


def _limit_reason(limit: float) -> str:
    return f"wall-clock limit: the episode ran longer than {limit:g} s of wall-clock time and was stopped"


# ---------------------------------------------------------------------- backends
class _Pending:
    """The specs not handed out yet, drawn from an iterator one at a time (a protocol is never built whole)."""

    def __init__(self, specs: Iterable[EpisodeSpec]):
        self._specs = iter(specs)
        self._next = next(self._specs, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def popleft(self) -> EpisodeSpec:
        spec, self._next = self._next, next(self._specs, None)
        if spec is None:
            raise IndexError("no spec left")
        return spec


# ---------------------------------------------------------------------- local backend
def _exit_with_parent(parent: int) -> None:
    """End this worker process as soon as the benchmark process ``parent`` dies, whatever the worker is doing.

    A parent killed with ``kill -9`` stops no worker itself, and a worker stuck in a hung planner never
    reads its closed pipe. On Linux the kernel kills the worker with the parent (``prctl(PR_SET_PDEATHSIG,
    SIGKILL)``); everywhere a daemon thread checks every :data:`_PARENT_POLL` seconds that the worker's
    parent is still ``parent`` (an orphan is given to another process) and ends the process when it is not.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(_PARENT_POLL)
        os._exit(_ORPHAN_EXIT)

    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(_ORPHAN_EXIT)
    threading.Thread(target=watch, daemon=True, name="hybridnav-parent-watchdog").start()


def _worker_main(conn: Connection, parent: int, factories: bytes) -> None:
    """A local worker: receive a spec, send back ``("ok", row, blob)`` or ``("fail", traceback)``; ``None`` ends.

    ``parent`` is the benchmark process's id: the worker ends when that process dies (:func:`_exit_with_parent`).
    ``factories`` are the pickled planner factories the parent registered (:func:`_pickled`); a worker that
    cannot load them sends ``("fail", why)`` instead of ``("ready",)``.
    """
    _exit_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops the workers
    _init_worker()
    try:
        _register(pickle.loads(factories) if factories else {})
    except Exception:
        conn.send(("fail", f"{traceback.format_exc()}\n{_UNPICKLABLE_HINT}"))
        return
    conn.send(("ready",))
    while True:
        try:
            spec = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if spec is None:
            return
        try:
            row, blob = run_spec(spec)
            message: tuple = ("ok", row, blob)
        except Exception:
            message = ("fail", traceback.format_exc())
        try:
            conn.send(message)
        except (BrokenPipeError, OSError):
            return


class _Worker:
    def __init__(self, ctx: Any, factories: bytes):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(
            target=_worker_main, args=(child, os.getpid(), factories), daemon=True, name="hybridnav-benchmark"
        )
        self.process.start()
        child.close()
        self.ready = False
        self.spec: EpisodeSpec | None = None
        self.started = 0.0

    def give(self, spec: EpisodeSpec) -> None:
        self.spec, self.started = spec, time.monotonic()
        self.conn.send(spec)

    def stop(self, *, kill: bool = False) -> None:
        if not kill:
            try:
                self.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5)
        self.conn.close()


def _run_local(
    specs: Iterable[EpisodeSpec], count: int, workers: int, limit: float, factories: bytes
) -> Iterator[Result]:
    """Run the ``count`` ``specs`` on a pool of worker processes; yield each result as it arrives.

    ``factories``: the pickled registered planner factories every worker registers first (:func:`_pickled`).
    """
    if not count:
        return
    ctx = mp.get_context("spawn")
    pending = _Pending(specs)
    pool = [_Worker(ctx, factories) for _ in range(min(workers, count))]
    try:
        while pending or any(w.spec is not None for w in pool):
            for w in pool:
                if w.ready and w.spec is None and pending:
                    w.give(pending.popleft())
            now = time.monotonic()
            deadlines = [w.started + limit - now for w in pool if w.spec is not None]
            timeout = min([_POLL, *deadlines]) if deadlines else _POLL
            wait([w.conn for w in pool] + [w.process.sentinel for w in pool], timeout=max(0.0, timeout))
            for i, w in enumerate(pool):
                message = None
                try:
                    if w.conn.poll():
                        message = w.conn.recv()
                except (EOFError, OSError):
                    message = None
                if message is not None and message[0] == "ready":
                    w.ready = True
                    continue
                if message is not None and message[0] == "ok":
                    spec, w.spec = w.spec, None
                    yield spec, message[1], message[2]
                    continue
                if message is not None and message[0] == "fail":
                    if w.spec is None:
                        raise HarnessError(f"a benchmark worker could not start:\n{message[1]}")
                    raise HarnessError(f"the benchmark failed on episode {w.spec.key!r} in a worker:\n{message[1]}")
                if not w.process.is_alive():
                    code = w.process.exitcode
                    w.stop(kill=True)
                    pool[i] = _Worker(ctx, factories)
                    if w.spec is not None:
                        reason = f"worker process died (exit code {code}) during the episode"
                        yield w.spec, _error_row(w.spec, reason, time.monotonic() - w.started), None
                    elif not w.ready:
                        raise HarnessError(f"a benchmark worker died while starting (exit code {code})")
                    continue
                if w.spec is not None and time.monotonic() - w.started > limit:
                    w.stop(kill=True)
                    pool[i] = _Worker(ctx, factories)
                    yield w.spec, _error_row(w.spec, _limit_reason(limit), time.monotonic() - w.started), None
    finally:
        for w in pool:
            w.stop(kill=any(x.spec is not None for x in pool))


# ---------------------------------------------------------------------- ray backend
class _RayWorker:
    """One episode at a time in its own Ray worker process (an actor), warmed up before any clock runs."""

    def __init__(self, factories: dict[str, Callable[..., Any]]) -> None:
        import eval.metrics  # noqa: F401
        import hybridnav.episode  # noqa: F401

        _init_worker()
        _register(factories)

    def ready(self) -> bool:
        return True

    def run(self, spec: EpisodeSpec) -> tuple[dict[str, Any], bytes | None]:
        return run_spec(spec)


def _run_ray(
    specs: Iterable[EpisodeSpec],
    count: int,
    workers: int,
    limit: float,
    address: str | None,
    factories: dict[str, Callable[..., Any]],
) -> Iterator[Result]:
    """Run the ``count`` ``specs`` on Ray actors, one episode per idle actor; yield each result as it arrives.

    Every actor registers ``factories`` first (the registered planners; Ray pickles them by value).

    The wall-clock limit runs from the moment an idle, warmed-up actor gets
    the episode, so a slow worker start (a replaced actor, a busy machine)
    never counts against an episode. An actor over the limit is killed and
    replaced, like a local worker.
    """
    if not count:
        return
    try:
        import ray
        from ray import exceptions as rx
    except ImportError as err:
        raise ValueError("backend='ray' needs ray (pip install 'hybridnav[eval]')") from err
    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            # Like the spawned local workers, the Ray workers of a local instance see this process's sys.path.
            path = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env={"env_vars": {"PYTHONPATH": path}})
        else:
            ray.init(address=address)
    try:
        actor_class = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(_RayWorker)
        slots = max(1, min(count, int(ray.cluster_resources().get("CPU", workers))))

        def fresh() -> Any:
            actor = actor_class.remote(factories)
            ray.get(actor.ready.remote())
            return actor

        idle = [fresh() for _ in range(slots)]
        pending = _Pending(specs)
        running: dict[Any, tuple[EpisodeSpec, float, Any]] = {}
        while pending or running:
            while pending and idle:
                spec, actor = pending.popleft(), idle.pop()
                running[actor.run.remote(spec)] = (spec, time.monotonic(), actor)
            now = time.monotonic()
            timeout = max(0.0, min([_POLL, *(t + limit - now for _, t, _ in running.values())]))
            ready, _ = ray.wait(list(running), num_returns=1, timeout=timeout)
            for ref in ready:
                spec, t0, actor = running.pop(ref)
                try:
                    row, blob = ray.get(ref)
                except rx.RayActorError as err:
                    reason = f"worker process died during the episode ({type(err).__name__})"
                    yield spec, _error_row(spec, reason, time.monotonic() - t0), None
                    idle.append(fresh())
                    continue
                except rx.RayTaskError as err:
                    raise HarnessError(f"the benchmark failed on episode {spec.key!r} in a Ray task:\n{err}") from None
                idle.append(actor)
                yield spec, row, blob
            now = time.monotonic()
            for ref, (spec, t0, actor) in list(running.items()):
                if now - t0 > limit:
                    ray.kill(actor, no_restart=True)
                    del running[ref]
                    yield spec, _error_row(spec, _limit_reason(limit), now - t0), None
                    idle.append(fresh())
    finally:
        if started_here:
            ray.shutdown()

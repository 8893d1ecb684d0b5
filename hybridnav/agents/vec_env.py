"""Many :class:`~hybridnav.agents.env.CrowdEnv` stepped together: :class:`CrowdVecEnv`, an SB3 ``VecEnv``.

With ``workers=1`` (default) all sub-environments live in this process and
are stepped in a loop, writing into one preallocated observation batch: no
pickling, no pipes (SB3's ``DummyVecEnv`` does the same through the generic
wrapper stack, with a deep copy of every step's infos). With ``workers=k``
the sub-environments are split over ``k`` worker processes, each stepping
its share in a loop and writing its observations straight into a
shared-memory batch; only actions, rewards, flags and infos go through the
pipes.

Sub-environment ``i`` is seeded with ``seed + i`` at the first reset, so the
batch equals ``n_envs`` single environments reset with those seeds and fed
the same actions, bit for bit, whatever ``workers`` is.

>>> from hybridnav.agents.vec_env import CrowdVecEnv
>>> venv = CrowdVecEnv(16, seed=0, task="mixed")
>>> obs = venv.reset()  # (16, 504) float32
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
from collections.abc import Sequence
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from hybridnav.agents.env import CrowdEnv, EnvBatch, serve_batch

__all__ = ["CrowdVecEnv"]


class CrowdVecEnv(VecEnv):
    """``n_envs`` :class:`~hybridnav.agents.env.CrowdEnv` as one stable-baselines3 ``VecEnv``.

    Args:
        n_envs: number of sub-environments, >= 1.
        seed: sub-environment ``i`` is reset with seed ``seed + i`` at the
            first :meth:`reset` (:meth:`seed` sets new ones for the next).
        workers: processes stepping the sub-environments: 1 (default) steps
            them all in this process; ``k > 1`` splits them into ``k`` nearly
            equal shares, one per worker process, with a shared-memory
            observation batch.
        start_method: multiprocessing start method of the workers
            (``None``: ``forkserver`` where available, else ``spawn``, as SB3's
            ``SubprocVecEnv``).
        batched: step the lidar, observations and rewards of all
            sub-environments in one numba call each (default; see
            :class:`~hybridnav.agents.env.EnvBatch`), or call each
            sub-environment's ``step`` in a loop (``False``: the reference the
            batched path is tested and measured against).
        **env_kwargs: arguments of :class:`~hybridnav.agents.env.CrowdEnv`
            (the same for all sub-environments; picklable when ``workers > 1``).

    As SB3 expects, an environment that ends is reset at once: its last
    observation is in ``infos[i]["terminal_observation"]``, and
    ``infos[i]["TimeLimit.truncated"]`` tells a time limit from a real end.
    """

    def __init__(
        self,
        n_envs: int,
        seed: int = 0,
        workers: int = 1,
        start_method: str | None = None,
        batched: bool = True,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"CrowdVecEnv n_envs={n_envs!r} is invalid; allowed: an integer >= 1")
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or not 1 <= workers <= n_envs:
            raise ValueError(f"CrowdVecEnv workers={workers!r} is invalid; allowed: an integer in 1..n_envs={n_envs}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"CrowdVecEnv seed={seed!r} is invalid; allowed: an integer >= 0")
        n_envs, workers = int(n_envs), int(workers)
        self.env_kwargs = dict(env_kwargs)
        self.workers = workers
        self._closed = False
        self._waiting = False
        self._actions: np.ndarray | None = None
        probe = CrowdEnv(**env_kwargs)  # spaces (and an early check of the arguments)
        size = probe.observation_space.shape[0]
        if workers == 1:
            self._obs = np.zeros((n_envs, size), dtype=np.float32)
            self._batch: EnvBatch | None = EnvBatch(n_envs, self._obs, self.env_kwargs, batched)
            self._conns: list[Connection] = []
            self._procs: list[mp.process.BaseProcess] = []
            self._rows = [(0, n_envs)]
        else:
            if start_method is None:
                start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
            ctx = mp.get_context(start_method)
            shared = ctx.RawArray("f", n_envs * size)  # float32
            self._obs = np.frombuffer(shared, dtype=np.float32).reshape(n_envs, size)
            self._batch = None
            bounds = np.linspace(0, n_envs, workers + 1).round().astype(int)
            self._rows = [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
            self._conns, self._procs = [], []
            for rows in self._rows:
                parent, child = ctx.Pipe()
                proc = ctx.Process(
                    target=serve_batch, args=(child, shared, rows, size, self.env_kwargs, batched), daemon=True
                )
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
            for conn in self._conns:
                self._receive(conn)
        super().__init__(n_envs, probe.observation_space, probe.action_space)
        self.metadata = dict(probe.metadata)
        self._seeds = [seed + i for i in range(n_envs)]

    # ------------------------------------------------------------------ workers
    def _receive(self, conn: Connection) -> Any:
        try:
            status, result = conn.recv()
        except EOFError:
            k = self._conns.index(conn)
            self._procs[k].join(timeout=1)
            raise RuntimeError(
                f"CrowdVecEnv worker {k} died (exit code {self._procs[k].exitcode}); see its error output"
            ) from None
        if status != "ok":
            raise RuntimeError(f"CrowdVecEnv worker failed: {result}")
        return result

    def _split(self, indices: VecEnvIndices) -> list[tuple[int, list[int]]]:
        """``(worker, local indices)`` for the global ``indices``, in the order the caller gave them."""
        out: list[tuple[int, list[int]]] = []
        for i in self._get_indices(indices):
            k = next(k for k, (lo, hi) in enumerate(self._rows) if lo <= i < hi)
            if out and out[-1][0] == k:
                out[-1][1].append(i - self._rows[k][0])
            else:
                out.append((k, [i - self._rows[k][0]]))
        return out

    def _call(self, what: str, name: str, indices: VecEnvIndices, *args: Any, **kwargs: Any) -> list[Any]:
        if self._batch is not None:
            return self._batch.call(what, name, list(self._get_indices(indices)), args, kwargs)
        results: list[Any] = []
        for k, local in self._split(indices):
            self._conns[k].send(("call", (what, name, local, args, kwargs)))
            results += self._receive(self._conns[k])
        return results

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> VecEnvObs:
        seeds, options = self._seeds, self._options
        if self._batch is not None:
            self.reset_infos = self._batch.reset(seeds, options)
        else:
            for conn, (lo, hi) in zip(self._conns, self._rows, strict=True):
                conn.send(("reset", (seeds[lo:hi], options[lo:hi])))
            self.reset_infos = [info for conn in self._conns for info in self._receive(conn)]
        # Seeds and options are used once (SB3's convention).
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if len(actions) != self.num_envs:
            raise ValueError(f"CrowdVecEnv.step: {len(actions)} actions for {self.num_envs} environments")
        if self._batch is not None:
            self._actions = actions
        else:
            for conn, (lo, hi) in zip(self._conns, self._rows, strict=True):
                conn.send(("step", actions[lo:hi]))
        self._waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        if not self._waiting:
            raise RuntimeError("CrowdVecEnv.step_wait called without step_async")
        self._waiting = False
        if self._batch is not None:
            infos, reset_infos = self._batch.step(self._actions)
            for i, info in reset_infos.items():
                self.reset_infos[i] = info
            return self._obs.copy(), self._batch.rewards.copy(), self._batch.dones.copy(), infos
        rewards = np.empty(self.num_envs, dtype=np.float32)
        dones = np.empty(self.num_envs, dtype=bool)
        infos = []
        for conn, (lo, hi) in zip(self._conns, self._rows, strict=True):
            r, d, inf, reset_infos = self._receive(conn)
            rewards[lo:hi], dones[lo:hi] = r, d
            infos += inf
            for i, info in reset_infos.items():
                self.reset_infos[lo + i] = info
        return self._obs.copy(), rewards, dones, infos

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._batch is not None:
            self._batch.close()
            return
        if self._waiting:
            for conn in self._conns:
                conn.recv()
        for conn in self._conns:
            try:
                conn.send(("close", None))
                conn.recv()
            except (BrokenPipeError, EOFError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        for conn in self._conns:
            conn.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", attr_name, indices, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs) -> list:
        return self._call("env_method", method_name, indices, *method_args, **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("env_is_wrapped", "", indices, wrapper_class)

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return self.env_method("render")

    @property
    def envs(self) -> list[CrowdEnv]:
        """The sub-environments (only with ``workers=1``; they live in the workers otherwise)."""
        if self._batch is None:
            raise AttributeError("CrowdVecEnv.envs: the sub-environments live in worker processes (workers > 1)")
        return self._batch.envs

"""A vector env's swarms over several processes: one batch per worker, shared-memory arrays.

A :class:`FlockCore` or :class:`BroadcastCore` steps its ``R`` swarms as one batch in one
process (one core). :class:`ShardedCore` splits them into ``workers`` shards of near-equal
size, each a core of its own in a worker process (``multiprocessing``: forked where the platform
forks, else spawned, which needs the script's ``if __name__ == "__main__":``), and moves
the observations, rewards and actions through shared memory (``multiprocessing.shared_memory``)
and only a short command through each worker's pipe. Every swarm draws from its own streams
(a run draws the same numbers alone or in a batch, ``simfc.network.channel.replicas``), so a
sharded env gives exactly the observations and rewards of the same env in one process.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import weakref
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from simfc.errors import InputError


class Core(Protocol):
    """What a vector env steps: ``R`` swarms as arrays ``(R, ...)``."""

    def reset(self, seeds: Sequence[int]) -> NDArray[Any]: ...

    def step(self, actions: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any], bool]: ...

    def metrics(self) -> list[dict[str, Any]]: ...

    def close(self) -> None: ...


def split(R: int, workers: int) -> list[tuple[int, int]]:
    """``workers`` contiguous shards ``[start, stop)`` of ``R`` swarms, sizes differing by at
    most one (no empty shard: at most ``R`` of them)."""
    k = max(1, min(int(workers), R))
    edges = [R * w // k for w in range(k + 1)]
    return list(itertools.pairwise(edges))


def _views(
    shms: dict[str, SharedMemory], specs: dict[str, tuple[tuple[int, ...], str]], R: int
) -> dict[str, NDArray[Any]]:
    return {
        name: np.ndarray((R, *shape), dtype=np.dtype(dt), buffer=shms[name].buf)
        for name, (shape, dt) in specs.items()
    }


def _worker(
    conn: Connection,
    factory: Callable[[int], Core],
    names: dict[str, str],
    specs: dict[str, tuple[tuple[int, ...], str]],
    R: int,
    start: int,
    stop: int,
) -> None:
    """A shard's loop: build its core, then answer the commands of the main process."""
    shms = {k: SharedMemory(name=v) for k, v in names.items()}
    try:
        arr = {k: v[start:stop] for k, v in _views(shms, specs, R).items()}
        try:
            core = factory(stop - start)
        except Exception as exc:
            conn.send(("error", _describe(exc)))
            return
        conn.send(("ok", None))
        while True:
            cmd, arg = conn.recv()
            try:
                if cmd == "reset":
                    arr["obs"][...] = core.reset(arg)
                    conn.send(("ok", None))
                elif cmd == "step":
                    obs, rew, done = core.step(np.array(arr["act"]))
                    arr["obs"][...] = obs
                    arr["rew"][...] = rew
                    conn.send(("ok", bool(done)))
                elif cmd == "metrics":
                    conn.send(("ok", core.metrics()))
                else:  # "close"
                    core.close()
                    conn.send(("ok", None))
                    return
            except Exception as exc:
                conn.send(("error", _describe(exc)))
    finally:
        for s in shms.values():
            s.close()


def _describe(exc: Exception) -> Exception:
    """What the main process raises: a bad input as it was raised (it pickles), anything else
    as a RuntimeError that names it."""
    if isinstance(exc, InputError):
        return exc
    return RuntimeError(f"a shard's worker failed: {type(exc).__name__}: {exc}")


Specs = dict[str, tuple[tuple[int, ...], str]]


def cores(
    make: Callable[[int], Any], R: int, workers: int, specs: Callable[[Any], Specs]
) -> tuple[Any, Any]:
    """A vector env's cores: the one it steps, and one it reads its spaces and ids from.

    ``make(R)`` builds a core of ``R`` swarms (a ``functools.partial`` of the core's class, so
    that a worker can build its shard's); with ``workers`` above 1 (and more than one swarm)
    the stepped core is a :class:`ShardedCore` of ``specs(core)`` arrays, and the other a
    one-swarm core, closed once read. Else both are ``make(R)``.

    Raises:
        InputError: ``workers`` below 1.
    """
    if workers < 1:
        raise InputError("workers", f"must be at least 1, got {workers}")
    if workers == 1 or R == 1:
        core = make(R)
        return core, core
    one = make(1)
    try:
        return one, ShardedCore(make, R, workers, specs(one))
    finally:
        one.close()


class ShardedCore:
    """``R`` swarms of a core split over ``workers`` processes (:func:`split`).

    ``factory(R_k)`` builds a shard's core (in its worker: it must pickle, e.g. a
    ``functools.partial`` of the core's class); ``specs`` gives each swarm's array shapes and
    dtypes: ``obs``, ``rew`` (per swarm) and ``act`` (per swarm). The arrays handed back are
    copies (the shared buffers are the next step's).
    """

    def __init__(
        self,
        factory: Callable[[int], Core],
        R: int,
        workers: int,
        specs: Specs,
    ) -> None:
        self.R = R
        self.shards = split(R, workers)
        self._shms: dict[str, SharedMemory] = {}
        for name, (shape, dt) in specs.items():
            size = max(1, R * int(np.prod(shape, dtype=np.int64)) * np.dtype(dt).itemsize)
            self._shms[name] = SharedMemory(create=True, size=size)
        self._arr = _views(self._shms, specs, R)
        # fork where the platform has it (no ``__main__`` guard needed in the user's script;
        # the workers use no thread of the parent's); spawn elsewhere
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx: Any = mp.get_context(method)
        self._conns: list[Connection] = []
        self._procs: list[Any] = []
        names = {k: v.name for k, v in self._shms.items()}
        for start, stop in self.shards:
            here, there = ctx.Pipe()
            p = ctx.Process(
                target=_worker,
                args=(there, factory, names, specs, R, start, stop),
                daemon=True,
            )
            p.start()
            there.close()
            self._conns.append(here)
            self._procs.append(p)
        self._finalizer = weakref.finalize(self, _shutdown, self._conns, self._procs, self._shms)
        self._gather()  # every shard's core is built (or its error is raised here)

    def _gather(self) -> list[Any]:
        try:
            answers = [c.recv() for c in self._conns]
        except (EOFError, OSError):
            self.close()
            raise RuntimeError("a shard's worker process exited") from None
        for status, value in answers:
            if status == "error":
                self.close()
                raise value
        return [value for _, value in answers]

    def _send(self, cmd: str, args: Sequence[Any] | None = None) -> list[Any]:
        for k, c in enumerate(self._conns):
            c.send((cmd, None if args is None else args[k]))
        return self._gather()

    def reset(self, seeds: Sequence[int]) -> NDArray[Any]:
        seeds = list(seeds)
        self._send("reset", [seeds[a:b] for a, b in self.shards])
        return self._arr["obs"].copy()

    def step(self, actions: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any], bool]:
        act = self._arr["act"]
        act[...] = np.asarray(actions).reshape(act.shape)
        done = self._send("step")
        return self._arr["obs"].copy(), self._arr["rew"].copy(), bool(done[0])

    def metrics(self) -> list[dict[str, Any]]:
        return [m for part in self._send("metrics") for m in part]

    def close(self) -> None:
        self._finalizer()


def _shutdown(conns: list[Connection], procs: list[Any], shms: dict[str, SharedMemory]) -> None:
    for c in conns:
        try:
            c.send(("close", None))
            c.recv()
        except (OSError, EOFError):
            pass  # a worker already gone
        c.close()
    for p in procs:
        p.join(timeout=10)
        if p.is_alive():
            p.terminate()
    for s in shms.values():
        s.close()
        s.unlink()

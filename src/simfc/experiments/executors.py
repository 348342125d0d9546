"""Where a sweep's runs execute: in-process, a local process pool, or a Dask cluster.

Every executor takes the same job (a picklable function and one argument per run) and yields
``(index, outcome)`` as runs finish, in whatever order they finish. The outcome is what the
function returned, or the exception the executor itself raised for that run (a worker process
that died, a lost Dask worker): the run function :func:`execute` never raises, so such an
exception means the run was lost, not that it failed.

- :class:`SerialExecutor` (``--workers 1``): one run after the other in this process, for
  debugging (breakpoints and monkeypatches work);
- :class:`PoolExecutor` (the default): a :class:`concurrent.futures.ProcessPoolExecutor` with
  the ``forkserver`` start method (``spawn`` where there is none), so workers never inherit the
  parent's threads or state; each worker exits by itself when the sweep process is killed;
- :class:`DaskExecutor` (``--dask tcp://HOST:PORT``): a running Dask distributed scheduler;
  ``dask[distributed]`` is the ``dask`` extra. Its workers must have simfc installed and see
  any file a scenario names (a recorded track).

A run's result depends only on its scenario (and the seed inside it), so every executor gives
the same numbers.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol, TypedDict

from simfc.errors import InputError
from simfc.scenario import Scenario


class Outcome(TypedDict):
    """What one run returns to the parent: small and picklable."""

    status: str  # "done" or "failed"
    error: str | None
    traceback: str | None
    wall_s: float
    metrics: str | None  # metrics.json text


def execute(scenario: Scenario) -> Outcome:
    """Run one scenario; never raises (a failure is returned as ``status = "failed"``)."""
    from simfc.results import metrics_json
    from simfc.simulation import simulate

    t0 = time.perf_counter()
    try:
        result = simulate(scenario)
        text = metrics_json(result.metrics)
    except Exception as exc:
        message = " ".join(f"{type(exc).__name__}: {exc}".split())
        return Outcome(
            status="failed",
            error=message,
            traceback=traceback.format_exc(),
            wall_s=time.perf_counter() - t0,
            metrics=None,
        )
    return Outcome(
        status="done", error=None, traceback=None, wall_s=time.perf_counter() - t0, metrics=text
    )


def execute_batch(scenarios: list[Scenario]) -> list[Outcome]:
    """Run scenarios that share a batch as one vectorised state (:func:`simulate_batch`).

    Each run's numbers are those it gives alone. If the batch raises, every run is retried on
    its own, so a failing run is recorded as failed and the others as done.
    """
    from simfc.results import metrics_json
    from simfc.simulation import simulate_batch

    if len(scenarios) == 1:
        return [execute(scenarios[0])]
    t0 = time.perf_counter()
    try:
        results = simulate_batch(scenarios)
        texts = [metrics_json(r.metrics) for r in results]
    except Exception:
        return [execute(sc) for sc in scenarios]
    wall = (time.perf_counter() - t0) / len(scenarios)
    return [
        Outcome(status="done", error=None, traceback=None, wall_s=wall, metrics=text)
        for text in texts
    ]


RunFn = Callable[[Any], Any]


class Executor(Protocol):
    """Runs ``fn(arg)`` for every argument and yields ``(index, outcome)`` as each finishes."""

    description: str

    def run(
        self, fn: RunFn, args: Sequence[Any], keys: Sequence[str]
    ) -> Iterator[tuple[int, Any]]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """One run after the other, in this process."""

    description = "serial, in-process"

    def run(self, fn: RunFn, args: Sequence[Any], keys: Sequence[str]) -> Iterator[tuple[int, Any]]:
        for i, arg in enumerate(args):
            yield i, fn(arg)

    def close(self) -> None:
        pass


def _watch_parent(pid: int, period_s: float = 1.0) -> None:
    """Pool worker initializer: exit as soon as the sweep process ``pid`` is gone.

    A pool's workers hold both ends of their task queue, so a sweep killed outright (SIGKILL)
    would leave them waiting on it forever; a daemon thread polls the parent instead.
    """
    if os.name != "posix":  # os.kill(pid, 0) would terminate the process on Windows
        return

    def watch() -> None:
        while True:
            time.sleep(period_s)
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # alive, owned by someone else (pid reused): keep going
                pass

    threading.Thread(target=watch, name="simfc-parent-watch", daemon=True).start()


def _mp_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


class PoolExecutor:
    """A local pool of ``workers`` processes."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.description = f"local pool, {workers} processes"
        self._pool: cf.ProcessPoolExecutor | None = None

    def run(self, fn: RunFn, args: Sequence[Any], keys: Sequence[str]) -> Iterator[tuple[int, Any]]:
        if not args:
            return
        self._pool = cf.ProcessPoolExecutor(
            max_workers=min(self.workers, len(args)),
            mp_context=_mp_context(),
            initializer=_watch_parent,
            initargs=(os.getpid(),),
        )
        futures = {self._pool.submit(fn, arg): i for i, arg in enumerate(args)}
        for fut in cf.as_completed(futures):
            exc = fut.exception()
            yield futures[fut], (exc if exc is not None else fut.result())

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor:
    """A running Dask distributed scheduler at ``address`` (``tcp://HOST:PORT``)."""

    def __init__(self, address: str, timeout_s: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise InputError(
                "--dask", "needs dask distributed; install it with: pip install 'simfc[dask]'"
            ) from None
        try:
            self._client = Client(  # type: ignore[no-untyped-call]
                address, timeout=timeout_s, set_as_default=False
            )
        except (OSError, TimeoutError, ValueError) as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise InputError(
                "--dask", f"cannot reach the scheduler at {address} ({reason})"
            ) from None
        self.description = f"Dask scheduler {address}"

    def run(self, fn: RunFn, args: Sequence[Any], keys: Sequence[str]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        if not args:
            return
        # the key names the run, so two sweeps submitting the same run share one computation
        futures = [
            self._client.submit(fn, arg, key=f"simfc-run-{key}", retries=0)
            for arg, key in zip(args, keys, strict=True)
        ]
        index = {fut.key: i for i, fut in enumerate(futures)}
        for fut in as_completed(futures, loop=self._client.loop):  # type: ignore[no-untyped-call]
            i = index[fut.key]
            try:
                yield i, fut.result()
            except Exception as exc:
                yield i, exc
            fut.release()

    def close(self) -> None:
        self._client.close()  # type: ignore[no-untyped-call]


def default_workers() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


DASK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
MAX_WORKERS = 4096


def check_dask_address(address: str) -> str:
    """``address`` if it reads ``SCHEME://HOST:PORT`` (a Dask scheduler), else
    :class:`InputError` (no connection is tried here)."""
    scheme, sep, rest = address.partition("://")
    host, colon, port = rest.rpartition(":")
    if not sep or scheme not in DASK_SCHEMES or not colon or not host.strip("[]"):
        raise InputError(
            "--dask", f"expected tcp://HOST:PORT (a Dask scheduler's address), got {address!r}"
        )
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError("--dask", f"{port!r} is not a port number (1-65535) in {address!r}")
    return address


def check_executor_args(workers: int | None = None, dask_address: str | None = None) -> None:
    """Refuse bad ``--workers`` / ``--dask`` values, without starting or connecting anything.

    Raises:
        InputError: both given, a worker count outside 1..4096, or an address that is not one.
    """
    if dask_address is not None:
        if workers is not None:
            raise InputError("--dask", "give either --dask or --workers, not both")
        check_dask_address(dask_address)
        return
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise InputError("--workers", f"must be between 1 and {MAX_WORKERS} (got {workers})")


def make_executor(workers: int | None = None, dask_address: str | None = None) -> Executor:
    """The executor for ``--workers N`` / ``--dask ADDRESS`` (the default: a local pool).

    Raises:
        InputError: both given, a worker count below 1, or an unreachable scheduler.
    """
    check_executor_args(workers, dask_address)
    if dask_address is not None:
        return DaskExecutor(dask_address)
    n = default_workers() if workers is None else workers
    return SerialExecutor() if n == 1 else PoolExecutor(n)

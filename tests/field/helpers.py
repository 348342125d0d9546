"""Shared helpers of the field tests: free loopback ports, running the field CLI, reading a
swarm run folder."""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from simfc.field.flightlog import read_agent_log
from simfc.field.swarm_up import LAND_GRACE_S

CLI = [sys.executable, "-m", "simfc"]


def _free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_base(count: int, step: int, kind: int = socket.SOCK_STREAM, tries: int = 200) -> int:
    """A port ``base`` with ``base + step * k`` free on 127.0.0.1 for ``k < count``."""
    rng = random.Random(os.getpid())
    for _ in range(tries):
        base = rng.randrange(20000, 60000 - step * count)
        if all(_free(base + step * k, kind) for k in range(count)):
            return base
    raise RuntimeError("no free ports on 127.0.0.1")


def spawn_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    """Start ``python -m simfc ARGS`` in its own process group (see :func:`kill_tree`)."""
    return subprocess.Popen(
        [*CLI, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        env=env if env is not None else os.environ.copy(),
        start_new_session=True,
    )


def kill_tree(proc: subprocess.Popen[str]) -> None:
    """Kill ``proc`` and everything it started (its process group), then reap it: a test that
    times out leaves no vehicle-sim or agent running to load the machine."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()


def run_cli(
    *args: str, env: dict[str, str] | None = None, timeout: float = 120.0, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """Run ``python -m simfc ARGS`` to the end (bounded by ``timeout`` s; on the time-out its
    whole process group is killed)."""
    proc = subprocess.Popen(
        [*CLI, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        env=env if env is not None else os.environ.copy(),
        cwd=cwd,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        kill_tree(proc)
        raise
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


# --------------------------------------------------------------------------- swarm runs


def swarm_ports() -> tuple[int, int, int]:
    """``(mavlink, radio, px4)`` bases: ArduPilot TCP ``mavlink + 10 k``; one UDP block for
    PX4 (``px4 + k``, its vehicles listening on ``px4 + 40 + k``) and the radio
    (``radio + k`` = ``px4 + 44 + k``), so that the UDP ports never overlap."""
    px4 = free_base(48, 1, socket.SOCK_DGRAM)
    return free_base(4, 10), px4 + 44, px4


def swarm_up_args(
    ports: tuple[int, int, int],
    out: Path,
    duration: float,
    speed: float,
    timeout: float,
    autopilot: str = "ardupilot",
) -> list[str]:
    """``swarm up prototype`` on simulated vehicles at these loopback port bases."""
    mav, radio, px4 = ports
    return [
        "swarm", "up", "prototype",
        "--vehicles", "sim",
        "--autopilot", autopilot,
        "--mavlink-base", f"tcp:127.0.0.1:{mav}",
        "--px4-base", f"udpin:127.0.0.1:{px4}",
        "--radio-base", f"127.0.0.1:{radio}",
        "--out", str(out),
        "--duration", f"{duration:g}",
        "--speed", f"{speed:g}",
        "--quiet",
        "--timeout", f"{timeout:g}",
    ]  # fmt: skip


def swarm_wall_bound(timeout: float) -> float:
    """A test's bound on a ``swarm up --timeout T``: T, the agents' landing grace, a margin."""
    return timeout + LAND_GRACE_S + 30.0


def flight(path: Path) -> dict[str, np.ndarray]:
    """``flight.parquet`` as columns."""
    t = pq.read_table(path)
    return {c: np.asarray(t.column(c).to_pylist()) for c in t.column_names}


def track(f: dict[str, np.ndarray], uid: str, grid: np.ndarray) -> np.ndarray:
    """UAV ``uid``'s position on the vehicle-time ``grid``, interpolated ``(len(grid), 3)``."""
    s = f["id"] == uid
    o = np.argsort(f["t"][s])
    return np.stack([np.interp(grid, f["t"][s][o], f[c][s][o]) for c in ("x", "y", "z")], axis=-1)


def clock_rate(log: Path) -> float:
    """Vehicle seconds per wall second over an agent's samples (least squares)."""
    s = read_agent_log(log).samples
    return float(np.polyfit(s["wall"] - s["wall"][0], s["t"], 1)[0])


def status(folder: Path, uid: str) -> dict[str, Any]:
    """An agent's status file, in ``folder/status/`` (a swarm run) or in ``folder``."""
    path = folder / "status" / f"{uid}.json"
    if not path.exists():
        path = folder / f"{uid}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def wait_for(cond: Any, timeout_s: float, what: str) -> None:
    """Poll ``cond()`` every 0.1 s for at most ``timeout_s`` wall s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def events(out: Path) -> list[dict[str, Any]]:
    """The merged events of a finished run."""
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]

"""Shared helpers of the field tests: free loopback ports, running the field CLI."""

from __future__ import annotations

import contextlib
import os
import random
import signal
import socket
import subprocess
import sys
from pathlib import Path

CLI = [sys.executable, "-m", "simfc.field.cli"]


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
    """Start ``python -m simfc.field.cli ARGS`` in its own process group (see :func:`kill_tree`)."""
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
    """Run ``python -m simfc.field.cli ARGS`` to the end (bounded by ``timeout`` s; on the
    time-out its whole process group is killed)."""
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

"""Shared helpers of the field tests: free loopback ports, running the field CLI."""

from __future__ import annotations

import os
import random
import socket
import subprocess
import sys
from pathlib import Path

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


def run_cli(
    *args: str, env: dict[str, str] | None = None, timeout: float = 120.0, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """Run ``python -m simfc ARGS`` to the end (bounded by ``timeout`` s)."""
    return subprocess.run(
        [*CLI, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env if env is not None else os.environ.copy(),
        cwd=cwd,
        stdin=subprocess.DEVNULL,
    )

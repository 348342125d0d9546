"""Shared fixtures: a tiny scenario that runs in a few milliseconds, and its raw table; the
``simfc`` command run in a fresh interpreter.

The tiny scenario is the paper's hierarchy cut down to two backbone leaders with two followers
each (6 UAVs), flying 100 m in a straight line at 10 m/s (10 s, 100 control periods), with the
wind off so that runs are smooth and seed-independent unless a test turns the wind on.
"""

from __future__ import annotations

import copy
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

from simfc import scenario as sc

# numpy's first calls can be slow on a loaded CI machine; correctness, not latency, is tested
settings.register_profile("simfc", deadline=None, derandomize=True, max_examples=100)
settings.load_profile("simfc")

# The paper's separation scheme and the earlier radio model: siblings only, one 5 GHz channel
# per cluster, every UAV on one control tick (tests of mechanisms calibrated on that model).
PAPER_SCHEME = (
    "flocking.threat_scope=siblings",
    "network.channel.channel_plan=per-cluster",
    "network.tick_spread_s=0",
    "protocol.status_request_s=0",
)

TINY: dict[str, Any] = {
    "scenario": {"name": "tiny", "seed": 7},
    "swarm": {"shape": [2, 2], "layer_altitude_m": [100.0, 90.0]},
    "flocking": {"r1_m": 2.0, "r2_m": 70.0, "k1": 0.5, "k2": 0.5, "v_max_mps": 15.0},
    "trajectory": {"kind": "line", "length_m": 100.0, "speed_mps": 10.0},
    "wind": {"mean_mps": 0.0, "gust_sigma_mps": 0.0},
    "timing": {"T0_s": 0.1},
    "metrics": {"interval_s": 1.0, "warmup_s": 2.0},
}


@pytest.fixture
def tiny_raw() -> dict[str, Any]:
    """A fresh copy of the tiny scenario's raw TOML table (safe to modify)."""
    return copy.deepcopy(TINY)


@pytest.fixture
def tiny(tiny_raw: dict[str, Any]) -> sc.Scenario:
    """The tiny scenario, validated."""
    return sc.validate(tiny_raw)


@pytest.fixture
def make_scenario() -> Callable[..., sc.Scenario]:
    """Build a scenario from the tiny one (or a built-in) with ``--set``-style overrides."""

    def make(*overrides: str, base: str | None = None) -> sc.Scenario:
        if base is None:
            raw = sc.apply_overrides(copy.deepcopy(TINY), list(overrides))
            return sc.validate(raw)
        return sc.load(base, list(overrides))

    return make


CliRunner = Callable[..., "subprocess.CompletedProcess[str]"]


@pytest.fixture
def simfc_cli() -> CliRunner:
    """Run ``simfc ARGS...`` in a fresh interpreter, as a user would (``cwd``, ``timeout``)."""

    def run(
        *args: str, cwd: Path | None = None, timeout: float = 300
    ) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "simfc.cli", *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
            cwd=cwd,
        )

    return run

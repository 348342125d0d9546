"""End to end on 127.0.0.1: ``swarm up prototype --vehicles sim``, vehicles sped up.

Each test starts four vehicle simulators and four agents (real processes, real MAVLink 2 over
TCP, signed UDP datagrams between the agents) and bounds every wait in count and time.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from simfc import scenario
from simfc.field.flightlog import read_agent_log
from simfc.world import build_world

from .helpers import CLI, free_base, run_cli

pytestmark = pytest.mark.slow


def _ports() -> tuple[int, int]:
    return free_base(4, 10), free_base(4, 1, socket.SOCK_DGRAM)


def _swarm_up(
    mav: int, radio: int, out: Path, duration: float, speed: float, timeout: float
) -> list[str]:
    """``swarm up prototype`` on simulated vehicles at these loopback port bases."""
    return [
        "swarm",
        "up",
        "prototype",
        "--vehicles",
        "sim",
        "--mavlink-base",
        f"tcp:127.0.0.1:{mav}",
        "--radio-base",
        f"127.0.0.1:{radio}",
        "--out",
        str(out),
        "--duration",
        f"{duration:g}",
        "--speed",
        f"{speed:g}",
        "--quiet",
        "--timeout",
        f"{timeout:g}",
    ]


def _flight(path: Path) -> dict[str, np.ndarray]:
    t = pq.read_table(path)
    return {c: np.asarray(t.column(c).to_pylist()) for c in t.column_names}


def _track(f: dict[str, np.ndarray], uid: str, grid: np.ndarray) -> np.ndarray:
    s = f["id"] == uid
    o = np.argsort(f["t"][s])
    return np.stack([np.interp(grid, f["t"][s][o], f[c][s][o]) for c in ("x", "y", "z")], axis=-1)


def _clock_rate(log: Path) -> float:
    s = read_agent_log(log).samples
    return float(np.polyfit(s["wall"] - s["wall"][0], s["t"], 1)[0])


def _status(folder: Path, uid: str) -> dict[str, Any]:
    """An agent's status file, in ``folder/status/`` (a swarm run) or in ``folder``."""
    path = folder / "status" / f"{uid}.json"
    if not path.exists():
        path = folder / f"{uid}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _wait(cond: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:  # bounded poll of the status files
        if cond():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_swarm_up_prototype(tmp_path: Path) -> None:
    mav, radio = _ports()
    out = tmp_path / "run"
    proc = run_cli(*_swarm_up(mav, radio, out, duration=60, speed=10, timeout=100), timeout=150)
    assert proc.returncode == 0, proc.stderr + "".join(
        p.read_text()[-2000:] for p in sorted((out / "proc").glob("*.log"))
    )
    sc = scenario.load(str(out / "scenario.toml"))
    world = build_world(sc)
    f = _flight(out / "flight.parquet")
    assert set(f["id"].tolist()) == {"L11", "L12", "F11", "F21"}
    # the root flew its trajectory (waypoints at 2 m/s: 100 m east, then north)
    grid = np.arange(5.0, 58.0, 0.5)
    root = _track(f, "L11", grid)
    path = world.trajectory.sample(grid).pos
    err = np.hypot(*(root[:, :2] - path).T)
    assert float(np.sqrt(np.mean(err**2))) < 1.5 and float(err.max()) < 4.0
    assert root[-1, 1] > 10.0  # it turned the corner at x = 100 m
    assert np.all(np.abs(root[:, 2] - 20.0) < 1.0)  # at its layer's altitude
    # every follower stayed within [r1, r2] of its leader after convergence
    r1, r2 = sc.flocking.r1_m, sc.flocking.r2_m
    for fol, lead in (("L12", "L11"), ("F11", "L11"), ("F21", "L12")):
        d = np.linalg.norm(_track(f, fol, grid) - _track(f, lead, grid), axis=1)
        assert np.all((d >= r1) & (d <= r2)), (fol, d.min(), d.max())
        assert np.all(
            np.abs(_track(f, fol, grid)[:, 2] - world.z_ref[world.hierarchy.index(fol)]) < 1.0
        )
    # the agents' time is the vehicles': vehicle time ran ~10x the wall clock
    for uid in ("L11", "F21"):
        assert _clock_rate(out / "log" / f"{uid}.jsonl") == pytest.approx(10.0, rel=0.15)
    # simfc metrics FLIGHT_LOG gives a simulation's metrics.json
    m_dir = tmp_path / "metrics"
    mproc = run_cli("metrics", str(out / "flight.parquet"), "--out", str(m_dir))
    assert mproc.returncode == 0, mproc.stderr
    m = json.loads((m_dir / "metrics.json").read_text())
    for key in (
        "pairs",
        "NTAD",
        "NAAD",
        "D_L",
        "min_separation",
        "collisions",
        "ACM",
        "NLP",
        "duration",
        "max_outside_fraction",
        "claims",
    ):
        assert key in m, key
    assert [(p["follower"], p["leader"]) for p in m["pairs"]] == [
        ("L12", "L11"),
        ("F11", "L11"),
        ("F21", "L12"),
    ]
    for p in m["pairs"]:
        assert p["TAD"] > 0 and 0 < p["AAD"] < 2.0 and 0 < p["MAD"] < 10 and 0 < p["EECR"] < 1.0
    assert m["duration"] == pytest.approx(60.0, abs=2.0)
    assert m["D_L"] == pytest.approx(2.0 * 60.0, rel=0.15)
    assert m["collisions"] == 0 and m["min_separation"] > r1
    assert m["ACM"] > 0.5 and m["pings_ok"] > 0.8 * m["pings_sent"] > 0
    assert set(m["network"]["datagrams"]) <= {"accepted", "own"}  # nothing forged, replayed, stale
    assert m["holding_uav_steps"] < 50  # no failsafe beyond the start's wait for a first status
    assert m == json.loads((out / "metrics.json").read_text())  # swarm up wrote the same


def test_killed_leader_its_follower_holds_then_swarm_down(tmp_path: Path) -> None:
    mav, radio = _ports()
    out = tmp_path / "run"
    up = subprocess.Popen(
        [
            *CLI,
            *_swarm_up(mav, radio, out, duration=600, speed=5, timeout=120),
            "--set",
            "sensing.leader_timeout_s=5",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    try:
        _wait(
            lambda: (_status(out, "L12").get("mission_t") or 0) > 8.0, 60, "L12 flying the mission"
        )
        pids = json.loads((out / "swarm.pid").read_text())
        l12 = next(c["pid"] for c in pids["children"] if c["name"] == "L12.agent")
        os.kill(l12, signal.SIGKILL)
        _wait(lambda: _status(out, "F21").get("phase") == "HOLD", 40, "F21 holding")
        st = _status(out, "F21")
        assert "L12 silent" in st["reason"]
        assert _status(out, "F11").get("phase") == "FLOCKING"  # L11 is alive: F11 flies on
        down = run_cli("swarm", "down", str(out), "--timeout", "90", timeout=120)
        assert down.returncode == 0, down.stderr
        _, err = up.communicate(timeout=90)
    finally:
        if up.poll() is None:
            up.kill()
            up.communicate()
    assert up.returncode == 1, err  # one agent did not exit cleanly: the killed one
    assert not (out / "swarm.pid").exists()
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    silent = [e for e in events if e["event"] == "leader_silent"]
    assert [e["id"] for e in silent] == ["F21"] and "holding position" in silent[0]["detail"]
    landed = {e["id"] for e in events if e["event"] == "landed"}
    assert landed == {"L11", "F11", "F21"}
    assert all(e["detail"] == "stop requested" for e in events if e["event"] == "landing")
    exits = json.loads((out / "agents.json").read_text())["exit"]
    assert exits["L12"] == -signal.SIGKILL and exits["F21"] == 0
    # vehicle time ran ~5x the wall clock here
    assert _clock_rate(out / "log" / "F11.jsonl") == pytest.approx(5.0, rel=0.15)
    m = json.loads((out / "metrics.json").read_text())
    assert m["holding_uav_steps"] > 0 and m["field"]["log_coverage"]["L12"] < 0.9


def test_lost_vehicle_link_stops_the_agent(tmp_path: Path) -> None:
    """The vehicle dies in flight: the agent stops commanding and exits with status 3."""
    mav, radio = _ports()
    key = tmp_path / "key"
    key.write_text("cd" * 32)
    peers = tmp_path / "peers.json"
    peers.write_text(
        json.dumps(
            {u: f"127.0.0.1:{radio + k}" for k, u in enumerate(["L11", "L12", "F11", "F21"])}
        )
    )
    vehicle = subprocess.Popen(
        [*CLI, "vehicle-sim", "--id", "L11", "--port", str(mav), "--speed", "10"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
    )
    agent = subprocess.Popen(
        [
            *CLI,
            "agent",
            "--scenario",
            "prototype",
            "--id",
            "L11",
            "--mavlink",
            f"tcp:127.0.0.1:{mav}",
            "--radio",
            f"udp://127.0.0.1:{radio}",
            "--peers",
            str(peers),
            "--key-file",
            str(key),
            "--log",
            str(tmp_path / "L11.jsonl"),
            "--status",
            str(tmp_path / "L11.json"),
            "--connect-timeout",
            "20",
            "--link-timeout",
            "1",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    try:
        _wait(lambda: _status(tmp_path, "L11").get("phase") == "FLOCKING", 60, "L11 airborne")
        vehicle.kill()
        vehicle.wait(timeout=10)
        out, err = agent.communicate(timeout=30)
    finally:
        for p in (vehicle, agent):
            if p.poll() is None:
                p.kill()
                p.communicate()
    assert agent.returncode == 3, err
    assert "link_lost" in out
    st = _status(tmp_path, "L11")
    assert st["link"] == "lost" and st["reason"].startswith("vehicle link lost")
    assert any(e["event"] == "link_lost" for e in read_agent_log(tmp_path / "L11.jsonl").events)

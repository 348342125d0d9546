"""End to end on 127.0.0.1: ``swarm up prototype --vehicles sim``, vehicles sped up.

Each test starts four vehicle simulators (ArduPilot, PX4 or a mix) and four agents (real
processes, real MAVLink 2 over TCP or PX4's UDP offboard link, signed UDP datagrams between
the agents) and bounds every wait in count and time. The speed-up is 3x: every vehicle time-out
is divided by it in wall time (PX4's COM_OF_LOSS_T, 1 s, is 333 ms at 3x; a ping's 1 s time-out
likewise), and on a 2-core machine shared with other work, with the tests run under ``nice``,
agents stall for 200 ms and more: at 5x a PX4 root lost OFFBOARD four times in a mission and
left its path by 6 m (docs/field.md, "Speed-up"). The stress test, ``test_swarm_end.py``, is
the 10x case, on ArduPilot.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from simfc import scenario
from simfc.field.flightlog import read_agent_log
from simfc.field.frames import Reference, geodetic_to_enu
from simfc.field.vehicle_sim import home_of
from simfc.world import build_world

from .helpers import (
    clock_rate,
    events,
    flight,
    kill_tree,
    run_cli,
    spawn_cli,
    status,
    swarm_ports,
    swarm_up_args,
    swarm_wall_bound,
    track,
    wait_for,
)

pytestmark = pytest.mark.slow
SPEED = 3.0
IDS = ("L11", "L12", "F11", "F21")
MIXED = "ardupilot,ardupilot,px4,px4"


def _assert_no_prefix_positions(out: Path, f: dict[str, np.ndarray], families: list[str]) -> None:
    """No position from before the GNSS fix reached ``flight.parquet``: the ArduPilot
    vehicle-sims did send positions without a fix for their first 20 vehicle s (latitude and
    longitude 0, ~1.4e7 m from the reference) and the agents counted them (a PX4 one may have
    its fix, after 3 s, before the agent asks for positions), and every logged position is
    within 1 km of the UAV's home."""
    sc = scenario.load(str(out / "scenario.toml"))
    for k, uid in enumerate(IDS):
        log = read_agent_log(out / "log" / f"{uid}.jsonl")
        ref = Reference(*log.meta["ref"])
        if families[k] == "ardupilot":
            assert log.counters["prefix_positions"] > 0, uid  # there were some to leave out
        h = home_of(sc, k, ref)
        home = geodetic_to_enu(ref, h.lat_deg, h.lon_deg, h.alt_m)
        s = f["id"] == uid
        xyz = np.stack([f[c][s] for c in ("x", "y", "z")], axis=-1)
        assert len(xyz) > 0 and float(np.linalg.norm(xyz - home, axis=1).max()) < 1000.0, uid


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4", MIXED])
def test_swarm_up_prototype(tmp_path: Path, autopilot: str) -> None:
    out = tmp_path / "run"
    proc = run_cli(
        *swarm_up_args(swarm_ports(), out, 60, SPEED, 150, autopilot),
        timeout=swarm_wall_bound(150),
    )
    assert proc.returncode == 0, proc.stderr + "".join(
        p.read_text()[-2000:] for p in sorted((out / "proc").glob("*.log"))
    )
    sc = scenario.load(str(out / "scenario.toml"))
    world = build_world(sc)
    f = flight(out / "flight.parquet")
    assert set(f["id"].tolist()) == set(IDS)
    # each agent flew the autopilot it was given, the PX4 ones in OFFBOARD
    families = autopilot.split(",") * (4 if "," not in autopilot else 1)
    ev = events(out)
    for uid, family in zip(IDS, families, strict=True):
        assert status(out, uid)["autopilot"] == family, uid
        modes = [e["detail"] for e in ev if e["id"] == uid and e["event"] == "mode"]
        assert modes == (["OFFBOARD"] if family == "px4" else ["GUIDED"]), (uid, modes)
    # the root flew its trajectory (waypoints at 2 m/s: 100 m east, then north)
    grid = np.arange(5.0, 58.0, 0.5)
    root = track(f, "L11", grid)
    path = world.trajectory.sample(grid).pos
    err = np.hypot(*(root[:, :2] - path).T)
    assert float(np.sqrt(np.mean(err**2))) < 1.5 and float(err.max()) < 4.0
    assert root[-1, 1] > 10.0  # it turned the corner at x = 100 m
    # at its layer's altitude, but for the vertical resolution of a threat, which takes it at
    # most dz_max off its layer (the layer scheme: the root gives way vertically too)
    dz = np.abs(root[:, 2] - 20.0)
    # min(1.5 r1, (gap - 1.2 r1) / 2): r1 = 2 m, the prototype's layers 5 m apart
    assert world.params.dz_max == pytest.approx(min(1.5 * 2.0, (5.0 - 1.2 * 2.0) / 2))
    assert np.all(dz < world.params.dz_max + 0.3) and np.median(dz) < 0.1
    # every follower stayed within [r1, r2] of its leader after convergence
    r1, r2 = sc.flocking.r1_m, sc.flocking.r2_m
    for fol, lead in (("L12", "L11"), ("F11", "L11"), ("F21", "L12")):
        d = np.linalg.norm(track(f, fol, grid) - track(f, lead, grid), axis=1)
        assert np.all((d >= r1) & (d <= r2)), (fol, d.min(), d.max())
        assert np.all(
            np.abs(track(f, fol, grid)[:, 2] - world.z_ref[world.hierarchy.index(fol)]) < 1.0
        )
    # the agents' time is the vehicles': vehicle time ran faster than the wall clock, up to
    # the speed-up asked (a vehicle-sim that falls behind on a busy machine slows its clock)
    for uid in ("L11", "F21"):
        assert 0.5 * SPEED < clock_rate(out / "log" / f"{uid}.jsonl") <= 1.1 * SPEED
    _assert_no_prefix_positions(out, f, families)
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
    # nothing forged or replayed; a few datagrams older than max_age_s (2 wall s) on a busy
    # machine at most
    rx = m["network"]["datagrams"]
    assert set(rx) <= {"accepted", "own", "stale"}, rx
    assert rx.get("stale", 0) <= 0.05 * rx["accepted"], rx
    assert m["holding_uav_steps"] < 50  # no failsafe beyond the start's wait for a first status
    assert m == json.loads((out / "metrics.json").read_text())  # swarm up wrote the same


def test_killed_leader_its_follower_holds_then_swarm_down(tmp_path: Path) -> None:
    out = tmp_path / "run"
    up = spawn_cli(
        *swarm_up_args(swarm_ports(), out, duration=600, speed=SPEED, timeout=150),
        "--set",
        "sensing.leader_timeout_s=8",
        "--set",
        "election.enabled=false",  # the paper's protocol: no successor, the orphan holds
        "--agent-flag=--orphan-timeout=600",  # F21 holds until swarm down (no orphan landing)
    )
    try:
        wait_for(
            lambda: (status(out, "L12").get("mission_t") or 0) > 8.0, 90, "L12 flying the mission"
        )
        pids = json.loads((out / "swarm.pid").read_text())
        l12 = next(c["pid"] for c in pids["children"] if c["name"] == "L12.agent")
        os.kill(l12, signal.SIGKILL)
        wait_for(lambda: status(out, "F21").get("phase") == "HOLD", 60, "F21 holding")
        st = status(out, "F21")
        assert "L12 silent" in st["reason"]
        assert status(out, "F11").get("phase") == "FLOCKING"  # L11 is alive: F11 flies on
        # the killed agent's status says so (swarm up rewrote it)
        wait_for(lambda: status(out, "L12").get("phase") == "DEAD", 10, "L12 marked dead")
        dead = status(out, "L12")
        assert dead["exit"] == -signal.SIGKILL and dead["armed"] is None
        assert "killed by signal 9" in dead["reason"] and dead["heartbeat_age_s"] is None
        wide = {**os.environ, "COLUMNS": "300"}  # one table row per line
        table = run_cli("swarm", "status", str(out), env=wide, timeout=60)
        row = next(line for line in table.stdout.splitlines() if line.startswith("│ L12 "))
        cells = [c.strip() for c in row.split("│")]
        assert cells[3:6] == ["DEAD", "?", "?"], cells  # phase, mode, armed
        down = run_cli("swarm", "down", str(out), "--timeout", "90", timeout=120)
        assert down.returncode == 0, down.stderr
        _, err = up.communicate(timeout=swarm_wall_bound(0))
    finally:
        if up.poll() is None:
            kill_tree(up)
    assert up.returncode == 1, err  # one agent did not exit cleanly: the killed one
    assert not (out / "swarm.pid").exists()
    ev = events(out)
    silent = [e for e in ev if e["event"] == "leader_silent" and e["id"] == "F21"]
    assert len(silent) == 1 and "L12 silent" in silent[0]["detail"], silent
    assert "holding position" in silent[0]["detail"]
    # F11's leader, L11, lived: F11 never gave up on it (a stall of L11 may have made it
    # hold for a moment, then it heard L11 again)
    f11 = [e["event"] for e in ev if e["id"] == "F11"]
    assert f11.count("leader_silent") == f11.count("leader_back") and "orphan_land" not in f11
    landed = {e["id"] for e in ev if e["event"] == "landed"}
    assert landed == {"L11", "F11", "F21"}
    assert all(e["detail"] == "stop requested" for e in ev if e["event"] == "landing")
    exits = json.loads((out / "agents.json").read_text())["exit"]
    assert exits["L12"] == -signal.SIGKILL and exits["F21"] == 0
    assert 0.5 * SPEED < clock_rate(out / "log" / "F11.jsonl") <= 1.1 * SPEED
    m = json.loads((out / "metrics.json").read_text())
    assert m["holding_uav_steps"] > 0 and m["field"]["log_coverage"]["L12"] < 0.9


def test_killed_leader_its_follower_reelects_and_the_flock_reforms(tmp_path: Path) -> None:
    """Issue 12's field case: ``swarm kill L12`` mid-mission; F21, L12's only follower, takes
    over (docs/model.md, "The election protocol"), attaches to L11 and flies on; the flight
    log's metrics show the re-formation."""
    out = tmp_path / "run"
    duration = 120.0
    up = spawn_cli(
        *swarm_up_args(swarm_ports(), out, duration=duration, speed=SPEED, timeout=200),
        "--set",
        "sensing.leader_timeout_s=8",
    )
    try:
        wait_for(
            lambda: (status(out, "L12").get("mission_t") or 0) > 10.0, 90, "L12 flying the mission"
        )
        bad = run_cli("swarm", "kill", "L99", str(out), timeout=60)
        assert bad.returncode == 2 and "no UAV 'L99'" in bad.stderr
        kill = run_cli("swarm", "kill", "L12", str(out), timeout=60)
        assert kill.returncode == 0, kill.stderr
        wait_for(lambda: status(out, "F21").get("leader") == "L11", 60, "F21 following L11")
        wait_for(lambda: status(out, "F21").get("phase") == "FLOCKING", 60, "F21 flocking")
        _, err = up.communicate(timeout=swarm_wall_bound(200))
    finally:
        if up.poll() is None:
            kill_tree(up)
    assert up.returncode == 1, err  # one agent did not exit cleanly: the killed one
    ev = events(out)
    took = [e for e in ev if e["event"] == "election_takeover"]
    assert [(e["id"], e["detail"]) for e in took] == [("F21", "replaces L12; follows L11")]
    assert not [e for e in ev if e["event"] == "orphan_land"]
    back = [e for e in ev if e["event"] == "leader_back" and e["id"] == "F21"]
    assert back and back[-1]["detail"] == "new leader L11 heard" and back[-1]["t"] >= took[0]["t"]
    m = json.loads((out / "metrics.json").read_text())
    f = m["faults"]
    (lost,) = f["lost"]
    assert lost["uav"] == "L12"
    assert lost["detect_s"] is not None and 8.0 - 5.0 <= lost["detect_s"] <= 8.0 + 2.0
    assert lost["reform_s"] is not None and lost["reform_s"] >= lost["detect_s"]
    assert f["leaders"]["F21"] == "L11" and f["reelections"] == 1
    assert m["collisions"] == 0
    # after the re-formation F21 flew within [r1, r2] of its new leader, at its own altitude
    sc = scenario.load(str(out / "scenario.toml"))
    fl = flight(out / "flight.parquet")
    t_end = min(e["t"] for e in ev if e["event"] == "landing")  # the mission's end
    grid = np.arange(lost["t_s"] + lost["reform_s"] + 5.0, t_end - 1.0, 0.5)
    assert len(grid) > 20
    d = np.linalg.norm(track(fl, "F21", grid) - track(fl, "L11", grid), axis=1)
    assert np.all((d >= sc.flocking.r1_m) & (d <= sc.flocking.r2_m)), (d.min(), d.max())
    assert np.all(np.abs(track(fl, "F21", grid)[:, 2] - 15.0) < 1.0)
    # the ELECTs went out and were counted
    assert m["messages"]["elect"]["messages"] == sc.election.announce_repeats


def test_lost_vehicle_link_stops_the_agent(tmp_path: Path) -> None:
    """The vehicle dies in flight: the agent stops commanding and exits with status 3."""
    mav, radio, _ = swarm_ports()
    key = tmp_path / "key"
    key.write_text("cd" * 32)
    peers = tmp_path / "peers.json"
    peers.write_text(json.dumps({u: f"127.0.0.1:{radio + k}" for k, u in enumerate(IDS)}))
    vehicle = spawn_cli("vehicle-sim", "--id", "L11", "--port", str(mav), "--speed", "10")
    agent = spawn_cli(
        "agent",
        "--scenario", "prototype",
        "--id", "L11",
        "--mavlink", f"tcp:127.0.0.1:{mav}",
        "--radio", f"udp://127.0.0.1:{radio}",
        "--peers", str(peers),
        "--key-file", str(key),
        "--log", str(tmp_path / "L11.jsonl"),
        "--status", str(tmp_path / "L11.json"),
        "--connect-timeout", "20",
        "--link-timeout", "1",
    )  # fmt: skip
    try:
        wait_for(lambda: status(tmp_path, "L11").get("phase") == "FLOCKING", 90, "L11 airborne")
        kill_tree(vehicle)
        out, err = agent.communicate(timeout=30)
    finally:
        for p in (vehicle, agent):
            if p.poll() is None:
                kill_tree(p)
    assert agent.returncode == 3, err
    assert "link_lost" in out
    st = status(tmp_path, "L11")
    assert st["link"] == "lost" and st["reason"].startswith("vehicle link lost")
    assert any(e["event"] == "link_lost" for e in read_agent_log(tmp_path / "L11.jsonl").events)

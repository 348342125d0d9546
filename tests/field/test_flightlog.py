"""Flight logs: a flight's metrics are the simulator's metrics of the same motion."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from simfc import scenario
from simfc.field.flightlog import (
    FlightLogWriter,
    flight_metrics,
    merge,
    read_agent_log,
    read_flight,
    write_flight,
)
from simfc.simulation import simulate

MOTION_KEYS = ("NTAD", "NAAD", "D_L", "min_separation", "collisions", "duration", "n_uavs")


def _sim() -> Any:
    sc = scenario.load(
        "prototype",
        [
            "scenario.duration_s=40",
            "network.backend=ideal",
            "pingall.enabled=false",
            "metrics.record_interval_s=0.1",  # every control period: the log holds all of it
        ],
    )
    return sc, simulate(sc)


def _write_logs(
    sc: Any, result: Any, folder: Path, speed: float, offsets: dict[str, float]
) -> None:
    """Agent logs of the simulated motion, each on its own vehicle clock (boot offset, x speed
    faster than the wall clock)."""
    tr = result.trajectory
    for uid in dict.fromkeys(tr["id"].tolist()):
        w = FlightLogWriter(folder / f"{uid}.jsonl")
        w.write({"type": "meta", "id": uid, "scenario": scenario.dump_toml(sc), "ref": [0, 0, 0]})
        sel = tr["id"] == uid
        for k in np.flatnonzero(sel):
            t = float(tr["t"][k])
            rec = {
                "type": "sample",
                "t": t + offsets[uid],
                "wall": 1.7e9 + t / speed,
                "phase": "FLOCKING",
            }
            rec.update({c: float(tr[c][k]) for c in ("x", "y", "z", "vx", "vy", "vz")})
            w.write(rec)
        if uid == "L11":
            w.write(
                {
                    "type": "event",
                    "t": offsets[uid],
                    "wall": 1.7e9,
                    "event": "mission_start",
                    "detail": "",
                }
            )
        w.write(
            {
                "type": "counters",
                "sent": {"status": 10, "beacon": 5},
                "rx": {"accepted": 40, "stale": 1},
            }
        )
        w.close()


def test_metrics_of_a_flight_are_the_simulators(tmp_path: Path) -> None:
    sc, result = _sim()
    offsets = {"L11": 12.0, "L12": 30.5, "F11": 3.25, "F21": 100.0}  # different boot times
    _write_logs(sc, result, tmp_path, speed=10.0, offsets=offsets)
    flight = merge([read_agent_log(p) for p in sorted(tmp_path.glob("*.jsonl"))])
    got = flight_metrics(flight)
    want = result.metrics
    for key in MOTION_KEYS:
        assert got[key] == pytest.approx(want[key], rel=1e-6, abs=1e-9), key
    for g, w in zip(got["pairs"], want["pairs"], strict=True):
        assert (g["follower"], g["leader"]) == (w["follower"], w["leader"])
        for key in ("TAD", "AAD", "MAD", "EECR", "min_distance", "max_distance"):
            assert g[key] == pytest.approx(w[key], rel=1e-6, abs=1e-9), key
    # every key of a simulation's metrics.json is there
    assert set(want) <= set(got)
    assert got["control_messages"] == 4 * 15 and got["ACM"] == pytest.approx(60 / 40.0, rel=0.01)
    assert got["network"]["datagrams"] == {"accepted": 160, "stale": 4}
    assert got["holding_uav_steps"] == 0
    assert got["field"]["clock"]["F21"]["rate"] == pytest.approx(10.0, rel=1e-6)


def test_flight_parquet_round_trip(tmp_path: Path) -> None:
    sc, result = _sim()
    logs = tmp_path / "log"
    logs.mkdir()
    _write_logs(sc, result, logs, 1.0, {"L11": 0.0, "L12": 0.0, "F11": 0.0, "F21": 0.0})
    flight = read_flight(tmp_path)  # a run folder: merges log/*.jsonl
    path = write_flight(tmp_path / "flight.parquet", flight)
    again = read_flight(path)
    import pyarrow.parquet as pq

    assert pq.read_schema(path).names[:9] == ["t", "id", "x", "y", "z", "vx", "vy", "vz", "phase"]
    m1, m2 = flight_metrics(flight), flight_metrics(again)
    assert json.dumps(m1, sort_keys=True, default=str) == json.dumps(
        m2, sort_keys=True, default=str
    )


def test_a_torn_last_line_is_skipped(tmp_path: Path) -> None:
    p = tmp_path / "X.jsonl"
    p.write_text(
        '{"type":"meta","id":"X","scenario":""}\n{"type":"sample","t":1,"wall":1,"x":0,"y":0,"z":0,"vx":0,"vy":0,"vz":0}\n{"type":"sam'
    )
    log = read_agent_log(p)
    assert len(log.samples["t"]) == 1

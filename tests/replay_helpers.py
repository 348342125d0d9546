"""Test data for the replay: a field flight folder written by the agents' flight-log writer."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from simfc import scenario, simulate
from simfc.field.flightlog import FlightLogWriter


def write_flight_logs(folder: Path, duration_s: float = 20.0) -> tuple[Any, Any]:
    """A field flight folder (``log/ID.jsonl``) from a simulated flight of the prototype
    scenario, written by the agents' flight-log writer, samples every control period, one
    ``status_sent`` event per recorded status broadcast, each agent on its own clock."""
    sc = scenario.load(
        "prototype",
        [
            f"scenario.duration_s={duration_s}",
            "network.backend=ideal",
            "pingall.enabled=false",
            "metrics.record_interval_s=0.1",
        ],
    )
    result = simulate(sc)
    tr = result.trajectory
    sent = result.broadcasts
    assert sent is not None
    offsets = {uid: 3.0 * k for k, uid in enumerate(dict.fromkeys(tr["id"].tolist()))}
    for uid, off in offsets.items():
        w = FlightLogWriter(folder / "log" / f"{uid}.jsonl")
        w.write({"type": "meta", "id": uid, "scenario": scenario.dump_toml(sc), "ref": [0, 0, 0]})
        for k in np.flatnonzero(tr["id"] == uid):
            t = float(tr["t"][k])
            rec: dict[str, Any] = {"type": "sample", "t": t + off, "wall": 1.7e9 + t}
            rec.update({c: float(tr[c][k]) for c in ("x", "y", "z", "vx", "vy", "vz")})
            rec.update({"phase": "FLOCKING", "leader_age": 0.25})
            w.write(rec)
        for t in np.asarray(sent["t"])[np.asarray(sent["id"]) == uid].tolist():
            w.write({"type": "event", "t": t + off, "wall": 1.7e9 + t, "event": "status_sent"})
        if uid == "L11":
            w.write({"type": "event", "t": off, "wall": 1.7e9, "event": "mission_start"})
        w.write({"type": "counters", "sent": {"status": 1}, "rx": {"accepted": 1}})
        w.close()
    return sc, result

"""Flight logs: what each agent writes, the merged flight, and its metrics.

Each agent appends JSON lines to ``DIR/log/ID.jsonl``:

- ``{"type": "meta", ...}`` first: id, index, scenario (resolved TOML), reference point;
- ``{"type": "sample", "t", "wall", "x", "y", "z", "vx", "vy", "vz", "phase", "mode"}`` every
  control period: ``t`` the vehicle's clock (s, from ``time_boot_ms``), ``wall`` the agent's
  UNIX time, the position and velocity in the swarm's common east-north-up frame (m, m/s);
- ``{"type": "event", "t", "wall", "event", "detail"}``: link up, mode changes, arming, take-off,
  flocking, ``mission_start``, ``leader_silent`` / ``leader_back`` (the failsafe),
  ``status_sent`` (a leader's status broadcast, for the replay), ``landing``, ``link_lost``, ...;
- ``{"type": "counters", ...}`` now and then and last: messages sent per kind, datagrams
  accepted and dropped per cause, PingAll results, the exit status.

:func:`merge` puts every agent's samples on one clock, the root's vehicle clock with 0 at the
mission start: each agent's vehicle time is mapped through its own and the root's
(wall time -> vehicle time) least-squares lines, so vehicles whose clocks started at different
times (and run at a speed-up) line up. :func:`write_flight` stores the result as
``flight.parquet`` (columns ``t, id, x, y, z, vx, vy, vz, phase``; the scenario, reference,
events and counters in its metadata) and :func:`flight_metrics` gives the ``metrics.json`` of
a simulation from it: the samples resampled on the control period, fed to the simulator's
:class:`~simfc.recorder.Recorder` and :func:`~simfc.summary.summarize`.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from simfc import dynamics, environment, scenario
from simfc.controllers.base import FlockingParams
from simfc.errors import InputError
from simfc.field.reform import faults_block
from simfc.neighbors import NeighborList, pair_offsets
from simfc.recorder import Recorder
from simfc.results import atomic_file
from simfc.scenario import Scenario
from simfc.summary import summarize
from simfc.swarm import SwarmState
from simfc.world import build_world

FloatArray = NDArray[np.float64]
SAMPLE_KEYS = ("t", "wall", "x", "y", "z", "vx", "vy", "vz")
FLIGHT_COLUMNS = ("t", "id", "x", "y", "z", "vx", "vy", "vz", "phase", "leader_age")
FLUSH_S = 0.5


class FlightLogWriter:
    """Appends one agent's records as JSON lines, flushed at least every half second."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self._f = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(path, "a", encoding="utf-8")  # noqa: SIM115 (kept open for the flight)
        self._flushed = time.monotonic()

    def write(self, record: dict[str, Any]) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n")
        if time.monotonic() - self._flushed > FLUSH_S:
            self.flush()

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._flushed = time.monotonic()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def write_status(path: Path | None, status: dict[str, Any]) -> None:
    """Replace ``path`` with ``status`` as JSON, atomically (a reader never sees half a file)."""
    if path is None:
        return
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(status, allow_nan=False))


def read_status(path: Path) -> dict[str, Any] | None:
    """An agent's status file, or None if it is not (yet) readable."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


# --------------------------------------------------------------------------- reading


@dataclass
class AgentLog:
    """One agent's log, read back."""

    meta: dict[str, Any]
    samples: dict[str, FloatArray]
    phase: list[str]
    events: list[dict[str, Any]]
    counters: dict[str, Any]

    @property
    def uav_id(self) -> str:
        return str(self.meta["id"])


def read_agent_log(path: Path) -> AgentLog:
    """Read ``ID.jsonl`` (a torn last line, from a killed agent, is skipped)."""
    meta: dict[str, Any] = {}
    rows: list[list[float]] = []
    phase: list[str] = []
    events: list[dict[str, Any]] = []
    counters: dict[str, Any] = {}
    try:
        with open(path, encoding="utf-8") as fh:
            lines = list(fh)
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or " ".join(str(exc).split())
        raise InputError(str(path), f"cannot be read as an agent log ({reason})") from None
    for number, line in enumerate(lines, start=1):
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if not isinstance(rec, dict):
            continue  # not a record of an agent log
        kind = rec.get("type")
        if kind == "sample":
            age = rec.get("leader_age")
            try:
                values = [float(rec[k]) for k in SAMPLE_KEYS]
                values.append(math.nan if age is None else float(age))
            except (KeyError, TypeError, ValueError):
                raise InputError(
                    str(path),
                    f"line {number}: a sample needs numbers {', '.join(SAMPLE_KEYS)}",
                ) from None
            rows.append(values)
            phase.append(str(rec.get("phase", "")))
        elif kind == "event":
            if isinstance(rec.get("event"), str) and _is_number(rec.get("t")):
                events.append(rec)
        elif kind == "counters":
            counters = rec
        elif kind == "meta":
            meta = rec
    if not meta:
        raise InputError(str(path), "not a simfc agent log (no meta record)")
    if not isinstance(meta.get("id"), str) or not isinstance(meta.get("scenario"), str):
        raise InputError(str(path), "not a simfc agent log (no id or scenario in its meta record)")
    arr = np.asarray(rows, dtype=np.float64).reshape(-1, len(SAMPLE_KEYS) + 1)
    samples = {k: arr[:, c].copy() for c, k in enumerate((*SAMPLE_KEYS, "leader_age"))}
    return AgentLog(meta, samples, phase, events, counters)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


@dataclass
class Flight:
    """A merged flight: samples of every UAV on the common clock (s from the mission start)."""

    scenario: Scenario
    ref: list[float]
    columns: dict[str, Any]
    events: list[dict[str, Any]] = field(default_factory=list)
    counters: dict[str, dict[str, Any]] = field(default_factory=dict)
    clock: dict[str, dict[str, float]] = field(default_factory=dict)


def _fit(wall: FloatArray, t: FloatArray) -> tuple[float, float]:
    """``t ~ a + b wall`` by least squares (``b`` = the clock's speed-up)."""
    if len(t) < 2 or float(np.ptp(wall)) <= 0.0:
        return (float(t[0] - wall[0]) if len(t) else 0.0), 1.0
    w0 = float(wall.mean())
    b, a = np.polyfit(wall - w0, t, 1)
    return float(a - b * w0), float(b)


def merge(logs: list[AgentLog], sc: Scenario | None = None) -> Flight:
    """Put every agent's samples and events on the root's clock, 0 at the mission start."""
    if not logs:
        raise InputError("flight log", "no agent logs to merge")
    sc = sc or scenario.validate(_toml(logs[0].meta["scenario"]))
    h = build_world(sc).hierarchy
    by_id = {lg.uav_id: lg for lg in logs}
    with_samples = [lg for lg in logs if len(lg.samples["t"])]
    if not with_samples:
        raise InputError("flight log", "the agent logs have no samples")
    root_id = h.ids[h.root]
    clock_log = by_id.get(root_id)
    if clock_log is None or not len(clock_log.samples["t"]):
        clock_log = max(with_samples, key=lambda lg: len(lg.samples["t"]))
    epoch = min(float(lg.samples["wall"][0]) for lg in with_samples)
    a_c, b_c = _fit(clock_log.samples["wall"] - epoch, clock_log.samples["t"])
    fits = {lg.uav_id: _fit(lg.samples["wall"] - epoch, lg.samples["t"]) for lg in with_samples}

    def common(uid: str, t: FloatArray) -> FloatArray:
        a, b = fits[uid]
        return a_c + b_c * (t - a) / b

    starts = [
        e
        for e in (clock_log.events if clock_log.uav_id == root_id else [])
        if e["event"] == "mission_start"
    ]
    t_zero = (
        float(starts[0]["t"])
        if starts
        else max(float(common(lg.uav_id, lg.samples["t"][:1])[0]) for lg in with_samples)
    )
    parts: dict[str, list[Any]] = {k: [] for k in FLIGHT_COLUMNS}
    events: list[dict[str, Any]] = []
    for lg in with_samples:
        s = lg.samples
        parts["t"].append(common(lg.uav_id, s["t"]) - t_zero)
        parts["id"].extend([lg.uav_id] * len(s["t"]))
        for k in ("x", "y", "z", "vx", "vy", "vz", "leader_age"):
            parts[k].append(s[k])
        parts["phase"].extend(lg.phase)
        for e in lg.events:
            t_e = float(common(lg.uav_id, np.array([float(e["t"])]))[0]) - t_zero
            events.append({**e, "id": lg.uav_id, "t": t_e})
    columns: dict[str, Any] = {
        k: (
            np.concatenate(parts[k])
            if k not in ("id", "phase")
            else np.asarray(parts[k], dtype=object)
        )
        for k in FLIGHT_COLUMNS
    }
    events.sort(key=lambda e: e["t"])
    return Flight(
        scenario=sc,
        ref=list(logs[0].meta.get("ref", [])),
        columns=columns,
        events=events,
        counters={lg.uav_id: lg.counters for lg in logs},
        clock={uid: {"vehicle_t_at_epoch_s": a, "rate": b} for uid, (a, b) in fits.items()},
    )


def _toml(text: str) -> dict[str, Any]:
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError("flight log", f"its scenario is not valid TOML ({exc})") from None


def read_run(run_dir: Path) -> Flight:
    """Merge the agent logs of a ``simfc swarm up`` run folder."""
    paths = sorted((run_dir / "log").glob("*.jsonl"))
    if not paths:
        raise InputError(str(run_dir), "no agent logs (log/*.jsonl) in this folder")
    return merge([read_agent_log(p) for p in paths])


def write_flight(path: Path, flight: Flight) -> Path:
    """Write ``flight.parquet`` (scenario, reference, events, counters in its metadata)."""
    c = flight.columns
    arrays = {k: pa.array(c[k]) for k in FLIGHT_COLUMNS if k not in ("id", "phase")}
    arrays["id"] = pa.array(list(c["id"]), type=pa.string()).dictionary_encode()
    arrays["phase"] = pa.array(list(c["phase"]), type=pa.string()).dictionary_encode()
    table = pa.table({k: arrays[k] for k in FLIGHT_COLUMNS})
    meta = {
        b"simfc.scenario": scenario.dump_toml(flight.scenario).encode(),
        b"simfc.ref": json.dumps(flight.ref).encode(),
        b"simfc.events": json.dumps(flight.events, allow_nan=False).encode(),
        b"simfc.counters": json.dumps(flight.counters, allow_nan=False).encode(),
        b"simfc.clock": json.dumps(flight.clock).encode(),
    }
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
    with atomic_file(path) as tmp:
        pq.write_table(table, tmp)
    return path


def read_flight(path: Path) -> Flight:
    """Read a ``flight.parquet``, or merge the agent logs of a run folder.

    Raises:
        InputError: neither a flight file nor a run folder.
    """
    path = Path(path)
    if path.is_dir():
        if (path / "flight.parquet").is_file():
            return read_flight(path / "flight.parquet")
        return read_run(path)
    if path.suffix == ".jsonl":
        return merge([read_agent_log(p) for p in sorted(path.parent.glob("*.jsonl"))])
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(str(path), f"not a flight log ({exc})") from None
    md = table.schema.metadata or {}
    if b"simfc.scenario" not in md:
        raise InputError(str(path), "not a simfc flight log (no scenario in its metadata)")
    cols = {k: table.column(k).to_numpy(zero_copy_only=False) for k in FLIGHT_COLUMNS}
    cols["id"] = np.asarray([str(x) for x in table.column("id").to_pylist()], dtype=object)
    cols["phase"] = np.asarray([str(x) for x in table.column("phase").to_pylist()], dtype=object)
    return Flight(
        scenario=scenario.validate(_toml(md[b"simfc.scenario"].decode())),
        ref=json.loads(md[b"simfc.ref"]),
        columns=cols,
        events=json.loads(md[b"simfc.events"]),
        counters=json.loads(md[b"simfc.counters"]),
        clock=json.loads(md.get(b"simfc.clock", b"{}")),
    )


# --------------------------------------------------------------------------- metrics


def mission_window(flight: Flight) -> tuple[float, float]:
    """``(start, end)`` of the mission on the common clock: from 0 to the first landing (or,
    without one, the last sample)."""
    t = np.asarray(flight.columns["t"], dtype=np.float64)
    landings = [e["t"] for e in flight.events if e["event"] == "landing" and e["t"] > 0]
    end = min(landings) if landings else float(t.max())
    return 0.0, end


def resample(flight: Flight, grid: FloatArray) -> tuple[FloatArray, FloatArray, dict[str, float]]:
    """Positions and velocities ``(K, n, 3)`` of every UAV on ``grid`` (linear; held beyond an
    agent's first and last sample), and the fraction of the grid each UAV's log covers."""
    h = build_world(flight.scenario).hierarchy
    c = flight.columns
    ids = np.asarray(c["id"], dtype=object)
    t = np.asarray(c["t"], dtype=np.float64)
    pos = np.zeros((len(grid), h.n, 3))
    vel = np.zeros((len(grid), h.n, 3))
    coverage: dict[str, float] = {}
    for k, uid in enumerate(h.ids):
        sel = ids == uid
        if not np.any(sel):
            coverage[uid] = 0.0
            continue
        order = np.argsort(t[sel], kind="stable")
        tk = t[sel][order]
        for d, name in enumerate(("x", "y", "z")):
            pos[:, k, d] = np.interp(grid, tk, np.asarray(c[name], dtype=np.float64)[sel][order])
        for d, name in enumerate(("vx", "vy", "vz")):
            vel[:, k, d] = np.interp(grid, tk, np.asarray(c[name], dtype=np.float64)[sel][order])
        inside = (grid >= tk[0]) & (grid <= tk[-1])
        coverage[uid] = float(inside.mean()) if len(grid) else 0.0
    return pos, vel, coverage


def flight_metrics(flight: Flight) -> dict[str, Any]:
    """The ``metrics.json`` of a flight: the simulator's keys (pairs, NTAD, NAAD, D_L,
    min_separation, collisions, ...) from the samples on the control period, then the network
    totals (ACM, NLP, messages per kind, drops per cause) from the agents' counters."""
    sc = flight.scenario
    world = build_world(sc)
    h, p, T0 = world.hierarchy, world.params, world.T0
    start, end = mission_window(flight)
    steps = max(1, math.floor((end - start) / T0 + 1e-9))
    grid = np.asarray(start + T0 * np.arange(steps + 1), dtype=np.float64)
    pos, vel, coverage = resample(flight, grid)
    world = replace(world, steps=steps, duration_s=steps * T0)
    rec = Recorder([h], p.r1, p.r2, T0, sc.metrics)
    cutoff = max(2.0 * p.r1, 1.5 * _neighbor_radius(sc, p))
    nl = NeighborList.build(pos[0], pos[0, h.root], cutoff, max(2.0 * p.r1, 0.25 * cutoff))
    wind = np.broadcast_to(environment.mean_wind(sc.wind), (h.n, 2))
    energy = np.zeros(h.n)
    distance = np.zeros(h.n)
    state = SwarmState(0.0, pos[0], vel[0], np.zeros(h.n), energy, distance)
    for k in range(steps + 1):
        if k:
            step = pos[k] - pos[k - 1]
            distance = distance + np.sqrt(np.einsum("ij,ij->i", step, step))
            energy = energy + dynamics.energy_step(sc.vehicle, vel[k], wind, T0)
            nl = nl.update(pos[k], pos[k, h.root])
        state = SwarmState(k * T0, pos[k], vel[k], np.zeros(h.n), energy, distance)
        _, d = pair_offsets(state.pos, nl.i, nl.j)
        near = d < nl.cutoff  # the pairs the simulator's recorder sees
        rec.observe(k, state, nl.i[near], nl.j[near], d[near])
    out = summarize(world, state, rec.replica(0), nl)
    out.update(network_totals(flight, grid))
    out["field"] = {
        "mission_window_s": [start, end],
        "log_coverage": coverage,
        "clock": flight.clock,
        "events": _event_counts(flight),
    }
    block = faults_block(flight, h, grid, pos, p.r2)
    if block is not None:
        out["faults"] = block
    return out


def _neighbor_radius(sc: Scenario, p: FlockingParams) -> float:
    from simfc import controllers

    return controllers.spec(sc.flocking.controller).neighbor_radius(p)


def _event_counts(flight: Flight) -> dict[str, int]:
    counts: dict[str, int] = {}
    for e in flight.events:
        counts[e["event"]] = counts.get(e["event"], 0) + 1
    return counts


def _phase_on_grid(flight: Flight, grid: FloatArray) -> dict[str, NDArray[np.object_]]:
    """Each UAV's phase at the grid times (its last sample at or before each)."""
    c = flight.columns
    ids = np.asarray(c["id"], dtype=object)
    t = np.asarray(c["t"], dtype=np.float64)
    phase = np.asarray(c["phase"], dtype=object)
    out: dict[str, NDArray[np.object_]] = {}
    for uid in dict.fromkeys(ids.tolist()):
        sel = np.flatnonzero(ids == uid)
        order = sel[np.argsort(t[sel], kind="stable")]
        k = np.clip(np.searchsorted(t[order], grid, side="right") - 1, 0, len(order) - 1)
        out[str(uid)] = phase[order][k]
    return out


def network_totals(flight: Flight, grid: FloatArray) -> dict[str, Any]:
    """The simulator's network keys from the agents' counters and logs: ACM, control messages,
    messages per kind, status broadcasts, leader state changes, leader age, holding UAV-steps,
    PingAll (NLP), and the datagram counts per cause under ``network``."""
    duration_s = float(grid[-1] - grid[0]) if len(grid) > 1 else 0.0
    sent: dict[str, int] = {}
    received: dict[str, int] = {}
    drops: dict[str, int] = {}
    totals = {"status_broadcasts": 0, "leader_state_changes": 0, "datagrams_sent": 0}
    ping = {"sent": 0, "ok": 0, "rtt_sum": 0.0, "p95": 0.0}
    for ctr in flight.counters.values():
        for table, src in ((sent, "sent"), (received, "received"), (drops, "rx")):
            for k, val in (ctr.get(src) or {}).items():
                table[k] = table.get(k, 0) + int(val)
        for k in totals:
            totals[k] += int(ctr.get(k, 0))
        pg = ctr.get("ping") or {}
        ping["sent"] += int(pg.get("pings_sent", 0))
        ping["ok"] += int(pg.get("pings_ok", 0))
        if pg.get("ping_rtt_mean_s") is not None:
            ping["rtt_sum"] += float(pg["ping_rtt_mean_s"]) * int(pg.get("pings_ok", 0))
        ping["p95"] = max(ping["p95"], float(pg.get("ping_rtt_p95_s") or 0.0))
    control = sum(sent.get(k, 0) for k in ("status", "location", "beacon", "elect"))
    lost = ping["sent"] - ping["ok"]
    c = flight.columns
    t = np.asarray(c["t"], dtype=np.float64)
    inside = (t >= grid[0]) & (t <= grid[-1]) if len(grid) else np.zeros(len(t), dtype=bool)
    ages = np.asarray(c["leader_age"], dtype=np.float64)[inside]
    ages = ages[np.isfinite(ages)]
    phases = _phase_on_grid(flight, grid)
    out: dict[str, Any] = {
        "ACM": control / duration_s if duration_s > 0 else 0.0,
        "control_messages": control,
        "messages": {
            k: {"messages": sent.get(k, 0), "receptions_delivered": received.get(k, 0)}
            for k in sorted(set(sent) | set(received))
        },
        "network": {
            "backend": "field-udp",
            "datagrams_sent": totals["datagrams_sent"],
            "datagrams": dict(sorted(drops.items())),
        },
        "routing_overhead_packets": 0,
        "status_broadcasts": totals["status_broadcasts"],
        "leader_state_changes": totals["leader_state_changes"],
        "leader_age_mean_s": float(ages.mean()) if len(ages) else None,
        "leader_age_max_s": float(ages.max()) if len(ages) else None,
        "holding_uav_steps": int(sum(int(np.sum(p == "HOLD")) for p in phases.values())),
        "beacon_slowed_uav_steps": 0,  # an agent measures no busy ratio (docs/model.md)
    }
    if flight.scenario.pingall.enabled:
        out.update(
            {
                "NLP": int(lost),
                "pings_sent": int(ping["sent"]),
                "pings_ok": int(ping["ok"]),
                "ping_loss_ratio": lost / ping["sent"] if ping["sent"] else 0.0,
                "ping_rtt_mean_s": ping["rtt_sum"] / ping["ok"] if ping["ok"] else None,
                "ping_rtt_p95_s": ping["p95"] if ping["ok"] else None,  # the largest agent's
            }
        )
    return out

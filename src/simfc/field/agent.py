"""``simfc agent``: one UAV's process, the simulator's control period on a real vehicle.

One asyncio loop; nothing polls. The vehicle's GLOBAL_POSITION_INT stream (requested at the
control period) is the clock: each message carries ``time_boot_ms``, and whenever a control
period T0 of *vehicle* time has passed the agent runs one period of :class:`AgentCore`
(knowledge from the messages received since the last one, the controller, Algorithm 2) and
sends the velocity setpoint (every position message, so at least 10 Hz of vehicle time) and
the messages that are due; of a burst of positions read at once (after a stall) only the
newest is taken, so a busy agent runs fewer periods instead of falling behind its vehicle.
A simulator running faster than real time therefore runs the agent faster too. Wall time is
used only where the network is concerned: the radio's time stamps (UNIX time, like MAVLink 2
signing's), the link watchdog, and set-up time-outs. A received message's send time on the
vehicle clock is its arrival time less its network delay (wall clock) times the vehicle
clock's measured rate.

Life of an agent: connect (tcp/udp/serial) and wait for a heartbeat (its ``autopilot`` field
says ArduPilot or PX4, unless ``--autopilot`` does); request telemetry; check the autopilot's
speed caps (:mod:`simfc.field.limits`); take off the autopilot's way
(:mod:`simfc.field.launch`: GUIDED, arm, MAV_CMD_NAV_TAKEOFF; or OFFBOARD after streaming set-
points, arm, climb by set-points); fly. Positions without a valid fix (latitude and longitude
0, or GPS_RAW_INT without a 3-D fix) advance the clock only: they are neither flown on nor
logged. Every UAV greets every other with a BEACON each second until the mission starts; the
root starts its trajectory once every UAV has reported itself airborne (or after
``start_timeout_s``) and the mission flag spreads with every message. The mission lasts
``duration_s`` of vehicle time, then (or on SIGINT/SIGTERM) the agent lands (LAND) or, as
asked, hands over in LOITER or just stops commanding. Failsafes: a follower whose leader has
been silent for ``sensing.leader_timeout_s`` holds its position (velocity setpoints toward the
point where the silence was noticed; ``HOLD`` in its status, ``leader_silent`` in its log)
until the leader is heard again, and lands when :func:`simfc.field.failsafe.orphan_action`
says so (``--orphan-timeout``, no successor); ``--duration`` bounds every agent, also one that
never hears the mission start (from its flocking start plus ``--start-timeout``); if the
vehicle link is lost, the agent stops and exits with status 3.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import signal
import time
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from simfc import scenario as scenario_mod
from simfc.controllers.simfc import predict_leader
from simfc.errors import InputError
from simfc.field import agent_status, failsafe, launch
from simfc.field import autopilot as autopilots
from simfc.field import vehicle as v
from simfc.field.core import AgentCore, Outgoing, Received
from simfc.field.failsafe import ORPHAN_TIMEOUT_S, OrphanPolicy
from simfc.field.flightlog import FlightLogWriter, write_status
from simfc.field.frames import Reference, geodetic_to_enu, ned_to_enu
from simfc.field.limits import LimitCheck
from simfc.field.radio import (
    Address,
    Datagram,
    ModelRss,
    Radio,
    RadioSpec,
    StationDumpRss,
    rss_interface,
)
from simfc.field.wire import BROADCAST, Message, Phase, Verifier, encode
from simfc.network.base import MsgKind
from simfc.rng import stream
from simfc.scenario import Scenario

EXIT_OK = 0
EXIT_INPUT = 2
EXIT_LINK_LOST = 3
EXIT_SETUP_FAILED = 4
STATUS_EVERY_S = 0.25
COUNTERS_EVERY_S = 5.0


@dataclass(frozen=True)
class AgentConfig:
    """Everything one agent needs (validated before any I/O)."""

    scenario: Scenario
    index: int
    mavlink: str
    radio: RadioSpec
    peers: dict[int, Address] | None
    key: bytes
    ref: Reference
    log_path: Path | None = None
    status_path: Path | None = None
    duration_s: float | None = None
    connect_timeout_s: float = 10.0
    link_timeout_s: float = 5.0
    arm_timeout_s: float = 120.0
    start_timeout_s: float = 60.0
    land_timeout_s: float = 120.0
    on_stop: str = "land"
    rss: str = "auto"
    max_age_s: float = 2.0
    autopilot: str = "auto"  # auto (from the heartbeat), ardupilot or px4
    orphan_timeout_s: float = ORPHAN_TIMEOUT_S
    set_vehicle_limits: bool = False


class ClockRate:
    """Vehicle seconds per wall second, from (wall, vehicle) pairs over the last 20 s."""

    def __init__(self) -> None:
        self.points: deque[tuple[float, float]] = deque()
        self.rate = 1.0

    def add(self, mono: float, t: float) -> None:
        if self.points and mono - self.points[-1][0] < 0.25:
            return
        self.points.append((mono, t))
        while len(self.points) > 2 and mono - self.points[0][0] > 20.0:
            self.points.popleft()
        (m0, t0), (m1, t1) = self.points[0], self.points[-1]
        if m1 - m0 >= 0.5 and t1 > t0:
            self.rate = min(1000.0, max(0.01, (t1 - t0) / (m1 - m0)))


class Agent:
    """The runtime around an :class:`AgentCore` (see the module docstring)."""

    def __init__(self, cfg: AgentConfig) -> None:
        self.cfg = cfg
        sc = cfg.scenario
        self.sc = sc
        self.core = AgentCore(sc, cfg.index)
        self.i = cfg.index
        self.h = self.core.h
        self.uav_id = self.h.ids[self.i]
        self.T0 = sc.timing.T0_s
        self.log = FlightLogWriter(cfg.log_path)
        self.verifier = Verifier(cfg.key, self.h.n, own=self.i, max_age_s=cfg.max_age_s)
        self.link: v.VehicleLink | None = None
        self.radio: Radio | None = None
        self.rss: ModelRss | StationDumpRss = ModelRss(
            sc.sensing.rss, stream(sc.scenario.seed, "rss", replica=self.i + 1)
        )
        self.phase = Phase.SETUP
        self.reason = "connecting"
        self.stop = asyncio.Event()
        self.done = asyncio.Event()
        self.seq = 0
        self.t = math.nan  # vehicle time of the last position (s)
        self.mono_at_t = 0.0
        self.clock = ClockRate()
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.lpn: tuple[float, np.ndarray] | None = None
        self.fix = asyncio.Event()  # a position with a valid fix arrived
        self.telemetry = asyncio.Event()  # any GLOBAL_POSITION_INT arrived
        self.prefix_positions = 0  # GLOBAL_POSITION_INT without a valid fix (not used)
        self._gpi: Any = None  # the newest GLOBAL_POSITION_INT not yet taken
        self.coalesced = 0  # positions superseded by a newer one before they were taken
        self.setup_cmd: np.ndarray | None = None  # PX4 set-points before flocking (ENU m/s)
        self.climbing = False  # PX4 take-off: setup_cmd climbs toward the layer's altitude
        self.offboard_reentries = 0
        self.hold_since: float | None = None
        self.limit_checks: list[LimitCheck] = []
        self.limits_saved: dict[str, float] = {}
        self.orphan = OrphanPolicy(cfg.orphan_timeout_s, start_timeout_s=cfg.start_timeout_s)
        self.next_tick = -math.inf
        self.cmd = np.zeros(3)
        self.hold: np.ndarray | None = None
        self.t_flocking: float | None = None
        self.t_mission: float | None = None
        self.next_hello = -math.inf
        self.hello = 0
        self.pending: list[Datagram] = []
        self.peer_phase: dict[int, Phase] = {}
        self.ignored = 0
        self.received: Counter[str] = Counter()
        self.setpoints = 0
        self.exit_code = EXIT_OK
        self._status_at = -math.inf
        self._counters_at = time.monotonic()
        self.d_leader: float | None = None
        self.leader_age: float | None = None
        self.rel_alt = 0.0
        self.finished = False
        self.ping_final: dict[str, Any] | None = None
        self._tasks: list[asyncio.Task[None]] = []

    # ------------------------------------------------------------------ records

    def event(self, name: str, detail: str = "") -> None:
        t = None if math.isnan(self.t) else self.t
        self.log.write(
            {
                "type": "event",
                "t": t if t is not None else 0.0,
                "wall": time.time(),
                "event": name,
                "detail": detail,
            }
        )
        self.log.flush()
        print(f"[{self.uav_id}] {name}" + (f": {detail}" if detail else ""), flush=True)

    def _write_status(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._status_at >= STATUS_EVERY_S:
            self._status_at = now
            write_status(self.cfg.status_path, agent_status.status(self))
        if now - self._counters_at >= COUNTERS_EVERY_S:
            self._counters_at = now
            self.log.write(agent_status.counters(self))

    # ------------------------------------------------------------------ radio

    def _on_datagram(self, d: Datagram) -> None:
        m = d.msg
        self.peer_phase[m.sender] = m.phase
        if (
            m.mission
            and self.t_mission is None
            and not self.core.is_root
            and not math.isnan(self.t)
        ):
            self.t_mission = self.t
            self.event("mission_start", f"heard from {self.h.ids[m.sender]}")
        if (
            m.sender == self.core.leader
            and m.phase == Phase.LANDING
            and self.phase in (Phase.FLOCKING, Phase.HOLD)
        ):
            self.reason = "leader landing"
            self.done.set()
        self.pending.append(d)

    def _inbox(self) -> list[Received]:
        """The datagrams since the last period, as the core's Received (times on our clock)."""
        out: list[Received] = []
        pending, self.pending = self.pending, []
        rate = self.clock.rate
        for d in pending:
            m = d.msg
            if not self.core.intended(m.kind, m.sender, m.dst if m.dst != BROADCAST else -1):
                self.ignored += 1
                continue
            self.received[m.kind.name.lower()] += 1
            t_arrive = min(self.t, self.t + (d.mono - self.mono_at_t) * rate)
            t_sent = t_arrive - max(0.0, (d.unix_us - m.stamp_us) / 1e6) * rate
            rss = math.nan
            if m.kind in (MsgKind.STATUS, MsgKind.LOCATION, MsgKind.BEACON):
                there = np.asarray(m.pos) + np.asarray(m.vel) * (t_arrive - t_sent)
                band = int(self.core.topo.link_band(np.array([m.sender]), np.array([self.i]))[0])
                rss = self.rss.sample(band, float(np.linalg.norm(self.pos - there)), d.addr)
            out.append(
                Received(m.kind, m.sender, m.pos, m.vel, m.omega, t_sent, t_arrive, rss, m.ref)
            )
        return out

    def _send(self, out: Outgoing, recipients: list[int] | None = None) -> None:
        if self.radio is None:
            return
        self.seq += 1
        msg = Message(
            kind=out.kind,
            sender=self.i,
            dst=out.dst if out.dst >= 0 else BROADCAST,
            seq=self.seq,
            stamp_us=int(time.time() * 1e6),
            phase=self.phase,
            mission=self.t_mission is not None,
            pos=(float(self.pos[0]), float(self.pos[1]), float(self.pos[2])),
            vel=(float(self.vel[0]), float(self.vel[1]), float(self.vel[2])),
            omega=self.core.omega,
            ref=out.ref,
        )
        if recipients is None:
            recipients = self.core.recipients(out) if out.dst < 0 else [out.dst]
        self.radio.send(encode(msg, self.cfg.key), recipients)

    # ------------------------------------------------------------------ telemetry and the period

    def _on_lpn(self, m: Any) -> None:
        self.lpn = (m.time_boot_ms / 1000.0, ned_to_enu(np.array([m.vx, m.vy, m.vz])))

    def has_fix(self, m: Any) -> bool:
        """A GLOBAL_POSITION_INT is a position only with a fix: not at latitude and longitude 0
        (what ArduPilot sends before its EKF has an origin), and with a 3-D fix in the last
        GPS_RAW_INT if the vehicle sends those."""
        fix_type = self.link.fix_type if self.link is not None else -1
        return not (m.lat == 0 and m.lon == 0) and (fix_type < 0 or fix_type >= 3)

    def _on_gpi(self, m: Any) -> None:
        """Keep the newest GLOBAL_POSITION_INT; it is taken once the messages read with it have
        been dispatched (:meth:`_take_gpi`). After a stall (a busy machine) one read brings a
        burst of positions: running a control period for each made the agent fall further
        behind its vehicle (replies to its requests queued behind ever more positions, its
        datagrams read stale); it now runs one, on the newest position."""
        if self._gpi is None:
            asyncio.get_running_loop().call_soon(self._take_gpi)
        else:
            self.coalesced += 1
        self._gpi = m

    def _take_gpi(self) -> None:
        m, self._gpi = self._gpi, None
        if m is None:
            return
        t = m.time_boot_ms / 1000.0
        if not math.isnan(self.t) and t < self.t - 1.0 and self.link is not None:
            self.link.lose("the vehicle clock went backwards (autopilot rebooted?)")
            return
        self.t, self.mono_at_t = t, time.monotonic()
        self.clock.add(self.mono_at_t, t)
        self.rel_alt = m.relative_alt / 1000.0
        self.telemetry.set()
        if not self.has_fix(m):
            self.prefix_positions += 1  # the clock only: no position, no sample, no period
            if self.fix.is_set() and self.prefix_positions == 1:
                self.event("fix_lost", "positions without a fix are not flown on")
            return
        self.pos = geodetic_to_enu(self.cfg.ref, m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0)
        if self.lpn is not None and abs(self.lpn[0] - t) <= self.T0:
            self.vel = self.lpn[1]
        else:
            self.vel = ned_to_enu(np.array([m.vx, m.vy, m.vz]) / 100.0)
        self.fix.set()
        if t + 1e-6 >= self.next_tick:
            self.next_tick = max(self.next_tick + self.T0, t + 0.5 * self.T0)
            self._tick(t)
        elif self.phase in (Phase.FLOCKING, Phase.HOLD) and self.link is not None:
            c = self.cmd  # keep the setpoint stream at >= 10 Hz between control periods
            self.link.send_velocity((float(c[0]), float(c[1]), float(c[2])))
            self.setpoints += 1
        if self.phase == Phase.SETUP and self.setup_cmd is not None and self.link is not None:
            if self.climbing:  # PX4 take-off: the altitude hold's climb, in OFFBOARD
                self.setup_cmd[2] = self.core.vertical(float(self.pos[2]))
            c = self.setup_cmd
            self.link.send_velocity((float(c[0]), float(c[1]), float(c[2])))
            self.setpoints += 1

    def _tick(self, t: float) -> None:
        core = self.core
        core.absorb(t, self.pos, self._inbox())
        obs = core.observe(t, self.pos, self.vel)
        for name, detail in core.election_events:  # re-election (simfc.election)
            self.event(name, detail)
        core.election_events.clear()
        self._leader_info(t, obs)
        flying = self.phase in (Phase.FLOCKING, Phase.HOLD)
        if flying:
            failsafe.leader_watch(self, t, bool(obs.has_leader[0]))
            self._mission_gate(t)
            if self.phase == Phase.HOLD:
                assert self.hold is not None
                cmd = np.zeros(3)
                cmd[:2] = self.sc.flocking.root_gain_per_s * (self.hold[:2] - self.pos[:2])
                cmd[:2] *= min(1.0, core.params.v_max / max(float(np.hypot(*cmd[:2])), 1e-9))
            else:
                t_path = None if self.t_mission is None else t - self.t_mission
                cmd = core.command(obs, t_path, self.pos).astype(np.float64)
            core.update_omega(cmd)
            cmd[2] = core.vertical(float(self.pos[2]), float(cmd[2]))
            self.cmd = cmd
            if self.link is not None:
                self.link.send_velocity((float(cmd[0]), float(cmd[1]), float(cmd[2])))
                self.setpoints += 1
            end = self.mission_end()
            if end is not None and t >= end and not self.done.is_set():
                self.reason = "mission time over"
                self.done.set()
        speed = float(np.hypot(self.vel[0], self.vel[1]))
        due = core.due(t, speed, flying, self.pos, self.vel)
        if any(out.kind == MsgKind.STATUS for out in due):  # for the replay (docs/viewer.md)
            self.log.write({"type": "event", "t": t, "wall": time.time(), "event": "status_sent"})
        for out in due:
            self._send(out)
        if self.t_mission is None and t >= self.next_hello:
            self.next_hello = t + max(self.sc.protocol.beacon_s, 1.0)
            self.hello += 1
            self._send(Outgoing(MsgKind.BEACON), [k for k in range(self.h.n) if k != self.i])
        self.log.write(
            {
                "type": "sample",
                "t": t,
                "wall": time.time(),
                "x": float(self.pos[0]),
                "y": float(self.pos[1]),
                "z": float(self.pos[2]),
                "vx": float(self.vel[0]),
                "vy": float(self.vel[1]),
                "vz": float(self.vel[2]),
                "phase": self.phase.name,
                "mode": self.link.mode_name() if self.link else "-",
                "leader_age": self.leader_age,
            }
        )
        self._write_status()

    def mission_end(self) -> float | None:
        """Vehicle time at which this agent ends its flight: ``--duration`` after the mission
        start, or, if it never heard the mission start, after its own flocking start plus
        ``--start-timeout`` (so that every agent is bounded)."""
        if self.cfg.duration_s is None:
            return None
        if self.t_mission is not None:
            return self.t_mission + self.cfg.duration_s
        if self.t_flocking is not None:
            return self.t_flocking + self.cfg.start_timeout_s + self.cfg.duration_s
        return None

    def _leader_info(self, t: float, obs: Any) -> None:
        if self.core.is_root or not self.core.heard_leader:
            self.leader_age = self.d_leader = None
            return
        self.leader_age = float(t - self.core.kn.leader_stamp[self.i])
        q_l, _ = predict_leader(obs)
        self.d_leader = float(np.linalg.norm(self.pos - q_l[0])) if obs.has_leader[0] else None

    def _mission_gate(self, t: float) -> None:
        if not self.core.is_root or self.t_mission is not None or self.t_flocking is None:
            return
        others = [k for k in range(self.h.n) if k != self.i]
        airborne = [k for k in others if self.peer_phase.get(k) in (Phase.FLOCKING, Phase.HOLD)]
        timed_out = t - self.t_flocking >= self.cfg.start_timeout_s
        if len(airborne) == len(others) or timed_out:
            self.t_mission = t
            missing = [self.h.ids[k] for k in others if k not in airborne]
            self.event(
                "mission_start",
                "every UAV airborne"
                if not missing
                else f"start time-out; not airborne: {', '.join(missing)}",
            )
            self.reason = "flying the trajectory"

    # ------------------------------------------------------------------ life

    def _request_stop(self) -> None:
        if not self.stop.is_set():
            self.reason = "stop requested"
            self.stop.set()

    async def _refresh_rss(self, src: StationDumpRss) -> None:
        while True:
            await src.refresh()
            await asyncio.sleep(1.0)

    async def _wait_any(self, *events: asyncio.Event) -> None:
        assert self.link is not None
        tasks: list[asyncio.Future[Any]] = [asyncio.ensure_future(e.wait()) for e in events]
        try:
            await asyncio.wait([*tasks, self.link.lost], return_when="FIRST_COMPLETED")
        finally:
            for task in tasks:
                task.cancel()
        if self.link.lost.done():
            raise v.LinkLostError(self.link.lost.result())

    async def run(self) -> int:
        """Fly; the exit status (0, 3 link lost, 4 set-up failed).

        Raises:
            InputError: the vehicle or the radio cannot be reached (exit status 2).
        """
        cfg = self.cfg
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self._request_stop)
        self.log.write(
            {
                "type": "meta",
                "id": self.uav_id,
                "index": self.i,
                "scenario": scenario_mod.dump_toml(self.sc),
                "ref": [cfg.ref.lat_deg, cfg.ref.lon_deg, cfg.ref.alt_m],
                "mavlink": cfg.mavlink,
                "wall": time.time(),
            }
        )
        self._write_status(force=True)
        try:
            self.link = await v.VehicleLink.connect(
                cfg.mavlink, cfg.connect_timeout_s, cfg.link_timeout_s
            )
            self.radio = await Radio.open(cfg.radio, self.verifier, cfg.peers, self._on_datagram)
            iface = rss_interface(cfg.rss, cfg.radio)
            if iface is not None:
                self.rss = StationDumpRss(iface)
                self._tasks.append(loop.create_task(self._refresh_rss(self.rss)))
            try:
                self.exit_code = await self._fly()
            except v.LinkLostError as exc:
                self.exit_code = EXIT_LINK_LOST
                self.reason = f"vehicle link lost: {exc}"
                self.event("link_lost", str(exc))
            except v.SetupError as exc:
                self.exit_code = EXIT_SETUP_FAILED
                self.reason = f"set-up failed: {exc}"
                self.event("setup_failed", str(exc))
            except InputError as exc:
                self.exit_code = EXIT_INPUT
                self.reason = f"refused: {exc}"
                self.event("refused", str(exc))
                raise
            return self.exit_code
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            for task in self._tasks:
                task.cancel()
            self.finished = True
            self.log.write(agent_status.counters(self))
            self._write_status(force=True)
            self.log.close()
            if self.radio is not None:
                self.radio.close()
            if self.link is not None:
                await self.link.close()

    def _autopilot_check(self) -> None:
        """``--autopilot`` against the heartbeat's autopilot field."""
        link = self.link
        assert link is not None
        if self.cfg.autopilot == "auto":
            return
        want = autopilots.get(self.cfg.autopilot)
        if link.heartbeat_autopilot != want.mav_autopilot:
            seen = autopilots.detect(link.heartbeat_autopilot).name
            raise InputError(
                "--autopilot",
                f"{self.cfg.autopilot} asked, but the vehicle's heartbeat says {seen} "
                f"(autopilot {link.heartbeat_autopilot})",
            )

    async def _fly(self) -> int:
        cfg, link = self.cfg, self.link
        assert link is not None
        await link.wait_heartbeat(cfg.connect_timeout_s)
        self._autopilot_check()
        self.event(
            "link_up",
            f"{cfg.mavlink}, {link.flavour.name} (autopilot {link.heartbeat_autopilot}), "
            f"system {link.target_system}, mode {link.mode_name()}",
        )
        link.on("GLOBAL_POSITION_INT", self._on_gpi)
        link.on("LOCAL_POSITION_NED", self._on_lpn)
        await launch.request_telemetry(self, min(self.T0, 0.1))
        self.reason = "reading the vehicle's limits"
        await launch.check_limits(self)
        setup = asyncio.ensure_future(launch.setup(self))
        stop = asyncio.ensure_future(self.stop.wait())
        try:
            await asyncio.wait([setup, stop], return_when="FIRST_COMPLETED")
        finally:
            stop.cancel()
        if not setup.done():
            setup.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await setup
            return await self._finish(airborne=link.armed)
        setup.result()  # raises SetupError / LinkLostError
        self.t_flocking = self.t
        self.phase, self.reason = Phase.FLOCKING, "flocking"
        self.setup_cmd, self.climbing = None, False
        self.core.start_protocol(self.t, float(np.hypot(self.vel[0], self.vel[1])))
        self.event("flocking", f"at {self.pos[2]:.1f} m")
        if link.flavour.name == "px4":
            self._tasks.append(asyncio.get_running_loop().create_task(launch.watch_offboard(self)))
        await self._wait_any(self.stop, self.done)
        return await self._finish(airborne=True)

    async def _finish(self, airborne: bool) -> int:
        """Land (or hand over) and wait for the vehicle to disarm."""
        link = self.link
        assert link is not None
        self.phase = Phase.LANDING
        self.ping_final = agent_status.ping_summary(self)  # PingAll runs during the mission only
        orphan = self.reason.endswith("no successor")
        if not airborne or (self.cfg.on_stop == "none" and not orphan):
            self.event("stopped", self.reason)
            await launch.restore_limits(self)
            return EXIT_OK
        if self.cfg.on_stop == "loiter" and not orphan:
            hold = link.flavour.hold
            await link.set_mode(hold)
            self.event("loiter", f"{self.reason}: control handed over in {link.mode_name(hold)}")
            return EXIT_OK
        self.event("landing", self.reason)
        await link.land()
        deadline = time.monotonic() + self.cfg.land_timeout_s
        while link.armed and time.monotonic() < deadline:
            await link.next_heartbeat(2.0)
        self.event("landed" if not link.armed else "land_timeout", f"at {self.pos[2]:.1f} m")
        await launch.restore_limits(self)
        return EXIT_OK


def run_agent(cfg: AgentConfig) -> int:
    """Run one agent to the end; its exit status."""
    return asyncio.run(Agent(cfg).run())

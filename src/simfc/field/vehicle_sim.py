"""A MAVLink vehicle that answers as ArduPilot Copter does, flying the project's own dynamics.

``simfc vehicle-sim`` listens on ``tcpin:HOST:PORT`` (a pymavlink connection, real MAVLink 2)
like an ArduPilot SITL instance's first serial port, and behaves as Copter does for the
messages the field agent uses (``docs/field.md`` gives the sources):

- HEARTBEAT at 1 Hz: type MAV_TYPE_QUADROTOR, autopilot MAV_AUTOPILOT_ARDUPILOTMEGA,
  ``custom_mode`` the Copter mode number, ``base_mode`` CUSTOM_MODE_ENABLED | STABILIZE_ENABLED
  | MANUAL_INPUT_ENABLED, | GUIDED_ENABLED in the navigation modes, | SAFETY_ARMED when armed;
  ``system_status`` STANDBY on the ground, ACTIVE in the air;
- modes STABILIZE 0, ALT_HOLD 2, GUIDED 4, LOITER 5, LAND 9, BRAKE 17, by SET_MODE (acked with
  COMMAND_ACK for command 11, ArduPilot's quirk) or MAV_CMD_DO_SET_MODE; others are refused
  with MAV_RESULT_FAILED;
- MAV_CMD_COMPONENT_ARM_DISARM: refused with MAV_RESULT_FAILED and a STATUSTEXT "PreArm: Need
  Position Estimate" until ``ekf_settle_s`` of vehicle time after boot, and in LAND; disarm
  only on the ground (or forced with param2 = 21196); armed on the ground without a take-off,
  it disarms itself after ``DISARM_DELAY_S`` (Copter's DISARM_DELAY);
- MAV_CMD_NAV_TAKEOFF in GUIDED, armed and landed: climbs to param7 m above home; a velocity
  setpoint during the climb ends the take-off (as in Copter);
- SET_POSITION_TARGET_LOCAL_NED in GUIDED with MAV_FRAME_LOCAL_NED and a velocity-only
  type_mask: the vehicle tracks the velocity (north, east, down), and stops after
  ``GUIDED_TIMEOUT_S`` without a new setpoint (Copter's GUID_TIMEOUT); other frames and
  position targets are ignored;
- LOITER and BRAKE hold the position where they were entered; LAND descends at 1.5 m/s above
  10 m and 0.5 m/s below (LAND_SPEED_HIGH/LAND_ALT_LOW/LAND_SPEED defaults) and disarms on the
  ground;
- MAV_CMD_SET_MESSAGE_INTERVAL for HEARTBEAT, GLOBAL_POSITION_INT, LOCAL_POSITION_NED,
  GPS_RAW_INT, SYS_STATUS and HOME_POSITION; positions are streamed only once requested (as
  over a link without SRx_ stream rates); until the EKF has settled GLOBAL_POSITION_INT has
  latitude and longitude 0 and GPS_RAW_INT no fix (ArduPilot before its EKF origin is set);
- the speed caps of GUIDED velocity control: the horizontal set-point is limited to
  ``WPNAV_SPEED``, the climb to ``WPNAV_SPEED_UP``, the descent to ``WPNAV_SPEED_DN``
  (firmware defaults 1000, 250, 150 cm/s; ``WPNAV_ACCEL`` 250 cm/s/s is reported, not used:
  the scenario's acceleration limit is the airframe's); PARAM_REQUEST_READ and PARAM_SET
  answer with PARAM_VALUE for these parameters.

:class:`~simfc.field.vehicle_sim_px4.PX4Sim` answers as PX4 does instead; both are served over
TCP (:class:`VehicleServer`, ArduPilot SITL's ``tcp:5760 + 10 i``) or UDP
(:class:`UdpVehicleServer`, PX4 SITL's offboard link: to ``14540 + i``, from ``14580 + i``).

The vehicle flies :func:`simfc.dynamics.step` (velocity tracking with lag and acceleration
limit, the gust of :mod:`simfc.environment` entering as a disturbance) every ``dt_s`` of its
own clock, which runs ``speed`` times faster than the wall clock and drives ``time_boot_ms``.
Its home is the UAV's place in the scenario's initial formation about the swarm reference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from simfc import dynamics, environment
from simfc.errors import InputError
from simfc.field import vehicle as v
from simfc.field.autopilot import ARDUPILOT, Autopilot, LimitKind
from simfc.field.frames import Reference, enu_to_geodetic, ned_to_enu
from simfc.rng import stream
from simfc.scenario import Scenario
from simfc.world import build_world, initial_state

GUIDED_TIMEOUT_S = 3.0
DISARM_DELAY_S = 10.0
LAND_SPEED_HIGH_MPS = 1.5
LAND_SPEED_MPS = 0.5
LAND_ALT_LOW_M = 10.0
FORCE_MAGIC = 21196.0
SUPPORTED_MODES = (v.STABILIZE, v.ALT_HOLD, v.GUIDED, v.LOITER, v.LAND, v.BRAKE)
NAV_MODES = (v.GUIDED, v.LOITER, v.BRAKE, v.AUTO, v.RTL)
MSG_HEARTBEAT, MSG_LOCAL_POSITION_NED, MSG_GLOBAL_POSITION_INT = 0, 32, 33
MSG_SYS_STATUS, MSG_GPS_RAW_INT, MSG_HOME_POSITION = 1, 24, 242
STREAMABLE = (
    MSG_HEARTBEAT,
    MSG_SYS_STATUS,
    MSG_GPS_RAW_INT,
    MSG_LOCAL_POSITION_NED,
    MSG_GLOBAL_POSITION_INT,
    MSG_HOME_POSITION,
)
DEFAULT_INTERVAL_S = {MSG_HEARTBEAT: 1.0, MSG_SYS_STATUS: 1.0, MSG_GPS_RAW_INT: 1.0}


def parse_params(items: list[str], autopilot: Autopilot) -> dict[str, float]:
    """``NAME=VALUE`` items (``--param``) for ``autopilot``'s limit parameters.

    Raises:
        InputError: an unknown name or a value that is not a positive number.
    """
    known = {p.name for p in autopilot.limits}
    out: dict[str, float] = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in known:
            raise InputError(
                "--param", f"{name!r} is not one of {autopilot.name}'s {', '.join(sorted(known))}"
            )
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not math.isfinite(number) or number <= 0:
            raise InputError("--param", f"{name} needs a positive number, got {value!r}")
        out[name] = number
    return out


def home_of(scenario: Scenario, index: int, ref: Reference) -> Reference:
    """The home of UAV ``index``: its place in the initial formation, on the ground at the
    reference altitude."""
    pos = initial_state(build_world(scenario)).pos[index].copy()
    pos[2] = 0.0
    lat, lon, alt = enu_to_geodetic(ref, pos)
    return Reference(float(lat), float(lon), float(alt))


class VehicleSim:
    """One simulated Copter (the state is in its home's east-north-up frame, m)."""

    autopilot: Autopilot = ARDUPILOT
    boot_mode = v.STABILIZE
    default_settle_s = 20.0

    def __init__(
        self,
        scenario: Scenario,
        index: int,
        ref: Reference,
        speed: float = 1.0,
        ekf_settle_s: float | None = None,
        dt_s: float = 0.05,
        params: dict[str, float] | None = None,
    ) -> None:
        self.sc = scenario
        self.index = index
        self.home = home_of(scenario, index, ref)
        self.speed = speed
        self.ekf_settle_s = self.default_settle_s if ekf_settle_s is None else ekf_settle_s
        self.params = {p.name: p.default for p in self.autopilot.limits} | (params or {})
        self.dt = dt_s
        self.v_max = scenario.flocking.v_max_mps
        self.rng = stream(scenario.scenario.seed, "wind", replica=index + 1)
        self.gust = environment.initial_gusts(scenario.wind, 1, self.rng)
        self.t = 0.0
        self.pos = np.zeros((1, 3))
        self.vel = np.zeros((1, 3))
        self.mode = self.boot_mode
        self.armed = False
        self.landed = True
        self.ground_since = 0.0  # vehicle time since which it has been armed on the ground
        self.takeoff_alt: float | None = None
        self.cmd_vel = np.zeros(3)  # ENU
        self.cmd_t = -math.inf
        self.hold = np.zeros(3)
        self.intervals: dict[int, float] = dict(DEFAULT_INTERVAL_S)
        self.next_due: dict[int, float] = dict.fromkeys(DEFAULT_INTERVAL_S, 0.0)
        self.mav: Any = None
        self.setpoints = 0

    # ------------------------------------------------------------------ flight

    @property
    def has_fix(self) -> bool:
        """Position estimate ready (GNSS fix, EKF origin): after ``ekf_settle_s``."""
        return self.t >= self.ekf_settle_s

    def cap(self, kind: LimitKind) -> float:
        """The autopilot's limit of this kind now (m/s or m/s^2)."""
        p = self.autopilot.limit(kind)
        return self.params[p.name] * p.to_si

    def capped(self, cmd_enu: np.ndarray) -> np.ndarray:
        """A velocity set-point within the autopilot's horizontal, climb and descent caps."""
        out = cmd_enu.astype(np.float64).copy()
        xy = float(np.hypot(out[0], out[1]))
        if xy > self.cap("xy"):
            out[:2] *= self.cap("xy") / xy
        out[2] = min(max(out[2], -self.cap("down")), self.cap("up"))
        return out

    def _enter(self, mode: int) -> None:
        self.mode = mode
        self.hold = self.pos[0].copy()
        if mode != v.GUIDED:
            self.takeoff_alt = None
        self.cmd_t = -math.inf

    def _target(self) -> tuple[np.ndarray, float]:
        """The velocity command (ENU) and altitude reference of the current mode."""
        p = self.pos[0]
        k = self.sc.flocking.root_gain_per_s or 0.5
        gain = self.sc.vehicle.altitude_gain_per_s
        cmd = np.zeros(3)
        z_ref = float(self.hold[2])
        hold_xy = k * (self.hold[:2] - p[:2])
        if self.mode == v.GUIDED and self.takeoff_alt is not None:
            cmd[:2] = hold_xy
            z_ref = self.takeoff_alt
            if p[2] >= self.takeoff_alt - 0.1:
                self.takeoff_alt = None
                self.hold = p.copy()
        elif self.mode == v.GUIDED and self.t - self.cmd_t <= GUIDED_TIMEOUT_S:
            capped = self.capped(self.cmd_vel)
            cmd[:2] = capped[:2]
            z_ref = float(p[2] + capped[2] / gain)
        elif self.mode == v.GUIDED and math.isfinite(self.cmd_t):
            self.hold = p.copy()  # the setpoint timed out: stop where it is
            self.cmd_t = -math.inf
        elif self.mode == v.LAND:
            cmd[:2] = hold_xy
            rate = LAND_SPEED_HIGH_MPS if p[2] > LAND_ALT_LOW_M else LAND_SPEED_MPS
            z_ref = float(p[2] - rate / gain)
        else:  # LOITER, BRAKE, and the manual modes without a pilot: hold
            cmd[:2] = hold_xy
        return cmd, z_ref

    def step(self) -> None:
        """Advance the vehicle by ``dt`` of its own clock."""
        dt = self.dt
        self.t += dt
        new_gust = environment.step_gusts(self.sc.wind, self.gust, dt, self.rng)
        change, self.gust = new_gust - self.gust, new_gust
        if not self.armed or (self.landed and not self._leaving_ground()):
            self.vel[:] = 0.0
            if self.armed and self.t - self.ground_since > DISARM_DELAY_S:
                self.armed = False
                self._text("Disarming motors")
            return
        cmd, z_ref = self._target()
        self.landed = False
        self.pos, self.vel = dynamics.step(
            self.sc.vehicle,
            self.v_max,
            self.pos,
            self.vel,
            cmd[None, :],
            np.array([z_ref]),
            change,
            dt,
        )
        if self.pos[0, 2] <= 0.05 and (self.mode == v.LAND or self.vel[0, 2] < 0.0):
            self.pos[0, 2] = 0.0
            self.vel[:] = 0.0
            self.landed = True
            self.ground_since = self.t
            self._touched_down()

    def _leaving_ground(self) -> bool:
        """Armed on the ground: is it taking off? (ArduPilot: a GUIDED take-off)"""
        return self.takeoff_alt is not None

    def _touched_down(self) -> None:
        """On the ground again: ArduPilot's LAND disarms at once."""
        if self.mode == v.LAND:
            self.armed = False
            self._text("Disarming motors")

    # ------------------------------------------------------------------ MAVLink out

    def _text(self, text: str, severity: int = 6) -> None:
        if self.mav is not None:
            self.mav.statustext_send(severity, text.encode()[:50])

    def _ack(self, command: int, result: int) -> None:
        if self.mav is not None:
            self.mav.command_ack_send(command, result)

    def emit(self) -> None:
        """Send the telemetry that is due at the current time."""
        if self.mav is None:
            return
        for msg_id, interval in self.intervals.items():
            if interval <= 0 or self.t + 1e-9 < self.next_due.get(msg_id, 0.0):
                continue
            due = self.next_due.get(msg_id, self.t)
            self.next_due[msg_id] = max(due + interval, self.t + 0.5 * interval)
            self._send(msg_id)

    def _send(self, msg_id: int) -> None:
        mu = v.mavutil().mavlink
        ms = int(self.t * 1000) & 0xFFFFFFFF
        p, vel = self.pos[0], self.vel[0]
        if msg_id == MSG_HEARTBEAT:
            status = mu.MAV_STATE_ACTIVE if self.armed and not self.landed else mu.MAV_STATE_STANDBY
            base = self._base_mode()
            if self.armed:
                base |= mu.MAV_MODE_FLAG_SAFETY_ARMED
            self.mav.heartbeat_send(
                mu.MAV_TYPE_QUADROTOR, self.autopilot.mav_autopilot, base, self.mode, status
            )
        elif msg_id == MSG_GLOBAL_POSITION_INT:
            lat, lon, alt = (float(x) for x in enu_to_geodetic(self.home, p))
            ned = ned_to_enu(vel)
            hdg = math.degrees(math.atan2(vel[0], vel[1])) % 360.0
            if not self.has_fix:  # no position estimate yet: latitude and longitude 0
                lat = lon = alt = 0.0
                ned = np.zeros(3)
            self.mav.global_position_int_send(
                ms,
                round(float(lat) * 1e7),
                round(float(lon) * 1e7),
                round(float(alt) * 1000),
                round(float(p[2]) * 1000),
                *(int(np.clip(round(x * 100), -32767, 32767)) for x in ned),
                round(hdg * 100) % 36000,
            )
        elif msg_id == MSG_GPS_RAW_INT:
            fix = self.has_fix
            lat, lon, alt = (float(x) for x in enu_to_geodetic(self.home, p))
            if not fix:
                lat = lon = alt = 0.0
            self.mav.gps_raw_int_send(
                int(self.t * 1e6),
                mu.GPS_FIX_TYPE_3D_FIX if fix else mu.GPS_FIX_TYPE_NO_FIX,
                round(float(lat) * 1e7),
                round(float(lon) * 1e7),
                round(float(alt) * 1000),
                70 if fix else 65535,
                120 if fix else 65535,
                round(float(np.hypot(vel[0], vel[1])) * 100),
                65535,
                10 if fix else 0,
            )
        elif msg_id == MSG_SYS_STATUS:
            prearm = mu.MAV_SYS_STATUS_PREARM_CHECK
            health = prearm if self.has_fix else 0
            self.mav.sys_status_send(prearm, prearm, health, 0, 12600, -1, -1, 0, 0, 0, 0, 0, 0)
        elif msg_id == MSG_HOME_POSITION:
            if not self.has_fix:
                return
            h = self.home
            self.mav.home_position_send(
                round(h.lat_deg * 1e7),
                round(h.lon_deg * 1e7),
                round(h.alt_m * 1000),
                0.0,
                0.0,
                0.0,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
            )
        elif msg_id == MSG_LOCAL_POSITION_NED:
            n_, e_, d_ = ned_to_enu(p)
            vn, ve, vd = ned_to_enu(vel)
            self.mav.local_position_ned_send(ms, n_, e_, d_, vn, ve, vd)

    def _base_mode(self) -> int:
        """HEARTBEAT.base_mode without the armed bit (ArduPilot: custom, stabilize, manual
        input, + guided in the navigation modes)."""
        mu = v.mavutil().mavlink
        base = mu.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mu.MAV_MODE_FLAG_STABILIZE_ENABLED
        base |= mu.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in NAV_MODES:
            base |= mu.MAV_MODE_FLAG_GUIDED_ENABLED
        return int(base)

    def _param_value(self, name: str) -> None:
        if self.mav is None or name not in self.params:
            return
        names = sorted(self.params)
        real32 = v.mavutil().mavlink.MAV_PARAM_TYPE_REAL32
        self.mav.param_value_send(
            name.encode(), self.params[name], real32, len(names), names.index(name)
        )

    # ------------------------------------------------------------------ MAVLink in

    def handle(self, m: Any) -> None:
        """React to one message from the companion computer."""
        mu = v.mavutil().mavlink
        kind = m.get_type()
        if kind == "SET_MODE":
            self._ack(11, self._set_mode(int(m.custom_mode), int(m.base_mode)))
        elif kind == "COMMAND_LONG":
            self._ack(int(m.command), self._command(m))
        elif kind == "PARAM_REQUEST_READ":
            self._param_value(_param_name(m.param_id))
        elif kind == "PARAM_SET":
            name = _param_name(m.param_id)
            if name in self.params and math.isfinite(m.param_value) and m.param_value > 0:
                self.params[name] = float(m.param_value)
            self._param_value(name)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            velocity_only = (m.type_mask & 0b111) == 0b111 and (m.type_mask & 0b111000) == 0
            if (
                self.mode == v.GUIDED
                and self.armed
                and not self.landed
                and m.coordinate_frame == mu.MAV_FRAME_LOCAL_NED
                and velocity_only
            ):
                self.cmd_vel = ned_to_enu(np.array([m.vx, m.vy, m.vz]))
                self.cmd_t = self.t
                self.takeoff_alt = None
                self.setpoints += 1

    def _set_mode(self, mode: int, base_mode: int) -> int:
        mu = v.mavutil().mavlink
        if not base_mode & mu.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or mode not in SUPPORTED_MODES:
            return int(mu.MAV_RESULT_FAILED)
        if mode != self.mode:
            self._enter(mode)
        return int(mu.MAV_RESULT_ACCEPTED)

    def _command(self, m: Any) -> int:
        mu = v.mavutil().mavlink
        cmd = int(m.command)
        if cmd == mu.MAV_CMD_DO_SET_MODE:
            return self._set_mode(int(m.param2), int(m.param1))
        if cmd == mu.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 == 1.0:
                if self.armed:
                    return int(mu.MAV_RESULT_ACCEPTED)
                if self.t < self.ekf_settle_s:
                    self._text("PreArm: Need Position Estimate", severity=2)
                    return int(mu.MAV_RESULT_FAILED)
                if self.mode == v.LAND:
                    self._text("Arm: Mode not armable", severity=2)
                    return int(mu.MAV_RESULT_FAILED)
                self.armed, self.ground_since = True, self.t
                self._text("Arming motors")
                return int(mu.MAV_RESULT_ACCEPTED)
            if m.param1 == 0.0:
                if self.landed or m.param2 == FORCE_MAGIC:
                    self.armed = False
                    return int(mu.MAV_RESULT_ACCEPTED)
                return int(mu.MAV_RESULT_FAILED)
            return int(mu.MAV_RESULT_UNSUPPORTED)
        if cmd == mu.MAV_CMD_NAV_TAKEOFF:
            if self.mode != v.GUIDED or not self.armed or not self.landed or m.param7 <= 0:
                return int(mu.MAV_RESULT_FAILED)
            self.takeoff_alt = float(m.param7)
            self.hold = self.pos[0].copy()
            return int(mu.MAV_RESULT_ACCEPTED)
        if cmd == mu.MAV_CMD_NAV_LAND:
            return self._set_mode(v.LAND, mu.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if cmd == mu.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(m.param1), float(m.param2)
            if msg_id not in STREAMABLE:
                return int(mu.MAV_RESULT_FAILED)
            default = DEFAULT_INTERVAL_S.get(msg_id, 0.0)
            self.intervals[msg_id] = default if interval_us == 0 else max(interval_us, 0.0) / 1e6
            self.next_due[msg_id] = self.t
            return int(mu.MAV_RESULT_ACCEPTED)
        if cmd == mu.MAV_CMD_REQUEST_MESSAGE:
            if int(m.param1) not in STREAMABLE:
                return int(mu.MAV_RESULT_FAILED)
            self._send(int(m.param1))
            return int(mu.MAV_RESULT_ACCEPTED)
        return int(mu.MAV_RESULT_UNSUPPORTED)


def _param_name(raw: Any) -> str:
    text = raw if isinstance(raw, str) else bytes(raw).decode(errors="replace")
    return text.rstrip("\x00")


from simfc.field.vehicle_server import (  # noqa: E402  (the servers, re-exported)
    UdpVehicleServer,
    VehicleServer,
    serve,
)

__all__ = ["UdpVehicleServer", "VehicleServer", "VehicleSim", "home_of", "parse_params", "serve"]

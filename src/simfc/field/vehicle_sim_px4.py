"""A MAVLink vehicle that answers as PX4 (multicopter) does, flying the project's own dynamics.

:class:`PX4Sim` is :class:`~simfc.field.vehicle_sim.VehicleSim` with PX4's rules instead of
ArduPilot's (``docs/field.md``, PX4 table, gives the sources):

- HEARTBEAT: autopilot MAV_AUTOPILOT_PX4 (12), ``custom_mode`` = ``main << 16 | sub << 24``
  (OFFBOARD 0x00060000, AUTO.LOITER 0x03040000, AUTO.LAND 0x06040000); it boots in POSCTL;
- MAV_CMD_DO_SET_MODE, param1 = 1, param2 = main mode, param3 = sub mode; OFFBOARD (main 6)
  is accepted only while set-points stream at more than 2 Hz (at least three in the last
  vehicle second and the last within ``COM_OF_LOSS_T``), armed or not; refused with
  MAV_RESULT_TEMPORARILY_REJECTED otherwise;
- SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED, velocity only) is the offboard signal in
  any mode, and is flown in OFFBOARD when armed: an upward set-point lifts the vehicle off;
  without a set-point for ``COM_OF_LOSS_T`` (1 s) the vehicle leaves OFFBOARD for Hold
  (AUTO.LOITER: the COM_OBL_RC_ACT default, Position, has no stick input to follow);
- arming (MAV_CMD_COMPONENT_ARM_DISARM) is refused (TEMPORARILY_REJECTED, STATUSTEXT
  "Arming denied: ...") until the estimator is ready ``ekf_settle_s`` (default 3 s) after
  boot: from then on GPS_RAW_INT has a 3-D fix, HOME_POSITION is sent, SYS_STATUS's health
  has the pre-arm check bit; armed on the ground without a take-off it disarms after
  ``COM_DISARM_PRFLT`` (10 s);
- MAV_CMD_NAV_LAND (position NaN: where it is) enters AUTO.LAND: descent at 1.5 m/s above
  ``MPC_LAND_ALT1`` (10 m), ``MPC_LAND_SPEED`` (0.7 m/s) below ``MPC_LAND_ALT2`` (5 m),
  linear in between; it disarms ``COM_DISARM_LAND`` (2 s) after touching down;
- MAV_CMD_NAV_TAKEOFF (armed, on the ground): AUTO.TAKEOFF to param7 m AMSL (NaN: 2.5 m
  above home, MIS_TAKEOFF_ALT), then Hold;
- velocity set-points are capped by ``MPC_XY_VEL_MAX`` (12 m/s), ``MPC_Z_VEL_MAX_UP`` (3 m/s)
  and ``MPC_Z_VEL_MAX_DN`` (1.5 m/s), readable and settable with PARAM_REQUEST_READ /
  PARAM_SET.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from simfc.field import autopilot as ap
from simfc.field import vehicle as v
from simfc.field.frames import ned_to_enu
from simfc.field.vehicle_sim import VehicleSim

COM_OF_LOSS_T_S = 1.0
COM_DISARM_LAND_S = 2.0
COM_DISARM_PRFLT_S = 10.0
MPC_LAND_ALT1_M = 10.0
MPC_LAND_ALT2_M = 5.0
MPC_LAND_SPEED_MPS = 0.7
MPC_Z_V_AUTO_DN_MPS = 1.5
MIS_TAKEOFF_ALT_M = 2.5
OFFBOARD_MIN_RATE_HZ = 2.0
PX4_SITL_SEND_BASE = 14540  # instance i sends its offboard link to 14540 + i
PX4_SITL_LISTEN_BASE = 14580  # ... and listens on 14580 + i
SUPPORTED = (ap.PX4_POSCTL, ap.PX4_ALTCTL, ap.PX4_OFFBOARD, ap.PX4_HOLD, ap.PX4_LAND, ap.PX4_RTL)
HOLDING = (ap.PX4_POSCTL, ap.PX4_ALTCTL, ap.PX4_HOLD, ap.PX4_RTL, ap.PX4_MISSION)


class PX4Sim(VehicleSim):
    """One simulated PX4 multicopter (see the module docstring)."""

    autopilot = ap.PX4
    boot_mode = ap.PX4_POSCTL
    default_settle_s = 3.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.signal_t: deque[float] = deque(maxlen=16)  # vehicle times of recent set-points
        self.landed_since = -math.inf

    # ------------------------------------------------------------------ rules

    def offboard_signal(self) -> bool:
        """Set-points stream at more than 2 Hz: three in the last second, the last one fresh."""
        recent = [t for t in self.signal_t if self.t - t <= 1.0]
        fresh = bool(recent) and self.t - recent[-1] <= COM_OF_LOSS_T_S
        return fresh and len(recent) > OFFBOARD_MIN_RATE_HZ

    def _enter(self, mode: int) -> None:
        cmd_vel, cmd_t = self.cmd_vel, self.cmd_t  # the offboard signal outlives mode changes
        super()._enter(mode)
        self.cmd_vel, self.cmd_t = cmd_vel, cmd_t

    def _leaving_ground(self) -> bool:
        if self.takeoff_alt is not None:
            return True
        return (
            self.mode == ap.PX4_OFFBOARD
            and self.t - self.cmd_t <= COM_OF_LOSS_T_S
            and float(self.cmd_vel[2]) > 0.1
        )

    def _touched_down(self) -> None:
        self.landed_since = self.t

    def _target(self) -> tuple[np.ndarray, float]:
        p = self.pos[0]
        k = self.sc.flocking.root_gain_per_s or 0.5
        gain = self.sc.vehicle.altitude_gain_per_s
        cmd = np.zeros(3)
        cmd[:2] = k * (self.hold[:2] - p[:2])
        z_ref = float(self.hold[2])
        if self.mode == ap.PX4_OFFBOARD:
            if self.t - self.cmd_t > COM_OF_LOSS_T_S:
                self._text("Failsafe: offboard signal lost, Hold", severity=4)
                self._enter(ap.PX4_HOLD)
                return cmd, float(p[2])
            capped = self.capped(self.cmd_vel)
            return capped * np.array([1.0, 1.0, 0.0]), float(p[2] + capped[2] / gain)
        if self.mode == ap.PX4_TAKEOFF and self.takeoff_alt is not None:
            if p[2] >= self.takeoff_alt - 0.1:
                self.takeoff_alt = None
                self._enter(ap.PX4_HOLD)
                return cmd, float(p[2])
            return cmd, self.takeoff_alt
        if self.mode == ap.PX4_LAND:
            z = float(p[2])
            if z >= MPC_LAND_ALT1_M:
                rate = MPC_Z_V_AUTO_DN_MPS
            elif z <= MPC_LAND_ALT2_M:
                rate = MPC_LAND_SPEED_MPS
            else:
                f = (z - MPC_LAND_ALT2_M) / (MPC_LAND_ALT1_M - MPC_LAND_ALT2_M)
                rate = MPC_LAND_SPEED_MPS + f * (MPC_Z_V_AUTO_DN_MPS - MPC_LAND_SPEED_MPS)
            return cmd, z - min(rate, self.cap("down")) / gain
        return cmd, z_ref  # POSCTL, Hold, ...: hold where the mode was entered

    def step(self) -> None:
        super().step()
        down_for = self.t - self.landed_since  # landed_since -inf: not since arming
        if self.armed and self.landed and COM_DISARM_LAND_S <= down_for < math.inf:
            self.armed = False
            self.landed_since = -math.inf
            self._text("Disarmed by landing")

    # ------------------------------------------------------------------ MAVLink

    def _base_mode(self) -> int:
        mu = v.mavutil().mavlink
        base = mu.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mu.MAV_MODE_FLAG_STABILIZE_ENABLED
        main, _ = ap.px4_split(self.mode)
        if main in (ap.PX4_MAIN_POSCTL, ap.PX4_MAIN_AUTO, ap.PX4_MAIN_OFFBOARD):
            base |= mu.MAV_MODE_FLAG_GUIDED_ENABLED
        if main in (ap.PX4_MAIN_AUTO, ap.PX4_MAIN_OFFBOARD):
            base |= mu.MAV_MODE_FLAG_AUTO_ENABLED
        return int(base)

    def handle(self, m: Any) -> None:
        if m.get_type() != "SET_POSITION_TARGET_LOCAL_NED":
            super().handle(m)
            return
        mu = v.mavutil().mavlink
        velocity_only = (m.type_mask & 0b111) == 0b111 and (m.type_mask & 0b111000) == 0
        if m.coordinate_frame != mu.MAV_FRAME_LOCAL_NED or not velocity_only:
            return
        self.signal_t.append(self.t)
        self.cmd_vel = ned_to_enu(np.array([m.vx, m.vy, m.vz]))
        self.cmd_t = self.t
        if self.mode == ap.PX4_OFFBOARD and self.armed:
            self.setpoints += 1

    def _set_mode(self, mode: int, base_mode: int) -> int:
        mu = v.mavutil().mavlink
        if not base_mode & mu.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or mode not in SUPPORTED:
            return int(mu.MAV_RESULT_FAILED)
        if mode == ap.PX4_OFFBOARD and not self.offboard_signal():
            self._text("Switching to Offboard is currently not available", severity=4)
            return int(mu.MAV_RESULT_TEMPORARILY_REJECTED)
        if mode != self.mode:
            self._enter(mode)
        return int(mu.MAV_RESULT_ACCEPTED)

    def _command(self, m: Any) -> int:
        mu = v.mavutil().mavlink
        cmd = int(m.command)
        if cmd == mu.MAV_CMD_DO_SET_MODE:
            main, sub = int(m.param2), int(m.param3)
            return self._set_mode(ap.px4_mode(main, sub if main == ap.PX4_MAIN_AUTO else 0), 1)
        if cmd == mu.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 == 1.0:
                if self.armed:
                    return int(mu.MAV_RESULT_ACCEPTED)
                if not self.has_fix:
                    self._text("Arming denied: Preflight checks failed", severity=2)
                    return int(mu.MAV_RESULT_TEMPORARILY_REJECTED)
                if self.mode in (ap.PX4_LAND, ap.PX4_RTL):
                    self._text("Arming denied: not in a mode that can arm", severity=2)
                    return int(mu.MAV_RESULT_TEMPORARILY_REJECTED)
                self.armed, self.ground_since = True, self.t
                self.landed_since = -math.inf
                self._text("Armed by external command")
                return int(mu.MAV_RESULT_ACCEPTED)
            if m.param1 == 0.0:
                if self.landed or m.param2 == 21196.0:
                    self.armed = False
                    return int(mu.MAV_RESULT_ACCEPTED)
                return int(mu.MAV_RESULT_TEMPORARILY_REJECTED)
            return int(mu.MAV_RESULT_UNSUPPORTED)
        if cmd == mu.MAV_CMD_NAV_TAKEOFF:
            if not self.armed or not self.landed:
                return int(mu.MAV_RESULT_TEMPORARILY_REJECTED)
            amsl = float(m.param7)
            above_home = amsl - self.home.alt_m if math.isfinite(amsl) else MIS_TAKEOFF_ALT_M
            self._enter(ap.PX4_TAKEOFF)
            self.takeoff_alt = max(above_home, 0.5)
            return int(mu.MAV_RESULT_ACCEPTED)
        if cmd == mu.MAV_CMD_NAV_LAND:
            if self.mode != ap.PX4_LAND:
                self._enter(ap.PX4_LAND)
            return int(mu.MAV_RESULT_ACCEPTED)
        return super()._command(m)


def px4_ports(instance: int) -> tuple[int, int]:
    """``(send, listen)`` UDP ports of PX4 SITL instance ``i`` (``px4 -i i``)."""
    return PX4_SITL_SEND_BASE + instance, PX4_SITL_LISTEN_BASE + instance

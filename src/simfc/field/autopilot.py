"""The two autopilot families the field runtime flies: ArduPilot Copter and PX4.

An :class:`Autopilot` holds what differs between them for a companion computer
(``docs/field.md`` gives the sources, one table per autopilot):

- the HEARTBEAT ``autopilot`` id (MAV_AUTOPILOT_ARDUPILOTMEGA = 3, MAV_AUTOPILOT_PX4 = 12),
  from which :func:`detect` tells them apart;
- ``custom_mode`` numbers: ArduPilot's Copter mode number (GUIDED 4, LAND 9, ...); PX4's
  ``main_mode << 16 | sub_mode << 24`` (OFFBOARD 6 -> 0x00060000, AUTO.LAND -> 0x06040000);
- the MAV_CMD_DO_SET_MODE parameters of a mode (:meth:`Autopilot.set_mode_params`);
- the mode the agent flies in (``offboard``: GUIDED / OFFBOARD), lands in and holds in;
- the parameters that bound the velocity the agent commands (:class:`LimitParam`:
  ArduPilot ``WPNAV_SPEED`` ... in cm/s, PX4 ``MPC_XY_VEL_MAX`` ... in m/s) and their
  firmware defaults, which :mod:`simfc.field.vehicle_sim` uses too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from simfc.errors import InputError

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12

# ArduPilot Copter flight modes (HEARTBEAT.custom_mode; ArduCopter/mode.h)
STABILIZE = 0
ALT_HOLD = 2
AUTO = 3
GUIDED = 4
LOITER = 5
RTL = 6
LAND = 9
BRAKE = 17
ARDUPILOT_MODES = {
    STABILIZE: "STABILIZE",
    ALT_HOLD: "ALT_HOLD",
    AUTO: "AUTO",
    GUIDED: "GUIDED",
    LOITER: "LOITER",
    RTL: "RTL",
    LAND: "LAND",
    BRAKE: "BRAKE",
}

# PX4 main and AUTO sub modes (px4_custom_mode.h)
PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6


def px4_mode(main: int, sub: int = 0) -> int:
    """PX4's ``custom_mode``: ``main << 16 | sub << 24``."""
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def px4_split(custom_mode: int) -> tuple[int, int]:
    """``(main, sub)`` of a PX4 ``custom_mode``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


PX4_MANUAL = px4_mode(PX4_MAIN_MANUAL)
PX4_ALTCTL = px4_mode(PX4_MAIN_ALTCTL)
PX4_POSCTL = px4_mode(PX4_MAIN_POSCTL)
PX4_OFFBOARD = px4_mode(PX4_MAIN_OFFBOARD)  # 0x00060000
PX4_STABILIZED = px4_mode(PX4_MAIN_STABILIZED)
PX4_TAKEOFF = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF)
PX4_HOLD = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER)  # AUTO.LOITER, "Hold"
PX4_MISSION = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_MISSION)
PX4_RTL = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_RTL)
PX4_LAND = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND)  # 0x06040000
PX4_MODES = {
    PX4_MANUAL: "MANUAL",
    PX4_ALTCTL: "ALTCTL",
    PX4_POSCTL: "POSCTL",
    PX4_OFFBOARD: "OFFBOARD",
    PX4_STABILIZED: "STABILIZED",
    px4_mode(PX4_MAIN_AUTO, PX4_AUTO_READY): "AUTO.READY",
    PX4_TAKEOFF: "AUTO.TAKEOFF",
    PX4_HOLD: "AUTO.LOITER",
    PX4_MISSION: "AUTO.MISSION",
    PX4_RTL: "AUTO.RTL",
    PX4_LAND: "AUTO.LAND",
}

LimitKind = Literal["xy", "up", "down", "accel"]


@dataclass(frozen=True)
class LimitParam:
    """An autopilot parameter that caps what the agent commands.

    Attributes:
        name: the parameter id (as PARAM_REQUEST_READ / PARAM_VALUE spell it).
        kind: what it bounds: horizontal speed, climb rate, descent rate, horizontal
            acceleration.
        to_si: factor from the parameter's unit to m/s (or m/s^2): 0.01 for ArduPilot's cm/s.
        default: the firmware's default, in the parameter's own unit.
    """

    name: str
    kind: LimitKind
    to_si: float
    default: float

    @property
    def default_si(self) -> float:
        return self.default * self.to_si


@dataclass(frozen=True)
class Autopilot:
    """What a companion computer must do differently for one autopilot family."""

    name: Literal["ardupilot", "px4"]
    mav_autopilot: int
    modes: dict[int, str]
    offboard: int  # the mode the agent flies velocity set-points in
    land: int
    hold: int
    limits: tuple[LimitParam, ...]

    def mode_name(self, mode: int) -> str:
        if mode in self.modes:
            return self.modes[mode]
        if self.name == "px4":
            main, sub = px4_split(mode)
            return f"PX4({main}.{sub})"
        return f"MODE{mode}"

    def set_mode_params(self, mode: int) -> tuple[float, float, float]:
        """MAV_CMD_DO_SET_MODE's param1-3 for ``mode`` (param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        ArduPilot: param2 = mode number; PX4: param2 = main mode, param3 = sub mode)."""
        if self.name == "px4":
            main, sub = px4_split(mode)
            return 1.0, float(main), float(sub)
        return 1.0, float(mode), 0.0

    def limit(self, kind: LimitKind) -> LimitParam:
        return next(p for p in self.limits if p.kind == kind)


ARDUPILOT = Autopilot(
    name="ardupilot",
    mav_autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=ARDUPILOT_MODES,
    offboard=GUIDED,
    land=LAND,
    hold=LOITER,
    limits=(  # AC_WPNav.cpp / AC_WPNav.h defaults (cm/s, cm/s/s)
        LimitParam("WPNAV_SPEED", "xy", 0.01, 1000.0),
        LimitParam("WPNAV_SPEED_UP", "up", 0.01, 250.0),
        LimitParam("WPNAV_SPEED_DN", "down", 0.01, 150.0),
        LimitParam("WPNAV_ACCEL", "accel", 0.01, 250.0),
    ),
)
PX4 = Autopilot(
    name="px4",
    mav_autopilot=MAV_AUTOPILOT_PX4,
    modes=PX4_MODES,
    offboard=PX4_OFFBOARD,
    land=PX4_LAND,
    hold=PX4_HOLD,
    limits=(  # multicopter_position_control_limits_params.c / _acceleration_params.c (m/s)
        LimitParam("MPC_XY_VEL_MAX", "xy", 1.0, 12.0),
        LimitParam("MPC_Z_VEL_MAX_UP", "up", 1.0, 3.0),
        LimitParam("MPC_Z_VEL_MAX_DN", "down", 1.0, 1.5),
        LimitParam("MPC_ACC_HOR", "accel", 1.0, 3.0),
    ),
)
AUTOPILOTS = {"ardupilot": ARDUPILOT, "px4": PX4}


def get(name: str) -> Autopilot:
    """The autopilot called ``name``.

    Raises:
        InputError: not ``ardupilot`` or ``px4``.
    """
    try:
        return AUTOPILOTS[name]
    except KeyError:
        raise InputError(
            "--autopilot", f"expected one of {', '.join(sorted(AUTOPILOTS))}, got {name!r}"
        ) from None


def detect(mav_autopilot: int) -> Autopilot:
    """The family of a HEARTBEAT's ``autopilot`` field (anything but PX4 is flown as
    ArduPilot, which is what the runtime was first written for)."""
    return PX4 if mav_autopilot == MAV_AUTOPILOT_PX4 else ARDUPILOT

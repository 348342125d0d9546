"""The vehicle link: one autopilot over MAVLink 2 (pymavlink), driven from an asyncio loop.

:class:`VehicleLink` opens a pymavlink connection (``tcp:HOST:PORT`` as ArduPilot SITL serves
it, ``udpin:``/``udpout:``, or ``serial:DEVICE:BAUD``), reads it when the socket is readable
(``loop.add_reader``; never polling), and offers the few operations a companion computer
needs, each the ArduPilot Copter way (``docs/field.md`` lists them with their sources):

- the autopilot's HEARTBEAT (type, autopilot, ``custom_mode`` = Copter mode number, the armed
  bit of ``base_mode``); the link is *lost* when none arrives for ``link_timeout_s`` of wall
  time or the TCP connection closes;
- :meth:`~VehicleLink.set_mode`: MAV_CMD_DO_SET_MODE in COMMAND_LONG (param1 =
  MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = mode), repeated until the heartbeat shows it;
- :meth:`~VehicleLink.arm`: MAV_CMD_COMPONENT_ARM_DISARM (param1 = 1), repeated until
  COMMAND_ACK says MAV_RESULT_ACCEPTED and the heartbeat shows the armed bit (ArduPilot
  refuses with MAV_RESULT_FAILED while its pre-arm checks fail, e.g. no position estimate);
- :meth:`~VehicleLink.takeoff`: MAV_CMD_NAV_TAKEOFF (param7 = altitude above home, m);
- :meth:`~VehicleLink.request_interval`: MAV_CMD_SET_MESSAGE_INTERVAL (param1 = message id,
  param2 = interval in microseconds);
- :meth:`~VehicleLink.send_velocity`: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED with
  type_mask :data:`VELOCITY_ONLY` (position, acceleration, yaw and yaw rate ignored).

Telemetry (GLOBAL_POSITION_INT, LOCAL_POSITION_NED, STATUSTEXT, ...) goes to the callbacks
registered with :meth:`~VehicleLink.on`. The agent also sends its own HEARTBEAT once a second,
as a MAVLink component on a companion computer does.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import math
import os
import socket
import time
from collections.abc import Callable
from typing import Any

from simfc.errors import InputError
from simfc.field.autopilot import (
    ALT_HOLD,
    ARDUPILOT_MODES,
    AUTO,
    BRAKE,
    GUIDED,
    LAND,
    LOITER,
    RTL,
    STABILIZE,
    Autopilot,
    detect,
)

__all__ = [
    "ALT_HOLD",
    "AUTO",
    "BRAKE",
    "GUIDED",
    "LAND",
    "LOITER",
    "RTL",
    "STABILIZE",
    "LinkLostError",
    "SetupError",
    "VehicleLink",
    "mavutil",
    "mode_name",
    "parse_endpoint",
]

# ArduPilot Copter flight modes (HEARTBEAT.custom_mode), kept here for the agent and the tests
MODE_NAMES = ARDUPILOT_MODES

READ_BATCH = 256  # UDP datagrams read per readiness of the socket, at most

# SET_POSITION_TARGET_LOCAL_NED.type_mask: ignore x, y, z (1, 2, 4), ax, ay, az (64, 128, 256),
# yaw (1024) and yaw rate (2048); use vx, vy, vz
VELOCITY_ONLY = 0b1101_1100_0111  # 3527
MAV_FRAME_LOCAL_NED = 1
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}


class LinkLostError(Exception):
    """The vehicle link is gone (no heartbeat for too long, or the connection closed)."""


class SetupError(Exception):
    """The vehicle would not do what the agent needs before flying (mode, arming, take-off)."""


@functools.cache
def mavutil() -> Any:
    """pymavlink's ``mavutil`` set up for MAVLink 2 with the ArduPilot dialect.

    Raises:
        InputError: if pymavlink is not installed (``pip install 'simfc[field]'``).
    """
    os.environ.setdefault("MAVLINK20", "1")  # pymavlink reads it to choose the wire version
    try:
        from pymavlink import mavutil as mu
    except ImportError:
        raise InputError(
            "--mavlink", "the field runtime needs pymavlink: pip install 'simfc[field]'"
        ) from None
    mu.set_dialect("ardupilotmega")
    return mu


def mode_name(mode: int) -> str:
    return MODE_NAMES.get(mode, f"MODE{mode}")


def parse_endpoint(endpoint: str) -> tuple[str, dict[str, Any]]:
    """pymavlink's device string and options for an endpoint (``serial:DEV:BAUD`` -> DEV)."""
    kinds = ("tcp:", "udp:", "udpin:", "udpout:", "serial:")
    if not endpoint.startswith(kinds):
        raise InputError(
            "--mavlink",
            f"expected tcp:HOST:PORT, udpin:, udpout: or serial:DEV:BAUD, got {endpoint!r}",
        )
    if endpoint.startswith("serial:"):
        dev, _, baud = endpoint[len("serial:") :].rpartition(":")
        if not dev or not baud.isdigit():
            raise InputError("--mavlink", f"expected serial:DEVICE:BAUD, got {endpoint!r}")
        return dev, {"baud": int(baud)}
    host_port = endpoint.split(":", 1)[1]
    host, _, port = host_port.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(
            "--mavlink", f"expected {endpoint.split(':')[0]}:HOST:PORT, got {endpoint!r}"
        )
    if endpoint.startswith("udp:"):
        return "udpin:" + host_port, {}
    return endpoint, {}


class VehicleLink:
    """An open MAVLink connection to one autopilot (see the module docstring)."""

    def __init__(
        self,
        conn: Any,
        endpoint: str,
        link_timeout_s: float,
        autopilot: Autopilot | None = None,
    ) -> None:
        self.conn = conn
        self.mav = conn.mav
        self.endpoint = endpoint
        self.link_timeout_s = link_timeout_s
        self.is_tcp = endpoint.startswith("tcp:")
        self.target_system = 0
        self.target_component = 0
        self.mode = -1
        self.armed = False
        self.autopilot = autopilot  # None: detected from the first vehicle heartbeat
        self.heartbeat_autopilot = -1  # the HEARTBEAT's autopilot field (3 ArduPilot, 12 PX4)
        self.fix_type = -1  # GPS_RAW_INT.fix_type (-1: none received; 3: 3-D fix)
        self.sensors_health = -1  # SYS_STATUS.onboard_control_sensors_health (-1: none yet)
        self.home_seen = False  # a HOME_POSITION arrived
        self.local_seen = False  # a LOCAL_POSITION_NED arrived
        self._param_waiters: dict[str, list[asyncio.Future[float]]] = {}
        self.last_heartbeat = -math.inf  # time.monotonic() of the last vehicle heartbeat
        self.lost: asyncio.Future[str] = asyncio.get_running_loop().create_future()
        self._handlers: dict[str, list[Callable[[Any], None]]] = {}
        self._acks: dict[int, asyncio.Future[int]] = {}
        self._heartbeat_seen = asyncio.Event()
        self._changed = asyncio.Event()  # set at every vehicle heartbeat
        self._fd = -1
        self._tasks: list[asyncio.Task[None]] = []
        self._t0 = time.monotonic()
        self.statustext: list[str] = []

    # ------------------------------------------------------------------ opening

    @classmethod
    async def connect(
        cls,
        endpoint: str,
        timeout_s: float = 10.0,
        link_timeout_s: float = 5.0,
        autopilot: Autopilot | None = None,
    ) -> VehicleLink:
        """Open the connection, retrying a refused TCP connection until ``timeout_s``.

        Raises:
            InputError: the endpoint is malformed or cannot be reached in time.
        """
        mu = mavutil()
        device, opts = parse_endpoint(endpoint)
        deadline = time.monotonic() + timeout_s
        while True:
            old = socket.getdefaulttimeout()
            socket.setdefaulttimeout(max(0.1, min(5.0, deadline - time.monotonic())))
            try:
                conn = mu.mavlink_connection(
                    device, source_system=255, source_component=191, retries=0, **opts
                )
                break
            except (OSError, ValueError) as exc:
                reason = getattr(exc, "strerror", None) or str(exc)
                if time.monotonic() + 0.5 > deadline:
                    raise InputError(
                        "--mavlink",
                        f"cannot connect to {endpoint} within {timeout_s:g} s ({reason})",
                    ) from None
            except Exception as exc:  # pyserial's SerialException, missing pyserial
                raise InputError("--mavlink", f"cannot open {endpoint} ({exc})") from None
            finally:
                socket.setdefaulttimeout(old)
            await asyncio.sleep(0.5)
        link = cls(conn, endpoint, link_timeout_s, autopilot)
        link._start()
        return link

    def _start(self) -> None:
        loop = asyncio.get_running_loop()
        self._fd = self.conn.fd if self.conn.fd is not None else self.conn.port.fileno()
        loop.add_reader(self._fd, self._readable)
        self._tasks.append(loop.create_task(self._watchdog()))
        self._tasks.append(loop.create_task(self._own_heartbeat()))

    async def close(self) -> None:
        """Stop reading and close the connection."""
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        if self._fd >= 0:
            asyncio.get_running_loop().remove_reader(self._fd)
            self._fd = -1
        self.conn.close()

    # ------------------------------------------------------------------ reading

    def lose(self, reason: str) -> None:
        """Declare the link lost (the agent stops commanding)."""
        if not self.lost.done():
            self.lost.set_result(reason)
        if self._fd >= 0:
            asyncio.get_running_loop().remove_reader(self._fd)
            self._fd = -1

    def _readable(self) -> None:
        # UDP (PX4's offboard link): every waiting datagram (bounded), not one per loop turn
        for _ in range(1 if self.is_tcp else READ_BATCH):
            if self._fd < 0 or not self._read_once():
                return

    def _read_once(self) -> bool:
        """Read and dispatch what one recv gives; False when nothing more is waiting."""
        try:
            data = self.conn.port.recv(65536) if self.is_tcp else self.conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError as exc:
            self.lose(f"link error ({exc.strerror or exc})")
            return False
        if not data:
            if self.is_tcp:
                self.lose("the vehicle closed the connection")
            return False
        if isinstance(data, str):
            data = data.encode("latin-1")
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # pymavlink raises MAVError on a corrupt stream without robust parsing
            return True
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                continue
            self._dispatch(m)
        return True

    def _dispatch(self, m: Any) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT":
            if m.type in (6, 18, 26) or m.autopilot == 8:  # GCS, onboard controller, gimbal
                return
            if self.target_system == 0:
                self.target_system = m.get_srcSystem()
                self.target_component = m.get_srcComponent()
            elif m.get_srcSystem() != self.target_system:
                return
            self.heartbeat_autopilot = int(m.autopilot)
            if self.autopilot is None:
                self.autopilot = detect(int(m.autopilot))
            self.mode = int(m.custom_mode)
            self.armed = bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self.last_heartbeat = time.monotonic()
            self._heartbeat_seen.set()
            self._changed.set()
            self._changed = asyncio.Event()
        elif kind == "COMMAND_ACK":
            fut = self._acks.get(int(m.command))
            if fut is not None and not fut.done():
                fut.set_result(int(m.result))
        elif kind == "GPS_RAW_INT":
            self.fix_type = int(m.fix_type)
        elif kind == "SYS_STATUS":
            self.sensors_health = int(m.onboard_control_sensors_health)
        elif kind == "HOME_POSITION":
            self.home_seen = True
        elif kind == "LOCAL_POSITION_NED":
            self.local_seen = True
        elif kind == "PARAM_VALUE":
            name = m.param_id if isinstance(m.param_id, str) else bytes(m.param_id).decode()
            for waiter in self._param_waiters.pop(name.rstrip("\x00"), []):
                if not waiter.done():
                    waiter.set_result(float(m.param_value))
        elif kind == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else bytes(m.text).decode(errors="replace")
            self.statustext.append(text.rstrip("\x00"))
            del self.statustext[:-20]
        for handler in self._handlers.get(kind, []):
            handler(m)

    def on(self, kind: str, handler: Callable[[Any], None]) -> None:
        """Call ``handler(msg)`` for every message of type ``kind`` (e.g. GLOBAL_POSITION_INT)."""
        self._handlers.setdefault(kind, []).append(handler)

    async def _watchdog(self) -> None:
        while not self.lost.done():
            await asyncio.sleep(min(0.5, self.link_timeout_s / 4))
            if self._heartbeat_seen.is_set():
                silent = time.monotonic() - self.last_heartbeat
                if silent > self.link_timeout_s:
                    self.lose(f"no heartbeat for {silent:.1f} s")

    async def _own_heartbeat(self) -> None:
        mu = mavutil()
        while not self.lost.done():
            self.mav.heartbeat_send(
                mu.mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mu.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            await asyncio.sleep(1.0)

    # ------------------------------------------------------------------ waiting

    async def _until(self, fut: asyncio.Future[Any] | asyncio.Task[Any], timeout_s: float) -> bool:
        """Wait for ``fut`` or the link's loss; raises :class:`LinkLostError`. False on timeout."""
        done, _ = await asyncio.wait(
            {fut, self.lost}, timeout=timeout_s, return_when="FIRST_COMPLETED"
        )
        if self.lost in done:
            raise LinkLostError(self.lost.result())
        return fut in done

    async def wait_heartbeat(self, timeout_s: float) -> None:
        """Wait for the first vehicle heartbeat.

        Raises:
            InputError: none within ``timeout_s`` (nothing speaks MAVLink there).
        """
        task = asyncio.ensure_future(self._heartbeat_seen.wait())
        try:
            if not await self._until(task, timeout_s):
                raise InputError(
                    "--mavlink", f"no MAVLink heartbeat from {self.endpoint} within {timeout_s:g} s"
                )
        finally:
            task.cancel()

    async def next_heartbeat(self, timeout_s: float) -> bool:
        """Wait for the next vehicle heartbeat; False on timeout."""
        task = asyncio.ensure_future(self._changed.wait())
        try:
            return await self._until(task, timeout_s)
        finally:
            task.cancel()

    async def command(self, command: int, *params: float, timeout_s: float = 1.5) -> int | None:
        """Send a COMMAND_LONG and wait for its COMMAND_ACK; the MAV_RESULT, None on timeout."""
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        fut: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        self._acks[command] = fut
        self.mav.command_long_send(self.target_system, self.target_component, command, 0, *p)
        try:
            if await self._until(fut, timeout_s):
                return fut.result()
            return None
        finally:
            self._acks.pop(command, None)

    # ------------------------------------------------------------------ operations

    async def set_mode(self, mode: int, timeout_s: float = 15.0, retry_s: float = 1.0) -> None:
        """Ask for ``mode`` (MAV_CMD_DO_SET_MODE) until the heartbeat shows it.

        Raises:
            SetupError: not shown within ``timeout_s``. LinkLostError.
        """
        cmd = mavutil().mavlink.MAV_CMD_DO_SET_MODE
        deadline = time.monotonic() + timeout_s
        while self.mode != mode:
            if time.monotonic() > deadline:
                raise SetupError(f"the vehicle did not enter {self.mode_name(mode)} (mode {mode})")
            params = self.flavour.set_mode_params(mode)
            await self.command(cmd, *params, timeout_s=retry_s)
            await self.next_heartbeat(retry_s * 2)

    @property
    def flavour(self) -> Autopilot:
        """The autopilot family (ArduPilot until a heartbeat says otherwise)."""
        return self.autopilot if self.autopilot is not None else detect(self.heartbeat_autopilot)

    def mode_name(self, mode: int | None = None) -> str:
        """The name of ``mode`` (default: the current mode) for this autopilot."""
        mode = self.mode if mode is None else mode
        return "-" if mode < 0 else self.flavour.mode_name(mode)

    async def land(self, timeout_s: float = 15.0, retry_s: float = 1.0) -> None:
        """Land: LAND by DO_SET_MODE on ArduPilot; MAV_CMD_NAV_LAND (21, position NaN: here) on
        PX4, which enters AUTO.LAND. Repeated until the heartbeat shows the land mode.

        Raises:
            SetupError: not shown within ``timeout_s``. LinkLostError.
        """
        ap = self.flavour
        if ap.name != "px4":
            await self.set_mode(ap.land, timeout_s, retry_s)
            return
        cmd = mavutil().mavlink.MAV_CMD_NAV_LAND
        deadline = time.monotonic() + timeout_s
        while self.mode != ap.land:
            if time.monotonic() > deadline:
                raise SetupError("the vehicle did not enter AUTO.LAND")
            nan = math.nan
            await self.command(cmd, 0, 0, 0, nan, nan, nan, nan, timeout_s=retry_s)
            await self.next_heartbeat(retry_s * 2)

    def prearm_missing(self) -> list[str]:
        """What PX4 still lacks before it can arm (empty: ready): a 3-D GNSS fix
        (GPS_RAW_INT), HOME_POSITION, LOCAL_POSITION_NED and the pre-arm check bit of
        SYS_STATUS's sensor health."""
        prearm = int(mavutil().mavlink.MAV_SYS_STATUS_PREARM_CHECK)
        missing = []
        if self.fix_type < 3:
            missing.append("3-D GNSS fix")
        if not self.home_seen:
            missing.append("HOME_POSITION")
        if not self.local_seen:
            missing.append("LOCAL_POSITION_NED")
        if self.sensors_health < 0 or not self.sensors_health & prearm:
            missing.append("pre-arm checks")
        return missing

    async def request_message(self, message_id: int) -> int | None:
        """MAV_CMD_REQUEST_MESSAGE (512): send ``message_id`` once."""
        return await self.command(mavutil().mavlink.MAV_CMD_REQUEST_MESSAGE, message_id)

    async def get_param(self, name: str, timeout_s: float = 1.0, tries: int = 3) -> float | None:
        """PARAM_REQUEST_READ ``name`` (by id, index -1); its PARAM_VALUE, None if unanswered."""
        for _ in range(tries):
            fut: asyncio.Future[float] = asyncio.get_running_loop().create_future()
            self._param_waiters.setdefault(name, []).append(fut)
            self.mav.param_request_read_send(
                self.target_system, self.target_component, name.encode(), -1
            )
            if await self._until(fut, timeout_s):
                return fut.result()
        return None

    async def set_param(
        self, name: str, value: float, timeout_s: float = 1.0, tries: int = 3
    ) -> float | None:
        """PARAM_SET ``name`` (REAL32) until the PARAM_VALUE echo; the value the vehicle holds
        now (None if it never answered)."""
        real32 = int(mavutil().mavlink.MAV_PARAM_TYPE_REAL32)
        for _ in range(tries):
            fut: asyncio.Future[float] = asyncio.get_running_loop().create_future()
            self._param_waiters.setdefault(name, []).append(fut)
            self.mav.param_set_send(
                self.target_system, self.target_component, name.encode(), float(value), real32
            )
            if await self._until(fut, timeout_s) and abs(fut.result() - value) <= 1e-3 * max(
                1.0, abs(value)
            ):
                return fut.result()
        return await self.get_param(name, timeout_s, 1)

    async def arm(
        self, timeout_s: float = 120.0, retry_s: float = 1.0, log: Callable[[str], None] = print
    ) -> int:
        """Arm, retrying while the autopilot refuses (pre-arm checks); returns the attempts.

        Raises:
            SetupError: still refused after ``timeout_s``. LinkLostError.
        """
        cmd = mavutil().mavlink.MAV_CMD_COMPONENT_ARM_DISARM
        deadline = time.monotonic() + timeout_s
        attempts = 0
        while not self.armed:
            if time.monotonic() > deadline:
                why = self.statustext[-1] if self.statustext else "no reason given"
                raise SetupError(f"arming refused for {timeout_s:g} s ({why})")
            attempts += 1
            result = await self.command(cmd, 1.0, 0.0, timeout_s=retry_s)
            if result == 0:
                await self.next_heartbeat(retry_s * 3)
                continue
            why = self.statustext[-1] if self.statustext else ""
            name = RESULT_NAMES.get(result, "?") if result is not None else "no ACK"
            log(f"arming refused: {name} {why}".rstrip())
            await asyncio.sleep(retry_s)
        return attempts

    async def takeoff(
        self, altitude_m: float, timeout_s: float = 10.0, retry_s: float = 1.0
    ) -> None:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above home, until accepted.

        Raises:
            SetupError: refused until ``timeout_s``. LinkLostError.
        """
        cmd = mavutil().mavlink.MAV_CMD_NAV_TAKEOFF
        deadline = time.monotonic() + timeout_s
        while True:
            result = await self.command(
                cmd, 0, 0, 0, math.nan, math.nan, math.nan, altitude_m, timeout_s=retry_s
            )
            if result == 0:
                return
            if time.monotonic() > deadline or not self.armed:
                name = RESULT_NAMES.get(result, "no ACK") if result is not None else "no ACK"
                raise SetupError(f"take-off refused ({name})")
            await asyncio.sleep(retry_s)

    async def request_interval(self, message_id: int, interval_s: float) -> int | None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: stream ``message_id`` every ``interval_s`` (vehicle s)."""
        cmd = mavutil().mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
        return await self.command(cmd, message_id, interval_s * 1e6)

    def send_velocity(self, v_enu: tuple[float, float, float]) -> None:
        """A velocity setpoint (east, north, up; m/s) as SET_POSITION_TARGET_LOCAL_NED."""
        ve, vn, vu = v_enu
        self.mav.set_position_target_local_ned_send(
            int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF,
            self.target_system,
            self.target_component,
            MAV_FRAME_LOCAL_NED,
            VELOCITY_ONLY,
            0.0,
            0.0,
            0.0,
            vn,
            ve,
            -vu,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )

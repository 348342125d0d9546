"""Serving a :class:`~simfc.field.vehicle_sim.VehicleSim` over MAVLink on its own clock.

:class:`VehicleServer` listens on ``tcpin:HOST:PORT`` as an ArduPilot SITL instance's first
serial port does (``5760 + 10 i``); :class:`UdpVehicleServer` talks as PX4 SITL's offboard
link does (datagrams to ``14540 + i`` from ``14580 + i``). Both step the simulated vehicle
every ``dt / speed`` wall seconds (:meth:`_Clocked.run`).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from typing import TYPE_CHECKING, Any

from simfc.field import vehicle as v

if TYPE_CHECKING:
    from simfc.field.vehicle_sim import VehicleSim

MAX_LAG_S = 1.0  # wall s the vehicle clock may fall behind before it slows down instead
CATCH_UP_S = 0.2  # vehicle s run back to back, at most, before reading MAVLink again


class _Clocked:
    """Runs a :class:`VehicleSim` on its sped-up clock; subclasses carry the MAVLink."""

    sim: VehicleSim
    stopped: asyncio.Event

    def _after_steps(self) -> None:
        """Called after each batch of physics steps."""

    async def run(self, duration_s: float | None = None) -> None:
        """Fly in (sped-up) real time until :attr:`stopped` is set or ``duration_s`` of vehicle
        time has passed.

        A step is due every ``dt / speed`` wall seconds. When the process falls behind (a busy
        machine), due steps run back to back for at most :data:`CATCH_UP_S` of vehicle time and
        the loop then yields, so the companion's commands are read even while catching up (a
        loop that only yielded when it was ahead of time starved its own MAVLink reader:
        requests went unanswered for as long as the machine was busy). The batch is short in
        vehicle time, well below the set-point time-outs (PX4's COM_OF_LOSS_T 1 s, ArduPilot's
        GUID_TIMEOUT 3 s): a batch of 1 s could end OFFBOARD on a busy machine although the
        companion had streamed on time. Beyond :data:`MAX_LAG_S` behind, the vehicle clock
        slows down rather than races.
        """
        loop = asyncio.get_running_loop()
        period = self.sim.dt / self.sim.speed
        batch = max(1, int(CATCH_UP_S / self.sim.dt + 1e-9))
        start = loop.time()
        k = 0
        while not self.stopped.is_set():
            if duration_s is not None and self.sim.t >= duration_s:
                break
            now = loop.time()
            owed = int((now - start) / period) - k
            if owed <= 0:
                await asyncio.sleep(start + (k + 1) * period - now)
                continue
            if owed * period > MAX_LAG_S:
                start += owed * period - MAX_LAG_S
                owed = max(1, int(MAX_LAG_S / period))
            for _ in range(min(owed, batch)):
                k += 1
                self.sim.step()
                self.sim.emit()
            self._after_steps()
            await asyncio.sleep(0)


class VehicleServer(_Clocked):
    """Serves one :class:`VehicleSim` on ``tcpin:HOST:PORT``, one client at a time."""

    def __init__(self, sim: VehicleSim, host: str, port: int) -> None:
        self.sim = sim
        self.endpoint = f"tcpin:{host}:{port}"
        self.conn: Any = None
        self.client: socket.socket | None = None
        self.client_fd = -1
        self.stopped = asyncio.Event()

    def open(self) -> None:
        """Listen (raises OSError if the port is taken)."""
        self.conn = v.mavutil().mavlink_connection(
            self.endpoint, source_system=self.sim.index + 1, source_component=1
        )
        self.sim.mav = self.conn.mav
        asyncio.get_running_loop().add_reader(self.conn.listen.fileno(), self._accept)

    def _accept(self) -> None:
        try:
            sock, _ = self.conn.listen.accept()
        except (BlockingIOError, InterruptedError):
            return
        self._drop_client()
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = self.conn.port = sock
        self.client_fd = self.conn.fd = sock.fileno()
        asyncio.get_running_loop().add_reader(self.client_fd, self._readable)

    def _drop_client(self) -> None:
        if self.client is not None:
            asyncio.get_running_loop().remove_reader(self.client_fd)
            self.client.close()
            self.client = self.conn.port = None
            self.client_fd = -1

    def _readable(self) -> None:
        assert self.client is not None
        try:
            data = self.client.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop_client()  # the companion went away; wait for the next one
            return
        for m in self.sim.mav.parse_buffer(data) or []:
            if m.get_type() != "BAD_DATA":
                self.sim.handle(m)

    def _after_steps(self) -> None:
        if self.client is not None and self.conn.port is not self.client:
            self._drop_client()  # pymavlink closed it on a failed write

    def close(self) -> None:
        loop = asyncio.get_running_loop()
        if self.conn is not None:
            self._drop_client()
            loop.remove_reader(self.conn.listen.fileno())
            self.conn.listen.close()
            self.conn = None


class _UdpOut:
    """The ``file`` of a pymavlink ``MAVLink`` object that sends each frame as a datagram."""

    def __init__(self, sock: socket.socket, addr: tuple[str, int]) -> None:
        self.sock, self.addr = sock, addr

    def write(self, buf: bytes) -> None:
        with contextlib.suppress(OSError):  # nobody listening yet (ICMP unreachable), buffer full
            self.sock.sendto(buf, self.addr)


class UdpVehicleServer(_Clocked):
    """Serves one vehicle the way PX4 SITL's offboard link does: datagrams to
    ``HOST:send_port`` (``14540 + i``) from a socket bound to ``HOST:listen_port``
    (``14580 + i``); a companion listens with ``udpin:HOST:send_port``."""

    def __init__(self, sim: VehicleSim, host: str, send_port: int, listen_port: int) -> None:
        self.sim = sim
        self.host, self.send_port, self.listen_port = host, send_port, listen_port
        self.endpoint = f"udp:{host}:{listen_port} -> {host}:{send_port}"
        self.sock: socket.socket | None = None
        self.stopped = asyncio.Event()

    def open(self) -> None:
        """Bind (raises OSError if the port is taken)."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self.listen_port))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        self.sock = sock
        mavlink = v.mavutil().mavlink
        self.sim.mav = mavlink.MAVLink(
            _UdpOut(sock, (self.host, self.send_port)),
            srcSystem=self.sim.index + 1,
            srcComponent=1,
        )
        asyncio.get_running_loop().add_reader(sock.fileno(), self._readable)

    def _readable(self) -> None:
        assert self.sock is not None
        for _ in range(256):  # bounded: the rest waits for the next callback
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue  # ICMP errors of earlier sends
            for m in self.sim.mav.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    self.sim.handle(m)

    def close(self) -> None:
        if self.sock is not None:
            asyncio.get_running_loop().remove_reader(self.sock.fileno())
            self.sock.close()
            self.sock = None


async def serve(sim: VehicleSim, host: str, port: int, stop: asyncio.Event | None = None) -> None:
    """Run ``sim`` on ``tcpin:host:port`` until ``stop`` is set."""
    server = VehicleServer(sim, host, port)
    if stop is not None:
        server.stopped = stop
    server.open()
    try:
        await server.run()
    finally:
        server.close()

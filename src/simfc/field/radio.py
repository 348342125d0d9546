"""The field radio: signed datagrams over UDP, and where each frame's RSS comes from.

Transport (``--radio udp://HOST:PORT[?iface=ADDR&ttl=N]``):

- HOST a multicast group (224.0.0.0/4): every agent binds PORT, joins the group on the
  interface ``iface`` (an address of it; default any) and sends every message to the group,
  time-to-live ``ttl`` (default 1: one hop, the swarm's own radio network); a receiver keeps
  what is meant for it (:meth:`~simfc.field.core.AgentCore.intended`).
- HOST a unicast address: the agent binds HOST:PORT and sends each message to each of its
  receivers at the addresses of a peer list (``--peers FILE``: JSON mapping every UAV id of
  the scenario to ``"host:port"``), the layout ``simfc swarm up`` writes for loopback runs.

Every datagram is authenticated by :class:`~simfc.field.wire.Verifier` before anything else
looks at it; a bad one is counted and dropped, never raised.

RSS of a received frame (``--rss``): ``iw`` reads the Wi-Fi interface's station table
(``iw dev IFACE station dump``, Linux) once a second, matching the sender's IP address to its
MAC address through ``/proc/net/arp``; ``model`` applies the scenario's path loss
(:func:`simfc.network.propagation.rss_dbm`, ``sensing.rss`` A and q, shadowing drawn per frame)
to the GNSS distance between the receiver and the sender's reported position; ``auto`` is
``iw`` on the first Wi-Fi interface if there is one and ``iw`` is installed (and the radio is
not on the loopback network), else ``model``.
Either way the samples feed the simulator's sensing path (EWMA, eq. (11) ranging, eq. (12)
threat set).
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import math
import re
import shutil
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np

from simfc.errors import InputError
from simfc.field.wire import Message, Verifier
from simfc.network.propagation import BAND_2G4, rss_dbm
from simfc.scenario import RssSection
from simfc.swarm import Hierarchy

Address = tuple[str, int]


@dataclass(frozen=True)
class RadioSpec:
    """A parsed ``--radio`` URL."""

    host: str
    port: int
    iface: str = "0.0.0.0"
    ttl: int = 1

    @property
    def multicast(self) -> bool:
        return ipaddress.ip_address(self.host).is_multicast

    @classmethod
    def parse(cls, url: str) -> RadioSpec:
        """Parse ``udp://HOST:PORT[?iface=ADDR&ttl=N]`` (HOST an IPv4 address).

        Raises:
            InputError: naming ``--radio`` and what is wrong.
        """
        parts = urlsplit(url)
        try:
            port = parts.port
            host = parts.hostname or ""
            ipaddress.IPv4Address(host)
        except ValueError:
            raise InputError("--radio", f"expected udp://IPV4:PORT, got {url!r}") from None
        if parts.scheme != "udp" or port is None:
            raise InputError("--radio", f"expected udp://IPV4:PORT, got {url!r}")
        query = parse_qs(parts.query)
        unknown = set(query) - {"iface", "ttl"}
        if unknown:
            raise InputError("--radio", f"unknown option {sorted(unknown)[0]!r} in {url!r}")
        iface = query.get("iface", ["0.0.0.0"])[-1]
        try:
            ipaddress.IPv4Address(iface)
            ttl = int(query.get("ttl", ["1"])[-1])
        except ValueError:
            raise InputError("--radio", f"bad iface or ttl in {url!r}") from None
        return cls(host, port, iface, ttl)


def load_peers(path: str | Path, hierarchy: Hierarchy) -> dict[int, Address]:
    """The peer list: a JSON object mapping every UAV id to ``"host:port"``.

    Raises:
        InputError: unreadable, not that shape, or an id missing or unknown.
    """
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InputError("--peers", f"cannot read {path} ({exc})") from None
    if not isinstance(raw, dict):
        raise InputError("--peers", f"{path} must map UAV ids to 'host:port'")
    peers: dict[int, Address] = {}
    for uid, addr in raw.items():
        host, _, port = str(addr).rpartition(":")
        if uid not in hierarchy.ids or not host or not port.isdigit():
            raise InputError("--peers", f"bad entry {uid!r}: {addr!r} in {path}")
        peers[hierarchy.ids.index(uid)] = (host, int(port))
    missing = [u for k, u in enumerate(hierarchy.ids) if k not in peers]
    if missing:
        raise InputError("--peers", f"{path} has no address for {', '.join(missing)}")
    return peers


@dataclass
class Datagram:
    """An accepted message with where and when it arrived (wall clock)."""

    msg: Message
    addr: Address
    unix_us: int
    mono: float


READ_BATCH = 256  # datagrams read per readiness of the socket, at most


class Radio:
    """One agent's radio: sends encoded datagrams, delivers verified messages.

    The socket is read with ``loop.add_reader``, every waiting datagram at once (up to
    :data:`READ_BATCH`): asyncio's datagram transport reads one datagram per turn of the event
    loop, so an agent whose turns were long (a burst of MAVLink after a stall, on a busy
    machine) received a few datagrams a second while its peers sent tens: the socket buffer
    overflowed and what was read was older than the verifier's ``max_age_s`` (most pings lost,
    followers that never heard their leader).
    """

    def __init__(
        self,
        spec: RadioSpec,
        verifier: Verifier,
        peers: dict[int, Address] | None,
        on_message: Callable[[Datagram], None],
    ) -> None:
        self.spec = spec
        self.verifier = verifier
        self.peers = peers or {}
        self.on_message = on_message
        self.sock: socket.socket | None = None
        self.sent = 0
        self.send_errors = 0

    @classmethod
    async def open(
        cls,
        spec: RadioSpec,
        verifier: Verifier,
        peers: dict[int, Address] | None,
        on_message: Callable[[Datagram], None],
    ) -> Radio:
        """Bind and (multicast) join.

        Raises:
            InputError: a unicast radio without peers, or the address cannot be bound.
        """
        if not spec.multicast and not peers:
            raise InputError("--peers", "a unicast --radio needs a peer list (--peers FILE)")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if spec.multicast:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind(("", spec.port))
                mreq = struct.pack(
                    "4s4s", socket.inet_aton(spec.host), socket.inet_aton(spec.iface)
                )
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
                sock.setsockopt(
                    socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(spec.iface)
                )
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, spec.ttl)
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            else:
                sock.bind((spec.host, spec.port))
        except OSError as exc:
            sock.close()
            raise InputError(
                "--radio", f"cannot use udp://{spec.host}:{spec.port} ({exc.strerror or exc})"
            ) from None
        sock.setblocking(False)
        radio = cls(spec, verifier, peers, on_message)
        radio.sock = sock
        asyncio.get_running_loop().add_reader(sock.fileno(), radio._readable)
        return radio

    def _readable(self) -> None:
        if self.sock is None:
            return
        for _ in range(READ_BATCH):  # bounded: the rest on the next turn
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.error_received(exc)
                continue
            self.datagram_received(data, addr)

    def datagram_received(self, data: bytes, addr: Address) -> None:
        now = time.time()
        msg = self.verifier.accept(data, int(now * 1e6))
        if msg is not None:
            self.on_message(Datagram(msg, addr, int(now * 1e6), time.monotonic()))

    def error_received(self, exc: Exception) -> None:
        self.send_errors += 1  # e.g. ICMP port unreachable from a peer that is down

    def send(self, data: bytes, recipients: list[int]) -> None:
        """Send ``data`` to the swarm indices ``recipients`` (multicast: once, to the group)."""
        if self.sock is None:
            return
        if self.spec.multicast:
            self._sendto(data, (self.spec.host, self.spec.port))
            return
        for k in recipients:
            addr = self.peers.get(k)
            if addr is not None:
                self._sendto(data, addr)

    def _sendto(self, data: bytes, addr: Address) -> None:
        assert self.sock is not None
        try:
            self.sock.sendto(data, addr)
        except OSError as exc:  # the send buffer is full (dropped, as on air), a peer down
            self.error_received(exc)
            return
        self.sent += 1

    def close(self) -> None:
        if self.sock is not None:
            asyncio.get_running_loop().remove_reader(self.sock.fileno())
            self.sock.close()
            self.sock = None


# --------------------------------------------------------------------------- RSS


@dataclass
class ModelRss:
    """RSS from the scenario's path loss at the GNSS distance (dBm), with shadowing."""

    rss: RssSection
    rng: np.random.Generator

    def sample(self, band: int, distance_m: float, addr: Address) -> float:
        A = self.rss.A_2g4_dbm if band == BAND_2G4 else self.rss.A_5g_dbm
        value = float(rss_dbm(np.array([distance_m]), A, self.rss.q)[0])
        if self.rss.shadowing_sigma_db > 0:
            value += self.rss.shadowing_sigma_db * float(self.rng.standard_normal())
        return value


_STATION = re.compile(r"^Station\s+([0-9a-fA-F:]{17})", re.MULTILINE)
_SIGNAL = re.compile(r"^\s*signal:\s*(-?\d+)", re.MULTILINE)


def parse_station_dump(text: str) -> dict[str, float]:
    """``{mac: signal_dbm}`` from ``iw dev IFACE station dump`` output."""
    out: dict[str, float] = {}
    starts = [(m.start(), m.group(1).lower()) for m in _STATION.finditer(text)]
    for k, (at, mac) in enumerate(starts):
        end = starts[k + 1][0] if k + 1 < len(starts) else len(text)
        sig = _SIGNAL.search(text, at, end)
        if sig:
            out[mac] = float(sig.group(1))
    return out


def parse_proc_arp(text: str, iface: str | None = None) -> dict[str, str]:
    """``{ip: mac}`` from ``/proc/net/arp`` (complete entries, optionally of one device)."""
    out: dict[str, str] = {}
    for line in text.splitlines()[1:]:
        cols = line.split()
        if len(cols) >= 6 and cols[2] != "0x0" and (iface is None or cols[5] == iface):
            out[cols[0]] = cols[3].lower()
    return out


@dataclass
class StationDumpRss:
    """RSS of each sender from the Wi-Fi driver's station table (Linux ``iw``)."""

    iface: str
    signal: dict[str, float] = field(default_factory=dict)
    arp: dict[str, str] = field(default_factory=dict)
    refreshed: float = -math.inf

    async def refresh(self) -> None:
        """Read the station table and the ARP table (at most once a second)."""
        if time.monotonic() - self.refreshed < 1.0:
            return
        self.refreshed = time.monotonic()
        proc = await asyncio.create_subprocess_exec(
            "iw",
            "dev",
            self.iface,
            "station",
            "dump",
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.DEVNULL,
        )
        out, _ = await proc.communicate()
        self.signal = parse_station_dump(out.decode(errors="replace"))
        try:
            self.arp = parse_proc_arp(Path("/proc/net/arp").read_text(), self.iface)
        except OSError:
            self.arp = {}

    def sample(self, band: int, distance_m: float, addr: Address) -> float:
        mac = self.arp.get(addr[0])
        return self.signal.get(mac, math.nan) if mac else math.nan


def wifi_interfaces() -> list[str]:
    """The Wi-Fi interfaces (Linux sysfs), if ``iw`` is installed to read them."""
    if shutil.which("iw") is None:
        return []
    return sorted(p.parent.name for p in Path("/sys/class/net").glob("*/wireless"))


def rss_interface(rss: str, radio: RadioSpec) -> str | None:
    """The Wi-Fi interface to read RSS from, or None for the path-loss model.

    ``iw:IFACE``: that interface; ``model``: none; ``auto``: the first Wi-Fi interface (with
    ``iw`` installed), unless the radio runs on the loopback network.
    """
    if rss.startswith("iw:"):
        return rss.removeprefix("iw:")
    if rss != "auto" or radio.host.startswith("127.") or radio.iface.startswith("127."):
        return None
    return next(iter(wifi_interfaces()), None)

"""The network interface: this step's messages in, the deliveries that are due out.

A backend is built once per run by ``factory(scenario, hierarchy, rng)`` and then, every control
period, given the period's :class:`Transmissions` and the UAVs' positions; it returns the
:class:`Deliveries` that arrive within the period. Messages are arrays, one row per message (a
broadcast is one row, one transmission, with several receivers listed in ``rx_msg``/``rx_dst``),
so a backend processes a step with vectorised operations. Message contents stay with the sender
side (the protocol keeps them by ``msg_id``); a backend moves identifiers, sizes and times, and
reports the RSS of the frame that reached each receiver on its last hop.

The radio topology of the paper (Sec. V-A) is fixed by the hierarchy: layer-1 UAVs share the
2.4 GHz ad hoc backbone; each leader runs a 5 GHz access point for its own followers, who are
its stations; a deeper follower is a station of its leader and the AP of its own followers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class MsgKind(IntEnum):
    """Message types. STATUS, LOCATION and BEACON are SIMFC's control messages (ACM)."""

    STATUS = 1  # leader -> its followers: position, velocity, omega, time stamp (Algorithm 2)
    LOCATION = 2  # follower -> each node of its threat set (Algorithm 2, every T1)
    BEACON = 3  # follower -> its cluster, broadcast presence (lets siblings range it by RSS)
    PING_REQUEST = 4  # PingAll application
    PING_REPLY = 5
    ROUTING = 6  # OLSR-like HELLO / TC (counted apart from control messages)
    ELECT = 7  # a successor -> its cluster, its old and its new leader (re-election)
    STATUS_REQUEST = 8  # follower -> its leader: no status for T22 + status_request_s


CONTROL_KINDS = (
    MsgKind.STATUS,
    MsgKind.LOCATION,
    MsgKind.BEACON,
    MsgKind.ELECT,
    MsgKind.STATUS_REQUEST,
)


def _i64(n: int = 0) -> IntArray:
    return np.zeros(n, dtype=np.int64)


@dataclass(frozen=True)
class Transmissions:
    """One control period's outgoing messages.

    Attributes:
        msg_id: ``(m,)`` unique over the run.
        src: ``(m,)`` sending UAV.
        kind: ``(m,)`` :class:`MsgKind` values.
        size_bytes: ``(m,)`` UDP payload size.
        t_sent: ``(m,)`` time the message is handed to the network (s).
        broadcast: ``(m,)`` one link-layer broadcast to all receivers (no ACK, no retry);
            False: a unicast per receiver, routed.
        rx_msg: ``(r,)`` row (index into the arrays above) of each intended reception.
        rx_dst: ``(r,)`` the receiving UAV of that reception.
    """

    msg_id: IntArray = field(default_factory=_i64)
    src: IntArray = field(default_factory=_i64)
    kind: IntArray = field(default_factory=_i64)
    size_bytes: IntArray = field(default_factory=_i64)
    t_sent: FloatArray = field(default_factory=lambda: np.zeros(0))
    broadcast: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    rx_msg: IntArray = field(default_factory=_i64)
    rx_dst: IntArray = field(default_factory=_i64)

    @property
    def m(self) -> int:
        return len(self.msg_id)

    @staticmethod
    def concat(parts: list[Transmissions]) -> Transmissions:
        """All the parts as one table (``rx_msg`` re-indexed)."""
        parts = [p for p in parts if p.m]
        if not parts:
            return Transmissions()
        offsets = np.cumsum([0] + [p.m for p in parts[:-1]])
        return Transmissions(
            msg_id=np.concatenate([p.msg_id for p in parts]),
            src=np.concatenate([p.src for p in parts]),
            kind=np.concatenate([p.kind for p in parts]),
            size_bytes=np.concatenate([p.size_bytes for p in parts]),
            t_sent=np.concatenate([p.t_sent for p in parts]),
            broadcast=np.concatenate([p.broadcast for p in parts]),
            rx_msg=np.concatenate([p.rx_msg + o for p, o in zip(parts, offsets, strict=True)]),
            rx_dst=np.concatenate([p.rx_dst for p in parts]),
        )


@dataclass(frozen=True)
class Deliveries:
    """Receptions that arrived within the period.

    Attributes:
        msg_id: ``(d,)`` the delivered message.
        dst: ``(d,)`` the UAV that received it.
        t_arrive: ``(d,)`` arrival time (s).
        hop_src: ``(d,)`` the UAV whose frame reached ``dst`` on the last hop (the sender for
            one-hop messages, a relay otherwise).
        rss_dbm: ``(d,)`` received signal strength of that last-hop frame (dBm).
    """

    msg_id: IntArray = field(default_factory=_i64)
    dst: IntArray = field(default_factory=_i64)
    t_arrive: FloatArray = field(default_factory=lambda: np.zeros(0))
    hop_src: IntArray = field(default_factory=_i64)
    rss_dbm: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def d(self) -> int:
        return len(self.msg_id)


class NetworkBackend(Protocol):
    """What every backend implements."""

    def step(self, t: float, dt: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        """Take the messages sent in ``[t, t + dt)``, return those arriving in it.

        ``pos`` is every UAV's true position ``(n, 3)`` during the period. Messages not yet
        arrived stay inside the backend and come out of a later call.
        """
        ...

    def stats(self) -> dict[str, Any]:
        """Counters for ``metrics.json`` (routing packets, drops by cause, ...)."""
        ...

    def close(self) -> None:
        """Release resources (a no-op for in-process models)."""
        ...

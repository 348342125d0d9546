"""The messaging core: who sends what to whom, for the simulator (all rows) and a field agent.

A *messaging policy*, named by :attr:`~simfc.controllers.ControllerSpec.messaging`, turns the
protocol timers (:mod:`simfc.protocol`) into this period's :class:`Addressed` messages:

- ``"simfc"``, :class:`Algorithm2` (Sec. IV-B): a leader's STATUS to its followers at T21/T22
  or at once on a state change; a follower's LOCATION to each node of its threat set every T1
  (with the layer separation scheme one broadcast frame to those on its channel);
  its presence BEACON to the UAVs on its channel every ``beacon_s`` while someone needs it,
  else once every idle period (:func:`simfc.protocol.follower_step`); a follower's
  STATUS_REQUEST to its leader when its last status is late (:func:`simfc.protocol.request_step`);
- ``"broadcast"``, :class:`PeriodicBroadcast` (the paper's reference [24]): every UAV, every
  T1 from take-off, its full state to its followers and the UAVs on its channel.

Who hears a broadcast frame is one rule, :meth:`Addressing.channel_pairs`: UAVs sharing the
sender's uplink channel (and its leader, for sibling-scoped controllers). The simulator offers
it the true pairs within the neighbour list's cutoff (the UAVs a frame is evaluated at); a field
agent offers every UAV of the swarm.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from simfc import protocol, separation
from simfc.network.base import MsgKind
from simfc.network.topology import RadioTopology
from simfc.protocol import Periods, ProtocolState
from simfc.scenario import ProtocolSection
from simfc.swarm import Hierarchy
from simfc.vec import unique_ints

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Addressing:
    """What addressing needs to know of the swarm.

    Attributes:
        hierarchy: the (combined) hierarchy. topology: its radio links.
        neighbors: the controller's neighbour scope (``"siblings"`` or ``"all"``).
        leader, has_leader: ``(n,)`` each UAV's leader and whether it has one.
        scope: the separation scheme's ``flocking.threat_scope`` (:mod:`simfc.separation`).
        replaced: ``(n,)`` the leader each UAV took over from (-1: none; None: no election
            yet): a successor's status also goes to it, so that it can rejoin
            (:mod:`simfc.election`).
    """

    hierarchy: Hierarchy
    topology: RadioTopology
    neighbors: str
    leader: IntArray
    has_leader: BoolArray
    scope: str = "siblings"
    replaced: IntArray | None = None

    @classmethod
    def build(
        cls, hierarchy: Hierarchy, topology: RadioTopology, neighbors: str, scope: str
    ) -> Addressing:
        return cls(
            hierarchy, topology, neighbors, hierarchy.leader_of(), hierarchy.parent >= 0, scope
        )

    def channel_pairs(self, pi: IntArray, pj: IntArray) -> tuple[IntArray, IntArray]:
        """The candidate pairs ``(i, j)`` (both directions) whose members hear each other's
        broadcast frames (:func:`separation.hears_beacon`): same uplink channel, and under the
        paper's scheme same leader for sibling controllers."""
        same = separation.hears_beacon(
            self.hierarchy, self.topology.uplink_channel, self.neighbors, self.scope, pi, pj
        )
        return np.concatenate([pi[same], pj[same]]), np.concatenate([pj[same], pi[same]])


@dataclass(frozen=True)
class Addressed:
    """One kind of this period's messages as sender->receiver pairs, in sending order.

    Attributes:
        kind: the message type. broadcast: sent as link-layer broadcast frames (else routed
            unicasts). to_channel: meant for whoever hears the sender's channel (a beacon, a
            baseline's state broadcast), not for named receivers. src, dst: ``(m,)`` the
            pairs; ``src == dst`` marks a frame that goes on the air with nobody to hear it.
        senders: the UAVs that send (for counting).
    """

    kind: MsgKind
    broadcast: bool
    to_channel: bool
    src: IntArray
    dst: IntArray
    senders: IntArray


Due = dict[MsgKind, BoolArray]
"""Which rows' timers fired, by message kind (rows: the UAVs the timers are for)."""


class MessagingPolicy(Protocol):
    """A message pattern: Algorithm 2, or a baseline's. ``due`` runs on any rows (all UAVs in
    the simulator, one in a field agent); ``address`` names senders and receivers."""

    name: ClassVar[str]

    def start(self, st: ProtocolState) -> ProtocolState:
        """The timers at take-off, from :func:`simfc.protocol.init`'s."""
        ...

    def due(
        self,
        periods: Periods,
        section: ProtocolSection,
        st: ProtocolState,
        t: float,
        speed: FloatArray,
        omega: FloatArray,
        manoeuvring: BoolArray | None = None,
        needed: BoolArray | None = None,
        status_age: FloatArray | None = None,
        pos: FloatArray | None = None,
        vel: FloatArray | None = None,
    ) -> tuple[ProtocolState, Due]:
        """The timers after ``t`` and which rows send what at ``t``.

        Args:
            speed, omega: the rows' horizontal speed and turn rate (for the leaders' rule).
            manoeuvring: rows flying off their leader's velocity or with a threat (the layer
                separation scheme beacons them faster; None: never).
            needed: rows whose presence beacon someone needs now
                (:func:`simfc.separation.beacon_needed`; None: every row's).
            status_age: the age of each row's leader's last status (NaN: no leader; None:
                nobody asks for one, :func:`simfc.protocol.request_step`).
            pos, vel: ``(n, 3)`` the rows' position estimates and velocities, what a status
                carries (for the leaders' drift test, :func:`simfc.protocol.leader_step`;
                None: no drift test).
        """
        ...

    def address(
        self,
        due: Due,
        addressing: Addressing,
        threat: tuple[IntArray, IntArray],
        candidates: tuple[IntArray, IntArray],
        rows: IntArray | None = None,
    ) -> list[Addressed]:
        """The due messages as sender->receiver pairs.

        Args:
            threat: the threat-set pairs ``(i, j)`` (where locations go).
            candidates: pairs ``(i, j)``, one direction each, that a broadcast may reach.
            rows: the UAV of each row of ``due`` (None: every UAV, in order).
        """
        ...


def _spread(mask: BoolArray, rows: IntArray | None, n: int) -> BoolArray:
    """A rows' mask as one over every UAV (False elsewhere)."""
    if rows is None:
        return mask
    out = np.zeros(n, dtype=bool)
    out[rows] = mask
    return out


def _with_lonely(
    senders: IntArray, ci: IntArray, cj: IntArray, fire: BoolArray
) -> tuple[IntArray, IntArray]:
    """Broadcast pairs of the firing senders; a sender nobody hears still puts its frame on
    the air (a pair to itself)."""
    sel = fire[ci]
    heard = np.zeros(len(fire), dtype=bool)  # (np.setdiff1d by a mask over the UAVs)
    heard[ci[sel]] = True
    s = unique_ints(senders)
    lonely = s[~heard[s]]
    return np.concatenate([ci[sel], lonely]), np.concatenate([cj[sel], lonely])


class Algorithm2:
    """SIMFC's Algorithm 2: adaptive leader period, threat-set gating, presence beacons."""

    name: ClassVar[str] = "simfc"

    def start(self, st: ProtocolState) -> ProtocolState:
        return st

    def due(
        self,
        periods: Periods,
        section: ProtocolSection,
        st: ProtocolState,
        t: float,
        speed: FloatArray,
        omega: FloatArray,
        manoeuvring: BoolArray | None = None,
        needed: BoolArray | None = None,
        status_age: FloatArray | None = None,
        pos: FloatArray | None = None,
        vel: FloatArray | None = None,
    ) -> tuple[ProtocolState, Due]:
        st, status = protocol.leader_step(periods, section, st, t, speed, omega, pos, vel)
        st, loc, bea = protocol.follower_step(periods, section, st, t, manoeuvring, needed)
        due = {MsgKind.STATUS: status, MsgKind.LOCATION: loc, MsgKind.BEACON: bea}
        if status_age is not None:
            st, due[MsgKind.STATUS_REQUEST] = protocol.request_step(
                periods, section, st, t, status_age
            )
        return st, due

    def address(
        self,
        due: Due,
        addressing: Addressing,
        threat: tuple[IntArray, IntArray],
        candidates: tuple[IntArray, IntArray],
        rows: IntArray | None = None,
    ) -> list[Addressed]:
        h, has_leader = addressing.hierarchy, addressing.has_leader
        status = _spread(due[MsgKind.STATUS], rows, h.n)
        loc = _spread(due[MsgKind.LOCATION], rows, h.n) & has_leader
        bea = _spread(due[MsgKind.BEACON], rows, h.n) & has_leader
        out: list[Addressed] = []
        c = np.flatnonzero(has_leader & status[addressing.leader])
        src, dst = h.parent[c], c
        if addressing.replaced is not None:  # a successor's status reaches the leader it replaced
            s = np.flatnonzero(status & (addressing.replaced >= 0))
            src, dst = np.concatenate([src, s]), np.concatenate([dst, addressing.replaced[s]])
        if len(src):
            out.append(Addressed(MsgKind.STATUS, True, False, src, dst, np.flatnonzero(status)))
        ti, tj = threat
        sel = loc[ti]
        if np.any(sel):
            si, sj = ti[sel], tj[sel]
            if addressing.scope == "layer":
                # the layer scheme: a threat on one's own channel is in radio range, so one
                # broadcast frame reaches them all (a routed unicast to each, through the
                # hierarchy, loaded the backbone; see docs/model.md); the others by unicast
                up = addressing.topology.uplink_channel
                here = up[si] == up[sj]
                if np.any(here):
                    out.append(
                        Addressed(
                            MsgKind.LOCATION, True, False, si[here], sj[here], unique_ints(si[here])
                        )
                    )
                si, sj = si[~here], sj[~here]
            if len(si):
                out.append(Addressed(MsgKind.LOCATION, False, False, si, sj, si))
        senders = np.flatnonzero(bea)
        if len(senders):
            ci, cj = addressing.channel_pairs(*candidates)
            s_all, r_all = _with_lonely(senders, ci, cj, bea)
            out.append(Addressed(MsgKind.BEACON, True, True, s_all, r_all, senders))
        if MsgKind.STATUS_REQUEST in due:  # a unicast to one's leader (MAC retries)
            req = np.flatnonzero(_spread(due[MsgKind.STATUS_REQUEST], rows, h.n) & has_leader)
            if len(req):
                lead = addressing.leader[req]
                out.append(Addressed(MsgKind.STATUS_REQUEST, False, False, req, lead, req))
        return out


class PeriodicBroadcast:
    """The overhead-blind pattern of [24]: every UAV, every T1 from take-off, its full state
    to its followers and to the UAVs on its channel."""

    name: ClassVar[str] = "broadcast"

    def start(self, st: ProtocolState) -> ProtocolState:
        return replace(st, location_due=np.zeros(len(st.location_due)))

    def due(
        self,
        periods: Periods,
        section: ProtocolSection,
        st: ProtocolState,
        t: float,
        speed: FloatArray,
        omega: FloatArray,
        manoeuvring: BoolArray | None = None,
        needed: BoolArray | None = None,
        status_age: FloatArray | None = None,
        pos: FloatArray | None = None,
        vel: FloatArray | None = None,
    ) -> tuple[ProtocolState, Due]:
        st, fire, _ = protocol.follower_step(periods, section, st, t)
        return st, {MsgKind.STATUS: fire}

    def address(
        self,
        due: Due,
        addressing: Addressing,
        threat: tuple[IntArray, IntArray],
        candidates: tuple[IntArray, IntArray],
        rows: IntArray | None = None,
    ) -> list[Addressed]:
        h, has_leader = addressing.hierarchy, addressing.has_leader
        fire = _spread(due[MsgKind.STATUS], rows, h.n)
        senders = np.flatnonzero(fire)
        if not len(senders):
            return []
        kids = np.flatnonzero(has_leader & fire[addressing.leader])
        ci, cj = addressing.channel_pairs(*candidates)
        sel = fire[ci]
        s_all = np.concatenate([h.parent[kids], ci[sel], senders])
        r_all = np.concatenate([kids, cj[sel], senders])
        return [Addressed(MsgKind.STATUS, True, True, s_all, r_all, senders)]


POLICIES: dict[str, type[Algorithm2] | type[PeriodicBroadcast]] = {
    Algorithm2.name: Algorithm2,
    PeriodicBroadcast.name: PeriodicBroadcast,
}


def policy(name: str) -> MessagingPolicy:
    """The messaging policy a :class:`~simfc.controllers.ControllerSpec` names."""
    return POLICIES[name]()

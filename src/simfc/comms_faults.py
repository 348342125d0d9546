"""The faults and the election inside :class:`~simfc.comms.Comms` (a mixin of it).

What :class:`~simfc.comms.Comms` does for ``[faults]`` and ``[election]`` (``docs/model.md``,
"Faults and re-election"): the faults' plan and state (:mod:`simfc.faults`), the election's
membership and its rules each period (:mod:`simfc.election`), the ELECT messages, what a change
of leader rewires (knowledge rules, addressing, status timers), and the path a new root flies.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from simfc import election, messages
from simfc.faults import FaultPlan, FaultState
from simfc.network.base import MsgKind, Transmissions
from simfc.resilience import Resilience
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy, SwarmState
from simfc.vec import unique_ints

if TYPE_CHECKING:
    from simfc import knowledge, messaging, protocol
    from simfc.batch import BatchLayout
    from simfc.network.topology import RadioTopology
    from simfc.sensing import Knowledge

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class FaultsMixin:
    """The faults' and the election's part of :class:`~simfc.comms.Comms`."""

    # what Comms holds (set in its constructor)
    sc: Scenario
    layout: BatchLayout
    topo: RadioTopology
    h: Hierarchy
    n: int
    R: int
    ideal: bool
    rep: IntArray
    off: IntArray
    rules: knowledge.Rules
    addressing: messaging.Addressing
    proto: protocol.ProtocolState
    kn: Knowledge
    store: messages.MessageStore
    logical: dict[int, IntArray]
    leader: IntArray
    has_leader: BoolArray
    _elect_in: tuple[IntArray, IntArray, IntArray] | None  # ELECTs and statuses naming a leader

    def _count(self, table: dict[int, IntArray], kind: int, uav: IntArray) -> None: ...

    def _start_faults(self, scenarios: list[Scenario], hierarchies: list[Hierarchy]) -> None:
        """The faults' plan and state, and the election's membership (realistic sensing)."""
        plan = FaultPlan.build(scenarios, hierarchies, self.layout)
        self.faults = (
            None if plan.empty else FaultState.start(plan, scenarios, self.layout, self.topo)
        )
        el = self.sc.election
        self.members: election.Membership | None = None
        if el.enabled and not self.ideal:
            roots = np.flatnonzero(self.h.parent < 0).astype(np.int64)
            self.members = election.Membership.start(
                self.h.parent, self.topo.backbone, self.rep, roots
            )
        self.el_timeout_s = (
            el.timeout_s if el.timeout_s is not None else (self.sc.sensing.leader_timeout_s)
        )
        self._elect_in = None
        self._sent_at = 0.0
        self.elect_log: list[tuple[float, IntArray]] = []  # (tick, senders) of ELECTs
        self.ground = np.zeros((self.n, 3))
        self._root_flown = self.roots.copy()
        self.resilience: Resilience | None = None
        if self.faults is not None or self.members is not None:
            fl, mt = self.sc.flocking, self.sc.metrics
            self.resilience = Resilience(self, fl.r1_m, fl.r2_m, self.sc.timing.T0_s, mt.warmup_s)
        self._path_offset = np.zeros((self.R, 2))

    @property
    def roots(self) -> IntArray:
        """``(R,)`` each run's current root (it changes when a root is replaced)."""
        if self.members is None:
            return np.flatnonzero(self.h.parent < 0).astype(np.int64)
        return self.members.root

    @property
    def live(self) -> BoolArray:
        """``(n,)`` UAVs flying with their radio on."""
        if self.faults is None:
            return np.ones(self.n, dtype=bool)
        return ~self.faults.radio_off

    @property
    def parent(self) -> IntArray:
        """``(n,)`` each UAV's current leader (-1: a root)."""
        return self.h.parent if self.members is None else self.members.parent

    def advance_faults(self, t: float, state: SwarmState) -> None:
        """The UAV failures due at ``t``: a crashed UAV is on the ground below where it was."""
        if self.faults is None:
            return
        now, back = self.faults.advance(t)
        ev = self.faults.plan.events
        if len(back) and self.members is not None:  # its radio works again: timeouts restart
            self.members.since[ev.uav[back]] = t
        crash = ev.uav[now[ev.crash[now]]]
        if len(crash):
            self.ground[crash] = state.pos[crash]
            self.ground[crash, 2] = 0.0

    def path_from(self, roots: IntArray, pos: FloatArray, path_pos: FloatArray) -> FloatArray:
        """``(R, 2)`` where each run's root is to be on its path now: the path itself, or for a
        root that took over, the path moved to start from where the new root took over."""
        if self.members is None:
            return path_pos
        new = roots != self._root_flown
        if np.any(new):
            self._path_offset[new] = pos[roots[new], :2] - path_pos[new]
            self._root_flown = roots.copy()
        return path_pos + self._path_offset

    @property
    def dead(self) -> BoolArray:
        return np.zeros(self.n, dtype=bool) if self.faults is None else self.faults.dead

    def _elect(self, t: float) -> None:
        """The election at ``t`` (:mod:`simfc.election`): ELECTs heard, then detection."""
        m = self.members
        assert m is not None
        changed: list[IntArray] = []
        hurry = np.zeros(0, dtype=np.int64)
        if self._elect_in is not None:
            dst, src, ref = self._elect_in
            self._elect_in = None
            who, hurry = election.heard_elect(m, t, dst, src, ref)
            changed.append(who)
        fresh = self.rules.neighbor_timeout_s
        _, moved = election.step(
            m, self.kn, t, self.el_timeout_s, fresh, self.live, self.sc.election.announce_repeats
        )
        changed.append(moved)
        rows = unique_ints(np.concatenate(changed))
        if len(rows) or len(hurry):
            self._rewire(t, rows, hurry)

    def _rewire(self, t: float, rows: IntArray, hurry: IntArray) -> None:
        """Who follows whom has changed for ``rows``: knowledge rules, addressing, timers."""
        m = self.members
        assert m is not None
        h = replace(self.h, parent=m.parent.copy())
        self.leader = h.leader_of()
        self.has_leader = m.parent >= 0
        self.rules = replace(
            self.rules, hierarchy=h, leader=self.leader, has_leader=self.has_leader
        )
        self.addressing = replace(
            self.addressing,
            hierarchy=h,
            leader=self.leader,
            has_leader=self.has_leader,
            replaced=m.took_over.copy(),
        )
        leads = m.leads()
        due = self.proto.status_due
        due = np.where(leads & ~np.isfinite(due), t, due)  # a new leader broadcasts at once
        due = np.where(leads, due, np.inf)
        if len(hurry):
            due[hurry] = np.minimum(due[hurry], t)
        self.proto = replace(self.proto, status_due=due)
        if len(rows):
            self.kn = election.reseed_leader(self.kn, rows, m.parent[rows], t)

    def _elects(
        self, t: float, pay: dict[str, NDArray[np.generic]], pi: IntArray, pj: IntArray
    ) -> list[Transmissions]:
        """The ELECTs due: to the UAVs on the successor's channel, its old and new leader
        and the old leader's remaining followers (one broadcast per channel)."""
        m = self.members
        assert m is not None
        senders = election.due_announcements(m, t, self.sc.election.announce_s, self.live)
        if not len(senders):
            return []
        on = np.zeros(self.n, dtype=bool)
        on[senders] = True
        ci, cj = self.addressing.channel_pairs(pi, pj)
        sel = on[ci]
        ms, mj = election.cluster_pairs(m, senders)
        up = senders[m.parent[senders] >= 0]
        src = np.concatenate([ci[sel], senders, up, ms])
        dst = np.concatenate([cj[sel], m.took_over[senders], m.parent[up], mj])
        keep = src != dst
        tx = messages.broadcasts(
            self.topo,
            self.store,
            t,
            MsgKind.ELECT,
            self.sc.election.elect_bytes,
            src[keep],
            dst[keep],
            pay,
        )
        self._count(self.logical, int(MsgKind.ELECT), senders)
        self.elect_log.append((t, senders))
        return [tx]

"""One UAV's share of the simulator's control period, without any I/O.

:class:`AgentCore` is what a field agent computes each control period T0, with the cores the
simulator runs for all rows, here for one:

1. the knowledge core (:func:`simfc.knowledge.take_in`) takes in the messages received during
   the previous period; PingAll takes requests and replies;
2. :func:`simfc.knowledge.observe` forgets stale neighbours and builds the controller's input;
3. the registered controller gives the target velocity for the UAV's row of the Observation;
   the root flies :func:`~simfc.world.root_command`;
4. the messaging core (:mod:`simfc.messaging`, the policy the controller names) says which
   messages are due: STATUS to its followers, LOCATION to each node of its threat set, BEACON
   to the UAVs on its channel, PingAll requests and replies.

Knowledge is kept with ``n`` = swarm size (pair keys ``i * n + j``), of which only this UAV's
row is ever filled; the protocol state is a single row. Who is meant to receive a message is
the messaging core's rule (:meth:`AgentCore.intended`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from simfc import (
    controllers,
    dynamics,
    election,
    knowledge,
    messaging,
    protocol,
    sensing,
    separation,
)
from simfc.controllers.base import Observation
from simfc.network.base import MsgKind
from simfc.network.topology import RadioTopology
from simfc.pingall import PingAll
from simfc.rng import stream
from simfc.scenario import Scenario
from simfc.world import World, build_world, root_commands

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Received:
    """A message as the core consumes it; times are on this UAV's clock (vehicle time, s).

    Attributes:
        kind, src: message type and sender index. pos, vel, omega: the sender's reported
            state (ENU, common frame). t_sent: when it was sent. t_arrive: when it arrived.
        rss_dbm: the frame's RSS sample (NaN: none). ref: ping id.
    """

    kind: MsgKind
    src: int
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: float = 0.0
    t_sent: float = 0.0
    t_arrive: float = 0.0
    rss_dbm: float = float("nan")
    ref: int = 0


@dataclass(frozen=True)
class Outgoing:
    """A message the protocol says is due now: ``kind`` to ``dst`` (a swarm index, or -1 for
    every intended receiver); ``ref`` the ping id."""

    kind: MsgKind
    dst: int = -1
    ref: int = 0


def observation_row(obs: Observation, i: int) -> Observation:
    """Row ``i`` of an Observation, as a one-row Observation (:meth:`Observation.row`)."""
    return obs.row(i)


class AgentCore:
    """Knowledge, protocol timers and PingAll of one UAV (index ``i`` in the scenario)."""

    _path_offset: FloatArray | None  # the root's path moved to where a new root took over

    def __init__(self, scenario: Scenario, i: int, world: World | None = None) -> None:
        sc = scenario
        self.sc = sc
        self.world = world or build_world(sc)
        h = self.world.hierarchy
        self.h, self.n, self.i = h, h.n, i
        self.params = self.world.params
        self.spec = controllers.spec(sc.flocking.controller)
        self.control = self.spec.control
        self.topo = RadioTopology.build(h, sc.network.channel)
        self.is_root = i == h.root
        self.leader_all = h.leader_of()
        self.leader = int(self.leader_all[i])
        self.has_leader_all = h.parent >= 0
        self.children = [int(c) for c in h.children(i)]
        self.z_ref = float(self.world.z_ref[i])
        self._hold_hemmed = separation.hold_when_hemmed(self.sc.sensing, self.sc.flocking)
        self.kn = sensing.Knowledge.empty(self.n)
        self.neighbor_timeout_s = float(knowledge.neighbor_timeout_s(sc, sc.timing.T1_s))
        self.rules = knowledge.Rules.build(
            sc, h, self.topo, self.spec, np.full(self.n, self.neighbor_timeout_s)
        )
        self.addressing = messaging.Addressing.build(
            h, self.topo, self.spec.neighbors, sc.flocking.threat_scope
        )
        self.policy = messaging.policy(self.spec.messaging)
        self.periods = replace(
            protocol.Periods.of(sc.timing),
            beacon_idle_s=float(knowledge.beacon_idle_s(self.rules)[i]),
        )
        self._me = np.array([i], dtype=np.int64)
        self._others = np.delete(np.arange(self.n, dtype=np.int64), i)
        self.radius = self.rules.radius
        self.proto: protocol.ProtocolState | None = None
        self.manoeuvring: NDArray[np.bool_] | None = None
        self.beacon_needed: NDArray[np.bool_] | None = None
        self.status_age: NDArray[np.float64] | None = None
        seed = sc.scenario.seed
        self._rng_protocol = stream(seed, "protocol", replica=i + 1)
        self.ping = (
            PingAll.start(sc.pingall, self.n, stream(seed, "ping", replica=i + 1))
            if sc.pingall.enabled and self.n > 1
            else None
        )
        self._ping_id = 0
        self.threat: list[int] = []
        self.omega = 0.0
        self._prev_cmd = np.zeros((1, 3))
        self.heard_leader = False
        self.logical = {k.name.lower(): 0 for k in MsgKind}
        self._start_election()

    # ------------------------------------------------------------------ receivers

    def channel_neighbors(self) -> list[int]:
        """The UAVs that hear this UAV's broadcast frames (the messaging core's rule)."""
        ci, cj = self.addressing.channel_pairs(np.full(self.n - 1, self.i), self._others)
        return sorted(cj[ci == self.i].tolist())

    def channel_neighbor(self, j: int) -> bool:
        """Does ``j`` hear this UAV's broadcast frames (and this UAV its)?"""
        if j == self.i:
            return False
        ci, _ = self.addressing.channel_pairs(self._me, np.array([j], dtype=np.int64))
        return len(ci) > 0

    def intended(self, kind: MsgKind, src: int, dst: int) -> bool:
        """Would the simulator deliver this message to this UAV?"""
        if kind == MsgKind.STATUS:
            from_leader = self.has_leader_all[self.i] and src == self.leader
            return from_leader or (self.policy.name == "broadcast" and self.channel_neighbor(src))
        if kind == MsgKind.BEACON:
            return self.channel_neighbor(src)
        if kind == MsgKind.ELECT:
            return True  # its sender addressed it to this UAV: a member, old or new leader
        return dst == self.i

    # ------------------------------------------------------------------ one period

    def _rows(self, row: FloatArray) -> FloatArray:
        out = np.zeros((self.n, 3))
        out[self.i] = row
        return out

    def absorb(self, t: float, own_pos: FloatArray, inbox: list[Received]) -> None:
        """Take in the messages received since the last period (the knowledge core for this
        UAV's deliveries; a radio frame's last hop is its sender)."""
        if not inbox:
            return
        self._elect_in += [(m.src, m.ref) for m in inbox if m.kind == MsgKind.ELECT]
        if self.proto is not None and any(m.kind == MsgKind.STATUS_REQUEST for m in inbox):
            # a follower asked for this leader's status: it goes out at the next period
            self.proto = protocol.answer_requests(self.proto, t, np.zeros(1, dtype=np.int64))
        k = len(inbox)
        src = np.array([m.src for m in inbox], dtype=np.int64)
        got = knowledge.Inbox(
            dst=np.full(k, self.i, dtype=np.int64),
            src=src,
            hop_src=src,
            kind=np.array([int(m.kind) for m in inbox], dtype=np.int64),
            t_arrive=np.array([m.t_arrive for m in inbox]),
            t_sent=np.array([m.t_sent for m in inbox]),
            rss_dbm=np.array([m.rss_dbm for m in inbox]),
            pos=np.array([m.pos for m in inbox], dtype=np.float64),
            vel=np.array([m.vel for m in inbox], dtype=np.float64),
            omega=np.array([m.omega for m in inbox]),
        )
        self.kn, heard = knowledge.take_in(self.rules, self.kn, got, self._rows(own_pos), t)
        self.heard_leader = self.heard_leader or heard
        if self.ping is not None:
            for m in inbox:
                if m.kind == MsgKind.PING_REQUEST:
                    self.ping.requests_arrived(
                        np.array([m.ref]),
                        np.array([self.i]),
                        np.array([m.src]),
                        np.array([m.t_arrive]),
                    )
                elif m.kind == MsgKind.PING_REPLY:
                    self.ping.replies_arrived(np.array([m.ref]), np.array([m.t_arrive]))

    def link_rss(self, src: int, rss_dbm: FloatArray, t_arrive: FloatArray) -> None:
        """RSS samples of link-layer frames from ``src`` that carry no message: the leader's
        (the AP's) beacons, as the Wi-Fi driver reports them (``sensing.rss.ap_beacons``;
        the simulator draws them, ``docs/model.md``). Call between :meth:`absorb` and
        :meth:`observe`, as the simulator takes them in."""
        k = len(rss_dbm)
        if k == 0:
            return
        dst = np.full(k, self.i, dtype=np.int64)
        srcs = np.full(k, src, dtype=np.int64)
        self.kn = sensing.update_rss(
            self.kn,
            dst,
            srcs,
            np.asarray(rss_dbm, dtype=np.float64),
            np.asarray(t_arrive, dtype=np.float64),
            self.topo.link_band(srcs, dst),
            self.sc.sensing.rss.ewma_weight,
        )

    def observe(self, t: float, own_pos: FloatArray, own_vel: FloatArray) -> Observation:
        """The controller's input (the knowledge core), this UAV's row only; the election
        (:mod:`simfc.election`) runs first."""
        if self.members is not None and self.proto is not None:  # once flocking has begun
            self._elect(t, own_pos)
        self.kn, obs, pj = knowledge.observe(
            self.rules, self.kn, t, self._rows(own_pos), self._rows(own_vel)
        )
        ti, tj = knowledge.threat_pairs(obs, pj)
        self.threat = [int(j) for j in tj[ti == self.i]]
        row = observation_row(obs, self.i)
        if self._hold_hemmed:
            row = replace(row, layer_dz=np.array([float(own_pos[2]) - self.z_ref]))
        doubt = separation.unsure(row, self.has_leader_all[self.i : self.i + 1])
        man = separation.manoeuvring(row, self.sc.protocol.speed_threshold_mps, doubt)
        self.manoeuvring = man if self.rules.layer_scheme else None
        self.beacon_needed = separation.beacon_needed(row, man, doubt)
        self.status_age = knowledge.status_age(self.rules, self.kn, t)[self.i : self.i + 1]
        return row

    def command(self, obs: Observation, t_mission: float | None, own_pos: FloatArray) -> FloatArray:
        """The horizontal target velocity ``(3,)``: the controller's, or the root's trajectory
        command (``t_mission`` the time on its path; None: hold the path's start)."""
        if self.is_root:
            if t_mission is None:
                start = self.world.trajectory.sample(0.0).pos[0]
                cmd = np.zeros(3)
                cmd[:2] = self.sc.flocking.root_gain_per_s * (start - own_pos[:2])
                return dynamics.clip_norm(cmd[None, :], self.params.v_max)[0]
            if self._path_offset is None:  # a root that took over: the path from here
                self._path_offset = own_pos[:2] - self.world.trajectory.sample(t_mission).pos[0]
            s = self.world.trajectory.sample(t_mission)
            gain = self.sc.flocking.root_gain_per_s
            cmd = root_commands(s.pos + self._path_offset, s.vel, own_pos[None, :], gain)[0]
            cmd[2] = self.control(obs, self.params)[0, 2]  # the root keeps clear vertically
            return cmd
        return self.control(obs, self.params)[0]

    def vertical(self, z: float, v_cmd: float = 0.0) -> float:
        """The altitude hold of :func:`simfc.dynamics.step` toward the layer's altitude (m/s
        up), with the controller's vertical command ``v_cmd`` (the layer scheme's vertical
        resolution) added as the simulator adds it: the autopilot flies it, so the agent
        sends it."""
        v_max = self.params.v_max
        vz = self.sc.vehicle.altitude_gain_per_s * (self.z_ref - z) + v_cmd
        return float(np.clip(vz, -0.5 * v_max, 0.5 * v_max))

    def update_omega(self, cmd: FloatArray) -> float:
        """The smoothed turn rate of the velocity setpoint, as the simulator reports it."""
        T0 = self.sc.timing.T0_s
        new = cmd[None, :]
        self.omega = float(dynamics.turn_rate(self._prev_cmd, new, np.array([self.omega]), T0)[0])
        self._prev_cmd = new.copy()
        return self.omega

    # ------------------------------------------------------------------ election

    def _start_election(self) -> None:
        el = self.sc.election
        h = self.h
        self.members: election.Membership | None = None
        if el.enabled and self.sc.sensing.mode == "realistic":
            self.members = election.Membership.start(
                h.parent, self.topo.backbone, np.zeros(self.n, dtype=np.int64), np.array([h.root])
            )
        self.el_timeout_s = (
            el.timeout_s if el.timeout_s is not None else (self.sc.sensing.leader_timeout_s)
        )
        self._active = np.zeros(self.n, dtype=bool)
        self._active[self.i] = True
        self._elect_in: list[tuple[int, int]] = []
        # the root's path: the scenario's; a root that takes over moves it to where it is
        self._path_offset = np.zeros(2) if self.i == h.root else None
        self.election_events: list[tuple[str, str]] = []  # (event, detail) for the flight log

    def _learn(self, src: int, ref: int) -> None:
        """What an ELECT tells of others: ``src`` took over from ``ref`` (this UAV's copy of
        the table of who follows whom)."""
        m = self.members
        assert m is not None
        if src == self.i or not (0 <= ref < self.n):
            return
        m.took_over[src] = ref
        moved = np.flatnonzero((m.parent == ref) & (np.arange(self.n) != self.i))
        m.parent[moved[moved != src]] = src  # ref's cluster is src's now
        up = int(m.parent[ref])
        if up >= 0 and up != src:
            m.parent[src] = up
        elif up < 0 and m.backbone[src]:
            m.parent[src] = -1
            m.root[0] = src
        elif up < 0:
            m.parent[src] = m.root[0] if m.root[0] != ref else m.parent[src]

    def _elect(self, t: float, own_pos: FloatArray) -> None:
        """This UAV's row of the election: ELECTs heard (the table, then its own leader), then
        detection; a change of leader rewires the knowledge rules and the addressing."""
        m = self.members
        assert m is not None
        before = int(m.parent[self.i])
        hurry = np.zeros(0, dtype=np.int64)
        heard, self._elect_in = self._elect_in, []
        if heard:
            for who, replaced in heard:
                self._learn(who, replaced)
            src = np.array([x for x, _ in heard], dtype=np.int64)
            ref = np.array([y for _, y in heard], dtype=np.int64)
            _, hurry = election.heard_elect(m, t, np.full(len(src), self.i), src, ref)
        fresh = self.neighbor_timeout_s
        took, _ = election.step(
            m, self.kn, t, self.el_timeout_s, fresh, self._active, self.sc.election.announce_repeats
        )
        now = int(m.parent[self.i])
        ids = self.h.ids
        if len(took):  # its cluster follows it now (what its ELECTs will tell them)
            gone = int(m.took_over[self.i])
            mates = np.flatnonzero(m.parent == gone)
            m.parent[mates[mates != self.i]] = self.i
            lost = ids[int(m.took_over[self.i])]
            role = "the root" if now < 0 else f"follows {ids[now]}"
            self.election_events.append(("election_takeover", f"replaces {lost}; {role}"))
        elif now != before:
            self.election_events.append(("election_follow", f"follows {ids[now]}"))
        if now != before or self.i in hurry.tolist():
            self._rewire(t, now != before)

    def _rewire(self, t: float, changed: bool) -> None:
        m = self.members
        assert m is not None
        h = replace(self.h, parent=m.parent.copy())
        self.leader_all = h.leader_of()
        self.has_leader_all = m.parent >= 0
        self.leader = int(self.leader_all[self.i])
        if m.parent[self.i] < 0 and not self.is_root:
            self._path_offset = None  # a new root: its path starts where it takes over
        self.is_root = bool(m.parent[self.i] < 0)
        self.children = [int(c) for c in np.flatnonzero(m.parent == self.i)]
        self.rules = replace(
            self.rules, hierarchy=h, leader=self.leader_all, has_leader=self.has_leader_all
        )
        self.addressing = replace(
            self.addressing,
            hierarchy=h,
            leader=self.leader_all,
            has_leader=self.has_leader_all,
            replaced=m.took_over.copy(),
        )
        if changed:
            self.kn = election.reseed_leader(
                self.kn, self._me, np.array([m.parent[self.i]], dtype=np.int64), t
            )
        if self.proto is not None:  # a new leader, or one told to hurry, broadcasts now
            due = self.proto.status_due.copy()
            leads = bool(self.children)
            due[0] = (t if not np.isfinite(due[0]) or not changed else due[0]) if leads else np.inf
            self.proto = replace(self.proto, status_due=due)

    # ------------------------------------------------------------------ protocol

    def start_protocol(self, t0: float, speed: float) -> None:
        """Algorithm 2's timers, from flocking start at ``t0`` (a leader broadcasts at once);
        the election's timeout runs from there too."""
        if self.members is not None:
            self.members.since[self.i] = t0
        self.proto = protocol.init(
            self.sc.timing,
            self.sc.protocol,
            np.array([bool(self.children)]),
            np.array([speed]),
            np.array([self.omega]),
            self._rng_protocol,
            t0,
            gnss_noise_m=self.sc.sensing.gnss.noise_sigma_m,
        )

    def due(
        self,
        t: float,
        speed: float,
        ping_requests: bool = True,
        pos: FloatArray | None = None,
        vel: FloatArray | None = None,
    ) -> list[Outgoing]:
        """What Algorithm 2 (once started) and PingAll say this UAV sends at ``t``.

        ``ping_requests``: start PingAll rounds (replies to others' pings always go out).
        ``pos``, ``vel``: ``(3,)`` the position and velocity a status would carry, for the
        leader's drift test (:func:`simfc.protocol.leader_step`; None: no drift test).
        """
        out = self._protocol(t, speed, pos, vel) if self.proto is not None else []
        out.extend(self._pings(t, ping_requests))
        return out

    def _protocol(
        self, t: float, speed: float, pos: FloatArray | None, vel: FloatArray | None
    ) -> list[Outgoing]:
        """The messaging core for this UAV's row, its addressed messages as Outgoing."""
        assert self.proto is not None
        sp, om = np.array([speed]), np.array([self.omega])
        self.proto, due = self.policy.due(
            self.periods,
            self.sc.protocol,
            self.proto,
            t,
            sp,
            om,
            self.manoeuvring,
            self.beacon_needed,
            self.status_age,
            None if pos is None else np.asarray(pos, dtype=np.float64).reshape(1, 3),
            None if vel is None else np.asarray(vel, dtype=np.float64).reshape(1, 3),
        )
        threat = np.array(self.threat, dtype=np.int64)
        addressed = self.policy.address(
            due,
            self.addressing,
            (np.full(len(threat), self.i, dtype=np.int64), threat),
            (np.full(self.n - 1, self.i, dtype=np.int64), self._others),
            rows=self._me,
        )
        out: list[Outgoing] = []
        if self.members is not None:
            m = self.members
            if len(election.due_announcements(m, t, self.sc.election.announce_s, self._active)):
                out.append(Outgoing(MsgKind.ELECT, -1, int(m.took_over[self.i])))
                self.logical["elect"] += 1
        for msg in addressed:
            mine = msg.src == self.i
            if not np.any(mine):
                continue
            if msg.to_channel:  # one frame for whoever hears the channel
                out.append(Outgoing(msg.kind))
            else:
                out.extend(Outgoing(msg.kind, int(j)) for j in msg.dst[mine].tolist())
            self.logical[msg.kind.name.lower()] += 1 if msg.broadcast else int(mine.sum())
        return out

    def _pings(self, t: float, requests: bool) -> list[Outgoing]:
        if self.ping is None:
            return []
        out: list[Outgoing] = []
        req_id, _, to, _ = self.ping.replies_due()
        for r, j in zip(req_id.tolist(), to.tolist(), strict=True):
            out.append(Outgoing(MsgKind.PING_REPLY, int(j), int(r)))
            self.logical["ping_reply"] += 1
        if not requests:
            return out
        a, b = self.ping.requests(t)
        dsts = b[a == self.i].tolist()
        if dsts:
            ids = np.arange(self._ping_id + 1, self._ping_id + 1 + len(dsts), dtype=np.int64)
            self._ping_id += len(dsts)
            self.ping.sent_requests(ids, np.full(len(ids), self.i, dtype=np.int64), t)
            out.extend(
                Outgoing(MsgKind.PING_REQUEST, int(j), int(r))
                for j, r in zip(dsts, ids.tolist(), strict=True)
            )
            self.logical["ping_request"] += len(dsts)
        return out

    def recipients(self, msg: Outgoing) -> list[int]:
        """The swarm indices a message goes to (for a unicast radio)."""
        if msg.dst >= 0:
            return [msg.dst]
        if msg.kind == MsgKind.BEACON:
            return self.channel_neighbors()
        if msg.kind == MsgKind.ELECT and self.members is not None:
            m = self.members
            _, members = election.cluster_pairs(m, self._me)
            to = {*members.tolist(), int(m.took_over[self.i]), int(m.parent[self.i])}
            return sorted(j for j in to if 0 <= j != self.i)
        # a broadcast-pattern status: followers and channel neighbours
        return sorted(set(self.children) | set(self.channel_neighbors()))

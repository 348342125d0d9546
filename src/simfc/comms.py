"""The communication side of the run loop: sensing, Algorithm 2, the network, PingAll.

Each control period, at time t:

1. :meth:`Comms.observe`: GNSS fixes are taken when due; the deliveries that arrived during the
   previous period update each UAV's knowledge (RSS EWMA of every last-hop sender, leader status,
   neighbour reports, pings); the knowledge becomes the controller's Observation.
2. :meth:`Comms.send`: Algorithm 2 decides who sends what now; the messages go to the network
   backend, which returns what arrives during ``[t, t + T0)``, to be used at ``t + T0``.

So a controller never acts on a message before it could have arrived. With ``sensing.mode =
"ideal"`` the Observation is the true state (the network still runs, for ACM and NLP).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc import messages, network, protocol, sensing
from simfc.controllers import ControllerSpec
from simfc.controllers.base import FlockingParams, Observation
from simfc.messages import MessageStore
from simfc.neighbors import NeighborList, directed
from simfc.network.base import CONTROL_KINDS, Deliveries, MsgKind, Transmissions
from simfc.network.topology import RadioTopology
from simfc.pingall import PingAll
from simfc.rng import stream
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy, SwarmState

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

STATE_KINDS = (int(MsgKind.STATUS), int(MsgKind.LOCATION), int(MsgKind.BEACON))


class Comms:
    """Knowledge, protocol timers, the network backend and PingAll of one run."""

    def __init__(
        self, scenario: Scenario, hierarchy: Hierarchy, spec: ControllerSpec, state: SwarmState
    ) -> None:
        sc = scenario
        seed = sc.scenario.seed
        self.sc, self.h, self.spec = sc, hierarchy, spec
        n = hierarchy.n
        self.n = n
        self.leader = hierarchy.leader_of()
        self.has_leader = hierarchy.parent >= 0
        self.is_leader = np.zeros(n, dtype=bool)
        self.is_leader[hierarchy.parent[self.has_leader]] = True
        self.ideal = sc.sensing.mode == "ideal"
        self.topo = RadioTopology.build(hierarchy, sc.network.channel)
        self.backend = network.get(sc.network.backend)(sc, hierarchy, stream(seed, "channel"))
        self.rng_gnss = stream(seed, "gnss")
        self.gnss = sensing.Gnss.start(sc.sensing.gnss, state.pos, self.rng_gnss)
        self.kn = sensing.Knowledge.empty(n)
        # the formation is set up on the ground: every UAV starts knowing its leader's state
        self.kn = sensing.initial_leader_knowledge(self.kn, state, self.leader)
        self.store = MessageStore()
        speed = np.hypot(state.vel[:, 0], state.vel[:, 1])
        self.proto = protocol.init(
            sc.timing, sc.protocol, self.is_leader, speed, state.omega, stream(seed, "protocol")
        )
        self.ping = (
            PingAll.start(sc.pingall, n, stream(seed, "ping"))
            if sc.pingall.enabled and n > 1
            else None
        )
        self.pending = Deliveries()
        self.threat_i = np.zeros(0, dtype=np.int64)
        self.threat_j = np.zeros(0, dtype=np.int64)
        self.neighbor_timeout_s = 3.0 * max(sc.timing.T1_s, sc.protocol.beacon_s or 0.0)
        self.logical = {int(k): 0 for k in MsgKind}
        self.offered = {int(k): 0 for k in MsgKind}
        self.delivered = {int(k): 0 for k in MsgKind}
        self.delays: dict[int, list[FloatArray]] = {int(k): [] for k in MsgKind}

    # ------------------------------------------------------------------ sensing

    def _neighbor_ok(self, i: IntArray, j: IntArray) -> BoolArray:
        """Pairs the controller may treat as neighbours (siblings or all, per controller)."""
        if self.spec.neighbors == "all":
            return i != j
        if self.sc.flocking.threat_scope == "layer":
            return (self.h.layer[i] == self.h.layer[j]) & (i != j)
        return (self.h.parent[i] == self.h.parent[j]) & self.has_leader[i] & (i != j)

    def _absorb(self, t: float, own_est: FloatArray) -> None:
        """Update knowledge with the deliveries of the previous period."""
        dl = self.pending
        self.pending = Deliveries()
        if dl.d == 0:
            return
        keep = dl.msg_id >= (self.store._first[0] if self.store._first else self.store.next_id)
        if not np.all(keep):
            dl = Deliveries(
                dl.msg_id[keep], dl.dst[keep], dl.t_arrive[keep], dl.hop_src[keep], dl.rss_dbm[keep]
            )
        kind = self.store.lookup(dl.msg_id, "kind").astype(np.int64)
        src = self.store.lookup(dl.msg_id, "src").astype(np.int64)
        sent_t = self.store.lookup(dl.msg_id, "stamp").astype(np.float64)
        for k in np.unique(kind).tolist():
            sel = kind == k
            self.delivered[k] += int(sel.sum())
            self.delays[k].append(dl.t_arrive[sel] - sent_t[sel])
        band = self.topo.link_band(dl.hop_src, dl.dst)
        self.kn = sensing.update_rss(
            self.kn,
            dl.dst,
            dl.hop_src,
            dl.rss_dbm,
            dl.t_arrive,
            band,
            self.sc.sensing.rss.ewma_weight,
        )
        is_state = np.isin(kind, STATE_KINDS)
        if np.any(is_state):
            d_, s_ = dl.dst[is_state], src[is_state]
            pos = self.store.lookup(dl.msg_id[is_state], "pos")
            vel = self.store.lookup(dl.msg_id[is_state], "vel")
            om = self.store.lookup(dl.msg_id[is_state], "omega")
            st = sent_t[is_state]
            b = self.topo.link_band(s_, d_)
            from_leader = (self.leader[d_] == s_) & self.has_leader[d_]
            if np.any(from_leader):
                f = from_leader
                self.kn = sensing.update_leader(
                    self.kn,
                    self.sc.sensing,
                    self.sc.flocking.r2_m,
                    d_[f],
                    s_[f],
                    own_est[d_[f]],
                    pos[f],
                    vel[f],
                    om[f],
                    st[f],
                    b[f],
                    t,
                )
            nb = ~from_leader
            if np.any(nb):
                self.kn = sensing.update_neighbors(
                    self.kn, d_[nb], s_[nb], pos[nb], vel[nb], st[nb], b[nb]
                )
        if self.ping is not None:
            req = kind == int(MsgKind.PING_REQUEST)
            if np.any(req):
                self.ping.requests_arrived(dl.msg_id[req], dl.dst[req], src[req], dl.t_arrive[req])
            rep = kind == int(MsgKind.PING_REPLY)
            if np.any(rep):
                ref = self.store.lookup(dl.msg_id[rep], "ref").astype(np.int64)
                self.ping.replies_arrived(ref, dl.t_arrive[rep])

    def observe(
        self, t: float, state: SwarmState, nl: NeighborList, off: FloatArray, d: FloatArray
    ) -> tuple[Observation, FloatArray]:
        """The controller's input at ``t``, and each UAV's own position estimate."""
        self.gnss = self.gnss.step(self.sc.sensing.gnss, t, state.pos, self.rng_gnss)
        own_est = state.pos if self.ideal else self.gnss.estimate(t, state.vel, state.pos[:, 2])
        self._absorb(t, own_est)
        r1, r2 = self.sc.flocking.r1_m, self.sc.flocking.r2_m
        if self.ideal:
            radius = self.spec.neighbor_radius(FlockingParams.from_section(self.sc.flocking))
            keep = self._neighbor_ok(nl.i, nl.j) & (d < radius)
            pi, pj, poff = directed(nl.i, nl.j, off, keep)
            obs = sensing.ideal_observation(state, self.leader, self.has_leader, pi, pj, poff, r1)
            pj_all = pj
        else:
            if len(self.kn.key) and t % 1.0 < self.sc.timing.T0_s:
                self.kn = self.kn.forget(t, 2.0 * self.neighbor_timeout_s)
            ki, kj = self.kn.key // self.n, self.kn.key % self.n
            obs, pj_all = sensing.realistic_observation(
                self.kn,
                self.sc.sensing,
                r1,
                r2,
                t,
                own_est,
                state.vel,
                self.has_leader,
                self._neighbor_ok(ki, kj),
                self.neighbor_timeout_s,
            )
        # the threat set of each UAV, for its location messages
        self.threat_i = obs.pair_i[obs.pair_threat]
        self.threat_j = pj_all[obs.pair_threat]
        return obs, own_est

    # ------------------------------------------------------------------ sending

    def _payload(self, state: SwarmState, own_est: FloatArray) -> dict[str, NDArray[np.generic]]:
        return {
            "pos": own_est,
            "vel": state.vel,
            "omega": state.omega,
            "stamp": np.full(self.n, 0.0),
            "ref": np.full(self.n, -1, dtype=np.int64),
        }

    def send(self, t: float, state: SwarmState, own_est: FloatArray, nl: NeighborList) -> None:
        """Algorithm 2 at ``t``: build the period's messages and hand them to the network."""
        sc, topo = self.sc, self.topo
        pay = self._payload(state, own_est)
        pay["stamp"] = np.full(self.n, t)
        parts: list[Transmissions] = []
        speed = np.hypot(state.vel[:, 0], state.vel[:, 1])
        # neighbours sharing a channel, within the neighbour list's radius (both directions)
        same = topo.uplink_channel[nl.i] == topo.uplink_channel[nl.j]
        if self.spec.neighbors == "siblings":
            same &= self.h.parent[nl.i] == self.h.parent[nl.j]
        ci = np.concatenate([nl.i[same], nl.j[same]])
        cj = np.concatenate([nl.j[same], nl.i[same]])
        if self.spec.messaging == "simfc":
            self.proto, status = protocol.leader_step(
                sc.timing, sc.protocol, self.proto, t, speed, state.omega
            )
            self.proto, loc, bea = protocol.follower_step(sc.timing, sc.protocol, self.proto, t)
            loc &= self.has_leader
            bea &= self.has_leader
            # status: each sender to its followers
            c = np.flatnonzero(self.has_leader & status[self.leader])
            if len(c):
                parts.append(
                    messages.broadcasts(
                        topo,
                        self.store,
                        t,
                        MsgKind.STATUS,
                        sc.protocol.status_bytes,
                        self.h.parent[c],
                        c,
                        pay,
                    )
                )
                self.logical[int(MsgKind.STATUS)] += int(status.sum())
            # location: each sender to each node of its threat set
            sel = loc[self.threat_i]
            if np.any(sel):
                si, sj = self.threat_i[sel], self.threat_j[sel]
                parts.append(
                    messages.unicasts(
                        self.store,
                        np.full(len(si), t),
                        MsgKind.LOCATION,
                        sc.protocol.location_bytes,
                        si,
                        sj,
                        {k: v[si] for k, v in pay.items()},
                    )
                )
                self.logical[int(MsgKind.LOCATION)] += len(si)
            # beacons: one broadcast per sender to its channel's neighbours
            senders = np.flatnonzero(bea)
            if len(senders):
                sel = bea[ci]
                tx = messages.broadcasts(
                    topo,
                    self.store,
                    t,
                    MsgKind.BEACON,
                    sc.protocol.location_bytes,
                    ci[sel],
                    cj[sel],
                    pay,
                )
                lonely = np.setdiff1d(senders, ci[sel])  # nobody near: the frame still goes out
                if len(lonely):
                    tx = Transmissions.concat(
                        [
                            tx,
                            messages.broadcasts(
                                topo,
                                self.store,
                                t,
                                MsgKind.BEACON,
                                sc.protocol.location_bytes,
                                lonely,
                                lonely,
                                pay,
                            ),
                        ]
                    )
                    tx = _drop_self(tx)
                parts.append(tx)
                self.logical[int(MsgKind.BEACON)] += len(senders)
        else:  # "broadcast": every UAV, every T1, its full state to followers and neighbours
            self.proto, fire, _ = protocol.follower_step(sc.timing, sc.protocol, self.proto, t)
            senders = np.flatnonzero(fire)
            if len(senders):
                kids = np.flatnonzero(self.has_leader & fire[self.leader])
                sel = fire[ci]
                s_all = np.concatenate([self.h.parent[kids], ci[sel], senders])
                r_all = np.concatenate([kids, cj[sel], senders])
                tx = _drop_self(
                    messages.broadcasts(
                        topo,
                        self.store,
                        t,
                        MsgKind.STATUS,
                        sc.protocol.status_bytes,
                        s_all,
                        r_all,
                        pay,
                    )
                )
                parts.append(tx)
                self.logical[int(MsgKind.STATUS)] += len(senders)
        if self.ping is not None:
            parts.extend(self._pings(t, own_est, state))
        tx = Transmissions.concat(parts)
        kinds, counts = np.unique(tx.kind[tx.rx_msg], return_counts=True)
        for k, c in zip(kinds.tolist(), counts.tolist(), strict=True):
            self.offered[k] += c
        self.pending = self.backend.step(t, sc.timing.T0_s, state.pos, tx)

    def _pings(self, t: float, own_est: FloatArray, state: SwarmState) -> list[Transmissions]:
        assert self.ping is not None
        out = []
        pay = self._payload(state, own_est)
        req_id, at, to, t_arr = self.ping.replies_due()
        if len(req_id):
            m = len(req_id)
            cols = {k: v[at] for k, v in pay.items()}
            cols["stamp"] = np.maximum(t_arr, t)
            cols["ref"] = req_id
            out.append(
                messages.unicasts(
                    self.store,
                    np.maximum(t_arr, t),
                    MsgKind.PING_REPLY,
                    self.sc.protocol.ping_bytes,
                    at,
                    to,
                    cols,
                )
            )
            self.logical[int(MsgKind.PING_REPLY)] += m
        a, b = self.ping.requests(t)
        if len(a):
            cols = {k: v[a] for k, v in pay.items()}
            cols["stamp"] = np.full(len(a), t)
            tx = messages.unicasts(
                self.store,
                np.full(len(a), t),
                MsgKind.PING_REQUEST,
                self.sc.protocol.ping_bytes,
                a,
                b,
                cols,
            )
            self.ping.sent_requests(tx.msg_id, t)
            self.logical[int(MsgKind.PING_REQUEST)] += len(a)
            out.append(tx)
        return out

    # ------------------------------------------------------------------ results

    def summary(self, duration_s: float) -> dict[str, Any]:
        """Network metrics for ``metrics.json``: NLP, ACM, delivery ratios, delays, routing."""
        control = sum(self.logical[int(k)] for k in CONTROL_KINDS)
        by_kind = {}
        for k in MsgKind:
            if self.offered[int(k)] == 0 and self.logical[int(k)] == 0:
                continue
            dl = np.concatenate(self.delays[int(k)]) if self.delays[int(k)] else np.zeros(0)
            by_kind[k.name.lower()] = {
                "messages": self.logical[int(k)],
                "receptions_offered": self.offered[int(k)],
                "receptions_delivered": self.delivered[int(k)],
                "delivery_ratio": (
                    self.delivered[int(k)] / self.offered[int(k)] if self.offered[int(k)] else None
                ),
                "delay_mean_s": float(dl.mean()) if len(dl) else None,
                "delay_p95_s": float(np.percentile(dl, 95)) if len(dl) else None,
            }
        out: dict[str, Any] = {
            "ACM": control / duration_s if duration_s > 0 else 0.0,
            "control_messages": control,
            "messages": by_kind,
            "network": self.backend.stats(),
            "status_broadcasts": int(self.proto.status_sent.sum()),
            "leader_state_changes": int(self.proto.changes.sum()),
        }
        out["routing_overhead_packets"] = out["network"].get("routing_packets", 0)
        if self.ping is not None:
            out.update(self.ping.summary(duration_s))
        return out

    def close(self) -> None:
        self.backend.close()


def _drop_self(tx: Transmissions) -> Transmissions:
    """Remove receptions of a UAV's own frame (kept only to put a lonely frame on the air)."""
    keep = tx.rx_dst != tx.src[tx.rx_msg]
    if np.all(keep):
        return tx
    return Transmissions(
        tx.msg_id,
        tx.src,
        tx.kind,
        tx.size_bytes,
        tx.t_sent,
        tx.broadcast,
        tx.rx_msg[keep],
        tx.rx_dst[keep],
    )

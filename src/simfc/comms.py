"""The simulator's communication side: GNSS, the knowledge and messaging cores, the network,
PingAll, and the counters behind ACM and NLP.

Each control period, at time t:

1. :meth:`Comms.observe`: GNSS fixes are taken when due; the deliveries that arrived during the
   previous period go through the knowledge core (:func:`simfc.knowledge.take_in`) and PingAll;
   the knowledge becomes the controller's Observation (:func:`simfc.knowledge.observe`),
   returned with the own position estimates and the threat sets as a :class:`Sensed`.
2. :meth:`Comms.send`: the messaging core (:mod:`simfc.messaging`, Algorithm 2 or a baseline's
   pattern) addresses this period's messages from that :class:`Sensed`; they go to the network
   backend, which returns what arrives during ``[t, t + T0)``, to be used at ``t + T0``.

So a controller never acts on a message before it could have arrived. With ``sensing.mode =
"ideal"`` the Observation is the true state (the network still runs, for ACM and NLP).

A :class:`Comms` serves a batch of independent runs (one run is a batch of one): UAV arrays are
global, while every random stream and counter is per run, and the network carries each run as it
would alone (one backend for the batch when the backend offers ``factory_many``, else one per
run), so a run's numbers do not depend on the company it keeps.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc import knowledge, messages, messaging, network, protocol, sensing, separation
from simfc.batch import BatchLayout, combined_hierarchy
from simfc.comms_faults import FaultsMixin
from simfc.controllers import ControllerSpec
from simfc.controllers.base import Observation
from simfc.messages import MessageStore
from simfc.network.base import CONTROL_KINDS, Deliveries, MsgKind, Transmissions
from simfc.network.propagation import BAND_2G4, BAND_5G, rss_dbm
from simfc.network.topology import RadioTopology
from simfc.pingall import PingAll
from simfc.rng import DrawAhead, stream
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy, SwarmState, layer_altitudes
from simfc.vec import (
    argsort_ids,
    is_member,
    lexsort_ids_time,
    put_rows,
    take_rows,
    unique_ints,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

AP_BEACON_S = 0.1024  # the Wi-Fi beacon interval: 100 time units of 1.024 ms
AP_NOISE_BLOCK = 64  # control periods of AP-beacon shadowing drawn at once per run
# kinds sent as link-layer broadcasts (one hop); the others are routed unicasts
BROADCAST_KINDS = (int(MsgKind.STATUS), int(MsgKind.BEACON), int(MsgKind.ELECT))


@dataclass(frozen=True)
class Sensed:
    """What :meth:`Comms.observe` hands on: the Observation, each UAV's own position estimate
    ``(n, 3)``, the threat-set pairs ``(i, j)`` (where its location messages go) and the
    deliveries taken into knowledge (None with ideal sensing or when nothing arrived); with
    the layer separation scheme, the followers that fly off their leader's velocity or have a
    threat (they beacon faster, :func:`simfc.separation.manoeuvring`); the followers whose
    presence beacon someone needs now (:func:`simfc.separation.beacon_needed`); the RSS samples
    of the leaders' link-layer beacons taken in (``link_rss``: receiver ``dst``, sender
    ``hop_src``, time, RSS, ``msg_id`` the sample's row; None without them); the age of each
    follower's leader's last status (NaN for the others; None with ideal sensing: nobody asks
    for a status, :func:`simfc.protocol.request_step`)."""

    observation: Observation
    own_est: FloatArray
    threat_i: IntArray
    threat_j: IntArray
    inbox: knowledge.Inbox | None = None
    manoeuvring: BoolArray | None = None
    beacon_needed: BoolArray | None = None
    link_rss: Deliveries | None = None
    status_age: FloatArray | None = None


class Comms(FaultsMixin):
    """Knowledge, protocol timers, network backends and PingAll of a batch of runs."""

    _elect_in: tuple[IntArray, IntArray, IntArray] | None  # ELECTs and statuses naming a leader

    def __init__(
        self,
        scenarios: list[Scenario],
        hierarchies: list[Hierarchy],
        spec: ControllerSpec,
        state: SwarmState,
    ) -> None:
        sc = scenarios[0]  # sections shared by the batch come from the first run
        self.sc, self.scs, self.spec = sc, scenarios, spec
        self.h, self.off = combined_hierarchy(hierarchies)
        self.layout = BatchLayout.of(hierarchies)
        self.R = self.layout.R
        sizes = [h.n for h in hierarchies]
        self.rep = self.layout.run
        n = self.h.n
        self.n = n
        self.leader = self.h.leader_of()
        self.has_leader = self.h.parent >= 0
        self.is_leader = np.zeros(n, dtype=bool)
        self.is_leader[self.h.parent[self.has_leader]] = True
        self.ideal = sc.sensing.mode == "ideal"
        # each UAV's layer altitude (its barometric offset from it is known to it), for the
        # hold of a UAV hemmed in vertically, where the fixes tell a threat's bearing
        self.z_ref = np.concatenate(
            [
                layer_altitudes(s.swarm, h.depth)[h.layer - 1]
                for s, h in zip(scenarios, hierarchies, strict=True)
            ]
        )
        self.hold_hemmed = separation.hold_when_hemmed(sc.sensing, sc.flocking)
        topos = [
            RadioTopology.build(h, s.network.channel)
            for h, s in zip(hierarchies, scenarios, strict=True)
        ]
        self.topo = RadioTopology.concat(topos, self.h, self.off)
        # one batch interface, whether the backend carries the batch or one instance per run
        rngs = [stream(s.scenario.seed, "channel") for s in scenarios]
        self.net: network.BatchNetwork = network.open_batch(
            sc.network.backend, scenarios, hierarchies, rngs
        )
        self._closed = False
        self.rng_gnss = [stream(s.scenario.seed, "gnss") for s in scenarios]
        self.rng_ap = [stream(s.scenario.seed, "apbeacon") for s in scenarios]
        self.rng_overhear = DrawAhead(
            [stream(s.scenario.seed, "overhear") for s in scenarios], "normal"
        )
        self._ap_buf: FloatArray | None = None
        # the followers, their leaders and the links' bands of the AP beacons (_ap_beacons)
        self._ap_links: tuple[BoolArray, IntArray, IntArray, IntArray] | None = None
        self._delivered: Deliveries | None = None  # the period's deliveries (overhearing)
        self._ap_k = 0
        self.gnss = sensing.Gnss.concat(
            [
                sensing.Gnss.start(sc.sensing.gnss, state.pos[a:b], g)
                for a, b, g in zip(self.off[:-1], self.off[1:], self.rng_gnss, strict=True)
            ]
        )
        self._fix_normals = sensing.FixNormals.of(np.diff(self.off).tolist(), self.rng_gnss)
        self.store = MessageStore()
        lay = self.layout
        self.periods = protocol.Periods(
            T1_s=lay.per_run([s.timing.T1_s for s in scenarios]),
            T21_s=lay.per_run([s.timing.T21_s for s in scenarios]),
            T22_s=lay.per_run([s.timing.T22_s for s in scenarios]),
        )
        timeout = np.asarray(knowledge.neighbor_timeout_s(sc, self.periods.T1_s))
        self.rules = knowledge.Rules.build(sc, self.h, self.topo, spec, timeout)
        self.periods = replace(self.periods, beacon_idle_s=knowledge.beacon_idle_s(self.rules))
        self.addressing = messaging.Addressing.build(
            self.h, self.topo, spec.neighbors, sc.flocking.threat_scope
        )
        self.policy = messaging.policy(spec.messaging)
        # the formation is set up on the ground: every UAV starts knowing its leader's state
        self.kn = knowledge.start(self.rules, state)
        speed = np.hypot(state.vel[:, 0], state.vel[:, 1])
        parts = [
            protocol.init(
                s.timing,
                s.protocol,
                self.is_leader[a:b],
                speed[a:b],
                state.omega[a:b],
                stream(s.scenario.seed, "protocol"),
                gnss_noise_m=s.sensing.gnss.noise_sigma_m if s.sensing.mode == "realistic" else 0.0,
            )
            for s, a, b in zip(scenarios, self.off[:-1], self.off[1:], strict=True)
        ]
        self.proto = self.policy.start(protocol.concat(parts))
        self.ping = (
            PingAll.start_many(
                sc.pingall, sizes, [stream(s.scenario.seed, "ping") for s in scenarios]
            )
            if sc.pingall.enabled and max(sizes) > 1
            else None
        )
        self.jitter_s = sc.network.send_jitter_s
        # the host stream gives only the departure waits: drawn ahead (the same numbers)
        self._host = DrawAhead([stream(s.scenario.seed, "host") for s in scenarios], "random")
        # each UAV's control tick sits a fixed U[0, tick_spread_s) after the common grid
        self.tick_phase = np.concatenate(
            [
                stream(s.scenario.seed, "clock").random(h.n) * s.network.tick_spread_s
                for s, h in zip(scenarios, hierarchies, strict=True)
            ]
        )
        self.pending = Deliveries()
        R = self.R
        self.age_sum = np.zeros(R)
        self.age_max = np.zeros(R)
        self.age_samples = 0
        self.holding = np.zeros(R, dtype=np.int64)
        self.slowed = np.zeros(R, dtype=np.int64)  # UAV-steps with beacons slowed
        self.logical = {int(k): np.zeros(R, dtype=np.int64) for k in MsgKind}
        self.offered = {int(k): np.zeros(R, dtype=np.int64) for k in MsgKind}
        self.delivered = {int(k): np.zeros(R, dtype=np.int64) for k in MsgKind}
        self.delays: dict[int, list[tuple[IntArray, FloatArray]]] = {int(k): [] for k in MsgKind}
        self.status_log: list[tuple[float, IntArray]] = []  # (tick, senders): broadcasts.parquet
        self._start_faults(scenarios, hierarchies)

    def _count(self, table: dict[int, IntArray], kind: int, uav: IntArray) -> None:
        if len(uav):
            table[kind] += np.bincount(self.rep[uav], minlength=self.R)

    # ------------------------------------------------------------------ sensing

    def _tally(self) -> tuple[Deliveries, IntArray, FloatArray] | None:
        """Take the previous period's deliveries and count them: (deliveries, kinds, stamps)."""
        dl = self.pending
        self.pending = Deliveries()
        if dl.d == 0:
            return None
        first = self.store._first[0] if self.store._first else self.store.next_id
        keep = dl.msg_id >= first
        if not np.all(keep):
            dl = Deliveries(
                dl.msg_id[keep], dl.dst[keep], dl.t_arrive[keep], dl.hop_src[keep], dl.rss_dbm[keep]
            )
        kind = self.store.lookup(dl.msg_id, "kind").astype(np.int64)
        if self.faults is not None:  # radios off, link loss, RSS bias (every backend alike)
            src = self.store.lookup(dl.msg_id, "src").astype(np.int64)
            dl = self.faults.deliveries(dl, src, np.isin(kind, BROADCAST_KINDS), self._sent_at)
            if dl.d == 0:
                return None
            kind = self.store.lookup(dl.msg_id, "kind").astype(np.int64)
        sent_t = self.store.lookup(dl.msg_id, "stamp").astype(np.float64)
        # delays run from the sender's own control tick (the grid plus its clock phase)
        tick = sent_t + self.tick_phase[self.store.lookup(dl.msg_id, "src").astype(np.int64)]
        for k in unique_ints(kind).tolist():
            sel = kind == k
            self._count(self.delivered, k, dl.dst[sel])
            self.delays[k].append((self.rep[dl.dst[sel]], dl.t_arrive[sel] - tick[sel]))
        return dl, kind, sent_t

    def settle(self) -> None:
        """At the end of the flight: count what the last period delivered (it arrived; no
        control period is left to use it)."""
        self._tally()

    def _absorb(self, t: float, own_est: FloatArray) -> knowledge.Inbox | None:
        """Take in the deliveries of the previous period: knowledge, then PingAll."""
        got = self._tally()
        self._delivered = None
        if got is None:
            return None
        dl, kind, sent_t = got
        self._delivered = dl
        src = self.store.lookup(dl.msg_id, "src").astype(np.int64)
        inbox = None
        if not self.ideal:  # ideal sensing knows the truth: no knowledge to keep
            inbox = self._inbox(dl, kind, src, sent_t)
            self.kn, _ = knowledge.take_in(self.rules, self.kn, inbox, own_est, t)
        if self.members is not None:
            el = (kind == int(MsgKind.ELECT)) | (kind == int(MsgKind.STATUS))
            if np.any(el):
                ref = self.store.lookup(dl.msg_id[el], "ref").astype(np.int64)
                self._elect_in = (dl.dst[el], src[el], ref)
        asked = kind == int(MsgKind.STATUS_REQUEST)
        if np.any(asked):  # the leaders asked for their status send it now
            self.proto = protocol.answer_requests(self.proto, t, unique_ints(dl.dst[asked]))
        if self.ping is not None:
            req = kind == int(MsgKind.PING_REQUEST)
            if np.any(req):
                self.ping.requests_arrived(dl.msg_id[req], dl.dst[req], src[req], dl.t_arrive[req])
            rep = kind == int(MsgKind.PING_REPLY)
            if np.any(rep):
                ref = self.store.lookup(dl.msg_id[rep], "ref").astype(np.int64)
                self.ping.replies_arrived(ref, dl.t_arrive[rep])
        return inbox

    def _inbox(
        self, dl: Deliveries, kind: IntArray, src: IntArray, sent_t: FloatArray
    ) -> knowledge.Inbox:
        """The deliveries with their messages' contents (state columns only for states)."""
        pos = np.zeros((dl.d, 3))
        vel = np.zeros((dl.d, 3))
        omega = np.zeros(dl.d)
        st = np.flatnonzero(np.isin(kind, knowledge.STATE_KINDS))
        if len(st):
            ids = dl.msg_id[st]
            put_rows(pos, st, self.store.lookup(ids, "pos"))
            put_rows(vel, st, self.store.lookup(ids, "vel"))
            omega[st] = self.store.lookup(ids, "omega")
        return knowledge.Inbox(
            dst=dl.dst,
            src=src,
            hop_src=dl.hop_src,
            kind=kind,
            t_arrive=dl.t_arrive,
            t_sent=sent_t,
            rss_dbm=dl.rss_dbm,
            pos=pos,
            vel=vel,
            omega=omega,
        )

    def _own_estimate(self, t: float, state: SwarmState) -> FloatArray:
        if self.ideal:
            return state.pos
        section = self.sc.sensing.gnss
        if self.gnss.due(section, t):
            # the runs share the GNSS section and fix together, each from its own generator
            self.gnss = self.gnss.take_fix_many(section, t, state.pos, self._fix_normals)
        return self.gnss.estimate(t, state.vel, state.pos[:, 2])

    def own_estimate_now(self, t: float, state: SwarmState) -> FloatArray:
        """The own position estimates at ``t`` without taking a fix (read-only)."""
        if self.ideal:
            return state.pos
        return self.gnss.estimate(t, state.vel, state.pos[:, 2])

    def observe(
        self,
        t: float,
        state: SwarmState,
        pi: IntArray,
        pj: IntArray,
        off: FloatArray,
        d: FloatArray,
    ) -> Sensed:
        """The controller's input at ``t``, the own position estimates and the threat sets.

        ``pi, pj, off, d``: the true neighbour pairs (i < j) closer than the neighbour list's
        cutoff, used by ideal sensing only.
        """
        own_est = self._own_estimate(t, state)
        if self.faults is not None:
            own_est = self.faults.gnss_estimate(t, own_est, state.vel)
        inbox = self._absorb(t, own_est)
        if self.members is not None:
            self._elect(t)
        link: Deliveries | None = None
        if self.ideal:
            obs, j = knowledge.ideal_observe(self.rules, state, pi, pj, off, d)
        else:
            if self.sc.sensing.rss.overhear and self._delivered is not None:
                self._overheard(self._delivered, state, pi, pj)
            if self.sc.sensing.rss.ap_beacons:
                link = self._ap_beacons(t, state)
            self.kn, obs, j = knowledge.observe(self.rules, self.kn, t, own_est, state.vel)
            self._count_ages(obs)
        if self.hold_hemmed:
            obs = replace(obs, layer_dz=state.pos[:, 2] - self.z_ref)
        ti, tj = knowledge.threat_pairs(obs, j)
        # with the leaders' link-layer beacons sampled: the followers that hear nothing
        deaf = None if link is None else knowledge.leader_unheard(self.rules, self.kn, t)
        doubt = separation.unsure(obs, self.has_leader, deaf)
        man = separation.manoeuvring(obs, self.sc.protocol.speed_threshold_mps, doubt)
        return Sensed(
            observation=obs,
            own_est=own_est,
            threat_i=ti,
            threat_j=tj,
            inbox=inbox,
            manoeuvring=man if self.rules.layer_scheme else None,
            status_age=None if self.ideal else knowledge.status_age(self.rules, self.kn, t),
            beacon_needed=separation.beacon_needed(obs, man, doubt),
            link_rss=link,
        )

    def _ap_beacons(self, t: float, state: SwarmState) -> Deliveries:
        """Each follower's RSS samples of its leader from the leader's link-layer beacons this
        control period (``sensing.rss.ap_beacons``): the path loss at the true distance plus
        shadowing from each run's own stream, kept above the receiver's sensitivity, after
        the faults (radios off, link loss, RSS bias) like any reception."""
        per = max(1, round(self.sc.timing.T0_s / AP_BEACON_S))
        links = self._ap_links
        if links is not None and links[0] is self.has_leader and self.faults is None:
            f, lead, band = links[1], links[2], links[3]
        else:
            f = np.flatnonzero(self.has_leader)
            lead = self.h.parent[f]
            if self.faults is not None:
                on = ~self.faults.radio_off[lead]
                f, lead = f[on], lead[on]
            band = self.topo.link_band(lead, f)
            # the links change only with who follows whom (without faults)
            self._ap_links = None if self.faults is not None else (self.has_leader, f, lead, band)
        if len(f) == 0:
            return Deliveries()
        dst, src = np.tile(f, per), np.tile(lead, per)
        t_arr = np.repeat(t - AP_BEACON_S * np.arange(per - 1, -1, -1), len(f))
        noise = np.take(self._ap_noise(per), f, axis=1).reshape(-1)
        return self._take_link_rss(state, dst, src, t_arr, np.tile(band, per), noise, t)

    def _take_link_rss(
        self,
        state: SwarmState,
        dst: IntArray,
        src: IntArray,
        t_arr: FloatArray,
        band: IntArray,
        noise: FloatArray,
        t_faults: float,
    ) -> Deliveries:
        """RSS samples of link-layer frames that carry no message (AP beacons, overheard
        frames) into knowledge: the path loss of ``band`` at the true distance plus
        ``shadowing_sigma_db`` times ``noise`` (standard normal, one per sample), kept above
        the receiver's sensitivity (noise floor + ``sinr_50_db``), then through the faults at
        ``t_faults`` (radios off, link loss, RSS bias) like any reception. Returns them, each
        ``msg_id`` its sample's row."""
        rss_s, ch = self.sc.sensing.rss, self.sc.network.channel
        A = np.where(band == BAND_2G4, rss_s.A_2g4_dbm, rss_s.A_5g_dbm)
        gap = take_rows(state.pos, dst) - take_rows(state.pos, src)
        mean = rss_dbm(np.linalg.norm(gap, axis=1), A, rss_s.q)
        rss = mean + rss_s.shadowing_sigma_db * noise
        rows = np.flatnonzero(rss >= ch.noise_floor_dbm + ch.sinr_50_db)
        dl = Deliveries(rows, dst[rows], t_arr[rows], src[rows], rss[rows])
        if self.faults is not None:
            dl = self.faults.deliveries(dl, dl.hop_src, np.ones(dl.d, dtype=bool), t_faults)
        self.kn = sensing.update_rss(
            self.kn,
            dl.dst,
            dl.hop_src,
            dl.rss_dbm,
            dl.t_arrive,
            band[dl.msg_id],
            rss_s.ewma_weight,
        )
        return dl

    def _overheard(self, dl: Deliveries, state: SwarmState, pi: IntArray, pj: IntArray) -> None:
        """RSS samples of the frames this period delivered, taken by the other UAVs that listen
        on the frame's channel within the neighbour list's cutoff of its sender
        (``sensing.rss.overhear``): the last hop of each delivered message, sent by
        ``hop_src`` on the channel of its link to the receiver. Shadowing from each run's own
        stream, drawn in a batch-independent order (run, local receiver, local sender, time)."""
        topo, n = self.topo, self.h.n
        chan = topo.link_channel(dl.hop_src, dl.dst)
        # one frame per (message, last-hop sender, channel); its own receivers do not overhear
        first = _first_rows(dl.msg_id, dl.hop_src, chan, n)
        f_msg, f_src, f_chan = dl.msg_id[first], dl.hop_src[first], chan[first]
        f_t = dl.t_arrive[first]
        a = np.concatenate([pi, pj])
        b = np.concatenate([pj, pi])
        order = argsort_ids(a)
        a, b = a[order], b[order]
        lo, hi = np.searchsorted(a, f_src, "left"), np.searchsorted(a, f_src, "right")
        cnt = hi - lo
        if not np.any(cnt):
            return
        fi = np.repeat(np.arange(len(f_src)), cnt)
        starts = np.repeat(lo - np.r_[0, np.cumsum(cnt)[:-1]], cnt)
        j = b[np.arange(len(fi)) + starts]
        c = f_chan[fi]
        keep = (topo.uplink_channel[j] == c) | (topo.ap_channel[j] == c)
        if self.faults is not None:
            keep &= ~self.faults.radio_off[j]
        # (of those on the channel, the frame's own receivers)
        on = np.flatnonzero(keep)
        keep[on[is_member(f_msg[fi[on]] * n + j[on], dl.msg_id * n + dl.dst)]] = False
        if not np.any(keep):
            return
        fi, j, c = fi[keep], j[keep], c[keep]
        src, t_arr = f_src[fi], f_t[fi]
        run = self.layout.run[j]
        # by run, local receiver, local sender, time: the local indices within a run keep the
        # global ones' order, so (receiver, sender) as one key sorts the same
        order = lexsort_ids_time(t_arr, j * n + src)
        j, c, src, t_arr, run = j[order], c[order], src[order], t_arr[order], run[order]
        band = np.where(c == topo.backbone_channel, BAND_2G4, BAND_5G)
        noise = self.rng_overhear.take(np.bincount(run, minlength=self.R))
        self._take_link_rss(state, j, src, t_arr, band, noise, float(t_arr.max()))

    def _ap_noise(self, per: int) -> FloatArray:
        """This period's standard normal draws for the AP beacons, ``(per, n)``: one per UAV
        and beacon whether it is sampled or not, from each run's own stream in blocks of
        ``AP_NOISE_BLOCK`` periods (one generator call per run and block, not per period),
        so a run draws the same numbers alone or in a batch."""
        if self._ap_buf is None or self._ap_k >= len(self._ap_buf):
            sizes = np.diff(self.off)
            self._ap_buf = np.concatenate(
                [
                    g.standard_normal((AP_NOISE_BLOCK, per, int(c)))
                    for g, c in zip(self.rng_ap, sizes, strict=True)
                ],
                axis=2,
            )
            self._ap_k = 0
        out = self._ap_buf[self._ap_k]
        self._ap_k += 1
        return out

    def _count_ages(self, obs: Observation) -> None:
        """Age of the leader knowledge the followers act on (for metrics.json)."""
        f = self.has_leader
        self.age_sum += np.bincount(
            self.rep[f], weights=obs.leader_age[f], minlength=self.R
        ) / np.maximum(np.bincount(self.rep[f], minlength=self.R), 1)
        np.maximum.at(self.age_max, self.rep[f], obs.leader_age[f])
        self.age_samples += 1
        lost = f & ~obs.has_leader
        self.holding += np.bincount(self.rep[lost], minlength=self.R)

    # ------------------------------------------------------------------ sending

    def _payload(
        self, t: float, state: SwarmState, own_est: FloatArray
    ) -> dict[str, NDArray[np.generic]]:
        ref = np.full(self.n, -1, dtype=np.int64)
        if self.members is not None:  # a successor's status and ELECT name whom it replaced
            ref = self.members.took_over.copy()
        return {
            "pos": own_est,
            "vel": state.vel,
            "omega": state.omega,
            "stamp": np.full(self.n, t),
            "ref": ref,
        }

    def send(self, t: float, state: SwarmState, sensed: Sensed, pi: IntArray, pj: IntArray) -> None:
        """The messaging core at ``t``: build the period's messages, hand them to the network.

        ``pi, pj``: the true neighbour pairs closer than the neighbour list's cutoff: the UAVs
        whose frames a beacon or state broadcast is evaluated at.
        """
        sizes = {
            MsgKind.STATUS: self.sc.protocol.status_bytes,
            MsgKind.LOCATION: self.sc.protocol.location_bytes,
            MsgKind.BEACON: self.sc.protocol.location_bytes,
            MsgKind.STATUS_REQUEST: self.sc.protocol.request_bytes,
        }
        pay = self._payload(t, state, sensed.own_est)
        speed = np.hypot(state.vel[:, 0], state.vel[:, 1])
        busy = getattr(self.net, "busy_ratio", None)  # what the radios measure, if modelled
        if busy is not None and self.sc.protocol.beacon_busy_target > 0.0:
            slow = protocol.congestion_step(
                self.sc.protocol, self.proto.slow, busy(), self.sc.timing.T0_s
            )
            self.proto = replace(self.proto, slow=slow)
            self.slowed += np.bincount(self.rep[slow > 1.0], minlength=self.R)
        self.proto, due = self.policy.due(
            self.periods,
            self.sc.protocol,
            self.proto,
            t,
            speed,
            state.omega,
            sensed.manoeuvring,
            sensed.beacon_needed,
            sensed.status_age,
            sensed.own_est,  # what a status carries (the payload's "pos")
            state.vel,
        )
        if self.faults is not None and np.any(self.faults.radio_off):
            on = ~self.faults.radio_off
            due = {k: v & on for k, v in due.items()}
        addressed = self.policy.address(
            due, self.addressing, (sensed.threat_i, sensed.threat_j), (pi, pj)
        )
        parts: list[Transmissions] = []
        for msg in addressed:
            if msg.broadcast:
                tx = messages.broadcasts(
                    self.topo, self.store, t, msg.kind, sizes[msg.kind], msg.src, msg.dst, pay
                )
                parts.append(_drop_self(tx))
            else:
                cols = {k: v[msg.src] for k, v in pay.items()}
                times = np.full(len(msg.src), t)
                parts.append(
                    messages.unicasts(
                        self.store, times, msg.kind, sizes[msg.kind], msg.src, msg.dst, cols
                    )
                )
            self._count(self.logical, int(msg.kind), msg.senders)
            if msg.kind == MsgKind.STATUS:
                self.status_log.append((t, msg.senders))
        if self.members is not None:
            parts.extend(self._elects(t, pay, pi, pj))
        if self.ping is not None:
            parts.extend(self._pings(t, pay))
        tx = Transmissions.concat(parts)
        if self.faults is not None:
            tx = self.faults.transmissions(tx)
            self._sent_at = t
        if tx.m and (self.jitter_s > 0 or np.any(self.tick_phase)):
            wait = self.tick_phase[tx.src]
            if self.jitter_s > 0:
                wait = wait + self._departure_jitter(tx.src)
            tx = replace(tx, t_sent=tx.t_sent + wait)
        rx_kind = tx.kind.take(tx.rx_msg)
        for k in unique_ints(tx.kind).tolist():
            self._count(self.offered, k, tx.rx_dst[rx_kind == k])
        self.pending = self._network(t, state.pos, tx)

    def _departure_jitter(self, src: IntArray) -> FloatArray:
        """Each message's wait on its host, from its run's generator (in message order)."""
        if self.R == 1:
            return self._host.take(np.array([len(src)])) * self.jitter_s
        out = np.empty(len(src))
        run = self.rep[src]
        order = np.argsort(run, kind="stable")  # each run's messages, in message order
        out[order] = self._host.take(np.bincount(run, minlength=self.R)) * self.jitter_s
        return out

    def _network(self, t: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        return self.net.step(t, self.sc.timing.T0_s, pos, tx)

    def _pings(self, t: float, pay: dict[str, NDArray[np.generic]]) -> list[Transmissions]:
        assert self.ping is not None
        out = []
        size = self.sc.protocol.ping_bytes
        req_id, at, to, t_arr = self.ping.replies_due()
        if len(req_id):
            cols = {k: v[at] for k, v in pay.items()}
            cols["stamp"] = np.maximum(t_arr, t)
            cols["ref"] = req_id
            out.append(
                messages.unicasts(
                    self.store, np.maximum(t_arr, t), MsgKind.PING_REPLY, size, at, to, cols
                )
            )
            self._count(self.logical, int(MsgKind.PING_REPLY), at)
        a, b = self.ping.requests(t)
        if len(a):
            cols = {k: v[a] for k, v in pay.items()}
            tx = messages.unicasts(
                self.store, np.full(len(a), t), MsgKind.PING_REQUEST, size, a, b, cols
            )
            self.ping.sent_requests(tx.msg_id, a, t)
            self._count(self.logical, int(MsgKind.PING_REQUEST), a)
            out.append(tx)
        return out

    # ------------------------------------------------------------------ results

    def leader_age(self, t: float) -> FloatArray:
        """``(n,)`` age at ``t`` of the leader state each follower holds (s; 0 with ideal
        sensing, NaN for the roots)."""
        age = np.zeros(self.n) if self.ideal else t - self.kn.leader_stamp
        return np.where(self.has_leader, age, np.nan)

    def broadcasts(self, r: int) -> tuple[FloatArray, IntArray]:
        """Run ``r``'s status broadcasts: tick times and senders (local indices)."""
        a, b = int(self.off[r]), int(self.off[r + 1])
        t = [np.full(int(np.sum((u >= a) & (u < b))), tick) for tick, u in self.status_log]
        u = [x[(x >= a) & (x < b)] - a for _, x in self.status_log]
        if not t:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        return np.concatenate(t), np.concatenate(u).astype(np.int64)

    def summary(self, r: int, duration_s: float) -> dict[str, Any]:
        """Run ``r``'s network metrics: NLP, ACM, delivery ratios, delays, routing."""
        control = int(sum(self.logical[int(k)][r] for k in CONTROL_KINDS))
        by_kind = {}
        for k in MsgKind:
            offered, done = int(self.offered[int(k)][r]), int(self.delivered[int(k)][r])
            if offered == 0 and self.logical[int(k)][r] == 0:
                continue
            dl = [dly[rep == r] for rep, dly in self.delays[int(k)]]
            delays = np.concatenate(dl) if dl else np.zeros(0)
            by_kind[k.name.lower()] = {
                "messages": int(self.logical[int(k)][r]),
                "receptions_offered": offered,
                "receptions_delivered": done,
                "delivery_ratio": done / offered if offered else None,
                "delay_mean_s": float(delays.mean()) if len(delays) else None,
                "delay_p95_s": float(np.percentile(delays, 95)) if len(delays) else None,
            }
        a, b = self.off[r], self.off[r + 1]
        stats = self.net.stats_of(r)
        out: dict[str, Any] = {
            "ACM": control / duration_s if duration_s > 0 else 0.0,
            "control_messages": control,
            "messages": by_kind,
            "network": stats,
            "routing_overhead_packets": stats.get("routing_packets", 0),
            "status_broadcasts": int(self.proto.status_sent[a:b].sum()),
            "leader_state_changes": int(self.proto.changes[a:b].sum()),
            "leader_age_mean_s": float(self.age_sum[r] / self.age_samples)
            if self.age_samples
            else 0.0,
            "leader_age_max_s": float(self.age_max[r]),
            "holding_uav_steps": int(self.holding[r]),
            "beacon_slowed_uav_steps": int(self.slowed[r]),
        }
        if self.ping is not None:
            out.update(self.ping.summary(duration_s, int(a), int(b)))
        return out

    def close(self) -> None:
        """Release the network backend (once)."""
        if not self._closed:
            self._closed = True
            self.net.close()


def _first_rows(msg_id: IntArray, hop_src: IntArray, chan: IntArray, n: int) -> IntArray:
    """The first row of each distinct ``(msg_id, hop_src, chan)``, in the order of the
    triples: ``np.unique`` of the stacked columns along ``axis=1`` with ``return_index``,
    computed on one integer key that sorts as the triples do (when it fits in 63 bits)."""
    if len(msg_id) == 0:
        return np.zeros(0, dtype=np.int64)
    lo_c, hi_c = int(chan.min()), int(chan.max())
    lo_m, hi_m = int(msg_id.min()), int(msg_id.max())
    if lo_c < 0 or lo_m < 0 or (hi_m + 1) * n * (hi_c + 1) >= 2**62:
        _, first = np.unique(np.stack([msg_id, hop_src, chan]), axis=1, return_index=True)
        return first
    key = (msg_id * n + hop_src) * (hi_c + 1) + chan
    _, first = np.unique(key, return_index=True)
    return first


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

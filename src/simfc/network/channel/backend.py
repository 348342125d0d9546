"""The ``channel`` backend itself: one instance carries the messages of one run or of a whole
batch of independent runs (see the package docstring for the model).

A period ``[t, t + dt)`` at a time: the new messages become frames (broadcasts) and jobs
(routed unicasts); the backbone adds its HELLOs and TCs; the contention of the period is worked
out from every frame it offers; then hop level by hop level every frame's attempts are drawn and
its queue scheduled, and the unicast hops that end within the period go on to their next hop.
What is due is returned, the rest waits inside.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from simfc.batch import combined_hierarchy
from simfc.network.base import Deliveries, FloatArray, IntArray, Transmissions
from simfc.network.channel.frames import FrameSource
from simfc.network.channel.mac import (
    XYZ,
    Contention,
    Timeline,
    contention,
    d2_of,
    deferral_collisions,
    schedule,
    synchronous_starts,
)
from simfc.network.channel.phy import AirTable, BoolArray, Phy
from simfc.network.channel.radio import Radio, Rx
from simfc.network.channel.replicas import Layout, Streams
from simfc.network.channel.routes import RouteCache
from simfc.network.channel.stats import Counters
from simfc.network.channel.tables import (
    DATA,
    HELLO,
    QUEUE_DROP,
    RETRY_EXHAUSTED,
    TC,
    Frames,
    Jobs,
    Pending,
    Receptions,
    all_,
    any_,
    cat,
    const,
    first_of_runs,
    ints,
    is_sorted,
    take,
    where_,
)
from simfc.network.propagation import BAND_2G4, BAND_5G
from simfc.network.routing import BackboneRouting, TreeRoutes, expand
from simfc.network.topology import RadioTopology
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy
from simfc.vec import lexsort_seq_time

_DELIVERY_FIELDS = tuple(f.name for f in fields(Deliveries))


BUSY_WINDOW_S = 1.0  # the busy ratio's averaging time (an EWMA's time constant)


@dataclass
class _Out:
    """A period's deliveries: due now (statistics recorded) and arriving later."""

    done: list[Deliveries] = field(default_factory=list)
    later: list[Pending] = field(default_factory=list)


def _own_channels(topo: RadioTopology, backbone_channel: int) -> IntArray:
    chans = np.unique(np.concatenate([topo.ap_channel, topo.uplink_channel, [backbone_channel]]))
    return chans[chans >= 0].astype(np.int64)


class ChannelNetwork(FrameSource):
    """The statistical two-layer Wi-Fi network of one run or of a batch of runs.

    Run ``r`` of the batch owns the UAVs ``off[r] .. off[r + 1]``: positions, transmissions
    and deliveries carry global UAV indices. Runs never interact (contention, interference,
    carrier sense, routing and queues are per run) and each draws from its own generator as it
    would alone, so every run's deliveries and statistics are bit-identical to those of an
    instance that carries that run alone.
    """

    def __init__(
        self,
        scenarios: Sequence[Scenario],
        hierarchies: Sequence[Hierarchy],
        rngs: Sequence[np.random.Generator],
    ):
        if not (len(scenarios) == len(hierarchies) == len(rngs) >= 1):
            raise ValueError("one scenario, hierarchy and generator per run")
        sc0 = scenarios[0]
        self.section = sec = sc0.network.channel
        rss = sc0.sensing.rss
        for s in scenarios[1:]:
            if s.network.channel != sec or s.sensing.rss != rss:
                raise ValueError(
                    "the runs of one channel backend must share [network.channel] and [sensing.rss]"
                )
        self.R = R = len(scenarios)
        h, off = combined_hierarchy(hierarchies)
        topos = [RadioTopology.build(x, sec) for x in hierarchies]
        self.topology = topo = RadioTopology.concat(topos, h, off)
        self.phy = Phy.build(sec, rss)
        self._air = AirTable(self.phy)
        self.n = n = h.n
        self.tree = TreeRoutes.build(topo)
        self.routing = BackboneRouting.concat(
            [BackboneRouting.build(x, sec, g) for x, g in zip(topos, rngs, strict=True)], off
        )
        own = [_own_channels(x, sec.backbone_channel) for x in topos]
        self.channels = chans = np.unique(np.concatenate(own))
        nc = len(chans)
        self._own = [(c.tolist(), np.searchsorted(chans, c).tolist()) for c in own]
        self.layout = lay = Layout.build([x.n for x in hierarchies], nc)
        self.chan_band = np.where(chans == sec.backbone_channel, BAND_2G4, BAND_5G)
        self.bb_chan = int(np.searchsorted(chans, sec.backbone_channel))
        self._ap_ci = np.searchsorted(chans, topo.ap_channel)
        self._up_ci = np.searchsorted(chans, topo.uplink_channel)
        # the AP a UAV is a station of (its leader), -1 on the backbone
        self._station_of = np.where(topo.backbone, -1, h.parent).astype(np.int64)
        bb_count = np.bincount(lay.rep[self.routing.nodes], minlength=R)
        self._bb_start = np.cumsum(bb_count) - bb_count
        self._bb_count = bb_count
        self.routes = RouteCache(self.tree, self.routing, lay.rep, self._hop_fields)
        self.radio = Radio(self.phy, sec, lay, Streams(rngs))
        self.counters = Counters(R, nc)
        self._busy = np.full(lay.n_keys, -np.inf)  # per interface: end of its last frame
        self._touched = np.zeros(lay.n_keys, dtype=bool)  # (for the period's Timeline)
        self._att = np.ones(R * nc)  # attempts per unicast frame last period, per run-channel
        self._pos = np.zeros((n, 3))
        self._xyz: XYZ = (np.zeros(n), np.zeros(n), np.zeros(n))
        self._bf: Frames | None = None  # broadcast and routing frames waiting
        self._brx: Receptions | None = None
        self._new: list[Frames | None] = []  # the period's new broadcast and routing frames
        self._new_rx: list[Receptions | None] = []
        self._jobs: Jobs | None = None
        self._pend: Pending | None = None
        self._alive = np.zeros(0, dtype=bool)
        self._seq = self._bid = 0
        self._t = 0.0
        self._hop_rss: FloatArray = np.zeros((0, 1))  # mean RSS of the period's later hops, per job
        # each UAV's radio's busy ratio of its uplink channel (an EWMA over ~1 s)
        self._busy_ratio = np.zeros(n)
        self._up_key = lay.key(self._up_ci, np.arange(n))

    # ------------------------------------------------------------------ small helpers

    @property
    def off(self) -> IntArray:
        return self.layout.off

    # ------------------------------------------------------------------ the step

    def step(self, t: float, dt: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        """Take the messages sent in ``[t, t + dt)`` (global UAV indices, every run's), return
        those arriving in it, grouped by run (each run's in the order it has alone)."""
        t1 = t + dt
        self._t = t
        self._pos = np.asarray(pos, dtype=np.float64)
        self._xyz = (self._pos[:, 0].copy(), self._pos[:, 1].copy(), self._pos[:, 2].copy())
        self.routing.expire(t)
        out = _Out()
        self._new, self._new_rx = [self._bf], [self._brx]
        self._inject(tx, t, out.done)
        self._routing_traffic(t, t1)
        self._brx = cat(self._new_rx)
        # level 0: every broadcast/routing frame waiting, and the unicast hops that are ready
        parts = self._new
        jobs = self._jobs
        self._alive = np.ones(len(jobs) if jobs is not None else 0, dtype=bool)
        if jobs is not None:
            due = where_(jobs.ready < t1)
            if len(due):
                parts.append(self._job_frames(jobs, due)[0])
        F: Frames | None = cat(parts)
        deferred: list[Frames] = []
        tc_sent: list[tuple[IntArray, FloatArray]] = []
        if F is not None:
            if self.R > 1:  # by run, each run's frames in their own order
                rep = self._run(F.src)
                if not is_sorted(rep):
                    F = take(F, np.argsort(rep, kind="stable"))
            rx = self._receptions(F)
            C = self._load(F, rx, dt)
            self._measure_busy(C, dt)
            tl = Timeline(self._busy, self._touched, t, t1)
            level: tuple[Frames | None, Rx] = (F, rx)
            hops_only = False  # levels after the first: unicast hops only
            while level[0] is not None:
                level = self._level(level[0], level[1], C, tl, out, deferred, tc_sent, hops_only)
                hops_only = True
            tl.commit(self._busy)
        else:
            self._measure_busy(None, dt)
        self.counters.elapsed += dt
        self._finish(deferred, tc_sent, t1)
        done = self._due(out, t1)
        self.counters.flush()
        return done

    def busy_ratio(self) -> FloatArray:
        """``(n,)`` the busy ratio each UAV's radio measures on its uplink channel: the load of
        its carrier-sense neighbourhood (:attr:`.mac.Contention.rho`: DIFS, backoff, frames and
        ACKs per second; above 1 the medium is saturated and frames queue), averaged over
        about ``BUSY_WINDOW_S``. A UAV whose interface sent nothing in a period measures its
        channel's mean over the interfaces that did (one carrier-sense clique in a compact
        flock)."""
        return self._busy_ratio

    def _measure_busy(self, C: Contention | None, dt: float) -> None:
        x = np.zeros(self.n)
        if C is not None and len(C.key):
            group = C.key // self.layout.n_max  # run and channel
            ng = self.R * self.layout.n_chan
            mean = np.bincount(group, weights=C.rho, minlength=ng) / np.maximum(
                np.bincount(group, minlength=ng), 1
            )
            x = mean[self._up_key // self.layout.n_max]
            at = np.minimum(C.key.searchsorted(self._up_key), len(C.key) - 1)
            own = C.key[at] == self._up_key
            x[own] = C.rho[at[own]]
        w = min(1.0, dt / BUSY_WINDOW_S)
        self._busy_ratio += w * (x - self._busy_ratio)

    def _load(self, F: Frames, rx: Rx, dt: float) -> Contention:
        """Contention of the period, from its level-0 frames and the later hops of its
        multi-hop packets (assumed to follow within the period)."""
        phy, lay = self.phy, self.layout
        rx_f, _, _, mean = rx
        s_min = const(len(F), np.inf, np.float64).copy()
        if len(rx_f):
            starts = where_(first_of_runs(rx_f))
            s_min[rx_f[starts]] = np.minimum.reduceat(mean, starts)
        key, air_l, uni, smin = [F.key], [F.air], [F.unicast], [s_min]
        jobs, j = self._jobs, F.job[F.job >= 0]
        if len(j) and jobs is not None:
            self._hop_rss = np.empty(jobs.hop_key.shape)
            c = np.arange(jobs.route.shape[1] - 1)[None, :]
            later = (c > jobs.hop[j][:, None]) & (c < jobs.nhops[j][:, None])
            r, c = later.nonzero()
            if len(r):
                jr = j[r]
                a, b = jobs.route[jr, c], jobs.route[jr, c + 1]
                key.append(jobs.hop_key[jr, c])
                air_l.append(jobs.hop_air[jr, c])
                uni.append(const(len(r), True, np.bool_))
                rss = phy.mean_rss(d2_of(self._xyz, a, b), jobs.hop_band[jr, c])
                smin.append(rss)
                self._hop_rss[jr, c] = rss  # the mean RSS of these hops' receptions
        if len(key) == 1:
            K, air, UN, SM = key[0], air_l[0], uni[0], smin[0]
        else:
            K, air, UN = np.concatenate(key), np.concatenate(air_l), np.concatenate(uni)
            SM = np.concatenate(smin)
        access = phy.difs + 0.5 * self.section.cw_min * phy.slot + air
        access = access + np.where(UN, phy.sifs + phy.ack_s, 0.0)
        weight = np.where(UN, self._att[K // lay.n_max], 1.0)
        return contention(
            phy, self.section, lay, self._xyz, self._pos, self.chan_band, K, access, air,
            weight, SM, dt,
        )  # fmt: skip

    # ------------------------------------------------------------------ one hop level

    def _level(
        self,
        F: Frames,
        rx: Rx,
        C: Contention,
        tl: Timeline,
        out: _Out,
        deferred: list[Frames],
        tc_sent: list[tuple[IntArray, FloatArray]],
        hops_only: bool,
    ) -> tuple[Frames | None, Rx]:
        """Send one hop level of frames (sorted by run; ``hops_only``: all unicast hops, one
        reception each); returns the next level (the hops ready within the period)."""
        phy, lay, cn = self.phy, self.layout, self.counters
        key = F.key
        q = C.key.searchsorted(key)
        air = F.air
        rep_f = self._run(F.src)
        sync = (
            synchronous_starts(
                C, q, key, F.ready, F.seq, tl.busy0, tl.t, phy.slot, self._xyz, lay.n_max
            )
            if self.section.synchronous_starts and not hops_only
            else None
        )
        ack: FloatArray | float = (
            phy.sifs + phy.ack_s if hops_only else np.where(F.unicast, phy.sifs + phy.ack_s, 0.0)
        )
        p_first = None
        if self.section.burst_timeline and not hops_only:
            p_first = deferral_collisions(
                phy, self.section, self._xyz, F.src, key // lay.n_max, self.chan_band[F.chan],
                key, F.ready, F.seq, phy.difs + air + ack, tl.t,
            )  # fmt: skip
        res = self.radio.transmit(self._xyz, rep_f, q, C, rx, air, sync, p_first)
        attempts, ok, rss, cause = res.attempts, res.ok, res.rss, res.cause
        if res.fails is not None:
            cn.attempt_fail += res.fails
        service = (attempts * (phy.difs + air + ack) + res.backoff) / C.a[q]
        finish, late = schedule(lay, key, F.ready, F.seq, service, tl)
        arrive = finish - ack
        sent = ~late
        all_sent = not any_(late)
        if not all_sent:
            deferred.append(take(F, late))
        # statistics of the frames sent
        on_air = attempts * (air + ack)
        if not all_sent:
            on_air = np.where(sent, on_air, 0.0)
        rc = F.chan if lay.R == 1 else rep_f * lay.n_chan + F.chan
        cn.on_air(rc, on_air, on_air * np.minimum(1.0, C.rho[q]))
        if all_sent:
            cn.sent(rep_f, attempts)
        else:
            cn.sent(rep_f[sent], attempts[sent])
        if not hops_only:
            rmask = sent & (F.role != DATA)
            if any_(rmask):
                cn.routing_sent(rep_f[rmask], F.role[rmask], F.size[rmask])
                tcm = rmask & (F.role == TC)
                tc_sent.append((F.src[tcm], arrive[tcm]))
        uni = None if hops_only and all_sent else sent if hops_only else sent & F.unicast
        if uni is None or any_(uni):  # attempts per unicast frame, per run and channel
            ru, au = (rc, attempts) if uni is None else (rc[uni], attempts[uni])
            n_att = np.bincount(ru, weights=au, minlength=len(self._att))
            n_fr = np.bincount(ru, minlength=len(self._att))
            self._att = np.where(n_fr > 0, n_att / np.maximum(n_fr, 1), self._att)
        rx_f, rx_n, _, _ = rx
        if hops_only:  # one reception per frame, in frame order
            return self._hops(F, rx, ok, rss, cause, arrive, None if all_sent else sent, tl.t1, out)
        # receptions: 1 data broadcast, 2 HELLO, 3 unicast hop, 0 not sent (or TC)
        code = (np.where(F.unicast, 3, np.where(F.role == HELLO, 2, 1)) * sent).astype(np.int8)
        code_rx = code[rx_f]
        data = code_rx == 1
        good = where_(data & ok)
        if len(good):
            f = rx_f[good]
            now = arrive[f] < tl.t1
            if not all_(now):
                late_rx, late_f = good[~now], f[~now]
                out.later.append(
                    Pending(
                        msg_id=F.msg_id[late_f],
                        dst=rx_n[late_rx],
                        t_arrive=arrive[late_f],
                        hop_src=F.src[late_f],
                        rss_dbm=rss[late_rx],
                        kind=F.kind[late_f],
                        t_sent=F.t_sent[late_f],
                    )
                )
                good, f = good[now], f[now]
            out.done.append(
                Deliveries(
                    msg_id=F.msg_id[f],
                    dst=rx_n[good],
                    t_arrive=arrive[f],
                    hop_src=F.src[f],
                    rss_dbm=rss[good],
                )
            )
            # statistics per frame: its receptions share the message and the arrival
            per_f = np.bincount(f, minlength=len(F))
            fr = where_(per_f > 0)
            cn.record(rep_f[fr], F.kind[fr], arrive[fr] - F.t_sent[fr], per_f[fr])
        bad = where_(data & ~ok)
        if len(bad):
            fb = rx_f[bad]
            cn.lose(rep_f[fb], F.kind[fb], cause[bad])
        heard = where_((code_rx == 2) & ok)
        if len(heard):
            f = rx_f[heard]
            cn.hello_rx += np.bincount(rep_f[f], minlength=self.R)
            self.routing.hear(F.src[f], rx_n[heard], arrive[f])
        return self._hops(F, rx, ok, rss, cause, arrive, code_rx == 3, tl.t1, out)

    def _hops(
        self,
        F: Frames,
        rx: Rx,
        ok: BoolArray,
        rss: FloatArray,
        cause: IntArray,
        arrive: FloatArray,
        uni_rx: BoolArray | None,
        t1: float,
        out: _Out,
    ) -> tuple[Frames | None, Rx]:
        """Outcome of the unicast hops sent (receptions ``uni_rx``; None: every frame is one,
        sent, with its reception at its own row): lost, delivered, or on to the next hop."""
        if self._jobs is None:
            return None, rx
        if uni_rx is None:
            ri = jf = np.arange(len(F))
        else:
            ri = where_(uni_rx)
            if not len(ri):
                return None, rx
            jf = rx[0][ri]
        jobs, cn = self._jobs, self.counters
        j = F.job[jf]
        bad = ~ok[ri]
        if any_(bad):
            c = RETRY_EXHAUSTED if self.section.retry_limit > 0 else cause[ri[bad]]
            jb = j[bad]
            cn.lose(self._run(jobs.dst[jb]), jobs.kind[jb], c)
            self._alive[jb] = False
            j, jf, ri = j[~bad], jf[~bad], ri[~bad]
        jobs.hop[j] += 1
        jobs.ready[j] = arrive[jf]
        end = jobs.hop[j] == jobs.nhops[j]
        if any_(end):
            je, fe, re = j[end], jf[end], ri[end]
            self._alive[je] = False
            now = arrive[fe] < t1
            if not all_(now):
                jl, fl = je[~now], fe[~now]
                out.later.append(
                    Pending(
                        msg_id=jobs.msg_id[jl],
                        dst=jobs.dst[jl],
                        t_arrive=arrive[fl],
                        hop_src=F.src[fl],
                        rss_dbm=rss[re[~now]],
                        kind=jobs.kind[jl],
                        t_sent=jobs.t_sent[jl],
                    )
                )
                je, fe, re = je[now], fe[now], re[now]
            out.done.append(
                Deliveries(
                    msg_id=jobs.msg_id[je],
                    dst=jobs.dst[je],
                    t_arrive=arrive[fe],
                    hop_src=F.src[fe],
                    rss_dbm=rss[re],
                )
            )
            cn.record(self._run(jobs.dst[je]), jobs.kind[je], arrive[fe] - jobs.t_sent[je])
        nxt = j[~end & (arrive[jf] < t1)]
        if not len(nxt):
            return None, rx
        F2, b = self._job_frames(jobs, nxt)
        m = len(nxt)  # a later hop of the period: its mean RSS is known (``_load``)
        return F2, (np.arange(m), b, const(m, -1), self._hop_rss[nxt, jobs.hop[nxt]])

    # ------------------------------------------------------------------ end of the period

    def _finish(
        self, deferred: list[Frames], tc_sent: list[tuple[IntArray, FloatArray]], t1: float
    ) -> None:
        """Queue limits and the MSDU lifetime on the frames left waiting at ``t1``; TCs
        applied; tables pruned."""
        D: Frames | None = cat(deferred)
        cn = self.counters
        self._bf = None
        keep = ints()
        if D is not None:
            key = D.key
            o = lexsort_seq_time(D.seq, D.ready, key)
            first = first_of_runs(key[o])
            start = np.maximum.accumulate(np.where(first, np.arange(len(o)), 0))
            drop = np.zeros(len(D), dtype=bool)
            drop[o] = np.arange(len(o)) - start >= self.section.queue_packets
            # 802.11's MSDU lifetime: a frame that has waited that long is discarded
            life = self.section.msdu_lifetime_ms * 1e-3
            if life > 0.0:
                drop |= t1 - D.ready > life
            if any_(drop):
                dj = D.job[drop & (D.job >= 0)]
                if len(dj) and self._jobs is not None:
                    cn.lose(self._run(self._jobs.dst[dj]), self._jobs.kind[dj], QUEUE_DROP)
                    self._alive[dj] = False
                db = drop & (D.bid >= 0) & (D.role == DATA)
                if any_(db) and self._brx is not None:
                    lo = np.searchsorted(self._brx.bid, D.bid[db], side="left")
                    hi = np.searchsorted(self._brx.bid, D.bid[db], side="right")
                    cn.lose(
                        np.repeat(self._run(D.src[db]), hi - lo),
                        np.repeat(D.kind[db], hi - lo),
                        QUEUE_DROP,
                    )
            bf = take(D, ~drop & (D.job < 0))
            if len(bf):
                self._bf = bf
                keep = np.sort(bf.bid[bf.bid >= 0])
        if self._brx is not None:
            lo = np.searchsorted(self._brx.bid, keep, side="left")
            hi = np.searchsorted(self._brx.bid, keep, side="right")
            self._brx = take(self._brx, expand(lo, hi - lo)[1]) if any_(hi > lo) else None
        if self._jobs is not None:
            self._jobs = take(self._jobs, self._alive) if any_(self._alive) else None
        if tc_sent:
            self.routing.advertise(
                np.concatenate([s for s, _ in tc_sent]), np.concatenate([w for _, w in tc_sent])
            )

    def _due(self, out: _Out, t1: float) -> Deliveries:
        """The deliveries arriving before ``t1``; the others wait inside."""
        P: Pending | None = cat([*out.later, self._pend])
        self._pend = None
        if P is not None:
            now = P.t_arrive < t1
            if not all_(now):
                self._pend = take(P, ~now)
                P = take(P, now)
            if len(P):
                self.counters.record(self._run(P.dst), P.kind, P.t_arrive - P.t_sent)
                out.done.append(
                    Deliveries(
                        msg_id=P.msg_id,
                        dst=P.dst,
                        t_arrive=P.t_arrive,
                        hop_src=P.hop_src,
                        rss_dbm=P.rss_dbm,
                    )
                )
        parts = [d for d in out.done if d.d]
        if not parts:
            return Deliveries()
        if len(parts) == 1:
            d = parts[0]
        else:
            d = Deliveries(
                *[np.concatenate([getattr(p, f) for p in parts]) for f in _DELIVERY_FIELDS]
            )
        if self.R > 1:
            rep = self._run(d.dst)
            if not is_sorted(rep):
                o = np.argsort(rep, kind="stable")
                d = Deliveries(*[getattr(d, f)[o] for f in _DELIVERY_FIELDS])
        return d

    # ------------------------------------------------------------------ statistics

    def stats_of(self, r: int) -> dict[str, Any]:
        """Run ``r``'s counters for ``metrics.json`` (those of an instance carrying it alone)."""
        rep = self.layout.rep
        waiting = 0
        for tab, who in ((self._jobs, "dst"), (self._pend, "dst"), (self._bf, "src")):
            if tab is not None:
                waiting += int(np.count_nonzero(rep[getattr(tab, who)] == r))
        R = self.routing
        eu, _ = R.edges
        lu, _ = R.links(self._t)
        routing = {
            "topology_refreshes": int(R.refreshes[r]),
            "advertised_links": int(np.count_nonzero(rep[eu] == r)),
            "symmetric_links": int(np.count_nonzero(rep[lu] == r)),
        }
        chans, idx = self._own[r]
        return self.counters.report(r, chans, idx, waiting, routing)

    def stats(self) -> dict[str, Any]:
        """The counters of a backend carrying one run (a batch: :meth:`stats_of`)."""
        if self.R != 1:
            raise ValueError("this backend carries several runs: use stats_of(r)")
        return self.stats_of(0)

    def close(self) -> None:
        return None


def factory(scenario: Scenario, hierarchy: Hierarchy, rng: np.random.Generator) -> ChannelNetwork:
    """The backend of one run."""
    return ChannelNetwork([scenario], [hierarchy], [rng])


def factory_many(
    scenarios: list[Scenario],
    hierarchies: list[Hierarchy],
    rngs: list[np.random.Generator],
) -> ChannelNetwork:
    """One backend for a batch of independent runs (run ``r`` with UAVs from ``off[r]``)."""
    return ChannelNetwork(scenarios, hierarchies, rngs)

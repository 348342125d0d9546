"""The ``channel`` network: a fast statistical model of the paper's two-layer Wi-Fi (Sec. V-A).

Radio layout (:class:`~simfc.network.topology.RadioTopology`): layer 1 shares one 2.4 GHz ad hoc
channel; every leader runs a 5 GHz AP for its followers on its cluster's channel. A message is
one or more *frames*: a broadcast is one frame per channel its receivers listen on (no ACK, no
retry, basic rate); a unicast is routed (:mod:`simfc.network.routing`) and every hop is a frame
on that hop's channel, with its own success draw, ACK and up to ``retry_limit`` retries.

One control period ``[t, t + dt)`` at a time, all frames as arrays:

1. *Airtime* (802.11a/g OFDM): preamble + SIGNAL, then ``ceil((16 + 8 (payload + MAC/LLC/IP/UDP
   overheads) + 6) / bits per symbol)`` 4-us symbols; a unicast adds SIFS + ACK at the basic
   rate; each attempt adds DIFS + a backoff of ``U{0..CW}`` slots (CW doubling per retry).
2. *Contention*, per channel, from the load the period offers (new frames, backlog, routing,
   and the later hops of the period's multi-hop packets): ``u`` is each transmitter's airtime
   per second; a k-d tree of the channel's transmitters gives their carrier-sense neighbours
   (mean RSS >= ``cs_threshold_dbm``). With ``rho`` = own + neighbours' load, a transmitter
   gets the medium a fraction ``a = 1 - (rho - u) / max(1, rho)`` of the time (all it wants
   below saturation, its proportional share above). Each neighbour is backlogged with
   probability ``min(1, u / a)``; with ``n_b`` their sum, a frame meets a contender in the same
   backoff slot with probability ``1 - (1 - 2 / (cw_min + 2)) ** n_b`` (Bianchi's per-slot
   attempt probability) and is lost (*collision*).
3. *Hidden terminals*: transmitters on the channel beyond carrier-sense range do not defer.
   Each overlaps a frame with probability ``1 - exp(-lambda (T_frame + T_other))`` (``lambda``
   its frame rate); the powers of those that overlap add up as interference at each receiver.
   Only interferers whose mean power at the sender could matter are looked at: above
   ``interference_floor_dbm`` and above the frame's weakest signal minus ``sinr_50_db`` minus
   ``interference_margin_db``.
4. *Reception*: ``RSS = A - 10 q log10(d) + w`` (:mod:`~simfc.network.propagation` with the RSS
   sensing's own parameters; shadowing ``w`` drawn per reception and attempt),
   ``SINR = RSS - 10 log10(N + I)``, packet error rate the logistic
   ``1 / (1 + exp((SINR - sinr_50_db) / sinr_slope_db))`` (one curve for every rate and size:
   its defaults fit 6 Mb/s BPSK 1/2 and short frames). A loss is a *collision* when the frame
   met a same-slot contender or would have passed without the interference, else a
   *per_error*.
5. *Queueing*: every transmitter interface is a FIFO; a frame's service time is its attempts'
   time divided by ``a``; start and finish come from the Lindley recursion. Frames that cannot
   start within the period wait for the next one; beyond ``queue_packets`` waiting frames an
   interface drops the newest (*queue_drop*).

Multi-hop packets are resolved hop level by hop level within the period; a packet whose hop
ends after the period stays inside the backend and comes out of a later :meth:`step`.
Deliveries carry the RSS of the last hop's frame. See ``docs/network.md`` for every constant.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from simfc.network.base import Deliveries, FloatArray, IntArray, MsgKind, Transmissions
from simfc.network.propagation import BAND_2G4, BAND_5G, distance_m
from simfc.network.routing import BackboneRouting, TreeRoutes, expand
from simfc.network.topology import RadioTopology
from simfc.scenario import ChannelSection, RssSection, Scenario
from simfc.swarm import Hierarchy

BoolArray = NDArray[np.bool_]

CAUSES = ("per_error", "collision", "queue_drop", "no_route", "retry_exhausted")
PER_ERROR, COLLISION, QUEUE_DROP, NO_ROUTE, RETRY_EXHAUSTED = range(len(CAUSES))
DATA, HELLO, TC, TC_RELAY = 0, 1, 2, 3  # frame roles
SERVICE_TAIL_BITS = 16 + 6  # OFDM SERVICE field and tail bits around the PSDU
DELAY_MIN_S, DELAY_BINS_PER_DECADE, DELAY_DECADES = 1e-6, 20, 9  # delay histogram, 1 us..1000 s


@dataclass(frozen=True)
class Phy:
    """The constants of :class:`ChannelSection` in SI units (per band where they differ)."""

    slot: float
    sifs: float
    difs: float
    preamble: float
    symbol: float
    overhead_bytes: int
    rate_bps: FloatArray  # (2,) unicast data rate by band
    basic_bps: float
    ack_s: float
    A: FloatArray  # (2,) mean RSS at 1 m by band (dBm)
    q: float
    sigma_db: float
    noise_dbm: float
    noise_mw: float
    r_cs: FloatArray  # (2,) carrier-sense (and link) range by band (m)
    r_int: FloatArray  # (2,) distance of the interference floor by band (m)

    @classmethod
    def build(cls, ch: ChannelSection, rss: RssSection) -> Phy:
        A = np.array([rss.A_2g4_dbm, rss.A_5g_dbm])
        pre, sym, basic = ch.preamble_us * 1e-6, ch.symbol_us * 1e-6, ch.basic_rate_mbps * 1e6
        return cls(
            slot=ch.slot_us * 1e-6,
            sifs=ch.sifs_us * 1e-6,
            difs=ch.difs_us * 1e-6,
            preamble=pre,
            symbol=sym,
            overhead_bytes=ch.mac_overhead_bytes + ch.ip_udp_overhead_bytes,
            rate_bps=np.array([ch.rate_2g4_mbps, ch.rate_5g_mbps]) * 1e6,
            basic_bps=basic,
            ack_s=float(_airtime(np.array([ch.ack_bytes]), basic, pre, sym)[0]),
            A=A,
            q=rss.q,
            sigma_db=rss.shadowing_sigma_db,
            noise_dbm=ch.noise_floor_dbm,
            noise_mw=10.0 ** (ch.noise_floor_dbm / 10.0),
            r_cs=distance_m(np.full(2, ch.cs_threshold_dbm), A, rss.q),
            r_int=distance_m(np.full(2, ch.interference_floor_dbm), A, rss.q),
        )

    def airtime(self, payload_bytes: IntArray, rate_bps: FloatArray | float) -> FloatArray:
        """Duration (s) of a data frame carrying ``payload_bytes`` of UDP payload."""
        return _airtime(payload_bytes + self.overhead_bytes, rate_bps, self.preamble, self.symbol)

    def mean_rss(self, d2: FloatArray, band: IntArray) -> FloatArray:
        """Mean RSS (dBm) at squared distance ``d2`` (m^2): ``A - 10 q log10(max(d, 1))``."""
        return self.A[band] - 5.0 * self.q * np.log10(np.maximum(d2, 1.0))


def _airtime(
    psdu_bytes: IntArray, rate_bps: FloatArray | float, preamble: float, symbol: float
) -> FloatArray:
    n_sym = np.ceil((SERVICE_TAIL_BITS + 8.0 * psdu_bytes) / (np.asarray(rate_bps) * symbol) - 1e-9)
    return preamble + n_sym * symbol


def per_logistic(sinr_db: FloatArray, sinr_50_db: float, slope_db: float) -> FloatArray:
    """Packet error rate at ``sinr_db``: 1/2 at ``sinr_50_db``, falling e-fold per ``slope_db``."""
    z = np.clip((sinr_db - sinr_50_db) / slope_db, -60.0, 60.0)
    return 1.0 / (1.0 + np.exp(z))


# --------------------------------------------------------------------------- tables


def _take(obj: Any, idx: IntArray | BoolArray) -> Any:
    return replace(obj, **{f.name: getattr(obj, f.name)[idx] for f in fields(obj)})


def _cat(parts: list[Any]) -> Any:
    """The rows of the (non-empty) tables as one, 2-D fields padded with -1; None if none."""
    parts = [p for p in parts if p is not None and len(p)]
    if len(parts) < 2:
        return parts[0] if parts else None
    out = {}
    for f in fields(parts[0]):
        arrs = [getattr(p, f.name) for p in parts]
        if arrs[0].ndim == 2:
            w = max(a.shape[1] for a in arrs)
            arrs = [np.pad(a, ((0, 0), (0, w - a.shape[1])), constant_values=-1) for a in arrs]
        out[f.name] = np.concatenate(arrs)
    return type(parts[0])(**out)


@dataclass(frozen=True)
class Frames:
    """Frames to send, one row each."""

    src: IntArray  # sending UAV
    chan: IntArray  # index into ChannelNetwork.channels
    band: IntArray
    size: IntArray  # UDP payload (bytes)
    unicast: BoolArray
    ready: FloatArray  # when it joined its interface's queue (s)
    kind: IntArray
    role: IntArray  # DATA, HELLO, TC, TC_RELAY
    job: IntArray  # row of its packet in the job table (a unicast hop), else -1
    bid: IntArray  # id of its receptions (a broadcast), else -1
    seq: IntArray  # creation order (FIFO tie-break)
    msg_id: IntArray  # the message it carries (-1: routing)
    t_sent: FloatArray  # when the message was sent

    def __len__(self) -> int:
        return len(self.src)


@dataclass(frozen=True)
class Receptions:
    """Receivers of broadcast frames (data and HELLO), sorted by ``bid``."""

    bid: IntArray
    dst: IntArray

    def __len__(self) -> int:
        return len(self.bid)


@dataclass(frozen=True)
class Jobs:
    """Unicast packets in the network: route, next hop and when that hop is ready."""

    msg_id: IntArray
    dst: IntArray
    kind: IntArray
    size: IntArray
    t_sent: FloatArray
    route: IntArray  # (j, W) UAV indices, -1 padded
    nhops: IntArray
    hop: IntArray  # next hop: route[hop] -> route[hop + 1]
    ready: FloatArray

    def __len__(self) -> int:
        return len(self.msg_id)


@dataclass(frozen=True)
class Pending:
    """Deliveries arriving after the period in which they were computed."""

    msg_id: IntArray
    dst: IntArray
    t_arrive: FloatArray
    hop_src: IntArray
    rss_dbm: FloatArray
    kind: IntArray
    t_sent: FloatArray

    def __len__(self) -> int:
        return len(self.msg_id)


def _i(n: int = 0) -> IntArray:
    return np.zeros(n, dtype=np.int64)


def _sorted(x: IntArray) -> bool:
    return bool(len(x) < 2 or (x[1:] >= x[:-1]).all())


# --------------------------------------------------------------------------- contention


@dataclass(frozen=True)
class Contention:
    """The period's contention state of every interface that offers frames (key
    ``chan * n + node``, sorted)."""

    key: IntArray
    a: FloatArray  # share of the medium it gets
    rho: FloatArray  # load of its carrier-sense neighbourhood, its own included
    p_slot: FloatArray  # probability that a frame meets a same-slot contender
    lam: FloatArray  # frames per second it sends (as a hidden interferer)
    tau: FloatArray  # its mean frame airtime (s)
    node: IntArray
    band: IntArray
    h_ptr: IntArray  # hidden interferers of interface k: h_idx[h_ptr[k]:h_ptr[k + 1]]
    h_idx: IntArray


def contention(
    phy: Phy,
    sec: ChannelSection,
    pos: FloatArray,
    n: int,
    chan_band: IntArray,
    key: IntArray,
    access_s: FloatArray,
    air_s: FloatArray,
    weight: FloatArray,
    s_min: FloatArray,
    dt: float,
) -> Contention:
    """Contention of the interfaces ``key`` offering frames of ``access_s`` seconds each
    (DIFS, mean backoff, frame and ACK; ``air_s`` the frame alone) ``weight`` times, whose
    weakest signal is ``s_min`` (dBm)."""
    uk, inv = np.unique(key, return_inverse=True)
    nq = len(uk)
    u = np.bincount(inv, weights=access_s * weight, minlength=nq) / dt
    cnt = np.bincount(inv, weights=weight, minlength=nq)
    tau = np.bincount(inv, weights=air_s * weight, minlength=nq) / np.maximum(cnt, 1e-12)
    smin = np.full(nq, np.inf)
    np.minimum.at(smin, inv, s_min)
    node, chan = uk % n, uk // n
    band = chan_band[chan]
    thr = np.maximum(sec.interference_floor_dbm, smin - sec.sinr_50_db - sec.interference_margin_db)
    r_q = np.minimum(distance_m(thr, phy.A[band], phy.q), phy.r_int[band])
    r_cs = phy.r_cs[band]
    # carrier-sense pairs (i < j) and hidden candidates (directed: j may hit i), per channel
    ci_l: list[IntArray] = [_i()]
    cj_l: list[IntArray] = [_i()]
    hi_l: list[IntArray] = [_i()]
    hj_l: list[IntArray] = [_i()]
    bounds = np.flatnonzero(np.r_[True, chan[1:] != chan[:-1], True])
    for lo, hi in itertools.pairwise(bounds.tolist()):
        if hi - lo < 2:
            continue
        tree = cKDTree(pos[node[lo:hi]])
        rcs, rfar = float(r_cs[lo]), float(r_q[lo:hi].max())
        near = tree.query_pairs(rcs, output_type="ndarray") + lo
        ci_l.append(near[:, 0])
        cj_l.append(near[:, 1])
        if rfar > rcs:
            far = tree.query_pairs(rfar, output_type="ndarray") + lo
            i, j = np.r_[far[:, 0], far[:, 1]], np.r_[far[:, 1], far[:, 0]]
            diff = pos[node[i]] - pos[node[j]]
            d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
            keep = (d > rcs) & (d <= r_q[i])
            hi_l.append(i[keep])
            hj_l.append(j[keep])
    ci, cj = np.concatenate(ci_l), np.concatenate(cj_l)
    hi_, hj = np.concatenate(hi_l), np.concatenate(hj_l)

    def around(x: FloatArray) -> FloatArray:  # sum of x over each one's CS neighbours
        out = np.bincount(ci, weights=x[cj], minlength=nq)
        return np.asarray(out + np.bincount(cj, weights=x[ci], minlength=nq), dtype=np.float64)

    rho = u + around(u)
    a = 1.0 - (rho - u) / np.maximum(1.0, rho)
    n_b = around(np.minimum(1.0, u / a))
    p_slot: FloatArray = 1.0 - np.power(1.0 - 2.0 / (sec.cw_min + 2.0), n_b)
    o = np.argsort(hi_, kind="stable")
    return Contention(
        key=uk,
        a=a,
        rho=rho,
        p_slot=p_slot,
        lam=cnt / dt * np.minimum(1.0, a / np.maximum(u, 1e-12)),
        tau=tau,
        node=node,
        band=band,
        h_ptr=np.searchsorted(hi_[o], np.arange(nq + 1)).astype(np.int64),
        h_idx=hj[o],
    )


class _Timeline:
    """Frames scheduled on every interface in one period, for the FIFO of later hop levels:
    start and finish of those sent, and where the backlog of saturated ones ends."""

    def __init__(self, busy: FloatArray, t: float, t1: float):
        self.busy0 = busy  # finish of the last frame sent before the period, per interface
        self.t, self.t1 = t, t1
        self.scale = 2.0 * (t1 - t)
        self.parts: list[tuple[IntArray, FloatArray, FloatArray]] = []
        self.sat_key, self.sat_end = _i(), np.zeros(0)

    def busy_at(self, key: IntArray, ready: FloatArray) -> FloatArray:
        """When interface ``key`` is free for a frame that joins it at ``ready``: after the
        frame in service then (frames scheduled later are not pushed back), or after the
        whole backlog of a saturated interface."""
        busy = self.busy0[key]
        if self.parts:
            k = np.concatenate([p[0] for p in self.parts])
            st = np.concatenate([p[1] for p in self.parts])
            fi = np.concatenate([p[2] for p in self.parts])
            comp = k * self.scale + (st - self.t)
            o = np.argsort(comp, kind="stable")
            idx = np.searchsorted(comp[o], key * self.scale + (ready - self.t), "right") - 1
            hit = idx >= 0
            hit[hit] = k[o][idx[hit]] == key[hit]
            busy = np.where(hit, np.maximum(busy, fi[o][np.maximum(idx, 0)]), busy)
        if len(self.sat_key):
            pos = np.minimum(np.searchsorted(self.sat_key, key), len(self.sat_key) - 1)
            busy = np.where(self.sat_key[pos] == key, np.maximum(busy, self.sat_end[pos]), busy)
        return busy

    def add(self, key: IntArray, start: FloatArray, finish: FloatArray, late: BoolArray) -> None:
        if not late.all():
            self.parts.append((key[~late], start[~late], finish[~late]))
        if late.any():
            k = np.r_[self.sat_key, key[late]]
            e = np.r_[self.sat_end, finish[late]]
            o = np.lexsort((e, k))
            last = np.r_[k[o][1:] != k[o][:-1], True]
            self.sat_key, self.sat_end = k[o][last], e[o][last]

    def commit(self, busy: FloatArray) -> None:
        """Record the finish of each interface's last frame sent in the period."""
        if self.parts:
            k = np.concatenate([p[0] for p in self.parts])
            np.maximum.at(busy, k, np.concatenate([p[2] for p in self.parts]))


# --------------------------------------------------------------------------- the backend

Rx = tuple[IntArray, IntArray, IntArray, FloatArray]  # frame, receiver, reception row, mean RSS


@dataclass
class _Out:
    """A period's deliveries: due now (statistics recorded) and arriving later."""

    done: list[Deliveries] = field(default_factory=list)
    later: list[Pending] = field(default_factory=list)


class ChannelNetwork:
    """The statistical two-layer Wi-Fi network (see the module docstring)."""

    def __init__(self, scenario: Scenario, hierarchy: Hierarchy, rng: np.random.Generator):
        self.section = sec = scenario.network.channel
        self.topology = topo = RadioTopology.build(hierarchy, sec)
        self.phy = Phy.build(sec, scenario.sensing.rss)
        self.rng = rng
        self.n = n = hierarchy.n
        self.tree = TreeRoutes.build(topo)
        self.routing = BackboneRouting.build(topo, sec, rng)
        chans = np.unique(np.r_[topo.ap_channel, topo.uplink_channel, sec.backbone_channel])
        self.channels = chans[chans >= 0].astype(np.int64)
        self.chan_band = np.where(self.channels == sec.backbone_channel, BAND_2G4, BAND_5G)
        self.bb_chan = int(np.searchsorted(self.channels, sec.backbone_channel))
        self._ap_ci = np.searchsorted(self.channels, topo.ap_channel)
        self._up_ci = np.searchsorted(self.channels, topo.uplink_channel)
        # the AP a UAV is a station of (its leader), -1 on the backbone
        self._station_of = np.where(topo.backbone, -1, hierarchy.parent).astype(np.int64)
        nc = len(self.channels)
        self._busy = np.full(nc * n, -np.inf)  # per interface: end of its last frame
        self._att = np.ones(nc)  # attempts per unicast frame in the last period, per channel
        self._pos = np.zeros((n, 3))
        self._xyz = (np.zeros(n), np.zeros(n), np.zeros(n))
        self._bf: Frames | None = None  # broadcast and routing frames waiting
        self._brx: Receptions | None = None
        self._jobs: Jobs | None = None
        self._pend: Pending | None = None
        self._alive = np.zeros(0, dtype=bool)
        self._seq = self._bid = 0
        self._t = 0.0
        nk = int(max(MsgKind)) + 1
        self._offered = np.zeros(nk, dtype=np.int64)
        self._delivered = np.zeros(nk, dtype=np.int64)
        self._lost = np.zeros((nk, len(CAUSES)), dtype=np.int64)
        self._delay_sum = np.zeros(nk)
        self._delay_hist = np.zeros((nk, DELAY_BINS_PER_DECADE * DELAY_DECADES + 1))
        self._airtime = np.zeros(nc)
        self._busy_w = np.zeros(nc)
        self._elapsed = 0.0
        self._frames = self._attempts = self._hello_rx = self._routing_bytes = 0
        self._attempt_fail = np.zeros(2, dtype=np.int64)  # per_error, collision
        self._routing = np.zeros(4, dtype=np.int64)  # frames sent by role

    # ------------------------------------------------------------------ small helpers

    def _chan(self, a: IntArray, b: IntArray) -> IntArray:
        """Channel index of the one-hop link ``a -> b`` (as ``RadioTopology.link_channel``)."""
        bb = self.topology.backbone
        to_kid = self.topology.hierarchy.parent[b] == a
        up = np.where(to_kid, self._ap_ci[a], self._up_ci[a])
        return np.where(bb[a] & bb[b], self.bb_chan, up)

    def _d2(self, a: IntArray, b: IntArray) -> FloatArray:
        x, y, z = self._xyz
        dx, dy, dz = x[a] - x[b], y[a] - y[b], z[a] - z[b]
        return dx * dx + dy * dy + dz * dz

    def _ids(self, m: int, what: str) -> IntArray:
        start = getattr(self, what)
        setattr(self, what, start + m)
        return np.arange(start, start + m, dtype=np.int64)

    def _lose(self, kind: IntArray, cause: IntArray | int) -> None:
        if len(kind):
            idx = kind * len(CAUSES) + cause
            self._lost += np.bincount(idx, minlength=self._lost.size).reshape(self._lost.shape)

    def _grow_kinds(self, top: int) -> None:
        extra = top + 1 - len(self._offered)
        if extra > 0:
            z = np.zeros
            self._offered = np.r_[self._offered, z(extra, np.int64)]
            self._delivered = np.r_[self._delivered, z(extra, np.int64)]
            self._lost = np.vstack([self._lost, z((extra, len(CAUSES)), np.int64)])
            self._delay_sum = np.r_[self._delay_sum, z(extra)]
            self._delay_hist = np.vstack([self._delay_hist, z((extra, self._delay_hist.shape[1]))])

    def _record(self, kind: IntArray, delay: FloatArray, count: FloatArray | None = None) -> None:
        """Delivery statistics of deliveries (``count`` of them per row)."""
        nk, nb = self._delay_hist.shape
        w = np.ones(len(kind)) if count is None else count
        self._delivered += np.bincount(kind, weights=w, minlength=nk).astype(np.int64)
        self._delay_sum += np.bincount(kind, weights=w * delay, minlength=nk)
        b = np.log10(np.maximum(delay, DELAY_MIN_S) / DELAY_MIN_S) * DELAY_BINS_PER_DECADE
        b = np.minimum(b.astype(np.int64), nb - 1)
        self._delay_hist += np.bincount(kind * nb + b, weights=w, minlength=nk * nb).reshape(nk, nb)

    # ------------------------------------------------------------------ the step

    def step(self, t: float, dt: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        t1 = t + dt
        self._t = t
        self._pos = np.asarray(pos, dtype=np.float64)
        self._xyz = (self._pos[:, 0].copy(), self._pos[:, 1].copy(), self._pos[:, 2].copy())
        self.routing.expire(t)
        out = _Out()
        self._inject(tx, t, out.done)
        self._routing_traffic(t, t1)
        # level 0: every broadcast/routing frame waiting, and the unicast hops that are ready
        parts: list[Frames | None] = [self._bf]
        jobs = self._jobs
        self._alive = np.ones(len(jobs) if jobs is not None else 0, dtype=bool)
        if jobs is not None:
            due = np.flatnonzero(jobs.ready < t1)
            if len(due):
                parts.append(self._job_frames(jobs, due))
        F: Frames | None = _cat(parts)
        deferred: list[Frames] = []
        tc_sent: list[tuple[IntArray, FloatArray]] = []
        if F is not None:
            rx = self._receptions(F)
            C = self._load(F, rx, dt)
            tl = _Timeline(self._busy, t, t1)
            while F is not None:
                F, rx = self._level(F, rx, C, tl, out, deferred, tc_sent)
            tl.commit(self._busy)
        self._elapsed += dt
        self._finish(deferred, tc_sent)
        return self._due(out, t1)

    def _inject(self, tx: Transmissions, t: float, done: list[Deliveries]) -> None:
        """New messages: broadcast frames and routed jobs (a message to oneself: at once)."""
        if not tx.m:
            return
        self._grow_kinds(int(tx.kind.max()))
        n_rx = np.bincount(tx.rx_msg, minlength=tx.m)
        lone = np.flatnonzero(tx.broadcast & (n_rx == 0))
        if len(lone):  # a broadcast that nobody is meant to hear still goes on the air
            s = tx.src[lone]
            ch = np.where(self.topology.ap_channel[s] >= 0, self._ap_ci[s], self._up_ci[s])
            frames = self._data_frames(tx, lone, s, ch, self.chan_band[ch], np.full(len(s), -1))
            self._bf = _cat([self._bf, frames])
        if not len(tx.rx_msg):
            return
        topo = self.topology
        row, dst = tx.rx_msg, tx.rx_dst
        src = tx.src[row]
        self._offered += np.bincount(tx.kind, weights=n_rx, minlength=len(self._offered)).astype(
            np.int64
        )
        bc = tx.broadcast[row]
        every = bool(bc.all())
        b = np.arange(len(row)) if every else np.flatnonzero(bc)
        if len(b):  # one frame per (message, channel), to one-hop link partners only
            s, d = (src, dst) if every else (src[b], dst[b])
            st_s, st_d = self._station_of[s], self._station_of[d]
            to_kid = st_d == s
            both = topo.backbone[s] & topo.backbone[d]
            ok = both | to_kid | (st_s == d) | ((st_s == st_d) & (st_s >= 0))
            ok &= s != d
            ch = self._up_ci[s]
            if to_kid.any():
                ch[to_kid] = self._ap_ci[s[to_kid]]
            ch[both] = self.bb_chan
            if not ok.all():
                self._lose(tx.kind[row[b[~ok]]], NO_ROUTE)
                b, s, d, ch = b[ok], s[ok], d[ok], ch[ok]
            group = row[b] * len(self.channels) + ch
            if not _sorted(group):
                o = np.argsort(group, kind="stable")
                b, s, d, ch, group = b[o], s[o], d[o], ch[o], group[o]
            first = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
            bids = self._ids(len(first), "_bid")
            r = row[b[first]]
            s, band = s[first], topo.link_band(s[first], d[first])  # the sensing's band
            self._bf = _cat([self._bf, self._data_frames(tx, r, s, ch[first], band, bids)])
            rx = Receptions(bid=np.repeat(bids, np.diff(np.r_[first, len(b)])), dst=d)
            self._brx = _cat([self._brx, rx])
        u = np.zeros(0, dtype=np.int64) if every else np.flatnonzero(~bc)
        if len(u):  # routed, one job per reception
            kind = tx.kind[row]
            s, d = src[u], dst[u]
            own = s == d
            if own.any():
                r = row[u[own]]
                done.append(
                    Deliveries(
                        msg_id=tx.msg_id[r],
                        dst=d[own],
                        t_arrive=tx.t_sent[r],
                        hop_src=d[own],
                        rss_dbm=self.phy.A[topo.link_band(s[own], d[own])],
                    )
                )
                self._record(kind[u[own]], np.zeros(int(own.sum())))
                u, s, d = u[~own], s[~own], d[~own]
            route, nodes = self.tree.routes(s, d, self.routing)
            ok = nodes > 1
            self._lose(kind[u[~ok]], NO_ROUTE)
            u, route, nodes = u[ok], route[ok], nodes[ok]
            if len(u):
                r = row[u]
                jobs = Jobs(
                    msg_id=tx.msg_id[r],
                    dst=dst[u],
                    kind=tx.kind[r],
                    size=tx.size_bytes[r],
                    t_sent=tx.t_sent[r],
                    route=route,
                    nhops=nodes - 1,
                    hop=_i(len(u)),
                    ready=np.maximum(tx.t_sent[r], t),
                )
                self._jobs = _cat([self._jobs, jobs])

    def _data_frames(
        self,
        tx: Transmissions,
        r: IntArray,
        src: IntArray,
        chan: IntArray,
        band: IntArray,
        bid: IntArray,
    ) -> Frames:
        """Broadcast frames of messages ``r`` of ``tx`` from ``src`` on channels ``chan``."""
        m = len(r)
        return Frames(
            src=src,
            chan=chan,
            band=band,
            size=tx.size_bytes[r],
            unicast=np.zeros(m, dtype=bool),
            ready=np.maximum(tx.t_sent[r], self._t),
            kind=tx.kind[r],
            role=np.full(m, DATA),
            job=np.full(m, -1),
            bid=bid,
            seq=self._ids(m, "_seq"),
            msg_id=tx.msg_id[r],
            t_sent=tx.t_sent[r],
        )

    def _routing_traffic(self, t: float, t1: float) -> None:
        """The period's HELLOs (received by the backbone nodes in link range), TCs and the
        relays of their floods."""
        R, sec = self.routing, self.section
        parts: list[Frames | None] = [self._bf]
        hs, ht = R.hellos(t, t1)
        if len(hs):
            hits = cKDTree(self._pos[R.nodes]).query_ball_point(
                self._pos[hs], float(self.phy.r_cs[BAND_2G4])
            )
            cnt = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hs))
            rcv = R.nodes[np.fromiter(itertools.chain.from_iterable(hits), np.int64, cnt.sum())]
            fr = np.repeat(np.arange(len(hs)), cnt)
            keep = rcv != hs[fr]
            bids = self._ids(len(hs), "_bid")
            parts.append(self._routing_frames(hs, ht, sec.hello_bytes, HELLO, bids))
            fr, rcv = fr[keep], rcv[keep]
            rx = Receptions(bid=bids[fr], dst=rcv)
            self._brx = _cat([self._brx, rx])
        ts, tt = R.tcs(t, t1)
        if len(ts):
            none = np.full(len(ts), -1)
            parts.append(self._routing_frames(ts, tt, sec.tc_bytes, TC, none))
            k, relay = R.tc_relays(ts, t)
            parts.append(self._routing_frames(relay, tt[k], sec.tc_bytes, TC_RELAY, none[k]))
        self._bf = _cat(parts)

    def _routing_frames(
        self, src: IntArray, when: FloatArray, size: int, role: int, bid: IntArray
    ) -> Frames:
        m = len(src)
        return Frames(
            src=src,
            chan=np.full(m, self.bb_chan),
            band=np.full(m, BAND_2G4),
            size=np.full(m, size),
            unicast=np.zeros(m, dtype=bool),
            ready=when,
            kind=np.full(m, int(MsgKind.ROUTING)),
            role=np.full(m, role),
            job=np.full(m, -1),
            bid=bid,
            seq=self._ids(m, "_seq"),
            msg_id=np.full(m, -1),
            t_sent=when,
        )

    def _job_frames(self, jobs: Jobs, idx: IntArray) -> Frames:
        a = jobs.route[idx, jobs.hop[idx]]
        b = jobs.route[idx, jobs.hop[idx] + 1]
        m = len(idx)
        return Frames(
            src=a,
            chan=self._chan(a, b),
            band=self.topology.link_band(a, b),
            size=jobs.size[idx],
            unicast=np.ones(m, dtype=bool),
            ready=jobs.ready[idx],
            kind=jobs.kind[idx],
            role=np.full(m, DATA),
            job=idx,
            bid=np.full(m, -1),
            seq=self._ids(m, "_seq"),
            msg_id=jobs.msg_id[idx],
            t_sent=jobs.t_sent[idx],
        )

    def _receptions(self, F: Frames) -> Rx:
        """Receivers of ``F``, grouped by frame: (frame, node, reception row or -1 for a
        unicast hop, mean RSS)."""
        fs: list[IntArray] = [_i()]
        ns: list[IntArray] = [_i()]
        rs: list[IntArray] = [_i()]
        b = np.flatnonzero(F.bid >= 0)
        if len(b) and self._brx is not None:
            lo = np.searchsorted(self._brx.bid, F.bid[b], side="left")
            hi = np.searchsorted(self._brx.bid, F.bid[b], side="right")
            k, r = expand(lo, hi - lo)
            fs.append(b[k])
            whole = len(r) == len(self._brx) and (len(r) == 0 or (r[0] == 0 and _sorted(r)))
            ns.append(self._brx.dst if whole else self._brx.dst[r])
            rs.append(r)
        j = np.flatnonzero(F.job >= 0)
        if len(j):
            assert self._jobs is not None
            fs.append(j)
            ns.append(self._jobs.route[F.job[j], self._jobs.hop[F.job[j]] + 1])
            rs.append(np.full(len(j), -1))
        if len(fs) == 2:
            f, nd, r = fs[1], ns[1], rs[1]
        else:
            f, nd, r = np.concatenate(fs), np.concatenate(ns), np.concatenate(rs)
        if not _sorted(f):
            o = np.argsort(f, kind="stable")
            f, nd, r = f[o], nd[o], r[o]
        # per-frame values first (small arrays), then gathered per reception
        x, y, z = self._xyz
        dx = x[F.src][f] - x[nd]
        dy = y[F.src][f] - y[nd]
        dz = z[F.src][f] - z[nd]
        d2 = dx * dx + dy * dy + dz * dz
        A = self.phy.A[F.band][f]
        return f, nd, r, A - 5.0 * self.phy.q * np.log10(np.maximum(d2, 1.0))

    def _air(self, band: IntArray, size: IntArray, unicast: BoolArray) -> FloatArray:
        return self.phy.airtime(
            size, np.where(unicast, self.phy.rate_bps[band], self.phy.basic_bps)
        )

    def _load(self, F: Frames, rx: Rx, dt: float) -> Contention:
        """Contention of the period, from its level-0 frames and the later hops of its
        multi-hop packets (assumed to follow within the period)."""
        phy = self.phy
        rx_f, _, _, mean = rx
        s_min = np.full(len(F), np.inf)
        if len(rx_f):
            starts = np.flatnonzero(np.r_[True, rx_f[1:] != rx_f[:-1]])
            s_min[rx_f[starts]] = np.minimum.reduceat(mean, starts)
        key, band, size, uni, smin = (
            [F.chan * self.n + F.src],
            [F.band],
            [F.size],
            [F.unicast],
            [s_min],
        )
        jobs, j = self._jobs, F.job[F.job >= 0]
        if len(j) and jobs is not None:
            c = np.arange(jobs.route.shape[1] - 1)[None, :]
            later = (c > jobs.hop[j][:, None]) & (c < jobs.nhops[j][:, None])
            r, c = np.nonzero(later)
            a, b = jobs.route[j[r], c], jobs.route[j[r], c + 1]
            bd = self.topology.link_band(a, b)
            key.append(self._chan(a, b) * self.n + a)
            band.append(bd)
            size.append(jobs.size[j[r]])
            uni.append(np.ones(len(r), dtype=bool))
            smin.append(phy.mean_rss(self._d2(a, b), bd))
        K, BD, UN = np.concatenate(key), np.concatenate(band), np.concatenate(uni)
        air = self._air(BD, np.concatenate(size), UN)
        access = phy.difs + 0.5 * self.section.cw_min * phy.slot + air
        access = access + np.where(UN, phy.sifs + phy.ack_s, 0.0)
        weight = np.where(UN, self._att[K // self.n], 1.0)
        return contention(
            phy,
            self.section,
            self._pos,
            self.n,
            self.chan_band,
            K,
            access,
            air,
            weight,
            np.concatenate(smin),
            dt,
        )

    # ------------------------------------------------------------------ one hop level

    def _level(
        self,
        F: Frames,
        rx: Rx,
        C: Contention,
        tl: _Timeline,
        out: _Out,
        deferred: list[Frames],
        tc_sent: list[tuple[IntArray, FloatArray]],
    ) -> tuple[Frames | None, Rx]:
        """Send one hop level of frames; returns the next level (hops ready in the period)."""
        phy = self.phy
        key = F.chan * self.n + F.src
        q = np.searchsorted(C.key, key)
        air = self._air(F.band, F.size, F.unicast)
        attempts, backoff, ok, rss, cause = self._transmit(F, q, C, rx, air)
        ack = np.where(F.unicast, phy.sifs + phy.ack_s, 0.0)
        finish, late = self._schedule(F, key, q, C, attempts * (phy.difs + air + ack) + backoff, tl)
        arrive = finish - ack
        sent = ~late
        if late.any():
            deferred.append(_take(F, late))
        # statistics of the frames sent
        on_air = np.where(sent, attempts * (air + ack), 0.0)
        nc = len(self.channels)
        self._airtime += np.bincount(F.chan, weights=on_air, minlength=nc)
        self._busy_w += np.bincount(
            F.chan, weights=on_air * np.minimum(1.0, C.rho[q]), minlength=nc
        )
        self._frames += int(sent.sum())
        self._attempts += int(attempts[sent].sum())
        rmask = sent & (F.role != DATA)
        if rmask.any():
            self._routing += np.bincount(F.role[rmask], minlength=4)
            self._routing_bytes += int(F.size[rmask].sum())
            tcm = rmask & (F.role == TC)
            tc_sent.append((F.src[tcm], arrive[tcm]))
        uni = sent & F.unicast
        if uni.any():
            n_att = np.bincount(F.chan[uni], weights=attempts[uni], minlength=nc)
            n_fr = np.bincount(F.chan[uni], minlength=nc)
            self._att = np.where(n_fr > 0, n_att / np.maximum(n_fr, 1), self._att)
        # receptions: 1 data broadcast, 2 HELLO, 3 unicast hop, 0 not sent (or TC)
        rx_f, rx_n, _, _ = rx
        code = (np.where(F.unicast, 3, np.where(F.role == HELLO, 2, 1)) * sent).astype(np.int8)
        code_rx = code[rx_f]
        data = code_rx == 1
        good = np.flatnonzero(data & ok)
        if len(good):
            f = rx_f[good]
            now_f = arrive < tl.t1
            now = now_f[f]
            if not now.all():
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
            fr = np.flatnonzero(per_f)
            self._record(F.kind[fr], arrive[fr] - F.t_sent[fr], per_f[fr].astype(np.float64))
        bad = np.flatnonzero(data & ~ok)
        self._lose(F.kind[rx_f[bad]], cause[bad])
        heard = np.flatnonzero((code_rx == 2) & ok)
        if len(heard):
            self._hello_rx += len(heard)
            f = rx_f[heard]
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
        uni_rx: BoolArray,
        t1: float,
        out: _Out,
    ) -> tuple[Frames | None, Rx]:
        """Outcome of the unicast hops sent: lost, delivered, or on to the next hop."""
        ri = np.flatnonzero(uni_rx)
        if not len(ri) or self._jobs is None:
            return None, rx
        jobs = self._jobs
        jf = rx[0][ri]
        j = F.job[jf]
        bad = ~ok[ri]
        if bad.any():
            c = RETRY_EXHAUSTED if self.section.retry_limit > 0 else cause[ri[bad]]
            self._lose(jobs.kind[j[bad]], c)
            self._alive[j[bad]] = False
            j, jf, ri = j[~bad], jf[~bad], ri[~bad]
        jobs.hop[j] += 1
        jobs.ready[j] = arrive[jf]
        end = jobs.hop[j] == jobs.nhops[j]
        if end.any():
            je, fe, re = j[end], jf[end], ri[end]
            self._alive[je] = False
            now = arrive[fe] < t1
            if not now.all():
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
            self._record(jobs.kind[je], arrive[fe] - jobs.t_sent[je])
        nxt = j[~end & (arrive[jf] < t1)]
        if not len(nxt):
            return None, rx
        F2 = self._job_frames(jobs, nxt)
        return F2, self._receptions(F2)

    def _transmit(
        self, F: Frames, q: IntArray, C: Contention, rx: Rx, air: FloatArray
    ) -> tuple[FloatArray, FloatArray, BoolArray, FloatArray, IntArray]:
        """Every attempt of every frame: (attempts, backoff time) per frame and
        (success, RSS, cause of the last failure) per reception."""
        phy, sec, rng = self.phy, self.section, self.rng
        rx_f, _, rx_r, _ = rx
        nf = len(F)
        attempts = np.ones(nf)
        backoff = (rng.integers(0, sec.cw_min + 1, nf) * phy.slot).astype(np.float64)
        ptr = np.searchsorted(rx_f, np.arange(nf + 1))
        act = np.arange(nf)
        rxs = np.arange(len(rx_f))
        ok, rss, cause = self._attempt(F, q, C, rx, air, act, rxs, ptr)
        pend = np.flatnonzero(rx_r < 0)  # unicast hops: one reception each
        pend = pend[~ok[pend]]
        for k in range(1, sec.retry_limit + 1):
            if not len(pend):
                break
            act = rx_f[pend]
            attempts[act] += 1.0
            cw = min((sec.cw_min + 1) * 2**k - 1, sec.cw_max)
            backoff[act] += rng.integers(0, cw + 1, len(act)) * phy.slot
            good, s, why = self._attempt(F, q, C, rx, air, act, pend, None)
            ok[pend], rss[pend], cause[pend] = good, s, why
            pend = pend[~good]
        return attempts, backoff, ok, rss, cause

    def _attempt(
        self,
        F: Frames,
        q: IntArray,
        C: Contention,
        rx: Rx,
        air: FloatArray,
        act: IntArray,
        rxs: IntArray,
        ptr: IntArray | None,
    ) -> tuple[BoolArray, FloatArray, IntArray]:
        """One attempt of frames ``act`` at receptions ``rxs`` (all receptions of all frames
        when ``ptr``, the frames' reception ranges, is given; else one per frame, aligned)."""
        phy, sec, rng = self.phy, self.section, self.rng
        rx_f, rx_n, _, mean = rx
        m = len(rxs)
        slot_hit = rng.random(len(act)) < C.p_slot[q[act]]
        hit = slot_hit[rx_f] if ptr is not None and slot_hit.any() else slot_hit
        S = (mean if ptr is not None else mean[rxs]) + phy.sigma_db * rng.standard_normal(m)
        interference = self._interference(F, q, C, air, act, rxs, rx_n, ptr)
        if interference is None:
            sinr = S - phy.noise_dbm
        else:
            sinr = S - 10.0 * np.log10(phy.noise_mw + interference)
        draw = rng.random(m)
        fail = draw < per_logistic(sinr, sec.sinr_50_db, sec.sinr_slope_db)
        if slot_hit.any():
            fail |= hit
        else:
            hit = np.zeros(0, dtype=bool)
        cause = np.zeros(m, dtype=np.int64)
        bad = np.flatnonzero(fail)
        if len(bad):
            alone = per_logistic(S[bad] - phy.noise_dbm, sec.sinr_50_db, sec.sinr_slope_db)
            per_err = draw[bad] < alone
            if len(hit):
                per_err &= ~hit[bad]
            cause[bad] = np.where(per_err, PER_ERROR, COLLISION)
            self._attempt_fail += np.array([per_err.sum(), (~per_err).sum()])
        return ~fail, S, cause

    def _interference(
        self,
        F: Frames,
        q: IntArray,
        C: Contention,
        air: FloatArray,
        act: IntArray,
        rxs: IntArray,
        rx_n: IntArray,
        ptr: IntArray | None,
    ) -> FloatArray | None:
        """Interference (mW) at each reception of ``rxs`` from the hidden terminals that
        overlap its frame in this attempt; None when none does."""
        if not len(C.h_idx):
            return None
        lo = C.h_ptr[q[act]]
        pf, ph = expand(lo, C.h_ptr[q[act] + 1] - lo)
        if not len(pf):
            return None
        g = C.h_idx[ph]
        f = act[pf]
        overlap = self.rng.random(len(f)) < 1.0 - np.exp(-C.lam[g] * (air[f] + C.tau[g]))
        if not overlap.any():
            return None
        g, pf = g[overlap], pf[overlap]
        if ptr is not None:  # every reception of the frame
            f = act[pf]
            k, pos = expand(ptr[f], ptr[f + 1] - ptr[f])
            g = g[k]
        else:
            pos = pf
        d2 = self._d2(C.node[g], rx_n[rxs[pos]])
        mw = 10.0 ** (self.phy.mean_rss(d2, C.band[g]) / 10.0)
        total: FloatArray = np.bincount(pos, weights=mw, minlength=len(rxs)).astype(np.float64)
        return total

    def _schedule(
        self,
        F: Frames,
        key: IntArray,
        q: IntArray,
        C: Contention,
        busy_s: FloatArray,
        tl: _Timeline,
    ) -> tuple[FloatArray, BoolArray]:
        """FIFO per interface (the Lindley recursion ``f_k = max(f_{k-1}, r_k) + s_k``): the
        finish of every frame and which ones cannot start within the period. The service
        time ``s`` is the attempts' time ``busy_s`` over the share of the medium ``a``."""
        service = busy_s / C.a[q]
        o = np.lexsort((F.seq, F.ready, key))
        ks, ss = key[o], service[o]
        rs = np.maximum(F.ready[o], tl.t)
        first = np.r_[True, ks[1:] != ks[:-1]]
        gid = np.cumsum(first) - 1
        csum = np.cumsum(ss)
        cg = csum - (csum - ss)[first][gid]  # cumulative service within the interface
        w = np.maximum(rs, tl.busy_at(ks, rs)) - (cg - ss)
        span = float(w.max() - w.min()) + 1.0  # segmented running max: offset each group
        fin = cg + np.maximum.accumulate(w + gid * span) - gid * span
        late = fin - ss >= tl.t1
        tl.add(ks, fin - ss, fin, late)
        finish, deferred = np.empty_like(fin), np.empty_like(late)
        finish[o], deferred[o] = fin, late
        return finish, deferred

    # ------------------------------------------------------------------ end of the period

    def _finish(self, deferred: list[Frames], tc_sent: list[tuple[IntArray, FloatArray]]) -> None:
        """Queue limits on the frames left waiting; TCs applied; tables pruned."""
        D: Frames | None = _cat(deferred)
        self._bf = None
        keep = _i()
        if D is not None:
            key = D.chan * self.n + D.src
            o = np.lexsort((D.seq, D.ready, key))
            first = np.r_[True, key[o][1:] != key[o][:-1]]
            start = np.maximum.accumulate(np.where(first, np.arange(len(o)), 0))
            drop = np.zeros(len(D), dtype=bool)
            drop[o] = np.arange(len(o)) - start >= self.section.queue_packets
            if drop.any():
                dj = D.job[drop & (D.job >= 0)]
                if len(dj) and self._jobs is not None:
                    self._lose(self._jobs.kind[dj], QUEUE_DROP)
                    self._alive[dj] = False
                db = drop & (D.bid >= 0) & (D.role == DATA)
                if db.any() and self._brx is not None:
                    lo = np.searchsorted(self._brx.bid, D.bid[db], side="left")
                    hi = np.searchsorted(self._brx.bid, D.bid[db], side="right")
                    self._lose(np.repeat(D.kind[db], hi - lo), QUEUE_DROP)
            bf = _take(D, ~drop & (D.job < 0))
            if len(bf):
                self._bf = bf
                keep = np.sort(bf.bid[bf.bid >= 0])
        if self._brx is not None:
            lo = np.searchsorted(self._brx.bid, keep, side="left")
            hi = np.searchsorted(self._brx.bid, keep, side="right")
            self._brx = _take(self._brx, expand(lo, hi - lo)[1]) if (hi > lo).any() else None
        if self._jobs is not None:
            self._jobs = _take(self._jobs, self._alive) if self._alive.any() else None
        if tc_sent:
            self.routing.advertise(
                np.concatenate([s for s, _ in tc_sent]), np.concatenate([w for _, w in tc_sent])
            )

    def _due(self, out: _Out, t1: float) -> Deliveries:
        """The deliveries arriving before ``t1``; the others wait inside."""
        P: Pending | None = _cat([*out.later, self._pend])
        self._pend = None
        if P is not None:
            now = P.t_arrive < t1
            if not now.all():
                self._pend = _take(P, ~now)
                P = _take(P, now)
            if len(P):
                self._record(P.kind, P.t_arrive - P.t_sent)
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
        if len(parts) < 2:
            return parts[0] if parts else Deliveries()
        return Deliveries(
            **{
                f.name: np.concatenate([getattr(d, f.name) for d in parts])
                for f in fields(Deliveries)
            }
        )

    # ------------------------------------------------------------------ statistics

    def stats(self) -> dict[str, Any]:
        kinds: dict[str, Any] = {}
        for k in np.flatnonzero(self._offered + self._delivered).tolist():
            name = MsgKind(k).name if k in MsgKind._value2member_map_ else str(k)
            n = int(self._delivered[k])
            kinds[name] = {
                "offered": int(self._offered[k]),
                "delivered": n,
                "lost": {c: int(self._lost[k, i]) for i, c in enumerate(CAUSES)},
                "delay_mean_s": float(self._delay_sum[k] / n) if n else None,
                "delay_p95_s": _quantile(self._delay_hist[k], 0.95) if n else None,
            }
        el = max(self._elapsed, 1e-12)
        ch = [str(c) for c in self.channels.tolist()]
        waiting = sum(len(x) for x in (self._jobs, self._pend, self._bf) if x is not None)
        R = self.routing
        return {
            "backend": "channel",
            "kinds": kinds,
            "offered": int(self._offered.sum()),
            "delivered": int(self._delivered.sum()),
            "lost": {c: int(self._lost[:, i].sum()) for i, c in enumerate(CAUSES)},
            "in_flight": waiting,
            "frames_sent": self._frames,
            "attempts": self._attempts,
            "attempt_failures": {
                "per_error": int(self._attempt_fail[0]),
                "collision": int(self._attempt_fail[1]),
            },
            "channel_busy_fraction": {
                c: float(self._busy_w[i] / self._airtime[i]) if self._airtime[i] else 0.0
                for i, c in enumerate(ch)
            },
            "channel_airtime_fraction": {c: float(self._airtime[i] / el) for i, c in enumerate(ch)},
            "routing_packets": int(self._routing[1:].sum()),
            "routing_bytes": self._routing_bytes,
            "routing": {
                "hello": int(self._routing[HELLO]),
                "tc": int(self._routing[TC]),
                "tc_relayed": int(self._routing[TC_RELAY]),
                "hello_receptions": self._hello_rx,
                "topology_refreshes": R.refreshes,
                "advertised_links": len(R.edges[0]),
                "symmetric_links": len(R.links(self._t)[0]),
            },
        }

    def close(self) -> None:
        return None


def _quantile(hist: FloatArray, p: float) -> float:
    """Upper edge of the delay-histogram bin holding quantile ``p`` (bins of 1/20 decade)."""
    b = int(np.searchsorted(np.cumsum(hist), p * hist.sum()))
    return float(DELAY_MIN_S * 10.0 ** ((b + 1) / DELAY_BINS_PER_DECADE))


def factory(scenario: Scenario, hierarchy: Hierarchy, rng: np.random.Generator) -> ChannelNetwork:
    return ChannelNetwork(scenario, hierarchy, rng)

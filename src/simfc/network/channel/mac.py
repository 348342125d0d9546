"""Medium access of the ``channel`` backend: contention, hidden terminals, FIFO queues.

*Contention*, per run and channel, from the load the period offers: ``u`` is each transmitter's
airtime per second; its carrier-sense neighbours are the channel's transmitters of its run whose
mean RSS is at least ``cs_threshold_dbm``. With ``rho`` = own + neighbours' load, a transmitter
gets the medium a fraction ``a = 1 - (rho - u) / max(1, rho)`` of the time. Each neighbour is
backlogged with probability ``min(1, u / a)``; with ``n_b`` their sum, a frame meets a contender
in the same backoff slot with probability ``1 - (1 - 2 / (cw_min + 2)) ** n_b`` (Bianchi).
*Hidden terminals* are the transmitters beyond carrier-sense range whose mean power could
matter (above ``interference_floor_dbm`` and the frame's weakest signal minus ``sinr_50_db``
minus ``interference_margin_db``).

The neighbour pairs of a (run, channel) group come from brute force when the group fits one
k-d tree leaf (all groups of small swarms, in one vectorised pass), else from a ``cKDTree`` of
the group; both give the pairs in the same order (a single leaf enumerates them
lexicographically), so a group's sums do not depend on the other groups or runs.

*Queues*: every interface is a FIFO served by the Lindley recursion (:func:`schedule`), with a
:class:`Timeline` of what each interface sends in the period for the later hop levels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from simfc.network.base import FloatArray, IntArray
from simfc.network.channel.phy import BoolArray, Phy
from simfc.network.channel.replicas import (
    Layout,
    Segments,
    per_run_cumsum,
    per_run_max_accumulate,
)
from simfc.network.channel.tables import (
    EMPTY,
    all_,
    any_,
    first_of_runs,
    ints,
    last_of_runs,
    where_,
)
from simfc.network.propagation import distance_m
from simfc.network.routing import expand
from simfc.scenario import ChannelSection
from simfc.vec import argsort_ids, lexsort_seq_time

LEAF = 16  # cKDTree's default leaf size: a group this small is one leaf

XYZ = tuple[FloatArray, FloatArray, FloatArray]


def d2_of(xyz: XYZ, a: IntArray, b: IntArray) -> FloatArray:
    """Squared distances between UAVs ``a`` and ``b`` (``dx*dx + dy*dy + dz*dz``)."""
    x, y, z = xyz
    dx, dy, dz = x.take(a) - x.take(b), y.take(a) - y.take(b), z.take(a) - z.take(b)
    return dx * dx + dy * dy + dz * dz


@dataclass(frozen=True)
class Contention:
    """The period's contention state of every interface that offers frames (sorted keys)."""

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
    r_near: FloatArray  # others this close (m) defer to it or may hit its receivers


def _small_pairs(
    xyz: XYZ, node: IntArray, lo: IntArray, hi: IntArray
) -> tuple[IntArray, IntArray, FloatArray]:
    """Every pair ``i < j`` of the groups ``[lo, hi)``, lexicographic, and its squared
    distance."""
    size = hi - lo
    _, elem = expand(lo, size)
    k, partner = expand(elem + 1, np.repeat(hi, size) - elem - 1)
    i = elem[k]
    return i, partner, d2_of(xyz, node[i], node[partner])


def contention(
    phy: Phy,
    sec: ChannelSection,
    layout: Layout,
    xyz: XYZ,
    pos: FloatArray,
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
    weakest signal is ``s_min`` (dBm), within the period ``dt``."""
    o = key.argsort(kind="stable")  # np.unique(key, return_inverse=True), cheaper
    ks = key[o]
    first = first_of_runs(ks)
    uk = ks[first]
    inv = np.empty(len(key), dtype=np.int64)
    inv[o] = first.astype(np.int64).cumsum() - 1
    nq = len(uk)
    u = np.bincount(inv, weights=access_s * weight, minlength=nq) / dt
    cnt = np.bincount(inv, weights=weight, minlength=nq)
    tau = np.bincount(inv, weights=air_s * weight, minlength=nq) / np.maximum(cnt, 1e-12)
    smin = np.full(nq, np.inf)
    np.minimum.at(smin, inv, s_min)
    node, chan = layout.key_node(uk), layout.key_chan(uk)
    band = chan_band[chan]
    thr = np.maximum(sec.interference_floor_dbm, smin - sec.sinr_50_db - sec.interference_margin_db)
    r_q = np.minimum(distance_m(thr, phy.A[band], phy.q), phy.r_int[band])
    r_cs = phy.r_cs[band]
    # carrier-sense pairs (i < j) and hidden candidates (directed: j may hit i), per group
    group = uk // layout.n_max  # run and channel
    bounds = np.append(where_(first_of_runs(group)), nq)
    lo, hi = bounds[:-1], bounds[1:]
    size = hi - lo
    ci_l: list[IntArray] = [EMPTY]
    cj_l: list[IntArray] = [EMPTY]
    hi_l: list[IntArray] = [EMPTY]
    hj_l: list[IntArray] = [EMPTY]
    small = (size >= 2) & (size <= LEAF)
    if any_(small):
        i, j, d2 = _small_pairs(xyz, node, lo[small], hi[small])
        rc = r_cs[i]
        near = d2 <= rc * rc
        ci_l.append(i[near])
        cj_l.append(j[near])
        if any_(d2 > 0.999999 * (rc * rc)):  # some pair may be beyond carrier sense
            d = np.sqrt(d2)
            beyond = d > rc
            hit_i = beyond & (d <= r_q[i])  # j may hit i
            hit_j = beyond & (d <= r_q[j])
            hi_l += [i[hit_i], j[hit_j]]
            hj_l += [j[hit_i], i[hit_j]]
    for g in where_(size > LEAF).tolist():
        a, b = int(lo[g]), int(hi[g])
        tree = cKDTree(pos[node[a:b]])
        rcs, rfar = float(r_cs[a]), float(r_q[a:b].max())
        near_p = tree.query_pairs(rcs, output_type="ndarray") + a
        ci_l.append(near_p[:, 0])
        cj_l.append(near_p[:, 1])
        if rfar > rcs:
            far = tree.query_pairs(rfar, output_type="ndarray") + a
            fi = np.concatenate((far[:, 0], far[:, 1]))
            fj = np.concatenate((far[:, 1], far[:, 0]))
            d = np.sqrt(d2_of(xyz, node[fi], node[fj]))
            keep = (d > rcs) & (d <= r_q[fi])
            hi_l.append(fi[keep])
            hj_l.append(fj[keep])
    ci, cj = np.concatenate(ci_l), np.concatenate(cj_l)
    hi_, hj = np.concatenate(hi_l), np.concatenate(hj_l)

    def around(x: FloatArray) -> FloatArray:  # sum of x over each one's CS neighbours
        out = np.bincount(ci, weights=x.take(cj), minlength=nq)
        return np.asarray(out + np.bincount(cj, weights=x.take(ci), minlength=nq), dtype=np.float64)

    rho = u + around(u)
    a_ = 1.0 - (rho - u) / np.maximum(1.0, rho)
    n_b = around(np.minimum(1.0, u / a_))
    p_slot: FloatArray = 1.0 - np.power(1.0 - 2.0 / (sec.cw_min + 2.0), n_b)
    o = hi_.argsort(kind="stable")
    return Contention(
        key=uk,
        a=a_,
        rho=rho,
        p_slot=p_slot,
        lam=cnt / dt * np.minimum(1.0, a_ / np.maximum(u, 1e-12)),
        tau=tau,
        node=node,
        band=band,
        h_ptr=hi_[o].searchsorted(np.arange(nq + 1)),
        h_idx=hj[o],
        r_near=np.maximum(r_cs, r_q),
    )


def group_time(group: IntArray, t: FloatArray) -> NDArray[np.complex128]:
    """``(group, t)`` as complex numbers: numpy orders them lexicographically (real part
    first), an exact two-key order for ``searchsorted`` within each group."""
    out = np.empty(len(group), dtype=np.complex128)
    out.real, out.imag = group, t
    return out


def synchronous_starts(
    C: Contention,
    q: IntArray,
    key: IntArray,
    ready: FloatArray,
    seq: IntArray,
    busy0: FloatArray,
    t: float,
    window: float,
    xyz: XYZ,
    n_max: int,
) -> tuple[IntArray, IntArray]:
    """Frames that start on the air at the same instant, as pairs ``(f, g)`` of frame rows:
    ``g``'s signal overlaps the whole of ``f``'s first attempt.

    802.11 lets a frame that joins an idle interface (its backoff long expired) go out after
    DIFS without a backoff. Periodic messages leave near the control tick, so such frames of
    interfaces of one run and channel (rows ``q`` of ``C``) that are ready within ``window`` (one
    slot: neither can sense the other in time) all start together: none defers, and each is
    interference to the others' receivers that it is near enough to matter to (carrier-sense
    range, or the hidden-terminal range ``C.r_near`` of the victim), and a receiver that is one
    of them is transmitting (half duplex). Only each interface's first frame of the period
    counts, and only when the interface is idle (``busy0``, the finish of its last frame, no
    later than the frame's ``ready``, itself in the period, ``>= t``); the mean-field contention
    spreads the rest of the period's load. Pairs come from a sweep in time within each (run,
    channel) group, then a distance test: no pair enumeration in space.
    """
    o = lexsort_seq_time(seq, ready, key)
    first = o[first_of_runs(key[o])]
    idle = (ready[first] >= t) & (busy0[key[first]] <= ready[first])
    f = first[idle]
    if len(f) < 2:
        return EMPTY, EMPTY
    group = key[f] // n_max  # run and channel
    o = np.lexsort((ready[f], group))
    f, group = f[o], group[o]
    ts = ready[f]
    # the first frame of the same group ready at least ``window`` later
    nxt = group_time(group, ts).searchsorted(group_time(group, ts + window), "left")
    lo = np.arange(1, len(f) + 1)
    k, at = expand(lo, np.maximum(nxt - lo, 0))
    if not len(k):
        return EMPTY, EMPTY
    a, b = f[k], f[at]
    qa, qb = q[a], q[b]
    d2 = d2_of(xyz, C.node[qa], C.node[qb])
    ra, rb = C.r_near[qa], C.r_near[qb]
    hit_a, hit_b = d2 <= ra * ra, d2 <= rb * rb  # b's signal matters to a's receivers, ...
    pf = np.concatenate((a[hit_a], b[hit_b]))
    pg = np.concatenate((b[hit_a], a[hit_b]))
    o = np.lexsort((pg, pf))
    return pf[o], pg[o]


MAX_WAITING = 256  # frames counted as contenders of one waiting frame (see below)


def distinct_others(key: IntArray, k: IntArray, hi: IntArray) -> IntArray:
    """For each position ``k`` (sorted), the number of distinct keys other than ``key[k]``
    among positions ``k+1 .. hi-1``, in time linear in the windows' total length: a position
    j counts when the previous position with its key is at or before k (its first in the
    window), less one where k's own key comes again in the window."""
    n = len(key)
    o = argsort_ids(key)  # (by key, then position: a stable sort)
    same = key[o][1:] == key[o][:-1]
    prev = np.full(n, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    prev[o[1:][same]] = o[:-1][same]
    nxt[o[:-1][same]] = o[1:][same]
    kk, j = expand(k + 1, np.maximum(hi - k - 1, 0))
    kf = k[kk]
    counted = np.bincount(kf[prev[j] <= kf], minlength=n)[k]
    return counted - ((nxt[k] >= 0) & (nxt[k] < hi))


def deferral_collisions(
    phy: Phy,
    sec: ChannelSection,
    xyz: XYZ,
    node: IntArray,
    group: IntArray,
    band: IntArray,
    key: IntArray,
    ready: FloatArray,
    seq: IntArray,
    access: FloatArray,
    t: float,
) -> FloatArray:
    """Per frame (a period's first hop level): the probability that its first attempt meets a
    same-slot contender, from the period's own timeline where its (run, channel) group is one
    carrier-sense clique (NaN elsewhere: the mean field applies). Delays stay the mean
    field's.

    In a clique the medium is one server: frames go in order of readiness, each starting when
    the one before has finished (the Lindley recursion over the group). A frame that finds the
    medium free goes at once (no backoff; same-slot starts are :func:`synchronous_starts`'); one
    that has to wait draws a backoff when the medium frees and meets every other interface that
    has a frame waiting at that instant, each picking its slot with Bianchi's per-slot
    probability ``2 / (cw_min + 2)``. Bursts (a period's messages leave within a few ms of the
    tick) make frames wait for each other; the mean field, which spreads the load over the
    period, does not see that.
    """
    n = len(key)
    out = np.full(n, np.nan)
    if n < 2:
        return out
    r = np.maximum(ready, t)
    o = lexsort_seq_time(seq, r, group)
    g, ro, acc, ko = group[o], r[o], access[o], key[o]
    first = first_of_runs(g)
    starts = where_(first)
    gid = first.astype(np.int64).cumsum() - 1
    # cliques: every pair within carrier-sense range (the bounding box's diagonal is enough)
    ng = len(starts)
    lo3 = np.full((ng, 3), np.inf)
    hi3 = np.full((ng, 3), -np.inf)
    for c, x in enumerate(xyz):
        np.minimum.at(lo3[:, c], gid, x[node[o]])
        np.maximum.at(hi3[:, c], gid, x[node[o]])
    diag = np.sqrt(((hi3 - lo3) ** 2).sum(axis=1))
    clique = (diag <= phy.r_cs[band[o][starts]]) & (np.diff(np.append(starts, n)) >= 2)
    if not any_(clique):
        return out
    keep = clique[gid]
    g, ro, acc, ko, oo = g[keep], ro[keep], acc[keep], ko[keep], o[keep]
    # fin_k = max(fin_{k-1}, r_k) + acc_k within each group: the running maximum of
    # r_j - C_{j-1} plus C_k (C the group's cumulative access), each group's scans as alone
    seg = Segments.of(g)
    c_in = per_run_cumsum(acc, seg)
    start = c_in + per_run_max_accumulate(ro - (c_in - acc), seg) - acc
    p = np.zeros(len(g))
    k = where_(start > ro + 1e-12)  # the frames that had to wait
    if len(k):
        # the frames still waiting when k starts: later ones of its group ready by then
        z = group_time(g, ro)
        hi = z.searchsorted(group_time(g[k], start[k]), "right")
        # at most MAX_WAITING of them: beyond, the probability is 1 to within (1 - tau)^m
        # for the m distinct interfaces among them (a clique of hundreds made this quadratic)
        hi = np.minimum(hi, k + 1 + MAX_WAITING)
        n_c = distinct_others(ko, k, hi)
        tau = 2.0 / (sec.cw_min + 2.0)
        p[k] = 1.0 - np.power(1.0 - tau, n_c)
    out[oo] = p
    return out


class Timeline:
    """Frames scheduled on every interface in one period, for the FIFO of later hop levels:
    start and finish of those sent, and where the backlog of saturated ones ends."""

    def __init__(self, busy: FloatArray, touched: BoolArray, t: float, t1: float):
        self.busy0 = busy  # finish of the last frame sent before the period, per interface
        self.touched = touched  # per interface: scheduled a frame in the period (all False)
        self.added: list[IntArray] = []
        self.t, self.t1 = t, t1
        # frames sent, sorted by (interface, start) as complex numbers (numpy orders them
        # lexicographically, real part first: an exact two-key order), and their finishes
        self.at = np.zeros(0, dtype=np.complex128)
        self.key, self.fin = ints(), np.zeros(0)
        self.parts: list[tuple[IntArray, FloatArray, FloatArray]] = []  # not merged yet
        self.sat_key, self.sat_end = ints(), np.zeros(0)

    def busy_at(self, key: IntArray, ready: FloatArray) -> FloatArray:
        """When interface ``key`` is free for a frame that joins it at ``ready``: after the
        frame in service then (the last one on the interface to start no later than
        ``ready``; frames scheduled later are not pushed back), or after the whole backlog of
        a saturated interface."""
        busy = self.busy0[key]
        if not any_(self.touched[key]):  # none of them has frames in the period yet
            return busy
        if self.parts:
            self._merge()
        if len(self.at):
            idx = self.at.searchsorted(group_time(key, ready), "right") - 1
            at = np.maximum(idx, 0)
            hit = (idx >= 0) & (self.key[at] == key)
            busy = np.where(hit, np.maximum(busy, self.fin[at]), busy)
        if len(self.sat_key):
            pos = np.minimum(np.searchsorted(self.sat_key, key), len(self.sat_key) - 1)
            busy = np.where(self.sat_key[pos] == key, np.maximum(busy, self.sat_end[pos]), busy)
        return busy

    def add(self, key: IntArray, start: FloatArray, finish: FloatArray, late: BoolArray) -> None:
        self.touched[key] = True
        self.added.append(key)
        sent = ~late
        if any_(sent):
            self.parts.append((key[sent], start[sent], finish[sent]))
        if not all_(sent):
            k = np.concatenate((self.sat_key, key[late]))
            e = np.concatenate((self.sat_end, finish[late]))
            o = np.lexsort((e, k))
            last = last_of_runs(k[o])
            self.sat_key, self.sat_end = k[o][last], e[o][last]

    def _merge(self) -> None:
        k = np.concatenate([self.key, *[p[0] for p in self.parts]])
        st = np.concatenate([p[1] for p in self.parts])
        at = np.concatenate((self.at, group_time(k[len(self.key) :], st)))
        o = at.argsort(kind="stable")  # at a tie, the frame scheduled last comes last
        self.at, self.key = at[o], k[o]
        self.fin = np.concatenate([self.fin, *[p[2] for p in self.parts]])[o]
        self.parts = []

    def commit(self, busy: FloatArray) -> None:
        """Record the finish of each interface's last frame sent in the period."""
        for k, _, fin in [(self.key, self.at, self.fin), *self.parts]:
            if len(k):
                np.maximum.at(busy, k, fin)
        for k in self.added:
            self.touched[k] = False


def schedule(
    layout: Layout,
    key: IntArray,
    ready: FloatArray,
    seq: IntArray,
    service: FloatArray,
    tl: Timeline,
) -> tuple[FloatArray, BoolArray]:
    """FIFO per interface (the Lindley recursion ``f_k = max(f_{k-1}, r_k) + s_k``): the
    finish of every frame and which ones cannot start within the period.

    The recursion is a running maximum per interface, computed for all at once by offsetting
    each interface's values (``gid * span``); offsets, sums and maxima restart at every run, so
    a run's finishes round as they do alone.
    """
    o = lexsort_seq_time(seq, ready, key)
    ks, ss = key[o], service[o]
    rs = np.maximum(ready[o], tl.t)
    first = first_of_runs(ks)
    alone = all_(first)  # one frame per interface: the gathers and the maximum are no-ops
    seg = Segments.of(layout.key_rep(ks)) if layout.R > 1 else None
    csum = per_run_cumsum(ss, seg)
    if alone:
        gid = np.arange(len(ks))
        cg = csum - (csum - ss)  # cumulative service within the interface
    else:
        gid = first.astype(np.int64).cumsum() - 1
        cg = csum - (csum - ss)[first][gid]
    w = np.maximum(rs, tl.busy_at(ks, rs)) - (cg - ss)
    if seg is None:
        span: FloatArray | float = float(w.max() - w.min()) + 1.0
    else:
        gid = gid - gid[seg.start][seg.seg]
        span = (np.maximum.reduceat(w, seg.start) - np.minimum.reduceat(w, seg.start) + 1.0)[
            seg.seg
        ]
    # offset by gid * span (>= 1 more than the spread of w), every group's values lie above
    # the last group's: one running maximum is the running maximum within each group
    off = w + gid * span
    fin = cg + (off if alone else per_run_max_accumulate(off, seg)) - gid * span
    late = fin - ss >= tl.t1
    tl.add(ks, fin - ss, fin, late)
    finish, deferred = np.empty_like(fin), np.empty_like(late)
    finish[o], deferred[o] = fin, late
    return finish, deferred

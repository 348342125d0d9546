"""Leader re-election: a cluster whose leader has fallen silent agrees on a successor.

The protocol (``docs/model.md``, "Faults and re-election") in one paragraph: a follower that
has heard nothing from its leader ℓ for ``election.timeout_s`` while it still hears others
declares ℓ lost. Its candidates are ℓ's followers it has heard within the neighbour timeout
(and itself); the best rank (lowest index in the scenario's order) wins. If that is itself, it
*takes over*: it attaches to ℓ's leader (a backbone UAV replacing the root becomes the root;
another follower of a lost root attaches to the new root once there is one) and announces
``ELECT(ℓ)`` on its channel ``announce_repeats`` times; else it follows the candidate it chose.
A UAV that hears ``ELECT(ℓ)`` from s follows s if it still follows ℓ, or follows a worse-ranked
successor of ℓ, or is one (split brain: the better rank wins); a successor's new leader sends
its status at once. ℓ itself, when it hears ``ELECT(ℓ)`` or a status of its successor (which
names ℓ), rejoins as the successor's follower, without a fight.

:class:`Membership` is every UAV's view of who follows whom. The simulator keeps one copy for
all UAVs (each UAV's own leader changes only on its own detection or on an ELECT delivered to
it; the rest of the table, who took over from whom, is what the ELECTs tell); a field agent
keeps its own copy and updates it from the ELECTs it hears. The functions run on any rows, so
the simulator (all UAVs) and a field agent (its own row) run the same code.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from simfc.sensing import Knowledge
from simfc.vec import unique_ints

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass
class Membership:
    """Who follows whom, as the election has left it (arrays over the batch's UAVs).

    Attributes:
        parent: ``(n,)`` each UAV's current leader (-1: a root).
        took_over: ``(n,)`` the leader this UAV replaced (-1: none); named in its ELECTs and
            statuses, so the old leader can rejoin.
        since: ``(n,)`` time of the UAV's last change of leader (s; -inf: none): the timeout
            of a new leader runs from it.
        announce_left, announce_due: ELECTs still to send and when the next is due.
        backbone: ``(n,)`` may become a root (on the backbone radio).
        run: ``(n,)`` each UAV's run. root: ``(R,)`` each run's current root.
        log: ``(t, kind, uav, other)`` rows of what happened (for the metrics).
    """

    parent: IntArray
    took_over: IntArray
    since: FloatArray
    announce_left: IntArray
    announce_due: FloatArray
    backbone: BoolArray
    run: IntArray
    root: IntArray
    log: list[tuple[float, str, IntArray, IntArray]] = field(default_factory=list)

    @classmethod
    def start(
        cls, parent: IntArray, backbone: BoolArray, run: IntArray, roots: IntArray
    ) -> Membership:
        n = len(parent)
        return cls(
            parent=parent.astype(np.int64).copy(),
            took_over=np.full(n, -1, dtype=np.int64),
            since=np.full(n, -np.inf),
            announce_left=np.zeros(n, dtype=np.int64),
            announce_due=np.full(n, np.inf),
            backbone=backbone.copy(),
            run=run.copy(),
            root=roots.astype(np.int64).copy(),
        )

    def leads(self) -> BoolArray:
        """``(n,)`` UAVs with at least one follower."""
        out = np.zeros(len(self.parent), dtype=bool)
        out[self.parent[self.parent >= 0]] = True
        return out

    def _note(self, t: float, kind: str, uav: IntArray, other: IntArray) -> None:
        if len(uav):
            self.log.append((t, kind, uav.copy(), other.copy()))

    def _set(self, t: float, uav: IntArray, new: IntArray) -> None:
        self.parent[uav] = new
        self.since[uav] = t


def last_heard(kn: Knowledge) -> FloatArray:
    """``(n,)`` when each UAV last heard anyone (a message or an RSS sample; -inf: never)."""
    out = np.full(kn.n, -np.inf)
    if len(kn.key):
        seen = np.fmax(
            np.nan_to_num(kn.nb_stamp, nan=-np.inf), np.nan_to_num(kn.rss_stamp, nan=-np.inf)
        )
        np.maximum.at(out, kn.key // kn.n, seen)
    return out


def lost(m: Membership, kn: Knowledge, t: float, timeout_s: float, active: BoolArray) -> BoolArray:
    """``(n,)`` followers that declare their leader lost at ``t``: silent past ``timeout_s``,
    counted from the last frame heard from it (a status, or any frame it sent or relayed: its
    RSS sample) or from taking this leader. ``active``: UAVs whose radio works (one whose
    radio is off knows it, and does not elect)."""
    f = (m.parent >= 0) & active
    last = np.maximum(kn.leader_stamp, m.since)
    out = f & (t - last > timeout_s)
    rows = np.flatnonzero(out)
    if len(rows) and len(kn.key):
        at, found = kn.rows_of(rows * kn.n + m.parent[rows])
        at = np.minimum(at, len(kn.key) - 1)
        heard = np.where(found, np.nan_to_num(kn.rss_stamp[at], nan=-np.inf), -np.inf)
        out[rows] = t - heard > timeout_s
    return out


def choose(
    m: Membership, kn: Knowledge, t: float, rows: IntArray, fresh_s: float | FloatArray
) -> IntArray:
    """The successor each of ``rows`` picks for its lost leader: the best-ranked (lowest
    index) of itself and the candidates it heard within ``fresh_s``: UAVs that follow the
    same leader or took over from it."""
    best = rows.copy()
    if not len(kn.key) or not len(rows):
        return best
    ki, kj = kn.key // kn.n, kn.key % kn.n
    pos = np.full(kn.n, -1, dtype=np.int64)
    pos[rows] = np.arange(len(rows))
    mine = pos[ki] >= 0
    ki, kj = ki[mine], kj[mine]
    fresh = np.asarray(fresh_s, dtype=np.float64)
    fr = fresh[ki] if fresh.ndim else fresh
    seen = np.fmax(
        np.nan_to_num(kn.nb_stamp[mine], nan=-np.inf),
        np.nan_to_num(kn.rss_stamp[mine], nan=-np.inf),
    )
    gone = m.parent[ki]
    cand = (seen >= t - fr) & (kj != gone) & ((m.parent[kj] == gone) | (m.took_over[kj] == gone))
    if np.any(cand):
        np.minimum.at(best, pos[ki[cand]], kj[cand])
    return best


def _acyclic(m: Membership, before: IntArray, changed: IntArray) -> None:
    """Undo the changes that closed a loop of leaders (pointer doubling finds the UAVs whose
    chain never reaches a root)."""
    n = len(m.parent)
    for _ in range(3):
        nxt = np.where(m.parent >= 0, m.parent, np.arange(n))
        for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
            nxt = nxt[nxt]
        looped = m.parent[nxt] >= 0
        bad = changed[looped[changed]]
        if not len(bad):
            return
        m.parent[bad] = before[bad]
    m.parent[changed] = before[changed]


def step(
    m: Membership,
    kn: Knowledge,
    t: float,
    timeout_s: float,
    fresh_s: float | FloatArray,
    active: BoolArray,
    repeats: int,
) -> tuple[IntArray, IntArray]:
    """Detection and choice at ``t`` for every row: who takes over, who follows whom.

    Returns:
        The UAVs that took over now and those whose leader changed now (any reason).
    """
    gone_rows = np.flatnonzero(lost(m, kn, t, timeout_s, active))
    if not len(gone_rows):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    before = m.parent.copy()
    gone = m.parent[gone_rows]
    m._note(t, "detect", gone_rows, gone)
    pick = choose(m, kn, t, gone_rows, fresh_s)
    me = pick == gone_rows
    # followers of another candidate
    fol = gone_rows[~me]
    m._set(t, fol, pick[~me])
    m.took_over[fol] = -1
    m._note(t, "follow", fol, pick[~me])
    # successors: attach to the lost leader's leader
    succ, ell = gone_rows[me], gone[me]
    up = m.parent[ell]
    was_root = up < 0
    to_root = was_root & m.backbone[succ]
    if np.any(to_root):  # first the backbone's new roots, then who attaches to them
        r = succ[to_root]
        m.root[m.run[r]] = r
        m._note(t, "root", r, ell[to_root])
    new_root = m.root[m.run[succ]]
    waits = was_root & ~to_root & (new_root == ell)
    new = np.where(was_root, np.where(to_root, -1, new_root), up)
    go = ~waits
    succ, ell, new = succ[go], ell[go], new[go]
    m._set(t, succ, new)
    m.took_over[succ] = ell
    m.announce_left[succ] = repeats
    m.announce_due[succ] = t
    m._note(t, "takeover", succ, ell)
    changed = np.concatenate([fol, succ])
    _acyclic(m, before, changed)
    return succ, changed


def heard_elect(
    m: Membership, t: float, dst: IntArray, src: IntArray, ref: IntArray
) -> tuple[IntArray, IntArray]:
    """ELECTs (or successors' statuses) delivered: ``src`` took over from ``ref``.

    Returns:
        The UAVs whose leader changed, and the leaders to send their status at once (the
        successors' new leaders that heard the ELECT).
    """
    if not len(dst):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    before = m.parent.copy()
    ok = (ref >= 0) & (src != dst)
    dst, src, ref = dst[ok], src[ok], ref[ok]
    cur = m.parent[dst]
    rejoin = dst == ref
    member = cur == ref
    worse = (cur >= 0) & (m.took_over[np.maximum(cur, 0)] == ref) & (src < cur)
    rival = (m.took_over[dst] == ref) & (src < dst)
    switch = (rejoin | member | worse | rival) & (cur != src)
    n = len(m.parent)
    # one new leader per receiver: the best-ranked successor heard
    best = np.full(n, n, dtype=np.int64)
    np.minimum.at(best, dst[switch], src[switch])
    who = np.flatnonzero(best < n)
    if len(who):
        was_root = m.parent[who] < 0
        m._set(t, who, best[who])
        yielded = who[m.took_over[who] >= 0]
        m.took_over[yielded] = -1
        m.announce_left[yielded] = 0
        for_root = who[was_root]
        if len(for_root):  # a root that yields or rejoins: its successor is the root
            m.root[m.run[for_root]] = best[for_root]
        m._note(t, "rejoin", who[np.isin(who, ref[rejoin])], best[who[np.isin(who, ref[rejoin])]])
        m._note(t, "follow", who, best[who])
        _acyclic(m, before, who)
    hurry = unique_ints(dst[m.parent[src] == dst])
    return who, hurry


def cluster_pairs(m: Membership, senders: IntArray) -> tuple[IntArray, IntArray]:
    """``(sender, member)`` pairs: each successor with the UAVs of the cluster it took over
    (those that still follow the lost leader, took over from it too, or follow one that did):
    who its ELECT, a broadcast on the cluster's channel, is for."""
    lost_of = m.took_over[senders]
    order = np.argsort(lost_of, kind="stable")
    keys, snd = lost_of[order], senders[order]
    par = np.maximum(m.parent, 0)
    member_keys = [
        np.where(m.parent >= 0, m.parent, -1),
        m.took_over,
        np.where(m.parent >= 0, m.took_over[par], -1),
    ]
    out_s, out_j = [], []
    for key in member_keys:
        j = np.flatnonzero(key >= 0)
        lo = np.searchsorted(keys, key[j], side="left")
        hi = np.searchsorted(keys, key[j], side="right")
        cnt = hi - lo
        if not cnt.sum():
            continue
        jj = np.repeat(j, cnt)
        start = np.repeat(lo - np.cumsum(cnt) + cnt, cnt) + np.arange(int(cnt.sum()))
        out_s.append(snd[start])
        out_j.append(jj)
    if not out_s:
        z = np.zeros(0, dtype=np.int64)
        return z, z
    s_all, j_all = np.concatenate(out_s), np.concatenate(out_j)
    pair = unique_ints(s_all * len(m.parent) + j_all)
    return pair // len(m.parent), pair % len(m.parent)


def due_announcements(m: Membership, t: float, period_s: float, active: BoolArray) -> IntArray:
    """The successors that send an ELECT at ``t`` (and the timers moved on)."""
    due = (m.announce_left > 0) & (m.announce_due <= t + 1e-9) & active
    rows = np.flatnonzero(due)
    m.announce_left[rows] -= 1
    m.announce_due[rows] = t + period_s
    return rows


def reseed_leader(kn: Knowledge, rows: IntArray, leader: IntArray, t: float) -> Knowledge:
    """Knowledge of ``rows`` whose leader is now ``leader``: what their neighbour tables hold
    of it (its beacon), else nothing (they hold until its status arrives)."""
    if not len(rows):
        return kn
    pos, vel = kn.leader_pos.copy(), kn.leader_vel.copy()
    omega, stamp = kn.leader_omega.copy(), kn.leader_stamp.copy()
    stamp[rows] = -np.inf
    omega[rows] = 0.0
    has = leader >= 0
    r, ld = rows[has], leader[has]
    if len(r) and len(kn.key):
        at, found = kn.rows_of(r * kn.n + ld)
        at = np.minimum(at, len(kn.key) - 1)
        ok = found & np.isfinite(kn.nb_stamp[at])
        pos[r[ok]] = kn.nb_pos[at[ok]]
        vel[r[ok]] = kn.nb_vel[at[ok]]
        stamp[r[ok]] = kn.nb_stamp[at[ok]]
    return replace(kn, leader_pos=pos, leader_vel=vel, leader_omega=omega, leader_stamp=stamp)

"""PingAll (Sec. V-A): every UAV pings all the other UAVs; NLP counts the losses.

The paper ran OMNeT++'s PingApp with every other node as destination: each node sends one echo
request every ``interval_s`` (its own random phase), to its destinations in turn
(``pattern = "round-robin"``, the default), so over n - 1 intervals every ordered pair has been
pinged. UAV i's turn goes i+1, i+2, ... (mod n), so the swarm's requests of one round spread over
every destination instead of all meeting at the same UAV. ``pattern = "all-pairs"`` pings every
peer every interval (n - 1 times the load: a stress test), or, with ``peers = k``, a fixed random
sample of k peers per UAV.

The peer answers as soon as the request arrives (at its next control period), routed back
across the layers like any unicast. A ping is lost when the request or the reply is lost, or
the reply is not back within ``timeout_s``. Pings sent less than ``timeout_s`` before the end
are not counted either way. The bookkeeping is arrays throughout (no per-ping Python).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from simfc.batch import BatchLayout
from simfc.scenario import PingAllSection

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_EMPTY = np.zeros(0, dtype=np.int64)


def interval_of(section: PingAllSection, n: int) -> float:
    """Each UAV's ping period in a swarm of ``n`` (s): ``interval_s``, stretched so that the
    swarm sends at most ``max_pings_per_s`` requests a second (round-robin; all-pairs and
    ``max_pings_per_s = None`` are unbounded)."""
    cap = section.max_pings_per_s
    if cap is None or section.pattern != "round-robin":
        return section.interval_s
    return max(section.interval_s, n / cap)


@dataclass
class PingAll:
    """The application's state over a run, or a batch of runs (global UAV indices).

    ``base``/``size``: each UAV's run (first global index, number of UAVs): pings never cross
    from one run to another. ``src``/``dst``: the fixed pairs of ``all-pairs``; ``cursor``: each
    UAV's next turn in ``round-robin``.
    """

    section: PingAllSection
    n: int
    base: IntArray
    size: IntArray
    due: FloatArray  # (n,) next round of each UAV
    interval: FloatArray = field(default_factory=lambda: np.zeros(0))  # (n,) its period (s)
    src: IntArray = field(default_factory=lambda: _EMPTY)
    dst: IntArray = field(default_factory=lambda: _EMPTY)
    cursor: IntArray = field(default_factory=lambda: _EMPTY)
    sent: IntArray = field(default_factory=lambda: _EMPTY)
    ok: IntArray = field(default_factory=lambda: _EMPTY)
    # requests awaiting their reply, ordered by id: id, send time, sender, still open
    _p_id: IntArray = field(default_factory=lambda: _EMPTY)
    _p_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    _p_src: IntArray = field(default_factory=lambda: _EMPTY)
    _p_open: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    _rtt: list[tuple[IntArray, FloatArray]] = field(default_factory=list)
    _pending_reply: list[tuple[IntArray, IntArray, IntArray, FloatArray]] = field(
        default_factory=list
    )

    def __post_init__(self) -> None:
        self.sent = np.zeros(self.n, dtype=np.int64)
        self.ok = np.zeros(self.n, dtype=np.int64)
        self.cursor = np.zeros(self.n, dtype=np.int64)

    @staticmethod
    def _pairs(
        section: PingAllSection, n: int, rng: np.random.Generator
    ) -> tuple[IntArray, IntArray, FloatArray]:
        """One run's fixed pairs (all-pairs only; empty for round-robin) and its phases."""
        src, dst = _EMPTY, _EMPTY
        if section.pattern == "all-pairs":
            if section.peers is None or section.peers >= n - 1:
                a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
                keep = a != b
                src, dst = a[keep].astype(np.int64), b[keep].astype(np.int64)
            else:
                k = section.peers
                src = np.repeat(np.arange(n, dtype=np.int64), k)
                dst = np.empty(n * k, dtype=np.int64)
                for i in range(n):  # set-up only
                    others = np.delete(np.arange(n), i)
                    dst[i * k : (i + 1) * k] = rng.choice(others, size=k, replace=False)
        due = section.start_s + rng.random(n) * interval_of(section, n)
        return src, dst, due

    @classmethod
    def start(cls, section: PingAllSection, n: int, rng: np.random.Generator) -> PingAll:
        return cls.start_many(section, [n], [rng])

    @classmethod
    def start_many(
        cls, section: PingAllSection, sizes: list[int], rngs: list[np.random.Generator]
    ) -> PingAll:
        """PingAll in several runs at once: pings never cross from one run to another."""
        parts = [cls._pairs(section, n, g) for n, g in zip(sizes, rngs, strict=True)]
        layout = BatchLayout.of_sizes(sizes)
        off, counts = layout.offsets, layout.sizes
        return cls(
            section=section,
            n=int(off[-1]),
            base=np.repeat(off[:-1], counts),
            size=np.repeat(counts, counts),
            src=np.concatenate([p[0] + o for p, o in zip(parts, off, strict=False)]),
            dst=np.concatenate([p[1] + o for p, o in zip(parts, off, strict=False)]),
            due=np.concatenate([p[2] for p in parts]),
            interval=np.repeat([interval_of(section, n) for n in sizes], counts),
        )

    def requests(self, t: float) -> tuple[IntArray, IntArray]:
        """The (src, dst) pings due at control time ``t``."""
        fire = t + 1e-9 >= self.due
        if not np.any(fire):
            return _EMPTY, _EMPTY
        self.due = np.where(fire, self.due + self.interval, self.due)
        if self.section.pattern == "all-pairs":
            sel = fire[self.src]
            return self.src[sel], self.dst[sel]
        u = np.flatnonzero(fire & (self.size > 1)).astype(np.int64)
        n, b = self.size[u], self.base[u]
        turn = self.cursor[u] % (n - 1)
        self.cursor[u] += 1
        dst: IntArray = (b + (u - b + 1 + turn) % n).astype(np.int64)
        return u, dst

    def sent_requests(self, ids: IntArray, src: IntArray, t: float) -> None:
        """Requests ``ids`` (increasing message ids) left ``src`` at ``t``."""
        if not len(ids):
            return
        self.sent += np.bincount(src, minlength=self.n)
        # forget requests no reply can still count for (replies arrive at or after t)
        keep = self._p_open & (self._p_t >= t - self.section.timeout_s - 1.0)
        if not np.all(keep):
            self._p_id, self._p_t = self._p_id[keep], self._p_t[keep]
            self._p_src, self._p_open = self._p_src[keep], self._p_open[keep]
        ids = np.asarray(ids, dtype=np.int64)
        self._p_id = np.concatenate([self._p_id, ids])
        self._p_t = np.concatenate([self._p_t, np.full(len(ids), t)])
        self._p_src = np.concatenate([self._p_src, np.asarray(src, dtype=np.int64)])
        self._p_open = np.concatenate([self._p_open, np.ones(len(ids), dtype=bool)])
        if np.any(np.diff(self._p_id) <= 0):
            order = np.argsort(self._p_id, kind="stable")
            self._p_id, self._p_t = self._p_id[order], self._p_t[order]
            self._p_src, self._p_open = self._p_src[order], self._p_open[order]

    def requests_arrived(
        self, req_id: IntArray, at: IntArray, frm: IntArray, t_arrive: FloatArray
    ) -> None:
        """Requests ``req_id`` reached ``at`` (from ``frm``): replies go out next period."""
        if len(req_id):
            self._pending_reply.append((req_id, at, frm, t_arrive))

    def replies_due(self) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
        """``(req_id, replier, to, t_arrive)`` of the replies to send now."""
        if not self._pending_reply:
            z = np.zeros(0, dtype=np.int64)
            return z, z, z, np.zeros(0)
        parts = self._pending_reply
        self._pending_reply = []
        req = np.concatenate([p[0] for p in parts])
        at = np.concatenate([p[1] for p in parts])
        to = np.concatenate([p[2] for p in parts])
        ta = np.concatenate([p[3] for p in parts])
        return req, at, to, ta

    def replies_arrived(self, req_id: IntArray, t_arrive: FloatArray) -> None:
        """Replies to requests ``req_id`` reached their pinger at ``t_arrive``."""
        if not len(req_id) or not len(self._p_id):
            return
        req_id = np.asarray(req_id, dtype=np.int64)
        t_arrive = np.asarray(t_arrive, dtype=np.float64)
        # the first reply of a request counts (a duplicate finds it closed)
        first = np.unique(req_id, return_index=True)[1]
        req_id, t_arrive = req_id[first], t_arrive[first]
        k = np.minimum(np.searchsorted(self._p_id, req_id), len(self._p_id) - 1)
        hit = (self._p_id[k] == req_id) & self._p_open[k]
        k, t_arrive = k[hit], t_arrive[hit]
        self._p_open[k] = False
        rtt = t_arrive - self._p_t[k]
        in_time = rtt <= self.section.timeout_s
        if np.any(in_time):
            s = self._p_src[k[in_time]]
            self.ok += np.bincount(s, minlength=self.n)
            self._rtt.append((s, rtt[in_time]))

    def summary(self, end_s: float, a: int = 0, b: int | None = None) -> dict[str, float | int]:
        """NLP and friends of the UAVs ``a..b`` (one run); pings too close to the end to be
        judged are left out."""
        b = self.n if b is None else b
        late = int(
            np.count_nonzero(
                self._p_open
                & (self._p_src >= a)
                & (self._p_src < b)
                & (self._p_t > end_s - self.section.timeout_s)
            )
        )
        judged = int(self.sent[a:b].sum()) - late
        ok = int(self.ok[a:b].sum())
        lost = judged - ok
        rtt = (
            np.concatenate([r[(s >= a) & (s < b)] for s, r in self._rtt])
            if self._rtt
            else np.zeros(0)
        )
        return {
            "NLP": int(lost),
            "pings_sent": int(judged),
            "pings_ok": ok,
            "ping_loss_ratio": float(lost / judged) if judged else 0.0,
            "ping_rtt_mean_s": float(rtt.mean()) if len(rtt) else float("nan"),
            "ping_rtt_p95_s": float(np.percentile(rtt, 95)) if len(rtt) else float("nan"),
        }

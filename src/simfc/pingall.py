"""PingAll (Sec. V-A): every UAV pings every other UAV periodically; NLP counts the losses.

Each UAV sends an echo request to each of its peers every ``interval_s`` (its own random phase);
the peer answers as soon as the request arrives (at its next control period), routed back
across the layers like any unicast. A ping is lost when the request or the reply is lost, or
the reply is not back within ``timeout_s``. Pings sent less than ``timeout_s`` before the end
are not counted either way. ``peers``: every other UAV (the paper), or a fixed random sample
of k peers per UAV, for big swarms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from simfc.scenario import PingAllSection

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass
class PingAll:
    """The application's state over a run, or a batch of runs (global UAV indices)."""

    section: PingAllSection
    n: int
    src: IntArray  # (p,) the ping pairs: src pings dst
    dst: IntArray
    due: FloatArray  # (n,) next round of each UAV
    sent: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    ok: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    _rtt: list[tuple[IntArray, FloatArray]] = field(default_factory=list)
    _pending: dict[int, tuple[float, int]] = field(default_factory=dict)
    _pending_reply: list[tuple[IntArray, IntArray, IntArray, FloatArray]] = field(
        default_factory=list
    )

    def __post_init__(self) -> None:
        self.sent = np.zeros(self.n, dtype=np.int64)
        self.ok = np.zeros(self.n, dtype=np.int64)

    @staticmethod
    def _pairs(
        section: PingAllSection, n: int, rng: np.random.Generator
    ) -> tuple[IntArray, IntArray, FloatArray]:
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
        due = section.start_s + rng.random(n) * section.interval_s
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
        off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        return cls(
            section=section,
            n=int(off[-1]),
            src=np.concatenate([p[0] + o for p, o in zip(parts, off, strict=False)]),
            dst=np.concatenate([p[1] + o for p, o in zip(parts, off, strict=False)]),
            due=np.concatenate([p[2] for p in parts]),
        )

    def requests(self, t: float) -> tuple[IntArray, IntArray]:
        """The (src, dst) pairs whose ping round is due at control time ``t``."""
        fire = t + 1e-9 >= self.due
        if not np.any(fire):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        self.due = np.where(fire, self.due + self.section.interval_s, self.due)
        sel = fire[self.src]
        return self.src[sel], self.dst[sel]

    def sent_requests(self, ids: IntArray, src: IntArray, t: float) -> None:
        for i, s in zip(ids.tolist(), src.tolist(), strict=True):
            self._pending[i] = (t, s)
        self.sent += np.bincount(src, minlength=self.n)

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
        srcs, rtts = [], []
        for r, ta in zip(req_id.tolist(), t_arrive.tolist(), strict=True):
            entry = self._pending.pop(r, None)
            if entry is not None and ta - entry[0] <= self.section.timeout_s:
                srcs.append(entry[1])
                rtts.append(ta - entry[0])
        if srcs:
            s = np.asarray(srcs, dtype=np.int64)
            self.ok += np.bincount(s, minlength=self.n)
            self._rtt.append((s, np.asarray(rtts)))

    def summary(self, end_s: float, a: int = 0, b: int | None = None) -> dict[str, float | int]:
        """NLP and friends of the UAVs ``a..b`` (one run); pings too close to the end to be
        judged are left out."""
        b = self.n if b is None else b
        late = sum(
            1
            for t0, s in self._pending.values()
            if a <= s < b and t0 > end_s - self.section.timeout_s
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

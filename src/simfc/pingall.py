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
    """The application's state over a run (run-loop state)."""

    section: PingAllSection
    src: IntArray  # (p,) the ping pairs: src pings dst
    dst: IntArray
    due: FloatArray  # (n,) next round of each UAV
    req_t: list[FloatArray] = field(default_factory=list)
    sent: int = 0
    ok: int = 0
    rtt: list[float] = field(default_factory=list)
    _pending_t: dict[int, float] = field(default_factory=dict)
    _pending_reply: list[tuple[IntArray, IntArray, IntArray, FloatArray]] = field(
        default_factory=list
    )

    @classmethod
    def start(cls, section: PingAllSection, n: int, rng: np.random.Generator) -> PingAll:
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
        return cls(section=section, src=src, dst=dst, due=due)

    def requests(self, t: float) -> tuple[IntArray, IntArray]:
        """The (src, dst) pairs whose ping round is due at control time ``t``."""
        fire = t + 1e-9 >= self.due
        if not np.any(fire):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        self.due = np.where(fire, self.due + self.section.interval_s, self.due)
        sel = fire[self.src]
        return self.src[sel], self.dst[sel]

    def sent_requests(self, ids: IntArray, t: float) -> None:
        for i in ids.tolist():
            self._pending_t[i] = t
        self.sent += len(ids)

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
        return tuple(np.concatenate(c) for c in zip(*parts, strict=True))  # type: ignore[return-value]

    def replies_arrived(self, req_id: IntArray, t_arrive: FloatArray) -> None:
        for r, ta in zip(req_id.tolist(), t_arrive.tolist(), strict=True):
            t0 = self._pending_t.pop(r, None)
            if t0 is not None and ta - t0 <= self.section.timeout_s:
                self.ok += 1
                self.rtt.append(ta - t0)

    def summary(self, end_s: float) -> dict[str, float | int]:
        """NLP and friends; pings too close to the end to be judged are left out."""
        late = sum(1 for t0 in self._pending_t.values() if t0 > end_s - self.section.timeout_s)
        judged = self.sent - late
        lost = judged - self.ok
        rtt = np.asarray(self.rtt)
        return {
            "NLP": int(lost),
            "pings_sent": int(judged),
            "pings_ok": int(self.ok),
            "ping_loss_ratio": float(lost / judged) if judged else 0.0,
            "ping_rtt_mean_s": float(rtt.mean()) if len(rtt) else float("nan"),
            "ping_rtt_p95_s": float(np.percentile(rtt, 95)) if len(rtt) else float("nan"),
        }

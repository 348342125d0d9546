"""Counters of the ``channel`` backend, one set per run of the batch, and each run's
``stats()`` dict for ``metrics.json``."""

from __future__ import annotations

from typing import Any

import numpy as np

from simfc.network.base import FloatArray, IntArray, MsgKind
from simfc.network.channel.tables import CAUSES, HELLO, TC, TC_RELAY, const

DELAY_MIN_S, DELAY_BINS_PER_DECADE, DELAY_DECADES = 1e-6, 20, 9  # delay histogram, 1 us..1000 s
N_BINS = DELAY_BINS_PER_DECADE * DELAY_DECADES + 1


class Counters:
    """Per-run counters: messages offered, delivered, lost by cause, delays; frames, attempts,
    airtime per channel; routing frames. Counts are added with ``np.add.at`` (exact); float sums
    are a ``bincount`` per (run, bin) added to the totals, so each run's sums take its rows in
    the order they have alone."""

    def __init__(self, R: int, n_chan: int):
        self.R, self.nc = R, n_chan
        nk = int(max(MsgKind)) + 1
        self.offered = np.zeros((R, nk), dtype=np.int64)
        self.lost = np.zeros((R, nk, len(CAUSES)), dtype=np.int64)
        self.delay_sum = np.zeros((R, nk))
        self.delay_hist = np.zeros((R, nk, N_BINS), dtype=np.int64)
        self.airtime = np.zeros((R, n_chan))
        self.busy_w = np.zeros((R, n_chan))
        self.elapsed = 0.0
        self.frames = np.zeros(R, dtype=np.int64)
        self.attempts = np.zeros(R, dtype=np.int64)
        self.hello_rx = np.zeros(R, dtype=np.int64)
        self.routing_bytes = np.zeros(R, dtype=np.int64)
        self.attempt_fail = np.zeros((R, 2), dtype=np.int64)  # per_error, collision
        self.routing = np.zeros((R, 4), dtype=np.int64)  # frames sent by role
        self._hist: list[tuple[IntArray, FloatArray, IntArray]] = []  # not yet in delay_hist

    @property
    def nk(self) -> int:
        return self.offered.shape[1]

    @property
    def delivered(self) -> IntArray:
        """``(R, kinds)`` deliveries: the delay histogram's totals."""
        self.flush()
        out: IntArray = self.delay_hist.sum(axis=2)
        return out

    def grow_kinds(self, top: int) -> None:
        extra = top + 1 - self.nk
        if extra > 0:
            self.flush()
            R = self.R
            z = np.zeros
            self.offered = np.concatenate([self.offered, z((R, extra), np.int64)], axis=1)
            self.lost = np.concatenate([self.lost, z((R, extra, len(CAUSES)), np.int64)], axis=1)
            self.delay_sum = np.concatenate([self.delay_sum, z((R, extra))], axis=1)
            hist = z((R, extra, N_BINS), np.int64)
            self.delay_hist = np.concatenate([self.delay_hist, hist], axis=1)

    def _rk(self, rep: IntArray, kind: IntArray) -> IntArray:
        return kind if self.R == 1 else rep * self.nk + kind

    def offer(self, rep: IntArray, kind: IntArray, receptions: IntArray) -> None:
        np.add.at(self.offered.reshape(-1), self._rk(rep, kind), receptions)

    def lose(self, rep: IntArray, kind: IntArray, cause: IntArray | int) -> None:
        if len(kind):
            np.add.at(self.lost.reshape(-1), self._rk(rep, kind) * len(CAUSES) + cause, 1)

    def record(
        self, rep: IntArray, kind: IntArray, delay: FloatArray, count: IntArray | None = None
    ) -> None:
        """Delivery statistics of deliveries (``count`` of them per row)."""
        R, nk, _ = self.delay_hist.shape
        rk = self._rk(rep, kind)
        # per-call sums added to the totals (the same partial sums for a run in any batch)
        wd = delay if count is None else count * delay
        self.delay_sum += np.bincount(rk, weights=wd, minlength=R * nk).reshape(R, nk)
        self._hist.append((rk, delay, const(len(rk), 1) if count is None else count))

    def flush(self) -> None:
        """Add the deliveries recorded since the last flush to the delay histogram (counts:
        their order does not matter)."""
        if not self._hist:
            return
        nb = self.delay_hist.shape[2]
        rk, delay, count = (np.concatenate(c) for c in zip(*self._hist, strict=True))
        self._hist = []
        b = np.log10(np.maximum(delay, DELAY_MIN_S) / DELAY_MIN_S) * DELAY_BINS_PER_DECADE
        b = np.minimum(b.astype(np.int64), nb - 1)
        np.add.at(self.delay_hist.reshape(-1), rk * nb + b, count)

    def on_air(self, rc: IntArray, air: FloatArray, busy: FloatArray) -> None:
        """Airtime ``air`` of frames on (run, channel) ``rc``, weighted by the neighbourhood's
        load fraction ``busy``."""
        m = self.R * self.nc
        self.airtime += np.bincount(rc, weights=air, minlength=m).reshape(self.R, self.nc)
        self.busy_w += np.bincount(rc, weights=busy, minlength=m).reshape(self.R, self.nc)

    def sent(self, rep: IntArray, attempts: FloatArray) -> None:
        if self.R == 1:
            self.frames[0] += len(rep)
            self.attempts[0] += int(attempts.sum())
        else:
            self.frames += np.bincount(rep, minlength=self.R)
            self.attempts += np.bincount(rep, weights=attempts, minlength=self.R).astype(np.int64)

    def routing_sent(self, rep: IntArray, role: IntArray, size: IntArray) -> None:
        np.add.at(self.routing.reshape(-1), role if self.R == 1 else rep * 4 + role, 1)
        np.add.at(self.routing_bytes, rep, size)

    def report(
        self,
        r: int,
        channels: list[int],
        chan_idx: list[int],
        in_flight: int,
        routing: dict[str, int],
    ) -> dict[str, Any]:
        """Run ``r``'s ``stats()``: its counters on its ``channels`` (at ``chan_idx`` in the
        batch's channel list), the messages still inside and the routing's own counts."""
        kinds: dict[str, Any] = {}
        off, dl = self.offered[r], self.delivered[r]  # (flushes the histogram)
        for k in np.flatnonzero(off + dl).tolist():
            name = MsgKind(k).name if k in MsgKind._value2member_map_ else str(k)
            n = int(dl[k])
            kinds[name] = {
                "offered": int(off[k]),
                "delivered": n,
                "lost": {c: int(self.lost[r, k, i]) for i, c in enumerate(CAUSES)},
                "delay_mean_s": float(self.delay_sum[r, k] / n) if n else None,
                "delay_p95_s": _quantile(self.delay_hist[r, k], 0.95) if n else None,
            }
        el = max(self.elapsed, 1e-12)
        air, busy = self.airtime[r], self.busy_w[r]
        return {
            "backend": "channel",
            "kinds": kinds,
            "offered": int(off.sum()),
            "delivered": int(dl.sum()),
            "lost": {c: int(self.lost[r, :, i].sum()) for i, c in enumerate(CAUSES)},
            "in_flight": in_flight,
            "frames_sent": int(self.frames[r]),
            "attempts": int(self.attempts[r]),
            "attempt_failures": {
                "per_error": int(self.attempt_fail[r, 0]),
                "collision": int(self.attempt_fail[r, 1]),
            },
            "channel_busy_fraction": {
                str(c): float(busy[i] / air[i]) if air[i] else 0.0
                for c, i in zip(channels, chan_idx, strict=True)
            },
            "channel_airtime_fraction": {
                str(c): float(air[i] / el) for c, i in zip(channels, chan_idx, strict=True)
            },
            "routing_packets": int(self.routing[r, 1:].sum()),
            "routing_bytes": int(self.routing_bytes[r]),
            "routing": {
                "hello": int(self.routing[r, HELLO]),
                "tc": int(self.routing[r, TC]),
                "tc_relayed": int(self.routing[r, TC_RELAY]),
                "hello_receptions": int(self.hello_rx[r]),
                **routing,
            },
        }


def _quantile(hist: IntArray, p: float) -> float:
    """Upper edge of the delay-histogram bin holding quantile ``p`` (bins of 1/20 decade)."""
    b = int(np.searchsorted(np.cumsum(hist), p * hist.sum()))
    return float(DELAY_MIN_S * 10.0 ** ((b + 1) / DELAY_BINS_PER_DECADE))

"""Random streams: one root seed, one independent generator per subsystem.

Each subsystem draws from ``Generator(PCG64(SeedSequence([seed, stream_id])))`` with a fixed id
per name, so adding a subsystem never shifts another's numbers, and the same scenario and seed
give the same run in any process or worker. The global numpy and ``random`` states are never
used.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

STREAMS = {
    "init": 1,
    "wind": 2,
    "gnss": 3,
    "rss": 4,
    "channel": 5,
    "protocol": 6,
    "ping": 7,
    "host": 8,  # departure jitter of messages (network.send_jitter_s)
    "clock": 9,  # each UAV's control-tick phase (network.tick_spread_s)
    "faults": 10,  # which leader fails and when, GNSS drift directions ([faults])
    "loss": 11,  # link-loss draws and Gilbert-Elliott chains ([[faults.link]])
    "apbeacon": 12,  # shadowing of the AP beacons' RSS samples (sensing.rss.ap_beacons)
    "overhear": 13,  # shadowing of overheard frames' RSS samples (sensing.rss.overhear)
}


def stream(seed: int, name: str, replica: int = 0) -> np.random.Generator:
    """The generator of subsystem ``name`` for ``seed`` (and replica, for batched runs)."""
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence([seed, STREAMS[name], replica]))
    )


class NormalBlocks:
    """Standard normal draws for a batch of runs, ``counts[r]`` values per call from run ``r``'s
    own generator, fetched ``block`` calls at a time.

    The values of call ``k`` are exactly those ``standard_normal(counts[r])`` would give on its
    ``k``-th call (numpy's normal draws split: ``n + m`` values at once are those of ``n`` then
    ``m``), so a run draws the same numbers alone or in a batch, call by call or ahead. Only for a
    generator nothing else draws from after it is handed over: the values drawn ahead at the end
    of a run are never used. One call per run per block instead of one per step: the batched
    loop's per-run Python overhead, amortised (``budget`` bounds the block's size in values).
    """

    def __init__(
        self, rngs: list[np.random.Generator], counts: list[int], budget: int = 1 << 20
    ) -> None:
        self.rngs = list(rngs)
        self.counts = [int(c) for c in counts]
        self.total = sum(self.counts)
        self.block = max(1, min(64, budget // max(self.total, 1)))
        c = np.asarray(self.counts, dtype=np.int64)
        # the block: run after run, each run's calls one after the other (one contiguous
        # draw per run, straight into place); a call's values are gathered from it
        self._start = np.concatenate(([0], np.cumsum(c * self.block)))
        run = np.repeat(np.arange(len(c)), c)
        within = np.arange(self.total) - np.repeat(np.cumsum(c) - c, c)
        self._base = self._start[:-1][run] + within
        self._stride = c[run]
        self._flat = np.empty(int(self._start[-1]))
        self._equal = len(set(self.counts)) == 1 and self.total > 0
        self._k = self.block

    def next(self) -> NDArray[np.float64]:
        """The next call's values, run after run: ``(total,)``."""
        if self._k >= self.block:
            flat, start = self._flat, self._start.tolist()
            for r, g in enumerate(self.rngs):
                if start[r + 1] > start[r]:
                    g.standard_normal(out=flat[start[r] : start[r + 1]])
            self._k = 0
        k = self._k
        self._k += 1
        if self._equal:  # replicas: a strided copy of the block's column k
            c = self.counts[0]
            return self._flat.reshape(len(self.counts), self.block, c)[:, k, :].reshape(-1)
        return self._flat[self._base + k * self._stride]


class DrawAhead:
    """Draws of one kind (``"random"``: uniform on [0, 1); ``"normal"``: standard normal) for a
    batch of runs in varying counts, each run's from its own generator, drawn ahead ``width``
    values at a time.

    :meth:`take` gives each run the values ``random(c)`` (or ``standard_normal(c)``) would give
    at that point of its stream (numpy's draws split: ``n + m`` values at once are those of
    ``n`` then ``m``), so a run draws the same numbers alone or in a batch; a step costs a
    gather, not a generator call per run. Only for a generator that nothing else draws from.
    """

    def __init__(self, rngs: list[np.random.Generator], kind: str, width: int = 256) -> None:
        if kind not in ("random", "normal"):
            raise ValueError(f"kind must be 'random' or 'normal', got {kind!r}")
        self._fill = [g.random if kind == "random" else g.standard_normal for g in rngs]
        R = len(rngs)
        self._buf = np.empty((R, width))
        self._ptr = np.zeros(R, dtype=np.int64)  # the next value of each row
        self._end = np.zeros(R, dtype=np.int64)  # past the row's last drawn value

    def take(self, counts: NDArray[np.int64]) -> NDArray[np.float64]:
        """``counts[r]`` values of each run ``r``, run after run."""
        counts = np.asarray(counts, dtype=np.int64)
        total = int(counts.sum())
        if total == 0:
            return np.zeros(0)
        width = self._buf.shape[1]
        if int(counts.max()) > width:  # a wider buffer: the drawn values stay where they are
            wide = np.empty((len(counts), max(2 * width, int(counts.max()))))
            wide[:, :width] = self._buf
            self._buf, width = wide, wide.shape[1]
        short = np.flatnonzero(self._ptr + counts > self._end)
        for r in short.tolist():
            p, e = int(self._ptr[r]), int(self._end[r])
            row = self._buf[r]
            row[: e - p] = row[p:e]  # the values not taken yet, then new ones
            self._fill[r](out=row[e - p :])
            self._ptr[r], self._end[r] = 0, width
        if len(counts) == 1:  # one run: a slice
            p = int(self._ptr[0])
            self._ptr[0] = p + total
            return self._buf[0, p : p + total].copy()
        run = np.repeat(np.arange(len(counts)), counts)
        within = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        out = self._buf[run, self._ptr[run] + within]
        self._ptr += counts
        return out

"""A batch of independent runs in one ``channel`` backend: layout, random streams, segments.

Run ``r`` owns the UAVs ``off[r] .. off[r + 1]`` of the global arrays. A transmitter interface
(a UAV on a channel) has the key ``(r * n_chan + chan) * n_max + local``: keys sort by run, then
channel, then UAV, so for one run the key is the ``chan * n + node`` of a run alone, and every
sort by key keeps each run's rows in the order they have alone.

Every random draw comes from the run's own streams, consumed in the same order as the run alone
would: :meth:`Streams.attempt` takes per-run counts of rows sorted by run and gives each run
the next values of each kind's stream (the draws of one attempt).
Sums and running maxima whose rounding depends on the
rows before (``cumsum``, the offset trick of a segmented maximum) are done per run
(:func:`per_run_cumsum`, :func:`per_run_max_accumulate`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc.batch import BatchLayout
from simfc.network.base import FloatArray, IntArray
from simfc.rng import DrawAhead


@dataclass(frozen=True)
class Layout:
    """Where each run of a batch sits in the global UAV and interface arrays.

    Attributes:
        off: ``(R + 1,)`` first UAV of each run (and the total).
        rep: ``(n,)`` run of each UAV.
        loc: ``(n,)`` index of each UAV within its run.
        n_max: the largest run's UAV count.
        n_chan: channels of the batch (the union of the runs' channel lists).
        R: the number of runs.
    """

    off: IntArray
    rep: IntArray
    loc: IntArray
    n_max: int
    n_chan: int
    R: int

    @classmethod
    def build(cls, sizes: Sequence[int], n_chan: int) -> Layout:
        layout = BatchLayout.of_sizes(sizes)
        return cls(
            off=layout.offsets,
            rep=layout.run,
            loc=layout.local,
            n_max=max(sizes),
            n_chan=n_chan,
            R=len(sizes),
        )

    @property
    def n(self) -> int:
        return int(self.off[-1])

    @property
    def n_keys(self) -> int:
        return self.R * self.n_chan * self.n_max

    def key(self, chan: IntArray, node: IntArray) -> IntArray:
        """Interface key of UAV ``node`` on channel ``chan``."""
        if self.R == 1:
            return chan * self.n_max + node
        return (self.rep[node] * self.n_chan + chan) * self.n_max + self.loc[node]

    def key_node(self, key: IntArray) -> IntArray:
        if self.R == 1:
            return key % self.n_max
        return self.off[key // (self.n_chan * self.n_max)] + key % self.n_max

    def key_chan(self, key: IntArray) -> IntArray:
        return (key // self.n_max) % self.n_chan

    def key_rep(self, key: IntArray) -> IntArray:
        return key // (self.n_chan * self.n_max)

    def counts(self, rep: IntArray, idx: IntArray | None = None) -> list[int]:
        """Rows per run (``rep`` the run of each row; of the rows ``idx`` of it if given)."""
        if self.R == 1:
            return [len(rep) if idx is None else len(idx)]
        if idx is not None:
            rep = rep[idx]
        return np.bincount(rep, minlength=self.R).tolist()


# the channel's draws, one stream of each kind per run (children of the run's channel generator)
KINDS = ("backoff", "slot", "shadow", "overlap", "error")


class Streams:
    """The runs' random draws, each kind from its own stream per run, drawn ahead.

    Each run's channel generator spawns one child per kind of :data:`KINDS` (numpy's
    ``Generator.spawn``, which does not draw from the parent), and each kind is drawn ahead
    (:class:`simfc.rng.DrawAhead`): a run consumes every stream in the same order alone or in a
    batch, so it draws the same numbers either way, and an attempt costs a gather per kind,
    not a generator call per run and kind. Backoffs are ``floor(u * high)`` of uniform draws.
    """

    def __init__(self, rngs: Sequence[np.random.Generator]):
        kids = [g.spawn(len(KINDS)) for g in rngs]
        self._ahead = {
            kind: DrawAhead([k[i] for k in kids], "normal" if kind == "shadow" else "random")
            for i, kind in enumerate(KINDS)
        }

    def attempt(
        self, frames: list[int], receptions: list[int], hidden: list[int], high: int
    ) -> list[NDArray[Any]]:
        """The draws of one attempt of frames, rows sorted by run: backoffs (``U{0..high-1}``)
        and same-slot draws per frame, shadowing per reception, overlap draws per hidden
        candidate, error draws per reception."""
        a = self._ahead
        f = np.asarray(frames, dtype=np.int64)
        rx = np.asarray(receptions, dtype=np.int64)
        backoff = (a["backoff"].take(f) * high).astype(np.int64)
        return [
            backoff,
            a["slot"].take(f),
            a["shadow"].take(rx),
            a["overlap"].take(np.asarray(hidden, dtype=np.int64)),
            a["error"].take(rx),
        ]


@dataclass(frozen=True)
class Segments:
    """Rows sorted by run, cut into one segment per run present: for per-run scans."""

    start: IntArray  # first row of each segment
    seg: IntArray  # segment of each row
    pos: IntArray  # position of each row within its segment
    width: int

    @classmethod
    def of(cls, rep: IntArray) -> Segments | None:
        """None when all rows are of one run (a plain scan is the per-run scan)."""
        if len(rep) < 2 or rep[0] == rep[-1]:
            return None
        first = np.concatenate(([True], rep[1:] != rep[:-1]))
        start = first.nonzero()[0]
        seg = np.cumsum(first) - 1
        pos = np.arange(len(rep)) - start[seg]
        return cls(start=start, seg=seg, pos=pos, width=int(pos.max()) + 1)

    def grid(self, x: FloatArray, fill: float) -> FloatArray:
        out = np.full((len(self.start), self.width), fill)
        out[self.seg, self.pos] = x
        return out


def per_run_cumsum(x: FloatArray, s: Segments | None) -> FloatArray:
    """``cumsum`` restarted at every run (each run's sums as if alone)."""
    if s is None:
        return x.cumsum()
    out: FloatArray = s.grid(x, 0.0).cumsum(axis=1)[s.seg, s.pos]
    return out


def per_run_max_accumulate(x: FloatArray, s: Segments | None) -> FloatArray:
    """``maximum.accumulate`` restarted at every run."""
    if s is None:
        return np.maximum.accumulate(x)
    out: FloatArray = np.maximum.accumulate(s.grid(x, -np.inf), axis=1)[s.seg, s.pos]
    return out

"""A batch of independent runs in one ``channel`` backend: layout, random streams, segments.

Run ``r`` owns the UAVs ``off[r] .. off[r + 1]`` of the global arrays. A transmitter interface
(a UAV on a channel) has the key ``(r * n_chan + chan) * n_max + local``: keys sort by run, then
channel, then UAV, so for one run the key is the ``chan * n + node`` of a run alone, and every
sort by key keeps each run's rows in the order they have alone.

Every random draw comes from the run's own generator, with the same calls (method, count) in the
same order as the run alone would make: :meth:`Streams.draw` takes per-run counts of rows sorted
by run and makes each run's calls in turn (:meth:`Streams.attempt`: the draws of one attempt).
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
from simfc.network.routing import expand

Draw = tuple[str, list[int], int]  # ("integers" | "random" | "normal", count per run, high)
_EMPTY: dict[str, NDArray[np.generic]] = {
    "integers": np.zeros(0, dtype=np.int64),
    "random": np.zeros(0),
    "normal": np.zeros(0),
}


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


class Streams:
    """The runs' random generators, drawn from per run in the order of a run alone."""

    def __init__(self, rngs: Sequence[np.random.Generator]):
        self.rngs = list(rngs)
        self._calls = [(g.integers, g.random, g.standard_normal) for g in self.rngs]

    def attempt(
        self, frames: list[int], receptions: list[int], hidden: list[int], high: int
    ) -> list[NDArray[Any]]:
        """The draws of one attempt of frames, per run: backoffs (``U{0..high-1}``) and
        same-slot draws per frame, shadowing per reception, overlap draws per hidden
        candidate, error draws per reception."""
        if len(self.rngs) > 1:
            return self.draw(
                ("integers", frames, high),
                ("random", frames, 0),
                ("normal", receptions, 0),
                ("random", hidden, 0),
                ("random", receptions, 0),
            )
        integers, random, normal = self._calls[0]
        nf, m, nh = frames[0], receptions[0], hidden[0]
        backoff = integers(0, high, nf) if nf else _EMPTY["integers"]
        slot = random(nf) if nf else _EMPTY["random"]
        shadow = normal(m) if m else _EMPTY["normal"]
        u = random(nh + m) if nh + m else _EMPTY["random"]  # overlap then error draws
        return [backoff, slot, shadow, u[:nh], u[nh:]]

    def draw(self, *plan: Draw) -> list[NDArray[Any]]:
        """Draws for rows sorted by run: for each ``(what, counts, high)`` of ``plan``, the
        values of every run in turn. Each run draws, in ``plan`` order, the values it draws
        alone (nothing for a count of 0, which draws nothing alone either).

        Consecutive entries of one kind are one call per run: numpy's draws split (``n + m``
        values at once are those of ``n`` then ``m``; integers keep their unused half-word in
        the generator), so the values are those of the separate calls.
        """
        groups: list[tuple[str, int, list[int]]] = []
        for k, (what, _, high) in enumerate(plan):
            if groups and groups[-1][0] == what and groups[-1][1] == high:
                groups[-1][2].append(k)
            else:
                groups.append((what, high, [k]))
        out: list[NDArray[Any]] = [_EMPTY[what] for what, _, _ in plan]
        R = len(self.rngs)
        if R == 1:
            totals = [[sum(plan[k][1][0] for k in ks)] for _, _, ks in groups]
        else:
            totals = [
                (np.sum([plan[k][1] for k in ks], axis=0) if len(ks) > 1 else plan[ks[0]][1])
                for _, _, ks in groups
            ]
            totals = [t.tolist() if isinstance(t, np.ndarray) else t for t in totals]
        # runs are independent: group after group, each run with values in turn (a run's own
        # calls stay in plan order); only the runs with values are visited
        got: list[list[NDArray[Any]]] = []
        calls = self._calls
        for gi, (what, high, _) in enumerate(groups):
            tot_g = totals[gi]
            if R > 1:
                arr = np.asarray(tot_g)
                nz = np.flatnonzero(arr)
                todo = list(zip(nz.tolist(), arr[nz].tolist(), strict=True))
            else:
                todo = [(0, tot_g[0])]
            if what == "random":
                got.append([calls[r][1](n) for r, n in todo if n])
            elif what == "normal":
                got.append([calls[r][2](n) for r, n in todo if n])
            else:  # a scalar draw costs a third of a vector one; n of them are its n values
                flat: list[Any] = []
                for r, n in todo:
                    integers = calls[r][0]
                    if n == 1:
                        flat.append(integers(0, high))
                    elif n <= 3:
                        flat.extend([integers(0, high) for _ in range(n)])
                    elif n:
                        flat.extend(integers(0, high, n).tolist())
                got.append([np.array(flat, dtype=np.int64)] if flat else [])
        for gi, (_, _, ks) in enumerate(groups):
            if not got[gi]:
                continue
            vals = got[gi][0] if len(got[gi]) == 1 else np.concatenate(got[gi])
            if len(ks) == 1:
                out[ks[0]] = vals
                continue
            # each run's block holds its values of ks[0], then ks[1], ...
            tot = np.asarray(totals[gi], dtype=np.int64)
            start = tot.cumsum() - tot
            for k in ks:
                c = np.asarray(plan[k][1], dtype=np.int64)
                if np.count_nonzero(c):
                    out[k] = (
                        vals[expand(start, c)[1]] if R > 1 else vals[start[0] : start[0] + c[0]]
                    )
                start = start + c
        return out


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

"""The batch layout: where each run of a batch sits in the global arrays.

Many independent runs share one vectorised state (a *batch*; one run is a batch of one). Run
``r`` owns the UAVs ``offsets[r] <= i < offsets[r + 1]``; ``run[i]`` is the run of UAV ``i``
(called the run index everywhere); the runs' hierarchies become one hierarchy of disjoint
trees with global indices. Message tables are cut per run (:func:`split_transmissions`, with
run-local indices) and joined back (:func:`join_deliveries`, global indices). Every module that
lays out a batch uses this one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simfc.network.base import Deliveries, Transmissions
from simfc.swarm import Hierarchy

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class BatchLayout:
    """Offsets and run index of a batch of runs.

    Attributes:
        sizes: ``(R,)`` UAVs of each run.
        offsets: ``(R + 1,)`` first global UAV index of each run, and the total.
        run: ``(n,)`` the run of each UAV.
        local: ``(n,)`` each UAV's index within its run.
    """

    sizes: IntArray
    offsets: IntArray
    run: IntArray
    local: IntArray

    @classmethod
    def of_sizes(cls, sizes: Sequence[int]) -> BatchLayout:
        counts = np.asarray(sizes, dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        run = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
        return cls(
            sizes=counts,
            offsets=offsets,
            run=run,
            local=np.arange(int(offsets[-1]), dtype=np.int64) - offsets[run],
        )

    @classmethod
    def of(cls, hierarchies: Sequence[Hierarchy]) -> BatchLayout:
        return cls.of_sizes([h.n for h in hierarchies])

    @property
    def R(self) -> int:
        """The number of runs."""
        return len(self.sizes)

    @property
    def n(self) -> int:
        """UAVs in the batch."""
        return int(self.offsets[-1])

    def rows(self, r: int) -> slice:
        """Run ``r``'s rows of a global UAV array."""
        return slice(int(self.offsets[r]), int(self.offsets[r + 1]))

    def per_run(self, values: Sequence[float]) -> NDArray[np.float64]:
        """One value per run spread to one per UAV."""
        return np.repeat(np.asarray(values, dtype=np.float64), self.sizes)

    def count(self, uav: IntArray) -> IntArray:
        """How many of ``uav`` (global indices) belong to each run, ``(R,)``."""
        return np.bincount(self.run[uav], minlength=self.R).astype(np.int64)


def combined_hierarchy(hs: Sequence[Hierarchy]) -> tuple[Hierarchy, IntArray]:
    """One hierarchy of disjoint trees (global indices) and the UAV offset of each run."""
    off = BatchLayout.of(hs).offsets
    if len(hs) == 1:
        return hs[0], off
    parent = np.concatenate(
        [np.where(h.parent >= 0, h.parent + o, -1) for h, o in zip(hs, off, strict=False)]
    )
    layer = np.concatenate([h.layer for h in hs])
    ids = tuple(i for h in hs for i in h.ids)
    return Hierarchy(ids=ids, parent=parent, layer=layer, root=int(hs[0].root)), off


def split_transmissions(tx: Transmissions, layout: BatchLayout) -> list[Transmissions]:
    """The period's transmissions cut per run, with run-local UAV indices."""
    off = layout.offsets
    row_run = layout.run[tx.src]
    rx_run = row_run[tx.rx_msg]
    out = []
    for r in range(layout.R):
        rows = np.flatnonzero(row_run == r)
        new_index = np.full(tx.m, -1, dtype=np.int64)
        new_index[rows] = np.arange(len(rows))
        rx = rx_run == r
        out.append(
            Transmissions(
                msg_id=tx.msg_id[rows],
                src=tx.src[rows] - off[r],
                kind=tx.kind[rows],
                size_bytes=tx.size_bytes[rows],
                t_sent=tx.t_sent[rows],
                broadcast=tx.broadcast[rows],
                rx_msg=new_index[tx.rx_msg[rx]],
                rx_dst=tx.rx_dst[rx] - off[r],
            )
        )
    return out


def join_deliveries(parts: Sequence[Deliveries], layout: BatchLayout) -> Deliveries:
    """Each run's deliveries (run-local indices) as one table with global indices."""
    off = layout.offsets
    return Deliveries(
        msg_id=np.concatenate([d.msg_id for d in parts]),
        dst=np.concatenate([d.dst + off[r] for r, d in enumerate(parts)]),
        t_arrive=np.concatenate([d.t_arrive for d in parts]),
        hop_src=np.concatenate([d.hop_src + off[r] for r, d in enumerate(parts)]),
        rss_dbm=np.concatenate([d.rss_dbm for d in parts]),
    )

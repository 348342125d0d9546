"""Neighbour pairs from a spatial index, rebuilt only when needed (a Verlet list).

Threat sets (eq. (3)) and the collision monitor need the pairs of UAVs closer than a few metres.
A k-d tree (scipy's ``cKDTree``) finds the pairs within ``cutoff + skin`` in O(N log N); the list
stays exact for every pair closer than ``cutoff`` until some UAV has moved more than ``skin / 2``
*relative to a common reference point* since the build (distances do not depend on the frame).
The reference is the root, with which the whole flock moves, so in a cruise the list is rebuilt
rarely even though every UAV moves metres per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from simfc.vec import compress_rows, dot_rows, norm_rows, take_rows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class NeighborList:
    """Candidate pairs ``(i, j)`` with ``i < j`` within ``cutoff + skin`` at the last build.

    Attributes:
        i, j: ``(p,)`` indices of the candidate pairs.
        rel0: positions relative to the reference at the build ``(n, 3)``.
        cutoff: distance below which every pair is guaranteed to be listed (m).
        skin: the margin (m). builds: how many times the list was built.
    """

    i: IntArray
    j: IntArray
    rel0: FloatArray
    cutoff: float
    skin: float
    builds: int = 1
    group: IntArray | None = None

    @classmethod
    def build(
        cls,
        pos: FloatArray,
        ref: FloatArray,
        cutoff: float,
        skin: float,
        builds: int = 1,
        group: IntArray | None = None,
    ) -> NeighborList:
        """Pairs within ``cutoff + skin``; with ``group``, only pairs of one group (one run of a
        batch, sharing the space with the others but not interacting)."""
        reach = cutoff + skin
        where = pos
        if group is not None and len(pos) and int(group[-1]) != int(group[0]):
            # the groups of a batch overlap in space (replicas start alike): laid side by side
            # for the search, with a gap wider than the reach, no pair of two groups is found
            lo, hi = pos[:, 0].min(), pos[:, 0].max()
            where = pos.copy()
            where[:, 0] += group * (hi - lo + 2.0 * reach + 1.0)
        tree = cKDTree(where, leafsize=16, balanced_tree=False, compact_nodes=False)
        pairs = tree.query_pairs(reach, output_type="ndarray").astype(np.int64)
        if group is not None and len(pairs):
            pairs = pairs[group[pairs[:, 0]] == group[pairs[:, 1]]]
        if len(pairs) > 1:
            pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]  # tree order is not ours
        return cls(
            i=pairs[:, 0].copy(),
            j=pairs[:, 1].copy(),
            rel0=pos - ref,
            cutoff=cutoff,
            skin=skin,
            builds=builds,
            group=group,
        )

    def update(self, pos: FloatArray, ref: FloatArray) -> NeighborList:
        """This list if it is still exact for ``cutoff``, else a new one."""
        moved = pos - ref - self.rel0
        if float(np.max(dot_rows(moved, moved))) <= (0.5 * self.skin) ** 2:
            return self
        return NeighborList.build(pos, ref, self.cutoff, self.skin, self.builds + 1, self.group)


def pair_offsets(pos: FloatArray, i: IntArray, j: IntArray) -> tuple[FloatArray, FloatArray]:
    """Offsets ``q_i - q_j`` ``(p, 3)`` and distances ``(p,)`` of the pairs ``(i, j)``."""
    off = take_rows(pos, i) - take_rows(pos, j)
    return off, norm_rows(off)


def directed(
    i: IntArray, j: IntArray, off: FloatArray, keep: NDArray[np.bool_]
) -> tuple[IntArray, IntArray, FloatArray]:
    """The kept undirected pairs in both directions: ``(i, j, q_i - q_j)`` then ``(j, i, ...)``."""
    a, b, o = i[keep], j[keep], compress_rows(keep, off)
    return np.concatenate([a, b]), np.concatenate([b, a]), np.concatenate([o, -o])


def nearest_distance(pos: FloatArray) -> float:
    """Smallest distance between any two of the points (inf for fewer than two)."""
    if len(pos) < 2:
        return float("inf")
    d, _ = cKDTree(pos).query(pos, k=2)
    return float(d[:, 1].min())

"""Row-wise vector helpers with a fixed order of operations.

``np.einsum`` and ``np.linalg.norm`` may sum the three components in an order that depends on
the array's length and alignment (SIMD paths), so the same row can round differently inside a
batch of runs than alone. These helpers compute every row as ``x*x + y*y + z*z`` in that order,
so a run's numbers are bit-for-bit the same in any batch.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def dot_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise dot products of two ``(n, k)`` arrays, ``(n,)``."""
    out = a[:, 0] * b[:, 0]
    for c in range(1, a.shape[1]):
        out = out + a[:, c] * b[:, c]
    return out


def norm_rows(a: FloatArray) -> FloatArray:
    """Row-wise Euclidean norms of an ``(n, k)`` array, ``(n,)``."""
    return np.sqrt(dot_rows(a, a))


def unique_ints(a: NDArray[np.int64]) -> NDArray[np.int64]:
    """The sorted distinct values of an integer array: ``np.unique(a)``, by sort and mask.

    numpy 2's ``np.unique`` of an integer array without ``return_*`` goes through a hash table
    and then sorts: 5-20x slower than a sort (0.7 ms against 0.04 ms for 12,000 values here);
    the simulator calls it on every step."""
    s: NDArray[np.int64] = np.sort(np.ravel(a))
    if len(s) < 2:
        return s
    keep = np.empty(len(s), dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]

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

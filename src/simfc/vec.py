"""Row-wise vector helpers with a fixed order of operations.

``np.einsum`` and ``np.linalg.norm`` may sum the three components in an order that depends on
the array's length and alignment (SIMD paths), so the same row can round differently inside a
batch of runs than alone. These helpers compute every row as ``x*x + y*y + z*z`` in that order,
so a run's numbers are bit-for-bit the same in any batch.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def dot_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise dot products of two ``(n, k)`` arrays, ``(n,)``: the products of the whole
    arrays at once (contiguous, faster than column by column), then their columns summed
    left to right, the same operations in the same order."""
    if a.ndim != 2 or a.shape != b.shape or a.shape[1] < 2:
        out = a[:, 0] * b[:, 0]
        for c in range(1, a.shape[1]):
            out = out + a[:, c] * b[:, c]
        return out
    p = a * b
    out = p[:, 0] + p[:, 1]
    for c in range(2, p.shape[1]):
        out += p[:, c]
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


def argsort_ids(a: NDArray[np.int64]) -> NDArray[np.intp]:
    """``np.argsort(a, kind="stable")`` of integers: numpy sorts 16-bit integers stably by
    radix, in linear time, so keys in ``[0, 2**16)`` (UAV indices of a swarm below 65,536,
    run and channel groups) go in as 16-bit ones instead of 64-bit ones by merge sort (7x
    faster at 46,000 keys). The permutation is the same: a stable sort's is unique."""
    if len(a) and int(a.min()) >= 0 and int(a.max()) < 1 << 16:
        return np.argsort(a.astype(np.uint16), kind="stable")
    return np.argsort(a, kind="stable")


def lexsort_ids_time(t: NDArray[np.float64], keys: NDArray[np.int64]) -> NDArray[np.intp]:
    """``np.lexsort((t, keys))`` for integer ``keys``: by key, then time.
    The keys' stable order (:func:`argsort_ids`) is that order but within the runs of equal
    keys, which are then put in time order alone (a stable sort's permutation is unique, so
    it is the same). The samples of one step mostly have distinct keys; where many share
    one, a stable sort by time then one by key (what ``np.lexsort`` does, the keys by
    radix where they fit 16 bits)."""
    o = argsort_ids(keys)
    if len(o) < 2:
        return o
    k, ts = keys[o], t[o]
    dup = np.flatnonzero(k[1:] == k[:-1])
    if not len(dup):
        return o
    if not bool(np.any(ts[dup + 1] < ts[dup])) and not bool(np.any(np.isnan(ts))):
        return o
    if 8 * len(dup) > len(o):
        by_t = np.argsort(t, kind="stable")
        return by_t[argsort_ids(keys[by_t])]
    tied = np.zeros(len(o), dtype=bool)
    tied[dup] = True
    tied[dup + 1] = True
    sub = np.flatnonzero(tied)
    o[sub] = o[sub][np.lexsort((ts[sub], k[sub]))]
    return o


def lexsort_seq_time(
    seq: NDArray[np.int64], t: NDArray[np.float64], keys: NDArray[np.int64]
) -> NDArray[np.intp]:
    """``np.lexsort((seq, t, keys))``: by key, then time, then ``seq``. Where ``seq`` rises
    along the rows (frame numbers in the order the frames were made), its order is the rows'
    own, which a stable sort keeps: :func:`lexsort_ids_time`, the same permutation."""
    if len(seq) < 2 or bool(np.all(seq[1:] > seq[:-1])):
        return lexsort_ids_time(t, keys)
    return np.lexsort((seq, t, keys))


def is_member(q: NDArray[np.int64], pool: NDArray[np.int64]) -> NDArray[np.bool_]:
    """``np.isin(q, pool)`` for integer arrays, by a binary search of the sorted pool: for
    queries that come nearly sorted (pair keys in table order) it touches the pool in order,
    where ``np.isin`` sorts queries and pool together."""
    if len(pool) == 0 or len(q) == 0:
        return np.zeros(len(q), dtype=bool)
    s = np.sort(pool)
    at = np.minimum(np.searchsorted(s, q), len(s) - 1)
    out: NDArray[np.bool_] = s[at] == q
    return out


def take_rows(a: NDArray[Any], idx: NDArray[np.integer[Any]]) -> NDArray[Any]:
    """``a[idx]`` for an integer index array: the rows of ``a`` at ``idx``. ``np.take`` along
    the first axis copies whole rows, where fancy indexing of an ``(n, 3)`` array goes
    element by element (4x slower at 40,000 rows); the values are the same."""
    return np.take(a, idx, axis=0)


def compress_rows(mask: NDArray[np.bool_], a: NDArray[Any]) -> NDArray[Any]:
    """``a[mask]`` for a boolean mask of ``a``'s rows, by ``np.compress`` (as
    :func:`take_rows`: whole rows at a time, 4x faster than a boolean index of an
    ``(n, 3)`` array)."""
    return np.compress(mask, a, axis=0)


def put_rows(a: NDArray[Any], idx: NDArray[np.integer[Any]], values: NDArray[Any]) -> None:
    """``a[idx] = values`` for the rows of a C-contiguous ``(n, k)`` array: each row goes in
    as one item (a view of ``k`` values as one), 3x faster than an element-wise fancy
    assignment of an ``(n, 3)`` array; the values are the same."""
    if (
        a.ndim == 2
        and a.flags.c_contiguous
        and values.dtype == a.dtype
        and values.shape == (len(idx), a.shape[1])
        and a.shape[1] > 0
    ):
        row = np.dtype((np.void, a.dtype.itemsize * a.shape[1]))
        a.view(row).reshape(-1)[idx] = np.ascontiguousarray(values).view(row).reshape(-1)
    else:
        a[idx] = values

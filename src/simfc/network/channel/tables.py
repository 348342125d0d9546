"""The row tables of the ``channel`` backend: frames to send, broadcast receptions, unicast
packets in flight (jobs), deliveries computed but not yet due; and the loss causes.

Every table is a frozen dataclass of equally long arrays, one row each, with global UAV indices
(a batch of runs side by side). Rows of one run keep the order they would have alone.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from simfc.network.base import FloatArray, IntArray

BoolArray = NDArray[np.bool_]

CAUSES = ("per_error", "collision", "queue_drop", "no_route", "retry_exhausted")
PER_ERROR, COLLISION, QUEUE_DROP, NO_ROUTE, RETRY_EXHAUSTED = range(len(CAUSES))
DATA, HELLO, TC, TC_RELAY = 0, 1, 2, 3  # frame roles

T = TypeVar("T")
_NAMES: dict[type, tuple[str, ...]] = {}


def _names(cls: type) -> tuple[str, ...]:
    names = _NAMES.get(cls)
    if names is None:
        names = _NAMES[cls] = tuple(f.name for f in fields(cls))
    return names


def take(obj: T, idx: IntArray | BoolArray) -> T:
    """The rows ``idx`` of a table."""
    return type(obj)(*[getattr(obj, f)[idx] for f in _names(type(obj))])


def pad_columns(x: NDArray[Any], width: int) -> NDArray[Any]:
    """A 2-D array widened to ``width`` columns with -1 (``np.pad``, cheaper)."""
    if x.shape[1] == width:
        return x
    out = np.full((x.shape[0], width), -1, dtype=x.dtype)
    out[:, : x.shape[1]] = x
    return out


def cat(parts: list[Any]) -> Any:
    """The rows of the (non-empty) tables as one, 2-D fields padded with -1; None if none."""
    parts = [p for p in parts if p is not None and len(p)]
    if len(parts) < 2:
        return parts[0] if parts else None
    out = []
    for f in _names(type(parts[0])):
        arrs = [getattr(p, f) for p in parts]
        if arrs[0].ndim == 2:
            w = max(a.shape[1] for a in arrs)
            arrs = [pad_columns(a, w) for a in arrs]
        out.append(np.concatenate(arrs))
    return type(parts[0])(*out)


def ints(n: int = 0) -> IntArray:
    return np.zeros(n, dtype=np.int64)


def any_(mask: BoolArray) -> bool:
    """``mask.any()``, cheaper for small arrays."""
    return bool(np.count_nonzero(mask))


def all_(mask: BoolArray) -> bool:
    """``mask.all()``, cheaper for small arrays."""
    return bool(np.count_nonzero(mask) == mask.size)


def is_sorted(x: IntArray) -> bool:
    return bool(len(x) < 2 or all_(x[1:] >= x[:-1]))


_TRUE = np.ones(1, dtype=bool)
EMPTY = np.zeros(0, dtype=np.int64)
EMPTY.flags.writeable = False
_CONST: dict[tuple[Any, type], NDArray[Any]] = {}


def const(m: int, value: Any, dtype: type = np.int64) -> NDArray[Any]:
    """``np.full(m, value)``, as a read-only view of a cached array (for table columns, which
    are never written in place)."""
    arr = _CONST.get((value, dtype))
    if arr is None or len(arr) < m:
        arr = np.full(max(m, 2 * len(arr) if arr is not None else 1024), value, dtype=dtype)
        arr.flags.writeable = False
        _CONST[(value, dtype)] = arr
    return arr[:m]


def first_of_runs(x: IntArray) -> BoolArray:
    """True where a run of equal values starts (``x[0]``, and where ``x`` changes)."""
    return np.concatenate((_TRUE, x[1:] != x[:-1]))


def last_of_runs(x: IntArray) -> BoolArray:
    """True where a run of equal values ends."""
    return np.concatenate((x[1:] != x[:-1], _TRUE))


def where_(mask: BoolArray) -> IntArray:
    """The indices where ``mask`` holds (``np.flatnonzero`` without its wrappers)."""
    out: IntArray = mask.nonzero()[0]
    return out


@dataclass(frozen=True)
class Frames:
    """Frames to send, one row each."""

    src: IntArray  # sending UAV
    chan: IntArray  # index into the backend's channel list
    key: IntArray  # its interface (UAV and channel; see ``replicas.Layout.key``)
    band: IntArray
    size: IntArray  # UDP payload (bytes)
    air: FloatArray  # airtime of one attempt (s)
    unicast: BoolArray
    ready: FloatArray  # when it joined its interface's queue (s)
    kind: IntArray
    role: IntArray  # DATA, HELLO, TC, TC_RELAY
    job: IntArray  # row of its packet in the job table (a unicast hop), else -1
    bid: IntArray  # id of its receptions (a broadcast), else -1
    seq: IntArray  # creation order (FIFO tie-break)
    msg_id: IntArray  # the message it carries (-1: routing)
    t_sent: FloatArray  # when the message was sent

    def __len__(self) -> int:
        return len(self.src)


@dataclass(frozen=True)
class Receptions:
    """Receivers of broadcast frames (data and HELLO), sorted by ``bid``."""

    bid: IntArray
    dst: IntArray

    def __len__(self) -> int:
        return len(self.bid)


@dataclass(frozen=True)
class Jobs:
    """Unicast packets in the network: route, next hop and when that hop is ready."""

    msg_id: IntArray
    dst: IntArray
    kind: IntArray
    size: IntArray
    t_sent: FloatArray
    route: IntArray  # (j, W) UAV indices, -1 padded
    hop_chan: IntArray  # (j, W - 1) channel of hop k (route[k] -> route[k + 1]), -1 padded
    hop_band: IntArray  # (j, W - 1) its band
    hop_key: IntArray  # (j, W - 1) its sender's interface
    hop_air: FloatArray  # (j, W - 1) its frame's airtime (s)
    nhops: IntArray
    hop: IntArray  # next hop: route[hop] -> route[hop + 1]
    ready: FloatArray

    def __len__(self) -> int:
        return len(self.msg_id)


@dataclass(frozen=True)
class Pending:
    """Deliveries arriving after the period in which they were computed."""

    msg_id: IntArray
    dst: IntArray
    t_arrive: FloatArray
    hop_src: IntArray
    rss_dbm: FloatArray
    kind: IntArray
    t_sent: FloatArray

    def __len__(self) -> int:
        return len(self.msg_id)

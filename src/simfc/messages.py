"""Messages: what the protocol hands to the network each control period, and their contents.

The protocol decides *who* sends (:mod:`simfc.protocol`); this module builds the period's
:class:`~simfc.network.Transmissions` and keeps each message's contents (the sender's position
as it knows it, its velocity, omega and the send time) in a :class:`MessageStore`, so a
delivery, however late, is looked up by ``msg_id``. Every transmission row has its own
``msg_id``; a *logical* message (what ACM counts) may take several rows, e.g. the root's status
goes out on its backbone radio and on its AP.

Receivers: a status goes to the sender's followers; a beacon or a full-state broadcast to the
neighbours that share the sender's channel (evaluated only for UAVs within the neighbour list's
radius: frames from farther away carry nothing a controller uses; the transmission still loads
the channel); a location message to each node of the sender's threat set, unicast.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from simfc.network.base import MsgKind, Transmissions
from simfc.network.topology import RadioTopology
from simfc.vec import unique_ints

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass
class MessageStore:
    """Contents of every message sent in the last ``horizon_s`` seconds (run-loop state)."""

    horizon_s: float = 30.0
    next_id: int = 0
    _first: list[int] = field(default_factory=list)
    _t: list[float] = field(default_factory=list)
    _cols: list[dict[str, NDArray[np.generic]]] = field(default_factory=list)
    _plan: tuple[IntArray, list[tuple[int, IntArray]], NDArray[np.intp] | None] | None = field(
        default=None, repr=False, compare=False
    )

    def add(self, t: float, **cols: NDArray[np.generic]) -> IntArray:
        """Store ``m`` messages sent at ``t`` (columns of equal length); returns their ids."""
        m = len(next(iter(cols.values())))
        ids = np.arange(self.next_id, self.next_id + m, dtype=np.int64)
        self._plan = None  # the chunks move
        if m:
            self._first.append(self.next_id)
            self._t.append(t)
            self._cols.append(cols)
            self.next_id += m
        while self._t and self._t[0] < t - self.horizon_s:
            self._first.pop(0)
            self._t.pop(0)
            self._cols.pop(0)
        return ids

    def lookup(self, ids: IntArray, name: str) -> NDArray[np.generic]:
        """Column ``name`` of messages ``ids`` (all must still be stored)."""
        if not self._cols:
            raise KeyError("no messages stored")
        sample = self._cols[0][name]
        chunks, back = self._chunks_of(ids)
        parts = [
            np.take(self._cols[c][name], local, axis=0).astype(sample.dtype, copy=False)
            for c, local in chunks
        ]
        if not parts:
            return np.empty((0, *sample.shape[1:]), dtype=sample.dtype)
        if back is None:
            return parts[0]
        return np.take(np.concatenate(parts), back, axis=0)

    def _chunks_of(
        self, ids: IntArray
    ) -> tuple[list[tuple[int, IntArray]], NDArray[np.intp] | None]:
        """Where messages ``ids`` are stored: per chunk (one :meth:`add` each) its index and
        the rows in it, the ids grouped by chunk in id order; and the permutation that puts
        the grouped rows back in the order of ``ids`` (None: one chunk, already so). Kept for
        the last ``ids`` array until the next :meth:`add`: a period's deliveries look up
        several columns of the same messages."""
        if self._plan is not None and self._plan[0] is ids:
            return self._plan[1], self._plan[2]
        starts = np.asarray(self._first)
        chunk = np.searchsorted(starts, ids, side="right") - 1
        if np.any(chunk < 0):
            raise KeyError("message id older than the store's horizon")
        found = unique_ints(chunk).tolist()
        back: NDArray[np.intp] | None = None
        if len(found) == 1:
            c = found[0]
            chunks = [(c, ids - starts[c])]
        else:
            order = np.argsort(chunk, kind="stable")
            grouped, cs = ids[order], chunk[order]
            cut = np.searchsorted(cs, [*found, len(starts)])
            chunks = [(c, grouped[cut[q] : cut[q + 1]] - starts[c]) for q, c in enumerate(found)]
            back = np.empty(len(ids), dtype=np.intp)
            back[order] = np.arange(len(ids))
        self._plan = (ids, chunks, back)
        return chunks, back


def group_by_channel(
    topo: RadioTopology, sender: IntArray, receiver: IntArray
) -> tuple[IntArray, IntArray, IntArray]:
    """Split sender->receiver pairs into link-layer transmissions, one per (sender, channel).

    Returns ``(tx_src, rx_row, rx_dst)``: the sending UAV of each transmission, and for each
    reception the transmission row it belongs to and its receiver.
    """
    if len(sender) == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, z
    chan = topo.link_channel(sender, receiver)
    key = sender * 100_000 + chan
    if bool(np.all(key[1:] >= key[:-1])):  # in order already: np.unique without a sort
        first = np.r_[True, key[1:] != key[:-1]]
        uniq, rx_row = key[first], np.cumsum(first) - 1
    else:
        uniq, rx_row = np.unique(key, return_inverse=True)
    return (uniq // 100_000).astype(np.int64), rx_row.astype(np.int64), receiver


def broadcasts(
    topo: RadioTopology,
    store: MessageStore,
    t: float,
    kind: MsgKind,
    size_bytes: int,
    sender: IntArray,
    receiver: IntArray,
    payload: dict[str, NDArray[np.generic]],
) -> Transmissions:
    """Broadcast transmissions for sender->receiver pairs (grouped per channel).

    ``payload`` columns are indexed by UAV (``(n, ...)``); each row takes its sender's.
    """
    tx_src, rx_row, rx_dst = group_by_channel(topo, sender, receiver)
    m = len(tx_src)
    ids = store.add(
        t,
        src=tx_src,
        kind=np.full(m, int(kind), dtype=np.int64),
        **{k: v[tx_src] for k, v in payload.items()},
    )
    return Transmissions(
        msg_id=ids,
        src=tx_src,
        kind=np.full(m, int(kind), dtype=np.int64),
        size_bytes=np.full(m, size_bytes, dtype=np.int64),
        t_sent=np.full(m, t),
        broadcast=np.ones(m, dtype=bool),
        rx_msg=rx_row,
        rx_dst=rx_dst,
    )


def unicasts(
    store: MessageStore,
    t_sent: FloatArray,
    kind: MsgKind,
    size_bytes: int,
    sender: IntArray,
    receiver: IntArray,
    payload: dict[str, NDArray[np.generic]],
) -> Transmissions:
    """One routed unicast per sender->receiver pair; ``payload`` columns are per message."""
    m = len(sender)
    t0 = float(t_sent.min()) if m else 0.0
    ids = store.add(t0, src=sender, kind=np.full(m, int(kind), dtype=np.int64), **payload)
    return Transmissions(
        msg_id=ids,
        src=sender.copy(),
        kind=np.full(m, int(kind), dtype=np.int64),
        size_bytes=np.full(m, size_bytes, dtype=np.int64),
        t_sent=t_sent.astype(np.float64),
        broadcast=np.zeros(m, dtype=bool),
        rx_msg=np.arange(m, dtype=np.int64),
        rx_dst=receiver.copy(),
    )

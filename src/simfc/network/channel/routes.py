"""The routes of the ``channel`` backend's unicasts, cached: a packet's hop sequence (from
:class:`~simfc.network.routing.TreeRoutes` and the backbone's tables) is computed once per
(source, destination) and kept until it may change, with per-hop values the backend needs
(channel, band, sending interface).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from simfc.network.base import IntArray
from simfc.network.channel.tables import pad_columns
from simfc.network.routing import BackboneRouting, TreeRoutes
from simfc.vec import unique_ints


def _empty_i() -> IntArray:
    return np.zeros(0, dtype=np.int64)


@dataclass
class RouteCache:
    """Routes computed once per (source, destination) and kept until they may change: a route
    that crosses the backbone until its run's advertised topology changes, a route within one
    gateway's tree for ever. Rows are keyed ``src * n + dst``, sorted.

    ``hop_fields(a, b)``, if given, computes per-hop values of the hops ``a -> b`` (integer
    arrays, one per field), kept with the routes in ``hops`` as ``(rows, W - 1)`` arrays, -1
    past the route's end.
    """

    tree: TreeRoutes
    routing: BackboneRouting
    run_of: IntArray  # (n,) run of each UAV
    hop_fields: Callable[[IntArray, IntArray], tuple[IntArray, ...]] | None = None
    key: IntArray = field(default_factory=_empty_i)
    route: IntArray = field(default_factory=lambda: np.zeros((0, 1), dtype=np.int64))
    nodes: IntArray = field(default_factory=_empty_i)
    version: IntArray = field(default_factory=_empty_i)  # -1: does not cross the backbone
    hops: list[IntArray] = field(default_factory=list)

    def routes(self, src: IntArray, dst: IntArray) -> tuple[IntArray, IntArray]:
        """As :meth:`TreeRoutes.routes`, from the cache where it holds."""
        pos = self.rows(src, dst)
        return self.route[pos], self.nodes[pos]

    def rows(self, src: IntArray, dst: IntArray) -> IntArray:
        """The cache rows of the routes ``src[i] -> dst[i]``, computed where missing or stale."""
        if not len(src):
            return _empty_i()
        key = src * len(self.run_of) + dst
        if len(self.key):
            pos: IntArray = np.minimum(self.key.searchsorted(key), len(self.key) - 1)
            v = self.version[pos]
            ok = (self.key[pos] == key) & ((v < 0) | (v == self.routing.version[self.run_of[src]]))
            if np.count_nonzero(ok) == len(ok):
                return pos
            self._add(unique_ints(key[~ok]))
        else:
            self._add(unique_ints(key))
        out: IntArray = self.key.searchsorted(key)
        return out

    def _add(self, key: IntArray) -> None:
        n = len(self.run_of)
        src, dst = key // n, key % n
        route, nodes = self.tree.routes(src, dst, self.routing)
        cross = self.tree.gateway[src] != self.tree.gateway[dst]
        version = np.where(cross, self.routing.version[self.run_of[src]], -1)
        new_hops: list[IntArray] = []
        if self.hop_fields is not None:
            a, b = route[:, :-1], route[:, 1:]
            on = b >= 0
            for values in self.hop_fields(a[on], b[on]):
                h = np.full(b.shape, -1, dtype=np.int64)
                h[on] = values
                new_hops.append(h)
        keep = ~np.isin(self.key, key)
        w = max(route.shape[1], self.route.shape[1])
        pad = pad_columns

        allk = np.concatenate([self.key[keep], key])
        o = np.argsort(allk, kind="stable")
        self.key = allk[o]
        self.route = np.concatenate([pad(self.route[keep], w), pad(route, w)])[o]
        self.nodes = np.concatenate([self.nodes[keep], nodes])[o]
        self.version = np.concatenate([self.version[keep], version])[o]
        old_hops = self.hops or [np.zeros((0, w - 1), dtype=np.int64)] * len(new_hops)
        self.hops = [
            np.concatenate([pad(h[keep], w - 1), pad(x, w - 1)])[o]
            for h, x in zip(old_hops, new_hops, strict=True)
        ]

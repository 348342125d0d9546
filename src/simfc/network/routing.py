"""Routing of the ``channel`` backend: OLSR-like backbone routing and the hop sequence of a packet.

Backbone (layer 1, one 2.4 GHz ad hoc channel), after OLSR (RFC 3626):

- *Link sensing.* Every backbone node broadcasts a HELLO every ``hello_s`` (its own random
  phase). ``v`` *hears* ``u`` when ``u``'s HELLO reaches ``v`` (a real frame with its own
  success draw) and the mean RSS at their distance is at least ``cs_threshold_dbm``. A link is
  *symmetric* while each end has heard the other within ``neighbor_hold_s``, so a link that
  stops working lingers up to ``neighbor_hold_s`` in the link table.
- *Topology flooding.* Every backbone node sends a TC every ``tc_s`` (its own phase),
  advertising its symmetric links at that time; the flood is relayed by an approximate MPR set
  (a greedy dominating set of the advertised graph), and every relay is a frame on the
  backbone channel. The topology everyone routes on is the union of the latest advertisements
  (an entry expires after ``topology_hold_s``), applied at the end of the control period in
  which the TC went out.
- *Routes* are shortest hop paths on that advertised graph (``scipy.sparse.csgraph``, BFS),
  cached per source until the graph changes. The graph lags the truth by up to a HELLO hold
  plus a TC period, so a moving backbone has stale routes.

Tree part (:class:`TreeRoutes`): a packet climbs from its source through the APs to its
layer-1 gateway, crosses the backbone, and descends to its destination; two UAVs under one
gateway meet at their lowest common leader, without the backbone (as
:meth:`RadioTopology.route`, vectorised). Routes are padded ``(m, W)`` arrays of UAV indices
(-1 after the end); hop ``k`` goes from column ``k`` to column ``k + 1``.

A batch of independent runs shares one :class:`BackboneRouting` (:meth:`BackboneRouting.concat`):
the runs' backbones are disjoint components of one graph, HELLOs are heard within a run only,
and what a run alone keeps as one number (topology version, refresh count, the time of the
last relay computation) is kept per run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, shortest_path

from simfc.network.topology import RadioTopology
from simfc.scenario import ChannelSection
from simfc.vec import unique_ints

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def _empty_i() -> IntArray:
    return np.zeros(0, dtype=np.int64)


def expand(start: IntArray, count: IntArray) -> tuple[IntArray, IntArray]:
    """The ranges ``[start[k], start[k] + count[k])`` flattened: (``k`` of each element, the
    element)."""
    k: IntArray = np.arange(len(start), dtype=np.int64).repeat(count)
    before: IntArray = count.cumsum() - count
    offset: IntArray = (start - before).repeat(count)
    return k, np.arange(len(k), dtype=np.int64) + offset


def periodic_events(
    phase: FloatArray, period: float, t: float, t1: float
) -> tuple[IntArray, FloatArray]:
    """Events at ``phase[i] + k * period`` (k >= 0) falling in ``[t, t1)``.

    Returns the index of each event's owner and its time, in owner order.
    """
    first = np.ceil((t - phase) / period - 1e-12)
    first = np.maximum(first, 0.0)
    last = np.ceil((t1 - phase) / period - 1e-12)  # exclusive
    count = np.maximum(last - first, 0.0).astype(np.int64)
    if not np.count_nonzero(count):
        return _empty_i(), np.zeros(0)
    owner = np.repeat(np.arange(len(phase), dtype=np.int64), count)
    starts = np.cumsum(count) - count
    k = np.arange(len(owner)) - np.repeat(starts, count) + np.repeat(first, count)
    return owner, phase[owner] + k * period


@dataclass
class EventClock:
    """:func:`periodic_events` for consecutive periods, with a shortcut: once a period has
    been evaluated, no event can fall before the earliest next event time, so periods that
    end well before it (and start where the last one ended, or later) have none."""

    phase: FloatArray
    period: float
    _t1: float = np.inf  # end of the last period evaluated
    _next: float = -np.inf  # earliest event at or after it

    MARGIN_S = 1e-9  # far above the rounding of the event times and the 1e-12 fudge

    def events(self, t: float, t1: float) -> tuple[IntArray, FloatArray]:
        if t >= self._t1 and t1 + self.MARGIN_S <= self._next:
            return _empty_i(), np.zeros(0)
        out = periodic_events(self.phase, self.period, t, t1)
        if len(self.phase):
            nxt = np.maximum(np.ceil((t1 - self.phase) / self.period - 1e-12), 0.0)
            self._t1, self._next = t1, float((self.phase + nxt * self.period).min())
        return out


@dataclass
class BackboneRouting:
    """Link table, advertised topology and route cache of the backbone.

    Backbone nodes are numbered locally ``0 .. B-1`` (``nodes[k]`` is the UAV index). The link
    table holds, per directed pair ``u -> v`` (key ``u * B + v``), the last time ``v`` heard a
    HELLO of ``u``. The advertised topology holds, per originator ``o`` and neighbour ``v``
    (key ``o * B + v``), the time of the TC that advertised it. ``rep[k]`` is the run of node
    ``k`` in a batch; ``version[r]`` counts the changes of run ``r``'s advertised topology.
    """

    nodes: IntArray
    local: IntArray
    hello_phase: FloatArray
    tc_phase: FloatArray
    section: ChannelSection
    rep: IntArray = field(default_factory=_empty_i)
    heard_key: IntArray = field(default_factory=_empty_i)
    heard_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    adv_key: IntArray = field(default_factory=_empty_i)
    adv_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    version: IntArray = field(default_factory=lambda: np.zeros(1, dtype=np.int64))
    refreshes: IntArray = field(default_factory=lambda: np.zeros(1, dtype=np.int64))
    _edges: IntArray = field(default_factory=_empty_i)
    _graph: csr_matrix | None = None
    _pred: dict[int, IntArray] = field(default_factory=dict)
    _relay_version: IntArray = field(default_factory=lambda: np.full(1, -1, dtype=np.int64))
    _relay_time: FloatArray = field(default_factory=lambda: np.full(1, -np.inf))
    _relays: IntArray = field(default_factory=_empty_i)
    _comp: IntArray = field(default_factory=_empty_i)
    _comp_size: IntArray = field(default_factory=_empty_i)
    _degree: IntArray = field(default_factory=_empty_i)

    def __post_init__(self) -> None:
        self._hello_clock = EventClock(self.hello_phase, self.section.hello_s)
        self._tc_clock = EventClock(self.tc_phase, self.section.tc_s)
        b = len(self.nodes)
        if len(self.rep) != b:
            self.rep = np.zeros(b, dtype=np.int64)
        for name in ("_comp", "_comp_size", "_degree"):
            if len(getattr(self, name)) != b:
                setattr(self, name, np.zeros(b, dtype=np.int64))

    @classmethod
    def build(
        cls, topology: RadioTopology, section: ChannelSection, rng: np.random.Generator
    ) -> BackboneRouting:
        nodes = np.flatnonzero(topology.backbone).astype(np.int64)
        local = np.full(len(topology.backbone), -1, dtype=np.int64)
        local[nodes] = np.arange(len(nodes))
        b = len(nodes)
        return cls(
            nodes=nodes,
            local=local,
            hello_phase=rng.uniform(0.0, section.hello_s, b),
            tc_phase=rng.uniform(0.0, section.tc_s, b),
            section=section,
        )

    @classmethod
    def concat(cls, parts: list[BackboneRouting], offsets: IntArray) -> BackboneRouting:
        """The routings of a batch's runs (each built alone, with its own generator) as one,
        with global UAV indices (run ``r``'s UAVs from ``offsets[r]``)."""
        if len(parts) == 1:
            return parts[0]
        nodes = np.concatenate([p.nodes + o for p, o in zip(parts, offsets, strict=False)])
        local = np.full(int(offsets[len(parts)]), -1, dtype=np.int64)
        local[nodes] = np.arange(len(nodes))
        R = len(parts)
        return cls(
            nodes=nodes,
            local=local,
            hello_phase=np.concatenate([p.hello_phase for p in parts]),
            tc_phase=np.concatenate([p.tc_phase for p in parts]),
            section=parts[0].section,
            rep=np.repeat(np.arange(R, dtype=np.int64), [p.B for p in parts]),
            version=np.zeros(R, dtype=np.int64),
            refreshes=np.zeros(R, dtype=np.int64),
            _relay_version=np.full(R, -1, dtype=np.int64),
            _relay_time=np.full(R, -np.inf),
        )

    @property
    def B(self) -> int:
        return len(self.nodes)

    @property
    def R(self) -> int:
        return len(self.version)

    # ----------------------------------------------------------------- events

    def hellos(self, t: float, t1: float) -> tuple[IntArray, FloatArray]:
        """HELLO emissions in ``[t, t1)``: (UAV index, time)."""
        k, when = self._hello_clock.events(t, t1)
        return self.nodes[k], when

    def tcs(self, t: float, t1: float) -> tuple[IntArray, FloatArray]:
        """TC originations in ``[t, t1)``: (UAV index, time)."""
        k, when = self._tc_clock.events(t, t1)
        return self.nodes[k], when

    # ----------------------------------------------------------------- link sensing

    def hear(self, src: IntArray, dst: IntArray, when: FloatArray) -> None:
        """``dst`` heard a HELLO of ``src`` at ``when`` (UAV indices, backbone nodes)."""
        if not len(src):
            return
        b = self.B
        key = self.local[src] * b + self.local[dst]
        order = np.lexsort((when, key))
        key, when = key[order], when[order]
        last = np.concatenate((key[1:] != key[:-1], [True]))
        key, when = key[last], when[last]  # latest per key
        pos = np.searchsorted(self.heard_key, key)
        found = pos < len(self.heard_key)
        found[found] = self.heard_key[pos[found]] == key[found]
        self.heard_t[pos[found]] = np.maximum(self.heard_t[pos[found]], when[found])
        new = ~found
        if new.any():
            self.heard_key = np.concatenate([self.heard_key, key[new]])
            self.heard_t = np.concatenate([self.heard_t, when[new]])
            order = np.argsort(self.heard_key, kind="stable")
            self.heard_key, self.heard_t = self.heard_key[order], self.heard_t[order]

    def symmetric_links(self, at: FloatArray | float, owner: IntArray | None = None) -> IntArray:
        """Keys ``u * B + v`` of the symmetric links alive at ``at``.

        With ``owner`` (local indices, each with its own time in ``at``), only the links of
        those nodes, as seen by each of them at its time.
        """
        b, hold = self.B, self.section.neighbor_hold_s
        key, heard = self.heard_key, self.heard_t
        if owner is None:
            when = np.broadcast_to(np.asarray(at, dtype=np.float64), key.shape)
        else:
            t_of = np.full(b, np.inf)  # not an owner: nothing is alive
            t_of[owner] = at
            when = t_of[key // b]
        alive = heard >= when - hold
        k = key[alive]
        rev = (k % b) * b + k // b
        pos = np.searchsorted(key, rev)
        ok = pos < len(key)
        ok[ok] = key[pos[ok]] == rev[ok]
        ok[ok] = heard[pos[ok]] >= when[alive][ok] - hold
        return k[ok]

    def links(self, t: float) -> tuple[IntArray, IntArray]:
        """The symmetric links at ``t`` as UAV index pairs ``(u, v)``, ``u < v``."""
        k = self.symmetric_links(t)
        u, v = k // self.B, k % self.B
        keep = u < v
        return self.nodes[u[keep]], self.nodes[v[keep]]

    # ----------------------------------------------------------------- topology

    def advertise(self, src: IntArray, when: FloatArray) -> None:
        """TCs of ``src`` (UAV indices) at ``when``: each replaces its originator's entries."""
        if len(src):
            o = self.local[src]
            last = np.zeros(self.B, dtype=bool)
            last_t = np.full(self.B, -np.inf)
            np.maximum.at(last_t, o, when)  # the latest TC of each originator wins
            last[o] = True
            owners = np.flatnonzero(last)
            k = self.symmetric_links(last_t[owners], owners)
            keep = ~last[self.adv_key // self.B]
            self.adv_key = np.concatenate([self.adv_key[keep], k])
            self.adv_t = np.concatenate([self.adv_t[keep], last_t[k // self.B]])
            order = np.argsort(self.adv_key, kind="stable")
            self.adv_key, self.adv_t = self.adv_key[order], self.adv_t[order]
            self._refresh_graph()  # (no TC, no change)

    def expire(self, t: float) -> None:
        """Drop advertisements older than ``topology_hold_s``."""
        keep = self.adv_t >= t - self.section.topology_hold_s
        if not keep.all():
            self.adv_key, self.adv_t = self.adv_key[keep], self.adv_t[keep]
            self._refresh_graph()

    def _refresh_graph(self) -> None:
        b = self.B
        u, v = self.adv_key // b, self.adv_key % b
        edges = unique_ints(np.minimum(u, v) * b + np.maximum(u, v))
        if len(edges) == len(self._edges) and np.array_equal(edges, self._edges):
            return
        if self.R == 1:
            self.version += 1
            self.refreshes += 1
            self._pred = {}
        else:  # only the runs whose edges changed have a new topology
            changed = np.zeros(self.R, dtype=bool)
            changed[self.rep[np.setxor1d(edges, self._edges) // b]] = True
            self.version += changed
            self.refreshes += changed
            self._pred = {s: p for s, p in self._pred.items() if not changed[self.rep[s]]}
        self._edges = edges
        self._graph = None

    def graph(self) -> csr_matrix:
        """The advertised topology as a symmetric ``(B, B)`` adjacency matrix."""
        if self._graph is None:
            b = self.B
            u, v = self._edges // b, self._edges % b
            rows = np.concatenate([u, v])
            cols = np.concatenate([v, u])
            self._graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(b, b))
        return self._graph

    @property
    def edges(self) -> tuple[IntArray, IntArray]:
        """The advertised topology's edges as UAV index pairs."""
        b = self.B
        return self.nodes[self._edges // b], self.nodes[self._edges % b]

    # ----------------------------------------------------------------- flood relays

    def tc_relays(self, src: IntArray, t: float) -> tuple[IntArray, IntArray]:
        """The relays of the TC floods from ``src``: (index into ``src``, relay UAV).

        An approximate MPR flood: the relays are a greedy dominating set of the advertised
        graph (recomputed when the graph changed, at most once per ``hello_s``), restricted to
        the originator's component; none when the originator reaches its component directly.
        """
        if not len(src) or self.B == 0:
            return _empty_i(), _empty_i()
        o = self.local[src]
        runs = unique_ints(self.rep[o])
        stale = self._relay_version[runs] != self.version[runs]
        due = runs[stale & (t - self._relay_time[runs] >= self.section.hello_s - 1e-9)]
        if len(due):
            self._compute_relays(due)
            self._relay_version[due] = self.version[due]
            self._relay_time[due] = t
        if not len(self._relays):
            return _empty_i(), _empty_i()
        needs = self._degree[o] + 1 < self._comp_size[o]
        # relays sorted by component: a CSR of relays per component
        rc = self._comp[self._relays]
        order = np.argsort(rc, kind="stable")
        relays, rc = self._relays[order], rc[order]
        start = np.searchsorted(rc, self._comp[o], side="left")
        stop = np.searchsorted(rc, self._comp[o], side="right")
        idx, at = expand(start, np.where(needs, stop - start, 0))
        r = relays[at]
        keep = r != o[idx]
        return idx[keep], self.nodes[r[keep]]

    def _compute_relays(self, runs: IntArray) -> None:
        """The relays of runs ``runs`` (the greedy picks within one run are those it makes
        alone: the components are disjoint); the other runs keep theirs."""
        g = self.graph()
        b = self.B
        if self.R > 1:  # the runs' subgraph (runs share no edge): the same picks, less work
            idx = np.flatnonzero(np.isin(self.rep, runs))
            g = g[idx][:, idx]
        else:
            idx = np.arange(b, dtype=np.int64)
        m = len(idx)
        ncomp, comp = connected_components(g, directed=False)
        label = np.full(ncomp, b, dtype=np.int64)  # a component is named by its first node
        np.minimum.at(label, comp, idx)
        size = np.bincount(comp, minlength=ncomp)[comp].astype(np.int64)
        self._degree[idx] = np.diff(g.indptr)
        self._comp[idx] = label[comp]
        self._comp_size[idx] = size
        closed = (g + csr_matrix((np.ones(m), (np.arange(m), np.arange(m))), shape=(m, m))).tocsr()
        uncovered = (size > 1).astype(np.float64)  # lone nodes relay nothing
        chosen: list[int] = []
        while uncovered.any():
            gain = closed @ uncovered
            best = int(np.argmax(gain))
            chosen.append(best)
            uncovered[closed.indices[closed.indptr[best] : closed.indptr[best + 1]]] = 0.0
        mine = np.zeros(b, dtype=bool)
        mine[idx] = True
        kept = self._relays[~mine[self._relays]]
        picked = idx[np.asarray(chosen, dtype=np.int64)]
        self._relays = np.sort(np.concatenate([kept, picked]))

    # ----------------------------------------------------------------- routes

    def paths(self, g1: IntArray, g2: IntArray) -> tuple[IntArray, IntArray]:
        """Backbone paths between gateways ``g1[i]`` and ``g2[i]`` (UAV indices).

        Returns ``(path, length)``: ``path`` is ``(m, W)`` with the gateways at both ends (-1
        padded), ``length`` the number of nodes on it, 0 where there is no route.
        """
        m = len(g1)
        if m == 0:
            return np.zeros((0, 1), dtype=np.int64), _empty_i()
        a, z = self.local[g1], self.local[g2]
        srcs = unique_ints(a)
        missing = [int(s) for s in srcs if int(s) not in self._pred]
        if missing:
            _, pred = shortest_path(
                self.graph(),
                directed=False,
                unweighted=True,
                indices=np.asarray(missing),
                return_predecessors=True,
            )
            for s, row in zip(missing, np.atleast_2d(pred), strict=True):
                self._pred[s] = row.astype(np.int64)
        pred = np.stack([self._pred[int(s)] for s in srcs])
        row = np.searchsorted(srcs, a)
        # walk back from the destination to the source: the reversed path, column by column
        cur = z.copy()
        ok = cur == a
        active = ~ok
        cols = [z]
        for _ in range(self.B):
            if not active.any():
                break
            nxt = np.where(active, pred[row, cur], -1)
            dead = active & (nxt < 0)
            arrived = active & (nxt == a)
            cols.append(np.where(active & ~dead, nxt, -1))
            ok |= arrived
            active &= ~(dead | arrived)
            cur = np.where(active, nxt, cur)
        rev = np.stack(cols, axis=1)
        length = (rev >= 0).sum(axis=1)
        length = np.where(ok, length, 0).astype(np.int64)
        width = max(int(length.max()), 1)
        out = np.full((m, width), -1, dtype=np.int64)
        j = np.arange(width)
        src_col = length[:, None] - 1 - j[None, :]
        valid = src_col >= 0
        rr = np.broadcast_to(np.arange(m)[:, None], valid.shape)
        out[rr[valid], np.broadcast_to(j, valid.shape)[valid]] = self.nodes[
            rev[rr[valid], src_col[valid]]
        ]
        return out, length


@dataclass(frozen=True)
class TreeRoutes:
    """The tree part of the routes: each UAV's chain of leaders up to its gateway.

    Attributes:
        chain: ``(n, D)``: ``chain[i, k]`` is the k-th node from ``i`` towards its gateway
            (``chain[i, 0] == i``), -1 past the gateway.
        up_len: ``(n,)`` number of nodes in the chain (1 for a layer-1 UAV).
        gateway: ``(n,)`` the layer-1 ancestor.
    """

    chain: IntArray
    up_len: IntArray
    gateway: IntArray

    @classmethod
    def build(cls, topology: RadioTopology) -> TreeRoutes:
        n = len(topology.backbone)
        parent = topology.hierarchy.parent
        cols = [np.arange(n, dtype=np.int64)]
        cur = cols[0]
        for _ in range(topology.hierarchy.depth):
            climb = (cur >= 0) & ~topology.backbone[np.maximum(cur, 0)]
            cur = np.where(climb, parent[np.maximum(cur, 0)], -1)
            if not (cur >= 0).any():
                break
            cols.append(cur)
        chain = np.stack(cols, axis=1)
        return cls(
            chain=chain,
            up_len=(chain >= 0).sum(axis=1).astype(np.int64),
            gateway=topology.gateway,
        )

    def routes(
        self, src: IntArray, dst: IntArray, routing: BackboneRouting
    ) -> tuple[IntArray, IntArray]:
        """Hop sequences from ``src[i]`` to ``dst[i]``: ``(route (m, W), nodes on it)``.

        ``nodes`` is 0 where there is no route (the gateways are not connected on the
        advertised backbone topology).
        """
        m = len(src)
        ci, cj = self.chain[src], self.chain[dst]
        same = self.gateway[src] == self.gateway[dst]
        # lowest common node: the first of i's chain that is also on j's chain
        eq = (ci[:, :, None] == cj[:, None, :]) & (ci[:, :, None] >= 0)
        on_j = eq.any(axis=2)
        ki = np.argmax(on_j, axis=1)
        kj = np.argmax(eq[np.arange(m), ki], axis=1)
        up = np.where(same, ki + 1, self.up_len[src])
        down = np.where(same, kj, self.up_len[dst])
        mid = np.zeros((m, 1), dtype=np.int64) - 1
        mid_len = np.zeros(m, dtype=np.int64)
        ok = np.ones(m, dtype=bool)
        cross = np.flatnonzero(~same)
        if len(cross):
            path, plen = routing.paths(self.gateway[src[cross]], self.gateway[dst[cross]])
            ok[cross] = plen > 0
            width = max(path.shape[1] - 2, 1)
            mid = np.full((m, width), -1, dtype=np.int64)
            inner = path[:, 1:-1] if path.shape[1] > 2 else np.zeros((len(cross), 0), np.int64)
            mid[cross, : inner.shape[1]] = inner
            mid_len[cross] = np.maximum(plen - 2, 0)
        total = up + mid_len + down
        width = max(int(total.max()) if m else 1, 1)
        out = np.full((m, width), -1, dtype=np.int64)
        rows = np.arange(m)[:, None]
        _fill(out, rows, 0, up, ci, reverse=False)
        _fill(out, rows, up, mid_len, mid, reverse=False)
        _fill(out, rows, up + mid_len, down, cj, reverse=True)
        total = np.where(ok, total, 0)
        out[~ok] = -1
        return out, total.astype(np.int64)


def _fill(
    out: IntArray,
    rows: IntArray,
    offset: IntArray | int,
    length: IntArray,
    seg: IntArray,
    *,
    reverse: bool,
) -> None:
    """``out[r, offset[r] + c] = seg[r, c]`` for ``c < length[r]`` (``seg`` reversed: its
    first ``length[r]`` entries, last first)."""
    w = seg.shape[1]
    if w == 0:
        return
    c = np.arange(w)[None, :]
    valid = c < length[:, None]
    src_c = (length[:, None] - 1 - c) if reverse else np.broadcast_to(c, valid.shape)
    r = np.broadcast_to(rows, valid.shape)[valid]
    dst_c = (np.asarray(offset)[..., None] + c) if np.ndim(offset) else (offset + c)
    dst_c = np.broadcast_to(dst_c, valid.shape)[valid]
    out[r, dst_c] = seg[r, np.broadcast_to(src_c, valid.shape)[valid]]

"""Start formations: where every UAV is at t = 0, inside its leader's annulus.

A generated start formation satisfies, at every depth and size (``docs/model.md``, "Start
formations"):

- every follower is inside ``[a, b]`` of its leader in 3-D, with ``a = r1 + r1`` and
  ``b = r2 - max(r1, 0.1 (r2 - r1))``: inside the annulus of eq. (1) with room to spare;
- no two UAVs of one layer are closer than ``min_gap = r_t + r1``, with r_t the threat
  radius (:mod:`simfc.separation`), so that no UAV starts in another's threat set (UAVs of
  different layers are a layer step apart in altitude);
- the clusters do not overlap: a leader's children are laid out on rings round it so that the
  discs that hold each child's whole subtree (its *extent*) are ``min_gap`` apart.

Rings are filled from the inside out. First the layout is tried with the configured radii
(``leader_spacing_m`` round the root, ``follower_radius_m`` round the other leaders: the
paper's formation, unchanged where it fits); where a leader's children do not fit there, the
ring grows to the smallest radius that holds them, then to more rings; if the configured
radii cannot hold the tree at all, every ring is laid as tight as it may be (the *compact*
layout). When even that does not fit in ``r2``, :class:`~simfc.errors.InputError` says so and
names the parameters. The layout works on index arrays and is O(n) in the number of UAVs plus
O(k) per leader with k children.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simfc.errors import InputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Envelope:
    """The room a start formation has round each leader (m).

    Attributes:
        inner: least 3-D distance of a follower from its leader (``a``).
        outer: greatest 3-D distance of a follower from its leader (``b``).
        min_gap: least distance between two UAVs of one layer, and between two clusters.
    """

    inner: float
    outer: float
    min_gap: float

    @classmethod
    def of(cls, r1: float, r2: float, threat: float | None = None) -> Envelope:
        """The envelope for the safe distance r1, the link distance r2 and the threat radius
        (default r1): UAVs start ``threat + r1`` apart, outside each other's threat sets."""
        gap = (threat if threat is not None else r1) + r1
        return cls(inner=2.0 * r1, outer=r2 - max(r1, 0.1 * (r2 - r1)), min_gap=gap)


AIM = 0.5  # followers go this far out (fraction of the annulus), away from the root


class DoesNotFitError(Exception):
    """A leader's children need more room than its annulus has."""

    def __init__(self, leader: int, need_m: float, have_m: float) -> None:
        super().__init__(leader, need_m, have_m)
        self.leader, self.need_m, self.have_m = leader, need_m, have_m


def ring_layout(
    k: int, extent: float, start_m: float, inner_m: float, outer_m: float, min_gap: float
) -> FloatArray:
    """``k`` horizontal offsets on rings round a leader, for children of the given extent.

    Neighbouring children on a ring are a chord ``2 rho sin(pi / m)`` apart, at least
    ``2 extent + min_gap``; rings are ``2 extent + min_gap`` apart radially. The first ring is
    at ``start_m`` (raised to the least radius that holds all ``k`` when one ring can), all
    rings between ``inner_m`` and ``outer_m``.

    Raises:
        DoesNotFitError: (leader -1) if the rings would leave ``outer_m``.
    """
    if k == 0:
        return np.zeros((0, 2))
    gap = 2.0 * extent + min_gap
    # a preferred radius beyond the annulus falls back to its middle, not its edge: eq. (4)
    # has no force inside [r1, r2], so a follower started at the edge drifts out of it
    rho = max(start_m, inner_m) if start_m <= outer_m else 0.5 * (inner_m + outer_m)
    one_ring = gap / (2.0 * math.sin(math.pi / k)) if k > 1 else rho
    if k == 1 or one_ring <= outer_m:
        rho = max(rho, one_ring)
        if rho > outer_m + 1e-9:
            raise DoesNotFitError(-1, rho, outer_m)
        ang = 2.0 * math.pi * np.arange(k) / k + math.pi / 2.0
        return rho * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    rho = max(inner_m, gap / 2.0)
    radii: list[float] = []
    counts: list[int] = []
    left = k
    while left > 0:
        if rho > outer_m + 1e-9:
            raise DoesNotFitError(-1, rho, outer_m)
        fits = max(1, int(math.pi / math.asin(min(1.0, gap / (2.0 * rho)))))
        take = min(fits, left)
        radii.append(rho)
        counts.append(take)
        left -= take
        rho += gap
    out = []
    for ring, (r, m) in enumerate(zip(radii, counts, strict=True)):
        ang = 2.0 * math.pi * np.arange(m) / m + math.pi / 2.0 + 0.5 * ring * math.pi / max(m, 1)
        out.append(r * np.stack([np.cos(ang), np.sin(ang)], axis=-1))
    return np.concatenate(out)


def _horizontal(distance_3d: float, dz: float) -> float:
    return math.sqrt(max(distance_3d * distance_3d - dz * dz, 0.0))


def tree_offsets(
    parent: IntArray,
    z: FloatArray,
    root: int,
    radius_of: FloatArray,
    env: Envelope,
) -> tuple[dict[int, FloatArray], dict[int, list[int]]]:
    """Each leader's children's horizontal offsets (unrotated), bottom-up by extent.

    Args:
        parent: ``(n,)`` leader of each UAV, -1 for the root. z: ``(n,)`` altitudes.
        radius_of: ``(n,)`` the preferred first-ring radius round each UAV (0: as tight as
            the envelope allows).

    Raises:
        DoesNotFitError: naming the leader whose children do not fit.
    """
    n = len(parent)
    children: dict[int, list[int]] = {}
    for i, p in enumerate(parent.tolist()):
        if p >= 0:
            children.setdefault(p, []).append(i)
    depth = np.zeros(n, dtype=np.int64)
    for lead in _breadth_first(children, root):
        for kid in children.get(lead, []):
            depth[kid] = depth[lead] + 1
    extent = np.zeros(n)
    offsets: dict[int, FloatArray] = {}
    for lead in sorted(children, key=lambda i: -int(depth[i])):
        kids = children[lead]
        dz = np.abs(z[kids] - z[lead])
        inner = _horizontal(env.inner, float(dz.min()))
        if float(dz.max()) < 1e-9:  # children on the leader's own layer (the backbone)
            inner = max(inner, env.min_gap)  # start outside the leader's threat radius too
        outer = _horizontal(env.outer, float(dz.max()))
        e = float(max(extent[k] for k in kids))
        start = float(radius_of[lead]) if radius_of[lead] > 0 else inner
        try:
            offs = ring_layout(len(kids), e, start, inner, outer, env.min_gap)
        except DoesNotFitError as exc:
            raise DoesNotFitError(lead, exc.need_m, exc.have_m) from None
        offsets[lead] = offs
        reach = np.hypot(offs[:, 0], offs[:, 1]) + extent[kids]
        extent[lead] = float(reach.max())
    return offsets, children


def _breadth_first(children: dict[int, list[int]], root: int) -> list[int]:
    order = [root]
    for lead in order:
        order.extend(children.get(lead, []))
    return order


def layout(
    parent: IntArray,
    z: FloatArray,
    root: int,
    preferred: FloatArray,
    env: Envelope,
    ids: tuple[str, ...],
    r2_m: float,
    interleave: bool = False,
) -> tuple[dict[int, FloatArray], list[int], dict[int, list[int]]] | None:
    """The start formation's offsets: the preferred radii where the tree fits, else compact.

    Returns:
        ``(offsets per leader, breadth-first order, children per leader)``, or None when
        not even the compact layout fits and ``interleave`` allows the caller to fall back
        on :func:`interleaved_positions`.

    Raises:
        InputError: when not even the compact layout fits in the annulus.
    """
    try:
        offsets, children = tree_offsets(parent, z, root, preferred, env)
    except DoesNotFitError:
        try:
            offsets, children = tree_offsets(parent, z, root, np.zeros(len(parent)), env)
        except DoesNotFitError as exc:
            if interleave:
                return None
            raise InputError(
                "swarm",
                f"the start formation does not fit: the followers of {ids[exc.leader]} need "
                f"rings out to {exc.need_m:.1f} m but flocking.r2_m = {r2_m:g} leaves "
                f"{exc.have_m:.1f} m (raise flocking.r2_m, lower flocking.r1_m, give fewer "
                "followers per leader or more layers, or use swarm.size alone)",
            ) from None
    return offsets, _breadth_first(children, root), children


def min_layer_gap(pos: FloatArray, layer: IntArray, below: float) -> float:
    """The least distance between two UAVs of one layer, if below ``below`` (else inf)."""
    from scipy.spatial import cKDTree

    best = math.inf
    for lay in np.unique(layer).tolist():
        p = pos[layer == lay]
        if len(p) < 2:
            continue
        tree = cKDTree(p)
        pairs = tree.query_pairs(below, output_type="ndarray")
        if len(pairs):
            d = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
            best = min(best, float(d.min()))
    return best


def interleaved_positions(
    parent: IntArray,
    layer: IntArray,
    z: FloatArray,
    root: int,
    env: Envelope,
    ids: tuple[str, ...],
) -> FloatArray:
    """Horizontal positions ``(n, 2)`` (root at the origin, unrotated) when clusters must
    share ground: each layer is a hexagonal lattice of spacing ``min_gap``, and every leader,
    breadth-first from the root, takes for its followers the free lattice points nearest to
    it inside its annulus. Clusters interleave, so the separation scheme must see other
    clusters (``threat_scope = "layer"``); every follower is still inside ``[a, b]`` of its
    leader and no two UAVs of one layer are closer than ``min_gap``.

    The assignment is greedy (breadth-first, each leader's followers at once): compact, and
    the layout of every tree it holds; it packs the upper layers round the root, so a deep
    tree's lower layers may find no room, where :func:`spread_positions` lays them out.

    Raises:
        InputError: when a leader finds too few free points inside its annulus.
    """
    from scipy.spatial import cKDTree

    n = len(parent)
    children: dict[int, list[int]] = {}
    for i, p in enumerate(parent.tolist()):
        if p >= 0:
            children.setdefault(p, []).append(i)
    order = _breadth_first(children, root)
    depth = np.zeros(n, dtype=np.int64)
    for lead in order:
        for kid in children.get(lead, []):
            depth[kid] = depth[lead] + 1
    g = env.min_gap
    reach = float(depth.max() + 1) * env.outer
    m = math.ceil(reach / g) + 1
    a, b = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    pts = np.column_stack([(a + 0.5 * (b % 2)).ravel() * g, b.ravel() * g * math.sqrt(3) / 2])
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= reach]
    tree = cKDTree(pts)
    free = {int(lay): np.ones(len(pts), dtype=bool) for lay in np.unique(layer).tolist()}
    xy = np.zeros((n, 2))
    xy[root] = 0.0
    nearest = tree.query(np.zeros(2))[1]
    free[int(layer[root])][nearest] = False
    for lead in order:
        kids = children.get(lead, [])
        if not kids:
            continue
        by_layer: dict[int, list[int]] = {}
        for kid in kids:
            by_layer.setdefault(int(layer[kid]), []).append(kid)
        for lay, group in by_layer.items():
            dz = abs(float(z[group[0]] - z[lead]))
            inner, outer = _horizontal(env.inner, dz), _horizontal(env.outer, dz)
            cand = np.asarray(tree.query_ball_point(xy[lead], outer), dtype=np.int64)
            if len(cand):
                r = np.hypot(*(pts[cand] - xy[lead]).T)
                cand = cand[(r >= inner) & free[lay][cand]]
            if len(cand) < len(group):
                raise InputError(
                    "swarm",
                    f"the start formation does not fit: {ids[lead]} has room for {len(cand)} "
                    f"of its {len(group)} followers in layer {lay} inside [r1, r2] (raise "
                    "flocking.r2_m, lower flocking.r1_m, or give fewer followers per leader)",
                )
            # nearest to a point part-way out, away from the root: clusters spread outwards
            # and leave the ground nearer the root to the leaders still to come
            out = xy[lead] - xy[root]
            norm = math.hypot(out[0], out[1])
            aim = xy[lead] + (out / norm * AIM * outer if norm > 0 else 0.0)
            r = np.hypot(*(pts[cand] - aim).T)
            take = cand[np.argsort(r, kind="stable")[: len(group)]]
            xy[group] = pts[take]
            free[lay][take] = False
    return xy


SPREAD_SLACK = 1.05  # lattice points per follower on the ground a spread layer can reach
SPREAD_SHRINK = 0.9  # the lattice spacing's step down when a layer's followers do not all fit
# how far out in its band (a fraction of the band's width) a spread follower may start: the
# first that holds the whole tree
SPREAD_REACH = (0.75, 1.0)


def _count(n: int, word: str) -> str:
    """``n`` ``word`` s, with the plural where it is one (a message's count)."""
    return f"{n:,} {word}{'' if n == 1 else 's'}"


def spread_positions(
    parent: IntArray,
    layer: IntArray,
    z: FloatArray,
    root: int,
    env: Envelope,
    ids: tuple[str, ...],
    reach: float | None = None,
) -> FloatArray:
    """Horizontal positions ``(n, 2)`` of interleaved clusters whose layers are spread over
    all the ground their leaders reach: for trees too big for :func:`interleaved_positions`.

    Layer by layer from the top (within a layer, the followers of its own leaders after
    them), a layer's followers take points of a hexagonal lattice laid over the union of
    their leaders' annuli: the coarsest lattice (spacing at least ``min_gap``) with about
    ``SPREAD_SLACK`` reachable points per follower, so that the layer covers that ground
    evenly and the next layer reaches up to a leader's annulus beyond it (the greedy packing
    gains a few metres a layer). Each follower gets a point inside its own leader's annulus
    and no two the same point: a maximum flow from the leaders (capacity: their followers in
    the layer) to the points (capacity one), :func:`scipy.sparse.csgraph.maximum_flow`. Where
    the flow falls short the lattice is refined by ``SPREAD_SHRINK``, down to ``min_gap``.

    ``reach``: followers start at most this fraction of their band's width out from its inner
    edge; None: the first of ``SPREAD_REACH`` at which the whole tree fits (a margin for the
    flight where it does: a follower on its band's edge has little room before r2).

    Raises:
        InputError: when even the ``min_gap`` lattice leaves some follower without a point.
    """
    if reach is None:
        # the band's inner part where the tree fits there: a margin for the flight
        for frac in SPREAD_REACH[:-1]:
            try:
                return spread_positions(parent, layer, z, root, env, ids, frac)
            except InputError:
                continue
        reach = SPREAD_REACH[-1]
    n = len(parent)
    g = env.min_gap
    xy = np.zeros((n, 2))
    placed = np.zeros(n, dtype=bool)
    placed[root] = True
    for lay in np.unique(layer).tolist():
        while True:
            # the layer's followers whose leaders have places (a layer's own leaders first)
            kids = np.flatnonzero((layer == lay) & ~placed & (parent >= 0))
            kids = kids[placed[parent[kids]]]
            if len(kids) == 0:
                break
            leads, first, slot = np.unique(parent[kids], return_index=True, return_inverse=True)
            dz = np.abs(z[kids[first]] - z[leads])
            inner = np.sqrt(np.maximum(env.inner**2 - dz**2, 0.0))
            outer = np.sqrt(np.maximum(env.outer**2 - dz**2, 0.0))
            cap = np.bincount(slot, minlength=len(leads))
            others = xy[placed & (layer == lay)]
            far = inner + reach * (outer - inner)
            spacing = _spread_spacing(xy[leads], inner, far, g, others, len(kids))
            while True:
                pts, lead_e, pt_e = _reach_edges(xy[leads], inner, far, spacing, g, others)
                got, take = _flow(cap, lead_e, pt_e, len(pts))
                if got == len(kids) or spacing <= g:
                    break
                spacing = max(g, spacing * SPREAD_SHRINK)
            if got < len(kids):
                raise InputError(
                    "swarm",
                    f"the start formation does not fit: of the "
                    f"{_count(len(kids), 'follower')} in layer {lay} (under "
                    f"{_count(len(leads), 'leader')}), only {got:,} find room inside their "
                    f"leaders' [r1, r2], {g:.1f} m apart (raise flocking.r2_m, "
                    "lower flocking.r1_m, or give fewer followers per leader or more "
                    "layers)",
                )
            # each leader's points to its followers, in index order
            by_lead = np.argsort(slot, kind="stable")
            xy[kids[by_lead]] = pts[take]
            placed[kids] = True
    return xy


def _lattice(lo: FloatArray, hi: FloatArray, spacing: float) -> FloatArray:
    """The points of the hexagonal lattice of ``spacing`` (a point at the origin) within the
    box ``[lo, hi]``."""
    row_h = spacing * math.sqrt(3.0) / 2.0
    j = np.arange(math.floor(lo[1] / row_h), math.ceil(hi[1] / row_h) + 1)
    i = np.arange(math.floor(lo[0] / spacing) - 1, math.ceil(hi[0] / spacing) + 1)
    a, b = np.meshgrid(i, j, indexing="ij")
    return np.column_stack([(a + 0.5 * (b % 2)).ravel() * spacing, (b * row_h).ravel()])


def _reach_edges(
    lead_xy: FloatArray,
    inner: FloatArray,
    outer: FloatArray,
    spacing: float,
    g: float,
    others: FloatArray,
) -> tuple[FloatArray, IntArray, IntArray]:
    """The lattice of ``spacing`` over the leaders' annuli, less its points within ``g`` of a
    UAV in ``others``, and the pairs (leader, point) with the point inside the leader's
    annulus: ``(points, leader of each pair, point of each pair)``; only points some leader
    reaches are kept."""
    from scipy.spatial import cKDTree

    pts = _lattice(
        (lead_xy - outer[:, None]).min(axis=0), (lead_xy + outer[:, None]).max(axis=0), spacing
    )
    if len(others):
        pts = pts[np.isinf(cKDTree(others).query(pts, distance_upper_bound=g - 1e-9)[0])]
    if len(pts) == 0:
        return pts, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    hits = cKDTree(pts).query_ball_point(lead_xy, outer + 1e-9)
    counts = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    lead_e = np.repeat(np.arange(len(lead_xy), dtype=np.int64), counts)
    pt_e = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.int64, count=int(counts.sum()))
    d = np.hypot(*(pts[pt_e] - lead_xy[lead_e]).T)
    keep = d >= inner[lead_e] - 1e-9
    lead_e, pt_e = lead_e[keep], pt_e[keep]
    used, pt_e = np.unique(pt_e, return_inverse=True)
    return pts[used], lead_e, pt_e.astype(np.int64)


def _spread_spacing(
    lead_xy: FloatArray,
    inner: FloatArray,
    outer: FloatArray,
    g: float,
    others: FloatArray,
    followers: int,
) -> float:
    """The lattice spacing with about ``SPREAD_SLACK`` reachable points per follower (from the
    points the ``g`` lattice offers: their count goes as the inverse square of the spacing),
    at least ``g``."""
    reach = len(_reach_edges(lead_xy, inner, outer, g, g, others)[0])
    return g * max(1.0, math.sqrt(reach / (SPREAD_SLACK * followers)))


def _flow(cap: IntArray, lead_e: IntArray, pt_e: IntArray, n_pts: int) -> tuple[int, IntArray]:
    """A maximum assignment of points to the leaders' followers (leader ``l`` takes up to
    ``cap[l]`` points, each point one follower, only along the pairs ``(lead_e, pt_e)``):
    ``(followers placed, the points taken, grouped by leader in leader order)``."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import maximum_flow

    n_l = len(cap)
    src, sink = 0, n_l + n_pts + 1
    rows = np.concatenate([np.zeros(n_l, dtype=np.int64), 1 + lead_e, 1 + n_l + np.arange(n_pts)])
    cols = np.concatenate([1 + np.arange(n_l), 1 + n_l + pt_e, np.full(n_pts, sink)])
    caps = np.concatenate([cap, np.ones(len(lead_e) + n_pts, dtype=np.int64)]).astype(np.int32)
    graph = csr_array((caps, (rows, cols)), shape=(sink + 1, sink + 1))
    res = maximum_flow(graph, src, sink, method="dinic")
    flow = res.flow.tocoo()
    on = (
        (flow.data > 0) & (flow.row >= 1) & (flow.row <= n_l) & (flow.col > n_l) & (flow.col < sink)
    )
    lead_of, pt_of = flow.row[on] - 1, flow.col[on] - 1 - n_l
    order = np.lexsort((pt_of, lead_of))
    return int(res.flow_value), pt_of[order].astype(np.int64)

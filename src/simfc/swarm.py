"""The multi-layer swarm: the leader/follower hierarchy and the state of every UAV.

The hierarchy (paper Sec. III-A, Fig. 1, assumption b) is arrays: ``parent[i]`` is the index of
the UAV that i follows (-1 for the root), ``layer[i]`` its layer (1 is the backbone). Backbone
leaders are the layer-1 UAVs that follow the root; every other UAV follows a leader of its own
layer or one above, so a follower may itself lead the next layer, to any depth. The paper's
ids: ``L1x`` for the x-th backbone leader (``L11`` is the root), ``Fxy`` for the y-th follower of
``L1x``, ``Fxyz`` for the z-th follower of ``Fxy``, and so on (indices joined with ``.`` when
any of them exceeds 9).

The state is a struct of arrays (:class:`SwarmState`); tree queries are functions.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simfc.errors import InputError
from simfc.formation import (
    SPREAD_REACH,
    DoesNotFitError,
    Envelope,
    interleaved_positions,
    layout,
    min_layer_gap,
    spread_positions,
    tree_offsets,
)
from simfc.scenario import (
    ChannelSection,
    FlockingSection,
    Scenario,
    SensingSection,
    SwarmSection,
)
from simfc.separation import may_spread, start_radius, threat_radius

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Hierarchy:
    """Who follows whom.

    Attributes:
        ids: the UAVs' names, ``(n,)``.
        parent: index of each UAV's leader, ``(n,)``, -1 for the root.
        layer: each UAV's layer, ``(n,)``, 1 for the backbone.
        root: index of the root leader.
    """

    ids: tuple[str, ...]
    parent: IntArray
    layer: IntArray
    root: int

    @property
    def n(self) -> int:
        return len(self.ids)

    @property
    def depth(self) -> int:
        return int(self.layer.max())

    def index(self, uav_id: str) -> int:
        """Index of the UAV called ``uav_id``."""
        try:
            return self.ids.index(uav_id)
        except ValueError:
            raise InputError("id", f"no UAV called {uav_id!r} in this swarm") from None

    def leader_of(self) -> IntArray:
        """``parent`` with the root (every root, for disjoint trees) pointing at itself."""
        return np.where(self.parent >= 0, self.parent, np.arange(self.n))

    def pairs(self) -> tuple[IntArray, IntArray]:
        """The follower-leader pairs ``(follower, leader)``, in UAV order (``n - 1`` of them)."""
        f = np.flatnonzero(self.parent >= 0)
        return f, self.parent[f]

    def children(self, i: int) -> IntArray:
        return np.flatnonzero(self.parent == i)


@dataclass(frozen=True)
class SwarmState:
    """The true state of every UAV at time ``t``.

    Attributes:
        t: time (s).
        pos: positions ``(n, 3)`` (m, east-north-up).
        vel: ground velocities ``(n, 3)`` (m/s).
        omega: turn rates ``(n,)`` (rad/s, counter-clockwise): the smoothed turn rate of each
            UAV's velocity setpoint, i.e. the turn it means to fly (what a leader reports for
            eq. (9)); gusts bend the flown track but not the setpoint.
        energy: energy used so far ``(n,)`` (J), eq. (10).
        distance: distance flown so far ``(n,)`` (m).
    """

    t: float
    pos: FloatArray
    vel: FloatArray
    omega: FloatArray
    energy: FloatArray
    distance: FloatArray


def _tag(indices: list[int], dotted: bool) -> str:
    return ".".join(map(str, indices)) if dotted else "".join(map(str, indices))


def _from_shape(shape: list[int]) -> tuple[list[str], list[int], list[int]]:
    dotted = max(shape) > 9
    ids: list[str] = []
    parent: list[int] = []
    layer: list[int] = []
    paths: list[list[int]] = []
    for x in range(1, shape[0] + 1):
        ids.append("L" + _tag([1, x], dotted))
        parent.append(-1 if x == 1 else 0)
        layer.append(1)
        paths.append([x])
    frontier = list(range(shape[0]))
    for depth, count in enumerate(shape[1:], start=2):
        nxt = []
        for lead in frontier:
            for y in range(1, count + 1):
                path = [*paths[lead], y]
                ids.append("F" + _tag(path, dotted))
                parent.append(lead)
                layer.append(depth)
                paths.append(path)
                nxt.append(len(ids) - 1)
        frontier = nxt
    return ids, parent, layer


def _from_size(size: int, backbone: int) -> tuple[list[str], list[int], list[int]]:
    per = [
        (size - backbone) // backbone + (1 if x < (size - backbone) % backbone else 0)
        for x in range(backbone)
    ]
    dotted = max(backbone, *per) > 9 if per else backbone > 9
    ids = ["L" + _tag([1, x + 1], dotted) for x in range(backbone)]
    parent = [-1] + [0] * (backbone - 1)
    layer = [1] * backbone
    for x, count in enumerate(per):
        for y in range(count):
            ids.append("F" + _tag([x + 1, y + 1], dotted))
            parent.append(x)
            layer.append(2)
    return ids, parent, layer


def _check_explicit(section: SwarmSection) -> tuple[list[str], list[int], list[int]]:
    assert section.uav is not None
    ids = [u.id for u in section.uav]
    seen: set[str] = set()
    for k, uid in enumerate(ids):
        if uid in seen:
            raise InputError(f"swarm.uav.{k}.id", f"duplicate id {uid!r}")
        seen.add(uid)
    where = {uid: k for k, uid in enumerate(ids)}
    roots = [u.id for u in section.uav if u.follows is None]
    if len(roots) != 1:
        raise InputError(
            "swarm.uav",
            "exactly one UAV must have no 'follows' (the root); "
            f"found {len(roots)}" + (f": {', '.join(roots)}" if roots else ""),
        )
    parent: list[int] = []
    for k, u in enumerate(section.uav):
        if u.follows is None:
            if u.layer != 1:
                raise InputError(f"swarm.uav.{k}.layer", f"the root {u.id!r} must be in layer 1")
            parent.append(-1)
            continue
        if u.follows not in where:
            raise InputError(
                f"swarm.uav.{k}.follows", f"{u.id!r} follows unknown UAV {u.follows!r}"
            )
        lead = section.uav[where[u.follows]]
        if u.layer < lead.layer:
            raise InputError(
                f"swarm.uav.{k}.layer",
                f"{u.id!r} (layer {u.layer}) is above its leader {lead.id!r} (layer {lead.layer})",
            )
        parent.append(where[u.follows])
    # every chain of leaders must end at the root (no cycles)
    for k in range(len(ids)):
        hops, j = 0, k
        while parent[j] != -1:
            j = parent[j]
            hops += 1
            if hops > len(ids):
                raise InputError(
                    f"swarm.uav.{k}.follows",
                    f"{ids[k]!r} is in a cycle of leaders that never reaches the root",
                )
    return ids, parent, [u.layer for u in section.uav]


MAX_BRANCHING = 8  # followers per leader in a hierarchy chosen from swarm.size alone
MAX_DEPTH = 8


def auto_shape(
    size: int,
    env: Envelope,
    layer_step_m: float,
    interleave: bool,
    max_layer_uavs: int = 0,
    spread: bool = True,
) -> tuple[list[int], bool]:
    """A hierarchy for ``size`` UAVs, as a shape whose tree is cut to ``size``, and whether
    its layers are spread (the tree then cut by :func:`_balanced_cut`, else :func:`_cut`).

    For each depth from 2 up, the most even shape (backbone and followers per leader, at most
    ``MAX_BRANCHING + 1`` and ``MAX_BRANCHING``); the first such
    shape whose start formation fits with clusters apart wins, else (``interleave``, the layer
    separation scheme) the first that fits with clusters interleaved on the greedy lattice
    packing, else (``spread``) the first whose layers spread over the ground their leaders
    reach (:func:`simfc.formation.spread_positions`, the last layer shared out over the
    leaders).

    Raises:
        InputError: when no such shape of at most ``MAX_DEPTH`` layers fits.
    """
    shape, spread_ = _auto_shape(size, env, layer_step_m, interleave, max_layer_uavs, spread)
    return list(shape), spread_


@functools.lru_cache(maxsize=64)
def _auto_shape(
    size: int,
    env: Envelope,
    layer_step_m: float,
    interleave: bool,
    max_layer_uavs: int,
    spread: bool,
) -> tuple[tuple[int, ...], bool]:
    """:func:`auto_shape`, memoised: every part that rebuilds a run's hierarchy
    (:func:`hierarchy_of`) asks again, and a spread search of 10^5 UAVs takes minutes."""
    shapes = []
    for depth in range(2, MAX_DEPTH + 1):
        best: tuple[int, int, list[int]] | None = None
        for b in range(1, MAX_BRANCHING + 1):
            backbone = max(1, math.ceil(size / sum(b**k for k in range(depth))))
            if backbone <= MAX_BRANCHING + 1 and (best is None or max(backbone, b) < best[0]):
                best = (max(backbone, b), b, [backbone] + [b] * (depth - 1))
        if best is not None:
            shapes.append(best[2])
    trees = []
    for shape in shapes:
        tree = _tree(shape, size, layer_step_m)
        trees.append(tree)
        _, par, _, z, _ = tree
        try:
            tree_offsets(par, z, 0, np.zeros(len(par)), env)
        except DoesNotFitError:
            continue
        return tuple(shape), False
    if interleave:
        # where no even shape keeps every layer's channel within its bound, the tapered ones
        tapered = (
            (_tree(s, size, layer_step_m) for s in _tapered_shapes(size, max_layer_uavs))
            if max_layer_uavs
            else ()
        )
        # interleaved clusters must hear each other: one channel per layer, so no layer
        # below the backbone may hold more UAVs than one channel carries (0: no limit)
        within = [
            t
            for t in itertools.chain(trees, tapered)
            if not max_layer_uavs or np.bincount(t[2])[2:].max(initial=0) <= max_layer_uavs
        ]
        for shape, par, lay, z, ids_ in within:
            try:
                interleaved_positions(par, lay, z, 0, env, ids_)
            except InputError:
                continue
            return tuple(shape), False
        # spread: the shallowest shape whose followers start in the inner part of their band
        # (SPREAD_REACH), else the shallowest that fits at all
        for reach in SPREAD_REACH if spread else ():
            for shape, _, lay, _, _ in within:
                if not _room_for_layers(lay, env, reach):
                    continue
                _, par, lay, z, ids_ = _tree(shape, size, layer_step_m, _balanced_cut)
                try:
                    spread_positions(par, lay, z, 0, env, ids_, reach)
                except InputError:
                    continue
                return tuple(shape), True
    shared = (
        f", with interleaved clusters at most {max_layer_uavs} UAVs per layer (the channel a "
        "layer shares: network.channel.per_layer_max_uavs, which network.backend = ideal, "
        "carrying any load, may raise)"
        if interleave and 0 < max_layer_uavs < size  # (a bound of size or more binds none)
        else ""
    )
    raise InputError(
        "swarm.size",
        f"no hierarchy of up to {MAX_DEPTH} layers with up to {MAX_BRANCHING} followers per "
        f"leader fits {size} UAVs inside [r1, r2]{shared} (raise flocking.r2_m or lower "
        "flocking.r1_m, or give swarm.shape)",
    )


def _room_for_layers(layer: IntArray, env: Envelope, reach: float) -> bool:
    """A necessary condition for a spread layout (cheap, to skip the shapes that cannot fit
    before laying them out): every layer's UAVs have room on the ``min_gap`` lattice within
    the disc its leaders can reach from the root, ``reach`` of the band's width a layer."""
    step = env.inner + reach * (env.outer - env.inner)
    cell = math.sqrt(3.0) / 2.0 * env.min_gap**2
    counts = np.bincount(layer)[1:]
    room = [math.pi * (k * step + env.min_gap) ** 2 / cell for k in range(1, len(counts) + 1)]
    return bool(np.all(counts <= np.asarray(room)))


Cut = Callable[[list[str], list[int], list[int], int], tuple[list[str], list[int], list[int]]]


def _tree(
    shape: list[int], size: int, layer_step_m: float, cut: Cut | None = None
) -> tuple[list[int], IntArray, IntArray, FloatArray, tuple[str, ...]]:
    """A shape's tree cut to ``size`` (by ``cut``, :func:`_cut` by default): ``(shape,
    parent, layer, z, ids)``, each layer ``layer_step_m`` below the one above."""
    ids, parent, layer = (cut or _cut)(*_from_shape(shape), size)
    par, lay = np.asarray(parent, dtype=np.int64), np.asarray(layer, dtype=np.int64)
    z = (-layer_step_m * (lay - 1.0)).astype(np.float64)
    return shape, par, lay, z, tuple(ids)


def _tapered_shapes(size: int, max_layer_uavs: int) -> list[list[int]]:
    """Shapes for ``size`` UAVs whose layers grow by up to ``b`` followers per leader until the
    next would hold more than ``max_layer_uavs``, then by fewer (one follower per leader at
    least: a layer of single followers, each below its leader). One per depth, the shallowest
    first; within a depth the most even (least ``max(backbone, b)``), then the fewest UAVs cut."""
    out = []
    for depth in range(3, MAX_DEPTH + 1):
        best: tuple[int, int, list[int]] | None = None
        for b in range(2, MAX_BRANCHING + 1):
            for backbone in range(1, min(MAX_BRANCHING + 1, max_layer_uavs) + 1):
                shape, count, total = [backbone], backbone, backbone
                for _ in range(depth - 1):
                    branch = max(1, min(b, max_layer_uavs // count))
                    shape.append(branch)
                    count *= branch
                    total += count
                if total < size or count > max_layer_uavs:
                    continue
                key = (max(backbone, b), total)
                if best is None or key < best[:2]:
                    best = (*key, shape)
        if best is not None:
            out.append(best[2])
    return out


def _balanced_cut(
    ids: list[str], parent: list[int], layer: list[int], size: int
) -> tuple[list[str], list[int], list[int]]:
    """A shape's tree cut to ``size`` with the last, partial layer shared out over every
    leader of the layer above (first followers first, then second ones, ...), not given to
    the first leaders in full (:func:`_cut`): a spread layout's last layer then covers all
    the ground below the one above, not one side of it
    (:func:`simfc.formation.spread_positions`)."""
    if size >= len(ids):
        return ids, parent, layer
    lay = np.asarray(layer, dtype=np.int64)
    par = np.asarray(parent, dtype=np.int64)
    last = int(lay[size - 1])
    before = int(np.sum(lay < last))
    in_last = np.flatnonzero(lay == last)
    # the rank of each among its siblings (a leader's followers are consecutive ids)
    lead = par[in_last]
    start = np.flatnonzero(np.r_[True, lead[1:] != lead[:-1]])
    rank = np.arange(len(in_last)) - np.repeat(start, np.diff(np.r_[start, len(in_last)]))
    keep_last = np.sort(in_last[np.lexsort((in_last, rank))[: size - before]])
    keep = np.concatenate([np.arange(before), keep_last])
    new_index = np.full(len(ids), -1, dtype=np.int64)
    new_index[keep] = np.arange(len(keep))
    return (
        [ids[i] for i in keep.tolist()],
        [int(new_index[par[i]]) if par[i] >= 0 else -1 for i in keep.tolist()],
        [int(lay[i]) for i in keep.tolist()],
    )


def _cut(
    ids: list[str], parent: list[int], layer: list[int], size: int
) -> tuple[list[str], list[int], list[int]]:
    """The first ``size`` UAVs of a shape's tree (its ids are in layer order, so every kept
    UAV's leader is kept)."""
    return ids[:size], parent[:size], layer[:size]


def _shape_for_size(
    section: SwarmSection,
    flocking: FlockingSection | None,
    channel: ChannelSection | None,
    sensing: SensingSection | None,
) -> tuple[list[int], bool]:
    """:func:`build_hierarchy`'s shape for ``swarm.size`` alone, and whether it is spread
    (:func:`auto_shape`)."""
    assert section.size is not None
    size = section.size
    f = flocking if flocking is not None else FlockingSection()
    c = channel if channel is not None else ChannelSection()
    s = sensing if sensing is not None else SensingSection()
    interleave = f.threat_scope == "layer" and c.channel_plan != "per-cluster"
    limit = c.per_layer_max_uavs if c.channel_plan == "auto" else 0
    scheme, wide = threat_radius(f), start_radius(f, s)
    spread = may_spread(s, f)

    def shape_on(r_t: float) -> tuple[list[int], bool]:
        env = Envelope.of(f.r1_m, f.r2_m, r_t)
        return auto_shape(size, env, section.layer_step_m, interleave, limit, spread)

    if wide == scheme:
        return shape_on(scheme)
    try:
        return shape_on(wide)
    except InputError as exc:
        from simfc.sensing import BEARING_BLIND, bearing_sigma_m

        sigma = bearing_sigma_m(s.gnss)
        # (wide differs from scheme only for the layer scheme on fixes, no radius given)
        if BEARING_BLIND * sigma < scheme:
            return shape_on(scheme)  # the fixes tell bearings at the scheme's radius
        what = exc.reason.split(" (raise")[0]
        raise InputError(
            "swarm.size",
            f"{what}, with same-layer UAVs {wide + f.r1_m:.1f} m apart: sensing.gnss's "
            f"errors ({sigma:.1f} m an axis of a pair's offset) tell a neighbour's bearing "
            f"only beyond {BEARING_BLIND * sigma:.1f} m (raise flocking.r2_m, better "
            "receivers, or give swarm.shape)",
        ) from None


def build_hierarchy(
    section: SwarmSection,
    flocking: FlockingSection | None = None,
    channel: ChannelSection | None = None,
    sensing: SensingSection | None = None,
) -> Hierarchy:
    """The hierarchy a ``[swarm]`` section describes (checked).

    ``size`` alone (no ``backbone``) chooses the hierarchy (:func:`auto_shape`) for the radii
    of ``flocking``, the channel plan of ``channel`` and the receivers of ``sensing`` (the
    defaults when None): clusters interleave only where one channel per layer can carry
    them, and same-layer UAVs start outside the threat radius the run flies with
    (:func:`simfc.separation.threat_radius`, widened for the receivers' errors). Where no
    shape holds that spacing, the shape chosen on the scheme's radius ``r1 + max(r1, 4 m)``
    (its start formation then falls back to it, ``world.initial_state``) while the fixes
    tell bearings at that radius; fixes that need the wider radius to tell them are refused.

    Raises:
        InputError: unknown leader, a cycle, no root or two roots, a follower above its
            leader; no shape for ``size`` (names the parameters).
    """
    if section.shape is not None:
        ids, parent, layer = _from_shape(section.shape)
    elif section.size is not None and section.backbone is None:
        shape, spread = _shape_for_size(section, flocking, channel, sensing)
        cut = _balanced_cut if spread else _cut
        ids, parent, layer = cut(*_from_shape(shape), section.size)
    elif section.size is not None:
        ids, parent, layer = _from_size(section.size, section.backbone or 1)
    else:
        ids, parent, layer = _check_explicit(section)
    par = np.asarray(parent, dtype=np.int64)
    return Hierarchy(
        ids=tuple(ids),
        parent=par,
        layer=np.asarray(layer, dtype=np.int64),
        root=int(np.flatnonzero(par == -1)[0]),
    )


def hierarchy_of(scenario: Scenario) -> Hierarchy:
    """The hierarchy a scenario flies (:func:`build_hierarchy` on its swarm, radii, channel
    plan and receivers): what every part that rebuilds a run's hierarchy must use."""
    return build_hierarchy(
        scenario.swarm, scenario.flocking, scenario.network.channel, scenario.sensing
    )


def layer_altitudes(section: SwarmSection, depth: int) -> FloatArray:
    """Altitude of each layer (index 0 is layer 1): as given, then ``layer_step_m`` lower each.

    Raises:
        InputError: a layer below the given ones would fly at or below the ground (z = 0,
            where a crashed UAV lies); given altitudes may be below it (a valley under the
            take-off point), a step that takes a deep tree underground is a mistake.
    """
    given = list(section.layer_altitude_m or [100.0])
    named = len(given)
    while len(given) < depth:
        given.append(given[-1] - section.layer_step_m)
    for k in range(named, depth):
        if given[k] <= 0.0:
            raise InputError(
                "swarm.layer_step_m",
                f"{section.layer_step_m:g} m a layer puts layer {k + 1} of {depth} at "
                f"{given[k]:g} m, at or below the ground (z = 0); give a smaller step, the "
                "layers' altitudes (swarm.layer_altitude_m) or fewer layers",
            )
    return np.asarray(given[:depth], dtype=np.float64)


def initial_positions(
    section: SwarmSection,
    hierarchy: Hierarchy,
    root_xy: FloatArray,
    heading_rad: float,
    r1_m: float,
    rng: np.random.Generator,
    r2_m: float = 70.0,
    threat_m: float | None = None,
    threat_scope: str = "siblings",
    spread: bool = False,
) -> FloatArray:
    """Initial positions ``(n, 3)``: the root at ``root_xy``, the formation round it.

    The layout is :mod:`simfc.formation`'s: every follower inside ``[r1, r2]`` of its leader
    with room to spare, no two UAVs of one layer closer than ``threat_m + r1``, clusters
    apart (or interleaved on a lattice, for the layer scheme, where apart does not fit; with
    ``spread``, the interleaved layers spread over the ground their leaders reach:
    :func:`simfc.formation.spread_positions`);
    backbone leaders on a ring of ``leader_spacing_m`` round the root and followers on a ring
    of ``follower_radius_m`` round their leader where that fits, tighter or on more rings
    where not. The whole formation is turned to the root's initial heading. The explicit form may
    place UAVs itself (``position_m``, relative to the root's start; not checked).

    Raises:
        InputError: when the tree cannot be laid out inside ``[r1, r2]``, or
            ``initial_jitter_m`` would bring two UAVs closer than r1.
    """
    n = hierarchy.n
    alt = layer_altitudes(section, hierarchy.depth)
    z = alt[hierarchy.layer - 1]
    env = Envelope.of(r1_m, r2_m, threat_m)
    preferred = np.full(n, section.follower_radius_m)
    preferred[hierarchy.root] = section.leader_spacing_m
    interleave = threat_scope == "layer"
    planned = layout(
        hierarchy.parent, z, hierarchy.root, preferred, env, hierarchy.ids, r2_m, interleave
    )
    xy = np.zeros((n, 2))
    xy[hierarchy.root] = root_xy
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    rot = np.array([[c, -s], [s, c]])
    explicit = {u.id: u.position_m for u in (section.uav or []) if u.position_m is not None}
    if planned is None:  # clusters must share ground: they interleave on a lattice
        lay_out = spread_positions if spread else interleaved_positions
        rel = lay_out(hierarchy.parent, hierarchy.layer, z, hierarchy.root, env, hierarchy.ids)
        xy = root_xy + rel @ rot.T
        order: list[int] = []
        children: dict[int, list[int]] = {}
    else:
        offsets, order, children = planned
    # leaders before their followers: breadth-first from the root
    for lead in order:
        kids = children.get(lead, [])
        if kids:
            xy[kids] = xy[lead] + offsets[lead] @ rot.T
    for kid in range(n):
        if hierarchy.ids[kid] in explicit:
            xy[kid] = root_xy + np.asarray(explicit[hierarchy.ids[kid]], dtype=np.float64)
    if section.initial_jitter_m > 0:
        r = section.initial_jitter_m * np.sqrt(rng.random(n))
        a = 2.0 * math.pi * rng.random(n)
        jitter: FloatArray = np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
        jitter[hierarchy.root] = 0.0
        xy += jitter
    pos = np.column_stack([xy, z])
    if section.initial_jitter_m > 0 and min_layer_gap(pos, hierarchy.layer, r1_m) < r1_m:
        raise InputError(
            "swarm.initial_jitter_m",
            f"{section.initial_jitter_m:g} m of jitter brings two UAVs closer than "
            f"r1 ({r1_m:g} m) at the start; use at most {env.min_gap / 4:g} m",
        )
    return pos

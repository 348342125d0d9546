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

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simfc.errors import InputError
from simfc.scenario import SwarmSection

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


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


def build_hierarchy(section: SwarmSection) -> Hierarchy:
    """The hierarchy a ``[swarm]`` section describes (checked).

    Raises:
        InputError: unknown leader, a cycle, no root or two roots, a follower above its leader.
    """
    if section.shape is not None:
        ids, parent, layer = _from_shape(section.shape)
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


def layer_altitudes(section: SwarmSection, depth: int) -> FloatArray:
    """Altitude of each layer (index 0 is layer 1): as given, then ``layer_step_m`` lower each."""
    given = list(section.layer_altitude_m or [100.0])
    while len(given) < depth:
        given.append(given[-1] - section.layer_step_m)
    return np.asarray(given[:depth], dtype=np.float64)


def _depth(parent: IntArray, i: int) -> int:
    d = 0
    while parent[i] >= 0:
        i = int(parent[i])
        d += 1
    return d


def _offsets(k: int, radius: float, min_gap: float) -> FloatArray:
    """``k`` horizontal offsets round a leader: a ring when it fits, else a sunflower disc.

    Neighbours on the ring are a chord ``2 R sin(pi / k)`` apart (not the arc), and the disc
    starts ``min_gap`` out, so no two offsets, and no offset and the leader at the centre, are
    closer than ``min_gap``.
    """
    if k == 0:
        return np.zeros((0, 2))
    if k == 1 or 2.0 * radius * math.sin(math.pi / k) >= min_gap:
        ang = 2.0 * math.pi * np.arange(k) / k + math.pi / 2.0
        return radius * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    inner = min_gap
    outer = math.sqrt(inner**2 + k * min_gap**2 / math.pi * 1.2)
    i = np.arange(k)
    r = np.sqrt(inner**2 + (outer**2 - inner**2) * (i + 0.5) / k)
    theta = i * GOLDEN_ANGLE
    return np.stack([r * np.cos(theta), r * np.sin(theta)], axis=-1)


def initial_positions(
    section: SwarmSection,
    hierarchy: Hierarchy,
    root_xy: FloatArray,
    heading_rad: float,
    r1_m: float,
    rng: np.random.Generator,
) -> FloatArray:
    """Initial positions ``(n, 3)``: the root at ``root_xy``, the formation round it.

    Backbone leaders sit on a ring of ``leader_spacing_m`` round the root, followers on a ring
    of ``follower_radius_m`` round their leader (sunflower discs for big clusters), turned to
    the root's initial heading, and spaced so that no two clusters overlap; the explicit form
    may place UAVs itself (``position_m``, relative to the root's start).
    """
    n = hierarchy.n
    alt = layer_altitudes(section, hierarchy.depth)
    xy = np.zeros((n, 2))
    placed = np.zeros(n, dtype=bool)
    xy[hierarchy.root] = root_xy
    placed[hierarchy.root] = True
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    rot = np.array([[c, -s], [s, c]])
    explicit = {u.id: u.position_m for u in (section.uav or []) if u.position_m is not None}
    min_gap = 3.0 * r1_m
    children: dict[int, list[int]] = {}
    for i, p in enumerate(hierarchy.parent.tolist()):
        if p >= 0:
            children.setdefault(p, []).append(i)
    # offsets bottom-up: a leader's children are spaced so that their own clusters (of
    # horizontal extent ``extent``) do not overlap, so the start is free of collisions
    extent = np.zeros(n)
    offsets: dict[int, FloatArray] = {}
    by_depth = sorted(children, key=lambda i: -_depth(hierarchy.parent, i))
    for lead in by_depth:
        kids = children[lead]
        radius = section.leader_spacing_m if lead == hierarchy.root else section.follower_radius_m
        gap = min_gap + 2.0 * float(max(extent[k] for k in kids))
        offs = _offsets(len(kids), radius, gap) @ rot.T
        offsets[lead] = offs
        reach = np.hypot(offs[:, 0], offs[:, 1]) + np.array([extent[k] for k in kids])
        extent[lead] = float(reach.max())
    # place leaders before their followers: breadth-first from the root
    order = [hierarchy.root]
    for lead in order:
        kids = children.get(lead, [])
        for kid, off in zip(kids, offsets.get(lead, np.zeros((0, 2))), strict=True):
            if hierarchy.ids[kid] in explicit:
                xy[kid] = root_xy + np.asarray(explicit[hierarchy.ids[kid]], dtype=np.float64)
            else:
                xy[kid] = xy[lead] + off
            placed[kid] = True
        order.extend(kids)
    if section.initial_jitter_m > 0:
        r = section.initial_jitter_m * np.sqrt(rng.random(n))
        a = 2.0 * math.pi * rng.random(n)
        jitter: FloatArray = np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
        jitter[hierarchy.root] = 0.0
        xy += jitter
    z = alt[hierarchy.layer - 1]
    return np.column_stack([xy, z])

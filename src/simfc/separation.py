"""Separation: which UAVs a UAV keeps apart from, what it knows of them, at what radius.

Two schemes, chosen by ``flocking.threat_scope`` (``docs/model.md``, "Separation"):

- ``"siblings"``, the paper's: the neighbour set N_i of eq. (2) is the UAVs that follow the
  same leader, and the threat set (3)/(12) is those closer than r1 (``threat_radius_m`` unset).
  UAVs of other clusters are never seen: two clusters of one layer can collide.
- ``"layer"``, the default: every UAV of one's own layer is a neighbour. Physically: the UAVs
  of one layer share a channel (the paper's assumption d, ``network.channel.channel_plan =
  "per-layer"``), so each UAV hears its layer's presence beacons, locations and statuses, and
  ranges their senders by RSS; UAVs of other layers fly a layer step apart in altitude. The
  threat set is every neighbour estimated within ``threat_radius_m`` (default ``r1 + max(r1,
  4 m)``), by RSS (eq. (12) at that radius) or by the fused distance, now or at the pair's
  closest approach within ``threat_horizon_s`` (:func:`closest_approach`: the relative
  velocity from the beacons' reported velocities), so the repulsion of eq. (5) starts
  before two UAVs are closer than r1, not after; threatened pairs also part vertically
  (:func:`simfc.controllers.simfc.vertical_resolution`).

Functions here are used by the simulator (all rows) and by a field agent (its own row).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeGuard

import numpy as np
from numpy.typing import NDArray

from simfc.scenario import FlockingSection, SensingSection
from simfc.vec import dot_rows

if TYPE_CHECKING:
    from simfc.controllers.base import Observation
    from simfc.swarm import Hierarchy

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


GNSS_MARGIN_SIGMAS = 2.5  # the layer scheme's threat radius covers this many pair-offset sigmas


def scheme_radius(r1_m: float) -> float:
    """The layer scheme's threat radius before any widening for the receivers' errors (m):
    ``r1 + max(r1, 4 m)``."""
    return r1_m + max(r1_m, 4.0)


WIDEN_MAX_OF_R2 = 1.0 / 3.0  # beyond the scheme's own radius, r_t is widened up to r2 / 3


def threat_radius(section: FlockingSection, sensing: SensingSection | None = None) -> float:
    """The radius of the threat set (m): as given, else r1 for the paper's scheme and
    ``r1 + max(r1, 4 m)`` for the layer scheme, widened to ``r1 + 2.5 sigma`` where a pair's
    offset comes from GNSS fixes (``sensing`` realistic), sigma being one axis of the offset's
    error (:func:`simfc.sensing.bearing_sigma_m`; the default receivers': 2.24 m, so 7.6 m at
    r1 = 2 m). A pair is then pushed apart from a distance its fixes' errors rarely reverse
    (``docs/model.md``, "the threat radius and the receivers").

    Fixes that cannot tell a bearing at the scheme's own radius (``BEARING_BLIND`` sigmas
    beyond it) widen it up to ``r2 / 3`` (``WIDEN_MAX_OF_R2``), where ``r1 + 2.5 sigma``
    would be more, as long as they tell the bearing there; fixes worse than that (20 m
    receivers) keep the scheme's radius and fly "blind" (:func:`bearings_trusted`)."""
    if section.threat_radius_m is not None:
        return section.threat_radius_m
    if section.threat_scope == "siblings":
        return section.r1_m
    scheme = scheme_radius(section.r1_m)
    if sensing is None or sensing.mode == "ideal":
        return scheme
    from simfc.sensing import BEARING_BLIND, bearing_sigma_m

    sigma = bearing_sigma_m(sensing.gnss)
    wide = section.r1_m + max(scheme - section.r1_m, GNSS_MARGIN_SIGMAS * sigma)
    if BEARING_BLIND * sigma < scheme:
        return wide  # the margin of stop 22 (the region before the cap existed)
    cap = max(scheme, WIDEN_MAX_OF_R2 * section.r2_m)
    wide = min(wide, cap)
    return wide if BEARING_BLIND * sigma < wide else scheme


def _layer_scheme_on_fixes(
    sensing: SensingSection | None, section: FlockingSection
) -> TypeGuard[SensingSection]:
    """Does the layer scheme choose its own radius on GNSS fixes (realistic sensing, no
    radius given)? Only then do the receivers' errors widen it or move the start."""
    return (
        sensing is not None
        and sensing.mode != "ideal"
        and section.threat_scope == "layer"
        and section.threat_radius_m is None
    )


def widened_for_bearings(sensing: SensingSection | None, section: FlockingSection) -> bool:
    """Is the layer scheme's threat radius widened past the scheme's own because the fixes
    could not tell a bearing at it (``BEARING_BLIND`` sigmas at or beyond ``r1 + max(r1, 4
    m)``: receivers between about 2 m / 1 m and 7 m / 3 m)? There the radius is mostly a
    margin for the fixes' errors: the start keeps one sigma more (:func:`start_radius`) and
    a follower outside its band may chase its leader closing on threats beyond the scheme's
    radius (``FlockingParams.chase_radius``)."""
    if not _layer_scheme_on_fixes(sensing, section):
        return False
    from simfc.sensing import BEARING_BLIND, bearing_sigma_m

    blind_at = BEARING_BLIND * bearing_sigma_m(sensing.gnss)
    return scheme_radius(section.r1_m) <= blind_at < threat_radius(section, sensing)


def start_radius(section: FlockingSection, sensing: SensingSection | None = None) -> float:
    """The radius a start formation keeps same-layer UAVs outside of (by r1 more): the threat
    radius flown (:func:`threat_radius`); one sigma of a pair's offset more where it is
    widened for the fixes to tell bearings at all (:func:`widened_for_bearings`); and for the
    layer scheme on fixes that cannot tell a bearing at it (:func:`bearings_trusted` false:
    receivers of 10 m and worse) at least ``BEARING_BLIND`` sigmas, so that every pair starts
    where its fixes still tell its bearing (``docs/model.md``, "the threat radius and the
    receivers")."""
    r_t = threat_radius(section, sensing)
    if not _layer_scheme_on_fixes(sensing, section):
        return r_t
    from simfc.sensing import BEARING_BLIND, bearing_sigma_m

    sigma = bearing_sigma_m(sensing.gnss)
    if widened_for_bearings(sensing, section):
        return r_t + sigma
    if bearings_trusted(sensing, section):
        return r_t
    return max(r_t, BEARING_BLIND * sigma)


def may_spread(sensing: SensingSection | None, section: FlockingSection) -> bool:
    """May a start formation spread its interleaved layers over the ground their leaders
    reach (:func:`simfc.formation.spread_positions`, where the compact packing has no room)?
    Not for the layer scheme on fixes that cannot tell a bearing at the threat radius
    (:func:`bearings_trusted` false: receivers of 10 m and worse): spread, 200 such UAVs on a
    circle collided 9-17 times in 60 s and 400 of them 42-67 times, so those sizes stay
    refused, as they were when no layout held them."""
    if section.threat_scope != "layer":
        return False
    return not _layer_scheme_on_fixes(sensing, section) or bearings_trusted(sensing, section)


def neighbor_ok(h: Hierarchy, neighbors: str, scope: str, i: IntArray, j: IntArray) -> BoolArray:
    """Pairs ``(i, j)`` that i may treat as neighbours.

    Args:
        neighbors: the controller's ``ControllerSpec.neighbors`` (``"all"`` or ``"siblings"``).
        scope: ``flocking.threat_scope``.
    """
    if neighbors == "all":
        return i != j
    if scope == "layer":
        return (h.layer[i] == h.layer[j]) & (i != j)
    return (h.parent[i] == h.parent[j]) & (h.parent[i] >= 0) & (i != j)


def hears_beacon(
    h: Hierarchy, uplink_channel: IntArray, neighbors: str, scope: str, i: IntArray, j: IntArray
) -> BoolArray:
    """Does ``j`` take in ``i``'s presence beacon? It must share i's uplink channel and, for
    sibling-scoped controllers under the paper's scheme, i's leader."""
    same = uplink_channel[i] == uplink_channel[j]
    if neighbors == "siblings" and scope == "siblings":
        same &= h.parent[i] == h.parent[j]
    return same & (i != j)


def closing_factor(h: Hierarchy, uplink_channel: IntArray, neighbors: str, scope: str) -> IntArray:
    """``(n,)`` how many speed thresholds a steady UAV and anyone who hears its beacons can
    close at, at most (:func:`simfc.protocol.beacon_idle_s`): each steady follower flies within
    one threshold of its leader, so two UAVs ``a`` and ``b`` generations below their common
    ancestor close at up to ``a + b`` thresholds. 2 where only siblings hear the beacons;
    under the layer scheme ``d_i + D``, ``d_i`` the UAV's depth below the root and ``D`` the
    deepest on its channel (the common ancestor is at worst the root)."""
    if neighbors == "siblings" and scope == "siblings":
        return np.full(h.n, 2, dtype=np.int64)
    depth = np.zeros(h.n, dtype=np.int64)
    up = h.parent.copy()
    while np.any(up >= 0):
        on = up >= 0
        depth += on
        up = np.where(on, h.parent[np.maximum(up, 0)], -1)
    deepest = np.zeros(int(uplink_channel.max(initial=0)) + 1, dtype=np.int64)
    np.maximum.at(deepest, uplink_channel, depth)
    return np.maximum(depth + deepest[uplink_channel], 1)


VERTICAL_MARGIN = 0.2  # of r1, kept between two adjacent layers' largest offsets


def vertical_room(section: FlockingSection, altitudes: NDArray[np.float64]) -> float:
    """The largest vertical offset (m) a UAV may take to resolve a threat (layer scheme):
    ``1.5 r1``, less where two adjacent layers' offsets toward each other would leave them
    closer than ``r1`` plus ``VERTICAL_MARGIN`` r1 (the altitude hold overshoots an offset by a
    few centimetres, and UAVs of two layers do not hear each other); 0 for the paper's scheme
    (horizontal commands only)."""
    if section.threat_scope != "layer":
        return 0.0
    room = 1.5 * section.r1_m
    if len(altitudes) > 1:
        gap = float(np.min(np.abs(np.diff(altitudes))))
        room = min(room, max(0.0, 0.5 * (gap - (1.0 + VERTICAL_MARGIN) * section.r1_m)))
    return room


def closest_approach(
    offset: NDArray[np.float64], rel_vel: NDArray[np.float64], horizon_s: float
) -> NDArray[np.float64]:
    """Each pair's offset ``q_i - q_j`` at its closest approach within ``horizon_s``,
    ``(p, 3)``: now, if the pair is parting or ``horizon_s`` is 0; else at
    ``t* = min(-(dq . dv) / |dv|^2, horizon_s)`` with ``rel_vel = v_i - v_j``."""
    if horizon_s <= 0.0 or len(offset) == 0:
        return offset
    dv2 = dot_rows(rel_vel, rel_vel)
    closing = -dot_rows(offset, rel_vel)
    t_star = np.divide(closing, dv2, out=np.zeros(len(offset)), where=dv2 > 1e-12)
    t_star = np.clip(t_star, 0.0, horizon_s)
    return offset + rel_vel * t_star[:, None]


def company(obs: Observation) -> BoolArray:
    """``(n,)`` rows that know a UAV other than their leader within the neighbour radius (a
    pair of their observation)."""
    nb = obs.pair_i if obs.pair_leader is None else obs.pair_i[~obs.pair_leader]
    return np.bincount(nb, minlength=obs.n) > 0


def unsure(obs: Observation, follower: BoolArray, deaf: BoolArray | None = None) -> BoolArray:
    """``(n,)`` followers unsure of their surroundings: holding for want of leader knowledge
    (``follower``: the rows that have a leader; a holding one hovers while the formation flies
    on), or ``deaf`` (:func:`simfc.knowledge.leader_unheard`: their receiver hears nothing, so
    they cannot know who comes near, but their own beacons still reach them)."""
    out = follower & ~obs.has_leader
    return out if deaf is None else out | (follower & deaf)


def manoeuvring(
    obs: Observation, threshold_mps: float, unsure_rows: BoolArray | None = None
) -> BoolArray:
    """``(n,)`` followers whose horizontal velocity is more than ``threshold_mps`` off their
    leader's known velocity (they fly through the formation, not with it), or that have a
    threat (both of a closing pair must hear each other often), or that are unsure of their
    surroundings (:func:`unsure`) and know nobody near: whoever comes must hear them soon.
    An unsure follower with company beacons at the plain rate (:func:`beacon_needed`): in a
    dense swarm on a channel that is losing frames already, faster beacons would load it
    further."""
    dv = obs.vel[:, :2] - obs.leader_vel[:, :2]
    off = obs.has_leader & (dot_rows(dv, dv) > threshold_mps * threshold_mps)
    threatened = np.bincount(obs.pair_i[obs.pair_threat], minlength=obs.n) > 0
    out = off | (obs.has_leader & threatened)
    if unsure_rows is not None:
        out = out | (unsure_rows & ~company(obs))
    return out


def beacon_needed(
    obs: Observation, manoeuvres: BoolArray, unsure_rows: BoolArray | None = None
) -> BoolArray:
    """``(n,)`` followers whose presence beacon someone needs now: they know a UAV other than
    their leader within the neighbour radius (:func:`company`; its beacons let it range them),
    or they manoeuvre (``manoeuvres``, :func:`manoeuvring`: the UAVs they pass must hear
    them), or they are unsure of their surroundings (``unsure_rows``, :func:`unsure`). The
    others beacon once every idle period only (:func:`simfc.protocol.beacon_idle_s`)."""
    need = company(obs) | manoeuvres
    mine = obs.has_leader
    if unsure_rows is not None:
        need = need | unsure_rows
        mine = mine | unsure_rows
    return mine & need


def hold_when_hemmed(sensing: SensingSection, flocking: FlockingSection) -> bool:
    """May a UAV hemmed in by threats above and below hold its altitude (else it goes back to
    its layer, :func:`simfc.controllers.simfc.vertical_resolution`)? Where the fixes tell a
    threat's bearing at the threat radius (ideal sensing, or ``BEARING_BLIND`` bearing sigmas
    below ``r_t``): the horizontal separation then sorts out what holding leaves. With fixes
    20 m off it cannot, and a hold keeps the +-dz levels crowded (``docs/safety.md``: the
    poor-GNSS circle's collisions tripled with the hold, the 200-UAV circle's went to 0)."""
    return sensing.mode == "ideal" or bearings_trusted(sensing, flocking)


def bearings_trusted(sensing: SensingSection, flocking: FlockingSection) -> bool:
    """Do the GNSS fixes tell a neighbour's bearing at the threat radius? Where
    ``BEARING_BLIND`` sigmas of a pair's offset are below the radius flown
    (:func:`threat_radius`, widened for them where it can be)."""
    from simfc.sensing import BEARING_BLIND, bearing_sigma_m

    return BEARING_BLIND * bearing_sigma_m(sensing.gnss) < threat_radius(flocking, sensing)

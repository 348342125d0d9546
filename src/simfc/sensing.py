"""Sensing: what each UAV knows, built into the controller's :class:`Observation`.

Two modes (``[sensing] mode``):

- ``ideal``: every UAV knows the true current state of its leader (age 0) and the true offsets of
  its neighbours; the threat set is eq. (3), ``d_ij < r1``. The ablation and the reference.
- ``realistic`` (Sec. IV-A): a UAV knows
  * its own position from a low-precision GNSS receiver (:class:`Gnss`: a slowly varying bias
    plus white noise, a fix every ``update_s``, dead-reckoned with its own velocity between
    fixes) and its own velocity (the autopilot's estimate, taken as exact);
  * its leader's last received status (position, velocity, omega, time stamp), predicted across
    the gap by eq. (9) in the controller;
  * the last received position and velocity of each neighbour that it heard from;
  * the smoothed RSS of every UAV whose frames reach it: every delivery gives an RSS sample of
    its last-hop sender, smoothed by the EWMA of eq. (13).

  Fusion, as the paper says: the *direction* to a neighbour or the leader comes from the GNSS
  positions; the *distance* is the RSS range of eq. (11) when the GNSS-derived distance is below
  ``rss_fusion_m`` (default r2) and a fresh RSS estimate exists, else the GNSS distance. The
  threat set is eq. (12): ``ERSS_ij >= RSS_max``, RSS_max the mean RSS at r1 on that link's band.

Knowledge of neighbours is a table of directed pairs ``(i, j)`` kept sorted by the key
``i * n + j``, so every update is a handful of vectorised searches and merges.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc.controllers.base import Observation
from simfc.network.propagation import BAND_2G4, BAND_5G, distance_m, rss_dbm
from simfc.rng import NormalBlocks
from simfc.scenario import GnssSection, RssSection, SensingSection
from simfc.separation import closest_approach
from simfc.swarm import SwarmState
from simfc.vec import (
    compress_rows,
    dot_rows,
    lexsort_ids_time,
    norm_rows,
    put_rows,
    take_rows,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

RSS_FRESH_S = 5.0  # an RSS estimate older than this is not used for ranging


def ideal_observation(
    state: SwarmState,
    leader: IntArray,
    has_leader: BoolArray,
    pair_i: IntArray,
    pair_j: IntArray,
    pair_offset: FloatArray,
    r1: float,
    horizon_s: float = 0.0,
) -> Observation:
    """Perfect knowledge of the leader (``leader[i]``) and of the neighbour pairs ``(i, j)``.

    Args:
        state: the true state. leader: ``(n,)`` leader of each UAV (the root: itself).
        has_leader: ``(n,)`` False for the root. pair_i, pair_j: directed neighbour pairs;
            pair_offset: their true offsets ``q_i - q_j``.
        r1: the threat radius of eq. (3) (m). horizon_s: a pair is also a threat when its
            closest approach within this time is inside r1.
    """
    ahead = closest_approach(pair_offset, state.vel[pair_i] - state.vel[pair_j], horizon_s)
    d2 = np.minimum(dot_rows(pair_offset, pair_offset), dot_rows(ahead, ahead))
    return Observation(
        pos=state.pos,
        vel=state.vel,
        has_leader=has_leader,
        leader_pos=state.pos[leader],
        leader_vel=state.vel[leader],
        leader_omega=state.omega[leader],
        leader_age=np.zeros(len(leader)),
        pair_i=pair_i,
        pair_offset=pair_offset,
        pair_vel=state.vel[pair_j],
        pair_threat=d2 < r1 * r1,
        pair_rank=np.sign(pair_i - pair_j),
        pair_leader=leader[pair_i] == pair_j,
    )


# --------------------------------------------------------------------------- GNSS


@dataclass(frozen=True)
class FixNormals:
    """The normal draws of a batch's GNSS fixes, drawn ahead in blocks: per fix, run ``r``
    draws its bias innovations ``(n_r, 2)`` then its noise ``(n_r, 2)`` from its own generator,
    as :meth:`Gnss.take_fix` does alone; ``bias`` and ``noise`` index them in a block's row."""

    blocks: NormalBlocks
    bias: IntArray  # (n, 2)
    noise: IntArray  # (n, 2)

    @classmethod
    def of(cls, sizes: list[int], rngs: list[np.random.Generator]) -> FixNormals:
        """For runs of ``sizes`` UAVs, each with its GNSS stream past :meth:`Gnss.start`."""
        bias, noise = [], []
        pos = 0
        for m in sizes:
            bias.append(pos + np.arange(2 * m).reshape(m, 2))
            noise.append(pos + 2 * m + np.arange(2 * m).reshape(m, 2))
            pos += 4 * m
        return cls(
            blocks=NormalBlocks(rngs, [4 * m for m in sizes]),
            bias=np.concatenate(bias),
            noise=np.concatenate(noise),
        )


@dataclass(frozen=True)
class Gnss:
    """GNSS receivers of all UAVs.

    Attributes:
        bias: ``(n, 2)`` current horizontal bias (m), first-order Gauss-Markov.
        fix: ``(n, 3)`` last fix (m); the altitude comes from the barometer, taken as exact.
        t_fix: time of the last fix (s); all receivers fix together every ``update_s``.
    """

    bias: FloatArray
    fix: FloatArray
    t_fix: float

    @classmethod
    def start(cls, section: GnssSection, pos: FloatArray, rng: np.random.Generator) -> Gnss:
        bias = section.bias_sigma_m * rng.standard_normal((len(pos), 2))
        g = cls(bias=bias, fix=pos.copy(), t_fix=-np.inf)
        return g.take_fix(section, 0.0, pos, rng)

    def take_fix(
        self, section: GnssSection, t: float, pos: FloatArray, rng: np.random.Generator
    ) -> Gnss:
        """A new fix at ``t`` of the true positions ``pos``; the bias moves on first."""
        dt = t - self.t_fix if np.isfinite(self.t_fix) else 0.0
        a = float(np.exp(-dt / section.bias_tau_s))
        bias = a * self.bias + section.bias_sigma_m * np.sqrt(1.0 - a * a) * rng.standard_normal(
            self.bias.shape
        )
        fix = pos.copy()
        fix[:, :2] += bias + section.noise_sigma_m * rng.standard_normal(self.bias.shape)
        return Gnss(bias=bias, fix=fix, t_fix=t)

    def take_fix_many(
        self,
        section: GnssSection,
        t: float,
        pos: FloatArray,
        normals: FixNormals,
    ) -> Gnss:
        """:meth:`take_fix` for a batch of runs, each run's draws from its own generator drawn
        ahead (``normals``): each run's fixes are those it has alone, and
        a fix is one array operation whatever the number of runs."""
        dt = t - self.t_fix if np.isfinite(self.t_fix) else 0.0
        a = float(np.exp(-dt / section.bias_tau_s))
        v = normals.blocks.next()
        xb, xn = v[normals.bias], v[normals.noise]
        bias = a * self.bias + section.bias_sigma_m * np.sqrt(1.0 - a * a) * xb
        fix = pos.copy()
        fix[:, :2] += bias + section.noise_sigma_m * xn
        return Gnss(bias=bias, fix=fix, t_fix=t)

    @classmethod
    def concat(cls, parts: list[Gnss]) -> Gnss:
        """The receivers of several runs that fixed together, as one."""
        return cls(
            bias=np.concatenate([g.bias for g in parts]),
            fix=np.concatenate([g.fix for g in parts]),
            t_fix=parts[0].t_fix,
        )

    def step(
        self, section: GnssSection, t: float, pos: FloatArray, rng: np.random.Generator
    ) -> Gnss:
        """Take a fix if one is due at ``t``."""
        if self.due(section, t):
            return self.take_fix(section, t, pos, rng)
        return self

    def due(self, section: GnssSection, t: float) -> bool:
        """Is a fix due at ``t``?"""
        return t + 1e-9 >= self.t_fix + section.update_s

    def estimate(self, t: float, vel: FloatArray, true_z: FloatArray) -> FloatArray:
        """Own position estimate ``(n, 3)``: the fix dead-reckoned to ``t`` with ``vel``."""
        est = self.fix + vel * (t - self.t_fix)
        est[:, 2] = true_z
        return est


# --------------------------------------------------------------------------- RSS


def ewma(previous: FloatArray, sample: FloatArray, weight: float) -> FloatArray:
    """Eq. (13): ``ERSS_i = (1 - a) ERSS_{i-1} + a SRSS_i``; NaN ``previous`` means no history."""
    return np.where(np.isnan(previous), sample, (1.0 - weight) * previous + weight * sample)


def rss_max_dbm(rss: RssSection, band: IntArray, r1: float) -> FloatArray:
    """RSS_max of eq. (12): the mean RSS at r1 on each band."""
    A = np.where(band == BAND_2G4, rss.A_2g4_dbm, rss.A_5g_dbm)
    return rss_dbm(np.full(len(band), r1), A, rss.q)


def rss_range_m(rss: RssSection, erss: FloatArray, band: IntArray) -> FloatArray:
    """Eq. (11) on smoothed RSS: the distance each estimate implies (m)."""
    A = np.where(band == BAND_2G4, rss.A_2g4_dbm, rss.A_5g_dbm)
    return distance_m(erss, A, rss.q)


# --------------------------------------------------------------------------- knowledge


SLICED_INSERTS = 96  # up to this many new rows, a table grows by slice copies, not a gather


def _first_of_each(keys: IntArray) -> tuple[IntArray, IntArray]:
    """``np.unique(keys, return_index=True)``: the sorted distinct keys and the index of each
    one's first occurrence; without a sort when ``keys`` is sorted already (the updates sort
    their samples before they look up the table)."""
    if len(keys) < 2 or bool(np.all(keys[1:] >= keys[:-1])):
        first = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        return keys[first], first
    new, first = np.unique(keys, return_index=True)
    return new, first


def _insert_rows(a: Any, at: IntArray, fill: Any) -> Any:
    """``a`` with a row ``fill`` (one value, or one row per insertion) inserted before each
    row ``at`` (sorted; rows ``at[q]`` and ``at[q + 1]`` may be equal): ``np.insert`` along
    the first axis. Few insertions are block copies between them; many, one gather of the
    old rows into place (``np.take``, whole rows at once)."""
    m, L = len(at), len(a)
    dest = at + np.arange(m)
    if m <= SLICED_INSERTS:
        out = np.empty((L + m, *a.shape[1:]), dtype=a.dtype)
        bounds = [0, *at.tolist(), L]
        for q in range(m + 1):
            lo, hi = bounds[q], bounds[q + 1]
            if hi > lo:
                out[lo + q : hi + q] = a[lo:hi]
    else:
        # each place's old row: its place less the insertions up to it (the new rows' places
        # take any row, then their fill)
        mark = np.zeros(L + m, dtype=np.intp)
        mark[dest] = 1
        src = np.maximum(np.arange(L + m) - np.cumsum(mark), 0)
        out = np.take(a, src, axis=0) if L else np.empty((m, *a.shape[1:]), dtype=a.dtype)
    out[dest] = fill
    return out


@dataclass(frozen=True)
class Knowledge:
    """What every UAV knows besides its own state.

    Leader (per UAV, ``(n, ...)``): ``leader_pos`` the leader's position as this UAV placed it
    at ``leader_stamp`` (GNSS direction, fused distance), ``leader_vel``, ``leader_omega``.
    Neighbour table (directed pairs, sorted by ``key = i * n + j``): ``nb_pos``/``nb_vel`` the
    position and velocity j reported (at ``nb_stamp``; NaN stamp: never), ``erss`` the smoothed
    RSS of j at i (NaN: none) measured at ``rss_stamp``, ``band`` the link's band,
    ``threat_stamp`` when j was last in i's threat set (NaN: never; the layer scheme holds a
    threat for ``flocking.threat_hold_s``).
    """

    n: int
    leader_pos: FloatArray
    leader_vel: FloatArray
    leader_omega: FloatArray
    leader_stamp: FloatArray
    key: IntArray
    nb_pos: FloatArray
    nb_vel: FloatArray
    nb_stamp: FloatArray
    erss: FloatArray
    rss_stamp: FloatArray
    band: IntArray
    threat_stamp: FloatArray | None = None

    @classmethod
    def empty(cls, n: int) -> Knowledge:
        return cls(
            n=n,
            leader_pos=np.zeros((n, 3)),
            leader_vel=np.zeros((n, 3)),
            leader_omega=np.zeros(n),
            leader_stamp=np.full(n, -np.inf),
            key=np.zeros(0, dtype=np.int64),
            nb_pos=np.zeros((0, 3)),
            nb_vel=np.zeros((0, 3)),
            nb_stamp=np.zeros(0),
            erss=np.zeros(0),
            rss_stamp=np.zeros(0),
            band=np.zeros(0, dtype=np.int64),
            threat_stamp=np.zeros(0),
        )

    def rows_of(self, keys: IntArray) -> tuple[IntArray, BoolArray]:
        """Rows of ``keys`` in the table and whether each is present."""
        rows = np.searchsorted(self.key, keys)
        if len(self.key) == 0:
            return rows, np.zeros(len(keys), dtype=bool)
        found = self.key.take(np.minimum(rows, len(self.key) - 1)) == keys
        return rows, found

    def with_keys(self, keys: IntArray, band: IntArray) -> tuple[Knowledge, IntArray]:
        """This table with ``keys`` present (new rows empty); returns it and the keys' rows."""
        rows, found = self.rows_of(keys)
        if bool(np.all(found)):
            return self, rows
        miss = np.flatnonzero(~found)
        new, first = _first_of_each(keys[miss])
        new_band = band[miss[first]]
        # the table's keys and the new ones are sorted and distinct: each new key goes in after
        # the old keys below it (its search row) and the new keys below it
        at = rows[miss[first]]
        m = len(new)

        def grow(a: Any, fill: float) -> Any:
            return _insert_rows(a, at, fill)

        kn = replace(
            self,
            key=_insert_rows(self.key, at, new),
            nb_pos=grow(self.nb_pos, 0.0),
            nb_vel=grow(self.nb_vel, 0.0),
            nb_stamp=grow(self.nb_stamp, np.nan),
            erss=grow(self.erss, np.nan),
            rss_stamp=grow(self.rss_stamp, np.nan),
            band=_insert_rows(self.band, at, new_band),
            threat_stamp=None if self.threat_stamp is None else grow(self.threat_stamp, np.nan),
        )
        # a key's row moves down by the new keys below it
        shift = np.searchsorted(new, keys) if m > 1 else (keys > new[0]).astype(np.int64)
        return kn, rows + shift

    def forget(self, t: float, horizon_s: float | FloatArray) -> Knowledge:
        """Drop neighbours heard from (by message or RSS) longer ago than ``horizon_s`` (one
        value, or one per table row)."""
        seen = np.fmax(self.nb_stamp, self.rss_stamp)  # the one heard (NaN: neither)
        keep = seen >= t - horizon_s  # (NaN compares False)
        if bool(np.all(keep)):
            return self
        rows = np.flatnonzero(keep)
        return replace(
            self,
            key=self.key.take(rows),
            nb_pos=take_rows(self.nb_pos, rows),
            nb_vel=take_rows(self.nb_vel, rows),
            nb_stamp=self.nb_stamp.take(rows),
            erss=self.erss.take(rows),
            rss_stamp=self.rss_stamp.take(rows),
            band=self.band.take(rows),
            threat_stamp=None if self.threat_stamp is None else self.threat_stamp.take(rows),
        )

    def threatened(self, keys: IntArray, t: float) -> Knowledge:
        """This table with ``keys`` (present rows) marked as threats at ``t``."""
        if self.threat_stamp is None or len(keys) == 0:
            return self
        rows, found = self.rows_of(keys)
        stamp = self.threat_stamp.copy()
        stamp[rows[found]] = t
        return replace(self, threat_stamp=stamp)


def hold_threats(
    kn: Knowledge,
    obs: Observation,
    j: IntArray,
    t: float,
    hold_s: float,
    rows: IntArray | None = None,
) -> tuple[Knowledge, Observation]:
    """Threats held for ``hold_s`` after they last were one (the layer scheme), as a
    collision-avoidance advisory lasts until the pair is clear: a noisy range must not switch
    a resolution on and off. The pairs that are threats now are stamped in the knowledge;
    pairs stamped within ``hold_s`` are threats too. ``rows``: the table row of each pair
    when the caller has them (:func:`realistic_observation`); None: looked up."""
    if hold_s <= 0.0 or kn.threat_stamp is None or len(obs.pair_i) == 0:
        return kn, obs
    if rows is None:
        rows, found = kn.rows_of(obs.pair_i * kn.n + j)
    else:
        found = np.ones(len(rows), dtype=bool)
    # (:meth:`Knowledge.threatened` on the same rows)
    mark = rows[found & obs.pair_threat]
    if len(mark):
        threat_stamp = kn.threat_stamp.copy()
        threat_stamp[mark] = t
        kn = replace(kn, threat_stamp=threat_stamp)
    assert kn.threat_stamp is not None
    stamp = np.where(found, kn.threat_stamp[np.minimum(rows, len(kn.key) - 1)], np.nan)
    held = t - stamp <= hold_s  # NaN (never) compares False
    if not np.any(held & ~obs.pair_threat):
        return kn, obs
    return kn, replace(obs, pair_threat=obs.pair_threat | held)


def initial_leader_knowledge(kn: Knowledge, state: SwarmState, leader: IntArray) -> Knowledge:
    """Knowledge at take-off: each UAV knows its leader's true state at ``state.t``."""
    return replace(
        kn,
        leader_pos=state.pos[leader].copy(),
        leader_vel=state.vel[leader].copy(),
        leader_omega=state.omega[leader].copy(),
        leader_stamp=np.full(kn.n, state.t),
    )


def _in_key_time_order(keys: IntArray, t: FloatArray) -> bool:
    """Are the samples already in ``np.lexsort((t, keys))`` order (by key, then time)? The
    AP beacons and the overheard frames come so: their sort is then skipped."""
    if len(keys) < 2:
        return True
    dk = keys[1:] - keys[:-1]
    if bool(np.any(dk < 0)) or bool(np.any(np.isnan(t))):
        return False
    return not bool(np.any((dk == 0) & (t[1:] < t[:-1])))


def update_rss(
    kn: Knowledge,
    dst: IntArray,
    hop_src: IntArray,
    rss: FloatArray,
    t: FloatArray,
    band: IntArray,
    weight: float,
) -> Knowledge:
    """Feed RSS samples (one per delivery) into the EWMA of each (receiver, last-hop sender)."""
    if len(dst) == 0:
        return kn
    keys = dst * kn.n + hop_src
    if not _in_key_time_order(keys, t):
        order = lexsort_ids_time(t, keys)
        keys, rss, t, band = keys[order], rss[order], t[order], band[order]
    kn, rows = kn.with_keys(keys, band)
    erss, stamp = kn.erss.copy(), kn.rss_stamp.copy()
    if bool(np.all(keys[1:] != keys[:-1])):  # one sample per pair: one pass
        erss[rows] = ewma(erss.take(rows), rss, weight)
        stamp[rows] = t
        return replace(kn, erss=erss, rss_stamp=stamp)
    # samples of one pair in one step are applied in time order, one rank at a time
    start = np.r_[0, np.flatnonzero(np.diff(keys)) + 1]
    rank = np.arange(len(keys)) - np.repeat(start, np.diff(np.r_[start, len(keys)]))
    for r in range(int(rank.max()) + 1):
        sel = rank == r
        rr = rows[sel]
        erss[rr] = ewma(erss[rr], rss[sel], weight)
        stamp[rr] = t[sel]
    return replace(kn, erss=erss, rss_stamp=stamp)


def update_neighbors(
    kn: Knowledge,
    dst: IntArray,
    src: IntArray,
    pos: FloatArray,
    vel: FloatArray,
    stamp: FloatArray,
    band: IntArray,
) -> Knowledge:
    """Store reported neighbour states (newest wins) for each (receiver, sender)."""
    if len(dst) == 0:
        return kn
    keys = dst * kn.n + src
    if not _in_key_time_order(keys, stamp):
        order = lexsort_ids_time(stamp, keys)
        keys, stamp, band = keys[order], stamp[order], band[order]
        pos, vel = take_rows(pos, order), take_rows(vel, order)
    if not bool(np.all(keys[1:] != keys[:-1])):  # the newest report of each pair
        last = np.r_[np.flatnonzero(np.diff(keys)), len(keys) - 1]
        keys, stamp, band = keys[last], stamp[last], band[last]
        pos, vel = take_rows(pos, last), take_rows(vel, last)
    kn, rows = kn.with_keys(keys, band)
    newer = ~(kn.nb_stamp[rows] >= stamp)  # NaN (never) counts as older
    rows, stamp = rows[newer], stamp[newer]
    pos, vel = compress_rows(newer, pos), compress_rows(newer, vel)
    nb_pos, nb_vel, nb_stamp = kn.nb_pos.copy(), kn.nb_vel.copy(), kn.nb_stamp.copy()
    put_rows(nb_pos, rows, pos)
    put_rows(nb_vel, rows, vel)
    nb_stamp[rows] = stamp
    return replace(kn, nb_pos=nb_pos, nb_vel=nb_vel, nb_stamp=nb_stamp)


def lookup_erss(kn: Knowledge, i: IntArray, j: IntArray) -> tuple[FloatArray, FloatArray]:
    """``(erss, rss_stamp)`` of pairs ``(i, j)``; NaN where unknown."""
    rows, found = kn.rows_of(i * kn.n + j)
    if not np.any(found):
        return np.full(len(i), np.nan), np.full(len(i), np.nan)
    rows = np.minimum(rows, len(kn.key) - 1)
    return np.where(found, kn.erss[rows], np.nan), np.where(found, kn.rss_stamp[rows], np.nan)


# below this many bearing sigmas (:func:`bearing_sigma_m`) a pair's GNSS offset cannot tell its
# bearing (an error of ~27 degrees at 2 sigma): the layer scheme then judges the pair's closest
# approach in the worst direction (docs/model.md, "Ranging without a bearing")
BEARING_BLIND = 2.0
CLOSING_MPS = 1.0  # a pair closing faster than this is judged at the nearer of its two ranges


def bearing_sigma_m(gnss: GnssSection) -> float:
    """The standard deviation of one axis of a pair's GNSS offset (m): two receivers' bias and
    noise, independent (what the receivers' reported accuracy gives)."""
    return float(np.sqrt(2.0 * (gnss.bias_sigma_m**2 + gnss.noise_sigma_m**2)))


def at_range(offset: FloatArray, d: FloatArray) -> FloatArray:
    """``offset`` ``(k, 3)`` (from GNSS fixes) carried to the 3-D range ``d``: the vertical
    part is kept (barometric altitudes, exact), the horizontal part takes the rest of ``d``
    in the GNSS direction (none where ``d`` is below the altitude difference).

    Scaling the whole vector instead would shrink a known altitude difference with a GNSS
    error, and a pair a few metres apart vertically would take the same side.
    """
    dz = offset[:, 2]
    h = np.hypot(offset[:, 0], offset[:, 1])
    want = np.sqrt(np.maximum(d * d - dz * dz, 0.0))
    scale = np.divide(want, h, out=np.zeros_like(h), where=h > 1e-9)
    out = offset.copy()
    out[:, :2] *= scale[:, None]
    return out


def fused_distance(
    section: SensingSection,
    r2: float,
    gnss_d: FloatArray,
    erss: FloatArray,
    rss_stamp: FloatArray,
    band: IntArray,
    t: float,
    either_near: bool = False,
) -> FloatArray:
    """RSS range where the GNSS distance is below the fusion distance and RSS is fresh;
    with ``either_near`` (the layer scheme) also where the RSS range itself is below it: a
    GNSS fix far off must not hide a neighbour whose signal says it is close."""
    limit = section.rss_fusion_m if section.rss_fusion_m is not None else r2
    fresh = ~np.isnan(erss) & (t - rss_stamp <= RSS_FRESH_S)  # (a NaN stamp compares False)
    rng_m = rss_range_m(section.rss, np.where(fresh, erss, 0.0), band)
    near = gnss_d < limit
    if either_near:
        near |= rng_m < limit
    use_rss = fresh & near
    return np.where(use_rss, rng_m, gnss_d)


def update_leader(
    kn: Knowledge,
    section: SensingSection,
    r2: float,
    dst: IntArray,
    src: IntArray,
    own_est: FloatArray,
    pos: FloatArray,
    vel: FloatArray,
    omega: FloatArray,
    stamp: FloatArray,
    band: IntArray,
    t: float,
) -> Knowledge:
    """Store received leader states: the leader placed by GNSS direction and fused distance.

    Call after :func:`update_rss` for the same deliveries, so the RSS of this very packet is
    in the estimate.

    Args:
        dst: ``(k,)`` receivers of a status from their leader ``src``; own_est ``(k, 3)`` the
            receivers' own position estimates; pos/vel/omega/stamp: the status contents (the
            leader's own estimate of its position, its velocity, turn rate, send time).
        band: ``(k,)`` the link's band. t: the reception (control) time.
    """
    if len(dst) == 0:
        return kn
    order = np.lexsort((stamp, dst))
    last = order[np.r_[np.flatnonzero(np.diff(dst[order])), len(dst) - 1]]
    keep = last[stamp[last] > kn.leader_stamp[dst[last]]]
    dst, src, band = dst[keep], src[keep], band[keep]
    own_est, pos, vel, omega, stamp = own_est[keep], pos[keep], vel[keep], omega[keep], stamp[keep]
    # GNSS direction: the leader's reported position carried to the reception time
    lead_now = pos + vel * (t - stamp)[:, None]
    off = own_est - lead_now
    gnss_d = norm_rows(off)
    erss, rss_t = lookup_erss(kn, dst, src)
    d = fused_distance(section, r2, gnss_d, erss, rss_t, band, t)
    leader_pos, leader_vel = kn.leader_pos.copy(), kn.leader_vel.copy()
    leader_omega, leader_stamp = kn.leader_omega.copy(), kn.leader_stamp.copy()
    leader_pos[dst] = own_est - at_range(off, d)
    leader_vel[dst] = vel
    leader_omega[dst] = omega
    leader_stamp[dst] = t
    return replace(
        kn,
        leader_pos=leader_pos,
        leader_vel=leader_vel,
        leader_omega=leader_omega,
        leader_stamp=leader_stamp,
    )


def _approach_within(
    off: FloatArray, rel: FloatArray, speed: FloatArray, horizon_s: float, r1: float
) -> BoolArray:
    """``norm_rows(closest_approach(off, rel, horizon_s)) < r1`` per pair (``speed`` is
    ``norm_rows(rel)``), worked out only for the pairs that could come that close: the
    closest approach is no nearer than ``|off| - speed * horizon_s``, so a pair beyond ``r1``
    by that much (and a margin far above any rounding) is not within it."""
    dd = norm_rows(off)
    span = speed * max(horizon_s, 0.0)  # (no horizon: the offset itself)
    maybe = np.flatnonzero(dd - span < r1 + 1e-6 * (1.0 + dd + span))
    out = np.zeros(len(off), dtype=bool)
    if len(maybe):
        ahead = closest_approach(take_rows(off, maybe), take_rows(rel, maybe), horizon_s)
        out[maybe] = norm_rows(ahead) < r1
    return out


def realistic_observation(
    kn: Knowledge,
    section: SensingSection,
    r1: float,
    r2: float,
    t: float,
    own_est: FloatArray,
    own_vel: FloatArray,
    has_leader: BoolArray,
    neighbor_mask: BoolArray,
    neighbor_timeout_s: float | FloatArray,
    radius: float = np.inf,
    range_threat: bool = False,
    horizon_s: float = 0.0,
    leader: IntArray | None = None,
    key_ij: tuple[IntArray, IntArray] | None = None,
) -> tuple[Observation, IntArray, IntArray]:
    """The controller's input from knowledge alone, the neighbour j of each of its pairs and
    the table row of each (for :func:`hold_threats`, which then need not look them up).

    Args:
        own_est, own_vel: ``(n, 3)`` own position estimates and velocities.
        has_leader: ``(n,)`` False for the root.
        neighbor_mask: ``(len(kn.key),)`` which table rows are neighbours the controller may use
            (siblings, or all, per the controller).
        neighbor_timeout_s: a neighbour report older than this is not used (one value, or one
            per table row).
        radius: only neighbours estimated within this distance are passed on (the controller's
            neighbour radius); a fresh RSS estimate weaker than the mean RSS at twice the
            radius rules a row out before any geometry is computed.
        range_threat: a neighbour is also a threat when its fused distance estimate is
            within ``r1`` (the threat radius), not only by RSS (eq. (12)): the layer scheme of
            :mod:`simfc.separation`. horizon_s: ... also at the pair's closest approach within
            this time (:func:`simfc.separation.closest_approach`), and, where the pair is
            closer than ``BEARING_BLIND`` bearing sigmas (its GNSS offset's direction is noise),
            when the relative speed could close the range to ``r1`` within it in any direction.
        leader: ``(n,)`` each UAV's leader, to mark the pairs with one's own leader
            (``Observation.pair_leader``); None: not marked.
        key_ij: the pair ``(i, j)`` of every table row (``key // n``, ``key % n``), when the
            caller keeps them (:func:`simfc.knowledge.table_pairs`); None: computed here.
    """
    age = t - kn.leader_stamp
    known = has_leader & (age <= section.leader_timeout_s)
    # (comparisons with NaN, "never", are False)
    fresh = neighbor_mask & (t - kn.nb_stamp <= neighbor_timeout_s)
    if np.isfinite(radius):
        far = rss_max_dbm(section.rss, np.array([BAND_2G4, BAND_5G]), 2.0 * radius)
        weak = kn.erss < np.where(kn.band == BAND_2G4, far[0], far[1])
        fresh &= ~(weak & (t - kn.rss_stamp <= RSS_FRESH_S))
    rows = np.flatnonzero(fresh)
    if key_ij is None:
        i, j = kn.key[rows] // kn.n, kn.key[rows] % kn.n
    else:
        i, j = key_ij[0].take(rows), key_ij[1].take(rows)
    nb_vel = take_rows(kn.nb_vel, rows)
    pred = take_rows(kn.nb_pos, rows) + nb_vel * (t - kn.nb_stamp.take(rows))[:, None]
    off = take_rows(own_est, i) - pred
    gnss_d = norm_rows(off)
    erss, rss_t, band = kn.erss.take(rows), kn.rss_stamp.take(rows), kn.band.take(rows)
    d = fused_distance(section, r2, gnss_d, erss, rss_t, band, t, either_near=range_threat)
    rel = take_rows(own_vel, i) - nb_vel
    blind_m = BEARING_BLIND * bearing_sigma_m(section.gnss)
    if range_threat:
        # the nearer of the two ranges: eq. (13)'s EWMA makes an RSS range lag a closing pair
        # by (1 - a) / a samples (several metres at 10 m/s), while the GNSS distance does not;
        # where the fixes cannot tell even the bearing (below), their distance is noise too
        # (only for pairs that close: a steady pair's RSS range does not lag, and the fixes'
        # noise would make threats of it)
        closing = -dot_rows(off, rel) / np.maximum(gnss_d, 1e-9) > CLOSING_MPS
        d = np.where(closing & (gnss_d >= blind_m), np.minimum(d, gnss_d), d)
    off = at_range(off, d)
    # every row's threat is its own: worked out for all, then the rows within the radius kept
    # (a NaN estimate or stamp, "none", compares False)
    rss_ok = t - rss_t <= RSS_FRESH_S
    rss_max = rss_max_dbm(section.rss, np.array([BAND_2G4, BAND_5G]), r1)
    threat = rss_ok & (erss >= np.where(band == BAND_2G4, rss_max[0], rss_max[1]))
    if range_threat:
        speed = norm_rows(rel)
        threat |= (d < r1) | _approach_within(off, rel, speed, horizon_s, r1)
        blind = d < blind_m
        if np.any(blind):  # GNSS cannot tell the bearing: the worst case within the horizon
            threat |= blind & (d - speed * horizon_s < r1)
    near = d <= radius
    if not np.all(near):
        keep = np.flatnonzero(near)
        rows, i, j, threat = rows.take(keep), i.take(keep), j.take(keep), threat.take(keep)
        off, nb_vel = take_rows(off, keep), take_rows(nb_vel, keep)
    obs = Observation(
        pos=own_est,
        vel=own_vel,
        has_leader=known,
        leader_pos=kn.leader_pos,
        leader_vel=kn.leader_vel,
        leader_omega=kn.leader_omega,
        leader_age=np.where(known, age, 0.0),
        pair_i=i,
        pair_offset=off,
        pair_vel=nb_vel,
        pair_threat=threat,
        pair_rank=np.sign(i - j),
        pair_leader=None if leader is None else leader[i] == j,
    )
    return obs, j, rows

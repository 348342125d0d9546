"""The SIMFC flocking controller: paper Sec. III-B, eqs (3)-(9), Algorithm 1.

For a follower i with leader L (vectorised over all rows at once):

- follow potential (4): ``phi = (r1 - d_iL)^2`` below r1, 0 in ``[r1, r2]``,
  ``(d_iL - r2)^2`` above r2, with ``d_iL = |q_i - q_L|``;
- threat potential (5): ``phi_ij = (r_t - d_ij)^2`` for each j in the threat set (3)
  ``T_i = {j : d_ij < r_t}`` (the paper prints ``d_iL`` in (5); the text means ``d_ij``);
  the paper's r_t is r1; the default separation scheme widens it (:mod:`simfc.separation`),
  so that the repulsion acts before a pair is closer than r1;
- velocity (6): ``v'' = -k1 dphi/dq_i - k2 sum_j dphi_ij/dq_i``;
- alignment (7): ``v''' = alpha v'' + v_L``;
- speed limit (8): alpha is the largest value in [0, 1] with ``|alpha v'' + v_L| <= v_max``, in
  closed form; when ``|v_L|`` alone exceeds v_max, alpha = 0 and v_L is clipped to v_max;
- between leader updates, v_L and q_L are predicted from the last known speed, heading and
  omega (9) over the state's age (Algorithm 1 lines 7-11).

Potentials use 3-D distances (layers fly at different altitudes); the command is horizontal, as
each UAV holds its layer's altitude (assumption d), and the dynamics add the altitude hold.
"""

from __future__ import annotations

import threading

import numpy as np

from simfc.controllers import ControllerSpec
from simfc.controllers.base import BoolArray, FloatArray, FlockingParams, IntArray, Observation
from simfc.separation import closest_approach
from simfc.trajectory import arc
from simfc.vec import dot_rows, norm_rows, take_rows


def predict_leader(obs: Observation) -> tuple[FloatArray, FloatArray]:
    """Eq. (9): the leader's position and velocity now, from its last known state.

    The speed ``|v_L0|`` and heading ``theta_0`` are the horizontal ones of the known velocity;
    the vertical velocity is kept. Returns ``(q_L, v_L)``, both ``(n, 3)``, read-only:
    computed once per Observation (the controller and, say, an RL env's features share it).
    """
    memo: tuple[FloatArray, FloatArray] | None = obs.__dict__.get("_predicted_leader")
    if memo is None:
        memo = _predict_leader(obs)
        for a in memo:
            a.flags.writeable = False
        object.__setattr__(obs, "_predicted_leader", memo)  # a frozen dataclass's cache
    return memo


# per thread (runs in threads of one process must not see each other's): the last leader
# velocities seen (a copy), and their speeds and headings (:func:`_speed_heading`)
_HEADINGS = threading.local()


def _speed_heading(v0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The horizontal speed and heading of each row of ``v0`` ``(n, 3)``. Known leader
    velocities change only where a status arrived, so they are worked out again only for
    the rows whose bits differ from the previous call's in this thread (all rows for another
    shape); the result is the same as working out every row."""
    memo: tuple[FloatArray, FloatArray, FloatArray] | None = getattr(_HEADINGS, "last", None)
    if (
        memo is not None
        and memo[0].shape == v0.shape
        and v0.dtype == np.float64
        and v0.flags.c_contiguous
    ):
        # bit for bit (-0.0 and 0.0 have different headings; a NaN row is worked out again)
        ne = v0.view(np.int64) != memo[0].view(np.int64)
        row_ne = ne[:, 0] | ne[:, 1] | ne[:, 2] if ne.shape[1] == 3 else ne.any(axis=1)
        moved = np.flatnonzero(row_ne)
        speed, heading = memo[1].copy(), memo[2].copy()
        if len(moved):
            vm = take_rows(v0, moved)
            speed[moved] = np.hypot(vm[:, 0], vm[:, 1])
            heading[moved] = np.arctan2(vm[:, 1], vm[:, 0])
    else:
        speed = np.hypot(v0[:, 0], v0[:, 1])
        heading = np.arctan2(v0[:, 1], v0[:, 0])
    # the memo keeps its own copies: the caller may write to what it is given
    _HEADINGS.last = (np.array(v0, dtype=np.float64, order="C"), speed.copy(), heading.copy())
    return speed, heading


def _predict_leader(obs: Observation) -> tuple[FloatArray, FloatArray]:
    age = obs.leader_age
    if not np.any(age):
        return obs.leader_pos.copy(), obs.leader_vel.copy()  # nothing to predict across
    v0 = obs.leader_vel
    speed, heading = _speed_heading(v0)
    xy, vxy = arc(obs.leader_pos[:, :2], speed, heading, obs.leader_omega, age)
    q = np.column_stack([xy, obs.leader_pos[:, 2] + v0[:, 2] * age])
    v = np.column_stack([vxy, v0[:, 2]])
    # a state of age 0 is used as received (speed and heading would round it)
    fresh = (age == 0)[:, None]
    return np.where(fresh, obs.leader_pos, q), np.where(fresh, v0, v)


BAND_PULL_SPAN = 0.2  # the band's outer fraction in which ``band_pull`` acts


def follow_gradient(offset: FloatArray, r1: float, r2: float, pull: float = 0.0) -> FloatArray:
    """Gradient of eq. (4) with respect to ``q_i``, given ``offset = q_i - q_L`` ``(n, 3)``.

    ``pull`` > 0 adds, inside the outer ``BAND_PULL_SPAN`` of the band ``[r1, r2]``, the
    gradient of ``pull (d - r_p)^2`` (``r_p`` where that span starts): a follower the crowd
    holds at the band's edge is drawn back before its errors carry it out (0: eq. (4))."""
    d = norm_rows(offset)
    dphi = np.where(d < r1, -2.0 * (r1 - d), np.where(d > r2, 2.0 * (d - r2), 0.0))
    if pull > 0.0:
        r_p = r2 - BAND_PULL_SPAN * (r2 - r1)
        dphi = dphi + np.where(d > r_p, 2.0 * pull * (np.minimum(d, r2) - r_p), 0.0)
    scale = np.divide(dphi, d, out=np.zeros_like(d), where=d > 0.0)
    return offset * scale[:, None]


def threat_gradient(
    n: int, pair_i: IntArray, offset: FloatArray, threat: BoolArray, r1: float
) -> FloatArray:
    """Sum over the threat set of the gradients of eq. (5), per row, ``(n, 3)``.

    Args:
        n: number of rows. pair_i: ``(p,)`` row of each pair. offset: ``(p, 3)`` ``q_i - q_j``.
        threat: ``(p,)`` bool, j in T_i. r1: the threat radius r_t (m).
    """
    if len(pair_i) == 0 or not np.any(threat):
        return np.zeros((n, 3))
    idx = pair_i[threat]
    off = offset[threat]
    d = norm_rows(off)
    inside = d < r1
    dphi = np.where(inside, -2.0 * (r1 - d), 0.0)
    scale = np.divide(dphi, d, out=np.zeros_like(d), where=d > 0.0)
    g = off * scale[:, None]
    out = np.empty((n, 3))
    for c in range(3):
        out[:, c] = np.bincount(idx, weights=g[:, c], minlength=n)
    return out


def closing_cancel(
    n: int,
    pair_i: IntArray,
    offset: FloatArray,
    rel_vel: FloatArray,
    threat: BoolArray,
    whole: BoolArray | None = None,
) -> FloatArray:
    """Per row, the horizontal velocity ``(n, 3)`` that takes out half of each threatened
    pair's closing speed (the layer scheme's separation first).

    For a threatened pair with ``offset = q_i - q_j`` and ``rel_vel = v_i - v_j``, the
    closing speed along the pair's horizontal axis ``u`` is ``c = max(0, -rel_vel . u)``;
    row i adds ``c / 2 u``, and j, seeing the same pair from its side, the other half (the
    reciprocal share of velocity-obstacle methods); where ``whole`` (j is i's leader, which
    does not give way), i takes all of it. Eq. (5)'s repulsion grows only with the
    penetration of the threat radius; a pair that closes faster than it can push apart
    needs its closing speed cancelled as well. Rows with several threats sum their shares.
    """
    out = np.zeros((n, 3))
    if len(pair_i) == 0 or not np.any(threat):
        return out
    off = offset[threat].copy()
    off[:, 2] = 0.0
    d = norm_rows(off)
    ok = d > 1e-6
    u = np.divide(off, d[:, None], out=np.zeros_like(off), where=ok[:, None])
    dv = rel_vel[threat]
    closing = np.maximum(-dot_rows(dv, u), 0.0)
    share = 0.5 if whole is None else np.where(whole[threat], 1.0, 0.5)
    g = u * (share * closing)[:, None]
    idx = pair_i[threat]
    for c in range(2):
        out[:, c] = np.bincount(idx, weights=g[:, c], minlength=n)
    return out


def clear_of_threats(
    v: FloatArray, pair_i: IntArray, offset: FloatArray, threat: BoolArray, passes: int = 3
) -> FloatArray:
    """``v`` ``(n, 3)`` less, row by row, its horizontal components toward the row's threats
    (``offset = q_i - q_j``): the follow term of a threatened UAV outside its band, which may
    chase its leader only in a direction that closes on no threat. Each pass takes out the
    component toward the threat it closes on fastest; a row that still closes on one after
    ``passes`` passes is zeroed."""
    out = v.copy()
    if len(pair_i) == 0 or not np.any(threat):
        return out
    idx = pair_i[threat]
    toward = -offset[threat]  # a new array
    toward[:, 2] = 0.0
    d = norm_rows(toward)
    ok = d > 1e-6
    idx, u = idx[ok], toward[ok] / d[ok, None]
    for k in range(passes + 1):
        dot = dot_rows(out[idx], u)
        closing = dot > 1e-9
        if not np.any(closing):
            break
        if k == passes:
            out[np.unique(idx[closing])] = 0.0
            break
        # per row, the threat closed on fastest
        order = np.lexsort((dot, idx))
        last = np.r_[idx[order][1:] != idx[order][:-1], True]
        pick = order[last]
        pick = pick[dot[pick] > 1e-9]
        out[idx[pick]] -= u[pick] * dot[pick, None]
    return out


def speed_limit_alpha(
    v2: FloatArray, vL: FloatArray, v_max: float
) -> tuple[FloatArray, FloatArray]:
    """Eq. (8) in closed form.

    The largest alpha in [0, 1] with ``|alpha v'' + v_L| <= v_max``: the larger root of
    ``|v''|^2 a^2 + 2 (v''.v_L) a + |v_L|^2 - v_max^2 = 0``, capped at 1. Where ``|v_L|`` alone
    exceeds v_max, alpha is 0 and v_L is scaled down to v_max.

    Returns:
        ``(alpha (n,), v_L (n, 3))`` with v_L clipped.
    """
    b2 = dot_rows(vL, vL)
    over = b2 > v_max * v_max
    vL = np.where(over[:, None], vL * (v_max / np.sqrt(np.maximum(b2, 1e-300)))[:, None], vL)
    b2 = np.minimum(b2, v_max * v_max)
    a2 = dot_rows(v2, v2)
    ab = dot_rows(v2, vL)
    c = b2 - v_max * v_max  # <= 0, so the discriminant is >= 0 and the larger root >= 0
    disc = np.sqrt(np.maximum(ab * ab - a2 * c, 0.0))
    root = np.divide(disc - ab, a2, out=np.ones_like(a2), where=a2 > 0.0)
    alpha = np.where(over, 0.0, np.clip(root, 0.0, 1.0))
    return alpha, vL


VERTICAL_SIDE_M = 0.3  # a pair this far apart in altitude keeps its sides (barometric altitude)
VERTICAL_LOOKAHEAD_S = 1.0  # ... judged this far ahead at the known vertical speeds


def vertical_resolution(
    n: int,
    pair_i: IntArray,
    dz: FloatArray,
    rank: IntArray,
    threat: BoolArray,
    dz_max: float,
    distance: FloatArray | None = None,
    layer_dz: FloatArray | None = None,
    gain: float = 1.0,
) -> FloatArray:
    """The vertical command ``(n,)`` (m/s) that resolves threats vertically, as TCAS does.

    Range alone (what RSS gives) says that a neighbour is close, not where: two UAVs that
    cannot trust each other's bearing can still part vertically, since both know their
    altitudes (barometric). Each threat j of row i has a side: away from j where the pair is
    already apart in altitude (``dz = z_i - z_j`` beyond ``VERTICAL_SIDE_M``), else by
    ``rank`` (+1: i takes the upper side; both UAVs of a pair agree on it). Row i goes to the
    side of the vote of its threats weighted by ``1 / distance^2`` (nearest first), but never
    toward a threat already above (or below) it: then it takes the other side if that is
    free. Hemmed in by threats both above and below, it holds the altitude it has where
    ``layer_dz`` (its offset from its layer) is given, with the altitude-hold ``gain``: going
    back to its layer can be toward one of them, and two UAVs that had parted to either side
    of their layer then meet on it; else (``layer_dz`` None) it goes back to its layer. The
    dynamics add ``dz_max`` times the side to the altitude hold (with the default gain of 1/s
    the UAV settles that many metres off its layer) and it goes back when the threats are
    gone.
    """
    out = np.zeros(n)
    if dz_max <= 0.0 or not np.any(threat):
        return out
    apart = np.abs(dz) > VERTICAL_SIDE_M
    side = np.where(apart, np.sign(dz), np.clip(rank, -1, 1))
    w = np.ones(len(pair_i)) if distance is None else 1.0 / np.maximum(distance, 0.1) ** 2
    t = threat
    votes = np.bincount(pair_i[t], weights=(side * w)[t], minlength=n)
    above = np.bincount(pair_i[t & apart & (dz < 0)], minlength=n) > 0  # a threat above i
    below = np.bincount(pair_i[t & apart & (dz > 0)], minlength=n) > 0
    want = np.sign(votes)
    want = np.where((want > 0) & above, np.where(below, 0.0, -1.0), want)
    want = np.where((want < 0) & below, np.where(above, 0.0, 1.0), want)
    out[:] = dz_max * want
    if layer_dz is not None:
        hemmed = above & below
        out[hemmed] = np.clip(gain * layer_dz[hemmed], -dz_max, dz_max)
    return out


def control(obs: Observation, params: FlockingParams) -> FloatArray:
    """Algorithm 1 for every row: the target velocity (eq. (7)) ``(n, 3)``.

    The command is horizontal, but for the layer separation scheme's vertical resolution
    (:func:`vertical_resolution`), whose offset rides on the altitude hold. With
    ``params.priority`` the repulsion is kept whole and eq. (8)'s alpha scales the follow
    term alone: ``alpha v_follow + (v_L + v_threat)``; a threatened UAV drops the follow term,
    or with ``params.chase_clear`` keeps the part of it that closes on no threat
    (:func:`clear_of_threats`).
    """
    qL, vL = predict_leader(obs)
    grad = follow_gradient(obs.pos - qL, *params.band, params.band_pull)
    v2 = -params.k1 * grad
    v_sep = np.zeros_like(v2)
    if len(obs.pair_i):
        # every pair term below is summed over the threat set alone: its pairs, taken once
        # (a few hundred of the tens of thousands of pairs in a large swarm)
        t = np.flatnonzero(obs.pair_threat)
        pi_t = obs.pair_i.take(t)
        off_t = take_rows(obs.pair_offset, t)
        rel_t = take_rows(obs.vel, pi_t) - take_rows(obs.pair_vel, t)
        every = np.ones(len(t), dtype=bool)
        ahead = closest_approach(off_t, rel_t, params.horizon_s)
        v_sep = -params.k2 * threat_gradient(obs.n, pi_t, ahead, every, params.threat)
        if params.priority:
            whole = None if obs.pair_leader is None else obs.pair_leader.take(t)
            v_sep += closing_cancel(obs.n, pi_t, off_t, rel_t, every, whole)
    vL = vL.copy()
    vL[:, 2] = 0.0
    v2[:, 2] = 0.0
    v_sep[:, 2] = 0.0
    if params.priority:
        # separation first: a UAV with a threat does not chase its leader meanwhile, or
        # (chase_clear) outside its band only in the directions that close on no threat
        if params.chase_clear:
            if not len(obs.pair_i):
                v2 = v2.copy()
            elif params.chase_radius > 0.0:  # only the threats that near now block the chase
                v2 = clear_of_threats(v2, pi_t, off_t, norm_rows(off_t) < params.chase_radius)
            else:
                v2 = clear_of_threats(v2, pi_t, off_t, every)
        else:
            v2[np.any(v_sep != 0.0, axis=1)] = 0.0
        alpha, base = speed_limit_alpha(v2, vL + v_sep, params.v_max)
    else:
        v2 += v_sep
        alpha, base = speed_limit_alpha(v2, vL, params.v_max)
    out = alpha[:, None] * v2 + base
    if len(obs.pair_i) and obs.pair_rank is not None:
        out[:, 2] = vertical_resolution(
            obs.n,
            pi_t,
            # the altitude difference a moment ahead: a pair one of which already climbs or
            # descends agrees on the sides from the same (antisymmetric) number
            off_t[:, 2] + rel_t[:, 2] * VERTICAL_LOOKAHEAD_S,
            obs.pair_rank.take(t),
            every,
            params.dz_max,
            norm_rows(off_t),
            obs.layer_dz,
            params.alt_gain,
        )
    # rows without leader knowledge (the root, a lost follower) hold horizontally; their
    # vertical resolution stands (the loop gives the root its path)
    out[~obs.has_leader, :2] = 0.0
    if obs.pair_rank is None or params.dz_max <= 0.0:
        out[~obs.has_leader] = 0.0
    return out


SPEC = ControllerSpec(control=control)

"""Communication control: Algorithm 2 of the paper (Sec. IV-B), vectorised over UAVs.

Periods: T0 (control), T1 (followers' location messages to their threat set), T21 < T22 (a
leader's status broadcast). The protocol runs once per control period, so every timer fires on
the first control period at or after it is due.

- A **leader** (any UAV with followers) broadcasts its status (position, velocity, omega, time
  stamp) at start-up, then every T22 while its flying state is steady. At each broadcast it
  compares its state with the one it last broadcast: if omega moved by more than
  ``omega_threshold_radps`` or the speed by more than ``speed_threshold_mps``, the next period is
  T21, else T22 (Algorithm 2 lines 5-11). While on T22, a state change is broadcast at once and
  the timer restarts on T21 (the text of Sec. IV-B). The root's status also reaches the backbone
  leaders (over the 2.4 GHz backbone), so backbone leaders follow the root the same way.
- A **follower** sends its location every T1 to each node of its threat set (eq. (12))
  (Algorithm 2 lines 13-20), and a presence beacon to the UAVs on its channel every
  ``beacon_s`` while someone needs it (it knows a UAV other than its leader within the
  neighbour radius, or it manoeuvres); otherwise only once every idle period
  (:func:`beacon_idle_s`), which is short enough that a steady pair closing from beyond the
  neighbour radius is heard before it can become a threat (``docs/model.md``).
- The ``broadcast`` pattern (the paper's reference [24]): every UAV broadcasts its full state to
  its neighbours and followers every T1, with no threat-set gating and no adaptive period.

Timers start at a random phase within their first period (from the ``protocol`` stream), as
unsynchronised devices do. The same functions serve a field agent with ``n = 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import NDArray

from simfc.scenario import ProtocolSection, TimingSection
from simfc.trajectory import arc

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

EPS = 1e-9
# on a channel busy enough to slow the beacons this much, a change on T21 waits for its tick
AT_ONCE_SLOW_MAX = 2.0


@dataclass(frozen=True)
class ProtocolState:
    """Timers of every UAV.

    Attributes:
        status_due: ``(n,)`` time of the next status broadcast (inf for UAVs without followers).
        status_period: ``(n,)`` the leader's current period, T21 or T22 (s).
        ref_speed, ref_omega: ``(n,)`` the state at the last broadcast (m/s, rad/s).
        location_due: ``(n,)`` next location message to the threat set / state broadcast.
        beacon_due: ``(n,)`` next presence beacon (inf when beacons are off).
        beacon_last: ``(n,)`` time of the last presence beacon (-inf: none yet).
        status_sent, changes: ``(n,)`` counts of status broadcasts and of state changes seen.
        request_last: ``(n,)`` time of the follower's last status request (-inf: none yet).
        ref_pos, ref_vel: ``(n, 3)`` the position and velocity the last status carried (NaN:
            none yet); ref_t: ``(n,)`` its time stamp. Eq. (9) on them is what the followers
            predict (:func:`status_drift`).
        repeats_left: ``(n,)`` copies of the last change's status still to send, one a
            control period (``protocol.status_repeats``).
        slow: ``(n,)`` the factor (>= 1) on each UAV's beacon periods, from the busy ratio
            its radio measures (:func:`congestion_step`; 1: not slowed).
        at_once: ``(n,)`` a change seen on T21 is sent at once, not at the T21 tick
            (:func:`changes_pay`; while the channel is not congested, ``AT_ONCE_SLOW_MAX``).
    """

    status_due: FloatArray
    status_period: FloatArray
    ref_speed: FloatArray
    ref_omega: FloatArray
    location_due: FloatArray
    beacon_due: FloatArray
    beacon_last: FloatArray
    status_sent: NDArray[np.int64]
    changes: NDArray[np.int64]
    request_last: FloatArray
    ref_pos: FloatArray
    ref_vel: FloatArray
    ref_t: FloatArray
    repeats_left: NDArray[np.int64]
    slow: FloatArray
    at_once: BoolArray


@dataclass(frozen=True)
class Periods:
    """Protocol periods (s): one value each (a ``TimingSection`` serves as well), or one per UAV
    for a batch whose runs differ in timing. ``beacon_idle_s``: the presence beacon's period
    while nobody needs it (0: every ``beacon_s`` regardless, the paper's pattern)."""

    T1_s: float | FloatArray
    T21_s: float | FloatArray
    T22_s: float | FloatArray
    beacon_idle_s: float | FloatArray = 0.0

    @classmethod
    def of(cls, timing: TimingSection) -> Periods:
        return cls(timing.T1_s, timing.T21_s, timing.T22_s)


def concat(parts: list[ProtocolState]) -> ProtocolState:
    """The timers of several runs as one state (a batch)."""
    if len(parts) == 1:
        return parts[0]
    return ProtocolState(
        *(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(ProtocolState))
    )


def init(
    timing: TimingSection,
    protocol: ProtocolSection,
    is_leader: BoolArray,
    speed: FloatArray,
    omega: FloatArray,
    rng: np.random.Generator,
    t0: float = 0.0,
    gnss_noise_m: float = 0.0,
) -> ProtocolState:
    """Timers at start-up: leaders broadcast at once (line 5), others start at a random phase.

    ``gnss_noise_m``: the white noise of the UAVs' fixes (m an axis; 0: exact), which decides
    whether a change on T21 pays to be sent at once (:func:`changes_pay`)."""
    n = len(is_leader)
    status_due = np.where(is_leader, t0, np.inf)
    location_due = t0 + rng.random(n) * timing.T1_s
    beacon_due = (
        t0 + rng.random(n) * protocol.beacon_s if protocol.beacon_s > 0 else np.full(n, np.inf)
    )
    return ProtocolState(
        status_due=status_due,
        status_period=np.full(n, timing.T22_s),
        ref_speed=speed.astype(np.float64).copy(),
        ref_omega=omega.astype(np.float64).copy(),
        location_due=location_due,
        beacon_due=beacon_due,
        beacon_last=np.full(n, -np.inf),
        status_sent=np.zeros(n, dtype=np.int64),
        changes=np.zeros(n, dtype=np.int64),
        request_last=np.full(n, -np.inf),
        ref_pos=np.full((n, 3), np.nan),
        ref_vel=np.full((n, 3), np.nan),
        ref_t=np.full(n, np.nan),
        repeats_left=np.zeros(n, dtype=np.int64),
        slow=np.ones(n),
        at_once=np.full(n, changes_pay(protocol, timing, gnss_noise_m)),
    )


def changes_pay(protocol: ProtocolSection, timing: TimingSection, gnss_noise_m: float) -> bool:
    """Is a change of state seen on T21 worth a status at once (``protocol.changes_at_once``)?

    Waiting for the T21 tick leaves the followers extrapolating a velocity up to
    ``speed_threshold_mps`` off for up to ``T21``: ``speed_threshold_mps * T21`` of error (3 m
    by default). A status at once replaces it with the leader's own estimate, whose fix
    jumps by ``sqrt(2) * gnss_noise_m`` from one fix to the next: worth it only while that is
    smaller. The default receivers (0.5 m) and 1 m of noise send at once; 3 m or more (the
    campaign's 7 m / 3 m, 10 m / 5 m and 20 m / 10 m receivers) wait, as Algorithm 2 does
    (the 20 m / 10 m circle collided in 3 of 20 runs with every change at once, none
    without)."""
    return protocol.changes_at_once and (
        math.sqrt(2.0) * gnss_noise_m < protocol.speed_threshold_mps * timing.T21_s
    )


def state_changed(
    protocol: ProtocolSection, speed: FloatArray, omega: FloatArray, st: ProtocolState
) -> BoolArray:
    """Has the flying state moved beyond the thresholds since the last broadcast?"""
    return (np.abs(omega - st.ref_omega) > protocol.omega_threshold_radps) | (
        np.abs(speed - st.ref_speed) > protocol.speed_threshold_mps
    )


def status_drift(
    st: ProtocolState, t: float, pos: FloatArray, rows: IntArray | None = None
) -> FloatArray:
    """How far each UAV is at ``t`` (``pos``, ``(n, 3)``, its own estimate) from where eq. (9)
    puts it from its last status: the error of its followers' prediction, as far as the UAV
    itself can tell (m, ``(n,)``; NaN before its first status). With ``rows``, for those
    rows alone (``(len(rows),)``; each row's number is the same)."""
    v0, tau, p0, w = st.ref_vel, t - st.ref_t, st.ref_pos, st.ref_omega
    if rows is not None:
        v0, tau, p0, w = v0[rows], tau[rows], p0[rows], w[rows]
        pos = pos[rows]
    xy, _ = arc(
        p0[:, :2],
        np.hypot(v0[:, 0], v0[:, 1]),
        np.arctan2(v0[:, 1], v0[:, 0]),
        w,
        tau,
    )
    dz = pos[:, 2] - (p0[:, 2] + v0[:, 2] * tau)
    return np.sqrt((pos[:, 0] - xy[:, 0]) ** 2 + (pos[:, 1] - xy[:, 1]) ** 2 + dz**2)


def leader_step(
    timing: Periods,
    protocol: ProtocolSection,
    st: ProtocolState,
    t: float,
    speed: FloatArray,
    omega: FloatArray,
    pos: FloatArray | None = None,
    vel: FloatArray | None = None,
) -> tuple[ProtocolState, BoolArray]:
    """Algorithm 2 for the leaders at control time ``t``: who broadcasts status now.

    Args:
        speed, omega: ``(n,)`` each UAV's current horizontal speed and turn rate.
        pos, vel: ``(n, 3)`` each UAV's position (its own estimate) and velocity, the status's
            content. With ``protocol.status_drift_m`` above 0, a leader whose position has
            drifted further than that from eq. (9)'s prediction of its last status counts as
            changed and broadcasts at once, whatever its period (None: no such test, the
            paper's Algorithm 2).

    Returns:
        The new timers and a ``(n,)`` mask of the UAVs that broadcast now.
    """
    changed = state_changed(protocol, speed, omega, st)
    drifted = np.zeros(len(speed), dtype=bool)
    leader = np.isfinite(st.status_due)
    if pos is not None and protocol.status_drift_m > 0.0:
        # only a leader's drift counts (below, every use of it is with ``leader``)
        rows = np.flatnonzero(leader)
        with np.errstate(invalid="ignore"):
            drifted[rows] = status_drift(st, t, pos, rows) > protocol.status_drift_m
        changed = changed | drifted
    due = leader & (t + EPS >= st.status_due)
    on_long = st.status_period >= timing.T22_s - EPS
    # a change while on T22 (or on either, protocol.changes_at_once), or a drift on either
    # period: send at once
    at_once = on_long | (st.at_once & (st.slow < AT_ONCE_SLOW_MAX))
    immediate = leader & ~due & ((at_once & changed) | drifted)
    timed = due | immediate
    period = np.where(timed, np.where(changed, timing.T21_s, timing.T22_s), st.status_period)
    # a change's status goes out again, one control period later, status_repeats times (a
    # broadcast is never acknowledged; the copies carry the state of their own period)
    again = leader & ~timed & (st.repeats_left > 0)
    send = timed | again
    left = np.where(
        timed & changed, protocol.status_repeats, st.repeats_left - (send & (st.repeats_left > 0))
    )
    new = replace(
        st,
        status_due=np.where(timed, t + period, st.status_due),
        status_period=period,
        ref_speed=np.where(send, speed, st.ref_speed),
        ref_omega=np.where(send, omega, st.ref_omega),
        status_sent=st.status_sent + send,
        changes=st.changes + (timed & changed),
        repeats_left=left.astype(np.int64),
    )
    if pos is not None and vel is not None:
        sent = send[:, None]
        new = replace(
            new,
            ref_pos=np.where(sent, pos, st.ref_pos),
            ref_vel=np.where(sent, vel, st.ref_vel),
            ref_t=np.where(send, t, st.ref_t),
        )
    return new, send


def request_step(
    timing: Periods, protocol: ProtocolSection, st: ProtocolState, t: float, age: FloatArray
) -> tuple[ProtocolState, BoolArray]:
    """Status requests at ``t``: the followers whose leader's last status is ``age`` old
    (``(n,)``, NaN for rows that have no leader) and older than ``T22 + status_request_s``
    ask, then again at lateness ``s``, ``2 s``, ``3 s``, then ``5 s``, ``9 s``, ``17 s``...
    (``s = status_request_s``; 0: never ask): the requests back off like any retry on a
    shared medium once four went unanswered. Statuses are sent
    once, as broadcasts: a follower in a fade, or on a busy channel, can miss several in a
    row, and nothing in Algorithm 2 asks again before the leader timeout makes it hold."""
    every = protocol.status_request_s
    if every <= 0.0:
        return st, np.zeros(len(age), dtype=bool)
    with np.errstate(invalid="ignore"):
        late = age - (np.asarray(timing.T22_s) + every)  # how late the status is (s)
        before = late - (t - st.request_last)  # how late it was at the last request
        first = ~(before >= -EPS)  # no request yet in this drought
        # then every s up to 3 s late (the election's 15 s timeout by default), then
        # backing off: at lateness 0, s, 2 s, 3 s, 5 s, 9 s, 17 s... (a saturated channel
        # that loses statuses must not be flooded with requests for them)
        again = late + EPS >= np.maximum(before + every, 2.0 * before - 2.0 * every)
        ask = (late >= -EPS) & (first | again)
    return replace(st, request_last=np.where(ask, t, st.request_last)), ask


def answer_requests(st: ProtocolState, t: float, leaders: IntArray) -> ProtocolState:
    """The leaders that received a status request broadcast their status at ``t`` (their
    period's timer goes on from there, as after any status)."""
    if not len(leaders):
        return st
    leaders = leaders[np.isfinite(st.status_due[leaders])]  # (only UAVs that lead)
    due = st.status_due.copy()
    due[leaders] = np.minimum(due[leaders], t)
    return replace(st, status_due=due)


def periodic_step(
    due: FloatArray, period: float | FloatArray, t: float
) -> tuple[FloatArray, BoolArray]:
    """A plain periodic timer: who fires at ``t``, and the next due times (phase kept).

    ``period`` is one value or one per UAV; a period of 0 or inf never re-arms.
    """
    fire = t + EPS >= due
    per = np.asarray(period, dtype=np.float64)
    ok = (per > 0) & np.isfinite(per)
    safe = np.where(ok, per, 1.0)
    # skip whole periods missed (a period shorter than T0 fires once per control period)
    missed = np.floor((t + EPS - due) / safe) + 1.0
    return np.where(fire & ok, due + np.maximum(missed, 1.0) * safe, due), fire


def beacon_idle_s(
    beacon_s: float,
    threshold_mps: float,
    radius_m: float,
    r_threat_m: float,
    horizon_s: float,
    closing: IntArray,
) -> FloatArray:
    """The presence beacon's idle period of each UAV (s): ``max(beacon_s, (R - r_t) / v_c - h)``.

    A steady follower flies within ``threshold_mps`` of its leader's velocity (else it
    manoeuvres and beacons every period), so a steady UAV closes on those who hear its beacons
    at most at ``v_c = k threshold_mps``, ``k`` its closing factor
    (:func:`simfc.separation.closing_factor`: 2 for siblings). Nobody evaluates a beacon
    beyond the neighbour radius ``R`` (nobody needs it there); one heard inside ``R`` gives its
    receiver company, and both then beacon every ``beacon_s``. An idle beacon every
    ``(R - r_t) / v_c - h`` is therefore heard while the pair is still ``v_c h`` outside the
    threat radius ``r_t``: before its closest approach within the threat horizon ``h`` can come
    inside ``r_t``. ``closing``: ``(n,)`` each UAV's ``k``. 0 where ``beacon_s`` is 0 (no
    beacons).
    """
    k = np.maximum(np.asarray(closing, dtype=np.float64), 1.0)
    if beacon_s <= 0.0:
        return np.zeros(len(k))
    if threshold_mps <= 0.0:
        return np.full(len(k), beacon_s)
    with np.errstate(over="ignore"):  # a vanishing threshold: idle for ever (it manoeuvres)
        idle = (radius_m - r_threat_m) / (k * threshold_mps) - horizon_s
    return np.maximum(idle, beacon_s)


SLOW_ADAPT_S = 2.0  # the beacon slowdown moves by busy / target in this time
SLOW_MAX = 20.0  # ... up to this factor (a beacon at least every 20 beacon_s)


def congestion_step(
    protocol: ProtocolSection, slow: FloatArray, busy: FloatArray, dt: float
) -> FloatArray:
    """The factor on each UAV's beacon periods after a control period ``dt`` in which its radio
    measured the busy ratio ``busy`` ``(n,)``: ``slow (busy / target) ** (dt / SLOW_ADAPT_S)``
    within ``[1, SLOW_MAX]`` (``protocol.beacon_busy_target``; 0: always 1).

    Congestion control of the presence beacons, after ETSI's decentralised congestion control
    of vehicular beacons (TS 102 687) and LIMERIC's integral rule: while the channel is busier
    than the target the beacons slow down, by the ratio every ``SLOW_ADAPT_S``, and speed up
    again below it, so a channel whose load is mostly beacons settles at the target whatever
    the number of UAVs on it. A layer whose UAVs all manoeuvre at once (a turn into the
    wind) beacons every ``beacon_fast_s``, and on a channel carrying a few hundred UAVs that
    is more than the medium holds (``docs/model.md``, "Beacons under congestion"). Statuses,
    locations and requests are never slowed."""
    target = protocol.beacon_busy_target
    if target <= 0.0:
        return np.ones(len(slow))
    ratio = np.maximum(busy, 1e-3) / target
    out: FloatArray = np.clip(slow * ratio ** (dt / SLOW_ADAPT_S), 1.0, SLOW_MAX)
    return out


def follower_step(
    timing: Periods,
    protocol: ProtocolSection,
    st: ProtocolState,
    t: float,
    manoeuvring: BoolArray | None = None,
    needed: BoolArray | None = None,
) -> tuple[ProtocolState, BoolArray, BoolArray]:
    """Location (every T1) and beacon (every ``beacon_s``) timers at ``t``.

    ``manoeuvring`` (the layer separation scheme): rows that fly off their leader's velocity
    beacon every ``beacon_fast_s`` instead, so that the UAVs they pass hear them in time; a
    beacon further off than that is brought forward to now.

    ``needed``: rows whose beacon someone needs now (:func:`simfc.separation.beacon_needed`);
    with a ``timing.beacon_idle_s`` above 0, a due beacon of the other rows goes out only once
    that long has passed since their last one, and otherwise stays due (it goes out as soon
    as it is needed). None: every due beacon goes out.

    Returns:
        New timers, ``(n,)`` mask of location senders, ``(n,)`` mask of beacon senders.
    """
    loc_due, loc = periodic_step(st.location_due, timing.T1_s, t)
    slow = st.slow if np.any(st.slow > 1.0) else None
    period: float | FloatArray = protocol.beacon_s if slow is None else protocol.beacon_s * slow
    due = st.beacon_due
    fast = protocol.beacon_fast_s
    if manoeuvring is not None and fast > 0 and protocol.beacon_s > 0 and np.any(manoeuvring):
        fast_p = fast if slow is None else fast * slow
        due = np.where(manoeuvring & (due - t > fast_p + EPS), t, due)
        period = np.where(manoeuvring, fast_p, period)
    bea_due, bea = periodic_step(due, period, t)
    idle = np.asarray(getattr(timing, "beacon_idle_s", 0.0), dtype=np.float64)  # a TimingSection: 0
    if needed is not None and np.any(idle > 0.0):
        hold = bea & ~needed & (t - st.beacon_last < idle - EPS)  # -inf: never beaconed
        bea = bea & ~hold
        bea_due = np.where(hold, due, bea_due)
    last = np.where(bea, t, st.beacon_last)
    return replace(st, location_due=loc_due, beacon_due=bea_due, beacon_last=last), loc, bea

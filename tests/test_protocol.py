"""Algorithm 2 (Sec. IV-B): leader status periods T21/T22, follower T1 and beacon timers."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from simfc import protocol
from simfc.scenario import ProtocolSection, TimingSection

T0 = 0.1


def drive(
    timing: TimingSection, proto: ProtocolSection, track, duration: float, with_pos: bool
) -> tuple[list[float], protocol.ProtocolState]:
    """Drive one leader along ``track(t) -> (pos (3,), vel (3,), omega)`` through
    ``duration`` seconds of control periods: its status send times and its last timers (the
    drift test sees ``pos`` and ``vel`` when ``with_pos``)."""
    _, v0, w0 = track(0.0)
    st = protocol.init(
        timing,
        proto,
        np.array([True]),
        np.array([math.hypot(v0[0], v0[1])]),
        np.array([w0]),
        np.random.default_rng(0),
    )
    sent = []
    for k in range(round(duration / T0)):
        t = k * T0
        p, v, w = track(t)
        st, send = protocol.leader_step(
            timing,
            proto,
            st,
            t,
            np.array([math.hypot(v[0], v[1])]),
            np.array([w]),
            np.array([p]) if with_pos else None,
            np.array([v]) if with_pos else None,
        )
        if send[0]:
            sent.append(round(t, 6))
    return sent, st


def run_leader(
    timing: TimingSection, proto: ProtocolSection, speed_of, omega_of, duration: float
) -> tuple[list[float], protocol.ProtocolState]:
    """Algorithm 2's test alone: a leader flying east at ``speed_of(t)``, turning at
    ``omega_of(t)``, no positions."""

    def track(t: float):
        return np.zeros(3), np.array([speed_of(t), 0.0, 0.0]), omega_of(t)

    return drive(timing, proto, track, duration, with_pos=False)


@pytest.mark.parametrize("T22", [1.0, 3.0, 5.0, 8.0])
def test_steady_cruise_sends_duration_over_T22(T22: float) -> None:
    timing = TimingSection(T0_s=T0, T21_s=1.0, T22_s=T22)
    sent, st = run_leader(timing, ProtocolSection(), lambda t: 10.0, lambda t: 0.0, 100.0)
    assert len(sent) == math.ceil(100.0 / T22 - 1e-9)
    assert np.allclose(np.diff(sent), T22)
    assert sent[0] == 0.0  # line 5: broadcast first, then wait
    assert int(st.changes[0]) == 0


def test_state_change_is_sent_at_once_then_T21_until_steady() -> None:
    timing = TimingSection(T0_s=T0, T21_s=1.0, T22_s=5.0)
    # omega steps from 0 to 0.2 rad/s at t = 12.3 s and stays (a turn of constant rate)
    sent, st = run_leader(
        timing,
        ProtocolSection(status_repeats=0, changes_at_once=False),  # Algorithm 2 as printed
        lambda t: 10.0,
        lambda t: 0.2 if t >= 12.3 - 1e-9 else 0.0,
        40.0,
    )
    assert 12.3 in sent  # immediate broadcast on the change, not at the next T22 tick (15 s)
    after = [s for s in sent if s > 12.3]
    assert math.isclose(after[0], 13.3)  # timer reset, short period T21
    # the state is steady again (constant omega): the period after that is T22 again
    assert math.isclose(after[1] - after[0], 5.0)
    # in a steady cruise with one change: duration/T22 plus one per change, give or take the
    # phase the change puts on the timer
    steady = math.ceil(40.0 / 5.0)
    assert steady <= len(sent) <= steady + 2
    assert int(st.changes[0]) == 1


def _two_steps(proto: ProtocolSection, slow: float = 1.0) -> list[float]:
    """A leader cruising at 10 m/s that speeds up to 12 m/s at 10 s and to 14 m/s at 11 s
    (T21 = 3 s, T22 = 5 s, no copies): its status send times; ``slow``: its beacons' slowdown
    (the busy ratio its radio measured, :func:`protocol.congestion_step`)."""
    timing = TimingSection(T0_s=T0, T21_s=3.0, T22_s=5.0)
    st = protocol.init(
        timing, proto, np.array([True]), np.array([10.0]), np.array([0.0]),
        np.random.default_rng(0),
    )  # fmt: skip
    st = replace(st, slow=np.array([slow]))
    sent = []
    for k in range(round(20.0 / T0)):
        t = k * T0
        v = 10.0 + 2.0 * (t >= 10.0 - 1e-9) + 2.0 * (t >= 11.0 - 1e-9)
        st, send = protocol.leader_step(timing, proto, st, t, np.array([v]), np.array([0.0]))
        if send[0]:
            sent.append(round(t, 6))
    return sent


def test_a_change_on_t21_is_sent_at_once_unless_the_channel_is_congested() -> None:
    """The first change (on T22) goes at once in every case and puts the leader on T21; the
    second, 1 s later: at once by default, at the T21 tick (13 s) as Algorithm 2 prints it
    (``changes_at_once = false``) and on a channel that slows the beacons twofold."""
    at_once = _two_steps(ProtocolSection(status_repeats=0))
    printed = _two_steps(ProtocolSection(status_repeats=0, changes_at_once=False))
    busy = _two_steps(ProtocolSection(status_repeats=0), slow=protocol.AT_ONCE_SLOW_MAX)
    assert 10.0 in at_once and 10.0 in printed and 10.0 in busy
    assert 11.0 in at_once and 14.0 in at_once  # then T21 from the second change
    assert 11.0 not in printed and 13.0 in printed  # the T21 tick from the first
    assert busy == printed
    # below the slowdown's bound a change still goes at once
    assert _two_steps(ProtocolSection(status_repeats=0), slow=1.5) == at_once


def test_small_changes_below_threshold_do_not_trigger() -> None:
    timing = TimingSection(T0_s=T0, T21_s=1.0, T22_s=5.0)
    proto = ProtocolSection(omega_threshold_radps=0.05, speed_threshold_mps=1.0)
    rng = np.random.default_rng(3)
    noise_w = rng.uniform(-0.02, 0.02, 1000)
    noise_v = rng.uniform(-0.4, 0.4, 1000)
    sent, st = run_leader(
        timing,
        proto,
        lambda t: 10.0 + noise_v[round(t / T0)],
        lambda t: noise_w[round(t / T0)],
        100.0,
    )
    assert len(sent) == 20 and int(st.changes[0]) == 0


def test_follower_timers_keep_their_period_and_phase() -> None:
    timing = TimingSection(T0_s=T0, T1_s=1.0)
    proto = ProtocolSection(beacon_s=2.0)
    n = 50
    st = protocol.init(
        timing,
        proto,
        np.zeros(n, dtype=bool),
        np.full(n, 10.0),
        np.zeros(n),
        np.random.default_rng(1),
    )
    assert np.all(np.isinf(st.status_due))  # followers never broadcast status
    loc_count = np.zeros(n, dtype=int)
    bea_count = np.zeros(n, dtype=int)
    for k in range(1000):
        st, loc, bea = protocol.follower_step(timing, proto, st, k * T0)
        loc_count += loc
        bea_count += bea
    # 100 s / T1 (a phase late in the first period can push the last one past the end)
    assert np.all((loc_count >= 99) & (loc_count <= 100)) and loc_count.mean() > 99.5
    assert np.all((bea_count >= 49) & (bea_count <= 50))
    # phases differ between UAVs (unsynchronised devices)
    assert len(np.unique(np.round(st.location_due % 1.0, 6))) > 5


def test_periodic_timer_shorter_than_control_period_fires_every_period() -> None:
    due = np.array([0.0])
    fired = 0
    for k in range(10):
        due, fire = protocol.periodic_step(due, 0.03, k * T0)
        fired += int(fire[0])
    assert fired == 10
    assert due[0] > 0.9


# ------------------------------------------------------------ beacons under congestion


def _beacon_counts(slow: np.ndarray, manoeuvring: bool) -> np.ndarray:
    """Beacons and locations of followers whose beacon periods are stretched by ``slow``,
    through 60 s of control periods (beacon_s 1 s, beacon_fast_s 0.2 s; ``manoeuvring``: all
    of them)."""
    timing = TimingSection(T0_s=T0, T1_s=1.0)
    proto = ProtocolSection(beacon_s=1.0, beacon_fast_s=0.2)
    n = len(slow)
    st = protocol.init(
        timing, proto, np.zeros(n, bool), np.zeros(n), np.zeros(n), np.random.default_rng(4)
    )
    st = replace(st, slow=slow)
    man = np.full(n, manoeuvring)
    count = np.zeros((2, n), dtype=int)
    for k in range(600):
        st, loc, bea = protocol.follower_step(timing, proto, st, k * T0, man)
        count += np.vstack([bea, loc])
    return count


def test_the_beacon_slowdown_integrates_the_busy_ratios_excess_over_its_target() -> None:
    proto = ProtocolSection()  # target 0.5
    busy = np.array([0.25, 0.5, 1.0, 2.0])
    slow = np.ones(4)
    for _ in range(20):  # 2 s of control periods at a constant busy ratio
        slow = protocol.congestion_step(proto, slow, busy, T0)
    # by busy / target every SLOW_ADAPT_S (2 s), never below 1
    assert slow == pytest.approx([1.0, 1.0, 2.0, 4.0])
    for _ in range(60):
        slow = protocol.congestion_step(proto, slow, busy, T0)
    assert slow == pytest.approx([1.0, 1.0, 16.0, protocol.SLOW_MAX])
    # quiet again: back to 1 at the same pace
    for _ in range(20):
        slow = protocol.congestion_step(proto, slow, np.full(4, 0.25), T0)
    assert slow == pytest.approx([1.0, 1.0, 8.0, 10.0])
    off = ProtocolSection(beacon_busy_target=0.0)
    assert protocol.congestion_step(off, slow, busy, T0).tolist() == [1.0] * 4


def test_slowed_beacons_go_out_that_many_times_less_often() -> None:
    slow = np.array([1.0, 1.0, 2.0, 4.0])
    free, loc_free = _beacon_counts(np.ones(4), manoeuvring=True)
    fast, loc = _beacon_counts(slow, manoeuvring=True)
    # every beacon_fast_s (beacon_s steady) times the factor; a factor of 1 is the very
    # beacons of the unslowed pattern
    assert fast[:2].tolist() == free[:2].tolist()
    assert np.all(np.abs(fast[:2] - 300) <= 1)
    assert abs(fast[2] - 150) <= 1 and abs(fast[3] - 75) <= 1
    steady, _ = _beacon_counts(slow, manoeuvring=False)
    assert np.all(np.abs(steady[:2] - 60) <= 1) and abs(steady[2] - 30) <= 1
    assert abs(steady[3] - 15) <= 1
    # locations (and statuses, leader_step) are never slowed
    assert loc.tolist() == loc_free.tolist() and np.all(np.abs(loc - 60) <= 1)


# ------------------------------------------------------------ presence beacons on demand


def test_beacon_idle_period_is_the_time_a_steady_pair_takes_to_cross_the_neighbour_ring() -> None:
    """``max(beacon_s, (R - r_t) / (k v_s) - h)``: the layer scheme's defaults (R = 24 m,
    r_t = 6 m, h = 3 s, v_s = 1 m/s) give 6 s for siblings (k = 2), 3 s at k = 3, 1.5 s at
    k = 4 and the plain period from k = 5 on; the paper's scheme (R = 4 m, r_t = 2 m, h = 0)
    1 s."""
    k = np.array([2, 3, 4, 5, 8])
    idle = protocol.beacon_idle_s(1.0, 1.0, 24.0, 6.0, 3.0, k)
    assert idle.tolist() == [6.0, 3.0, 1.5, 1.0, 1.0]
    assert protocol.beacon_idle_s(1.0, 1.0, 4.0, 2.0, 0.0, k[:1]).tolist() == [1.0]
    # a pair that closes at k v_s from just outside R, unheard for one idle period, is still
    # v_c h outside r_t when the next idle beacon is heard
    v_c = k[:3] * 1.0
    assert np.all(24.0 - v_c * idle[:3] - v_c * 3.0 >= 6.0 - 1e-9)
    assert protocol.beacon_idle_s(0.0, 1.0, 24.0, 6.0, 3.0, k).tolist() == [0.0] * 5  # no beacons
    assert protocol.beacon_idle_s(2.0, 0.0, 24.0, 6.0, 3.0, k).tolist() == [2.0] * 5


def _beacon_times(needed_of, idle: float, duration: float = 60.0) -> list[list[float]]:
    """Drive two followers' beacon timers (beacon_s 1 s, idle period ``idle``) and return the
    times at which each one beacons; ``needed_of(t)`` gives the ``(2,)`` need."""
    timing = TimingSection(T0_s=T0, T1_s=1.0)
    periods = protocol.Periods(1.0, 1.0, 5.0, beacon_idle_s=idle)
    proto = ProtocolSection(beacon_s=1.0)
    st = protocol.init(
        timing, proto, np.zeros(2, bool), np.zeros(2), np.zeros(2), np.random.default_rng(3)
    )
    times: list[list[float]] = [[], []]
    for k in range(round(duration / T0)):
        t = k * T0
        st, _, bea = protocol.follower_step(periods, proto, st, t, None, needed_of(t))
        for i in np.flatnonzero(bea):
            times[i].append(round(t, 6))
    return times


def test_a_beacon_nobody_needs_goes_out_once_per_idle_period() -> None:
    lonely, busy = _beacon_times(lambda t: np.array([False, True]), idle=6.0)
    assert len(busy) in (59, 60)  # every beacon_s
    gaps = np.diff(lonely)
    assert len(lonely) in (10, 11) and np.all(gaps >= 6.0 - 1e-6) and np.all(gaps <= 6.0 + T0)
    # without an idle period (beacon_on_demand = false) the need changes nothing
    same = _beacon_times(lambda t: np.array([False, True]), idle=0.0)
    assert len(same[0]) == len(busy)


def test_a_held_beacon_goes_out_as_soon_as_someone_needs_it() -> None:
    """Company arriving at 20.05 s: the held beacon goes out at the next control period, then
    every beacon_s on its old phase; the first beacon of all goes out at once."""
    need = lambda t: np.array([t >= 20.05, t >= 20.05])  # noqa: E731
    times = _beacon_times(need, idle=6.0, duration=30.0)
    for ts in times:
        assert ts[0] < 1.0  # the first beacon of all: nobody has heard this UAV yet
        late = [x for x in ts if x >= 20.05]
        assert late[0] == pytest.approx(20.1)
        assert np.allclose(np.diff(late[1:]), 1.0)
        assert all(np.diff([x for x in ts if x < 20.05]) >= 6.0 - 1e-6)


def test_the_closing_factor_counts_generations_to_the_worst_common_ancestor() -> None:
    from simfc.separation import closing_factor
    from simfc.swarm import Hierarchy

    # L11 <- L12, F11; L12 <- F21, F22 (the layer scheme: one channel per layer)
    h = Hierarchy(
        ("L11", "L12", "F11", "F21", "F22"),
        np.array([-1, 0, 0, 1, 1]),
        np.array([1, 1, 2, 2, 2]),
        0,
    )
    per_layer = np.array([0, 0, 1, 1, 1])
    # k = d_i + D: L12 (depth 1) shares the root's channel (D = 1); F11 (depth 1) hears F21,
    # two generations below their common ancestor L11 (1 + 2); F21 and F22 at worst a cousin
    # as deep (2 + 2)
    assert closing_factor(h, per_layer, "siblings", "layer").tolist() == [1, 2, 3, 4, 4]
    assert closing_factor(h, per_layer, "siblings", "siblings").tolist() == [2] * 5
    # F11 alone on its channel; F21 and F22 share theirs: siblings, but the bound takes the
    # root as the common ancestor (conservative)
    own = np.array([0, 0, 1, 2, 2])
    assert closing_factor(h, own, "siblings", "layer").tolist() == [1, 2, 2, 4, 4]


def test_a_beacon_is_needed_by_company_or_a_manoeuvre_not_by_ones_leader() -> None:
    from simfc.controllers.base import Observation
    from simfc.separation import beacon_needed, manoeuvring

    n = 4
    vel = np.zeros((n, 3))
    vel[:, 0] = 10.0
    vel[3, 1] = 2.0  # 2 m/s off its leader's velocity: manoeuvring
    obs = Observation(
        pos=np.zeros((n, 3)),
        vel=vel,
        has_leader=np.array([False, True, True, True]),
        leader_pos=np.zeros((n, 3)),
        leader_vel=np.tile([10.0, 0.0, 0.0], (n, 1)),
        leader_omega=np.zeros(n),
        leader_age=np.zeros(n),
        pair_i=np.array([0, 1, 2]),  # the root knows F1; F1 knows its leader; F2 knows F3
        pair_offset=np.ones((3, 3)),
        pair_vel=np.zeros((3, 3)),
        pair_threat=np.zeros(3, bool),
        pair_leader=np.array([False, True, False]),
    )
    assert beacon_needed(obs, manoeuvring(obs, 1.0)).tolist() == [False, False, True, True]


def test_a_follower_holding_or_deaf_needs_its_beacon_and_fast_when_alone() -> None:
    """A follower with no leader knowledge hovers while the formation flies on, one whose
    receiver hears nothing cannot know who comes near: both are unsure and need their beacon;
    alone (no company) they count as manoeuvring (fast beacons: whoever comes must hear them
    soon), with company they beacon at the plain rate (faster beacons would load a dense
    channel that is losing frames already); the root never beacons."""
    from simfc.controllers.base import Observation
    from simfc.separation import beacon_needed, manoeuvring, unsure

    n = 6
    obs = Observation(
        pos=np.zeros((n, 3)),
        vel=np.zeros((n, 3)),
        # root; follower; holding alone; deaf alone; holding with company; deaf with company
        has_leader=np.array([False, True, False, True, False, True]),
        leader_pos=np.zeros((n, 3)),
        leader_vel=np.zeros((n, 3)),
        leader_omega=np.zeros(n),
        leader_age=np.zeros(n),
        pair_i=np.array([4, 5]),
        pair_offset=np.ones((2, 3)),
        pair_vel=np.zeros((2, 3)),
        pair_threat=np.zeros(2, bool),
        pair_leader=np.zeros(2, bool),
    )
    follower = np.array([False, True, True, True, True, True])
    deaf = np.array([False, False, False, True, False, True])
    doubt = unsure(obs, follower, deaf)
    assert doubt.tolist() == [False, False, True, True, True, True]
    assert not manoeuvring(obs, 1.0).any()
    man = manoeuvring(obs, 1.0, doubt)
    assert man.tolist() == [False, False, True, True, False, False]
    assert beacon_needed(obs, manoeuvring(obs, 1.0)).tolist() == [False] * 5 + [True]
    assert beacon_needed(obs, man, doubt).tolist() == [False, False, True, True, True, True]


def test_a_follower_asks_for_a_late_status_and_backs_off() -> None:
    """request_step: a follower whose leader's last status is older than T22 +
    status_request_s asks, then again every s up to 3 s late, then backing off (5 s, 9 s
    late...); a fresh one, a UAV without a leader (NaN) and status_request_s = 0 never ask."""
    timing = TimingSection(T21_s=3.0, T22_s=5.0)
    proto = ProtocolSection(status_request_s=2.0)
    rng = np.random.default_rng(0)
    st = protocol.init(timing, proto, np.zeros(3, bool), np.zeros(3), np.zeros(3), rng)
    periods = protocol.Periods.of(timing)
    asked = []
    for k in range(200):
        t = 10.0 + k * T0
        age = np.array([7.5 + k * T0, 1.0, np.nan])  # late and growing; fresh; no leader
        st, ask = protocol.request_step(periods, proto, st, t, age)
        assert not ask[1] and not ask[2]
        if ask[0]:
            asked.append(round(t, 6))
    assert asked == [10.0, 12.0, 14.0, 16.0, 18.5, 23.5]  # lateness 0.5 2.5 4.5 6.5 9 14
    off = ProtocolSection(status_request_s=0.0)
    _, ask = protocol.request_step(periods, off, st, 20.0, np.array([99.0, 99.0, 99.0]))
    assert not ask.any()


def test_a_leader_asked_for_its_status_sends_it_at_the_next_period() -> None:
    timing = TimingSection(T21_s=3.0, T22_s=5.0)
    proto = ProtocolSection()
    rng = np.random.default_rng(0)
    lead = np.array([True, False])
    st = protocol.init(timing, proto, lead, np.zeros(2), np.zeros(2), rng)
    st, send = protocol.leader_step(timing, proto, st, 0.0, np.zeros(2), np.zeros(2))
    assert send.tolist() == [True, False]  # the take-off status; the next one is due at 5 s
    st = protocol.answer_requests(st, 1.2, np.array([0, 1]))  # (1 leads no one: ignored)
    assert not np.isfinite(st.status_due[1])
    st, send = protocol.leader_step(timing, proto, st, 1.2, np.zeros(2), np.zeros(2))
    assert send.tolist() == [True, False]
    assert st.status_due[0] == pytest.approx(1.2 + timing.T22_s)


def fly_leader(proto: ProtocolSection, track, duration: float, with_pos: bool = True):
    """:func:`drive` with T21 = 3 s, T22 = 5 s: the status send times."""
    return drive(TimingSection(T0_s=T0, T21_s=3.0, T22_s=5.0), proto, track, duration, with_pos)[0]


def _arc_track(v: float, w: float, t_turn: float = 0.0):
    """Straight east at ``v`` until ``t_turn``, then a left turn at ``w`` rad/s, computed on
    the turn's circle (centre ``v / w`` to the left of the turn's start), not by eq. (9)."""

    def track(t: float):
        if t <= t_turn + 1e-9:
            return np.array([v * t, 0.0, 100.0]), np.array([v, 0.0, 0.0]), 0.0
        R, a = v / w, w * (t - t_turn)
        p = np.array([v * t_turn + R * math.sin(a), R - R * math.cos(a), 100.0])
        return p, np.array([v * math.cos(a), v * math.sin(a), 0.0]), w

    return track


def test_a_leader_on_the_arc_its_status_predicts_never_drifts() -> None:
    """Flying the constant turn its last status carried, the leader is where eq. (9) puts it:
    the drift test adds no status to Algorithm 2's T22 sequence."""
    proto = ProtocolSection(status_drift_m=0.5)
    sent = fly_leader(proto, _arc_track(10.0, 0.03, -1.0), 60.0)
    assert sent == fly_leader(proto, _arc_track(10.0, 0.03, -1.0), 60.0, with_pos=False)
    assert sent == [5.0 * k for k in range(12)]


def test_a_turn_below_the_omega_threshold_is_sent_once_it_drifts_past_the_limit() -> None:
    """A turn at 0.04 rad/s (below the 0.0524 rad/s threshold: Algorithm 2 never sees it as a
    change) from t = 10 s, just after a status: the followers' straight-line prediction falls
    behind the circle; the leader sends at the first period where it is more than
    ``status_drift_m`` off; a drift is a change of state, so the next status is T21 later,
    and T22 after that (the status carries the turn)."""
    w, v, limit = 0.04, 10.0, 3.0
    proto = ProtocolSection(status_drift_m=limit, status_repeats=0)
    sent = fly_leader(proto, _arc_track(v, w, 10.0), 30.0)
    # independent: the chord between the circle and the tangent line, first above the limit
    R = v / w
    first = next(
        round(10.0 + k * T0, 6)
        for k in range(1, 100)
        if math.hypot(v * k * T0 - R * math.sin(w * k * T0), R - R * math.cos(w * k * T0)) > limit
    )
    assert 13.0 < first < 15.0  # well before the next T22 tick at 15 s
    assert sent[:4] == [0.0, 5.0, 10.0, first]
    # that status carries the turn: the prediction follows the circle from there, no more drift
    assert sent[4:] == pytest.approx([first + 3.0, first + 8.0, first + 13.0])
    # without the test, Algorithm 2 as printed: the T22 ticks alone
    assert fly_leader(
        ProtocolSection(status_drift_m=0.0, status_repeats=0), _arc_track(v, w, 10.0), 30.0
    ) == [
        0.0,
        5.0,
        10.0,
        15.0,
        20.0,
        25.0,
    ]


def _climb(t: float):
    """East at 10 m/s at 50 m, climbing at 2.2 m/s from t = 10 s."""
    dz = 2.2 * max(t - 10.0, 0.0)
    return np.array([10.0 * t, 0.0, 50.0 + dz]), np.array([10.0, 0.0, 2.2 if t > 10 else 0]), 0


def test_a_climb_is_sent_once_it_drifts_past_the_limit() -> None:
    """Algorithm 2 tests horizontal speed and turn rate only; a leader that starts climbing
    at 2.2 m/s at t = 10 s is 3 m above its prediction after 1.36 s: the status goes out at
    11.4 s, carrying the climb; the next one T21 later, then T22 (the state is steady again)."""

    sent = fly_leader(ProtocolSection(status_drift_m=3.0, status_repeats=0), _climb, 25.0)
    assert sent == pytest.approx([0.0, 5.0, 10.0, 11.4, 14.4, 19.4, 24.4])


def test_gnss_noise_on_a_straight_line_does_not_trigger_the_drift_test() -> None:
    """The own estimate a status carries jumps with every fix (the default receiver: 1.5 m
    bias, 0.5 m noise); 3 m of drift is far beyond what the fixes alone move it by."""
    rng = np.random.default_rng(7)
    bias = rng.normal(0.0, 1.5, 2)
    noise = rng.normal(0.0, 0.5, (400, 2))

    def track(t: float):
        e = bias + noise[round(t / T0) // 5]  # a fix every 0.5 s
        return np.array([10.0 * t + e[0], e[1], 80.0]), np.array([10.0, 0.0, 0.0]), 0.0

    assert fly_leader(ProtocolSection(status_drift_m=3.0), track, 100.0) == [
        5.0 * k for k in range(20)
    ]


def test_status_drift_is_the_distance_to_eq_9s_prediction() -> None:
    """protocol.status_drift against the closed form: a status at t = 2 s from (10, 0, 50),
    heading north at 8 m/s, turning right at 0.1 rad/s, climbing 1 m/s; 3 s later eq. (9)
    puts it on the circle of radius 80 m about (90, 0)."""
    timing = TimingSection(T0_s=T0)
    st = protocol.init(
        timing,
        ProtocolSection(),
        np.array([True]),
        np.zeros(1),
        np.zeros(1),
        np.random.default_rng(0),
    )
    assert np.isnan(protocol.status_drift(st, 1.0, np.zeros((1, 3))))[0]  # no status yet
    st, _ = protocol.leader_step(
        timing,
        ProtocolSection(),
        st,
        2.0,
        np.array([8.0]),
        np.array([-0.1]),
        np.array([[10.0, 0.0, 50.0]]),
        np.array([[0.0, 8.0, 1.0]]),
    )
    a = 0.1 * 3.0
    predicted = np.array([90.0 - 80.0 * math.cos(a), 80.0 * math.sin(a), 53.0])
    here = predicted + np.array([3.0, -4.0, 12.0])
    assert protocol.status_drift(st, 5.0, here[None, :])[0] == pytest.approx(13.0)


@pytest.mark.parametrize("repeats", [1, 2])
def test_a_changes_status_is_repeated_one_control_period_apart(repeats: int) -> None:
    """A status sent on a change of state (omega steps at 12.3 s) goes out again at the next
    ``status_repeats`` control periods, carrying their state; the T21 timer runs from the
    change, and the steady statuses (on T22) are sent once."""
    timing = TimingSection(T0_s=T0, T21_s=1.0, T22_s=5.0)
    sent, st = run_leader(
        timing,
        ProtocolSection(status_repeats=repeats),
        lambda t: 10.0,
        lambda t: 0.2 if t >= 12.3 - 1e-9 else 0.0,
        30.0,
    )
    copies = [round(12.3 + T0 * k, 6) for k in range(1, repeats + 1)]
    assert sent == pytest.approx([0.0, 5.0, 10.0, 12.3, *copies, 13.3, 18.3, 23.3, 28.3])
    assert int(st.changes[0]) == 1  # the copies are not changes
    assert int(st.status_sent[0]) == len(sent)


def test_a_drifts_status_is_repeated_too() -> None:
    """The climb of test_a_climb_is_sent_once_it_drifts_past_the_limit: its drift status at
    11.4 s and one copy at 11.5 s, then T21 from the drift."""

    sent = fly_leader(ProtocolSection(status_drift_m=3.0, status_repeats=1), _climb, 25.0)
    assert sent == pytest.approx([0.0, 5.0, 10.0, 11.4, 11.5, 14.4, 19.4, 24.4])


def test_the_simulators_statuses_carry_what_the_drift_test_compared() -> None:
    """Through the whole loop (realistic sensing, channel backend, a three-layer swarm on
    waypoints in wind): after every control period no leader is further than
    ``status_drift_m`` from eq. (9) on its last status (it sent one if it was), every status
    a follower takes in carries its leader's position estimate and velocity at the send (the
    ones the test compares with), and the drift test adds statuses to Algorithm 2's."""
    from simfc import loop
    from simfc import scenario as scn
    from simfc.network.base import MsgKind

    over = [
        "swarm.shape=[3,4,3]",
        "trajectory.kind=waypoints",
        "trajectory.waypoints_m=[[0,0],[300,0],[300,300]]",
        "wind.mean_mps=4",
        "wind.gust_sigma_mps=1",
        "scenario.duration_s=30",
    ]

    def fly(extra: list[str]) -> int:
        s = scn.load("line", [*over, *extra])
        sim, carry = loop.init([s])
        limit = s.protocol.status_drift_m
        sent_at: dict[tuple[int, float], tuple[np.ndarray, np.ndarray]] = {}
        checked = 0
        while carry.k < sim.steps:
            t = carry.k * sim.T0
            sensed = loop.sense(sim, carry)
            inbox = sensed.inbox
            if inbox is not None:
                for m in np.flatnonzero(inbox.kind == int(MsgKind.STATUS)):
                    key = (int(inbox.hop_src[m]), round(float(inbox.t_sent[m]), 6))
                    if key[1] >= 0.0 and key in sent_at:
                        pos, vel = sent_at[key]
                        assert np.array_equal(inbox.pos[m], pos)
                        assert np.array_equal(inbox.vel[m], vel)
                        checked += 1
            before = carry.comms.proto.status_sent.copy()
            carry = loop.advance(sim, carry, sensed, loop.command(sim, sensed))
            p = carry.comms.proto
            lead = np.flatnonzero(np.isfinite(p.status_due))
            if limit > 0:
                drift = protocol.status_drift(p, t, sensed.own_est)[lead]
                assert np.all(drift <= limit + 1e-9)
            for i in lead[p.status_sent[lead] > before[lead]].tolist():
                sent_at[(i, round(t, 6))] = (p.ref_pos[i].copy(), p.ref_vel[i].copy())
        loop.close(carry)
        if limit > 0:
            assert checked > 100
        return int(carry.comms.proto.status_sent.sum())

    with_drift = fly(["protocol.status_repeats=0"])
    printed = fly(["protocol.status_repeats=0", "protocol.status_drift_m=0"])
    assert with_drift > printed


def test_a_change_pays_at_once_only_while_the_fix_is_better_than_the_wait() -> None:
    """Waiting for the T21 tick costs ``speed_threshold * T21`` (1 m/s x 3 s = 3 m) of the
    followers' extrapolation; a status at once carries the leader's fix, ``sqrt(2) sigma``
    jumpy: the default receiver and 1 m of noise send at once, 3 m and the paper's poor
    20 m / 10 m receiver wait (and a longer T21 lets noisier fixes pay)."""
    timing, proto = TimingSection(T0_s=T0, T21_s=3.0, T22_s=5.0), ProtocolSection()
    assert protocol.changes_pay(proto, timing, 0.5)
    assert protocol.changes_pay(proto, timing, 1.0)
    assert not protocol.changes_pay(proto, timing, 3.0)
    assert not protocol.changes_pay(proto, timing, 10.0)
    assert protocol.changes_pay(proto, TimingSection(T0_s=T0, T21_s=5.0, T22_s=5.0), 3.0)
    assert not protocol.changes_pay(ProtocolSection(changes_at_once=False), timing, 0.0)
    noisy = protocol.init(
        timing, proto, np.array([True]), np.array([10.0]), np.array([0.0]),
        np.random.default_rng(0), gnss_noise_m=10.0,
    )  # fmt: skip
    assert not noisy.at_once[0]

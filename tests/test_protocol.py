"""Algorithm 2 (Sec. IV-B): leader status periods T21/T22, follower T1 and beacon timers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simfc import protocol
from simfc.scenario import ProtocolSection, TimingSection

T0 = 0.1


def run_leader(
    timing: TimingSection, proto: ProtocolSection, speed_of, omega_of, duration: float
) -> tuple[list[float], protocol.ProtocolState]:
    """Drive one leader through ``duration`` seconds of control periods; return send times."""
    rng = np.random.default_rng(0)
    st = protocol.init(
        timing, proto, np.array([True]), np.array([speed_of(0.0)]), np.array([omega_of(0.0)]), rng
    )
    sent = []
    for k in range(round(duration / T0)):
        t = k * T0
        st, send = protocol.leader_step(
            timing, proto, st, t, np.array([speed_of(t)]), np.array([omega_of(t)])
        )
        if send[0]:
            sent.append(round(t, 6))
    return sent, st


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
        timing, ProtocolSection(), lambda t: 10.0, lambda t: 0.2 if t >= 12.3 - 1e-9 else 0.0, 40.0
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

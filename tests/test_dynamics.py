"""Vehicle dynamics and energy: speed and acceleration limits, the lag, altitude hold, eq. (10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simfc import dynamics
from simfc.scenario import VehicleSection

VEH = VehicleSection()
DT = 0.1

v3 = st.tuples(st.floats(-40, 40), st.floats(-40, 40), st.floats(-10, 10))


@given(
    vel=v3,
    cmd=v3,
    gust=st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
    z=st.floats(0, 200),
    v_max=st.floats(1.0, 30.0),
    dt=st.floats(0.01, 1.0),
)
def test_flown_speed_never_exceeds_v_max(vel, cmd, gust, z, v_max, dt) -> None:
    pos = np.array([[0.0, 0.0, z]])
    v0 = dynamics.clip_norm(np.array([vel]), v_max)  # a state the vehicle could be in
    _, new_vel = dynamics.step(
        VEH, v_max, pos, v0, np.array([cmd]), np.array([100.0]), np.array([gust]), dt
    )
    assert np.linalg.norm(new_vel[0]) <= v_max * (1 + 1e-12)


@given(vel=v3, cmd=v3, dt=st.floats(0.01, 1.0))
def test_acceleration_is_limited_without_gusts(vel, cmd, dt) -> None:
    v_max = 15.0
    v0 = dynamics.clip_norm(np.array([vel]), v_max)
    _, new_vel = dynamics.step(
        VEH,
        v_max,
        np.array([[0.0, 0.0, 100.0]]),
        v0,
        np.array([cmd]),
        np.array([100.0]),
        np.zeros((1, 2)),
        dt,
    )
    assert np.linalg.norm(new_vel[0] - v0[0]) <= VEH.a_max_mps2 * dt * (1 + 1e-9)


def test_first_order_lag_and_trapezoid_rule() -> None:
    # a small change (below the acceleration limit): v_new = v + (dt / tau)(v_cmd - v)
    pos = np.array([[1.0, 2.0, 100.0]])
    vel = np.array([[10.0, 0.0, 0.0]])
    cmd = np.array([[10.5, 0.5, 0.0]])
    new_pos, new_vel = dynamics.step(
        VEH, 15.0, pos, vel, cmd, np.array([100.0]), np.zeros((1, 2)), DT
    )
    k = DT / VEH.tau_s
    np.testing.assert_allclose(new_vel[0], [10.0 + 0.5 * k, 0.5 * k, 0.0], rtol=1e-12)
    np.testing.assert_allclose(new_pos[0], pos[0] + 0.5 * DT * (vel[0] + new_vel[0]))


def test_a_vertical_command_holds_the_uav_off_its_layer() -> None:
    """A vertical command v rides on the altitude hold: the UAV settles v / gain metres off
    its layer (the vertical resolution of the layer separation scheme), and returns."""
    pos = np.array([[0.0, 0.0, 100.0]])
    vel = np.zeros((1, 3))
    for _ in range(300):
        pos, vel = dynamics.step(
            VEH,
            15.0,
            pos,
            vel,
            np.array([[0.0, 0.0, -3.0]]),
            np.array([100.0]),
            np.zeros((1, 2)),
            DT,
        )
    assert pos[0, 2] == pytest.approx(100.0 - 3.0 / VEH.altitude_gain_per_s, abs=1e-6)
    for _ in range(300):
        pos, vel = dynamics.step(
            VEH, 15.0, pos, vel, np.zeros((1, 3)), np.array([100.0]), np.zeros((1, 2)), DT
        )
    assert pos[0, 2] == pytest.approx(100.0, abs=1e-6)


def test_the_vehicle_converges_to_a_steady_command() -> None:
    pos = np.array([[0.0, 0.0, 100.0]])
    vel = np.zeros((1, 3))
    cmd = np.array([[6.0, -8.0, 0.0]])
    for _ in range(200):  # 20 s, 40 time constants
        pos, vel = dynamics.step(VEH, 15.0, pos, vel, cmd, np.array([100.0]), np.zeros((1, 2)), DT)
    np.testing.assert_allclose(vel[0], [6.0, -8.0, 0.0], atol=1e-9)


def test_altitude_hold_climbs_to_the_layer_and_stays() -> None:
    pos = np.array([[0.0, 0.0, 80.0]])
    vel = np.zeros((1, 3))
    z_ref = np.array([100.0])
    _, v1 = dynamics.step(VEH, 15.0, pos, vel, np.zeros((1, 3)), z_ref, np.zeros((1, 2)), DT)
    assert v1[0, 2] > 0.0  # climbs toward the layer
    for _ in range(600):
        pos, vel = dynamics.step(VEH, 15.0, pos, vel, np.zeros((1, 3)), z_ref, np.zeros((1, 2)), DT)
    assert abs(pos[0, 2] - 100.0) < 1e-3


def test_a_gust_enters_the_ground_velocity_at_once() -> None:
    vel = np.array([[10.0, 0.0, 0.0]])
    _, new_vel = dynamics.step(
        VEH,
        15.0,
        np.array([[0.0, 0.0, 100.0]]),
        vel,
        vel.copy(),
        np.array([100.0]),
        np.array([[0.0, 1.5]]),
        DT,
    )
    np.testing.assert_allclose(new_vel[0], [10.0, 1.5, 0.0])


def test_clip_norm() -> None:
    v = np.array([[3.0, 4.0, 0.0], [0.3, 0.4, 0.0]])
    out = dynamics.clip_norm(v, 1.0)
    np.testing.assert_allclose(out, [[0.6, 0.8, 0.0], [0.3, 0.4, 0.0]])
    np.testing.assert_array_equal(v[0], [3.0, 4.0, 0.0])  # input untouched


def test_energy_is_eq_10() -> None:
    # E = (v_hat + v)(m g + f_d) d / (v eta) with d = v dt
    m, g, rho, area, cd_a, eta = 3.6, 9.80665, 1.225, 0.34, 0.1, 0.7
    v_hat = math.sqrt(m * g / (2 * rho * area))
    assert math.isclose(dynamics.induced_velocity(VEH), v_hat, rel_tol=1e-12)
    vel = np.array([[6.0, 8.0, 0.0], [0.0, 0.0, 0.0]])
    wind = np.array([[1.0, 2.0], [3.0, 0.0]])
    dt = 0.5
    got = dynamics.energy_step(VEH, vel, wind, dt)
    # UAV 0: ground speed 10, air speed |(5, 6)|
    f_d = 0.5 * rho * cd_a * (5.0**2 + 6.0**2)
    d = 10.0 * dt
    want0 = (v_hat + 10.0) * (m * g + f_d) * d / (10.0 * eta)
    assert math.isclose(float(got[0]), want0, rel_tol=1e-12)
    # UAV 1 hovers in a 3 m/s wind: the power of hover plus drag, over dt
    want1 = v_hat * (m * g + 0.5 * rho * cd_a * 9.0) * dt / eta
    assert math.isclose(float(got[1]), want1, rel_tol=1e-12)


def test_turn_rate_converges_to_a_steady_turn() -> None:
    omega_true = 0.25
    speed = 10.0
    heading = 0.3
    smoothing = 1.0
    omega = np.zeros(1)
    vel = np.array([[speed * math.cos(heading), speed * math.sin(heading), 0.0]])
    for k in range(150):  # 15 s, 15 smoothing times
        heading += omega_true * DT
        new = np.array([[speed * math.cos(heading), speed * math.sin(heading), 0.0]])
        before = omega.copy()
        omega = dynamics.turn_rate(vel, new, omega, DT, smoothing_s=smoothing)
        if k == 0:  # one EWMA step: (1 - w) omega + w raw, w = dt / smoothing
            w = DT / smoothing
            assert math.isclose(float(omega[0]), (1 - w) * before[0] + w * omega_true, rel_tol=1e-9)
        vel = new
    assert math.isclose(float(omega[0]), omega_true, rel_tol=1e-6)
    # turning right (clockwise) is a negative rate
    right = dynamics.turn_rate(
        np.array([[10.0, 0.0, 0.0]]), np.array([[10.0, -1.0, 0.0]]), np.zeros(1), DT, 0.1
    )
    assert math.isclose(float(right[0]), math.atan2(-1.0, 10.0) / DT, rel_tol=1e-12)
    # a UAV that barely moves reports no turn
    still = dynamics.turn_rate(
        np.array([[0.01, 0.0, 0.0]]), np.array([[0.0, 0.01, 0.0]]), np.zeros(1), DT
    )
    assert still[0] == 0.0

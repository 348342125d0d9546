"""The SIMFC controller against the paper's equations (Sec. III-B, eqs (4)-(9), Algorithm 1).

The reference potentials below are written from the paper's text, independently of
``simfc.controllers.simfc``; their gradients are taken by central differences, and eq. (8)'s
alpha by bisection, so a slip in the closed forms shows up as a mismatch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simfc import controllers
from simfc.controllers.base import FlockingParams, Observation
from simfc.controllers.simfc import (
    control,
    follow_gradient,
    predict_leader,
    speed_limit_alpha,
    threat_gradient,
)
from simfc.errors import InputError

R1, R2 = 2.0, 70.0
PARAMS = FlockingParams(r1=R1, r2=R2, k1=0.5, k2=0.5, v_max=15.0)
H = 1e-6  # central-difference step (m)


# ----------------------------------------------------------------- reference potentials


def phi_follow(q_i: np.ndarray, q_L: np.ndarray, r1: float, r2: float) -> float:
    """Eq. (4), written from the paper."""
    d = float(np.linalg.norm(q_i - q_L))
    if d < r1:
        return (r1 - d) ** 2
    if d > r2:
        return (d - r2) ** 2
    return 0.0


def phi_threat(q_i: np.ndarray, q_j: np.ndarray, r1: float) -> float:
    """Eq. (5) with the d_ij the text means (the paper prints d_iL), for j in T_i."""
    d = float(np.linalg.norm(q_i - q_j))
    return (r1 - d) ** 2 if d < r1 else 0.0


def numerical_gradient(f, q: np.ndarray) -> np.ndarray:
    g = np.zeros(3)
    for c in range(3):
        e = np.zeros(3)
        e[c] = H
        g[c] = (f(q + e) - f(q - e)) / (2.0 * H)
    return g


def bisect_alpha(v2: np.ndarray, vL: np.ndarray, v_max: float) -> float:
    """Eq. (8) by bisection: the largest alpha in [0, 1] with |alpha v2 + vL| <= v_max.

    The feasible alphas form an interval containing 0 (when |vL| <= v_max), so bisection on
    feasibility finds its upper end.
    """
    if np.linalg.norm(v2 + vL) <= v_max:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.linalg.norm(mid * v2 + vL) <= v_max:
            lo = mid
        else:
            hi = mid
    return lo


def observation(
    pos: np.ndarray,
    leader_pos: np.ndarray,
    leader_vel: np.ndarray,
    *,
    leader_omega: np.ndarray | None = None,
    leader_age: np.ndarray | None = None,
    has_leader: np.ndarray | None = None,
    pair_i: np.ndarray | None = None,
    pair_offset: np.ndarray | None = None,
    pair_threat: np.ndarray | None = None,
) -> Observation:
    n = len(pos)
    p = 0 if pair_i is None else len(pair_i)
    return Observation(
        pos=pos,
        vel=np.zeros((n, 3)),
        has_leader=np.ones(n, dtype=bool) if has_leader is None else has_leader,
        leader_pos=leader_pos,
        leader_vel=leader_vel,
        leader_omega=np.zeros(n) if leader_omega is None else leader_omega,
        leader_age=np.zeros(n) if leader_age is None else leader_age,
        pair_i=np.zeros(0, dtype=np.int64) if pair_i is None else pair_i,
        pair_offset=np.zeros((0, 3)) if pair_offset is None else pair_offset,
        pair_vel=np.zeros((p, 3)),
        pair_threat=np.zeros(0, dtype=bool) if pair_threat is None else pair_threat,
    )


def random_offsets(rng: np.random.Generator, distances: np.ndarray) -> np.ndarray:
    u = rng.standard_normal((len(distances), 3))
    return u / np.linalg.norm(u, axis=1)[:, None] * distances[:, None]


# ----------------------------------------------------------------- eq (4): follow potential


def test_follow_gradient_matches_numerical_gradient_of_eq4() -> None:
    rng = np.random.default_rng(1)
    # inside r1, in the annulus, beyond r2 (away from the kinks at r1 and r2)
    d = np.concatenate([rng.uniform(0.1, 1.9, 20), rng.uniform(2.1, 69.9, 20), [75.0, 120.0]])
    offset = random_offsets(rng, d)
    q_L = rng.uniform(-50, 50, 3)
    got = follow_gradient(offset, R1, R2)
    for k, off in enumerate(offset):
        want = numerical_gradient(lambda q: phi_follow(q, q_L, R1, R2), q_L + off)
        np.testing.assert_allclose(got[k], want, rtol=1e-6, atol=1e-6)
    # and the regions really differ: zero in the annulus, non-zero outside it
    norms = np.linalg.norm(got, axis=1)
    assert np.all(norms[20:40] == 0.0)
    assert np.all(norms[:20] > 0.0) and np.all(norms[40:] > 0.0)


def test_follow_gradient_points_along_the_offset_with_the_paper_magnitude() -> None:
    # beyond r2 the gradient points away from the leader (so -k1 grad pulls in), size 2(d-r2)
    g = follow_gradient(np.array([[80.0, 0.0, 0.0], [0.0, 1.5, 0.0]]), R1, R2)
    np.testing.assert_allclose(g[0], [2.0 * (80.0 - R2), 0.0, 0.0])
    # inside r1 it points toward the leader (so -k1 grad pushes out), size 2(r1-d)
    np.testing.assert_allclose(g[1], [0.0, -2.0 * (R1 - 1.5), 0.0])


def test_the_band_pull_is_the_gradient_of_a_quadratic_well_in_the_bands_outer_fifth() -> None:
    """``pull (min(d, r2) - r_p)^2`` added to eq. (4), its slope continued linearly beyond r2,
    differentiated numerically here: zero below r_p = r2 - 0.2 (r2 - r1), then the pull."""
    pull, r_p = 0.1, R2 - 0.2 * (R2 - R1)

    def phi(q: np.ndarray, q_L: np.ndarray) -> float:
        d = float(np.linalg.norm(q - q_L))
        well = pull * (min(d, R2) - r_p) ** 2 if d > r_p else 0.0
        beyond = 2.0 * pull * (R2 - r_p) * (d - R2) if d > R2 else 0.0
        return phi_follow(q, q_L, R1, R2) + well + beyond

    rng = np.random.default_rng(4)
    d = np.concatenate([rng.uniform(2.1, r_p - 0.1, 10), rng.uniform(r_p + 0.1, R2 - 0.1, 10)])
    d = np.concatenate([d, [75.0, 120.0]])
    offset = random_offsets(rng, d)
    q_L = rng.uniform(-50, 50, 3)
    got = follow_gradient(offset, R1, R2, pull)
    for k, off in enumerate(offset):
        want = numerical_gradient(lambda q: phi(q, q_L), q_L + off)
        np.testing.assert_allclose(got[k], want, rtol=1e-6, atol=1e-6)
    norms = np.linalg.norm(got, axis=1)
    assert np.all(norms[:10] == 0.0) and np.all(norms[10:] > 0.0)
    # at the band's edge the pull is 2 pull (r2 - r_p); without it, eq. (4) exactly
    edge = follow_gradient(np.array([[R2 - 1e-9, 0.0, 0.0]]), R1, R2, pull)
    np.testing.assert_allclose(edge[0, 0], 2.0 * pull * (R2 - r_p), rtol=1e-6)
    np.testing.assert_array_equal(
        follow_gradient(offset, R1, R2, 0.0), follow_gradient(offset, R1, R2)
    )


def test_follow_gradient_at_the_leaders_position_is_finite() -> None:
    g = follow_gradient(np.zeros((1, 3)), R1, R2)
    assert np.all(np.isfinite(g))


# ----------------------------------------------------------------- eq (5): threat potential


def test_threat_gradient_matches_numerical_gradient_of_eq5_with_d_ij() -> None:
    rng = np.random.default_rng(2)
    n = 4
    q = rng.uniform(-5, 5, (n, 3))
    # row 0 has two threats and one non-threat pair; row 2 one threat; rows 1, 3 none
    q_j = {
        0: [q[0] + random_offsets(rng, np.array([0.7]))[0], q[0] + np.array([0.0, 1.2, 0.3])],
        2: [q[2] + np.array([1.1, 0.0, 0.0])],
    }
    far = q[0] + np.array([5.0, 0.0, 0.0])  # listed, but not a threat
    pair_i, offsets, threat = [], [], []
    for i, js in q_j.items():
        for p in js:
            pair_i.append(i)
            offsets.append(q[i] - p)
            threat.append(True)
    pair_i.append(0)
    offsets.append(q[0] - far)
    threat.append(False)
    got = threat_gradient(n, np.array(pair_i), np.array(offsets), np.array(threat), R1)
    for i in range(n):
        js = q_j.get(i, [])
        want = numerical_gradient(lambda x, js=js: sum(phi_threat(x, p, R1) for p in js), q[i])
        np.testing.assert_allclose(got[i], want, rtol=1e-6, atol=1e-7)
    assert np.all(got[[1, 3]] == 0.0)
    assert np.linalg.norm(got[0]) > 0.1


def test_threat_gradient_uses_d_ij_not_the_leader_distance() -> None:
    # eq (5) as printed, (r1 - d_iL)^2, would not depend on the neighbour at all; the text's
    # d_ij does: moving the neighbour changes the gradient, and its size is 2 (r1 - d_ij)
    for d_ij in (0.5, 1.0, 1.5):
        g = threat_gradient(1, np.array([0]), np.array([[d_ij, 0.0, 0.0]]), np.array([True]), R1)
        np.testing.assert_allclose(g[0], [-2.0 * (R1 - d_ij), 0.0, 0.0])


def test_threat_gradient_with_no_pairs_is_zero() -> None:
    g = threat_gradient(3, np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0, bool), R1)
    assert g.shape == (3, 3) and np.all(g == 0.0)


# ----------------------------------------------------------------- eq (8): speed limit


vec = st.lists(st.floats(-40, 40, allow_nan=False), min_size=3, max_size=3)


@given(v2=vec, vL=vec, v_max=st.floats(0.5, 30.0))
def test_alpha_is_maximal_and_within_the_limit(
    v2: list[float], vL: list[float], v_max: float
) -> None:
    a2, b = np.array([v2]), np.array([vL])
    alpha, vL_used = speed_limit_alpha(a2, b, v_max)
    al = float(alpha[0])
    assert 0.0 <= al <= 1.0
    speed_L = float(np.linalg.norm(b))
    if speed_L > v_max:
        # |v_L| alone is over the limit: alpha = 0 and v_L clipped to v_max, same direction
        assert al == 0.0
        assert math.isclose(float(np.linalg.norm(vL_used)), v_max, rel_tol=1e-12)
        np.testing.assert_allclose(vL_used[0] * speed_L / v_max, b[0], rtol=1e-9, atol=1e-9)
        return
    np.testing.assert_array_equal(vL_used, b)
    # within the limit ...
    assert np.linalg.norm(al * a2[0] + b[0]) <= v_max * (1 + 1e-9)
    # ... and maximal: a little more alpha would break it (unless alpha is already 1)
    if al < 1.0:
        eps = 1e-6 * max(1.0, v_max / max(np.linalg.norm(a2[0]), 1e-12))
        assert np.linalg.norm((al + eps) * a2[0] + b[0]) > v_max
    # and it agrees with an independent bisection of eq. (8)
    assert math.isclose(al, bisect_alpha(a2[0], b[0], v_max), abs_tol=1e-7)


def test_alpha_is_one_when_the_sum_is_within_the_limit() -> None:
    alpha, _ = speed_limit_alpha(np.array([[1.0, 0, 0]]), np.array([[10.0, 0, 0]]), 15.0)
    assert alpha[0] == 1.0


def test_alpha_zero_and_v_L_clipped_when_the_leader_is_too_fast() -> None:
    alpha, vL = speed_limit_alpha(np.array([[1.0, 2.0, 0]]), np.array([[30.0, 40.0, 0]]), 10.0)
    assert alpha[0] == 0.0
    np.testing.assert_allclose(vL[0], [6.0, 8.0, 0.0])


def test_alpha_hand_case() -> None:
    # v_L = (10, 0), v'' = (10, 0), v_max 15: alpha = 0.5 exactly
    alpha, _ = speed_limit_alpha(np.array([[10.0, 0, 0]]), np.array([[10.0, 0, 0]]), 15.0)
    assert math.isclose(float(alpha[0]), 0.5, rel_tol=1e-12)
    # perpendicular: |(10, 20a)| = 15 -> a = sqrt(125) / 20
    alpha, _ = speed_limit_alpha(np.array([[0.0, 20.0, 0]]), np.array([[10.0, 0, 0]]), 15.0)
    assert math.isclose(float(alpha[0]), math.sqrt(125.0) / 20.0, rel_tol=1e-12)
    # against v_L: |10 - 30a| <= 15 for a up to 5/6
    alpha, _ = speed_limit_alpha(np.array([[-30.0, 0, 0]]), np.array([[10.0, 0, 0]]), 15.0)
    assert math.isclose(float(alpha[0]), 5.0 / 6.0, rel_tol=1e-12)


# ----------------------------------------------------------------- Algorithm 1 as a whole


finite = st.floats(-200, 200, allow_nan=False)
point = st.tuples(finite, finite, st.floats(-20, 20))
velocity = st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(-3, 3))


@given(
    q_i=point,
    q_L=point,
    v_L=velocity,
    threats=st.lists(st.tuples(st.floats(-1.9, 1.9), st.floats(-1.9, 1.9)), max_size=5),
    omega=st.floats(-0.5, 0.5),
    age=st.floats(0.0, 10.0),
    v_max=st.floats(1.0, 25.0),
)
def test_commanded_speed_never_exceeds_v_max(
    q_i: tuple[float, float, float],
    q_L: tuple[float, float, float],
    v_L: tuple[float, float, float],
    threats: list[tuple[float, float]],
    omega: float,
    age: float,
    v_max: float,
) -> None:
    params = FlockingParams(r1=R1, r2=R2, k1=2.0, k2=3.0, v_max=v_max)
    obs = observation(
        np.array([q_i]),
        np.array([q_L]),
        np.array([v_L]),
        leader_omega=np.array([omega]),
        leader_age=np.array([age]),
        pair_i=np.zeros(len(threats), dtype=np.int64),
        pair_offset=np.array([[x, y, 0.0] for x, y in threats]).reshape(-1, 3),
        pair_threat=np.ones(len(threats), dtype=bool),
    )
    out = control(obs, params)
    assert out.shape == (1, 3)
    assert out[0, 2] == 0.0  # the command is horizontal
    assert np.linalg.norm(out[0]) <= v_max * (1 + 1e-9)


def test_control_matches_eqs_6_to_8_computed_independently() -> None:
    rng = np.random.default_rng(3)
    n = 30
    q_L = rng.uniform(-100, 100, (n, 3))
    dist = np.concatenate(
        [rng.uniform(0.2, 1.8, 10), rng.uniform(3, 60, 10), rng.uniform(75, 150, 10)]
    )
    q = q_L + random_offsets(rng, dist)
    v_L = np.column_stack([rng.uniform(-14, 14, (n, 2)), rng.uniform(-1, 1, n)])
    # every third row has a threat neighbour at d_ij < r1
    rows = np.arange(0, n, 3)
    nb = q[rows] + random_offsets(rng, rng.uniform(0.3, 1.9, len(rows)))
    params = FlockingParams(r1=R1, r2=R2, k1=0.7, k2=1.3, v_max=15.0)
    obs = observation(
        q,
        q_L,
        v_L,
        pair_i=rows.astype(np.int64),
        pair_offset=q[rows] - nb,
        pair_threat=np.ones(len(rows), dtype=bool),
    )
    got = control(obs, params)
    clipped = 0
    for i in range(n):
        grad_f = numerical_gradient(lambda x, i=i: phi_follow(x, q_L[i], R1, R2), q[i])
        grad_t = np.zeros(3)
        for r, p in zip(rows, nb, strict=True):
            if r == i:
                grad_t += numerical_gradient(lambda x, p=p: phi_threat(x, p, R1), q[i])
        v2 = -params.k1 * grad_f - params.k2 * grad_t  # eq (6)
        v2[2] = 0.0
        vl = np.array([v_L[i, 0], v_L[i, 1], 0.0])
        if np.linalg.norm(vl) > params.v_max:  # the leader alone is too fast: v_L clipped
            alpha, vl = 0.0, vl * params.v_max / np.linalg.norm(vl)
            clipped += 1
        else:
            alpha = bisect_alpha(v2, vl, params.v_max)  # eq (8)
        want = alpha * v2 + vl  # eq (7)
        np.testing.assert_allclose(got[i], want, rtol=1e-5, atol=1e-5)
    assert 0 < clipped < n  # both branches of eq (8) were exercised


def test_follower_in_the_annulus_without_threats_gets_exactly_v_L_horizontal() -> None:
    rng = np.random.default_rng(4)
    n = 50
    q_L = rng.uniform(-100, 100, (n, 3))
    q = q_L + random_offsets(rng, rng.uniform(R1, R2, n))
    v_L = np.column_stack([rng.uniform(-10, 10, (n, 2)), rng.uniform(-2, 2, n)])
    out = control(observation(q, q_L, v_L), PARAMS)
    np.testing.assert_array_equal(out[:, :2], v_L[:, :2])
    assert np.all(out[:, 2] == 0.0)


def test_rows_without_leader_knowledge_hold() -> None:
    q = np.array([[100.0, 0, 0], [100.0, 0, 0]])
    obs = observation(q, np.zeros((2, 3)), np.full((2, 3), 5.0), has_leader=np.array([False, True]))
    out = control(obs, PARAMS)
    assert np.all(out[0] == 0.0)
    assert np.linalg.norm(out[1]) > 0.0


def test_out_of_range_follower_is_pulled_toward_its_leader() -> None:
    q_L = np.zeros((1, 3))
    q = np.array([[100.0, 0.0, 0.0]])
    out = control(observation(q, q_L, np.zeros((1, 3))), PARAMS)
    # v'' = -k1 * 2 (d - r2) toward the leader, within v_max
    assert out[0, 0] < 0.0 and out[0, 1] == 0.0
    assert math.isclose(out[0, 0], -min(PARAMS.k1 * 2 * (100 - R2), PARAMS.v_max), rel_tol=1e-12)


# ----------------------------------------------------------------- eq (9): prediction


def integrate(p0, v0, omega, tau, steps=4000):
    """RK4 of x' = s cos(theta), y' = s sin(theta), theta' = omega, z' = vz."""
    s = math.hypot(v0[0], v0[1])
    state = np.array([p0[0], p0[1], p0[2], math.atan2(v0[1], v0[0])])

    def f(y):
        return np.array([s * math.cos(y[3]), s * math.sin(y[3]), v0[2], omega])

    h = tau / steps
    for _ in range(steps):
        k1 = f(state)
        k2 = f(state + 0.5 * h * k1)
        k3 = f(state + 0.5 * h * k2)
        k4 = f(state + h * k3)
        state = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    th = state[3]
    return state[:3], np.array([s * math.cos(th), s * math.sin(th), v0[2]])


@pytest.mark.parametrize(
    ("v0", "omega", "tau"),
    [
        ((10.0, 0.0, 0.0), 0.0, 5.0),
        ((10.0, 0.0, 0.0), 2 * math.pi * 10 / 3000, 5.0),  # the paper's round trajectory
        ((3.0, -4.0, 0.5), -0.3, 7.0),
        ((0.0, 12.0, 0.0), 1.0, 3.0),
        ((-7.0, 2.0, -0.2), 1e-12, 4.0),  # barely turning: the straight-line branch
    ],
)
def test_predict_leader_matches_numerical_integration_of_eq9(v0, omega, tau) -> None:
    p0 = np.array([12.0, -3.0, 100.0])
    obs = observation(
        np.zeros((1, 3)),
        p0[None, :],
        np.array([v0]),
        leader_omega=np.array([omega]),
        leader_age=np.array([tau]),
    )
    q, v = predict_leader(obs)
    q_ref, v_ref = integrate(p0, v0, omega, tau)
    np.testing.assert_allclose(q[0], q_ref, atol=1e-8)
    np.testing.assert_allclose(v[0], v_ref, atol=1e-9)
    # eq (9): v_L = |v_L0| (cos(theta0 + omega t), sin(theta0 + omega t))
    s, th = math.hypot(v0[0], v0[1]), math.atan2(v0[1], v0[0])
    np.testing.assert_allclose(
        v[0, :2], [s * math.cos(th + omega * tau), s * math.sin(th + omega * tau)], atol=1e-12
    )


def test_predict_leader_with_fresh_knowledge_is_the_known_state() -> None:
    p0 = np.array([[1.0, 2.0, 3.0]])
    v0 = np.array([[4.0, 5.0, 6.0]])
    q, v = predict_leader(observation(np.zeros((1, 3)), p0, v0, leader_omega=np.array([0.5])))
    np.testing.assert_array_equal(q, p0)
    np.testing.assert_array_equal(v, v0)


def test_trajectory_arc_matches_numerical_integration() -> None:
    from simfc.trajectory import arc

    rng = np.random.default_rng(5)
    for _ in range(5):
        p0 = rng.uniform(-10, 10, 2)
        s, h, w, tau = (
            rng.uniform(1, 15),
            rng.uniform(-3, 3),
            rng.uniform(-1, 1),
            rng.uniform(0, 10),
        )
        pos, vel = arc(p0[None, :], np.array([s]), np.array([h]), np.array([w]), np.array([tau]))
        q_ref, v_ref = integrate(
            [p0[0], p0[1], 0.0], [s * math.cos(h), s * math.sin(h), 0.0], w, tau
        )
        np.testing.assert_allclose(pos[0], q_ref[:2], atol=1e-8)
        np.testing.assert_allclose(vel[0], v_ref[:2], atol=1e-9)


def test_control_predicts_the_leader_across_the_age_of_its_state() -> None:
    # the leader was at the origin flying east and turning at omega, 4 s ago; a follower placed
    # where eq. (9) says the leader is now (plus 20 m) gets exactly the predicted v_L
    omega, age, s = 0.2, 4.0, 10.0
    v0 = np.array([[s, 0.0, 0.0]])
    phi = omega * age
    q_now = np.array([s * math.sin(phi) / omega, s * (1 - math.cos(phi)) / omega, 0.0])
    q = (q_now + np.array([0.0, 0.0, 20.0]))[None, :]
    obs = observation(
        q, np.zeros((1, 3)), v0, leader_omega=np.array([omega]), leader_age=np.array([age])
    )
    out = control(obs, PARAMS)
    np.testing.assert_allclose(out[0], [s * math.cos(phi), s * math.sin(phi), 0.0], atol=1e-12)


# ----------------------------------------------------------------- the registry


def test_registry_knows_simfc_and_refuses_unknown_names() -> None:
    assert "simfc" in controllers.names()
    assert controllers.get("simfc") is control
    with pytest.raises(InputError) as exc:
        controllers.get("no-such-controller")
    assert exc.value.field == "flocking.controller"
    assert "simfc" in str(exc.value)

"""The layer scheme's separation laws (``docs/model.md``, "Separation"), each against an
independent computation or an invariant: closing-speed cancellation, the vertical resolution's
sides, the range fusion that keeps barometric altitudes, the threat hold, the tightened band
of eq. (4) and one's leader as a neighbour."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simfc import scenario as sc
from simfc import sensing
from simfc.controllers.base import FlockingParams, Observation
from simfc.controllers.simfc import (
    clear_of_threats,
    closing_cancel,
    control,
    follow_gradient,
    vertical_resolution,
)
from simfc.formation import Envelope
from simfc.network.propagation import BAND_5G, rss_dbm
from simfc.scenario import GnssSection, RssSection, SensingSection

INT = np.int64


# ----------------------------------------------------------------- closing-speed cancellation


def test_a_head_on_pair_cancels_its_closing_speed_half_each() -> None:
    # i at x = 0 flying +3 m/s, j at x = 5 flying -1 m/s: closing at 4 m/s along x
    off = np.array([[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]])  # q_i - q_j, seen from each side
    rel = np.array([[4.0, 0.0, 0.0], [-4.0, 0.0, 0.0]])  # v_i - v_j
    out = closing_cancel(2, np.array([0, 1], dtype=INT), off, rel, np.array([True, True]))
    np.testing.assert_allclose(out, [[-2.0, 0, 0], [2.0, 0, 0]])
    # flown together, the pair no longer closes: (v_i + out_i) - (v_j + out_j) along x is 0
    assert (3.0 + out[0, 0]) - (-1.0 + out[1, 0]) == pytest.approx(0.0)


@given(st.floats(-10, 10), st.floats(-10, 10), st.floats(-8, 8), st.floats(-8, 8), st.booleans())
def test_closing_cancel_only_removes_the_closing_part(ox, oy, vx, vy, whole) -> None:  # type: ignore[no-untyped-def]
    off = np.array([[ox, oy, 0.7]])
    if np.hypot(ox, oy) < 1e-3:
        return
    rel = np.array([[vx, vy, 0.3]])
    out = closing_cancel(1, np.array([0], dtype=INT), off, rel, np.array([True]), np.array([whole]))
    u = off[0, :2] / np.linalg.norm(off[0, :2])
    closing = max(0.0, -float(rel[0, :2] @ u))
    share = 1.0 if whole else 0.5
    np.testing.assert_allclose(out[0, :2], share * closing * u, atol=1e-12)
    assert out[0, 2] == 0.0  # horizontal only
    # never more than needed: the new closing speed is the old one times (1 - share)
    new_closing = max(0.0, -float((rel[0, :2] + out[0, :2]) @ u))
    assert new_closing == pytest.approx((1.0 - share) * closing, abs=1e-9)


def test_parting_or_unthreatened_pairs_get_nothing() -> None:
    off = np.array([[-5.0, 0.0, 0.0], [-5.0, 0.0, 0.0]])
    rel = np.array([[-4.0, 0.0, 0.0], [4.0, 0.0, 0.0]])  # the first parts, the second closes
    out = closing_cancel(2, np.array([0, 1], dtype=INT), off, rel, np.array([True, False]))
    np.testing.assert_array_equal(out, 0.0)


# ----------------------------------------------------------------- vertical resolution


def _vr(dz, rank, dist, i=None, dz_max=3.0):  # type: ignore[no-untyped-def]
    dz, rank, dist = np.asarray(dz, float), np.asarray(rank, INT), np.asarray(dist, float)
    pi = np.zeros(len(dz), dtype=INT) if i is None else np.asarray(i, INT)
    return vertical_resolution(
        int(pi.max()) + 1, pi, dz, rank, np.ones(len(dz), bool), dz_max, dist
    )


def test_a_level_pair_takes_opposite_sides_by_rank() -> None:
    out = _vr([0.0, 0.0], [1, -1], [4.0, 4.0], i=[0, 1])
    np.testing.assert_array_equal(out, [3.0, -3.0])


def test_a_pair_apart_in_altitude_keeps_its_sides_whatever_the_rank() -> None:
    # i is 1 m below j: i goes down although its rank says up
    assert _vr([-1.0], [1], [3.0])[0] == -3.0


def test_never_toward_a_threat_above_or_below() -> None:
    # a near level threat votes up, but a farther threat is already above: go down
    assert _vr([0.0, -2.0], [1, 1], [3.0, 8.0])[0] == -3.0
    # threats above and below: stay on the layer
    assert _vr([0.0, -2.0, 2.0], [1, 1, 1], [3.0, 8.0, 8.0])[0] == 0.0


def test_hemmed_in_it_holds_its_altitude_where_it_may() -> None:
    """Threats above and below: with its offset from its layer known (layer_dz, where the
    fixes tell bearings) a UAV holds that altitude (the altitude-hold gain times the offset,
    within the room); not hemmed in, or without layer_dz, the rule is as before."""
    pi = np.zeros(3, dtype=INT)
    dz, rank, dist = np.array([0.0, -2.0, 2.0]), np.ones(3, INT), np.array([3.0, 8.0, 8.0])
    th = np.ones(3, bool)
    held = vertical_resolution(1, pi, dz, rank, th, 3.0, dist, np.array([2.5]), 1.0)
    assert held[0] == 2.5  # 2.5 m above its layer: stays there
    assert vertical_resolution(1, pi, dz, rank, th, 3.0, dist, np.array([2.5]), 2.0)[0] == 3.0
    assert vertical_resolution(1, pi, dz, rank, th, 3.0, dist, np.array([-1.0]), 1.0)[0] == -1.0
    assert vertical_resolution(1, pi, dz, rank, th, 3.0, dist)[0] == 0.0  # back to its layer
    # a threat above only: the other side, whatever layer_dz says
    one = vertical_resolution(1, pi[:2], dz[:2], rank[:2], th[:2], 3.0, dist[:2], np.array([2.5]))
    assert one[0] == -3.0


def test_the_hemmed_hold_is_on_where_the_fixes_tell_a_threats_bearing() -> None:
    from simfc.separation import hold_when_hemmed

    fl = sc.FlockingSection()
    assert hold_when_hemmed(SensingSection(), fl)  # a consumer receiver: 2 sigma 4.5 m < r_t
    poor = SensingSection(gnss=GnssSection(bias_sigma_m=20.0, noise_sigma_m=10.0))
    assert not hold_when_hemmed(poor, fl)
    assert hold_when_hemmed(SensingSection(mode="ideal", gnss=poor.gnss), fl)


def test_the_nearest_threat_outweighs_farther_ones() -> None:
    # two far level threats say down, one near level threat says up: up
    assert _vr([0.0, 0.0, 0.0], [1, -1, -1], [2.0, 9.0, 9.0])[0] == 3.0


# ----------------------------------------------------------------- the threat radius


def test_the_threat_radius_covers_two_and_a_half_sigmas_of_a_pairs_fixes() -> None:
    from simfc.separation import threat_radius

    fl = sc.FlockingSection()  # r1 = 2 m
    gnss = GnssSection()
    sigma = np.sqrt(2.0 * (gnss.bias_sigma_m**2 + gnss.noise_sigma_m**2))  # one axis, two fixes
    assert threat_radius(fl, SensingSection()) == pytest.approx(2.0 + 2.5 * sigma)
    assert threat_radius(fl, SensingSection()) == pytest.approx(7.590, abs=1e-3)
    # exact fixes, or none (no sensing given): the scheme's own r1 + max(r1, 4 m)
    assert threat_radius(fl, SensingSection(mode="ideal")) == 6.0
    assert threat_radius(fl) == 6.0
    # fixes too poor to tell a bearing: RSS ranges and the worst direction instead, not a
    # radius of tens of metres
    poor = SensingSection(gnss=GnssSection(bias_sigma_m=20.0, noise_sigma_m=10.0))
    assert threat_radius(fl, poor) == 6.0
    # a wide r1 already covers the fixes; a given radius and the paper's scheme are kept
    assert threat_radius(sc.FlockingSection(r1_m=10.0, r2_m=100.0), SensingSection()) == 20.0
    assert threat_radius(sc.FlockingSection(threat_radius_m=3.0), SensingSection()) == 3.0
    assert threat_radius(sc.FlockingSection(threat_scope="siblings"), SensingSection()) == 2.0
    # the controller and the simulator use it
    assert FlockingParams.from_section(fl, SensingSection()).threat == pytest.approx(7.590, 1e-3)
    from simfc.world import build_world

    assert build_world(sc.load("line", [])).params.threat == pytest.approx(2.0 + 2.5 * sigma)
    assert build_world(sc.load("line", ["sensing.mode=ideal"])).params.threat == 6.0


@pytest.mark.parametrize(
    ("bias", "noise", "r2", "expect", "trusted"),
    [
        (1.5, 0.5, 70.0, 2.0 + 2.5 * np.sqrt(2 * 2.5), True),  # the default receivers
        # fixes that cannot tell a bearing at the scheme's 6 m: widened to r1 + 2.5 sigma,
        # where they do tell it
        (3.0, 1.0, 70.0, 2.0 + 2.5 * np.sqrt(20.0), True),
        (5.0, 2.0, 70.0, 2.0 + 2.5 * np.sqrt(58.0), True),
        # r1 + 2.5 sigma beyond r2 / 3: the cap, still beyond 2 sigma
        (7.0, 3.0, 70.0, 70.0 / 3.0, True),
        # r2 = 30 m caps it at 10 m, still beyond 2 sigma (8.9 m)
        (3.0, 1.0, 30.0, 10.0, True),
        # 2 sigma beyond the cap: blind, the scheme's radius
        (10.0, 5.0, 70.0, 6.0, False),
        (5.0, 2.0, 30.0, 6.0, False),
        (20.0, 10.0, 70.0, 6.0, False),
    ],
)
def test_the_threat_radius_is_widened_while_the_fixes_tell_bearings_there(
    bias: float, noise: float, r2: float, expect: float, trusted: bool
) -> None:
    """Independent of ``threat_radius``: sigma = sqrt(2 (bias^2 + noise^2)); the radius is
    r1 + max(r1, 4 m, 2.5 sigma), at most max(6 m, r2 / 3) where 2 sigma >= 6 m, and the
    scheme's 6 m where 2 sigma is not below what that leaves (no cliff at 2 sigma = 6 m)."""
    from simfc.separation import bearings_trusted, threat_radius

    fl = sc.FlockingSection(r2_m=r2)
    sensing = SensingSection(gnss=GnssSection(bias_sigma_m=bias, noise_sigma_m=noise))
    sigma = np.sqrt(2.0 * (bias**2 + noise**2))
    assert threat_radius(fl, sensing) == pytest.approx(expect)
    assert bearings_trusted(sensing, fl) is trusted
    assert bool(2.0 * sigma < threat_radius(fl, sensing)) is trusted
    # ideal sensing is never widened
    assert threat_radius(fl, SensingSection(mode="ideal", gnss=sensing.gnss)) == 6.0


# ----------------------------------------------------------------- chasing clear of threats


@settings(max_examples=300)
@given(
    st.lists(
        st.tuples(st.integers(0, 2), st.floats(-20, 20), st.floats(-20, 20), st.booleans()),
        max_size=8,
    ),
    st.lists(st.floats(-10, 10), min_size=6, max_size=6),
)
def test_clear_of_threats_never_closes_on_a_threat(pairs, v) -> None:  # type: ignore[no-untyped-def]
    vel = np.array(v).reshape(3, 2)
    vel = np.column_stack([vel, np.zeros(3)])
    pi = np.array([p[0] for p in pairs], dtype=INT)
    off = np.array([[p[1], p[2], 0.5] for p in pairs]).reshape(-1, 3)
    th = np.array([p[3] for p in pairs], dtype=bool)
    out = clear_of_threats(vel, pi, off, th)
    for k in range(len(pairs)):
        toward = -off[k, :2]
        if th[k] and np.hypot(*toward) > 1e-6:
            # never toward a threat (the offset is q_i - q_j)
            assert out[pi[k], :2] @ toward <= 1e-6 * np.hypot(*toward)
    for r in range(3):
        assert np.linalg.norm(out[r]) <= np.linalg.norm(vel[r]) + 1e-9  # it only takes away
        mine = th & (pi == r)
        if not np.any(mine) or all(vel[r, :2] @ -off[k, :2] <= 0 for k in np.flatnonzero(mine)):
            np.testing.assert_array_equal(out[r], vel[r])  # nothing to take out


def _far_follower(threat_offset: list[list[float]]) -> Observation:
    """A follower 90 m from its leader (beyond the band), threats at ``q_i - q_j``."""
    k = len(threat_offset)
    return Observation(
        pos=np.array([[0.0, 0.0, 90.0]]),
        vel=np.zeros((1, 3)),
        has_leader=np.array([True]),
        leader_pos=np.array([[90.0, 0.0, 90.0]]),
        leader_vel=np.zeros((1, 3)),
        leader_omega=np.zeros(1),
        leader_age=np.zeros(1),
        pair_i=np.zeros(k, dtype=INT),
        pair_offset=np.array(threat_offset, dtype=float).reshape(k, 3),
        pair_vel=np.zeros((k, 3)),
        pair_threat=np.ones(k, dtype=bool),
    )


def test_a_threatened_follower_beyond_its_band_chases_only_clear_of_its_threats() -> None:
    params = FlockingParams.from_section(sc.FlockingSection(), SensingSection())
    assert params.chase_clear and params.priority
    # a threat 7 m away, off to the leader's side at 45 degrees: the follow term toward +x
    # keeps its part along the threat's normal; eq. (5) pushes away from the threat
    obs = _far_follower([[-5.0, -5.0, 0.0]])
    out = control(obs, params)
    u = np.array([1.0, 1.0]) / np.sqrt(2.0)  # toward the threat
    rep = -params.k2 * 2.0 * (params.threat - np.sqrt(50.0))  # eq. (5)'s share along u
    assert out[0, :2] @ u == pytest.approx(rep)  # the repulsion alone along the threat's axis
    assert out[0, :2] @ np.array([1.0, -1.0]) > 0.0  # and it moves on toward its leader
    # the same follower without the rule (the paper's order of priorities): no follow term
    old = control(obs, replace(params, chase_clear=False))
    assert old[0, :2] @ np.array([1.0, -1.0]) == pytest.approx(0.0, abs=1e-12)
    # a threat straight ahead between it and its leader: nothing of the chase is left
    ahead = control(_far_follower([[-5.0, 0.0, 0.0]]), params)
    assert ahead[0, 0] < 0.0 and ahead[0, 1] == pytest.approx(0.0, abs=1e-12)


def test_a_threat_beyond_the_chase_radius_does_not_stop_the_chase() -> None:
    """3 m / 1 m fixes: the threat radius is widened to 13.2 m for them to tell bearings at
    all, and only the threats within the scheme's 6 m (``chase_radius``) stop a follower
    beyond its band from chasing its leader. A neighbour 10 m ahead of it, between it and its
    leader: repelled, but the chase goes on; with every threat blocking the chase (the
    default receivers' rule, ``chase_radius`` 0) the follower only backs away; a neighbour
    5 m ahead stops the chase either way."""
    sensing = SensingSection(gnss=GnssSection(bias_sigma_m=3.0, noise_sigma_m=1.0))
    params = FlockingParams.from_section(sc.FlockingSection(), sensing)
    assert params.chase_radius == 6.0 and params.threat == pytest.approx(13.18, abs=0.01)
    assert FlockingParams.from_section(sc.FlockingSection(), SensingSection()).chase_radius == 0
    obs = _far_follower([[-10.0, -1.0, 0.0]])
    new = control(obs, params)
    old = control(obs, replace(params, chase_radius=0.0))
    assert old[0, 0] < 0.0  # the chase cleared: the repulsion backs it away
    assert new[0, 0] > 0.0  # it moves on toward its leader
    assert np.hypot(*new[0, :2]) <= params.v_max + 1e-9
    assert new[0, 1] < 0.0 and old[0, 1] < 0.0  # the repulsion acts either way (along -y)
    near = control(replace(obs, pair_offset=np.array([[-5.0, 0.0, 0.0]])), params)
    assert near[0, 0] < 0.0


def _poor() -> SensingSection:
    return SensingSection(gnss=GnssSection(bias_sigma_m=20.0, noise_sigma_m=10.0))


def test_the_chase_is_on_where_the_fixes_tell_bearings() -> None:
    fl = sc.FlockingSection()
    assert FlockingParams.from_section(fl, SensingSection()).chase_clear
    assert FlockingParams.from_section(fl, SensingSection(mode="ideal")).chase_clear
    assert not FlockingParams.from_section(fl, _poor()).chase_clear
    assert not FlockingParams.from_section(
        sc.FlockingSection(threat_scope="siblings"), SensingSection()
    ).chase_clear


# ----------------------------------------------------------------- range fusion


@settings(max_examples=200)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-20, 20), st.floats(0.1, 80))
def test_at_range_keeps_the_altitude_difference(x, y, z, d) -> None:  # type: ignore[no-untyped-def]
    off = np.array([[x, y, z]])
    out = sensing.at_range(off, np.array([d]))
    assert out[0, 2] == z  # barometric: kept exactly
    h = np.hypot(x, y)
    if d >= abs(z) and h > 1e-6:
        assert np.linalg.norm(out[0]) == pytest.approx(d, rel=1e-9)
        # the horizontal direction is the GNSS one
        cross = out[0, 0] * off[0, 1] - out[0, 1] * off[0, 0]
        assert abs(cross) <= 1e-6 * d * h
        assert out[0, :2] @ off[0, :2] >= 0
    elif d < abs(z):
        np.testing.assert_array_equal(out[0, :2], 0.0)


# ----------------------------------------------------------------- threat hold


def test_a_threat_is_held_for_threat_hold_s_then_released() -> None:
    """A pair seen inside the threat radius once stays a threat for ``hold_s`` although the
    next range puts it outside, then is released."""
    s = SensingSection(rss=RssSection(shadowing_sigma_db=0.0), rss_fusion_m=70.0)
    n = 2
    pos = np.array([[0.0, 0, 90], [12.0, 0, 90]])  # the fixes: 12 m; the RSS range varies
    band = np.full(1, BAND_5G)

    def observe(kn, t, d, hold):  # type: ignore[no-untyped-def]
        kn = sensing.update_neighbors(
            kn, np.array([0]), np.array([1]), pos[1:], np.zeros((1, 3)), np.array([t]), band
        )
        kn = sensing.update_rss(
            kn,
            np.array([0]),
            np.array([1]),
            rss_dbm(np.array([d]), s.rss.A_5g_dbm, s.rss.q),
            np.array([t]),
            band,
            1.0,
        )
        mask = np.ones(len(kn.key), dtype=bool)
        obs, j, _ = sensing.realistic_observation(
            kn,
            s,
            6.0,
            70.0,
            t,
            pos,
            np.zeros((n, 3)),
            np.array([False, True]),
            mask,
            10.0,
            range_threat=True,
        )
        kn, obs = sensing.hold_threats(kn, obs, j, t, hold)
        return kn, bool(obs.pair_threat[0])

    kn = sensing.Knowledge.empty(n)
    kn, thr = observe(kn, 0.0, 4.0, 2.0)
    assert thr  # 4 m < 6 m
    kn, thr = observe(kn, 1.0, 12.0, 2.0)
    assert thr  # held
    kn, thr = observe(kn, 1.5, 4.0, 2.0)
    assert thr  # a threat again: the hold starts over
    kn, thr = observe(kn, 3.4, 12.0, 2.0)
    assert thr  # held (1.9 s after)
    kn, thr = observe(kn, 3.6, 12.0, 2.0)
    assert not thr  # released 2 s after it last was one
    # without a hold the far range is no threat at once
    kn2 = sensing.Knowledge.empty(n)
    kn2, _ = observe(kn2, 0.0, 4.0, 0.0)
    kn2, thr = observe(kn2, 1.0, 12.0, 0.0)
    assert not thr


# ----------------------------------------------------------------- eq. (4)'s band


def test_the_layer_scheme_follows_inside_a_band_with_margins() -> None:
    siblings = sc.load("line", ["flocking.threat_scope=siblings"])
    paper = FlockingParams.from_section(siblings.flocking)
    layer = FlockingParams.from_section(sc.load("line").flocking)
    r1, r2 = layer.r1, layer.r2
    env = Envelope.of(r1, r2)
    assert paper.band == (r1, r2)
    assert layer.band == (env.inner, env.outer)
    assert r1 < env.inner < env.outer < r2
    # no pull in the band's inner four fifths; a pull toward the leader just beyond it (eq.
    # (4) at b, plus the band pull's slope there)
    assert paper.band_pull == layer.band_pull == 0.0  # an option, off by default
    layer = FlockingParams.from_section(sc.load("line", ["flocking.band_pull=0.1"]).flocking)
    assert layer.band_pull == 0.1
    assert (
        FlockingParams.from_section(
            sc.load("line", ["flocking.band_pull=0.1", "flocking.threat_scope=siblings"]).flocking
        ).band_pull
        == 0.0
    )
    off = np.array([[0.5 * (env.inner + env.outer), 0, 0], [env.outer + 1.0, 0, 0]])
    g = follow_gradient(off, *layer.band)
    np.testing.assert_array_equal(g[0], 0.0)
    np.testing.assert_allclose(g[1], [2.0 * 1.0, 0, 0])
    pulled = follow_gradient(off, *layer.band, layer.band_pull)
    np.testing.assert_array_equal(pulled[0], 0.0)
    span = 0.2 * (env.outer - env.inner)
    np.testing.assert_allclose(pulled[1], [2.0 * 1.0 + 2.0 * 0.1 * span, 0, 0])


# ----------------------------------------------------------------- one's leader as a neighbour


@pytest.mark.parametrize(("scheme", "expect"), [("layer", True), ("siblings", False)])
def test_backbone_followers_keep_clear_of_the_root_in_the_layer_scheme(scheme, expect) -> None:  # type: ignore[no-untyped-def]
    """The root flies in the backbone's layer: with the layer scheme its statuses are also
    neighbour reports, so each backbone follower has a pair with its leader, marked as such
    (it takes the whole closing speed); the paper's scheme has no such pair."""
    import simfc
    from simfc.world import build_world

    # a backbone follower 10 m from the root: within the neighbour radius
    tree = (
        "swarm.uav=[{id='A',layer=1},{id='B',layer=1,follows='A',position_m=[0,10]},"
        "{id='B1',layer=2,follows='B',position_m=[0,30]}]"
    )
    over = [tree, f"flocking.threat_scope={scheme}", "scenario.duration_s=6"]
    s = sc.load("line", over)
    h = build_world(s).hierarchy
    backbone = [i for i in range(h.n) if h.parent[i] == h.root]
    seen: dict[int, bool] = {}

    def watch(v) -> None:  # type: ignore[no-untyped-def]
        o = v.observation
        if o is None or o.pair_leader is None:
            return
        for i in backbone:
            seen[i] = seen.get(i, False) or bool(np.any(o.pair_leader[o.pair_i == i]))

    simfc.run(s, observers=[watch])
    assert backbone and all(seen.get(i, False) == expect for i in backbone)


# ----------------------------------------------------------------- ranging without a bearing


@pytest.mark.parametrize("bias_m, expect", [(20.0, True), (0.5, False)])
def test_a_pair_without_a_bearing_is_judged_in_the_worst_direction(
    bias_m: float, expect: bool
) -> None:
    """Two UAVs 12 m apart by RSS, closing at 4 m/s, whose GNSS fixes say the other is 12 m
    *behind* and parting: with 20 m GNSS errors the fixes cannot tell the bearing, so the
    pair is a threat (12 - 4 m/s x 3 s < 6 m); with 0.5 m errors the fixes are believed and
    the parting pair is none."""
    gnss = GnssSection(bias_sigma_m=bias_m, noise_sigma_m=0.1)
    s = SensingSection(gnss=gnss, rss=RssSection(shadowing_sigma_db=0.0), rss_fusion_m=70.0)
    assert (sensing.BEARING_BLIND * sensing.bearing_sigma_m(gnss) > 12.0) == expect
    band = np.full(1, BAND_5G)
    own = np.array([[0.0, 0, 90], [-12.0, 0, 90]])  # where the fixes put them
    vel = np.array([[4.0, 0, 0], [0.0, 0, 0]])  # 0 flies away from 1's reported position
    kn = sensing.update_neighbors(
        sensing.Knowledge.empty(2),
        np.array([0]),
        np.array([1]),
        own[1:],
        vel[1:],
        np.array([0.0]),
        band,
    )
    kn = sensing.update_rss(
        kn,
        np.array([0]),
        np.array([1]),
        rss_dbm(np.array([12.0]), s.rss.A_5g_dbm, s.rss.q),
        np.array([0.0]),
        band,
        1.0,
    )
    obs, _, _ = sensing.realistic_observation(
        kn,
        s,
        6.0,
        70.0,
        0.0,
        own,
        vel,
        np.array([False, True]),
        np.ones(len(kn.key), dtype=bool),
        10.0,
        range_threat=True,
        horizon_s=3.0,
    )
    assert obs.pair_offset[0] @ vel[0] > 0  # by the fixes, parting
    assert bool(obs.pair_threat[0]) == expect


@pytest.mark.parametrize(
    ("range_threat", "bias_m", "expect_m"),
    [(True, 1.5, 5.0), (False, 1.5, 20.0), (True, 20.0, 20.0)],
)
def test_a_lagging_rss_range_does_not_hide_a_closing_pair(
    range_threat: bool, bias_m: float, expect_m: float
) -> None:
    """Eq. (13)'s EWMA lags a closing pair: here it still says 20 m while the fixes put the
    other UAV 5 m ahead, closing at 2 m/s. The layer scheme judges a closing pair at the
    nearer of the two ranges, so it is a threat at 5 m (a steady pair keeps its RSS range);
    the paper's fusion (RSS replaces GNSS below r2) keeps the RSS range and sees no threat;
    and fixes 20 m off, which cannot tell a bearing at 5 m, cannot tell the distance either:
    the RSS range stands."""
    gnss = GnssSection(bias_sigma_m=bias_m, noise_sigma_m=0.5)
    s = SensingSection(gnss=gnss, rss=RssSection(shadowing_sigma_db=0.0), rss_fusion_m=70.0)
    band = np.full(1, BAND_5G)
    own = np.array([[0.0, 0, 90], [5.0, 0, 90]])
    vel = np.array([[2.0, 0, 0], [0.0, 0, 0]])  # 0 flies toward 1
    kn = sensing.update_neighbors(
        sensing.Knowledge.empty(2), np.array([0]), np.array([1]), own[1:], vel[1:],
        np.array([0.0]), band,
    )  # fmt: skip
    kn = sensing.update_rss(
        kn, np.array([0]), np.array([1]), rss_dbm(np.array([20.0]), s.rss.A_5g_dbm, s.rss.q),
        np.array([0.0]), band, 1.0,
    )  # fmt: skip
    obs, _, _ = sensing.realistic_observation(
        kn, s, 6.0, 70.0, 0.0, own, vel, np.array([False, True]),
        np.ones(len(kn.key), dtype=bool), 30.0, range_threat=range_threat, horizon_s=3.0,
    )  # fmt: skip
    d = float(np.linalg.norm(obs.pair_offset[0]))
    assert d == pytest.approx(expect_m, abs=0.01)
    if bias_m < 5.0:
        assert bool(obs.pair_threat[0]) == range_threat
    if range_threat and bias_m < 5.0:  # the same pair, steady: its RSS range stands
        still = np.zeros_like(vel)
        obs, _, _ = sensing.realistic_observation(
            kn, s, 6.0, 70.0, 0.0, own, still, np.array([False, True]),
            np.ones(len(kn.key), dtype=bool), 30.0, range_threat=True, horizon_s=3.0,
        )  # fmt: skip
        assert float(np.linalg.norm(obs.pair_offset[0])) == pytest.approx(20.0, abs=0.01)


def test_two_layers_offsets_toward_each_other_stay_clear_of_r1_with_a_margin() -> None:
    """``1.5 r1``, or half the layer gap less r1 and a fifth of r1: two UAVs of adjacent layers
    at their largest offsets toward each other stay ``1.2 r1`` apart (a 300-UAV circle with r1
    = 5 m and 10 m layers had a pair at 4.98 m when the room was ``(gap - r1) / 2``: the
    altitude hold overshoots by centimetres)."""
    from simfc.separation import vertical_room

    layers = np.array([100.0, 90.0, 80.0])
    for r1, want in ((2.0, 3.0), (5.0, 2.0), (10.0, 0.0)):
        f = sc.FlockingSection(r1_m=r1, r2_m=100.0)
        room = vertical_room(f, layers)
        assert room == pytest.approx(want)
        assert 10.0 - 2 * room >= 1.2 * r1 - 1e-9 or room == 0.0
    assert vertical_room(sc.FlockingSection(r1_m=5.0, r2_m=100.0), np.array([100.0])) == 7.5
    assert vertical_room(sc.FlockingSection(threat_scope="siblings"), layers) == 0.0


def test_blind_receivers_start_where_their_fixes_tell_bearings() -> None:
    """The start radius is the threat radius flown; one sigma more where it is widened for
    the fixes to tell bearings at all; 2 sigma for the layer scheme on fixes blind at it (the
    paper's 20 m / 10 m fixes: 63.2 m)."""
    from simfc.separation import start_radius, threat_radius, widened_for_bearings

    fl = sc.FlockingSection()
    # the default receivers: the threat radius; receivers whose fixes tell bearings only on
    # the widened radius: one sigma more
    default = SensingSection()
    assert start_radius(fl, default) == threat_radius(fl, default)
    assert not widened_for_bearings(default, fl)
    assert FlockingParams.from_section(fl, default).chase_radius == 0.0
    for bias, noise in [(3.0, 1.0), (7.0, 3.0)]:
        sensing = SensingSection(gnss=GnssSection(bias_sigma_m=bias, noise_sigma_m=noise))
        sigma = np.sqrt(2.0 * (bias**2 + noise**2))
        assert widened_for_bearings(sensing, fl)
        assert start_radius(fl, sensing) == pytest.approx(threat_radius(fl, sensing) + sigma)
        # a follower outside its band chases closing on threats beyond the scheme's 6 m
        assert FlockingParams.from_section(fl, sensing).chase_radius == 6.0
    for bias, noise in [(10.0, 5.0), (20.0, 10.0)]:
        sensing = SensingSection(gnss=GnssSection(bias_sigma_m=bias, noise_sigma_m=noise))
        two_sigma = 2.0 * np.sqrt(2.0 * (bias**2 + noise**2))
        assert threat_radius(fl, sensing) == 6.0 and not widened_for_bearings(sensing, fl)
        assert start_radius(fl, sensing) == pytest.approx(two_sigma)
        # exact fixes, the paper's scheme, a given radius: the threat radius
        assert start_radius(fl, SensingSection(mode="ideal", gnss=sensing.gnss)) == 6.0
        assert start_radius(sc.FlockingSection(threat_scope="siblings"), sensing) == 2.0
        assert start_radius(sc.FlockingSection(threat_radius_m=9.0), sensing) == 9.0

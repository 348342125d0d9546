"""The fault model: validation, the plan drawn from the seed, and each fault's effect.

Loss rates are checked against the binomial and Markov-chain figures they must follow, GNSS
and RSS faults against the exact offsets they add, radio silence and crashes against what a
UAV may still send and receive.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from simfc import loop
from simfc import scenario as sc
from simfc.batch import BatchLayout
from simfc.errors import InputError
from simfc.faults import FaultPlan, FaultState, ancestors, leaders_of_layer
from simfc.network.base import Deliveries, Transmissions
from simfc.network.topology import RadioTopology
from simfc.simulation import simulate
from simfc.world import build_world

Make = Callable[..., sc.Scenario]


def _state(s: sc.Scenario) -> tuple[FaultState, Any]:
    w = build_world(s)
    h = w.hierarchy
    lay = BatchLayout.of([h])
    topo = RadioTopology.build(h, s.network.channel)
    plan = FaultPlan.build([s], [h], lay)
    return FaultState.start(plan, [s], lay, topo), h


# --------------------------------------------------------------------------- validation

BAD = [
    ('faults.uav=[{id = "X9", at_s = 1.0}]', "faults.uav.0.id", "no UAV called"),
    ('faults.uav=[{id = "L12", at_s = 50.0}]', "faults.uav.0.at_s", "not within the run"),
    ('faults.uav=[{id = "L12", at_range_s = [2.0, 30.0]}]', "faults.uav.0.at_range_s", "within"),
    (
        "faults.uav=[{random_leader_layer = 2, at_s = 1.0}]",
        "faults.uav.0.random_leader_layer",
        "no leader",
    ),
    ('faults.uav=[{id = "L12", at_s = 1.0, until_s = 3.0}]', "faults.uav.0.until_s", "crash"),
    (
        'faults.uav=[{id = "L12", kind = "silent", at_s = 4.0, until_s = 3.0}]',
        "faults.uav.0.until_s",
        "not after",
    ),
    ('faults.uav=[{id = "L12", root = true, at_s = 1.0}]', "faults.uav.0", "exactly one"),
    ('faults.uav=[{id = "L12"}]', "faults.uav.0.at_s", "exactly one"),
    ("faults.link=[{loss = 1.5}]", "faults.link.0.loss", "less than or equal to 1"),
    ("faults.link=[{loss = -0.1}]", "faults.link.0.loss", "greater than or equal to 0"),
    ("faults.link=[{loss = 1.0, burst_s = 1.0}]", "faults.link.0.loss", "bursts"),
    ("faults.link=[{loss = 0.2, from_s = 20.0}]", "faults.link.0.from_s", "within the run"),
    (
        "faults.link=[{loss = 0.2, from_s = 5.0, until_s = 4.0}]",
        "faults.link.0.until_s",
        "not after",
    ),
    ('faults.gnss=[{uavs = ["F11", "nobody"]}]', "faults.gnss.0.uavs.1", "no UAV called"),
    ('faults.rss=[{uavs = ["F11"], bias_db = 1000.0}]', "faults.rss.0.bias_db", "less than"),
    ("faults.link=[{loss = 0.2, channels = [36]}]", "faults.link.0.channels", "scope"),
    (
        'faults.link=[{loss = 0.2, scope = "channel", channels = [165]}]',
        "faults.link.0.channels",
        "the swarm uses no channel 165",
    ),
    ("faults.rss=[{uavs = [], bias_db = 5.0}]", "faults.rss.0.uavs", "at least 1"),
    (
        'faults.uav=[{id = "L12", at_s = 1.0}, {id = "L12", at_s = 2.0}]',
        "faults.uav.1",
        "already crashes in faults.uav.0",
    ),
    (
        "faults.uav=[{root = true, at_s = 1.0}, {root = true, at_s = 2.0}]",
        "faults.uav.1",
        "already crashes",
    ),
    ("election.timeout_s=0", "election.timeout_s", "greater than 0"),
]


@pytest.mark.parametrize(("override", "field", "why"), BAD)
def test_bad_faults_are_refused_in_one_line_naming_the_field(
    make_scenario: Make, override: str, field: str, why: str
) -> None:
    with pytest.raises(InputError) as exc:
        build_world(make_scenario(override))
    assert exc.value.field.startswith(field), str(exc.value)
    assert why in str(exc.value)
    assert "\n" not in str(exc.value)


def test_a_silence_then_a_crash_of_one_uav_is_a_plan(make_scenario: Make) -> None:
    """Only a second crash is refused: a UAV may fall silent for a while and crash later."""
    w = build_world(
        make_scenario(
            'faults.uav=[{id = "L12", kind = "silent", at_s = 1.0, until_s = 2.0},'
            ' {id = "L12", at_s = 3.0}]'
        )
    )
    assert w.scenario.faults.uav[1].kind == "crash"


def test_the_command_refuses_a_bad_fault_with_status_2(
    simfc_cli: Any, tmp_path: Any, tiny_raw: dict[str, Any]
) -> None:
    import tomli_w

    tiny_raw["faults"] = {"uav": [{"id": "L99", "at_s": 1.0}]}
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(tiny_raw))
    out = simfc_cli("run", str(f), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0
    assert "faults.uav.0.id" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- the plan


def test_a_random_leader_and_time_come_from_the_seed(make_scenario: Make) -> None:
    chosen = set()
    for seed in range(1, 13):
        s = make_scenario(
            f"scenario.seed={seed}",
            "swarm.shape=[4, 2]",
            "faults.uav=[{random_leader_layer = 1, at_range_s = [2.0, 8.0]}]",
        )
        a, h = _state(s)
        b, _ = _state(s)
        ev, ev2 = a.plan.events, b.plan.events
        assert ev.uav.tolist() == ev2.uav.tolist() and ev.t_s.tolist() == ev2.t_s.tolist()
        assert 2.0 <= ev.t_s[0] < 8.0
        u = int(ev.uav[0])
        assert u in leaders_of_layer(h, 1) and u != h.root  # a leader, not the root
        chosen.add((u, float(ev.t_s[0])))
    assert len({u for u, _ in chosen}) > 1  # the draw does depend on the seed
    assert len({t for _, t in chosen}) == 12


def test_a_run_without_faults_has_no_fault_state(tiny: sc.Scenario) -> None:
    _, carry = loop.init([tiny])
    assert carry.comms.faults is None
    loop.close(carry)


# --------------------------------------------------------------------------- link loss


def _deliveries(n_rx: int, dst: int, src: int) -> tuple[Deliveries, np.ndarray, np.ndarray]:
    dl = Deliveries(
        msg_id=np.arange(n_rx, dtype=np.int64),
        dst=np.full(n_rx, dst, dtype=np.int64),
        t_arrive=np.zeros(n_rx),
        hop_src=np.full(n_rx, src, dtype=np.int64),
        rss_dbm=np.full(n_rx, -60.0),
    )
    return dl, np.full(n_rx, src, dtype=np.int64), np.ones(n_rx, dtype=bool)


def test_iid_loss_follows_the_binomial(make_scenario: Make) -> None:
    p = 0.3
    st, h = _state(make_scenario(f"faults.link=[{{loss = {p}}}]"))
    n_rx = 20_000
    dl, src, bc = _deliveries(n_rx, h.index("F11"), h.index("L11"))
    kept = st.deliveries(dl, src, bc, 1.0).d
    sigma = math.sqrt(n_rx * p * (1 - p))
    assert abs((n_rx - kept) - n_rx * p) < 5 * sigma


def test_loss_outside_the_window_or_for_other_uavs_is_none(make_scenario: Make) -> None:
    st, h = _state(
        make_scenario('faults.link=[{loss = 0.9, from_s = 2.0, until_s = 4.0, uavs = ["F12"]}]')
    )
    dl, src, bc = _deliveries(500, h.index("F12"), h.index("L11"))
    assert st.deliveries(dl, src, bc, 1.0).d == 500  # before the window
    assert st.deliveries(dl, src, bc, 4.0).d == 500  # the window is [from_s, until_s)
    assert st.deliveries(dl, src, bc, 3.0).d < 150  # inside: ~90 % lost
    other, s2, b2 = _deliveries(500, h.index("F11"), h.index("L11"))
    assert st.deliveries(other, s2, b2, 3.0).d == 500  # F11 is not listed


def test_bursty_loss_has_the_mean_and_the_burst_length_asked(make_scenario: Make) -> None:
    loss, burst = 0.25, 0.8
    st, h = _state(make_scenario(f"faults.link=[{{loss = {loss}, burst_s = {burst}}}]"))
    u = h.index("F21")
    steps = 40_000
    bad = np.zeros(steps, dtype=bool)
    for k in range(steps):
        st.advance(k * 0.1)
        bad[k] = st.bad[0][u]  # (one run: local index = global index)
    frac = bad.mean()
    # runs of the bad state: geometric, mean burst / T0 steps (continuous-time sojourn)
    edges = np.flatnonzero(np.diff(bad.astype(np.int8)) == -1)
    starts = np.flatnonzero(np.diff(bad.astype(np.int8)) == 1)
    runs = edges[edges > starts[0]][: len(starts)] - starts[: len(edges[edges > starts[0]])]
    p_bg = 1.0 - math.exp(-0.1 / burst)
    assert abs(frac - loss) < 0.03
    assert abs(runs.mean() - 1.0 / p_bg) < 0.1 / p_bg
    # and every reception in a bad period is lost, every one in a good period kept
    st.bad[0][u] = True
    dl, src, bc = _deliveries(50, u, h.index("L12"))
    assert st.deliveries(dl, src, bc, 1.0).d == 0
    st.bad[0][u] = False
    assert st.deliveries(dl, src, bc, 1.0).d == 50


def test_channel_scoped_loss_hits_only_the_listed_channel(make_scenario: Make) -> None:
    s = make_scenario('faults.link=[{loss = 1.0, scope = "channel", channels = [1]}]')
    st, h = _state(s)
    topo = st.topo
    a, b = h.index("L11"), h.index("L12")  # the backbone (channel 1)
    f, lead = h.index("F11"), h.index("L11")  # a cluster (5 GHz)
    assert topo.link_channel(np.array([a]), np.array([b]))[0] == 1
    dl, src, bc = _deliveries(40, b, a)
    assert st.deliveries(dl, src, bc, 1.0).d == 0
    dl, src, bc = _deliveries(40, f, lead)
    assert st.deliveries(dl, src, bc, 1.0).d == 40


# --------------------------------------------------------------------------- radios off


def test_a_silent_uav_neither_sends_nor_receives_and_its_aps_unicasts_die(
    make_scenario: Make,
) -> None:
    st, h = _state(make_scenario('faults.uav=[{id = "L12", kind = "silent", at_s = 1.0}]'))
    l12, f21, f22, f11 = (h.index(x) for x in ("L12", "F21", "F22", "F11"))
    st.advance(0.0)
    assert not st.radio_off.any()
    st.advance(1.0)
    assert st.radio_off[l12] and st.radio_off.sum() == 1
    tx = Transmissions(
        msg_id=np.arange(3, dtype=np.int64),
        src=np.array([l12, f21, f11], dtype=np.int64),
        kind=np.ones(3, dtype=np.int64),
        size_bytes=np.full(3, 10, dtype=np.int64),
        t_sent=np.zeros(3),
        broadcast=np.ones(3, dtype=bool),
        rx_msg=np.array([0, 0, 1, 2], dtype=np.int64),
        rx_dst=np.array([f21, f22, f22, l12], dtype=np.int64),
    )
    out = st.transmissions(tx)
    assert out.src.tolist() == [f21, f11]
    assert out.rx_dst.tolist() == [f22, l12] and out.rx_msg.tolist() == [0, 1]
    # deliveries: to L12 dropped; F21 -> F22 unicast climbs through L12 (their AP): dropped;
    # the same as a one-hop broadcast on the shared channel: kept; F11 -> F21: through L12
    dl = Deliveries(
        msg_id=np.arange(4, dtype=np.int64),
        dst=np.array([l12, f22, f22, f21], dtype=np.int64),
        t_arrive=np.zeros(4),
        hop_src=np.array([f11, l12, f21, l12], dtype=np.int64),
        rss_dbm=np.full(4, -50.0),
    )
    src = np.array([f11, f21, f21, f11], dtype=np.int64)
    bc = np.array([True, False, True, False])
    kept = st.deliveries(dl, src, bc, 1.5)
    assert kept.msg_id.tolist() == [2]


def test_ancestors_climb_to_the_gateway(make_scenario: Make) -> None:
    st, h = _state(make_scenario("swarm.shape=[2, 1, 1]"))
    anc = ancestors(st.topo)
    deep = h.index("F111")
    assert anc[deep].tolist() == [h.index("F11"), h.index("L11"), -1]
    assert (anc[h.index("L12")] == -1).all()  # a backbone UAV is its own gateway


# --------------------------------------------------------------------------- GNSS and RSS


def test_gnss_jump_moves_only_the_listed_uavs_by_the_offset(make_scenario: Make) -> None:
    s = make_scenario(
        'faults.gnss=[{kind = "jump", uavs = ["F11"], from_s = 1.0, until_s = 2.0, '
        "jump_m = [3.0, -4.0]}]"
    )
    st, h = _state(s)
    est = np.arange(h.n * 3, dtype=float).reshape(h.n, 3)
    vel = np.ones((h.n, 3))
    out = st.gnss_estimate(1.5, est, vel)
    d = out - est
    f = h.index("F11")
    assert d[f].tolist() == [3.0, -4.0, 0.0]
    assert np.count_nonzero(np.delete(d, f, axis=0)) == 0
    assert np.array_equal(st.gnss_estimate(2.0, est, vel), est)


def test_gnss_outage_dead_reckons_with_the_drift(make_scenario: Make) -> None:
    s = make_scenario("faults.gnss=[{from_s = 1.0, until_s = 3.0, drift_mps = 0.5}]")
    st, h = _state(s)
    vel = np.zeros((h.n, 3))
    vel[:, 0] = 10.0
    est0 = np.zeros((h.n, 3))
    st.gnss_estimate(0.9, est0, vel)  # before: the fix
    fixes = np.full((h.n, 3), 1000.0)  # what GNSS would say: ignored in the outage
    out = est0
    for k in range(10):
        out = st.gnss_estimate(1.0 + 0.1 * k, fixes, vel)
    w = st.plan.gnss[0]
    assert w.drift is not None
    assert np.allclose(np.hypot(w.drift[:, 0], w.drift[:, 1]), 0.5)
    expect = 10 * 0.1 * (vel[:, :2] + w.drift)
    assert np.allclose(out[:, :2], expect)
    assert np.array_equal(out[:, 2], fixes[:, 2])  # the barometer still works


def test_rss_bias_is_added_to_the_listed_receivers(make_scenario: Make) -> None:
    st, h = _state(make_scenario('faults.rss=[{uavs = ["F12"], bias_db = 6.0}]'))
    dl = Deliveries(
        msg_id=np.arange(2, dtype=np.int64),
        dst=np.array([h.index("F12"), h.index("F11")], dtype=np.int64),
        t_arrive=np.zeros(2),
        hop_src=np.zeros(2, dtype=np.int64),
        rss_dbm=np.array([-70.0, -70.0]),
    )
    out = st.deliveries(dl, np.zeros(2, dtype=np.int64), np.ones(2, dtype=bool), 1.0)
    assert out.rss_dbm.tolist() == [-64.0, -70.0]


def test_a_gnss_jump_past_r2_moves_the_uav_and_nobody_else_first() -> None:
    base = ["scenario.duration_s=30"]
    jump = 'faults.gnss=[{kind = "jump", uavs = ["F11"], from_s = 5.0, jump_m = [100.0, 0.0]}]'
    a = simulate(sc.load("line", base))
    b = simulate(sc.load("line", [*base, jump]))
    ids = np.asarray(a.trajectory["id"])
    t = np.asarray(a.trajectory["t"])
    dx = np.abs(np.asarray(a.trajectory["x"]) - np.asarray(b.trajectory["x"]))
    assert np.all(dx[t <= 5.0] == 0.0)  # the same run up to the jump
    f11 = ids == "F11"
    assert dx[f11 & (t >= 10.0)].max() > 10.0  # F11 flies toward where it thinks its leader is
    early = (t > 5.0) & (t <= 7.0)
    assert dx[early & ~f11].max() < dx[early & f11].max()


@pytest.mark.parametrize(
    "backend", ["ideal", "channel", pytest.param("ns3", marks=pytest.mark.ns3)]
)
def test_every_backend_honours_the_loss(backend: str) -> None:
    """Status receptions under i.i.d. loss p: delivered (1 - p) times as often as without."""
    p = 0.5
    base = ["scenario.duration_s=30", f"network.backend={backend}", "pingall.enabled=false"]
    m0 = simulate(sc.load("line", base)).metrics["messages"]
    m1 = simulate(sc.load("line", [*base, f"faults.link=[{{loss = {p}}}]"])).metrics["messages"]
    for kind in ("status",):
        r0 = m0[kind]["delivery_ratio"]
        offered = m1[kind]["receptions_offered"]
        got = m1[kind]["receptions_delivered"]
        sigma = math.sqrt(offered * r0 * p * (1 - p))
        assert abs(got - offered * r0 * (1 - p)) < 4 * sigma + 1, (kind, got, offered, r0)
        assert offered * r0 - got > 4 * sigma  # far from what no loss would give


def _deaf_f12_start(until_s: float, *extra: str) -> tuple[Any, int, Any, Any]:
    """The paper's line (40 s) with every reception of F12 lost from 20 s to ``until_s``: the
    scenario, F12's index and the run's first ``(sim, carry)``. Its leader keeps Algorithm 2's
    periods (no statuses on drift and no copies: those come at the leader's manoeuvres, and
    F12 manoeuvres on them now and then, beaconing fast; the tests here are of F12's
    deafness and of its requests against the leader's own period)."""
    s = sc.load(
        "line",
        [
            "scenario.duration_s=40",
            f'faults.link=[{{loss = 1.0, uavs = ["F12"], from_s = 20, until_s = {until_s}}}]',
            "protocol.status_drift_m=0",
            "protocol.status_repeats=0",
            *extra,
        ],
    )
    w = build_world(s)
    sim, carry = loop.init([w])
    return s, w.hierarchy.ids.index("F12"), sim, carry


def test_a_follower_that_hears_nothing_beacons_so_the_others_hear_it() -> None:
    """A follower whose receptions are all lost (link loss 1.0 on it from 20 s to 30 s) has
    heard no frame of its leader after 0.5 s (knowledge.leader_unheard): alone on its ring,
    it beacons every beacon_fast_s while deaf (the loss is on its receptions: the UAVs near it
    hear those beacons); before, it beacons once per idle period."""
    from simfc.knowledge import LEADER_UNHEARD_S

    s, f12, sim, carry = _deaf_f12_start(30.0)
    beacons: list[float] = []
    while carry.k < sim.steps:
        t = carry.k * sim.T0
        carry = loop.step(sim, carry)
        if carry.comms.proto.beacon_last[f12] == t:  # a beacon left F12 in this period
            beacons.append(t)
    b = np.asarray(beacons)
    fast = s.protocol.beacon_fast_s
    deaf = b[(b >= 20 + LEADER_UNHEARD_S + 0.2) & (b < 30)]
    assert len(deaf) >= 0.8 * (10 - LEADER_UNHEARD_S - 0.2) / fast
    assert np.diff(deaf).max() <= fast + 0.1 + 1e-9
    calm = b[(b >= 5) & (b < 19)]
    assert len(calm) < 0.5 * 14 / s.protocol.beacon_s  # the idle period outside the window
    assert np.diff(calm).min() > 2 * s.protocol.beacon_s


def _deaf_f12(*extra: str) -> tuple[float, dict[str, Any], float]:
    """F12 hears nothing from 20 s to 28 s: the oldest its leader knowledge got, the run's
    metrics, T22 + status_request_s."""
    s, f12, sim, carry = _deaf_f12_start(28.0, *extra)
    oldest = 0.0
    while carry.k < sim.steps:
        carry = loop.step(sim, carry)
        oldest = max(oldest, carry.k * sim.T0 - carry.comms.kn.leader_stamp[f12])
    return oldest, loop.finish(sim, carry)[0].metrics, s.timing.T22_s + s.protocol.status_request_s


def test_a_follower_that_missed_its_leaders_statuses_asks_and_gets_one_at_once() -> None:
    """Without status requests F12's next status after the window comes on its leader's own
    period; with them (the default) F12 asks from T22 + status_request_s on, every
    status_request_s (the answers inside the window are lost), the leader answers at the next
    period: F12's knowledge is never older than the window plus T22, younger than without.
    Every request is a unicast to the asker's leader, delivered, counted in ACM."""
    oldest, m, late = _deaf_f12()
    base, m0, _ = _deaf_f12("protocol.status_request_s=0")
    assert "status_request" not in m0["messages"]
    assert oldest <= 28 - 20 + 5.0 + 0.5 < base
    req = m["messages"]["status_request"]
    assert req["messages"] >= (28 - (20 + late - 5.0)) // 2  # asked through the window
    assert req["receptions_delivered"] == req["messages"] == req["receptions_offered"]
    kinds = ("status", "location", "beacon", "elect", "status_request")
    acm = sum(m["messages"][k]["messages"] for k in kinds if k in m["messages"])
    assert m["control_messages"] == acm  # the requests are control messages (ACM)
    assert m["holding_uav_steps"] == 0


def test_a_crashed_roots_fall_is_not_distance_flown() -> None:
    """D_L (eq. (20)'s denominator) is the distance the root flew: a root that crashes at
    2 s on the paper's line (10 m/s) flew about 20 m, and its 100 m fall to the ground adds
    nothing; the same run without the crash flies 10 m a second to the end."""
    common = ["scenario.duration_s=6", "metrics.warmup_s=0"]
    crashed = simulate(sc.load("line", [*common, "faults.uav=[{root = true, at_s = 2.0}]"]))
    whole = simulate(sc.load("line", common))
    speed = sc.load("line").trajectory.speed_mps
    assert crashed.metrics["D_L"] == pytest.approx(2.0 * speed, rel=0.1)
    assert whole.metrics["D_L"] == pytest.approx(6.0 * speed, rel=0.05)

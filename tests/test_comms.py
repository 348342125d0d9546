"""The communication side of the loop: knowledge, Algorithm 2 counts, PingAll, backends."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import pytest

from conftest import PAPER_SCHEME
from simfc import network, separation
from simfc.network.base import Deliveries, MsgKind, Transmissions
from simfc.network.propagation import BAND_2G4, rss_dbm
from simfc.results import metrics_json
from simfc.simulation import simulate, simulate_batch, simulate_many


class VoidNetwork:
    """A backend that loses everything (a test double)."""

    waits: ClassVar[list[np.ndarray]] = []  # each message's departure after its tick (s)
    senders: ClassVar[list[np.ndarray]] = []  # ... and its sender

    def __init__(self, *args: object) -> None:
        self.offered = 0
        VoidNetwork.waits = []
        VoidNetwork.senders = []

    def step(self, t: float, dt: float, pos: np.ndarray, tx: Transmissions) -> Deliveries:
        self.offered += len(tx.rx_msg)
        VoidNetwork.waits.append(tx.t_sent - t)
        VoidNetwork.senders.append(tx.src.copy())
        return Deliveries()

    def stats(self) -> dict[str, int]:
        return {"routing_packets": 0, "offered": self.offered}

    def close(self) -> None:
        return None


network.register("void", VoidNetwork)


def traj(result) -> np.ndarray:  # type: ignore[no-untyped-def]
    c = result.trajectory
    return np.column_stack([c["x"], c["y"], c["z"], c["vx"], c["vy"], c["vz"]])


def test_ideal_sensing_is_untouched_by_the_network(make_scenario) -> None:  # type: ignore[no-untyped-def]
    """Ideal sensing is the core loop: the network and PingAll must not change its flight."""
    base = (
        'sensing.mode="ideal"',
        "wind.mean_mps=2",
        "wind.gust_sigma_mps=0.5",
        "metrics.record_interval_s=0.1",
    )
    a = simulate(make_scenario(*base, "network.backend=ideal"))
    b = simulate(make_scenario(*base, "network.backend=void", "pingall.enabled=false"))
    assert np.array_equal(traj(a), traj(b))
    assert a.metrics["NTAD"] == b.metrics["NTAD"]


def test_realistic_sensing_with_perfect_inputs_approaches_ideal(make_scenario) -> None:  # type: ignore[no-untyped-def]
    """No GNSS error, no shadowing, a status every control period: knowledge ~ truth."""
    common = (
        "wind.mean_mps=2",
        "wind.gust_sigma_mps=0.5",
        "network.backend=ideal",
        "metrics.record_interval_s=0.1",
    )
    ideal = simulate(make_scenario(*common, 'sensing.mode="ideal"'))
    perfect = simulate(
        make_scenario(
            *common,
            "sensing.gnss.bias_sigma_m=0",
            "sensing.gnss.noise_sigma_m=0",
            "sensing.gnss.update_s=0.1",
            "sensing.rss.shadowing_sigma_db=0",
            "sensing.rss.ewma_weight=1",
            "timing.T21_s=0.1",
            "timing.T22_s=0.1",
            "sensing.rss_fusion_m=0.001",
        )
    )
    stale = simulate(make_scenario(*common, "timing.T21_s=5", "timing.T22_s=8"))
    err_perfect = np.abs(traj(ideal)[:, :2] - traj(perfect)[:, :2]).max()
    err_stale = np.abs(traj(ideal)[:, :2] - traj(stale)[:, :2]).max()
    assert err_perfect < 0.5  # one control period of delay, nothing else
    assert err_stale > 2 * err_perfect


def test_acm_counts_the_protocol_messages(make_scenario) -> None:  # type: ignore[no-untyped-def]
    common = ("network.backend=ideal", "pingall.enabled=false")
    m = simulate(make_scenario(*common, "protocol.beacon_on_demand=false")).metrics
    msgs = m["messages"]
    total = sum(msgs.get(k, {}).get("messages", 0) for k in ("status", "location", "beacon"))
    assert m["control_messages"] == total
    assert m["ACM"] == pytest.approx(total / m["duration"], rel=0.02)
    # steady cruise, no wind: each of the 2 leaders (the root, L12) sends duration/T22 statuses
    assert m["status_broadcasts"] == 2 * 2  # 10 s / 5 s
    # every follower beacons every beacon_s: 5 followers (L12, 4 F's) x 10 s / 1 s, +-1 each
    assert 45 <= msgs["beacon"]["messages"] <= 50
    assert "NLP" not in m
    # on demand, the followers that nobody needs to hear beacon less; the rest is the same
    lean = simulate(make_scenario(*common)).metrics
    assert lean["messages"]["beacon"]["messages"] < msgs["beacon"]["messages"]
    assert lean["status_broadcasts"] == m["status_broadcasts"]
    assert lean["control_messages"] == m["control_messages"] - (
        msgs["beacon"]["messages"] - lean["messages"]["beacon"]["messages"]
    )


def test_pingall_counts_with_ideal_and_void_networks(make_scenario) -> None:  # type: ignore[no-untyped-def]
    ok = simulate(make_scenario("network.backend=ideal", "pingall.start_s=0")).metrics
    n = ok["n_uavs"]
    # 10 s, pings judged up to end - timeout: each UAV does 9 or 10 rounds of one ping
    assert n * 8 <= ok["pings_sent"] <= n * 10
    assert ok["NLP"] == 0 and ok["pings_ok"] == ok["pings_sent"]
    every = simulate(
        make_scenario("network.backend=ideal", "pingall.start_s=0", 'pingall.pattern="all-pairs"')
    ).metrics
    assert n * (n - 1) * 8 <= every["pings_sent"] <= n * (n - 1) * 10
    assert every["NLP"] == 0
    lost = simulate(make_scenario("network.backend=void", "pingall.start_s=0")).metrics
    assert lost["NLP"] == lost["pings_sent"] > 0
    assert lost["network"]["offered"] > 0


def test_each_uav_ticks_at_its_own_fixed_phase(make_scenario) -> None:  # type: ignore[no-untyped-def]
    """``network.tick_spread_s``: every message of a UAV leaves the same U[0, spread) after
    the common tick, the UAVs' phases differ, and the same seed draws the same phases."""

    def phases(seed: int) -> dict[int, set[float]]:
        simulate(
            make_scenario(
                "network.backend=void",
                "pingall.start_s=0",
                "network.send_jitter_s=0",
                "network.tick_spread_s=0.05",
                f"scenario.seed={seed}",
            )
        )
        waits = np.concatenate(VoidNetwork.waits)
        src = np.concatenate(VoidNetwork.senders)
        return {int(i): set(np.round(waits[src == i], 12).tolist()) for i in np.unique(src)}

    a = phases(1)
    assert len(a) == 6 and all(len(v) == 1 for v in a.values())
    values = [next(iter(v)) for v in a.values()]
    assert all(0.0 <= w < 0.05 for w in values) and len(set(values)) == 6
    assert phases(1) == a and phases(2) != a


@pytest.mark.parametrize("jitter", [0.0, 0.002, 0.03])
def test_messages_leave_their_uav_within_the_send_jitter(make_scenario, jitter: float) -> None:  # type: ignore[no-untyped-def]
    simulate(
        make_scenario(
            "network.backend=void",
            "pingall.start_s=0",
            f"network.send_jitter_s={jitter}",
            "network.tick_spread_s=0",
        )
    )
    waits = np.concatenate(VoidNetwork.waits)
    replies = waits[waits > 0.1]  # none: a void network answers no ping
    assert len(waits) > 80 and len(replies) == 0
    if jitter == 0:
        assert np.all(waits == 0)
    else:  # U[0, jitter): inside, and spread over it (a Kolmogorov-Smirnov distance, below
        # its 1 % critical value 1.63 / sqrt(n))
        assert np.all((waits >= 0) & (waits < jitter))
        u = np.sort(waits) / jitter
        assert np.max(np.abs(u - (np.arange(len(u)) + 0.5) / len(u))) < 1.63 / np.sqrt(len(u))


def test_silent_leader_means_hold(make_scenario) -> None:  # type: ignore[no-untyped-def]
    """With every message lost, followers fall back to hold once the leader times out."""
    m = simulate(
        make_scenario("network.backend=void", "sensing.leader_timeout_s=2", "pingall.enabled=false")
    ).metrics
    assert m["holding_uav_steps"] > 0
    assert m["leader_age_max_s"] >= 2.0


def test_longer_leader_periods_mean_staler_knowledge_and_more_adjustment(make_scenario) -> None:  # type: ignore[no-untyped-def]
    """Table 3's mechanism (b), with a perfect network to isolate it."""
    ntad = {}
    age = {}
    for T21, T22 in ((1.0, 1.0), (5.0, 8.0)):
        runs = [
            simulate(
                make_scenario(
                    f"timing.T21_s={T21}",
                    f"timing.T22_s={T22}",
                    "network.backend=ideal",
                    "pingall.enabled=false",
                    "wind.mean_mps=2",
                    "wind.gust_sigma_mps=0.5",
                    f"scenario.seed={seed}",
                    "trajectory.length_m=400",
                )
            ).metrics
            for seed in (1, 2, 3)
        ]
        ntad[T22] = np.mean([r["NTAD"] for r in runs])
        age[T22] = np.mean([r["leader_age_mean_s"] for r in runs])
    assert age[8.0] > 3 * age[1.0]
    assert ntad[8.0] > ntad[1.0]


@pytest.mark.parametrize("backend", ["ideal", "channel"])
def test_determinism_per_seed_with_every_backend(make_scenario, backend: str) -> None:  # type: ignore[no-untyped-def]
    if backend not in network.names():
        pytest.skip(f"{backend} not registered")
    common = (f"network.backend={backend}", "wind.gust_sigma_mps=0.5")
    a = simulate(make_scenario(*common, "scenario.seed=4"))
    b = simulate(make_scenario(*common, "scenario.seed=4"))
    c = simulate(make_scenario(*common, "scenario.seed=5"))
    assert metrics_json(a.metrics) == metrics_json(b.metrics)
    assert np.array_equal(traj(a), traj(b))
    assert not np.array_equal(traj(a), traj(c))


def test_a_run_in_a_batch_is_bit_identical_to_the_run_alone(make_scenario) -> None:  # type: ignore[no-untyped-def]
    """Batching is an execution detail: each run's numbers are those it gives alone."""
    runs = [
        make_scenario(
            "network.backend=ideal",
            "wind.gust_sigma_mps=0.5",
            f"scenario.seed={seed}",
            f"timing.T22_s={T22}",
            "pingall.start_s=0",
        )
        for seed, T22 in ((1, 5.0), (2, 8.0), (3, 5.0))
    ]
    alone = [simulate(r) for r in runs]
    together = simulate_batch(runs)
    for a, b in zip(alone, together, strict=True):
        assert metrics_json(a.metrics) == metrics_json(b.metrics)
        assert np.array_equal(traj(a), traj(b))
    with pytest.raises(ValueError, match="one batch"):
        simulate_batch([runs[0], make_scenario("trajectory.length_m=200")])
    grouped = simulate_many([runs[0], make_scenario("trajectory.length_m=200"), runs[1]])
    assert metrics_json(grouped[2].metrics) == metrics_json(alone[1].metrics)


def line_metrics(*overrides: str) -> dict[str, Any]:
    """``metrics.json`` of the built-in line with ``overrides``."""
    from simfc import scenario as sc

    return simulate(sc.load("line", list(overrides))).metrics


def test_more_offered_load_means_more_collisions_and_lost_pings() -> None:
    """Table 3's mechanism (a): on a shared channel, load costs collisions, then pings."""

    def run(interval: float):  # type: ignore[no-untyped-def]
        return line_metrics(
            "swarm.shape=[3,9]",
            'pingall.pattern="all-pairs"',
            f"pingall.interval_s={interval}",
            "pingall.start_s=2",
            "scenario.duration_s=12",
            *PAPER_SCHEME,
        )

    light, heavy = run(1.0), run(0.2)
    coll_light = light["network"]["attempt_failures"]["collision"]
    coll_heavy = heavy["network"]["attempt_failures"]["collision"]
    assert coll_heavy > 5 * coll_light > 0
    assert heavy["ping_loss_ratio"] > 0.5 > 0.01 > light["ping_loss_ratio"]
    assert max(heavy["network"]["channel_busy_fraction"].values()) > 0.95


def test_beacons_slow_down_where_the_radios_measure_a_saturated_channel() -> None:
    """120 followers of one AP beaconing 600 bytes every control period offer the channel more
    than it carries: unthrottled, nearly every beacon is lost; with the busy ratio's
    congestion control fewer go out and more arrive, and the channel leaves saturation."""

    def run(target: float):  # type: ignore[no-untyped-def]
        return line_metrics(
            "swarm.shape=[1,120]",
            "scenario.duration_s=10",
            "protocol.beacon_on_demand=false",
            "protocol.beacon_s=0.1",
            "protocol.location_bytes=600",
            f"protocol.beacon_busy_target={target}",
            "pingall.enabled=false",
        )

    free, dcc = run(0.0), run(0.5)
    sent = [m["messages"]["beacon"]["messages"] for m in (free, dcc)]
    ratio = [m["messages"]["beacon"]["delivery_ratio"] for m in (free, dcc)]
    busy = [m["network"]["channel_busy_fraction"]["36"] for m in (free, dcc)]
    assert sent[1] < 0.6 * sent[0]
    assert ratio[0] < 0.1 and ratio[1] > 4 * ratio[0]
    assert busy[0] > 0.99 > 0.8 > busy[1]
    assert free["beacon_slowed_uav_steps"] == 0 < dcc["beacon_slowed_uav_steps"]


def test_stale_leader_knowledge_breaks_links_and_loses_pings() -> None:
    """Table 3's mechanism (b): a leader heard too rarely turns away; its followers drift out
    of range, routes break and pings are lost."""
    from simfc import scenario as sc

    common = [
        'trajectory.kind="waypoints"',
        "trajectory.waypoints_m=[[0,0],[400,0],[400,400],[0,400]]",
        "protocol.omega_threshold_radps=10",
        "protocol.speed_threshold_mps=100",
        "protocol.status_drift_m=0",  # Algorithm 2 as printed: a turn is not a drift here
        "sensing.rss.q=2.5",
        "pingall.start_s=2",
        "scenario.duration_s=90",
        "sensing.leader_timeout_s=200",
    ]

    def run(period: float):  # type: ignore[no-untyped-def]
        return simulate(
            sc.load("line", [*common, f"timing.T21_s={period}", f"timing.T22_s={period}"])
        ).metrics

    fresh, stale = run(1.0), run(100.0)
    assert stale["leader_age_mean_s"] > 10 * fresh["leader_age_mean_s"]
    assert max(p["max_distance"] for p in stale["pairs"]) > 500.0  # far beyond r2 = 70 m
    assert stale["network"]["lost"]["no_route"] + stale["network"]["lost"]["retry_exhausted"] > 100
    assert stale["NLP"] > 20 * max(fresh["NLP"], 1)
    assert stale["NTAD"] > 3 * fresh["NTAD"]


def test_ping_bursts_cost_status_broadcasts_on_the_period_timeline() -> None:
    """Every UAV pinging all its peers at once (the all-pairs stress) makes a period's frames
    wait for each other; on the period's timeline (a cluster is a carrier-sense clique) the
    waiting broadcasts meet each other in backoff slots, as ns-3 shows (docs/REPRODUCTION.md).
    The mean field alone spreads the burst over the period and loses far fewer."""
    from simfc import scenario as sc

    def status(timeline: bool) -> float:
        m = simulate(
            sc.load(
                "line",
                [
                    "swarm.shape=[3,9]",
                    'pingall.pattern="all-pairs"',
                    "pingall.start_s=2",
                    "scenario.duration_s=10",
                    f"network.channel.burst_timeline={str(timeline).lower()}",
                    *PAPER_SCHEME,
                    # (the statuses on the period's tick, as Algorithm 2 prints them: changes
                    # sent at once leave off the burst, and the test is of the channel's)
                    "protocol.changes_at_once=false",
                ],
            )
        ).metrics
        assert m["messages"]["ping_request"]["delivery_ratio"] > 0.99  # unicasts retry
        return float(m["messages"]["status"]["delivery_ratio"])

    # the start formation keeps every cluster inside r2, so the whole swarm is within carrier
    # sense: the mean field loses some statuses too, the timeline many more
    mean_field, timeline = status(False), status(True)
    assert mean_field > 0.85
    assert timeline < mean_field - 0.15


@pytest.mark.parametrize(
    "overrides",
    [
        ("scenario.duration_s=40",),  # the paper's line: siblings 30 m apart, nobody in range
        ("scenario.duration_s=30", "swarm.shape=[5,3]", "wind.mean_mps=6"),  # denser layers
    ],
)
def test_every_control_message_has_a_receiver_or_is_a_documented_lone_beacon(
    monkeypatch: pytest.MonkeyPatch, overrides: tuple[str, ...]
) -> None:
    """Every STATUS reaches at least one follower and every LOCATION a member of the
    sender's threat set; a BEACON heard by nobody within the neighbour list's cutoff (where
    frames are evaluated) is one of the documented lone broadcasts (``docs/model.md``): an
    idle beacon (nobody needed it, an idle period after the last), a manoeuvring follower's
    (the UAVs it passes must hear it; it cannot know who is ahead) or one whose sender knows
    company that has just left the cutoff (its knowledge lags the truth)."""
    from simfc import comms, scenario

    seen: list[tuple[float, int, int, int, bool, bool, float]] = []
    last: dict[int, float] = {}
    real_send = comms.Comms.send

    def send(self, t, state, sensed, pi, pj):  # type: ignore[no-untyped-def]
        real_address = self.policy.address
        idle = np.broadcast_to(self.periods.beacon_idle_s, (self.h.n,))
        man = separation.manoeuvring(sensed.observation, self.sc.protocol.speed_threshold_mps)

        def address(due, addressing, threat, candidates, rows=None):  # type: ignore[no-untyped-def]
            out = real_address(due, addressing, threat, candidates, rows)
            for m in out:
                for s in np.unique(m.src):
                    got = m.dst[(m.src == s) & (m.dst != s)]
                    if m.kind == MsgKind.LOCATION:
                        tj = threat[1][threat[0] == s]
                        assert len(got) and np.all(np.isin(got, tj)), (t, s)
                    if m.kind == MsgKind.STATUS:
                        assert len(got) and np.all(self.h.parent[got] == s), (t, s)
                    if m.kind == MsgKind.BEACON:
                        gap = t - last.get(int(s), -np.inf)
                        last[int(s)] = t
                        need = bool(sensed.beacon_needed[s])
                        seen.append((t, int(s), len(got), need, bool(man[s]), gap, idle[s]))
            return out

        monkeypatch.setattr(self.policy, "address", address)
        try:
            return real_send(self, t, state, sensed, pi, pj)
        finally:
            monkeypatch.delattr(self.policy, "address")

    monkeypatch.setattr(comms.Comms, "send", send)
    m = simulate(scenario.load("line", list(overrides))).metrics
    beacons = np.array([(g, n, mv, gap, i) for _, _, g, n, mv, gap, i in seen])
    assert len(beacons) == m["messages"]["beacon"]["messages"]
    lone = beacons[beacons[:, 0] == 0]
    idle_ok = (lone[:, 1] == 0) & (lone[:, 3] >= lone[:, 4] - 1e-6)
    assert np.all(idle_ok | (lone[:, 1] == 1)), lone[~(idle_ok | (lone[:, 1] == 1))][:5]
    stale_company = (lone[:, 1] == 1) & (lone[:, 2] == 0)
    assert stale_company.sum() <= 0.05 * len(beacons), (stale_company.sum(), len(beacons))
    # every beacon heard by someone went out while needed or as an idle beacon: none is lost
    heard = beacons[beacons[:, 0] > 0]
    assert len(heard) == 0 or np.all((heard[:, 1] == 1) | (heard[:, 3] >= heard[:, 4] - 1e-6))
    # on demand saves beacons wherever followers fly without company
    always = simulate(
        scenario.load("line", [*overrides, "protocol.beacon_on_demand=false"])
    ).metrics
    assert m["messages"]["beacon"]["messages"] < always["messages"]["beacon"]["messages"]


def _leader_rss(monkeypatch: pytest.MonkeyPatch, scenario):  # type: ignore[no-untyped-def]
    """Run ``scenario`` and return per control period ``(t, erss, rss_stamp, true distance,
    A)`` of every follower's RSS estimate of its leader, ``(steps, followers)`` each (``A``:
    the link band's RSS at 1 m)."""
    from simfc import comms, sensing

    rows: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
    real_observe = comms.Comms.observe

    def observe(self, t, state, *args):  # type: ignore[no-untyped-def]
        out = real_observe(self, t, state, *args)
        f = np.flatnonzero(self.has_leader)
        lead = self.h.parent[f]
        erss, stamp = sensing.lookup_erss(self.kn, f, lead)
        d = np.linalg.norm(state.pos[f] - state.pos[lead], axis=1)
        rss = self.sc.sensing.rss
        A = np.where(self.topo.link_band(lead, f) == BAND_2G4, rss.A_2g4_dbm, rss.A_5g_dbm)
        rows.append((t, erss, stamp, d, A))
        return out

    monkeypatch.setattr(comms.Comms, "observe", observe)
    simulate(scenario)
    t = np.array([r[0] for r in rows])
    return t, *(np.array([r[k] for r in rows]) for k in (1, 2, 3, 4))


def test_followers_track_their_leaders_rss_from_its_link_layer_beacons(
    monkeypatch: pytest.MonkeyPatch, make_scenario
) -> None:  # type: ignore[no-untyped-def]
    """With ``sensing.rss.ap_beacons`` every follower's RSS estimate of its leader is taken
    this very control period, and it is unbiased: the EWMA of eq. (13) over samples of
    ``A - 10 q log10(d) + N(0, 2 dB)`` sits at the path loss of the true distance. Without
    them the estimate is only as fresh as the last status (T22 = 5 s apart in steady flight)."""
    common = ("scenario.duration_s=30", "pingall.enabled=false")
    t, erss, stamp, d, A = _leader_rss(monkeypatch, make_scenario(*common))
    later = t > 1.0
    assert np.allclose(stamp[later], t[later, None])  # a sample every period, every follower
    assert set(np.unique(A)) == {-20.0, -26.4}  # L12 on the 2.4 GHz backbone, the rest 5 GHz
    err = erss[later] - rss_dbm(d[later], A[later], 2.0)
    assert np.all(np.abs(err.mean(axis=0)) < 0.3)  # unbiased (2 dB shadowing, ~290 samples)
    # EWMA weight 0.3 of i.i.d. 2 dB noise: std 2 sqrt(0.3 / 1.7) = 0.84 dB
    assert np.all(np.abs(err.std(axis=0) - 0.84) < 0.25)
    off = make_scenario(*common, "sensing.rss.ap_beacons=false")
    t2, _, stamp2, _, _ = _leader_rss(monkeypatch, off)
    age = t2[t2 > 1.0, None] - stamp2[t2 > 1.0]
    assert age.max() > 4.0 and np.median(age) > 1.0  # statuses only


def test_a_silent_leader_sends_no_link_layer_beacons(
    monkeypatch: pytest.MonkeyPatch, make_scenario
) -> None:  # type: ignore[no-untyped-def]
    t, _, stamp, _, _ = _leader_rss(
        monkeypatch,
        make_scenario(
            "scenario.duration_s=20",
            "pingall.enabled=false",
            'faults.uav=[{id = "L12", kind = "silent", at_s = 5.0, until_s = 12.0}]',
        ),
    )
    # L12's followers (the last two) hear nothing of it while its radio is off (the estimate
    # ages, then is forgotten: NaN), then again
    quiet = (t > 5.5) & (t < 12.0)
    assert not np.any(stamp[quiet][:, -2:] >= 5.1)
    assert np.allclose(stamp[t > 12.5][:, -2:], t[t > 12.5, None])
    # columns: L12, F11, F12, F21, F22; L12 itself takes nothing in, F11 and F12 as before
    assert not np.any(stamp[quiet][:, 0] >= 5.1)
    assert np.allclose(stamp[quiet][:, 1:3], t[quiet, None])


def _overheard(monkeypatch: pytest.MonkeyPatch, scenario):  # type: ignore[no-untyped-def]
    """Run ``scenario``; return every overheard RSS sample as ``(receiver, sender, rss, true
    distance, listens)`` (``listens``: the receiver is tuned to a channel the sender uses)."""
    from simfc import comms, sensing

    rec: list[tuple[np.ndarray, ...]] = []
    real_over, real_update = comms.Comms._overheard, sensing.update_rss
    ctx: dict[str, object] = {}

    def update(kn, dst, src, rss, t, band, w):  # type: ignore[no-untyped-def]
        if "state" in ctx:
            st, topo = ctx["state"], ctx["topo"]
            d = np.linalg.norm(st.pos[dst] - st.pos[src], axis=1)  # type: ignore[attr-defined]
            mine = (topo.uplink_channel[src], topo.ap_channel[src])  # type: ignore[attr-defined]
            tuned = (topo.uplink_channel[dst], topo.ap_channel[dst])  # type: ignore[attr-defined]
            listens = np.zeros(len(dst), dtype=bool)
            for x in mine:
                for y in tuned:
                    listens |= (x == y) & (x >= 0)
            rec.append((dst.copy(), src.copy(), rss.copy(), d, listens))
        return real_update(kn, dst, src, rss, t, band, w)

    def over(self, dl, state, pi, pj):  # type: ignore[no-untyped-def]
        ctx.update(state=state, topo=self.topo)
        try:
            return real_over(self, dl, state, pi, pj)
        finally:
            del ctx["state"]

    monkeypatch.setattr(comms.sensing, "update_rss", update)
    monkeypatch.setattr(comms.Comms, "_overheard", over)
    simulate(scenario)
    if not rec:
        return None
    return tuple(np.concatenate([r[k] for r in rec]) for k in range(5))


def test_frames_for_others_give_rss_samples_to_those_on_the_channel(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``sensing.rss.overhear``: the UAVs tuned to a frame's channel, within the cutoff, take
    an RSS sample of its sender, unbiased with the scenario's shadowing; none without it."""
    from simfc import scenario
    from simfc.network.propagation import rss_dbm

    dense = ["scenario.duration_s=30", "swarm.shape=[5,3]"]
    got = _overheard(monkeypatch, scenario.load("line", dense))
    assert got is not None
    dst, src, rss, d, listens = got
    assert len(dst) > 500 and np.all(dst != src) and np.all(listens)
    from simfc import controllers
    from simfc.world import build_world

    params = build_world(scenario.load("line", dense)).params
    cutoff = controllers.spec("simfc").neighbor_radius(params)
    assert cutoff == pytest.approx(params.threat + 3.0 * 6.0)  # r_t + 3 (r1 + max(r1, 4 m))
    assert d.max() < cutoff  # the neighbour list's cutoff
    resid = rss - rss_dbm(d, -26.4, 2.0)  # all on 5 GHz cluster channels here
    assert abs(resid.mean()) < 0.25 and abs(resid.std() - 2.0) < 0.25
    off = _overheard(monkeypatch, scenario.load("line", [*dense, "sensing.rss.overhear=false"]))
    assert off is None

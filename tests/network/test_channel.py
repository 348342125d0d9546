"""The ``channel`` backend: airtime, link quality against an independent model, contention,
hidden terminals, channels, retries, queues, multi-hop timing, statistics and determinism."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from simfc.network import MsgKind
from simfc.network.channel import ChannelNetwork, Phy, per_logistic
from simfc.scenario import ChannelSection, RssSection
from simfc.swarm import initial_positions

from .helpers import T0, Runner, backbone, line_positions, messages, scenario

RSS = RssSection()
CH = ChannelSection()


def expected_delivery(d_m: float, band_A_dbm: float, attempts: int = 1) -> float:
    """The link model computed here, independently: log-distance path loss with Gaussian
    shadowing (averaged by Gauss-Hermite quadrature), SNR against the noise floor, the
    logistic packet error rate; ``attempts`` independent tries."""
    x, w = np.polynomial.hermite_e.hermegauss(60)
    rss = band_A_dbm - 10.0 * RSS.q * math.log10(d_m) + RSS.shadowing_sigma_db * x
    per = 1.0 / (1.0 + np.exp((rss - CH.noise_floor_dbm - CH.sinr_50_db) / CH.sinr_slope_db))
    mean_per = float(np.sum(w * per) / math.sqrt(2.0 * math.pi))
    return 1.0 - mean_per**attempts


def pair(d_m: float, **channel: object) -> tuple[Runner, np.ndarray]:
    """A leader (the root) and one follower ``d_m`` apart, at one altitude."""
    s, h = scenario({"shape": [1, 1]}, dict(channel))
    return Runner(s, h, seed=5), line_positions([0.0, d_m])


def ratio(r: Runner, ids: np.ndarray) -> float:
    return float(np.isin(ids, r.delivered_ids()).mean())


# --------------------------------------------------------------------------- the PHY


def test_airtime_is_80211_ofdm_at_6_mbps() -> None:
    phy = Phy.build(CH, RSS)
    # 64 B of UDP payload + 64 B of headers: 16 + 1024 + 6 bits -> 44 symbols of 24 bits
    assert phy.airtime(np.array([64]), 6e6)[0] == pytest.approx(20e-6 + 44 * 4e-6)
    # the ACK: 14 B -> 134 bits -> 6 symbols: 44 us, the textbook 802.11a value
    assert phy.ack_s == pytest.approx(44e-6)
    # at 54 Mb/s (216 bits per symbol) the same frame takes 5 symbols
    assert phy.airtime(np.array([64]), 54e6)[0] == pytest.approx(20e-6 + 5 * 4e-6)


def test_per_logistic_is_half_at_sinr_50_and_monotone() -> None:
    sinr = np.linspace(-10, 30, 81)
    per = per_logistic(sinr, 5.0, 1.0)
    assert per_logistic(np.array([5.0]), 5.0, 1.0)[0] == pytest.approx(0.5)
    assert np.all(np.diff(per) < 0)
    assert per[0] > 0.999999 and per[-1] < 1e-9


def test_carrier_sense_range_follows_the_path_loss_model() -> None:
    phy = Phy.build(CH, RSS)
    for band, A in ((0, RSS.A_2g4_dbm), (1, RSS.A_5g_dbm)):
        assert A - 10 * RSS.q * math.log10(phy.r_cs[band]) == pytest.approx(CH.cs_threshold_dbm)


# --------------------------------------------------------------------------- link quality


def test_delivery_falls_with_distance_as_the_path_loss_and_per_models_say() -> None:
    distances = [100.0, 1100.0, 1350.0, 1500.0, 1650.0, 1900.0, 4000.0]  # ~100 % to ~0.1 %
    measured = []
    for d in distances:
        r, pos = pair(d)
        ids = []
        for _ in range(80):
            tx = messages(r.t, [0] * 5, [[1]] * 5, broadcast=True, first_id=r.next_id)
            ids += tx.msg_id.tolist()
            r.next_id += tx.m
            r.step(pos, tx)
        got = ratio(r, np.asarray(ids))
        want = expected_delivery(d, RSS.A_5g_dbm)
        tol = 4.0 * math.sqrt(max(want * (1 - want), 1e-4) / len(ids)) + 0.01
        assert got == pytest.approx(want, abs=tol), (d, got, want)
        measured.append(got)
    assert measured[0] > 0.99 and measured[-1] < 0.01
    assert all(b <= a + 0.03 for a, b in itertools.pairwise(measured))


def test_delivered_rss_is_the_shadowed_path_loss_of_the_last_hop() -> None:
    r, pos = pair(100.0)
    for _ in range(100):
        r.send(pos, [0] * 4, [[1]] * 4, broadcast=True)
    rss = np.concatenate([d.rss_dbm for d in r.got])
    hop = np.concatenate([d.hop_src for d in r.got])
    assert len(rss) == 400
    assert np.all(hop == 0)
    mean = RSS.A_5g_dbm - 10 * RSS.q * 2.0
    assert rss.mean() == pytest.approx(mean, abs=0.4)
    assert rss.std() == pytest.approx(RSS.shadowing_sigma_db, rel=0.15)


def test_broadcast_has_no_retries_and_unicast_retries_improve_delivery() -> None:
    d = 1520.0  # about the 50 % point of a single attempt
    results = {}
    for name, bcast, retry in (("bcast", True, 7), ("uni0", False, 0), ("uni3", False, 3)):
        r, pos = pair(d, retry_limit=retry)
        ids = []
        for _ in range(100):
            tx = messages(r.t, [0] * 4, [[1]] * 4, broadcast=bcast, first_id=r.next_id)
            ids += tx.msg_id.tolist()
            r.next_id += tx.m
            r.step(pos, tx)
        results[name] = (ratio(r, np.asarray(ids)), r.stats())
    one = expected_delivery(d, RSS.A_5g_dbm)
    four = expected_delivery(d, RSS.A_5g_dbm, attempts=4)
    tol = 4.0 * math.sqrt(0.25 / 400) + 0.01
    assert results["bcast"][0] == pytest.approx(one, abs=tol)
    assert results["uni0"][0] == pytest.approx(one, abs=tol)
    assert results["uni3"][0] == pytest.approx(four, abs=tol)
    assert results["uni3"][0] > results["uni0"][0] + 0.2
    # a broadcast frame is sent once (so are the routing frames); lost unicasts are retried
    st = results["bcast"][1]
    assert st["attempts"] == st["frames_sent"]
    st = results["uni3"][1]
    assert st["attempts"] > st["frames_sent"]
    assert st["kinds"]["PING_REQUEST"]["lost"]["retry_exhausted"] > 0


# --------------------------------------------------------------------------- contention


def cluster(k: int, **channel: object) -> tuple[Runner, np.ndarray]:
    s, h = scenario({"shape": [1, k], "layer_altitude_m": [100.0, 90.0]}, dict(channel))
    pos = initial_positions(s.swarm, h, np.zeros(2), 0.0, 2.0, np.random.default_rng(0))
    return Runner(s, h, seed=2), pos


def beacon_storm(r: Runner, pos: np.ndarray, members: list[int], per: int, steps: int) -> float:
    """Every member broadcasts ``per`` beacons per period, at random instants, to the other
    members; delivery."""
    offered = delivered = 0
    rng = np.random.default_rng(1)
    for _ in range(steps):
        src = [m for m in members for _ in range(per)]
        dst = [[x for x in members if x != m] for m in src]
        d = r.send(pos, src, dst, broadcast=True, kind=int(MsgKind.BEACON), size=48, rng=rng)
        offered += sum(len(x) for x in dst)
        delivered += d.d
    r.idle(pos, 0.2)
    delivered += sum(d.d for d in r.got[-2:])
    return delivered / offered


def test_delivery_falls_with_the_number_of_contending_senders() -> None:
    light_r, pos = cluster(4)
    light = beacon_storm(light_r, pos, [1, 2, 3, 4], per=5, steps=40)
    heavy_r, pos = cluster(60)
    heavy = beacon_storm(heavy_r, pos, list(range(1, 61)), per=5, steps=10)
    # 60 senders at random instants keep the medium two-thirds busy: most frames wait and
    # meet other waiting senders in a backoff slot (the period's timeline, a clique)
    assert light > 0.97
    assert heavy < light - 0.05
    lc = light_r.stats()["kinds"]["BEACON"]["lost"]["collision"]
    hc = heavy_r.stats()["kinds"]["BEACON"]["lost"]["collision"]
    assert hc > 20 * max(lc, 1)


def two_clusters(channels: list[int]) -> tuple[Runner, np.ndarray, list[int], list[int]]:
    """Two leaders 60 m apart with eight followers each, on ``channels``."""
    k = 8
    uav = [{"id": "L1", "layer": 1}, {"id": "L2", "layer": 1, "follows": "L1"}]
    uav += [{"id": f"F{i}", "layer": 2, "follows": "L1"} for i in range(k)]
    uav += [{"id": f"G{i}", "layer": 2, "follows": "L2"} for i in range(k)]
    # one channel per cluster AP (the per-layer plan would put both on the layer's channel)
    s, h = scenario({"uav": uav}, {"cluster_channels": channels, "channel_plan": "per-cluster"})
    ang = 2 * np.pi * np.arange(k) / k
    ring = np.column_stack([10 * np.cos(ang), 10 * np.sin(ang), np.full(k, -10.0)])
    centre = np.array([[0.0, 0, 100], [60.0, 0, 100]])
    pos = np.vstack([centre, ring + centre[0], ring + centre[1]])
    a = list(range(2, 2 + k))
    b = list(range(2 + k, 2 + 2 * k))
    return Runner(s, h, seed=9), pos, a, b


def storm_two(r: Runner, pos: np.ndarray, a: list[int], b: list[int] | None) -> float:
    """Beacons at random instants in cluster A (and B when given); delivery ratio within A."""
    per, offered, got_a = 12, 0, 0
    rng = np.random.default_rng(1)
    ids_a: list[int] = []
    for _ in range(30):
        src = [m for m in a for _ in range(per)]
        dst = [[x for x in a if x != m] for m in src]
        if b is not None:
            src += [m for m in b for _ in range(per)]
            dst += [[x for x in b if x != m] for m in b for _ in range(per)]
        tx = messages(
            r.t, src, dst, broadcast=True, kind=int(MsgKind.BEACON), first_id=r.next_id, rng=rng
        )
        ids_a += tx.msg_id[: len(a) * per].tolist()
        offered += sum(len(x) for x in dst[: len(a) * per])
        r.next_id += tx.m
        r.step(pos, tx)
    r.idle(pos, 0.2)
    got = np.concatenate([d.msg_id for d in r.got])
    got_a = int(np.isin(got, ids_a).sum())
    return got_a / offered


def test_clusters_on_their_own_channels_do_not_interfere_but_sharing_one_does() -> None:
    alone = storm_two(*two_clusters([36, 40])[:3], None)
    r, pos, a, b = two_clusters([36, 40])
    separate = storm_two(r, pos, a, b)
    r, pos, a, b = two_clusters([36, 36])
    shared = storm_two(r, pos, a, b)
    assert separate == pytest.approx(alone, abs=0.02)
    assert shared < alone - 0.01  # twice the load on one medium: 4x the lost beacons


def test_hidden_terminals_collide_while_carrier_sensing_neighbours_defer() -> None:
    # A and B both send to R, 1000 m from each; A-B 2000 m apart (mean RSS -86 dBm, below
    # the -82 dBm carrier-sense threshold: hidden) or 1000 m apart (they hear each other)
    def run(b_xy: tuple[float, float]) -> tuple[float, dict[str, int]]:
        s, h = backbone(3)
        r = Runner(s, h, seed=4)
        pos = np.array([[0.0, 0, 100], [1000.0, 0, 100], [b_xy[0], b_xy[1], 100]])
        ids = []
        for _ in range(40):
            tx = messages(r.t, [0] * 20 + [2] * 20, [[1]] * 40, broadcast=True, first_id=r.next_id)
            ids += tx.msg_id[:20].tolist()
            r.next_id += tx.m
            r.step(pos, tx)
        r.idle(pos, 0.2)
        return ratio(r, np.asarray(ids)), r.stats()["kinds"]["PING_REQUEST"]["lost"]

    hidden, lost_h = run((2000.0, 0.0))
    sensed, lost_s = run((500.0, 866.0))
    assert sensed > 0.95
    assert hidden < sensed - 0.05
    assert lost_h["collision"] > 5 * max(lost_s["collision"], 1)
    assert lost_h["collision"] > lost_h["per_error"]


def test_routing_traffic_loads_the_backbone_channel() -> None:
    def run(hello_s: float) -> tuple[float, float]:
        s, h = backbone(6, {"hello_s": hello_s, "neighbor_hold_s": 3 * hello_s})
        r = Runner(s, h, seed=1)
        pos = line_positions([0, 50, 100, 150, 200, 250])
        ids = []
        for _ in range(50):
            tx = messages(r.t, [0] * 5, [[5]] * 5, broadcast=True, first_id=r.next_id)
            ids += tx.msg_id.tolist()
            r.next_id += tx.m
            r.step(pos, tx)
        st = r.stats()
        return ratio(r, np.asarray(ids)), st["channel_airtime_fraction"]["1"]

    calm, air_calm = run(2.0)
    busy, air_busy = run(0.0015)  # each node: a HELLO every 1.5 ms, ~15 % of the air
    assert air_busy > air_calm + 0.5
    assert busy < calm - 0.05


# --------------------------------------------------------------------------- queues


def test_queue_overflow_drops_what_the_channel_cannot_carry() -> None:
    r, pos = pair(20.0)
    n_msg = 400
    r.send(pos, [0] * n_msg, [[1]] * n_msg, size=1400, spread=False)
    r.idle(pos, 3.0)
    st = r.stats()["kinds"]["PING_REQUEST"]
    phy = Phy.build(CH, RSS)
    frame = phy.difs + 7.5 * phy.slot + phy.airtime(np.array([1400]), 6e6)[0]
    frame += phy.sifs + phy.ack_s
    fits = T0 / frame  # frames the channel carries in the period
    want = n_msg - fits - CH.queue_packets
    assert st["lost"]["queue_drop"] == pytest.approx(want, abs=6)
    assert st["delivered"] + st["lost"]["queue_drop"] + st["lost"]["retry_exhausted"] == n_msg
    # what waited was sent in later periods
    late = [d for d in r.got[1:] if d.d]
    assert sum(d.d for d in late) >= CH.queue_packets - 2
    assert all(np.all(d.t_arrive >= T0) for d in late)


def test_frames_older_than_the_msdu_lifetime_are_discarded() -> None:
    n_msg = 400
    phy = Phy.build(CH, RSS)
    frame = phy.difs + 7.5 * phy.slot + phy.airtime(np.array([1400]), 6e6)[0]
    frame += phy.sifs + phy.ack_s
    fits = T0 / frame  # frames the channel carries in a period
    for life_ms, want in ((524.288, 6 * fits), (0.0, n_msg)):
        s, h = scenario({"shape": [1, 1]}, {"queue_packets": 1000, "msdu_lifetime_ms": life_ms})
        r = Runner(s, h, seed=5)
        pos = line_positions([0.0, 20.0])
        r.send(pos, [0] * n_msg, [[1]] * n_msg, size=1400, spread=False)
        r.idle(pos, 2.0)
        st = r.stats()["kinds"]["PING_REQUEST"]
        # 0.524 s: what six periods carried went out, the rest was discarded at 0.6 s
        assert st["delivered"] == pytest.approx(want, abs=6)
        assert st["delivered"] + st["lost"]["queue_drop"] + st["lost"]["retry_exhausted"] == n_msg
        late = max(float(d.t_arrive.max()) for d in r.got if d.d)
        assert late <= (0.6 + frame if life_ms else n_msg / fits * T0 + 0.1)


def test_a_light_load_is_not_dropped() -> None:
    r, pos = pair(20.0)
    r.send(pos, [0] * 20, [[1]] * 20, size=1400, spread=False)
    r.idle(pos, 0.5)
    st = r.stats()["kinds"]["PING_REQUEST"]
    assert st["lost"]["queue_drop"] == 0
    assert st["delivered"] == 20


def test_busy_ratio_is_the_carrier_sense_neighbourhoods_offered_load() -> None:
    # six followers of one AP, each a 48-byte beacon a period: each radio's busy ratio is
    # six frames' DIFS + mean backoff + airtime per period (a clique), computed here
    r, pos = cluster(6)
    senders = [1, 2, 3, 4, 5]
    for _ in range(80):  # 8 s: the 1 s average has settled (0.9 ** 80 of the start is left)
        r.send(pos, senders, [[x for x in range(1, 7) if x != m] for m in senders],
               broadcast=True, kind=int(MsgKind.BEACON), size=48)  # fmt: skip
    phy = Phy.build(CH, RSS)
    access = phy.difs + 0.5 * CH.cw_min * phy.slot + phy.airtime(np.array([48]), 6e6)[0]
    busy = r.net.busy_ratio()  # type: ignore[attr-defined]
    want = len(senders) * access / T0
    assert busy[senders] == pytest.approx(want, rel=1e-3)
    # the silent sixth measures the same channel (the mean of those who sent); the leader's
    # uplink is the backbone channel, which carries only the routing protocol's HELLOs
    assert busy[6] == pytest.approx(want, rel=1e-3)
    assert busy[0] < 0.01 * want
    # quiet for 3 s: the average decays by 0.9 a period
    r.idle(pos, 3.0)
    assert r.net.busy_ratio()[1] == pytest.approx(want * 0.9**30, rel=1e-3)  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- multi-hop


def two_cells(plan: str = "per-cluster") -> tuple[Runner, np.ndarray]:
    """L11 - L12 on the backbone (100 m), each with one follower 15 m below-side; the two
    clusters on channels 36 and 40 (``per-cluster``) or both on 36 (``per-layer``)."""
    s, h = scenario({"shape": [2, 1]}, {"channel_plan": plan})
    # ids: L11, L12, F11, F21
    pos = np.array([[0.0, 0, 100], [100.0, 0, 100], [0.0, 15, 90], [100.0, 15, 90]])
    return Runner(s, h, seed=6), pos


def test_multi_hop_delay_exceeds_one_hop_delay() -> None:
    r, pos = two_cells()
    r.idle(pos, 15.0)  # the backbone routing converges
    start = r.next_id
    for _ in range(100):
        r.send(pos, [2, 0], [[3], [2]])  # F11 -> F21 (3 hops), L11 -> F11 (1 hop)
    r.idle(pos, 0.5)
    delay: dict[int, list[float]] = {0: [], 1: []}
    for d in r.got:
        for mid, ta in zip(d.msg_id.tolist(), d.t_arrive.tolist(), strict=True):
            delay[(mid - start) % 2].append(ta - r.sent_at[mid])
    assert len(delay[0]) > 95 and len(delay[1]) > 95
    multi, one = np.mean(delay[0]), np.mean(delay[1])
    assert one > 0.0
    assert multi > 2.5 * one


def test_a_packet_arriving_after_the_period_comes_out_of_a_later_step() -> None:
    r, pos = two_cells()
    r.idle(pos, 15.0)
    t0 = r.t
    tx = messages(t0, [2], [[3]], first_id=r.next_id, spread=False)
    tx = type(tx)(**{**tx.__dict__, "t_sent": tx.t_sent + T0 - 2e-4})  # at the period's end
    first = r.step(pos, tx)
    second = r.step(pos)
    assert first.d == 0
    assert second.d == 1
    assert t0 + T0 <= second.t_arrive[0] < t0 + 2 * T0
    assert second.hop_src[0] == 1  # the last hop: L12 -> F21


def test_a_broadcast_reaches_only_one_hop_link_partners() -> None:
    r, pos = two_cells()
    d = r.send(pos, [2], [[3, 0]], broadcast=True)  # F11 to F21 (another cluster) and L11
    assert d.dst.tolist() == [0]
    assert r.stats()["kinds"]["PING_REQUEST"]["lost"]["no_route"] == 1


def test_a_broadcast_is_heard_by_every_radio_on_its_channel() -> None:
    """With one channel per layer, F21 (another cluster's station on F11's channel) takes in
    F11's broadcast frame; the backbone's L12, on 2.4 GHz with its AP on the same 5 GHz
    channel, hears it through its AP radio."""
    r, pos = two_cells("per-layer")
    d = r.send(pos, [2], [[3, 0, 1]], broadcast=True)  # F11 to F21, L11 and L12
    assert sorted(d.dst.tolist()) == [0, 1, 3]
    assert r.stats()["kinds"]["PING_REQUEST"]["lost"]["no_route"] == 0


# --------------------------------------------------------------------------- statistics


def test_routing_packets_are_counted_apart() -> None:
    s, h = backbone(3)
    r = Runner(s, h, seed=1)
    pos = line_positions([0, 500, 1000])
    r.idle(pos, 20.0)
    st = r.stats()
    rt = st["routing"]
    assert st["offered"] == 0 and st["delivered"] == 0 and st["kinds"] == {}
    assert rt["hello"] == pytest.approx(3 * 20 / CH.hello_s, abs=3)
    assert rt["tc"] == pytest.approx(3 * 20 / CH.tc_s, abs=3)
    assert st["routing_packets"] == rt["hello"] + rt["tc"] + rt["tc_relayed"]
    assert st["routing_bytes"] == CH.hello_bytes * rt["hello"] + CH.tc_bytes * (
        rt["tc"] + rt["tc_relayed"]
    )
    assert st["frames_sent"] == st["routing_packets"]
    assert rt["symmetric_links"] == 3  # everyone hears everyone at <= 1000 m
    # traffic on top: counted per kind, not as routing
    r.send(pos, [0], [[2]])
    r.idle(pos, 0.2)
    st2 = r.stats()
    assert st2["kinds"]["PING_REQUEST"]["offered"] == 1
    assert st2["frames_sent"] > st2["routing_packets"]


def test_stats_per_kind_and_channel() -> None:
    r, pos = two_cells()
    r.idle(pos, 15.0)
    for _ in range(50):
        r.send(pos, [2, 0], [[3], [2, 3]], broadcast=False)
    r.idle(pos, 0.5)
    st = r.stats()
    k = st["kinds"]["PING_REQUEST"]
    assert k["offered"] == 150
    assert k["delivered"] + sum(k["lost"].values()) == 150
    assert 0 < k["delay_mean_s"] <= k["delay_p95_s"] * 1.2
    assert set(st["lost"]) == {
        "per_error",
        "collision",
        "queue_drop",
        "no_route",
        "retry_exhausted",
    }
    assert set(st["channel_busy_fraction"]) == {"1", "36", "40"}
    assert all(0.0 <= v <= 1.0 for v in st["channel_busy_fraction"].values())
    assert st["channel_airtime_fraction"]["1"] > 0 and st["channel_airtime_fraction"]["36"] > 0


def test_same_seed_same_output_other_seed_other_output() -> None:
    def run(seed: int) -> tuple[list[np.ndarray], dict[str, object]]:
        s, h = scenario({"shape": [3, 3]})
        r = Runner(s, h, seed=seed)
        rng = np.random.default_rng(0)
        pos = initial_positions(s.swarm, h, np.zeros(2), 0.0, 2.0, rng)
        for _ in range(80):
            a = rng.integers(0, h.n, 6)
            b = (a + 1 + rng.integers(0, h.n - 1, 6)) % h.n
            r.send(pos, a.tolist(), [[int(x)] for x in b])
            r.send(pos, [3, 4, 5], [[4, 5], [3, 5], [3, 4]], broadcast=True, size=1400)
        out = [
            np.concatenate([getattr(d, f) for d in r.got])
            for f in ("msg_id", "dst", "t_arrive", "rss_dbm")
        ]
        return out, r.stats()

    a, sa = run(1)
    b, sb = run(1)
    c, _ = run(2)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert sa == sb
    assert any(len(x) != len(y) or not np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_factory_builds_the_default_backend() -> None:
    from simfc.network import get

    s, h = scenario({"shape": [1, 1]})
    assert s.network.backend == "channel"
    assert isinstance(get("channel")(s, h, np.random.default_rng(0)), ChannelNetwork)


def test_a_broadcast_nobody_is_meant_to_hear_still_takes_airtime() -> None:
    r, pos = pair(20.0)
    r.send(pos, [0] * 10, [[]] * 10, broadcast=True, size=1000)
    st = r.stats()
    assert st["offered"] == 0
    assert st["frames_sent"] - st["routing_packets"] == 10
    phy = Phy.build(CH, RSS)
    want = 10 * phy.airtime(np.array([1000]), 6e6)[0] / T0
    assert st["channel_airtime_fraction"]["36"] == pytest.approx(want, rel=1e-6)


def test_frames_that_start_in_the_same_slot_collide_and_their_senders_are_deaf() -> None:
    """Backbone UAVs 0, 1, 2 in a row (50 m apart, all in carrier-sense range). 0 and 2
    broadcast to everyone at the same instant: on an idle medium neither backs off, so 1 hears
    two equal signals (lost) and 0 and 2 are transmitting while the other's frame goes by (half
    duplex). A slot apart or more, the later one defers and all four receptions succeed; with
    ``synchronous_starts = false`` the model spreads them like any other load."""

    def run(gap_s: float, **channel: object) -> tuple[float, float]:
        s, h = backbone(3, dict(channel))
        r = Runner(s, h, seed=4)
        pos = line_positions([0.0, 50.0, 100.0])
        r.idle(pos, 0.5)
        ids: list[int] = []
        for _ in range(20):
            tx = messages(r.t, [0, 2], [[1, 2], [0, 1]], broadcast=True, first_id=r.next_id,
                          spread=False)  # fmt: skip
            tx.t_sent[1] += gap_s
            ids += tx.msg_id.tolist()
            r.next_id += tx.m
            r.step(pos, tx)
        r.idle(pos, 0.2)
        got = r.delivered_pairs()
        want = [(i, d) for i in ids for d in ((1, 2) if i % 2 == ids[0] % 2 else (0, 1))]
        deaf = [w for w in want if w[1] != 1]  # 0 hears 2 and 2 hears 0 while sending
        return float(np.mean([w in got for w in want])), float(np.mean([w in got for w in deaf]))

    together, deaf = run(0.0)
    assert deaf == 0.0
    assert together < 0.05  # 1 decodes one of two equal signals only on a lucky fade
    apart, _ = run(1e-3)
    assert apart > 0.95
    slot_later, _ = run(CH.slot_us * 1.01e-6)
    assert slot_later > 0.95
    spread, _ = run(0.0, synchronous_starts=False)
    assert spread > 0.9


def test_deferral_collisions_follow_the_period_timeline_of_a_clique() -> None:
    """Hand-worked timeline: one medium, frames served in order of readiness. A is ready at 0
    and goes at once; B (another UAV) and C (a third) become ready while A is on the air, so
    both wait, and when A finishes B starts with C still waiting: B meets one contender; C
    starts after B with nobody waiting; D is ready long after and goes at once. A frame queued
    behind its own interface's frame waits but has no other contender. A group spread wider
    than carrier-sense range is left to the mean field (NaN)."""
    from simfc.network.channel.mac import deferral_collisions

    phy = Phy.build(CH, RSS)
    tau = 2.0 / (CH.cw_min + 2.0)
    acc = 300e-6
    xyz = (np.array([0.0, 10, 20, 30, 5000]), np.zeros(5), np.full(5, 100.0))
    node = np.array([0, 1, 2, 3, 0, 0, 4])
    key = node.copy()  # one interface per UAV, one group
    ready = np.array([0.0, 100e-6, 200e-6, 5e-3, 6e-3, 6.1e-3, 7e-3])
    group = np.zeros(7, dtype=np.int64)
    band = np.zeros(7, dtype=np.int64)
    seq = np.arange(7)
    access = np.full(7, acc)
    # the 5000 m UAV breaks the clique: the mean field
    p = deferral_collisions(phy, CH, xyz, node, group, band, key, ready, seq, access, 0.0)
    assert np.all(np.isnan(p))
    keep = np.arange(6)  # without it: a clique
    p = deferral_collisions(
        phy, CH, xyz, node[keep], group[:6], band[:6], key[keep], ready[keep], seq[:6],
        access[:6], 0.0,
    )  # fmt: skip
    # A: at once; B: waits, C still waiting; C: waits, nobody left; D: at once;
    # A's second frame (6.0 ms) at once, its third (6.1 ms) waits behind its own: no contender
    assert p.tolist() == pytest.approx([0.0, tau, 0.0, 0.0, 0.0, 0.0])
    # two groups (another run or channel) never contend with each other
    g2 = np.array([0, 1, 0, 1, 0, 1])
    p = deferral_collisions(
        phy, CH, xyz, node[keep], g2, band[:6], key[keep] + 10 * g2, ready[keep], seq[:6],
        access[:6], 0.0,
    )  # fmt: skip
    assert np.all(p == 0.0)


def test_waiting_frames_count_distinct_other_interfaces() -> None:
    """The deferral count (``mac.deferral_collisions``): for a frame k waiting until frame
    hi - 1, the distinct interfaces other than k's own among frames k+1 .. hi-1, by the
    previous/next-occurrence trick, against a brute-force count over random keys."""
    from simfc.network.channel.mac import distinct_others

    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(2, 60))
        ko = rng.integers(0, int(rng.integers(1, 20)), n)
        k = np.sort(rng.choice(n, int(rng.integers(1, n)), replace=False))
        hi = np.minimum(n, k + 1 + rng.integers(0, n, len(k)))
        windows = zip(k, hi, strict=True)
        brute = [len(set(ko[a + 1 : b].tolist()) - {int(ko[a])}) for a, b in windows]
        np.testing.assert_array_equal(distinct_others(ko, k, hi), brute)

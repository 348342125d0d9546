"""The ``ns3`` backend: packet-level 802.11 + OLSR on ns-3 (needs ``pip install 'simfc[ns3]'``).

ns-3 has one global simulator, so every test closes its backend (``with``). ns-3 is imported on
first use (about 8 s, once per process), not at collection.
"""

from __future__ import annotations

import hashlib
import importlib
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from simfc import network
from simfc import scenario as sc
from simfc.errors import InputError
from simfc.network import check_backend
from simfc.network.base import Deliveries, MsgKind, Transmissions
from simfc.network.propagation import rss_dbm
from simfc.network.topology import RadioTopology
from simfc.swarm import Hierarchy, build_hierarchy
from simfc.world import build_world, initial_state

pytestmark = pytest.mark.ns3

T0 = 0.1
# these tests hand the backend a period's messages at one instant, as the loop does before its
# departure jitter (network.send_jitter_s): the backend applies the same jitter itself
HOST_JITTER_S = 2e-3


@pytest.fixture(scope="module")
def ns3mod() -> Any:
    """The backend module (imports ns-3)."""
    return importlib.import_module("simfc.network.ns3")


def _explicit(uavs: list[dict[str, Any]], **sections: Any) -> tuple[sc.Scenario, Hierarchy]:
    raw: dict[str, Any] = {
        "swarm": {"uav": uavs},
        "trajectory": {"kind": "line", "length_m": 100.0},
        "sensing": {"rss": {"shadowing_sigma_db": 0.0}},
    }
    raw.update(sections)
    s = sc.validate(raw)
    return s, build_hierarchy(s.swarm)


def _line9(*overrides: str) -> tuple[sc.Scenario, Hierarchy, np.ndarray]:
    s = sc.load("line", list(overrides))
    world = build_world(s)
    return s, world.hierarchy, initial_state(world).pos


class _Ids:
    def __init__(self) -> None:
        self.next = 0

    def take(self, m: int) -> np.ndarray:
        out = np.arange(self.next, self.next + m, dtype=np.int64)
        self.next += m
        return out


def _unicasts(ids: _Ids, t: float, src: Any, dst: Any, kind: MsgKind) -> Transmissions:
    src = np.atleast_1d(np.asarray(src, dtype=np.int64))
    dst = np.atleast_1d(np.asarray(dst, dtype=np.int64))
    m = len(src)
    return Transmissions(
        msg_id=ids.take(m),
        src=src,
        kind=np.full(m, int(kind), dtype=np.int64),
        size_bytes=np.full(m, 64, dtype=np.int64),
        t_sent=np.full(m, t),
        broadcast=np.zeros(m, dtype=bool),
        rx_msg=np.arange(m, dtype=np.int64),
        rx_dst=dst,
    )


def _broadcast(ids: _Ids, t: float, src: int, dst: Any, kind: MsgKind) -> Transmissions:
    dst = np.asarray(dst, dtype=np.int64)
    return Transmissions(
        msg_id=ids.take(1),
        src=np.array([src], dtype=np.int64),
        kind=np.array([int(kind)], dtype=np.int64),
        size_bytes=np.array([48], dtype=np.int64),
        t_sent=np.array([t]),
        broadcast=np.array([True]),
        rx_msg=np.zeros(len(dst), dtype=np.int64),
        rx_dst=dst,
    )


def _cat(d: list[Deliveries]) -> Deliveries:
    return Deliveries(
        msg_id=np.concatenate([x.msg_id for x in d]) if d else np.zeros(0, dtype=np.int64),
        dst=np.concatenate([x.dst for x in d]) if d else np.zeros(0, dtype=np.int64),
        t_arrive=np.concatenate([x.t_arrive for x in d]) if d else np.zeros(0),
        hop_src=np.concatenate([x.hop_src for x in d]) if d else np.zeros(0, dtype=np.int64),
        rss_dbm=np.concatenate([x.rss_dbm for x in d]) if d else np.zeros(0),
    )


def _mixed_load(n: int, parent: np.ndarray, backbone: np.ndarray, seed: int) -> Iterator[Any]:
    """Per step: pings between random pairs, leader status broadcasts, follower beacons."""
    rng = np.random.default_rng(seed)
    ids = _Ids()
    k = 0
    while True:
        t = k * T0
        parts = []
        a = rng.integers(0, n, 6)
        b = rng.integers(0, n, 6)
        parts.append(_unicasts(ids, t + 0.05 * rng.random(), a, b, MsgKind.PING_REQUEST))
        lead = int(rng.integers(0, n))
        kids = np.flatnonzero(parent == lead)
        if len(kids):
            parts.append(_broadcast(ids, t, lead, kids, MsgKind.STATUS))
        f = int(rng.integers(1, n))
        cell = (
            np.flatnonzero(backbone)
            if backbone[f]
            else np.r_[parent[f], np.flatnonzero((parent == parent[f]) & ~backbone)]
        )
        parts.append(_broadcast(ids, t, f, cell[cell != f], MsgKind.BEACON))
        yield t, Transmissions.concat(parts)
        k += 1


def _run(
    ns3mod: Any,
    s: sc.Scenario,
    h: Hierarchy,
    pos0: np.ndarray,
    steps: int,
    load: Iterator[Any],
    velocity: np.ndarray | None = None,
    **kw: Any,
) -> tuple[list[Transmissions], list[Deliveries], list[float], dict[str, Any]]:
    txs, dls, ts = [], [], []
    vel = np.zeros(3) if velocity is None else velocity
    kw.setdefault("send_jitter_s", HOST_JITTER_S)
    with ns3mod.NS3Network(s, h, np.random.default_rng(s.scenario.seed), **kw) as net:
        for _ in range(steps):
            t, tx = next(load)
            txs.append(tx)
            ts.append(t)
            dls.append(net.step(t, T0, pos0 + vel * t, tx))
        stats = net.stats()
    return txs, dls, ts, stats


def _digest(d: Deliveries) -> str:
    h = hashlib.sha256()
    for a in (d.msg_id, d.dst, d.t_arrive, d.hop_src, d.rss_dbm):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------- plan (no ns-3 run)


def test_address_plan_of_the_paper_swarm(ns3mod: Any) -> None:
    s, h, _ = _line9()
    plan = ns3mod.plan_addresses(RadioTopology.build(h, s.network.channel))
    ip = ns3mod.ip_str
    assert [ip(a) for a in plan.up_addr[:3]] == ["10.0.0.1", "10.0.0.2", "10.0.0.3"]
    assert [ip(a) for a in plan.ap_addr[:3]] == ["10.1.0.1", "10.2.0.1", "10.3.0.1"]
    assert [ip(a) for a in plan.up_addr[3:5]] == ["10.1.0.2", "10.1.0.3"]  # F11, F12
    assert (plan.ap_addr[3:] == 0).all() and (plan.ap_channel[3:] == -1).all()
    # stations: a default route to their AP; layer 1 announces its cluster by HNA
    assert {(int(r[0]), ip(r[3]), int(r[4])) for r in plan.routes} == {
        (i, ip(plan.ap_addr[h.parent[i]]), 1) for i in range(3, 9)
    }
    assert sorted((int(a[0]), ip(a[1])) for a in plan.hna) == [
        (0, "10.1.0.0"),
        (1, "10.2.0.0"),
        (2, "10.3.0.0"),
    ]


def test_address_plan_routes_a_deeper_hierarchy_down_the_tree(ns3mod: Any) -> None:
    s, h = _explicit(
        [
            {"id": "L11", "layer": 1},
            {"id": "F11", "layer": 2, "follows": "L11"},
            {"id": "F111", "layer": 3, "follows": "F11"},
            {"id": "F1111", "layer": 4, "follows": "F111"},
        ]
    )
    plan = ns3mod.plan_addresses(RadioTopology.build(h, s.network.channel))
    ip = ns3mod.ip_str
    routes = {(int(r[0]), ip(r[1]), ip(r[3]), int(r[4])) for r in plan.routes}
    # F111's subnet (10.3/16): via F111 at F11, via F11 at L11; announced by L11
    assert (1, "10.3.0.0", ip(plan.up_addr[2]), 2) in routes
    assert (0, "10.3.0.0", ip(plan.up_addr[1]), 2) in routes
    assert (0, "10.2.0.0", ip(plan.up_addr[1]), 2) in routes
    assert sorted(ip(a[1]) for a in plan.hna) == ["10.1.0.0", "10.2.0.0", "10.3.0.0"]
    assert ip(plan.up_addr[3]) == "10.3.0.2"


def test_parameters_put_the_mean_rss_at_one_metre_on_A(ns3mod: Any) -> None:
    s = sc.load("line")
    p = ns3mod.ns3_parameters(s.network.channel, s.sensing.rss, 1)
    assert p["txPower24"] - p["refLoss24"] == pytest.approx(s.sensing.rss.A_2g4_dbm)
    assert p["txPower5"] - p["refLoss5"] == pytest.approx(s.sensing.rss.A_5g_dbm)
    assert p["exponent"] == s.sensing.rss.q
    assert p["mode24"] == "ErpOfdmRate6Mbps" and p["mode5"] == "OfdmRate6Mbps"
    assert p["txPower24"] == pytest.approx(20.0, abs=0.5)  # a 100 mW radio


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("network.channel.rate_5g_mbps=7.0", "network.channel.rate_5g_mbps"),
        ("network.channel.backbone_channel=14", "network.channel.backbone_channel"),
        ("network.channel.cluster_channels=[36, 37]", "network.channel.cluster_channels.1"),
    ],
)
def test_parameters_refuse_what_ns3_cannot_do(ns3mod: Any, override: str, field: str) -> None:
    with pytest.raises(InputError) as err:
        s = sc.load("line", [override])  # the schema refuses a channel that does not exist
        ns3mod.ns3_parameters(s.network.channel, s.sensing.rss, 1)
    assert err.value.field == field


# --------------------------------------------------------------------------- behaviour


def test_a_link_broken_by_distance_stops_deliveries_and_comes_back(ns3mod: Any) -> None:
    s, h = _explicit([{"id": "L11", "layer": 1}, {"id": "F11", "layer": 2, "follows": "L11"}])
    ids = _Ids()
    got: dict[str, int] = {"near": 0, "far": 0, "back": 0}
    offered = dict.fromkeys(got, 0)
    with ns3mod.NS3Network(s, h, np.random.default_rng(0), send_jitter_s=HOST_JITTER_S) as net:
        for k in range(300):
            t = k * T0
            phase = "near" if t < 10 else ("far" if t < 20 else "back")
            x = 1500.0 if phase == "far" else 20.0  # 5 GHz range is ~600 m
            pos = np.array([[0.0, 0.0, 100.0], [x, 0.0, 90.0]])
            tx = Transmissions.concat(
                [
                    _broadcast(ids, t, 0, [1], MsgKind.STATUS),
                    _unicasts(ids, t, 1, 0, MsgKind.LOCATION),
                ]
            )
            d = net.step(t, T0, pos, tx)
            # what left before the move may still land; re-association takes a beacon or two
            counted = {"near": True, "far": t >= 10.5, "back": t >= 22.0}[phase]
            if counted:
                offered[phase] += 2
                got[phase] += d.d
            if phase == "far" and t > 12:
                assert not net.associated(1)  # the station lost its AP
        stats = net.stats()
    assert got["near"] == offered["near"]
    assert got["far"] == 0
    assert got["back"] == offered["back"]
    assert stats["drops"]["mac_reached_retry_limit"] > 0  # unicasts gave up


def test_olsr_routes_over_two_backbone_hops_after_the_warmup_not_before(ns3mod: Any) -> None:
    s, h = _explicit(
        [
            {"id": "A", "layer": 1},
            {"id": "B", "layer": 1, "follows": "A"},
            {"id": "C", "layer": 1, "follows": "A"},
        ]
    )
    # 2.4 GHz range is ~1260 m (RSS -82 dBm): A-B and B-C in range, A-C (1600 m) not
    pos = np.array([[0.0, 0.0, 100.0], [800.0, 0.0, 100.0], [1600.0, 0.0, 100.0]])

    def ping(warmup_s: float) -> tuple[Deliveries, dict[str, Any], list[int]]:
        ids = _Ids()
        out = []
        with ns3mod.NS3Network(
            s, h, np.random.default_rng(0), warmup_s=warmup_s, send_jitter_s=HOST_JITTER_S
        ) as net:
            out.append(
                net.step(0.0, T0, pos, _unicasts(ids, 0.0, [0, 2], [2, 0], MsgKind.PING_REQUEST))
            )
            for k in range(1, 10):
                out.append(net.step(k * T0, T0, pos, Transmissions()))
            return _cat(out), net.stats(), [net.olsr_routes(i) for i in range(3)]

    d, stats, routes = ping(0.0)  # at OLSR's start: no route yet
    assert d.d == 0
    assert routes == [0, 0, 0]
    d, stats, routes = ping(ns3mod.default_warmup_s(s.network.channel))
    assert routes == [2, 2, 2]
    assert sorted(d.dst.tolist()) == [0, 2]
    assert (d.hop_src == 1).all()  # relayed by B
    expected = rss_dbm(np.array([800.0]), s.sensing.rss.A_2g4_dbm, s.sensing.rss.q)[0]
    np.testing.assert_allclose(d.rss_dbm, expected, atol=0.01)  # no shadowing here
    assert stats["routing_packets"] > 0 and stats["routing_bytes"] > 0


def test_broadcasts_reach_the_cluster_through_the_ap(ns3mod: Any) -> None:
    s, h, pos = _line9("sensing.rss.shadowing_sigma_db=0.0")
    ids = _Ids()
    L11, F11, F12 = h.index("L11"), h.index("F11"), h.index("F12")
    L12, L13 = h.index("L12"), h.index("L13")
    out = []
    with ns3mod.NS3Network(s, h, np.random.default_rng(0), send_jitter_s=HOST_JITTER_S) as net:
        tx = Transmissions.concat(
            [
                # the root's status: its followers on its AP, L12 and L13 on the backbone
                _broadcast(ids, 0.0, L11, [F11, F12, L12, L13], MsgKind.STATUS),
                _broadcast(ids, 0.05, F11, [L11, F12], MsgKind.BEACON),  # F11's cell
            ]
        )
        out.append(net.step(0.0, T0, pos, tx))
        out.append(net.step(T0, T0, pos, Transmissions()))
    d = _cat(out)
    got = {(int(m), int(r)): int(hop) for m, r, hop in zip(d.msg_id, d.dst, d.hop_src, strict=True)}
    assert got == {
        (0, F11): L11,
        (0, F12): L11,
        (0, L12): L11,
        (0, L13): L11,
        (1, L11): F11,  # the AP hears its station
        (1, F12): L11,  # a sibling hears the AP's relay of it
    }
    dist = np.linalg.norm(pos[d.hop_src] - pos[d.dst], axis=1)
    backbone_link = (h.layer[d.dst] == 1) & (h.layer[d.hop_src] == 1)
    A = np.where(backbone_link, s.sensing.rss.A_2g4_dbm, s.sensing.rss.A_5g_dbm)
    np.testing.assert_allclose(d.rss_dbm, rss_dbm(dist, A, s.sensing.rss.q), atol=0.01)


def test_a_deeper_hierarchy_is_routed_across_the_backbone(ns3mod: Any) -> None:
    s, h = _explicit(
        [
            {"id": "L11", "layer": 1},
            {"id": "L12", "layer": 1, "follows": "L11"},
            {"id": "F11", "layer": 2, "follows": "L11"},
            {"id": "F111", "layer": 3, "follows": "F11"},
            {"id": "F21", "layer": 2, "follows": "L12"},
            {"id": "F211", "layer": 3, "follows": "F21"},
        ]
    )
    pos = np.array(
        [[0, 0, 100], [0, 40, 100], [20, 0, 90], [40, 0, 80], [20, 40, 90], [40, 40, 80.0]]
    )
    ids = _Ids()
    a, b = h.index("F111"), h.index("F211")
    pairs = [(a, b), (b, a), (a, h.index("L12")), (h.index("F11"), b), (a, h.index("F11"))]
    src, dst = zip(*pairs, strict=True)
    out = []
    with ns3mod.NS3Network(s, h, np.random.default_rng(0), send_jitter_s=HOST_JITTER_S) as net:
        out.append(net.step(0.0, T0, pos, _unicasts(ids, 0.0, src, dst, MsgKind.PING_REQUEST)))
        for k in range(1, 5):
            out.append(net.step(k * T0, T0, pos, Transmissions()))
    d = _cat(out)
    assert sorted(zip(d.msg_id.tolist(), d.dst.tolist(), strict=True)) == [
        (m, r) for m, r in enumerate(dst)
    ]
    # the last hop into a layer-3 UAV is its own leader's AP
    assert d.hop_src[d.dst == b].tolist() == [h.index("F21"), h.index("F21")]


def test_a_message_to_oneself_is_delivered_at_once(ns3mod: Any) -> None:
    s, h, pos = _line9()
    ids = _Ids()
    with ns3mod.NS3Network(s, h, np.random.default_rng(0), send_jitter_s=HOST_JITTER_S) as net:
        d = net.step(0.0, T0, pos, _unicasts(ids, 0.03, 4, 4, MsgKind.LOCATION))
    assert d.msg_id.tolist() == [0] and d.dst.tolist() == [4] and d.hop_src.tolist() == [4]
    assert d.t_arrive.tolist() == [0.03] and np.isfinite(d.rss_dbm).all()


# --------------------------------------------------------------------------- invariants


def test_conformance(ns3mod: Any) -> None:
    summary = check_backend("ns3")
    ratio = {k: summary["delivered"].get(k, 0) / summary["offered"][k] for k in summary["offered"]}
    for kind in ("STATUS", "LOCATION", "PING_REQUEST"):
        assert ratio[kind] > 0.9, kind
    # a third of the beacons' receivers are in another radio cell (a station's beacon to a
    # layer-1 sibling of its leader, and back): one-hop broadcasts do not reach them
    assert ratio["BEACON"] > 0.6
    assert summary["stats"]["backend"] == "ns3"
    assert summary["stats"]["rss_fallback"] == 0  # every RSS came from a sniffed frame


def test_two_builds_in_a_row_give_identical_deliveries(ns3mod: Any) -> None:
    s, h, pos = _line9()
    bb = h.layer == 1
    vel = np.array([10.0, 0.0, 0.0])
    runs = [
        _run(ns3mod, s, h, pos, 60, _mixed_load(h.n, h.parent, bb, 5), velocity=vel)
        for _ in range(2)
    ]
    a, b = _cat(runs[0][1]), _cat(runs[1][1])
    assert a.d > 0.8 * sum(len(tx.rx_dst) for tx in runs[0][0])
    assert _digest(a) == _digest(b)
    assert runs[0][3] == runs[1][3]  # and the same statistics
    # another seed: another run (send jitter, shadowing, backoff)
    s2 = sc.load("line", ["scenario.seed=2"])
    other = _run(ns3mod, s2, h, pos, 60, _mixed_load(h.n, h.parent, bb, 5), velocity=vel)
    assert _digest(_cat(other[1])) != _digest(a)


SCRIPT = textwrap.dedent(
    """
    import hashlib
    import numpy as np
    from simfc import scenario as sc
    from simfc.network import get
    from simfc.network.base import Transmissions
    from simfc.world import build_world, initial_state

    s = sc.load("line")
    w = build_world(s)
    pos = initial_state(w).pos
    n = w.hierarchy.n
    net = get("ns3")(s, w.hierarchy, np.random.default_rng(11))
    rng = np.random.default_rng(3)
    h = hashlib.sha256()
    count = 0
    for k in range(40):
        t = 0.1 * k
        a, b = rng.integers(0, n, 8), rng.integers(0, n, 8)
        tx = Transmissions(
            msg_id=np.arange(8 * k, 8 * k + 8), src=a, kind=np.full(8, 4),
            size_bytes=np.full(8, 64), t_sent=np.full(8, t), broadcast=np.zeros(8, bool),
            rx_msg=np.arange(8), rx_dst=b,
        )
        d = net.step(t, 0.1, pos + np.array([10.0, 0.0, 0.0]) * t, tx)
        count += d.d
        for x in (d.msg_id, d.dst, d.t_arrive, d.hop_src, d.rss_dbm):
            h.update(np.ascontiguousarray(x).tobytes())
    net.close()
    print(count, h.hexdigest())
    """
)


def test_a_run_is_the_same_in_fresh_processes() -> None:
    outs = [
        subprocess.run(
            [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=240, check=True
        ).stdout.strip()
        for _ in range(2)
    ]
    assert outs[0] == outs[1]
    count = int(outs[0].split()[0])
    assert count > 200  # most of the 320 pings (self-pings included) arrive


# --------------------------------------------------------------------------- lifecycle


def test_stats_close_and_one_network_at_a_time(ns3mod: Any) -> None:
    s, h, pos = _line9()
    ids = _Ids()
    first = ns3mod.NS3Network(s, h, np.random.default_rng(0), send_jitter_s=HOST_JITTER_S)
    first.step(0.0, T0, pos, _unicasts(ids, 0.0, 3, 8, MsgKind.PING_REQUEST))
    second = ns3mod.NS3Network(
        s, h, np.random.default_rng(0), send_jitter_s=HOST_JITTER_S
    )  # closes the first
    with pytest.raises(RuntimeError, match="closed"):
        first.step(T0, T0, pos, Transmissions())
    assert first.stats()["requested"]["ping_request"] == 1  # kept from before the close
    d = _cat([second.step(k * T0, T0, pos, Transmissions()) for k in range(3)])
    assert d.d == 0
    st = second.stats()
    for key in ("requested", "packets_sent", "received", "lost", "no_route_at_source"):
        # every kind, but ELECT only once an election has sent one (metrics as they were)
        assert set(st[key]) == {k.name.lower() for k in MsgKind if k != MsgKind.ELECT}
    assert st["backend"] == "ns3" and st["routing_packets"] > 0 and st["warmup_s"] > 0
    second.close()
    second.close()  # twice is fine
    with (
        pytest.raises(ValueError, match="pos"),
        ns3mod.NS3Network(s, h, np.random.default_rng(0), send_jitter_s=HOST_JITTER_S) as net,
    ):
        net.step(0.0, T0, pos[:3], Transmissions())


def test_the_registry_builds_it(ns3mod: Any) -> None:
    s, h, _ = _line9()
    factory: Callable[..., Any] = network.get("ns3")
    net = factory(s, h, np.random.default_rng(0))
    try:
        assert isinstance(net, ns3mod.NS3Network)
    finally:
        net.close()


def test_without_ns3_the_backend_is_a_one_line_install_hint(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = importlib.import_module

    def fake(name: str, package: str | None = None) -> Any:
        if name == "simfc.network.ns3":
            raise ModuleNotFoundError("No module named 'ns3'", name="ns3")
        return real(name, package)

    monkeypatch.setitem(network.registry._REGISTRY, "ns3", "simfc.network.ns3:factory")
    monkeypatch.setattr(importlib, "import_module", fake)
    with pytest.raises(InputError) as err:
        network.get("ns3")
    msg = str(err.value)
    assert "pip install 'simfc[ns3]'" in msg and "\n" not in msg
    assert err.value.field == "network.backend"


def test_the_module_itself_refuses_to_load_without_ns3(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(network.registry._REGISTRY, "ns3", "simfc.network.ns3:factory")
    monkeypatch.delitem(sys.modules, "simfc.network.ns3", raising=False)
    monkeypatch.setitem(sys.modules, "ns3", None)  # as if not installed
    with pytest.raises(InputError, match=r"pip install 'simfc\[ns3\]'"):
        network.get("ns3")


def _loss_run(*overrides: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """A 20 s ns-3 line with ``overrides``; the metrics and the ns-3 loss-model counters at
    t = 11.9, 17.5 and the end (PingAll's pings, from 10 s, are most of the message frames)."""
    from simfc import loop

    w = build_world(sc.load("line", ["network.backend=ns3", "scenario.duration_s=20", *overrides]))
    sim, carry = loop.init([w])
    marks = []
    try:
        while carry.k < sim.steps:
            carry = loop.step(sim, carry)
            if carry.k in (119, 175):
                marks.append(carry.comms.net.stats_of(0).get("loss_model", {}))
        results = loop.finish(sim, carry)
    finally:
        loop.close(carry)
    marks.append(results[0].metrics["network"].get("loss_model", {}))
    return results[0].metrics, marks


def test_link_loss_on_ns3s_own_error_model_drops_message_frames_in_its_window() -> None:
    """``[[faults.link]]`` with ``model = "ns3"``: a RateErrorModel on every receiver's PHY,
    enabled from 12 s to 17 s, drops about ``loss`` of the frames that carry a message there
    (binomial bounds), none before or after; statuses (broadcasts, one attempt) lose some,
    while pings (unicast) are retried by the MAC; "auto" is the same model on ns-3."""
    entry = 'faults.link=[{loss = 0.4, from_s = 12, until_s = 17, model = "ns3"}]'
    m, marks = _loss_run(entry)
    before, during, after = marks
    assert before["dropped"] == 0 and before["devices"] == 12
    frames = during["message_frames"] - before["message_frames"]
    assert frames > 500
    share = during["dropped"] / frames
    assert abs(share - 0.4) < 4 * (0.4 * 0.6 / frames) ** 0.5
    assert after["dropped"] == during["dropped"]  # disabled at 17 s
    assert after["message_frames"] > during["message_frames"]
    assert m["messages"]["ping_request"]["delivery_ratio"] > 0.95
    auto, _ = _loss_run(entry.replace('"ns3"', '"auto"'))
    assert auto["messages"] == m["messages"] and auto["NTAD"] == m["NTAD"]


def test_link_loss_drawn_by_simfc_on_ns3_leaves_ns3s_error_models_out() -> None:
    m, marks = _loss_run('faults.link=[{loss = 0.4, model = "simfc"}]')
    assert marks[-1] == {}  # no error model installed
    assert m["messages"]["status"]["delivery_ratio"] < 0.8  # the simulator's loss instead


def test_ns3s_error_model_is_refused_on_another_backend_and_for_bursts() -> None:
    with pytest.raises(InputError, match=r"faults\.link\.0\.model"):
        build_world(sc.load("line", ['faults.link=[{loss = 0.2, model = "ns3"}]']))
    with pytest.raises(InputError, match="burst"):
        sc.load("line", ['faults.link=[{loss = 0.2, burst_s = 1.0, model = "ns3"}]'])

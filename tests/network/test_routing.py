"""Routing of the ``channel`` backend: HELLO/TC link state on the backbone, stale routes on a
moving backbone, flood relays, and the hierarchical hop sequences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simfc.network.routing import BackboneRouting, TreeRoutes, expand, periodic_events
from simfc.network.topology import RadioTopology
from simfc.scenario import ChannelSection, SwarmSection
from simfc.swarm import build_hierarchy

from .helpers import T0, Runner, backbone, line_positions

CH = ChannelSection()


# --------------------------------------------------------------------------- small pieces


def test_periodic_events_fall_in_the_interval_once_each() -> None:
    phase = np.array([0.0, 0.05, 0.5, 1.99])
    seen = []
    for k in range(60):  # 6 s in 0.1 s periods
        who, when = periodic_events(phase, 2.0, k * 0.1, (k + 1) * 0.1)
        assert np.all((when >= k * 0.1 - 1e-12) & (when < (k + 1) * 0.1))
        seen += list(zip(who.tolist(), np.round(when, 6).tolist(), strict=True))
    assert sorted(seen) == sorted(
        (i, round(p + 2.0 * j, 6)) for i, p in enumerate(phase) for j in range(3)
    )
    # a period longer than the event period has several events of one owner
    who, when = periodic_events(np.array([0.25]), 0.5, 0.0, 2.0)
    assert who.tolist() == [0] * 4
    assert when.tolist() == [0.25, 0.75, 1.25, 1.75]


def test_expand_flattens_ranges() -> None:
    k, x = expand(np.array([5, 0, 9]), np.array([2, 0, 3]))
    assert k.tolist() == [0, 0, 2, 2, 2]
    assert x.tolist() == [5, 6, 9, 10, 11]


def routing_of(n: int, **kw: float) -> BackboneRouting:
    s, h = backbone(n, dict(kw))
    topo = RadioTopology.build(h, s.network.channel)
    return BackboneRouting.build(topo, s.network.channel, np.random.default_rng(0))


def test_a_link_is_symmetric_only_when_both_ends_heard_each_other_recently() -> None:
    R = routing_of(3)
    R.hear(np.array([0]), np.array([1]), np.array([1.0]))
    assert len(R.links(1.0)[0]) == 0  # 1 heard 0, not yet the other way
    R.hear(np.array([1]), np.array([0]), np.array([2.0]))
    assert list(zip(*R.links(2.0), strict=True)) == [(0, 1)]
    assert len(R.links(1.0 + CH.neighbor_hold_s + 0.01)[0]) == 0  # 0 -> 1 is too old


def test_tc_advertises_links_and_routes_are_shortest_hop_paths() -> None:
    R = routing_of(4)
    for a, b in ((0, 1), (1, 2), (2, 3)):
        R.hear(np.array([a, b]), np.array([b, a]), np.array([1.0, 1.0]))
    g1, g2 = np.array([0, 3, 0]), np.array([3, 0, 1])
    path, length = R.paths(g1, g2)
    assert length.tolist() == [0, 0, 0]  # nothing advertised yet
    R.advertise(np.array([1, 2]), np.array([2.0, 2.0]))
    path, length = R.paths(g1, g2)
    assert length.tolist() == [4, 4, 2]
    assert path[0, :4].tolist() == [0, 1, 2, 3]
    assert path[1, :4].tolist() == [3, 2, 1, 0]
    assert path[2, :2].tolist() == [0, 1]
    # an advertisement replaces the originator's last one; old ones expire
    R.hear(np.array([2, 3]), np.array([3, 2]), np.array([50.0, 50.0]))
    R.advertise(np.array([1]), np.array([50.0]))  # 1's links are all too old now
    R.expire(50.0)  # 2's advertisement of t = 2 s is past topology_hold_s
    assert R.paths(g1, g2)[1].tolist() == [0, 0, 0]


def test_tc_flood_relays_approximate_mprs() -> None:
    R = routing_of(4)
    for a, b in ((0, 1), (1, 2), (2, 3)):
        R.hear(np.array([a, b]), np.array([b, a]), np.array([1.0, 1.0]))
    R.advertise(np.arange(4), np.full(4, 1.0))
    k, relay = R.tc_relays(np.array([0, 1]), 10.0)
    # from an end of the line both inner nodes relay; from node 1 only node 2
    assert sorted(relay[k == 0].tolist()) == [1, 2]
    assert relay[k == 1].tolist() == [2]
    # in a clique everyone hears the originator: no relay
    C = routing_of(4)
    for a in range(4):
        for b in range(4):
            if a != b:
                C.hear(np.array([a]), np.array([b]), np.array([1.0]))
    C.advertise(np.arange(4), np.full(4, 1.0))
    assert len(C.tc_relays(np.arange(4), 10.0)[0]) == 0


class _Paths:
    """A backbone 'routing' with every gateway pair connected along the backbone order."""

    def __init__(self, order: list[int]):
        self.order = order

    def path(self, a: int, b: int) -> list[int]:
        i, j = self.order.index(a), self.order.index(b)
        step = 1 if j > i else -1
        return [self.order[k] for k in range(i, j + step, step)]

    def paths(self, g1: np.ndarray, g2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ps = [self.path(int(a), int(b)) for a, b in zip(g1, g2, strict=True)]
        w = max(len(p) for p in ps)
        out = np.full((len(ps), w), -1)
        for k, p in enumerate(ps):
            out[k, : len(p)] = p
        return out, np.array([len(p) for p in ps])


@given(
    shape=st.lists(st.integers(1, 3), min_size=1, max_size=4),
    data=st.data(),
)
def test_tree_routes_match_radio_topology_route(shape: list[int], data: st.DataObject) -> None:
    h = build_hierarchy(SwarmSection(shape=shape))
    topo = RadioTopology.build(h, CH)
    tree = TreeRoutes.build(topo)
    bb = np.flatnonzero(topo.backbone).tolist()
    paths = _Paths(bb)
    m = 20
    src = np.asarray(data.draw(st.lists(st.integers(0, h.n - 1), min_size=m, max_size=m)))
    dst = np.asarray(data.draw(st.lists(st.integers(0, h.n - 1), min_size=m, max_size=m)))
    keep = src != dst
    src, dst = src[keep], dst[keep]
    route, nodes = tree.routes(src, dst, paths)  # type: ignore[arg-type]  # a duck-typed stand-in
    for k, (a, b) in enumerate(zip(src.tolist(), dst.tolist(), strict=True)):
        ga, gb = int(topo.gateway[a]), int(topo.gateway[b])
        want = topo.route(a, b, paths.path(ga, gb) if ga != gb else None)
        assert want is not None
        assert route[k, : nodes[k]].tolist() == want
        assert np.all(route[k, nodes[k] :] == -1)


# --------------------------------------------------------------------------- on the air


def line_of_four() -> tuple[Runner, np.ndarray]:
    """Four backbone UAVs 1000 m apart: each hears only its neighbours (mean RSS -80 dBm at
    1000 m, -86 dBm at 2000 m, against the -82 dBm carrier-sense threshold)."""
    s, h = backbone(5)
    pos = line_positions([0.0, 1000.0, 2000.0, 3000.0, 0.0])
    pos[4] = [0.0, -30000.0, 100.0]  # a fifth UAV, far away for now
    return Runner(s, h, seed=8), pos


def ping(r: Runner, pos: np.ndarray) -> tuple[int, dict[str, int]]:
    """One ping 0 -> 3 in this period; (delivered now?, losses so far)."""
    d = r.send(pos, [0], [[3]])
    return d.d, r.stats()["kinds"]["PING_REQUEST"]["lost"]


def test_three_backbone_hops_need_routes_and_stale_routes_lose_packets() -> None:
    r, pos = line_of_four()
    # before any HELLO / TC round: no route
    got, lost = ping(r, pos)
    assert got == 0 and lost["no_route"] == 1
    # after convergence: delivered over three hops, the last one from node 2
    r.idle(pos, 15.0)
    got_ok = [r.send(pos, [0], [[3]]) for _ in range(30)]
    assert sum(d.d for d in got_ok) >= 28
    assert all(d.hop_src.tolist() == [2] for d in got_ok if d.d)
    assert r.net.routing.paths(np.array([0]), np.array([3]))[0][0, :4].tolist() == [0, 1, 2, 3]
    # node 1 flies away: the stale route loses packets (the hop 0 -> 1 no longer works)
    pos = pos.copy()
    pos[1] = [1000.0, 20000.0, 100.0]
    t_move = r.t
    outcome = []
    for _ in range(round(25.0 / T0)):
        before = dict(r.stats()["kinds"]["PING_REQUEST"]["lost"])
        got, lost = ping(r, pos)
        r.step(pos)  # let a retried packet finish
        if got or r.got[-1].d:
            outcome.append((r.t, "delivered"))
        elif lost["retry_exhausted"] > before["retry_exhausted"]:
            outcome.append((r.t, "retry_exhausted"))
        elif lost["no_route"] > before["no_route"]:
            outcome.append((r.t, "no_route"))
        else:
            outcome.append((r.t, "?"))
    kinds = [o for _, o in outcome]
    assert "delivered" not in kinds and "?" not in kinds
    stale = [t for t, o in outcome if o == "retry_exhausted"]
    gone = [t for t, o in outcome if o == "no_route"]
    assert stale and gone
    assert min(stale) < t_move + 1.0  # lost at once
    assert max(stale) < min(gone)  # until the routing refreshes ...
    hold = CH.neighbor_hold_s + CH.tc_s + 2 * T0
    assert min(gone) <= t_move + hold + 0.5  # ... within a HELLO hold and a TC period
    assert all(o == "no_route" for t, o in outcome if t > t_move + hold + 0.5)


def test_a_moving_backbone_finds_a_new_route_after_the_refresh() -> None:
    r, pos = line_of_four()
    r.idle(pos, 15.0)
    assert r.send(pos, [0], [[3]]).d == 1
    pos = pos.copy()
    pos[1] = [1000.0, 20000.0, 100.0]  # node 1 leaves ...
    pos[4] = [1000.0, 600.0, 100.0]  # ... node 4 arrives where it links 0 and 2 (1166 m)
    lost_before = r.stats()["kinds"]["PING_REQUEST"]["lost"]["retry_exhausted"]
    r.send(pos, [0], [[3]])
    r.idle(pos, 0.3)
    assert r.stats()["kinds"]["PING_REQUEST"]["lost"]["retry_exhausted"] == lost_before + 1
    r.idle(pos, CH.neighbor_hold_s + CH.tc_s + 2.0)
    got = [r.send(pos, [0], [[3]]) for _ in range(20)]
    r.idle(pos, 0.3)
    assert sum(d.d for d in got) + sum(d.d for d in r.got[-3:]) >= 18
    path = r.net.routing.paths(np.array([0]), np.array([3]))[0][0, :4].tolist()
    assert path == [0, 4, 2, 3]


def test_followers_reach_each_other_across_the_backbone() -> None:
    from .helpers import scenario

    s, h = scenario({"shape": [2, 2]})  # L11, L12, F11, F12, F21, F22
    pos = np.array(
        [[0, 0, 100], [300, 0, 100], [0, 15, 90], [0, -15, 90], [300, 15, 90], [300, -15, 90]],
        dtype=float,
    )
    r = Runner(s, h, seed=3)
    d = r.send(pos, [2], [[4]])  # at once: no backbone route yet
    assert d.d == 0
    assert r.stats()["kinds"]["PING_REQUEST"]["lost"]["no_route"] == 1
    r.idle(pos, 15.0)
    got = [r.send(pos, [2, 2], [[4], [3]]) for _ in range(20)]  # across, and to a sibling
    r.idle(pos, 0.3)
    st = r.stats()["kinds"]["PING_REQUEST"]
    assert st["delivered"] >= 38
    hops = np.concatenate([g.hop_src for g in got])
    dst = np.concatenate([g.dst for g in got])
    assert set(hops[dst == 4].tolist()) == {1}  # F21 hears it from its leader L12
    assert set(hops[dst == 3].tolist()) == {0}  # F12 from the AP L11 it shares with F11


@pytest.mark.parametrize("n", [2, 6])
def test_everyone_in_range_converges_to_a_full_mesh(n: int) -> None:
    s, h = backbone(n)
    r = Runner(s, h, seed=2)
    pos = line_positions(np.linspace(0.0, 900.0, n).tolist())
    r.idle(pos, 15.0)
    st = r.stats()["routing"]
    assert st["symmetric_links"] == n * (n - 1) // 2
    assert st["advertised_links"] == n * (n - 1) // 2
    r.idle(pos, 10.0)  # once converged, nobody needs to relay a TC
    later = r.stats()["routing"]
    assert later["tc"] > st["tc"]
    assert later["tc_relayed"] == st["tc_relayed"]

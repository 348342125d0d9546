"""Start formations and the separation scheme: properties over generated shapes and radii."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simfc.errors import InputError
from simfc.formation import Envelope, ring_layout
from simfc.scenario import ChannelSection, FlockingSection, SwarmSection
from simfc.separation import hears_beacon, neighbor_ok, threat_radius
from simfc.swarm import build_hierarchy, initial_positions, layer_altitudes


def check_formation(section: SwarmSection, flocking: FlockingSection) -> None:
    """Every follower inside the envelope of its leader, no two UAVs of a layer too close."""
    h = build_hierarchy(section, flocking)
    r1, r2, rt = flocking.r1_m, flocking.r2_m, threat_radius(flocking)
    pos = initial_positions(
        section, h, np.zeros(2), 0.3, r1, np.random.default_rng(0), r2, rt, flocking.threat_scope
    )
    env = Envelope.of(r1, r2, rt)
    f, lead = h.pairs()
    d = np.linalg.norm(pos[f] - pos[lead], axis=1)
    assert np.all(d >= r1) and np.all(d <= r2)
    assert np.all(d >= env.inner - 1e-6) and np.all(d <= env.outer + 1e-6)
    for lay in np.unique(h.layer):
        p = pos[h.layer == lay]
        if len(p) > 1:
            gap = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
            gap[np.diag_indices(len(p))] = np.inf
            assert gap.min() >= env.min_gap - 1e-6
    alt = layer_altitudes(section, h.depth)
    assert np.allclose(pos[:, 2], alt[h.layer - 1])


@given(
    shape=st.lists(st.integers(1, 4), min_size=1, max_size=4),
    r1=st.floats(1.0, 10.0),
    r2=st.floats(30.0, 100.0),
    scope=st.sampled_from(["layer", "siblings"]),
)
def test_generated_start_formations_are_inside_the_annulus(
    shape: list[int], r1: float, r2: float, scope: str
) -> None:
    flocking = FlockingSection(r1_m=r1, r2_m=r2, threat_scope=scope)
    section = SwarmSection(shape=shape, layer_step_m=max(10.0, 3 * r1))
    try:
        check_formation(section, flocking)
    except InputError as exc:
        # refused only when the tree cannot fit, in one line that names the parameters
        assert exc.field == "swarm" and "r2_m" in str(exc) and "\n" not in str(exc)


@pytest.mark.parametrize("n", [5, 9, 10, 30, 100, 200, 400, 1000])
def test_a_size_alone_gives_a_hierarchy_that_fits(n: int) -> None:
    section = SwarmSection(size=n)
    check_formation(section, FlockingSection())
    h = build_hierarchy(section, FlockingSection())
    assert h.n == n and int(np.sum(h.parent < 0)) == 1
    # no layer below the backbone puts more UAVs on its channel than it carries
    assert np.bincount(h.layer)[2:].max() <= ChannelSection().per_layer_max_uavs


@pytest.mark.parametrize(("n", "cap"), [(1000, 200), (1000, 300), (600, 150), (1200, 250)])
def test_big_sizes_taper_the_deep_layers_to_the_channel_bound(n: int, cap: int) -> None:
    """Past what an even shape can keep under the bound, the deep layers thin out to one
    follower per leader: every layer within ``cap``, the tree exactly ``n`` UAVs."""
    h = build_hierarchy(
        SwarmSection(size=n), FlockingSection(), ChannelSection(per_layer_max_uavs=cap)
    )
    counts = np.bincount(h.layer)[1:]
    assert h.n == n and counts[1:].max() <= cap
    leaders = np.bincount(h.parent[h.parent >= 0], minlength=h.n)
    # a tapered layer: each of its leaders has one follower
    deep = h.layer == h.depth
    assert np.all(leaders[h.parent[deep]] == 1)


def test_nine_uavs_alone_are_the_papers_swarm() -> None:
    assert (
        build_hierarchy(SwarmSection(size=9)).ids == build_hierarchy(SwarmSection(shape=[3, 2])).ids
    )


def test_the_papers_formation_is_unchanged() -> None:
    """Where the configured radii fit, they are used: the paper's rings of 40 m and 15 m."""
    section = SwarmSection(shape=[3, 2])
    h = build_hierarchy(section)
    pos = initial_positions(section, h, np.zeros(2), 0.0, 2.0, np.random.default_rng(0), 70.0)
    kids = h.children(h.root)
    assert np.allclose(np.hypot(pos[kids, 0], pos[kids, 1]), 40.0)
    for lead in (1, 2):
        f = h.children(lead)
        r = np.hypot(*(pos[f, :2] - pos[lead, :2]).T)
        assert np.allclose(r, 15.0)


def test_ring_layout_spacing() -> None:
    """Children on a ring are at least 2 extent + gap apart; rings stay inside the outer radius."""
    offs = ring_layout(7, extent=3.0, start_m=5.0, inner_m=4.0, outer_m=60.0, min_gap=8.0)
    d = np.linalg.norm(offs[:, None] - offs[None, :], axis=-1)
    d[np.diag_indices(7)] = np.inf
    assert d.min() >= 2 * 3.0 + 8.0 - 1e-9
    assert np.hypot(offs[:, 0], offs[:, 1]).max() <= 60.0
    many = ring_layout(40, extent=0.0, start_m=0.0, inner_m=4.0, outer_m=60.0, min_gap=8.0)
    d = np.linalg.norm(many[:, None] - many[None, :], axis=-1)
    d[np.diag_indices(40)] = np.inf
    assert d.min() >= 8.0 - 1e-9 and np.hypot(*many.T).min() >= 4.0 - 1e-9


def test_an_impossible_formation_is_refused_in_one_line() -> None:
    with pytest.raises(InputError) as err:
        check_formation(
            SwarmSection(shape=[1, 400]),
            FlockingSection(r1_m=2.0, r2_m=30.0, threat_scope="siblings"),
        )
    assert err.value.field == "swarm" and "flocking.r2_m" in str(err.value)


def test_threat_radius_defaults() -> None:
    assert threat_radius(FlockingSection(threat_scope="siblings")) == 2.0
    assert threat_radius(FlockingSection()) == 6.0
    assert threat_radius(FlockingSection(r1_m=10.0, r2_m=100.0)) == 20.0
    assert threat_radius(FlockingSection(threat_radius_m=3.0)) == 3.0
    with pytest.raises(ValueError):
        FlockingSection(threat_radius_m=1.0)  # below r1


def test_neighbour_scopes() -> None:
    h = build_hierarchy(SwarmSection(shape=[3, 2]))
    i, j = np.meshgrid(np.arange(h.n), np.arange(h.n), indexing="ij")
    i, j = i.ravel(), j.ravel()
    sib = neighbor_ok(h, "siblings", "siblings", i, j)
    lay = neighbor_ok(h, "siblings", "layer", i, j)
    same_parent = (h.parent[i] == h.parent[j]) & (h.parent[i] >= 0) & (i != j)
    assert np.array_equal(sib, same_parent)
    assert np.array_equal(lay, (h.layer[i] == h.layer[j]) & (i != j))
    assert np.array_equal(neighbor_ok(h, "all", "siblings", i, j), i != j)
    # F11 (under the root) and F21 (under L12) share layer 2, not a leader
    a, b = np.array([h.index("F11")]), np.array([h.index("F21")])
    assert lay[a[0] * h.n + b[0]] and not sib[a[0] * h.n + b[0]]
    chan = np.where(h.layer == 1, 1, 36)  # the per-layer plan: layer 2 on one 5 GHz channel
    assert hears_beacon(h, chan, "siblings", "layer", a, b)[0]
    assert not hears_beacon(h, chan, "siblings", "siblings", a, b)[0]
    chan_cluster = np.where(h.layer == 1, 1, 36 + 4 * h.parent)
    assert not hears_beacon(h, chan_cluster, "siblings", "layer", a, b)[0]


def test_a_size_too_big_for_the_layout_is_refused_in_one_line() -> None:
    """2,000 UAVs at r2 = 70 m: with clusters apart no tree fits, and interleaved ones, even
    tapered to eight layers, would put more than ``per_layer_max_uavs`` on one layer's channel."""
    with pytest.raises(InputError) as err:
        build_hierarchy(SwarmSection(size=2000), FlockingSection())
    text = str(err.value)
    assert err.value.field == "swarm.size" and "per_layer_max_uavs" in text and "\n" not in text


def _layer_gap(pos: np.ndarray, layer: np.ndarray) -> float:
    """The least distance between two UAVs of one layer."""
    least = np.inf
    for lay in np.unique(layer):
        p = pos[layer == lay]
        if len(p) > 1:
            gap = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
            gap[np.diag_indices(len(p))] = np.inf
            least = min(least, float(gap.min()))
    return least


@pytest.mark.parametrize(
    ("overrides", "widened"),
    [
        (["swarm.size=200"], True),  # the dense swarm: laid out on the widened radius
        (["swarm.shape=[4,3]", "flocking.r1_m=5"], True),
        (["swarm.shape=[12]", "flocking.r2_m=16"], False),  # only the scheme's radius fits
        (["swarm.shape=[8,8]", "flocking.r2_m=36"], False),
        (["swarm.size=200", "sensing.mode=ideal"], False),  # no widening to lay out on
    ],
)
def test_the_start_is_laid_out_on_the_widened_threat_radius_where_it_fits(
    overrides: list[str], widened: bool
) -> None:
    """world.initial_state lays the formation out on the radius the run flies with (widened
    for the receivers' errors) where the shape holds it: same-layer UAVs start at least
    ``r_t + r1`` apart, outside each other's threat radius by r1; where it does not fit, on
    the scheme's radius, and every follower is inside its envelope either way."""
    from simfc import scenario as scn
    from simfc.world import build_world, initial_state

    s = scn.load("line", [*overrides, "scenario.duration_s=5"])
    w = build_world(s)
    pos = initial_state(w).pos
    r1 = s.flocking.r1_m
    wide, scheme = threat_radius(s.flocking, s.sensing), threat_radius(s.flocking)
    gap = _layer_gap(pos, w.hierarchy.layer)
    laid_on = wide if widened else scheme
    assert gap >= laid_on + r1 - 1e-6
    if widened:
        assert wide > scheme  # the widening is real here
    elif wide > scheme:  # it did not fit: the scheme's spacing, and nothing wider held
        assert gap < wide + r1 - 1e-6
    env = Envelope.of(r1, s.flocking.r2_m, laid_on)
    f, lead = w.hierarchy.pairs()
    d = np.linalg.norm(pos[f] - pos[lead], axis=1)
    assert np.all(d >= env.inner - 1e-6) and np.all(d <= env.outer + 1e-6)


@pytest.mark.parametrize(
    ("size", "bias", "noise"),
    [(200, 3.0, 1.0), (100, 5.0, 2.0), (30, 7.0, 3.0), (40, 1.5, 0.5), (40, 10.0, 5.0)],
)
def test_swarm_size_alone_is_laid_out_on_the_radius_its_receivers_need(
    size: int, bias: float, noise: float
) -> None:
    """``swarm.size`` alone with receivers poorer than the default: the shape is chosen so
    that same-layer UAVs start outside the widened threat radius by r1, and by one sigma of a
    pair's offset more where the widening is what lets the fixes tell bearings at all (a
    200-UAV circle with 3 m / 1 m fixes had 2 collisions on the 6 m radius and a lattice 8 m
    apart, 0 on this one), every follower inside its envelope; r2 = 30 m with the default
    receivers too (its shape once fell back to the scheme's 8 m). Blind receivers (10 m / 5
    m: 15.8 m an axis of a pair's offset) fly the scheme's 6 m radius but start 2 sigma + r1
    = 33.6 m apart, where their fixes still tell bearings."""
    from simfc import scenario as scn
    from simfc.separation import start_radius
    from simfc.world import build_world, initial_state

    r2 = ["flocking.r2_m=30"] if bias == 1.5 else []
    s = scn.load(
        "circle",
        [
            f"swarm.size={size}",
            f"sensing.gnss.bias_sigma_m={bias}",
            f"sensing.gnss.noise_sigma_m={noise}",
            *r2,
            "scenario.duration_s=5",
        ],
    )
    w = build_world(s)
    pos = initial_state(w).pos
    r1, wide = s.flocking.r1_m, start_radius(s.flocking, s.sensing)
    sigma = np.sqrt(2.0 * (bias**2 + noise**2))
    blind = 2.0 * sigma >= 70.0 / 3.0  # beyond the widening's cap: the scheme's radius
    widened = 6.0 <= 2.0 * sigma < 70.0 / 3.0  # widened for the fixes to tell bearings
    r_t = 6.0 if blind else min(2.0 + 2.5 * sigma, 70.0 / 3.0)
    assert w.params.threat == pytest.approx(r_t)
    assert w.params.threat == threat_radius(s.flocking, s.sensing)
    assert w.params.chase_radius == (6.0 if widened else 0.0)
    expect = 2.0 * sigma if blind else r_t + sigma if widened else r_t
    assert wide == pytest.approx(expect)
    assert _layer_gap(pos, w.hierarchy.layer) >= wide + r1 - 1e-6
    env = Envelope.of(r1, s.flocking.r2_m, wide)
    f, lead = w.hierarchy.pairs()
    d = np.linalg.norm(pos[f] - pos[lead], axis=1)
    assert np.all(d >= env.inner - 1e-6) and np.all(d <= env.outer + 1e-6)
    assert w.hierarchy.n == size


def test_receivers_too_poor_for_a_size_are_refused_in_one_line() -> None:
    """7 m / 3 m fixes (10.8 m an axis of a pair's offset) tell bearings only beyond 21.5 m:
    200 UAVs 36.1 m apart (23.3 m radius, one sigma and r1) fit in eight layers at r2 = 70 m
    only spread (the compact packing has room for fewer), 600 not even spread within the
    channel's bound: refused, naming the receivers (the scheme's 8 m lattice would fly them
    into each other). Blind receivers (10 m / 5 m) would start 33.6 m apart and are not
    spread (200 of them spread collided 9-17 times a minute): refused."""
    from simfc import scenario as scn
    from simfc.world import build_world, initial_state

    poor = ["sensing.gnss.bias_sigma_m=7", "sensing.gnss.noise_sigma_m=3"]
    w = build_world(scn.load("circle", ["swarm.size=200", *poor]))
    assert _layer_gap(initial_state(w).pos, w.hierarchy.layer) >= 36.1 - 0.05
    with pytest.raises(InputError) as err:
        build_world(scn.load("circle", ["swarm.size=600", *poor]))
    text = str(err.value)
    assert err.value.field == "swarm.size" and "\n" not in text
    assert "sensing.gnss" in text and "36.1 m apart" in text and "flocking.r2_m" in text
    # the same receivers with a shape given: flown (the start on the scheme's spacing)
    build_world(scn.load("circle", poor))
    with pytest.raises(InputError) as err:
        build_world(
            scn.load(
                "circle",
                ["swarm.size=200", "sensing.gnss.bias_sigma_m=10", "sensing.gnss.noise_sigma_m=5"],
            )
        )
    assert "33.6 m apart" in str(err.value) and "beyond 31.6 m" in str(err.value)


def test_a_shape_that_cannot_start_apart_for_its_receivers_is_refused_with_the_way_out() -> None:
    """5 m / 2 m fixes widen the threat radius to 21 m for them to tell bearings at all; a
    ``[5, 8]`` circle starts its followers 30.7 m apart only with its layer spread (flown on
    the wide radius from the scheme's 8 m lattice it collided, 2 runs of 3; spread, 0 in 3);
    ``[8, 8]`` cannot even spread: refused in one line that names the way to fly it blind
    on 6 m; that way it starts 8 m apart and flies 6 m."""
    from simfc import scenario as scn
    from simfc.world import build_world, initial_state

    poor = ["sensing.gnss.bias_sigma_m=5", "sensing.gnss.noise_sigma_m=2"]
    w = build_world(scn.load("circle", ["swarm.shape=[5,8]", *poor]))
    assert _layer_gap(initial_state(w).pos, w.hierarchy.layer) >= 30.7 - 0.05
    sets = ["swarm.shape=[8,8]", *poor]
    with pytest.raises(InputError) as err:
        initial_state(build_world(scn.load("circle", sets)))
    text = str(err.value)
    assert err.value.field == "swarm" and "\n" not in text
    assert "30.7 m apart" in text and "flocking.threat_radius_m = 6" in text
    w = build_world(scn.load("circle", [*sets, "flocking.threat_radius_m=6"]))
    assert w.params.threat == 6.0 and not w.params.chase_clear
    assert _layer_gap(initial_state(w).pos, w.hierarchy.layer) >= 8.0 - 1e-6


@pytest.mark.parametrize(("shape", "r2"), [([12], 14.0), ([12], 16.0), ([6], 12.0), ([2], 10.0)])
def test_a_tight_backbone_starts_outside_its_leaders_threat_radius(
    shape: list[int], r2: float
) -> None:
    """The backbone's UAVs share the root's layer: a compact layout (r2 too tight for the
    configured rings) once put them at the annulus's inner edge, 2 r1 = 4 m from the root at
    its altitude, inside its 6 m threat radius; they start ``r_t + r1`` from it like any two
    UAVs of one layer, or the formation is refused in one line."""
    try:
        check_formation(SwarmSection(shape=shape), FlockingSection(r2_m=r2))
    except InputError as exc:
        assert exc.field == "swarm" and "r2_m" in str(exc) and "\n" not in str(exc)


def _check_spread(par: np.ndarray, lay: np.ndarray, z: np.ndarray, env: Envelope, xy) -> None:
    """Every follower inside ``[inner, outer]`` of its leader in 3-D, no two UAVs of one layer
    closer than ``min_gap`` (a k-d tree: the layouts are large)."""
    from scipy.spatial import cKDTree

    f = np.flatnonzero(par >= 0)
    if len(f) == 0:
        return
    d = np.sqrt(np.sum((xy[f] - xy[par[f]]) ** 2, axis=1) + (z[f] - z[par[f]]) ** 2)
    assert d.min() >= env.inner - 1e-6 and d.max() <= env.outer + 1e-6
    for k in np.unique(lay):
        p = xy[lay == k]
        assert len(cKDTree(p).query_pairs(env.min_gap - 1e-6)) == 0


@given(
    shape=st.lists(st.integers(1, 6), min_size=1, max_size=5),
    cut=st.floats(0.3, 1.0),
    r1=st.floats(1.0, 10.0),
    r2=st.floats(30.0, 100.0),
)
def test_spread_layers_are_inside_the_annulus_and_apart(
    shape: list[int], cut: float, r1: float, r2: float
) -> None:
    """The spread layout (the layout of trees too big for the greedy packing), over generated
    shapes, cuts and radii: a valid start formation, or one line naming the parameters."""
    from simfc.formation import spread_positions
    from simfc.swarm import _balanced_cut, _tree

    step = max(10.0, 3 * r1)
    full = _tree(shape, 10**9, step)[1]
    size = max(1, round(cut * len(full)))
    _, par, lay, z, ids = _tree(shape, size, step, _balanced_cut)
    env = Envelope.of(r1, r2, r1 + max(r1, 4.0))
    try:
        xy = spread_positions(par, lay, z, 0, env, ids)
    except InputError as exc:
        assert exc.field == "swarm" and "r2_m" in str(exc) and "\n" not in str(exc)
        return
    assert xy.shape == (size, 2) and np.all(xy[0] == 0.0)
    _check_spread(par, lay, z, env, xy)


def test_a_spread_refusal_counts_the_followers_that_found_room() -> None:
    """12 UAVs in one layer round the root on a 2-12 m band, 8 m apart: the line says how many
    of the layer's followers there are, under how many leaders, and how many found room."""
    from simfc.formation import spread_positions
    from simfc.swarm import _tree

    _, par, lay, z, ids = _tree([12], 12, 10.0)
    with pytest.raises(InputError) as exc:
        spread_positions(par, lay, z, 0, Envelope.of(2.0, 12.0, 6.0), ids)
    assert exc.value.field == "swarm"
    assert "of the 11 followers in layer 1 (under 1 leader), only 6 find room" in exc.value.reason


def test_the_balanced_cut_shares_the_last_layer_over_every_leader() -> None:
    """``[3, 4, 5]`` cut to 40 UAVs: the 3 + 12 of the full layers, and the 25 of the last
    shared over its 12 leaders, two or three each (the plain cut gives the first five all
    theirs and the other seven none), every kept UAV's leader kept."""
    from simfc.swarm import _balanced_cut, _cut, _from_shape

    tree = _from_shape([3, 4, 5])
    for cut, spread in ((_balanced_cut, {2, 3}), (_cut, {0, 5})):
        ids, parent, layer = cut(*tree, 40)
        par, lay = np.asarray(parent), np.asarray(layer)
        assert len(ids) == len(set(ids)) == 40
        assert np.bincount(lay)[1:].tolist() == [3, 12, 25]
        assert np.all(par[1:] < np.arange(1, 40)) and par[0] == -1  # leaders first
        per_leader = np.bincount(par[lay == 3], minlength=40)[lay == 2]
        assert set(per_leader.tolist()) == spread
        # the kept followers are each leader's first ones (their ids' last digit from 1 up)
        assert all(int(ids[i][-1]) <= int(per_leader.max()) for i in np.flatnonzero(lay == 3))


def test_spread_layers_hold_a_tree_the_greedy_packing_refuses() -> None:
    """``[4, 3, 3, 3, 3, 3, 3, 3]`` cut to 10^4 UAVs at r2 = 70 m: the greedy packing puts
    the upper layers round the root and runs out of room; spread, each layer reaches a
    leader's annulus beyond the one above (the last over 400 m out) and the whole tree lays
    out as a valid start formation."""
    from simfc.formation import interleaved_positions, spread_positions
    from simfc.swarm import _balanced_cut, _tree

    _, par, lay, z, ids = _tree([4, 3, 3, 3, 3, 3, 3, 3], 10_000, 10.0, _balanced_cut)
    env = Envelope.of(2.0, 70.0, 6.0)
    with pytest.raises(InputError):
        interleaved_positions(par, lay, z, 0, env, ids)
    xy = spread_positions(par, lay, z, 0, env, ids)
    _check_spread(par, lay, z, env, xy)
    radius = [float(np.hypot(*xy[lay == k].T).max()) for k in range(1, 9)]
    assert all(b - a > 0.5 * env.outer for a, b in itertools.pairwise(radius[1:]))
    assert radius[-1] > 400.0


def test_without_a_channel_bound_a_size_alone_spreads_where_the_greedy_packing_cannot() -> None:
    """With the channel's bound raised (``per_layer_max_uavs``, for the ideal network, which
    carries any load) 2,000 and 10,000 UAVs alone get a hierarchy whose layers spread, one
    channel a layer, and a valid start formation; at the default bound the same sizes are
    refused, naming the bound and the way to raise it."""
    from simfc import scenario as scn
    from simfc.network.topology import RadioTopology, plan_of
    from simfc.world import build_world, initial_state

    for n in (2000, 10_000):
        with pytest.raises(InputError) as err:
            build_world(scn.load("line", [f"swarm.size={n}", "network.backend=ideal"]))
        text = str(err.value)
        assert "per_layer_max_uavs" in text and "network.backend = ideal" in text
        s = scn.load(
            "line",
            [f"swarm.size={n}", "network.backend=ideal", f"network.channel.per_layer_max_uavs={n}"],
        )
        w = build_world(s)
        h = w.hierarchy
        assert h.n == n and int(np.sum(h.parent < 0)) == 1
        assert np.bincount(h.layer)[2:].max() > ChannelSection().per_layer_max_uavs
        assert plan_of(s.network.channel, h) == "per-layer"
        topo = RadioTopology.build(h, s.network.channel)
        leads = topo.ap_channel >= 0
        # every layer's APs on one channel: a layer's UAVs hear each other
        for k in np.unique(h.layer[leads]):
            assert len(np.unique(topo.ap_channel[leads & (h.layer == k)])) == 1
        pos = initial_state(w).pos
        env = Envelope.of(s.flocking.r1_m, s.flocking.r2_m, w.params.threat)
        _check_spread(h.parent, h.layer, pos[:, 2], env, pos[:, :2])
        # the partial last layer shared out: every leader above it leads some of it
        above = np.flatnonzero(h.layer == h.depth - 1)
        assert np.all(np.bincount(h.parent[h.layer == h.depth], minlength=h.n)[above] >= 1)


def test_spread_followers_start_in_the_inner_part_of_their_band_where_the_tree_fits() -> None:
    """Spread followers start within the inner ``SPREAD_REACH[0]`` of their band's width
    wherever the whole tree fits so (a margin for the flight: 2,000 UAVs spread to their
    bands' edges had a pair outside r2 2 % of the time, none so), and use the whole band only
    where it does not (``[4, 3, 3, 3, 3, 3, 3, 3]`` cut to 10^4); ``swarm.size`` alone picks
    the shallowest shape that fits the inner part first (2,000 UAVs: five layers, not the
    four that fit only to the edge)."""
    from simfc.formation import SPREAD_REACH, spread_positions
    from simfc.swarm import _balanced_cut, _tree, auto_shape

    env = Envelope.of(2.0, 70.0, 6.0)
    assert auto_shape(2000, env, 10.0, True, 0) == ([3, 5, 5, 5, 5], True)

    def reach_of(shape: list[int], size: int) -> float:
        _, par, lay, z, ids = _tree(shape, size, 10.0, _balanced_cut)
        xy = spread_positions(par, lay, z, 0, env, ids)
        _check_spread(par, lay, z, env, xy)
        f = np.flatnonzero(par >= 0)
        dz = np.abs(z[f] - z[par[f]])
        inner = np.sqrt(np.maximum(env.inner**2 - dz**2, 0.0))
        outer = np.sqrt(env.outer**2 - dz**2)
        d = np.hypot(*(xy[f] - xy[par[f]]).T)
        return float(np.max((d - inner) / (outer - inner)))

    assert reach_of([3, 5, 5, 5, 5], 2000) <= SPREAD_REACH[0] + 1e-9
    assert reach_of([5, 7, 7, 7], 2000) > SPREAD_REACH[0]  # four layers: to the edge
    assert reach_of([4, 3, 3, 3, 3, 3, 3, 3], 10_000) > SPREAD_REACH[0]

"""The hierarchy (Sec. III-A, Fig. 1, Sec. V-A) and the initial formation."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import numpy as np
import pytest
from scipy.spatial import cKDTree

from simfc.errors import InputError
from simfc.formation import Envelope
from simfc.scenario import SwarmSection
from simfc.swarm import build_hierarchy, initial_positions, layer_altitudes

R1 = 2.0


def follows(h) -> dict[str, str | None]:
    return {h.ids[i]: (h.ids[p] if p >= 0 else None) for i, p in enumerate(h.parent.tolist())}


def test_shape_3_2_is_the_papers_swarm() -> None:
    h = build_hierarchy(SwarmSection(shape=[3, 2]))
    assert h.ids == ("L11", "L12", "L13", "F11", "F12", "F21", "F22", "F31", "F32")
    assert follows(h) == {
        "L11": None,
        "L12": "L11",
        "L13": "L11",
        "F11": "L11",
        "F12": "L11",
        "F21": "L12",
        "F22": "L12",
        "F31": "L13",
        "F32": "L13",
    }
    assert h.ids[h.root] == "L11"
    assert dict(zip(h.ids, h.layer.tolist(), strict=True)) == {
        "L11": 1,
        "L12": 1,
        "L13": 1,
        "F11": 2,
        "F12": 2,
        "F21": 2,
        "F22": 2,
        "F31": 2,
        "F32": 2,
    }
    f, lead = h.pairs()
    assert len(f) == h.n - 1 == 8
    assert [h.ids[i] for i in f] == list(h.ids[1:])
    assert [h.ids[i] for i in lead] == ["L11"] * 4 + ["L12"] * 2 + ["L13"] * 2
    assert h.leader_of()[h.root] == h.root
    assert h.depth == 2


def test_shape_3_2_2_has_21_uavs_in_three_layers() -> None:
    h = build_hierarchy(SwarmSection(shape=[3, 2, 2]))
    assert h.n == 21
    assert Counter(h.layer.tolist()) == {1: 3, 2: 6, 3: 12}
    fl = follows(h)
    assert fl["F111"] == "F11" and fl["F112"] == "F11" and fl["F322"] == "F32"
    # every layer-3 UAV follows a layer-2 one, which follows a backbone leader
    for i in np.flatnonzero(h.layer == 3):
        assert h.layer[h.parent[i]] == 2 and h.layer[h.parent[h.parent[i]]] == 1


def test_ids_use_dots_when_an_index_exceeds_nine() -> None:
    h = build_hierarchy(SwarmSection(shape=[12, 1]))
    assert "L1.12" in h.ids and "F12.1" in h.ids and "F1.1" in h.ids


def test_size_and_backbone_share_followers_evenly() -> None:
    h = build_hierarchy(SwarmSection(size=25, backbone=5))
    assert h.n == 25
    leaders = [i for i in range(h.n) if h.layer[i] == 1]
    assert [h.ids[i] for i in leaders] == ["L11", "L12", "L13", "L14", "L15"]
    counts = Counter(h.parent[h.layer == 2].tolist())
    assert sorted(counts) == leaders and set(counts.values()) == {4}
    # uneven sizes differ by at most one follower
    h = build_hierarchy(SwarmSection(size=28, backbone=5))
    counts = Counter(h.parent[h.layer == 2].tolist())
    assert sum(counts.values()) == 23 and max(counts.values()) - min(counts.values()) == 1


def test_backbone_leaders_follow_the_root() -> None:
    h = build_hierarchy(SwarmSection(size=10, backbone=3))
    for i in np.flatnonzero(h.layer == 1):
        assert (h.parent[i] == -1) == (i == h.root)
        if i != h.root:
            assert h.parent[i] == h.root


def uavs(*rows: tuple[Any, ...]) -> SwarmSection:
    return SwarmSection(
        uav=[
            {"id": r[0], "layer": r[1], **({"follows": r[2]} if r[2] is not None else {})}
            for r in rows
        ]
    )


def test_explicit_form_builds_the_given_tree() -> None:
    h = build_hierarchy(uavs(("A", 1, None), ("B", 1, "A"), ("C", 2, "B"), ("D", 3, "C")))
    assert follows(h) == {"A": None, "B": "A", "C": "B", "D": "C"}
    assert h.depth == 3 and h.root == 0


@pytest.mark.parametrize(
    ("rows", "field"),
    [
        ((("A", 1, None), ("B", 2, "X")), "swarm.uav.1.follows"),  # unknown parent
        ((("A", 1, None), ("B", 2, "C"), ("C", 2, "B")), "swarm.uav.1.follows"),  # cycle
        ((("A", 1, None), ("B", 2, "B")), "swarm.uav.1.follows"),  # follows itself
        ((("A", 1, None), ("B", 1, None)), "swarm.uav"),  # two roots
        ((("A", 1, "B"), ("B", 1, "A")), "swarm.uav"),  # no root
        ((("A", 1, None), ("B", 2, "A"), ("C", 1, "B")), "swarm.uav.2.layer"),  # above leader
        ((("A", 1, None), ("B", 2, "A"), ("B", 2, "A")), "swarm.uav.2.id"),  # duplicate id
        ((("A", 2, None), ("B", 2, "A")), "swarm.uav.0.layer"),  # root not in the backbone
    ],
)
def test_explicit_form_errors_name_the_field(rows, field: str) -> None:
    with pytest.raises(InputError) as exc:
        build_hierarchy(uavs(*rows))
    assert exc.value.field == field
    assert str(exc.value).startswith(field + ": ")


# ----------------------------------------------------------------- initial formation


def place(
    section: SwarmSection,
    heading: float = 0.0,
    root=(0.0, 0.0),
    seed: int = 0,
    scope: str = "siblings",
):
    h = build_hierarchy(section)
    threat = R1 if scope == "siblings" else R1 + 4.0
    pos = initial_positions(
        section,
        h,
        np.asarray(root),
        heading,
        R1,
        np.random.default_rng(seed),
        70.0,
        threat,
        scope,
    )
    return h, pos, threat


@pytest.mark.parametrize(
    ("form", "scope"),
    [
        ({"size": 100, "backbone": 10}, "siblings"),
        ({"size": 100, "backbone": 1}, "siblings"),
        ({"size": 100, "backbone": 100}, "siblings"),
        ({"shape": [10, 9]}, "siblings"),
        ({"shape": [3, 2, 2]}, "siblings"),
        ({"shape": [3, 2, 2, 2]}, "siblings"),
        # too big to lay out with clusters apart inside r2 = 70 m: interleaved (layer scheme)
        ({"size": 200}, "layer"),
        ({"shape": [5, 6, 6]}, "layer"),
        ({"shape": [3, 2, 2]}, "layer"),
    ],
)
def test_generated_formations_are_collision_free(form: dict[str, Any], scope: str) -> None:
    section = SwarmSection(**form)
    h, pos, threat = place(section, heading=0.7, root=(123.0, -45.0), scope=scope)
    gap = Envelope.of(R1, 70.0, threat).min_gap  # threat radius + r1
    assert pos.shape == (h.n, 3)
    d, _ = cKDTree(pos).query(pos, k=2)
    assert float(d[:, 1].min()) >= gap - 1e-9
    # same-layer UAVs are apart horizontally too (their altitudes do not separate them)
    for layer in range(1, h.depth + 1):
        xy = pos[h.layer == layer, :2]
        if len(xy) > 1:
            d, _ = cKDTree(xy).query(xy, k=2)
            assert float(d[:, 1].min()) >= gap - 1e-9
    # every follower starts inside its leader's annulus
    f, lead = h.pairs()
    dl = np.linalg.norm(pos[f] - pos[lead], axis=1)
    assert dl.min() >= R1 and dl.max() <= 70.0


def test_every_uav_flies_at_its_layers_altitude_and_the_root_at_its_start() -> None:
    section = SwarmSection(shape=[3, 2, 2], layer_altitude_m=[120.0, 100.0])
    h, pos, _ = place(section, root=(5.0, 6.0))
    alt = {1: 120.0, 2: 100.0, 3: 90.0}  # the third layer is layer_step_m below the last given
    for i in range(h.n):
        assert pos[i, 2] == alt[int(h.layer[i])]
    np.testing.assert_array_equal(pos[h.root, :2], [5.0, 6.0])
    np.testing.assert_array_equal(layer_altitudes(section, 4), [120.0, 100.0, 90.0, 80.0])


def test_a_step_that_takes_a_layer_underground_is_refused() -> None:
    """Layers below the given altitudes are ``layer_step_m`` apart down to the ground (z = 0,
    where a crashed UAV lies) and no further; altitudes given by name may be below it."""
    deep = SwarmSection(shape=[1] * 11)  # from 100 m, 10 m a layer: layer 11 at 0 m
    assert layer_altitudes(deep, 10)[-1] == 10.0
    with pytest.raises(InputError, match="layer 11 of 11 at 0 m, at or below the ground") as e:
        layer_altitudes(deep, 11)
    assert e.value.field == "swarm.layer_step_m"
    steep = SwarmSection(shape=[1, 1], layer_step_m=5000.0)
    with pytest.raises(InputError, match="layer 2 of 2 at -4900 m"):
        layer_altitudes(steep, 2)
    valley = SwarmSection(shape=[1, 1], layer_altitude_m=[100.0, -20.0])
    np.testing.assert_array_equal(layer_altitudes(valley, 2), [100.0, -20.0])


def test_papers_formation_is_within_r1_r2() -> None:
    h, pos, _ = place(SwarmSection(shape=[3, 2]))
    f, lead = h.pairs()
    d = np.linalg.norm(pos[f] - pos[lead], axis=1)
    assert np.all(d >= R1) and np.all(d <= 70.0)


def test_formation_turns_with_the_initial_heading() -> None:
    section = SwarmSection(shape=[3, 2])
    _, p0, _ = place(section, heading=0.0)
    _, p1, _ = place(section, heading=math.pi / 3)
    c, s = math.cos(math.pi / 3), math.sin(math.pi / 3)
    rot = np.array([[c, -s], [s, c]])
    np.testing.assert_allclose(p1[:, :2], p0[:, :2] @ rot.T, atol=1e-9)


def test_jitter_is_bounded_seeded_and_leaves_the_root() -> None:
    section = SwarmSection(shape=[3, 2], initial_jitter_m=1.5)
    _, p0, _ = place(SwarmSection(shape=[3, 2]))
    _, a, _ = place(section, seed=1)
    _, b, _ = place(section, seed=1)
    _, c, _ = place(section, seed=2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    shift = np.linalg.norm(a[:, :2] - p0[:, :2], axis=1)
    assert shift[0] == 0.0 and np.all(shift <= 1.5) and np.all(shift[1:] > 0.0)


def test_explicit_positions_are_relative_to_the_root() -> None:
    section = SwarmSection(
        uav=[
            {"id": "A", "layer": 1},
            {"id": "B", "layer": 2, "follows": "A", "position_m": (10.0, -5.0)},
        ]
    )
    _, pos, _ = place(section, root=(100.0, 200.0))
    np.testing.assert_array_equal(pos[1, :2], [110.0, 195.0])


@pytest.mark.parametrize("scope", ["siblings", "layer"])
def test_a_cluster_too_big_for_its_annulus_is_refused_in_one_line(scope: str) -> None:
    """999 followers under one leader cannot all be inside 70 m of it, 4-8 m apart; nor can
    999 backbone leaders round the root."""
    for form in ({"size": 1000, "backbone": 1}, {"size": 1000, "backbone": 1000}):
        with pytest.raises(InputError) as err:
            place(SwarmSection(**form), scope=scope)
        assert err.value.field == "swarm" and "flocking.r2_m" in str(err.value)
        assert "\n" not in str(err.value)

"""The Verlet neighbour list: exact for every pair closer than the cutoff, rebuilt when needed."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.distance import pdist, squareform

from simfc.neighbors import NeighborList, directed, nearest_distance, pair_offsets

CUTOFF, SKIN = 4.0, 4.0


def brute_pairs(pos: np.ndarray, r: float) -> set[tuple[int, int]]:
    d = squareform(pdist(pos))
    i, j = np.nonzero(np.triu(d <= r, k=1))
    return set(zip(i.tolist(), j.tolist(), strict=True))


def test_build_lists_exactly_the_pairs_within_cutoff_plus_skin() -> None:
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 60, (400, 3))
    nl = NeighborList.build(pos, pos[0], CUTOFF, SKIN)
    got = set(zip(nl.i.tolist(), nl.j.tolist(), strict=True))
    assert got == brute_pairs(pos, CUTOFF + SKIN)
    assert np.all(nl.i < nl.j)
    # sorted, so the order does not depend on the tree
    keys = nl.i * len(pos) + nl.j
    assert np.all(np.diff(keys) > 0)


@given(seed=st.integers(0, 2**32 - 1), frac=st.floats(0.0, 1.0))
def test_list_stays_exact_while_nobody_moved_more_than_half_the_skin(
    seed: int, frac: float
) -> None:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 30, (150, 3))
    nl = NeighborList.build(pos, pos[0], CUTOFF, SKIN)
    # the whole flock drifts (the reference with it) and every UAV moves up to skin / 2 relative
    drift = rng.uniform(-500, 500, 3)
    u = rng.standard_normal((150, 3))
    step = u / np.linalg.norm(u, axis=1)[:, None] * (frac * 0.5 * SKIN) * rng.random((150, 1))
    step[0] = 0.0
    new = pos + drift + step
    nl2 = nl.update(new, new[0])
    assert nl2 is nl  # no rebuild needed
    listed = set(zip(nl2.i.tolist(), nl2.j.tolist(), strict=True))
    assert brute_pairs(new, CUTOFF) <= listed


def test_list_is_rebuilt_when_someone_moved_too_far() -> None:
    pos = np.array([[0.0, 0, 0], [20.0, 0, 0], [40.0, 0, 0]])
    nl = NeighborList.build(pos, pos[0], CUTOFF, SKIN)
    assert len(nl.i) == 0
    new = pos.copy()
    new[2] = [21.0, 0, 0]  # moved 19 m, now 1 m from UAV 1
    nl2 = nl.update(new, new[0])
    assert nl2 is not nl and nl2.builds == 2
    assert set(zip(nl2.i.tolist(), nl2.j.tolist(), strict=True)) == {(1, 2)}


def test_rebuild_threshold_is_half_the_skin() -> None:
    rng = np.random.default_rng(2)
    pos = rng.uniform(0, 30, (50, 3))
    nl = NeighborList.build(pos, pos[0], CUTOFF, SKIN)
    for frac, rebuilt in ((0.49, False), (0.51, True)):
        new = pos.copy()
        new[7] += [frac * SKIN, 0.0, 0.0]
        assert (nl.update(new, new[0]) is not nl) == rebuilt


def test_pair_offsets_and_directed_pairs() -> None:
    pos = np.array([[0.0, 0, 0], [3.0, 4, 0], [0.0, 0, 1]])
    i, j = np.array([0, 0]), np.array([1, 2])
    off, d = pair_offsets(pos, i, j)
    np.testing.assert_allclose(off, [[-3.0, -4.0, 0.0], [0.0, 0.0, -1.0]])
    np.testing.assert_allclose(d, [5.0, 1.0])
    a, b, o = directed(i, j, off, np.array([True, False]))
    np.testing.assert_array_equal(a, [0, 1])
    np.testing.assert_array_equal(b, [1, 0])
    np.testing.assert_allclose(o, [[-3.0, -4.0, 0.0], [3.0, 4.0, 0.0]])
    # each directed offset is q_a - q_b
    np.testing.assert_allclose(o, pos[a] - pos[b])


def test_nearest_distance_against_brute_force() -> None:
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 50, (300, 3))
    assert nearest_distance(pos) == float(pdist(pos).min())
    assert nearest_distance(pos[:1]) == float("inf")

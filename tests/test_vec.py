"""Row-wise helpers: the same numbers as numpy's, in a fixed order."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from simfc.vec import dot_rows, norm_rows, unique_ints


@given(st.lists(st.integers(-(2**40), 2**40), max_size=60))
def test_unique_ints_is_numpys_unique(values: list[int]) -> None:
    a = np.asarray(values, dtype=np.int64)
    got = unique_ints(a)
    np.testing.assert_array_equal(got, np.unique(a))
    assert got.dtype == np.int64


def test_unique_ints_of_a_two_dimensional_array_flattens_like_numpy() -> None:
    a = np.array([[3, 1], [3, 2]])
    np.testing.assert_array_equal(unique_ints(a), [1, 2, 3])


def test_rows_are_the_same_alone_and_in_a_batch() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(257, 3)), rng.normal(size=(257, 3))
    whole = dot_rows(a, b)
    for i in (0, 100, 256):
        assert dot_rows(a[i : i + 1], b[i : i + 1])[0] == whole[i]
    np.testing.assert_allclose(norm_rows(a), np.linalg.norm(a, axis=1), rtol=1e-15)

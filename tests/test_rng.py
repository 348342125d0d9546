"""Draws ahead (:class:`simfc.rng.NormalBlocks`, :class:`simfc.rng.DrawAhead`): each run's values
are bit for bit those its own generator gives call by call, so a run draws the same numbers alone
or in a batch whatever the block sizes."""

from __future__ import annotations

import numpy as np
import pytest

from simfc.rng import DrawAhead, NormalBlocks, stream


@pytest.mark.parametrize("counts", [[6, 6, 6], [4, 0, 10, 2], [3]])
def test_normal_blocks_are_the_calls_one_by_one(counts: list[int]) -> None:
    """Equal counts (replicas: the strided path), unequal ones with an empty run (the gather),
    one run; budget small enough for several refills in 40 calls."""
    alone = [stream(7, "wind", r) for r in range(len(counts))]
    blocks = NormalBlocks([stream(7, "wind", r) for r in range(len(counts))], counts, budget=64)
    assert blocks.block < 40
    for _ in range(40):
        want = np.concatenate([g.standard_normal(c) for g, c in zip(alone, counts, strict=True)])
        np.testing.assert_array_equal(blocks.next(), want)


@pytest.mark.parametrize("kind", ["random", "normal"])
def test_draw_ahead_gives_each_run_its_own_sequence(kind: str) -> None:
    """Varying counts per call, zeros, and one call larger than the buffer."""
    rng = np.random.default_rng(0)
    R = 4
    alone = [np.random.default_rng(10 + r) for r in range(R)]
    ahead = DrawAhead([np.random.default_rng(10 + r) for r in range(R)], kind, width=8)
    for step in range(200):
        counts = rng.integers(0, 5, R)
        if step == 50:
            counts[1] = 21  # wider than the buffer: it grows, the values stay in order
        got = ahead.take(counts)
        want = np.concatenate(
            [
                g.random(c) if kind == "random" else g.standard_normal(c)
                for g, c in zip(alone, counts.tolist(), strict=True)
            ]
        )
        np.testing.assert_array_equal(got, want)
    assert len(ahead.take(np.zeros(R, dtype=np.int64))) == 0


def test_draw_ahead_refuses_an_unknown_kind() -> None:
    with pytest.raises(ValueError, match="kind"):
        DrawAhead([np.random.default_rng(0)], "integers")

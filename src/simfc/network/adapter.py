"""One backend instance per run behind the batch interface.

A backend that offers no ``factory_many`` still serves a batch: :class:`PerRun` holds one
instance per run, cuts each period's messages per run (:func:`simfc.batch.split_transmissions`),
steps each instance with its run's positions and joins the deliveries back with global indices.
A batch of one passes the table through untouched.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from simfc.batch import BatchLayout, join_deliveries, split_transmissions
from simfc.network.base import Deliveries, FloatArray, NetworkBackend, Transmissions


class PerRun:
    """A :class:`~simfc.network.BatchNetwork` made of one :class:`NetworkBackend` per run."""

    def __init__(self, backends: Sequence[NetworkBackend], sizes: Sequence[int]) -> None:
        self.backends = list(backends)
        self.layout = BatchLayout.of_sizes(sizes)

    def step(self, t: float, dt: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        if len(self.backends) == 1:
            return self.backends[0].step(t, dt, pos, tx)
        parts = split_transmissions(tx, self.layout)
        return join_deliveries(
            [
                b.step(t, dt, pos[self.layout.rows(r)], part)
                for r, (b, part) in enumerate(zip(self.backends, parts, strict=True))
            ],
            self.layout,
        )

    def stats_of(self, r: int) -> dict[str, Any]:
        return self.backends[r].stats()

    def close(self) -> None:
        for b in self.backends:
            b.close()

"""The recorder: what a run keeps of itself, and the metrics it makes at the end.

Every control period it checks each follower-leader distance against ``[r1, r2]`` and the
neighbour pairs against r1 (collisions); every metric interval it samples the follower-leader
distances (eq. (14)), the order parameter and the connectivity; every record interval it keeps
positions and velocities for ``trajectory.parquet``. The minimum separation is exact whenever
it falls below the neighbour list's cutoff (every closer pair is in the list); otherwise it is
the smallest nearest-neighbour distance over the recorded samples.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from simfc import metrics as m
from simfc.neighbors import nearest_distance
from simfc.scenario import MetricsSection
from simfc.swarm import Hierarchy, SwarmState

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class Recorder:
    """Accumulates one run's samples. The run loop is its only caller."""

    def __init__(
        self,
        hierarchy: Hierarchy,
        r1: float,
        r2: float,
        T0: float,
        section: MetricsSection,
    ) -> None:
        self.h = hierarchy
        self.r1, self.r2, self.T0 = r1, r2, T0
        self.metric_every = max(1, round(section.interval_s / T0))
        self.record_every = max(1, round(section.record_interval_s / T0))
        self.dt_metric = self.metric_every * T0
        self.warmup_steps = math.ceil(section.warmup_s / T0 - 1e-9)
        self.conn_max = section.connectivity_max_uavs
        self.conn_every = max(1, round(section.connectivity_interval_s / T0))
        self.follower, self.leader = hierarchy.pairs()
        p = len(self.follower)
        self.d_samples: list[FloatArray] = []
        self.d_min = np.full(p, np.inf)
        self.d_max = np.zeros(p)
        self.outside = np.zeros(p, dtype=np.int64)
        self.checked = 0
        self.t_rec: list[float] = []
        self.pos_rec: list[FloatArray] = []
        self.vel_rec: list[FloatArray] = []
        self.order: list[float] = []
        self.components: list[int] = []
        self.algebraic: list[float] = []
        self.close_min = math.inf
        self.collision_keys: list[IntArray] = []

    def lf_distances(self, pos: FloatArray) -> FloatArray:
        d = pos[self.follower] - pos[self.leader]
        return np.sqrt(np.einsum("ij,ij->i", d, d))

    def observe(
        self, step: int, state: SwarmState, pair_i: IntArray, pair_j: IntArray, pair_d: FloatArray
    ) -> None:
        """Record the state after ``step`` control periods (``step = 0`` is the start).

        ``pair_i, pair_j, pair_d``: the neighbour list's pairs (i < j) and their distances.
        """
        d = self.lf_distances(state.pos)
        np.minimum(self.d_min, d, out=self.d_min)
        np.maximum(self.d_max, d, out=self.d_max)
        if step >= self.warmup_steps:
            self.outside += (d < self.r1) | (d > self.r2)
            self.checked += 1
        if len(pair_d):
            k = int(np.argmin(pair_d))
            self.close_min = min(self.close_min, float(pair_d[k]))
            hit = pair_d < self.r1
            if np.any(hit):
                self.collision_keys.append(pair_i[hit] * self.h.n + pair_j[hit])
        if step % self.metric_every == 0:
            self.d_samples.append(d)
            self.order.append(m.order_parameter(state.vel))
        if step % self.conn_every == 0 and self.h.n <= self.conn_max:
            comps, lam = m.connectivity(state.pos, self.r2, self.conn_max)
            self.components.append(comps)
            self.algebraic.append(lam)
        if step % self.record_every == 0:
            self.t_rec.append(state.t)
            self.pos_rec.append(state.pos.copy())
            self.vel_rec.append(state.vel.copy())

    def collisions(self) -> list[tuple[int, int]]:
        """The distinct UAV pairs ``(i, j)``, i < j, that came closer than r1 at some step."""
        if not self.collision_keys:
            return []
        keys = np.unique(np.concatenate(self.collision_keys))
        return [(int(k) // self.h.n, int(k) % self.h.n) for k in keys]

    def min_separation(self, cutoff: float) -> float:
        if self.close_min < cutoff:
            return self.close_min
        sampled = min((nearest_distance(p) for p in self.pos_rec), default=math.inf)
        return min(sampled, self.close_min)

    def trajectory_columns(self) -> dict[str, NDArray[np.generic]]:
        """Columns of ``trajectory.parquet``: ``t, id, x, y, z, vx, vy, vz``."""
        n = self.h.n
        k = len(self.t_rec)
        pos = np.concatenate(self.pos_rec) if k else np.zeros((0, 3))
        vel = np.concatenate(self.vel_rec) if k else np.zeros((0, 3))
        return {
            "t": np.repeat(np.asarray(self.t_rec), n),
            "id": np.tile(np.asarray(self.h.ids, dtype=object), k),
            "x": pos[:, 0],
            "y": pos[:, 1],
            "z": pos[:, 2],
            "vx": vel[:, 0],
            "vy": vel[:, 1],
            "vz": vel[:, 2],
        }

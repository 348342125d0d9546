"""The recorder: what a run keeps of itself, and the metrics it makes at the end.

Every control period it checks each follower-leader distance against ``[r1, r2]`` and the
neighbour pairs against r1 (collisions); every metric interval it samples the follower-leader
distances (eq. (14)), the order parameter and the connectivity; every record interval it keeps
positions and velocities for ``trajectory.parquet`` (and, when the run loop gives them, each
follower's leader age for ``leader_age.parquet``). The minimum separation is exact whenever
it falls below the neighbour list's cutoff (every closer pair is in the list); otherwise it is
the smallest nearest-neighbour distance over the recorded samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simfc import metrics as m
from simfc.batch import BatchLayout
from simfc.neighbors import nearest_distance
from simfc.scenario import MetricsSection
from simfc.swarm import Hierarchy, SwarmState
from simfc.vec import norm_rows, unique_ints

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class Recorder:
    """Accumulates the samples of a batch of runs (one run is a batch of one).

    UAV and pair arrays are global over the batch; :meth:`replica` cuts out one run's view.
    The run loop is the only caller.
    """

    def __init__(
        self,
        hierarchies: list[Hierarchy],
        r1: float,
        r2: float,
        T0: float,
        section: MetricsSection,
    ) -> None:
        self.hs = hierarchies
        self.layout = BatchLayout.of(hierarchies)
        self.offsets = self.layout.offsets
        self.n = self.layout.n
        self.R = self.layout.R
        self.r1, self.r2, self.T0 = r1, r2, T0
        self.metric_every = max(1, round(section.interval_s / T0))
        self.record_every = max(1, round(section.record_interval_s / T0))
        self.dt_metric = self.metric_every * T0
        self.warmup_steps = math.ceil(section.warmup_s / T0 - 1e-9)
        self.conn_max = section.connectivity_max_uavs
        self.conn_every = max(1, round(section.connectivity_interval_s / T0))
        fl = [h.pairs() for h in hierarchies]
        self.follower = np.concatenate([f + o for (f, _), o in zip(fl, self.offsets, strict=False)])
        self.leader = np.concatenate([ld + o for (_, ld), o in zip(fl, self.offsets, strict=False)])
        self.pair_offsets = np.concatenate([[0], np.cumsum([len(f) for f, _ in fl])])
        p = len(self.follower)
        self.d_samples: list[FloatArray] = []
        self.d_min = np.full(p, np.inf)
        self.d_max = np.zeros(p)
        self.outside = np.zeros(p, dtype=np.int64)
        self.checked = 0
        self.t_rec: list[float] = []
        self.pos_rec: list[FloatArray] = []
        self.vel_rec: list[FloatArray] = []
        self.age_rec: list[FloatArray] = []
        self.order: list[FloatArray] = []
        self.components: list[list[int]] = [[] for _ in hierarchies]
        self.algebraic: list[list[float]] = [[] for _ in hierarchies]
        self.close_min = np.full(self.R, np.inf)
        self.collision_keys: list[IntArray] = []

    def lf_distances(self, pos: FloatArray) -> FloatArray:
        d = pos[self.follower] - pos[self.leader]
        return norm_rows(d)

    def observe(
        self,
        step: int,
        state: SwarmState,
        pair_i: IntArray,
        pair_j: IntArray,
        pair_d: FloatArray,
        leader_age: FloatArray | None = None,
    ) -> None:
        """Record the state after ``step`` control periods (``step = 0`` is the start).

        ``pair_i, pair_j, pair_d``: the neighbour list's pairs (i < j, one run each) and their
        distances. ``leader_age``: ``(n,)`` each follower's leader age (s), kept with the samples.
        """
        d = self.lf_distances(state.pos)
        np.minimum(self.d_min, d, out=self.d_min)
        np.maximum(self.d_max, d, out=self.d_max)
        if step >= self.warmup_steps:
            self.outside += (d < self.r1) | (d > self.r2)
            self.checked += 1
        if len(pair_d):
            np.minimum.at(self.close_min, self.layout.run[pair_i], pair_d)
            hit = pair_d < self.r1
            if np.any(hit):
                self.collision_keys.append(pair_i[hit] * self.n + pair_j[hit])
        if step % self.metric_every == 0:
            self.d_samples.append(d)
            self.order.append(m.order_parameters(state.vel, self.layout.run, self.R))
        if step % self.conn_every == 0:
            self._connectivity(state.pos)
        if step % self.record_every == 0:
            self.t_rec.append(state.t)
            self.pos_rec.append(state.pos.copy())
            self.vel_rec.append(state.vel.copy())
            if leader_age is not None:
                self.age_rec.append(leader_age.copy())

    def _connectivity(self, pos: FloatArray) -> None:
        """Components and algebraic connectivity of every run small enough; runs of one size
        (replicas) in one batched call."""
        sizes = self.layout.sizes
        if self.R > 1 and np.all(sizes == sizes[0]) and int(sizes[0]) <= self.conn_max:
            comps, lam = m.connectivity_many(pos, self.R, self.r2)
            for r in range(self.R):
                self.components[r].append(int(comps[r]))
                self.algebraic[r].append(float(lam[r]))
            return
        for r, h in enumerate(self.hs):
            if h.n <= self.conn_max:
                a, b = self.offsets[r], self.offsets[r + 1]
                c, lam_r = m.connectivity(pos[a:b], self.r2, self.conn_max)
                self.components[r].append(c)
                self.algebraic[r].append(lam_r)

    def replica(self, r: int) -> RecorderView:
        """Run ``r``'s samples, with its own (local) UAV indices."""
        a, b = int(self.offsets[r]), int(self.offsets[r + 1])
        pa, pb = int(self.pair_offsets[r]), int(self.pair_offsets[r + 1])
        keys = (
            unique_ints(np.concatenate(self.collision_keys))
            if self.collision_keys
            else np.zeros(0, dtype=np.int64)
        )
        ci, cj = keys // self.n, keys % self.n
        mine = (ci >= a) & (ci < b)
        return RecorderView(
            h=self.hs[r],
            r1=self.r1,
            dt_metric=self.dt_metric,
            follower=self.follower[pa:pb] - a,
            leader=self.leader[pa:pb] - a,
            d_samples=[row[pa:pb] for row in self.d_samples],
            d_min=self.d_min[pa:pb],
            d_max=self.d_max[pa:pb],
            outside=self.outside[pa:pb],
            checked=self.checked,
            t_rec=self.t_rec,
            pos_rec=[p[a:b] for p in self.pos_rec],
            vel_rec=[v[a:b] for v in self.vel_rec],
            age_rec=[x[a:b] for x in self.age_rec],
            order=[float(o[r]) for o in self.order],
            components=self.components[r],
            algebraic=self.algebraic[r],
            close_min=float(self.close_min[r]),
            collision_pairs=[
                (int(x) - a, int(y) - a) for x, y in zip(ci[mine], cj[mine], strict=True)
            ],
        )


@dataclass(frozen=True)
class RecorderView:
    """One run's samples (see :class:`Recorder`)."""

    h: Hierarchy
    r1: float
    dt_metric: float
    follower: IntArray
    leader: IntArray
    d_samples: list[FloatArray]
    d_min: FloatArray
    d_max: FloatArray
    outside: NDArray[np.int64]
    checked: int
    t_rec: list[float]
    pos_rec: list[FloatArray]
    vel_rec: list[FloatArray]
    age_rec: list[FloatArray]
    order: list[float]
    components: list[int]
    algebraic: list[float]
    close_min: float
    collision_pairs: list[tuple[int, int]]

    def collisions(self) -> list[tuple[int, int]]:
        """The distinct UAV pairs ``(i, j)``, i < j, that came closer than r1 at some step."""
        return self.collision_pairs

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

    def leader_age_columns(self) -> dict[str, NDArray[np.generic]] | None:
        """Columns of ``leader_age.parquet`` (``t, id, leader_age``, followers only), or None
        when the ages were not recorded."""
        if len(self.age_rec) != len(self.t_rec) or not self.t_rec:
            return None
        f = np.flatnonzero(self.h.parent >= 0)
        k = len(self.t_rec)
        return {
            "t": np.repeat(np.asarray(self.t_rec), len(f)),
            "id": np.tile(np.asarray(self.h.ids, dtype=object)[f], k),
            "leader_age": np.concatenate([x[f] for x in self.age_rec]),
        }

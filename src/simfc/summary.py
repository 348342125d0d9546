"""A finished run: :class:`RunResult` and its ``metrics.json`` content (:func:`summarize`).

The metrics are those of the paper (eqs (14)-(20), :mod:`simfc.metrics`) over the recorder's
samples, plus the checks of the paper's claims (Sec. V-A) and the network's counters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from simfc import metrics as m
from simfc.neighbors import NeighborList
from simfc.recorder import RecorderView
from simfc.scenario import Scenario
from simfc.swarm import SwarmState
from simfc.world import World

if TYPE_CHECKING:
    import pandas as pd

TRAJECTORY_COLUMNS = ("t", "id", "x", "y", "z", "vx", "vy", "vz")
EECR_CLAIM = 0.03  # the paper's claim (Sec. V-A): EECR below 3 % for every pair
AAD_CLAIM = 0.025  # ... and AAD below 0.025 m/s


class PairMetrics(BaseModel):
    """One follower-leader pair of ``metrics.json`` (eqs (14)-(17), (19)); distances in m."""

    model_config = ConfigDict(frozen=True, extra="allow")

    follower: str
    leader: str
    TAD: float
    AAD: float
    MAD: float
    EECR: float | None
    min_distance: float
    max_distance: float
    outside_fraction: float


class Claims(BaseModel):
    """The paper's claims (Sec. V-A), checked on this run."""

    model_config = ConfigDict(frozen=True, populate_by_name=True)

    EECR_below_3pct: bool
    AAD_below_0_025: bool = Field(alias="AAD_below_0.025")
    within_r1_r2_after_warmup: bool | None  # None: no sample after the warm-up
    no_collisions: bool


class RunMetrics(BaseModel):
    """``metrics.json`` as a typed structure (the file on disk is the plain dict).

    The paper's network-wide metrics (``NTAD``, ``NAAD`` eq. (18), ``ACM``, ``NLP`` eq. (20),
    ``D_L``), the pairs, and the checks; keys not listed here (network counters, energies per
    UAV, per-kind message statistics, ...) are kept as extra attributes.
    """

    model_config = ConfigDict(frozen=True, extra="allow")

    scenario: str
    seed: int
    controller: str
    n_uavs: int
    duration: float
    steps: int
    T0: float
    metric_interval: float
    pairs: list[PairMetrics]
    NTAD: float
    NAAD: float
    D_L: float
    ACM: float
    NLP: int | None = None
    control_messages: int
    min_separation: float | None
    collisions: int
    max_outside_fraction: float
    energy_total_J: float
    claims: Claims


@dataclass
class RunResult:
    """A finished run: its metrics (``metrics.json``) and recorded trajectory columns; for the
    replay, each follower's leader age at the recorded samples (``t, id, leader_age``) and every
    status broadcast (``t, id``: the tick that sent it, the leader).

    ``metrics`` is the plain dict written to ``metrics.json``; :attr:`typed_metrics` is the same
    content as a typed structure. The ``*_frame`` methods give pandas DataFrames.
    """

    scenario: Scenario
    metrics: dict[str, Any]
    trajectory: dict[str, NDArray[np.generic]] = field(repr=False)
    leader_age: dict[str, NDArray[np.generic]] | None = field(default=None, repr=False)
    broadcasts: dict[str, NDArray[np.generic]] | None = field(default=None, repr=False)

    @property
    def typed_metrics(self) -> RunMetrics:
        """The metrics as a :class:`RunMetrics` (validated; raises on a malformed dict)."""
        return RunMetrics.model_validate(self.metrics)

    def trajectory_frame(self) -> pd.DataFrame:
        """One row per UAV per recorded sample: ``t, id, x, y, z, vx, vy, vz`` (SI, ENU)."""
        import pandas as pd

        return pd.DataFrame({k: self.trajectory[k] for k in TRAJECTORY_COLUMNS})

    def pairs_frame(self) -> pd.DataFrame:
        """One row per follower-leader pair: ``follower, leader, TAD, AAD, MAD, EECR, ...``."""
        import pandas as pd

        return pd.DataFrame(self.metrics["pairs"])

    def messages_frame(self) -> pd.DataFrame:
        """One row per message kind (``status``, ``location``, ``beacon``, pings): messages
        sent, receptions offered and delivered, delivery ratio, delay mean and 95th percentile."""
        import pandas as pd

        rows = [{"kind": k, **v} for k, v in sorted(self.metrics.get("messages", {}).items())]
        return pd.DataFrame(rows)


def _clean(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def summarize(
    world: World, state: SwarmState, rec: RecorderView, nl: NeighborList
) -> dict[str, Any]:
    """The run's ``metrics.json`` content."""
    h = world.hierarchy
    d = np.asarray(rec.d_samples)
    D_L = float(state.distance[h.root])
    pm = m.pair_metrics(d, rec.dt_metric, D_L)
    n_t = d.shape[0] - 1
    ntad, naad = m.network_totals(pm, n_t, rec.dt_metric)
    outside = rec.outside / max(rec.checked, 1)
    pairs = [
        {
            "follower": h.ids[f],
            "leader": h.ids[lead],
            "TAD": float(pm.TAD[k]),
            "AAD": float(pm.AAD[k]),
            "MAD": float(pm.MAD[k]),
            "EECR": _clean(float(pm.EECR[k])),
            "min_distance": float(rec.d_min[k]),
            "max_distance": float(rec.d_max[k]),
            "outside_fraction": float(outside[k]),
        }
        for k, (f, lead) in enumerate(zip(rec.follower.tolist(), rec.leader.tolist(), strict=True))
    ]
    collisions = rec.collisions()
    root_energy = float(state.energy[h.root])
    energy = {h.ids[i]: float(state.energy[i]) for i in range(h.n)}
    eecr_ok = bool(np.all(pm.EECR < EECR_CLAIM)) if len(pm.EECR) else True
    aad_ok = bool(np.all(pm.AAD < AAD_CLAIM)) if len(pm.AAD) else True
    return {
        "scenario": world.scenario.scenario.name,
        "seed": world.scenario.scenario.seed,
        "controller": world.scenario.flocking.controller,
        "n_uavs": h.n,
        "duration": n_t * rec.dt_metric,
        "steps": world.steps,
        "T0": world.T0,
        "metric_interval": rec.dt_metric,
        "pairs": pairs,
        "NTAD": ntad,
        "NAAD": naad,
        "D_L": D_L,
        "min_separation": _clean(rec.min_separation(nl.cutoff)),
        "collisions": len(collisions),
        "collision_pairs": [[h.ids[a], h.ids[b]] for a, b in collisions[:50]],
        "max_outside_fraction": float(outside.max()) if len(outside) else 0.0,
        "order": {"mean": float(np.mean(rec.order)), "min": float(np.min(rec.order))},
        "connectivity": {
            "components_max": max(rec.components) if rec.components else None,
            "algebraic_min": _clean(min(rec.algebraic)) if rec.algebraic else None,
            "algebraic_mean": _clean(float(np.mean(rec.algebraic))) if rec.algebraic else None,
        },
        "energy_J": energy,
        "energy_total_J": float(state.energy.sum()),
        "extra_energy_ratio": {
            h.ids[i]: (float(state.energy[i]) - root_energy) / root_energy
            for i in range(h.n)
            if i != h.root and root_energy > 0
        },
        "claims": {
            "EECR_below_3pct": eecr_ok,
            "AAD_below_0.025": aad_ok,
            # None: no sample after the warm-up (a run no longer than metrics.warmup_s)
            "within_r1_r2_after_warmup": bool(np.all(outside == 0.0)) if rec.checked else None,
            "no_collisions": len(collisions) == 0,
        },
    }

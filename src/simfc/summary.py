"""A finished run: :class:`RunResult` and its ``metrics.json`` content (:func:`summarize`).

The metrics are those of the paper (eqs (14)-(20), :mod:`simfc.metrics`) over the recorder's
samples, plus the checks of the paper's claims (Sec. V-A) and the network's counters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc import metrics as m
from simfc.neighbors import NeighborList
from simfc.recorder import RecorderView
from simfc.scenario import Scenario
from simfc.swarm import SwarmState
from simfc.world import World

EECR_CLAIM = 0.03  # the paper's claim (Sec. V-A): EECR below 3 % for every pair
AAD_CLAIM = 0.025  # ... and AAD below 0.025 m/s


@dataclass
class RunResult:
    """A finished run: its metrics (``metrics.json``) and recorded trajectory columns."""

    scenario: Scenario
    metrics: dict[str, Any]
    trajectory: dict[str, NDArray[np.generic]] = field(repr=False)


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
            "within_r1_r2_after_warmup": bool(np.all(outside == 0.0)),
            "no_collisions": len(collisions) == 0,
        },
    }

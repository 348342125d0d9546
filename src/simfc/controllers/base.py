"""What a controller is given and what it returns.

A controller is a pure function ``(obs, params) -> target velocity``: ``obs`` is what each UAV
*knows* (never the true state of the world), one row per UAV, and the result is one target
velocity ``(n, 3)`` per row. The simulator calls it once per control period for all UAVs at
once; a field agent calls it with a single row. The root's row is ignored (the root flies its
trajectory); rows without leader knowledge get a hold command (zero velocity).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from simfc.dynamics import clip_norm
from simfc.scenario import FlockingSection, SensingSection
from simfc.vec import dot_rows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class FlockingParams:
    """Controller parameters (paper eqs (1)-(8), Table 1).

    Attributes:
        r1: minimum safe distance R_min (m). r2: maximum link distance R_max (m).
        k1, k2: speed reconciliation gains of eq. (6) (1/s).
        v_max: speed limit of eq. (8) (m/s).
        r_threat: radius of the threat set (3) and potential (5) (m); 0 means r1, the
            paper's (:func:`simfc.separation.threat_radius`).
        priority: separation before following (the layer scheme): the speed limit of eq. (8)
            scales the follow term first, never the repulsion (False: eq. (8) as printed).
        dz_max: the largest vertical offset from its layer a UAV may take to resolve a threat
            (m); 0: no vertical resolution (the paper's horizontal commands).
        horizon_s: threats are judged at the pair's closest approach within this time
            (:func:`simfc.separation.closest_approach`); 0: at the present offset (the paper).
        band_in, band_out: the distances from the leader at which eq. (4)'s potential starts
            (m); 0: r1 and r2, the paper's. The layer scheme keeps a margin inside the
            annulus (:meth:`simfc.formation.Envelope.of`): a follower pushed out by a steady
            drift settles where the potential's pull balances it, ``drift / (2 k1)`` beyond
            the band's edge, which must still be inside [r1, r2].
        alt_gain: the vehicles' altitude-hold gain (1/s, ``vehicle.altitude_gain_per_s``): a
            vertical command of ``v`` m/s holds a UAV ``v / alt_gain`` m off its layer.
        chase_clear: with ``priority``, a threatened UAV outside its band keeps the part of
            its follow term that closes on no threat (else it drops the whole term): the layer
            scheme where the fixes tell bearings (:func:`simfc.separation.hold_when_hemmed`).
        band_pull: the gain of a quadratic well that pulls a follower back inside the outer
            ``BAND_PULL_SPAN`` of its band (:func:`simfc.controllers.simfc.follow_gradient`;
            0: none, the paper's; an option, off by default).
        chase_radius: with ``chase_clear``, the follow term is cleared only of the threats
            estimated closer than this now (m; 0: of every threat, also those the horizon
            foresees): the scheme's own radius where the threat radius is widened for the
            fixes to tell bearings at all (:func:`simfc.separation.widened_for_bearings`),
            so that the crowd of a wide radius does not hold a follower outside its annulus;
            the other threats are still repelled and their closing speed cancelled.
    """

    r1: float
    r2: float
    k1: float
    k2: float
    v_max: float
    r_threat: float = 0.0
    priority: bool = False
    dz_max: float = 0.0
    horizon_s: float = 0.0
    band_in: float = 0.0
    band_out: float = 0.0
    alt_gain: float = 1.0
    chase_clear: bool = False
    band_pull: float = 0.0
    chase_radius: float = 0.0

    @property
    def band(self) -> tuple[float, float]:
        """The distances (m) at which eq. (4)'s potential acts."""
        return (self.band_in or self.r1, self.band_out or self.r2)

    @property
    def threat(self) -> float:
        """The threat radius in use (m)."""
        return self.r_threat if self.r_threat > 0.0 else self.r1

    @classmethod
    def from_section(
        cls, s: FlockingSection, sensing: SensingSection | None = None
    ) -> FlockingParams:
        from simfc.formation import Envelope
        from simfc.separation import (
            hold_when_hemmed,
            scheme_radius,
            threat_radius,
            widened_for_bearings,
        )

        layer = s.threat_scope == "layer"
        sensing = sensing or SensingSection()
        env = Envelope.of(s.r1_m, s.r2_m)
        return cls(
            r1=s.r1_m,
            r2=s.r2_m,
            k1=s.k1,
            k2=s.k2,
            v_max=s.v_max_mps,
            r_threat=threat_radius(s, sensing),
            priority=layer,
            horizon_s=s.threat_horizon_s if layer else 0.0,
            band_in=env.inner if layer else 0.0,
            band_out=env.outer if layer else 0.0,
            chase_clear=layer and hold_when_hemmed(sensing, s),
            band_pull=s.band_pull if layer else 0.0,
            chase_radius=scheme_radius(s.r1_m) if widened_for_bearings(sensing, s) else 0.0,
        )


@dataclass(frozen=True)
class Observation:
    """What each controlled UAV knows at time ``t``; row i is UAV i.

    Attributes:
        pos: own position estimate ``(n, 3)`` (m).
        vel: own velocity ``(n, 3)`` (m/s).
        has_leader: ``(n,)`` True where leader knowledge exists.
        leader_pos: the leader's last known position ``(n, 3)`` (m), at its time stamp.
        leader_vel: the leader's last known velocity ``(n, 3)`` (m/s).
        leader_omega: the leader's last known turn rate ``(n,)`` (rad/s).
        leader_age: time since that state was valid ``(n,)`` (s), >= 0; eq. (9) predicts
            across it.
        pair_i: ``(p,)`` row of the UAV that knows of a neighbour.
        pair_offset: ``(p, 3)`` known ``q_i - q_j`` (m).
        pair_vel: ``(p, 3)`` known velocity of the neighbour j (m/s).
        pair_threat: ``(p,)`` j is in i's threat set (eq. (3), or eq. (12) from RSS).
        pair_rank: ``(p,)`` ``sign(i - j)`` of the pair's indices (the frame's sender gives j;
            None where not given): a tie-break both UAVs of a pair agree on, e.g. which of
            them takes the upper side in a vertical resolution.
        pair_leader: ``(p,)`` j is i's own leader (None: never), which flies its own path and
            does not give way to its followers: i takes the whole of a closing speed.
        layer_dz: ``(n,)`` own (barometric) altitude minus one's layer's (m), where a UAV
            hemmed in by threats above and below may hold where it is (None: it may not,
            :func:`simfc.controllers.simfc.vertical_resolution`).
    """

    pos: FloatArray
    vel: FloatArray
    has_leader: BoolArray
    leader_pos: FloatArray
    leader_vel: FloatArray
    leader_omega: FloatArray
    leader_age: FloatArray
    pair_i: IntArray
    pair_offset: FloatArray
    pair_vel: FloatArray
    pair_threat: BoolArray
    pair_rank: IntArray | None = None
    pair_leader: BoolArray | None = None
    layer_dz: FloatArray | None = None

    @property
    def n(self) -> int:
        return int(self.pos.shape[0])

    def row(self, i: int) -> Observation:
        """Row ``i`` as a one-row Observation (its pairs re-indexed to 0): what a field agent,
        which knows only itself, gives its controller."""
        sel = self.pair_i == i
        r = slice(i, i + 1)
        return Observation(
            pos=self.pos[r],
            vel=self.vel[r],
            has_leader=self.has_leader[r],
            leader_pos=self.leader_pos[r],
            leader_vel=self.leader_vel[r],
            leader_omega=self.leader_omega[r],
            leader_age=self.leader_age[r],
            pair_i=np.zeros(int(sel.sum()), dtype=np.int64),
            pair_offset=self.pair_offset[sel],
            pair_vel=self.pair_vel[sel],
            pair_threat=self.pair_threat[sel],
            pair_rank=None if self.pair_rank is None else self.pair_rank[sel],
            pair_leader=None if self.pair_leader is None else self.pair_leader[sel],
            layer_dz=None if self.layer_dz is None else self.layer_dz[r],
        )


class Controller(Protocol):
    """The controller signature."""

    def __call__(self, obs: Observation, params: FlockingParams) -> FloatArray: ...


def horizontal_command(v: FloatArray, obs: Observation, v_max: float) -> FloatArray:
    """A baseline's last step: drop the vertical part (the dynamics hold each layer's
    altitude), clip the speed to ``v_max``, zero the rows without leader knowledge."""
    v[:, 2] = 0.0
    out = clip_norm(v, v_max)
    out[~obs.has_leader] = 0.0
    return out


LEADER_MATCH_M = 1e-9  # a pair this close to the leader's own offset is the leader itself


@dataclass(frozen=True)
class KnownPairs:
    """The neighbours a baseline steers by: ``(p,)`` row ``i``, ``(p, 3)`` offset
    ``q_i - q_j`` and ``(p, 3)`` velocity of j, and ``(p,)`` whether j is i's leader."""

    i: IntArray
    offset: FloatArray
    vel: FloatArray
    is_leader: BoolArray


def pairs_with_leader(obs: Observation, q_L: FloatArray, v_L: FloatArray) -> KnownPairs:
    """The known neighbour pairs, each follower's leader among them.

    A follower knows its leader's state (the status it received, ``q_L``, ``v_L`` predicted
    by eq. (9)); with realistic sensing that state is kept as leader knowledge, not in the
    neighbour table, so the baselines that keep apart from every UAV they know (the leader
    included) add it here. With ideal sensing the leader may already be a pair (its offset
    is then exactly ``q_i - q_L``): that pair is replaced, so no UAV counts twice.

    Args:
        obs: the observation. q_L, v_L: ``(n, 3)`` each row's leader now (eq. (9)).
    """
    rows = np.flatnonzero(obs.has_leader)
    keep = np.ones(len(obs.pair_i), dtype=bool)
    if obs.pair_leader is not None:  # the sensing core marked the leader's pairs
        keep = ~obs.pair_leader
    elif len(obs.pair_i) and len(rows):
        own = obs.pos[obs.pair_i] - q_L[obs.pair_i]
        diff = obs.pair_offset - own
        keep = ~(obs.has_leader[obs.pair_i] & (dot_rows(diff, diff) <= LEADER_MATCH_M**2))
    return KnownPairs(
        i=np.concatenate([obs.pair_i[keep], rows]).astype(np.int64),
        offset=np.concatenate([obs.pair_offset[keep], obs.pos[rows] - q_L[rows]]),
        vel=np.concatenate([obs.pair_vel[keep], v_L[rows]]),
        is_leader=np.concatenate([np.zeros(int(keep.sum()), dtype=bool), np.ones(len(rows), bool)]),
    )


def within(pairs: KnownPairs, radius: float) -> KnownPairs:
    """The pairs closer than ``radius`` (m)."""
    keep = dot_rows(pairs.offset, pairs.offset) < radius * radius
    return KnownPairs(pairs.i[keep], pairs.offset[keep], pairs.vel[keep], pairs.is_leader[keep])

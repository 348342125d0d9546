"""Sensing: what each UAV knows, built into the controller's :class:`Observation`.

``ideal`` sensing gives every UAV the true current state of its leader (age 0) and the true
offsets of its neighbours, with the threat set by eq. (3), ``d_ij < r1``. It is the
perfect-knowledge path, kept for ablation and as the reference the realistic path is compared
with.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from simfc.controllers.base import Observation
from simfc.swarm import SwarmState

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def ideal_observation(
    state: SwarmState,
    leader: IntArray,
    has_leader: BoolArray,
    pair_i: IntArray,
    pair_j: IntArray,
    pair_offset: FloatArray,
    r1: float,
) -> Observation:
    """Perfect knowledge of the leader (``leader[i]``) and of the neighbour pairs ``(i, j)``.

    Args:
        state: the true state. leader: ``(n,)`` leader of each UAV (the root: itself).
        has_leader: ``(n,)`` False for the root. pair_i, pair_j: directed neighbour pairs;
            pair_offset: their true offsets ``q_i - q_j``.
        r1: the safe distance of eq. (3) (m).
    """
    d2 = np.einsum("ij,ij->i", pair_offset, pair_offset)
    return Observation(
        pos=state.pos,
        vel=state.vel,
        has_leader=has_leader,
        leader_pos=state.pos[leader],
        leader_vel=state.vel[leader],
        leader_omega=state.omega[leader],
        leader_age=np.zeros(len(leader)),
        pair_i=pair_i,
        pair_offset=pair_offset,
        pair_vel=state.vel[pair_j],
        pair_threat=d2 < r1 * r1,
    )

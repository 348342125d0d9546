"""What a follower does when it is left without a leader (the orphan failsafe).

A follower whose leader has been silent for ``sensing.leader_timeout_s`` holds its position
(the simulator's rule: no leader knowledge, and the field agent holds rather than drifts). If
nobody takes the leader's place, holding must not last for ever: :func:`orphan_action` says
when to give up. The election of a successor (another engineer's work) is to call it with
``has_successor`` set when it has found one to follow; today no successor is ever elected, so
every orphan ends its flight after the time-out.

Time-outs are vehicle seconds, counted from the moment the follower started holding:

- ``orphan_timeout_s`` (``--orphan-timeout``, default :data:`ORPHAN_TIMEOUT_S`) for a follower
  that heard its leader before and lost it;
- ``start_timeout_s + orphan_timeout_s`` for one that never heard its leader (the leader may
  still be arming: the root waits ``start_timeout_s`` for the swarm to get airborne).

The action is to land where it is (LAND on ArduPilot, AUTO.LAND on PX4), whatever
``--on-stop`` says: a swarm that has lost its leaders is not handed over in LOITER.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ORPHAN_TIMEOUT_S = 30.0
OrphanAction = Literal["hold", "land"]


@dataclass(frozen=True)
class OrphanPolicy:
    """``timeout_s``: vehicle s of holding before giving up; ``start_timeout_s``: the root's
    wait for the swarm (added for a leader never heard)."""

    timeout_s: float = ORPHAN_TIMEOUT_S
    start_timeout_s: float = 60.0


def orphan_action(
    holding_s: float, heard_leader: bool, has_successor: bool, policy: OrphanPolicy
) -> OrphanAction:
    """``hold`` while there is still reason to wait, else ``land``.

    Args:
        holding_s: vehicle seconds since the follower started holding (leader silent or
            never heard).
        heard_leader: it heard its leader at some point (a silent leader, not a late one).
        has_successor: a new leader has been elected for it (the election decides; the
            follower then follows that one and is no orphan).
        policy: the time-outs.
    """
    if has_successor:
        return "hold"
    limit = policy.timeout_s if heard_leader else policy.start_timeout_s + policy.timeout_s
    return "land" if holding_s >= limit else "hold"

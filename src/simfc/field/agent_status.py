"""What an agent tells about itself: its counters (logged every few seconds and at the end)
and its status file (``DIR/status/ID.json``, rewritten a few times a second, read by ``swarm
up``'s live table and ``simfc swarm status``).
"""

from __future__ import annotations

import math
import os
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from simfc.field.agent import Agent


def counters(agent: Agent) -> dict[str, Any]:
    """The ``counters`` record of the flight log: messages, datagrams, set-points, PingAll."""
    ping = agent.ping_final or ping_summary(agent)
    proto = agent.core.proto
    return {
        "type": "counters",
        "sent": {k: n for k, n in agent.core.logical.items() if n},
        "hello": agent.hello,
        "datagrams_sent": agent.radio.sent if agent.radio else 0,
        "rx": dict(agent.verifier.counts),
        "received": dict(agent.received),
        "ignored": agent.ignored,
        "status_broadcasts": int(proto.status_sent.sum()) if proto else 0,
        "leader_state_changes": int(proto.changes.sum()) if proto else 0,
        "setpoints": agent.setpoints,
        "prefix_positions": agent.prefix_positions,
        "coalesced_positions": agent.coalesced,
        "ping": ping,
        "exit": agent.exit_code,
    }


def ping_summary(agent: Agent) -> dict[str, Any] | None:
    """This UAV's PingAll results so far (pings still within their time-out not judged)."""
    if agent.core.ping is None or math.isnan(agent.t):
        return None
    summary = agent.core.ping.summary(agent.t, agent.i, agent.i + 1)
    return {k: (x if math.isfinite(x) else None) for k, x in summary.items()}


def status(agent: Agent) -> dict[str, Any]:
    """The status file's content: phase, mode, link, leader, clocks, datagram counts."""
    link, core = agent.link, agent.core
    hb_age = (
        time.monotonic() - link.last_heartbeat
        if link and math.isfinite(link.last_heartbeat)
        else None
    )
    t = None if math.isnan(agent.t) else agent.t
    return {
        "id": agent.uav_id,
        "pid": os.getpid(),
        "wall": time.time(),
        "autopilot": link.flavour.name if link and link.autopilot else None,
        "role": "root" if core.is_root else ("leader" if core.children else "follower"),
        "phase": agent.phase.name,
        "reason": agent.reason,
        "mode": link.mode_name() if link else "-",
        "armed": bool(link and link.armed),
        "link": "lost"
        if link and link.lost.done()
        else ("ok" if hb_age is not None else "connecting"),
        "heartbeat_age_s": hb_age,
        "t": t,
        "mission_t": None if agent.t_mission is None or t is None else t - agent.t_mission,
        "leader": None if core.is_root else agent.h.ids[core.leader],
        "leader_age_s": agent.leader_age,
        "d_leader_m": agent.d_leader,
        "clock_rate": agent.clock.rate,
        "accepted": agent.verifier.counts.get("accepted", 0),
        "dropped": sum(n for k, n in agent.verifier.counts.items() if k not in ("accepted", "own")),
        "finished": agent.finished,
        "exit": agent.exit_code if agent.finished else None,
    }

"""Getting one vehicle from the ground into the flocking phase, the ArduPilot or the PX4 way.

:func:`check_limits` reads the autopilot's speed caps and refuses, warns or (asked to) raises
them (:mod:`simfc.field.limits`); :func:`restore_limits` puts raised values back.
:func:`request_telemetry` asks for the position stream; :func:`setup` waits for a fix and
:func:`launch` runs the autopilot's sequence (``docs/field.md`` lists both with sources):

- ArduPilot Copter: GUIDED (mode 4), arm (retried while the pre-arm checks fail),
  MAV_CMD_NAV_TAKEOFF to the layer's altitude, no velocity set-point until it is reached;
- PX4: wait for a 3-D GNSS fix, HOME_POSITION (asked for with MAV_CMD_REQUEST_MESSAGE),
  LOCAL_POSITION_NED and SYS_STATUS's pre-arm bit; stream zero velocity set-points for
  :data:`OFFBOARD_PRESTREAM_S` of vehicle time; OFFBOARD (main mode 6), still disarmed; arm;
  climb by upward velocity set-points (the altitude hold's, toward the layer's altitude)
  until the altitude is reached. The set-points keep streaming with every position message
  from then on, so PX4's COM_OF_LOSS_T never runs out.
"""

from __future__ import annotations

import asyncio
import sys
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from simfc.errors import InputError
from simfc.field import limits
from simfc.field import vehicle as v
from simfc.field.autopilot import PX4_HOLD, PX4_OFFBOARD
from simfc.field.wire import Phase

if TYPE_CHECKING:
    from simfc.field.agent import Agent

OFFBOARD_PRESTREAM_S = 1.5  # vehicle s of set-points before asking for OFFBOARD (> 2 Hz rule)
MSG_HOME_POSITION = 242
MSG_GPI, MSG_LPN = 33, 32  # GLOBAL_POSITION_INT, LOCAL_POSITION_NED
OFFBOARD_REENTRIES = 5
TAKEOFF_TRIES = 3  # ArduPilot: arm and take off again if it disarmed before the take-off


async def check_limits(agent: Agent) -> None:
    """Read the limit parameters; warn, refuse (InputError, exit 2) or raise them.

    Raises:
        InputError: a cap below what the mission needs, and ``--set-vehicle-limits`` not given.
    """
    link = agent.link
    assert link is not None
    ap = link.flavour
    values = {p.name: await link.get_param(p.name) for p in ap.limits}
    checks = limits.judge(ap, values, agent.sc, agent.core.world)
    agent.limit_checks = checks
    for c in checks:
        if c.verdict in ("unknown", "note"):
            agent.event(f"limit_{c.verdict}", c.describe())
    low = [c for c in checks if c.verdict in ("note", "warn", "refuse")]
    if not low:
        return
    if agent.cfg.set_vehicle_limits:
        for name, value in limits.raised_values(checks).items():
            old = values[name]
            got = await link.set_param(name, value)
            if got is None or abs(got - value) > 1e-3 * max(1.0, value):
                raise InputError(
                    "--set-vehicle-limits", f"the vehicle did not take {name} = {value:g}"
                )
            assert old is not None
            agent.limits_saved[name] = old
            agent.event("limit_set", f"{name} {old:g} -> {value:g} (restored at the end)")
        return
    for c in low:
        if c.verdict == "warn":
            agent.event("limit_warning", c.describe())
            print(f"simfc agent {agent.uav_id}: warning: {c.describe()}", file=sys.stderr)
    refused = [c for c in low if c.verdict == "refuse"]
    if refused:
        raise InputError(
            "--set-vehicle-limits",
            f"{refused[0].describe()}: the mission cannot be flown "
            "(give --set-vehicle-limits to raise it for the flight)",
        )


async def restore_limits(agent: Agent) -> None:
    """Put back every parameter :func:`check_limits` raised."""
    link = agent.link
    if link is None or link.lost.done() or not agent.limits_saved:
        return
    for name, old in list(agent.limits_saved.items()):
        got = await link.set_param(name, old)
        if got is not None and abs(got - old) <= 1e-3 * max(1.0, abs(old)):
            del agent.limits_saved[name]
            agent.event("limit_restored", f"{name} = {old:g}")
        else:
            agent.event("limit_not_restored", f"{name} is still not {old:g}")


async def request_telemetry(agent: Agent, interval_s: float, tries: int = 5) -> None:
    """Ask for GLOBAL_POSITION_INT and LOCAL_POSITION_NED every ``interval_s`` (vehicle s),
    again every 2 s until the first position arrives (raises SetupError after ``tries``)."""
    link = agent.link
    assert link is not None
    agent.reason = "requesting telemetry"
    for _ in range(tries):
        await link.request_interval(MSG_GPI, interval_s)
        await link.request_interval(MSG_LPN, interval_s)
        task: asyncio.Future[Any] = asyncio.ensure_future(agent.telemetry.wait())
        try:
            await asyncio.wait([task, link.lost], timeout=2.0)
        finally:
            task.cancel()
        if agent.telemetry.is_set() or link.lost.done():
            break
    if not agent.telemetry.is_set():
        raise v.SetupError("the vehicle sends no GLOBAL_POSITION_INT")


async def setup(agent: Agent) -> None:
    """Wait for a fix (bounded: 1 s per round), then take off the autopilot's way."""
    link = agent.link
    assert link is not None
    agent.reason = "waiting for a position fix"
    for _ in range(int(agent.cfg.arm_timeout_s) + 1):
        if agent.fix.is_set():
            break
        await link.next_heartbeat(1.0)
    await launch(agent)


async def watch_offboard(agent: Agent) -> None:
    """PX4 in flight: back to OFFBOARD after a set-point loss failsafe (:func:`keep_offboard`);
    the agent lands (``done``) if that keeps failing."""
    link = agent.link
    assert link is not None
    try:
        while not agent.done.is_set() and agent.phase in (Phase.FLOCKING, Phase.HOLD):
            await link.next_heartbeat(2.0)
            await keep_offboard(agent)
    except v.SetupError as exc:
        agent.reason = str(exc)
        agent.done.set()
    except v.LinkLostError:
        return


async def launch(agent: Agent) -> None:
    """From the ground to the layer's altitude (raises SetupError, LinkLostError)."""
    link = agent.link
    assert link is not None
    if link.flavour.name == "px4":
        await _launch_px4(agent)
    else:
        await _launch_ardupilot(agent)


async def _launch_ardupilot(agent: Agent) -> None:
    link = agent.link
    assert link is not None
    agent.reason = "GUIDED"
    await link.set_mode(v.GUIDED)
    agent.event("mode", "GUIDED")
    alt = agent.core.z_ref
    for attempt in range(1, TAKEOFF_TRIES + 1):
        agent.reason = "arming"
        attempts = await link.arm(
            agent.cfg.arm_timeout_s, log=lambda s: agent.event("arming_refused", s)
        )
        agent.event("armed", f"after {attempts} attempt(s)")
        agent.reason = f"taking off to {alt:.1f} m"
        try:
            await link.takeoff(alt)
            break
        except v.SetupError:
            if link.armed or attempt == TAKEOFF_TRIES:
                raise
            # Copter disarms by itself DISARM_DELAY (10 vehicle s) after arming without a
            # take-off: a stalled companion (or a sped-up vehicle) can miss that window
            agent.event("disarmed_before_takeoff", "the vehicle disarmed itself: arming again")
    agent.event("takeoff", f"to {alt:.1f} m")
    while agent.rel_alt < alt - 0.5:
        if not link.armed:
            raise v.SetupError("the vehicle disarmed during take-off")
        await link.next_heartbeat(5.0)


async def _launch_px4(agent: Agent) -> None:
    link = agent.link
    assert link is not None
    agent.reason = "waiting for PX4's pre-arm conditions"
    deadline = time.monotonic() + agent.cfg.arm_timeout_s
    while missing := link.prearm_missing():
        if time.monotonic() > deadline:
            raise v.SetupError(
                f"PX4 not ready to arm after {agent.cfg.arm_timeout_s:g} s "
                f"(missing: {', '.join(missing)})"
            )
        if not link.home_seen:
            await link.request_message(MSG_HOME_POSITION)
        await link.next_heartbeat(1.0)
    agent.event("prearm_ready", "3-D fix, home, local position, pre-arm checks")
    agent.setup_cmd = np.zeros(3)  # from now on streamed with every position message
    t_start = agent.t
    agent.reason = "streaming set-points before OFFBOARD"
    for _ in range(60):  # bounded: heartbeats come at 1 Hz of vehicle time
        if agent.t - t_start >= OFFBOARD_PRESTREAM_S:
            break
        await link.next_heartbeat(2.0)
    agent.reason = "OFFBOARD"
    await link.set_mode(PX4_OFFBOARD)
    agent.event("mode", "OFFBOARD")
    agent.reason = "arming"
    attempts = await link.arm(
        agent.cfg.arm_timeout_s, log=lambda s: agent.event("arming_refused", s)
    )
    agent.event("armed", f"after {attempts} attempt(s)")
    alt = agent.core.z_ref
    agent.reason = f"taking off to {alt:.1f} m"
    agent.climbing = True
    agent.event("takeoff", f"to {alt:.1f} m by velocity set-points in OFFBOARD")
    while agent.rel_alt < alt - 0.5:
        if not link.armed:
            raise v.SetupError("the vehicle disarmed during take-off")
        await keep_offboard(agent)
        await link.next_heartbeat(5.0)


async def keep_offboard(agent: Agent) -> None:
    """PX4 left OFFBOARD for Hold (its set-point loss failsafe: the stream stalled for
    COM_OF_LOSS_T, e.g. on a busy companion): ask for OFFBOARD again, up to
    :data:`OFFBOARD_REENTRIES` times a flight. Any other mode is someone else's choice (a pilot,
    a GCS) and is left alone.

    Raises:
        SetupError: still out of OFFBOARD after the re-entries.
    """
    link = agent.link
    assert link is not None
    if link.flavour.name != "px4" or link.mode == PX4_OFFBOARD or link.mode != PX4_HOLD:
        return
    if agent.offboard_reentries >= OFFBOARD_REENTRIES:
        raise v.SetupError(f"PX4 left OFFBOARD {agent.offboard_reentries + 1} times")
    agent.offboard_reentries += 1
    agent.event("offboard_lost", f"PX4 in {link.mode_name()}: asking for OFFBOARD again")
    await link.set_mode(PX4_OFFBOARD, timeout_s=5.0)

"""The MAVLink link against the vehicle simulator, in one event loop on 127.0.0.1.

Checks the ArduPilot Copter behaviours the agent relies on: heartbeat fields, mode changes
acknowledged (SET_MODE acked as command 11), arming refused with MAV_RESULT_FAILED until the
EKF has settled, take-off only when armed in GUIDED, velocity setpoints tracked and timed
out, telemetry at the requested interval on the vehicle's own (sped-up) clock, LAND
disarming on the ground, and the link declared lost when the vehicle goes away.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

import numpy as np
import pytest

from simfc import scenario
from simfc.field import vehicle as v
from simfc.field.frames import Reference, geodetic_to_enu
from simfc.field.vehicle_sim import VehicleServer, VehicleSim

from .helpers import free_base

REF = Reference(-35.363261, 149.165230, 584.0)
SPEED = 20.0


async def _with_vehicle(body: Any, settle_s: float = 4.0, **sim_kw: Any) -> Any:
    sc = scenario.load("prototype", ["wind.gust_sigma_mps=0", "wind.mean_mps=0"])
    sim = VehicleSim(sc, 2, REF, speed=SPEED, ekf_settle_s=settle_s, **sim_kw)
    port = free_base(1, 1)
    server = VehicleServer(sim, "127.0.0.1", port)
    server.open()
    task = asyncio.create_task(server.run())
    link = await v.VehicleLink.connect(f"tcp:127.0.0.1:{port}", 3.0, link_timeout_s=1.0)
    try:
        return await asyncio.wait_for(body(link, sim, server), 30.0)
    finally:
        await link.close()
        server.stopped.set()
        await task
        server.close()


def test_arming_guided_takeoff_velocity_land() -> None:
    acks: list[tuple[int, int]] = []
    gpi: list[Any] = []

    async def body(link: v.VehicleLink, sim: VehicleSim, server: VehicleServer) -> dict[str, Any]:
        out: dict[str, Any] = {}
        link.on("COMMAND_ACK", lambda m: acks.append((m.command, m.result)))
        link.on("GLOBAL_POSITION_INT", gpi.append)
        await link.wait_heartbeat(3.0)
        out["mode0"] = link.mode
        assert await link.request_interval(33, 0.1) == 0
        # takeoff is refused on the ground, disarmed
        out["takeoff_disarmed"] = await link.command(
            v.mavutil().mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0
        )
        # SET_MODE (the deprecated message) is acknowledged for "command" 11, as ArduPilot does
        link.mav.set_mode_send(link.target_system, 1, v.LOITER)
        await link.next_heartbeat(2.0)
        await link.set_mode(v.GUIDED)
        out["mode1"] = link.mode
        refusals: list[str] = []
        w0, t0 = time.monotonic(), sim.t
        out["attempts"] = await link.arm(timeout_s=10.0, retry_s=0.05, log=refusals.append)
        out["refusals"] = refusals
        out["armed_at"] = sim.t
        await link.takeoff(10.0)
        while not gpi or gpi[-1].relative_alt < 9500:
            await asyncio.sleep(0.02)
        out["climbed_t"] = sim.t
        for _ in range(60):  # 2 m/s east at about 30 Hz of vehicle time
            link.send_velocity((2.0, 0.0, 0.0))
            await asyncio.sleep(0.03 / 1.0)
        m = gpi[-1]
        out["vel_en"] = (m.vy / 100.0, m.vx / 100.0)
        last = m.time_boot_ms
        await asyncio.sleep(4.0 / SPEED * 2)  # > GUID_TIMEOUT (3 s) of vehicle time, no setpoint
        out["after_timeout"] = np.hypot(gpi[-1].vx, gpi[-1].vy) / 100.0
        out["rate"] = (
            (gpi[-1].time_boot_ms - gpi[0].time_boot_ms) / 1000.0 / (time.monotonic() - w0)
        )
        out["interval_ms"] = float(np.median(np.diff([g.time_boot_ms for g in gpi[-20:]])))
        out["moved_e"] = float(geodetic_to_enu(REF, m.lat / 1e7, m.lon / 1e7, m.alt / 1e3)[0])
        await link.set_mode(v.LAND)
        while link.armed:
            await link.next_heartbeat(2.0)
        out["landed_alt"] = gpi[-1].relative_alt / 1000.0
        out["t_span"] = (last, t0)
        return out

    out = asyncio.run(_with_vehicle(body))
    assert out["mode0"] == v.STABILIZE and out["mode1"] == v.GUIDED
    assert out["takeoff_disarmed"] == 4  # MAV_RESULT_FAILED
    assert (11, 0) in acks  # SET_MODE acked as command 11, ACCEPTED
    # refused with MAV_RESULT_FAILED and the pre-arm reason until the EKF settled (4 s)
    assert out["attempts"] > 1 and all("FAILED" in r and "PreArm" in r for r in out["refusals"])
    assert out["armed_at"] >= 4.0
    assert (400, 4) in acks and (400, 0) in acks
    assert out["vel_en"][0] == pytest.approx(2.0, abs=0.3) and abs(out["vel_en"][1]) < 0.3
    assert out["after_timeout"] < 0.2  # stopped without setpoints (GUID_TIMEOUT)
    assert out["rate"] == pytest.approx(SPEED, rel=0.25)  # time_boot_ms runs x SPEED
    assert out["interval_ms"] == pytest.approx(100.0, abs=1.0)  # the requested interval
    assert out["landed_alt"] == pytest.approx(0.0, abs=0.05)


def test_heartbeat_fields_and_lost_link() -> None:
    async def body(link: v.VehicleLink, sim: VehicleSim, server: VehicleServer) -> dict[str, Any]:
        beats: list[Any] = []
        link.on("HEARTBEAT", beats.append)
        await link.wait_heartbeat(3.0)
        await link.next_heartbeat(2.0)
        server.stopped.set()  # the vehicle stops talking
        reason = await asyncio.wait_for(asyncio.shield(link.lost), 5.0)
        return {"beat": beats[-1], "reason": reason}

    out = asyncio.run(_with_vehicle(body))
    mu = v.mavutil().mavlink
    hb = out["beat"]
    assert hb.type == mu.MAV_TYPE_QUADROTOR and hb.autopilot == mu.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mu.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mu.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing (STX 0xFD)
    assert "heartbeat" in out["reason"] or "closed" in out["reason"]


def test_unreachable_endpoint_is_an_input_error() -> None:
    from simfc.errors import InputError

    port = free_base(1, 1)

    async def main() -> None:
        await v.VehicleLink.connect(f"tcp:127.0.0.1:{port}", 0.6)

    with pytest.raises(InputError, match=r"cannot connect to tcp:127\.0\.0\.1"):
        asyncio.run(main())
    for bad in ("tcp:localhost", "serial:/dev/ttyX", "http://x"):
        with pytest.raises(InputError, match="--mavlink"):
            v.parse_endpoint(bad)

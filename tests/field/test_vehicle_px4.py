"""PX4's rules in the vehicle simulator, over PX4 SITL's UDP offboard link on 127.0.0.1.

Each rule the agent relies on (docs/field.md, PX4 table) is checked against the MAVLink the
simulator sends: the heartbeat's autopilot id and packed ``custom_mode``, OFFBOARD refused
without a set-point stream and accepted with one (disarmed), arming refused until the
estimator is ready, set-point loss ending OFFBOARD after COM_OF_LOSS_T, AUTO.LAND disarming
on the ground, and the speed caps (PX4 MPC_XY_VEL_MAX, ArduPilot WPNAV_SPEED) with their
firmware defaults.
"""

from __future__ import annotations

import asyncio
import socket
from typing import Any

import numpy as np
import pytest

from simfc import scenario
from simfc.field import autopilot as ap
from simfc.field import vehicle as v
from simfc.field.frames import Reference
from simfc.field.vehicle_server import UdpVehicleServer, VehicleServer
from simfc.field.vehicle_sim import VehicleSim
from simfc.field.vehicle_sim_px4 import COM_OF_LOSS_T_S, PX4Sim

from .helpers import free_base

REF = Reference(-35.363261, 149.165230, 584.0)
SPEED = 5.0  # COM_OF_LOSS_T (1 vehicle s) is 200 ms of wall time: room for a busy machine
CALM = ["wind.gust_sigma_mps=0", "wind.mean_mps=0", "flocking.v_max_mps=15"]


async def _with_px4(body: Any, settle_s: float = 3.0) -> Any:
    sc = scenario.load("prototype", CALM)
    sim = PX4Sim(sc, 1, REF, speed=SPEED, ekf_settle_s=settle_s)
    send = free_base(1, 1, socket.SOCK_DGRAM)
    listen = free_base(1, 1, socket.SOCK_DGRAM) if send else 0
    while listen == send:
        listen += 1
    server = UdpVehicleServer(sim, "127.0.0.1", send, listen)
    link = await v.VehicleLink.connect(f"udpin:127.0.0.1:{send}", 3.0, link_timeout_s=2.0)
    server.open()
    task = asyncio.create_task(server.run())
    try:
        await link.wait_heartbeat(3.0)
        return await asyncio.wait_for(body(link, sim), 40.0)
    finally:
        await link.close()
        server.stopped.set()
        await task
        server.close()


async def _stream(link: v.VehicleLink, sim: VehicleSim, vel: tuple[float, float, float],
                  vehicle_s: float) -> None:  # fmt: skip
    """Velocity set-points at 20 Hz of vehicle time for ``vehicle_s``."""
    end = sim.t + vehicle_s
    for _ in range(int(vehicle_s * 20) + 5):  # bounded
        if sim.t >= end:
            return
        link.send_velocity(vel)
        await asyncio.sleep(0.05 / SPEED)


async def _until(cond: Any, wall_s: float) -> bool:
    for _ in range(int(wall_s / 0.01)):  # bounded in count and time
        if cond():
            return True
        await asyncio.sleep(0.01)
    return bool(cond())


def test_px4_offboard_rules_takeoff_loss_and_land() -> None:
    mu = v.mavutil().mavlink
    acks: list[tuple[int, int]] = []
    beats: list[Any] = []

    async def body(link: v.VehicleLink, sim: VehicleSim) -> dict[str, Any]:
        out: dict[str, Any] = {}
        link.on("COMMAND_ACK", lambda m: acks.append((m.command, m.result)))
        link.on("HEARTBEAT", beats.append)
        out["flavour"] = link.flavour.name
        out["boot"] = link.mode
        await link.request_interval(33, 0.1)
        await link.request_interval(32, 0.1)
        # OFFBOARD without a set-point stream: refused
        out["refused"] = await link.command(mu.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        out["mode_after_refusal"] = link.mode
        # arming before the estimator is ready: refused, and the prerequisites are missing
        out["arm_early"] = await link.command(mu.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)
        out["missing_early"] = link.prearm_missing()
        # stream zeros for 1.5 s of vehicle time, then OFFBOARD is accepted, still disarmed
        streaming = asyncio.create_task(_stream(link, sim, (0.0, 0.0, 0.0), 30.0))
        await _until(lambda: sim.t > 6.5, 5.0)
        out["accepted"] = await link.command(mu.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        await link.next_heartbeat(2.0)
        await link.next_heartbeat(2.0)
        out["offboard_mode"] = link.mode
        out["armed_in_offboard"] = link.armed
        await link.request_message(242)
        await _until(lambda: not link.prearm_missing(), 3.0)
        out["missing_late"] = link.prearm_missing()
        out["arm"] = await link.command(mu.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)
        streaming.cancel()
        # take off by an upward velocity set-point
        await _stream(link, sim, (0.0, 0.0, 2.0), 4.0)
        out["climbed"] = float(sim.pos[0, 2])
        # set-points stop: OFFBOARD ends after COM_OF_LOSS_T (vehicle s)
        t_stop = sim.t
        await _until(lambda: sim.mode != ap.PX4_OFFBOARD, 3.0)
        out["loss_after"] = sim.t - t_stop
        await link.next_heartbeat(2.0)
        await link.next_heartbeat(2.0)
        out["mode_after_loss"] = link.mode
        # MAV_CMD_NAV_LAND: AUTO.LAND, and it disarms on the ground by itself
        await link.land(timeout_s=5.0)
        out["land_mode"] = link.mode
        await _until(lambda: not link.armed, 20.0)
        out["disarmed"] = not link.armed
        out["z_end"] = float(sim.pos[0, 2])
        return out

    out = asyncio.run(_with_px4(body, settle_s=6.0))
    assert out["flavour"] == "px4"
    assert beats[0].autopilot == mu.MAV_AUTOPILOT_PX4 == 12
    assert out["boot"] == ap.PX4_POSCTL == 0x00030000
    assert out["refused"] == mu.MAV_RESULT_TEMPORARILY_REJECTED
    assert out["mode_after_refusal"] == ap.PX4_POSCTL
    assert out["arm_early"] == mu.MAV_RESULT_TEMPORARILY_REJECTED
    assert "3-D GNSS fix" in out["missing_early"] and "pre-arm checks" in out["missing_early"]
    assert out["accepted"] == mu.MAV_RESULT_ACCEPTED
    assert out["offboard_mode"] == 0x00060000 and not out["armed_in_offboard"]
    assert out["missing_late"] == []
    assert out["arm"] == mu.MAV_RESULT_ACCEPTED
    assert out["climbed"] > 4.0
    assert COM_OF_LOSS_T_S - 0.1 <= out["loss_after"] <= COM_OF_LOSS_T_S + 0.6
    assert out["mode_after_loss"] == ap.PX4_HOLD == 0x03040000
    assert out["land_mode"] == 0x06040000
    assert out["disarmed"] and out["z_end"] == pytest.approx(0.0, abs=0.05)


async def _fly_fast(sim: VehicleSim, link: v.VehicleLink, enter: Any) -> float:
    """Climb, command 15 m/s east for 6 vehicle s; the horizontal speed reached."""
    await enter()
    await _stream(link, sim, (0.0, 0.0, 2.0), 3.0)
    await _stream(link, sim, (15.0, 0.0, 0.0), 6.0)
    return float(np.hypot(sim.vel[0, 0], sim.vel[0, 1]))


def test_px4_speed_cap_default_set_and_read() -> None:
    async def body(link: v.VehicleLink, sim: VehicleSim) -> dict[str, Any]:
        mu = v.mavutil().mavlink
        out = {"default": await link.get_param("MPC_XY_VEL_MAX")}
        out["up"] = await link.get_param("MPC_Z_VEL_MAX_UP")
        out["set"] = await link.set_param("MPC_XY_VEL_MAX", 6.0)
        await _until(lambda: sim.has_fix, 3.0)

        async def enter() -> None:
            streaming = asyncio.create_task(_stream(link, sim, (0.0, 0.0, 0.0), 1.5))
            await streaming
            await link.command(mu.MAV_CMD_DO_SET_MODE, 1, 6, 0)
            await link.command(mu.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)

        out["speed"] = await _fly_fast(sim, link, enter)
        return out

    out = asyncio.run(_with_px4(body))
    assert out["default"] == pytest.approx(12.0)  # PX4's MPC_XY_VEL_MAX default
    assert out["up"] == pytest.approx(3.0)
    assert out["set"] == pytest.approx(6.0)
    assert out["speed"] == pytest.approx(6.0, abs=0.3)  # capped at the new value, not 15


def test_ardupilot_wpnav_speed_caps_guided_velocity() -> None:
    async def main() -> dict[str, Any]:
        sc = scenario.load("prototype", CALM)
        sim = VehicleSim(sc, 1, REF, speed=SPEED, ekf_settle_s=1.0)
        port = free_base(1, 1)
        server = VehicleServer(sim, "127.0.0.1", port)
        server.open()
        task = asyncio.create_task(server.run())
        link = await v.VehicleLink.connect(f"tcp:127.0.0.1:{port}", 3.0, link_timeout_s=2.0)
        try:
            await link.wait_heartbeat(3.0)
            out = {"default": await link.get_param("WPNAV_SPEED")}
            out["unknown"] = await link.get_param("NOT_A_PARAM", timeout_s=0.2, tries=1)

            async def enter() -> None:
                await link.set_mode(v.GUIDED)
                await link.arm(timeout_s=5.0, retry_s=0.1, log=lambda s: None)
                await link.takeoff(5.0)
                await _until(lambda: sim.pos[0, 2] > 4.8, 5.0)

            out["speed"] = await asyncio.wait_for(_fly_fast(sim, link, enter), 30.0)
            return out
        finally:
            await link.close()
            server.stopped.set()
            await task
            server.close()

    out = asyncio.run(main())
    assert out["default"] == pytest.approx(1000.0)  # cm/s, ArduPilot's default
    assert out["unknown"] is None
    assert out["speed"] == pytest.approx(10.0, abs=0.3)  # 15 m/s asked, WPNAV_SPEED allowed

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
SPEED = 5.0
CALM = ["wind.gust_sigma_mps=0", "wind.mean_mps=0", "flocking.v_max_mps=15"]
WALL_S = 90.0  # the bound of one test's body in wall time (a busy machine slows everything)


class Setpoints:
    """Velocity set-points sent on each GLOBAL_POSITION_INT (every 0.1 s of vehicle time), as
    the agent sends them: on a busy machine the stream slows with the vehicle clock, so its
    rate in vehicle time (what PX4's rules judge) does not depend on the load."""

    def __init__(self, link: v.VehicleLink) -> None:
        self.link = link
        self.vel: tuple[float, float, float] | None = None
        link.on("GLOBAL_POSITION_INT", self._on)

    def _on(self, m: Any) -> None:
        if self.vel is not None:
            self.link.send_velocity(self.vel)


async def _with_px4(body: Any, settle_s: float = 3.0) -> Any:
    sc = scenario.load("prototype", CALM)
    sim = PX4Sim(sc, 1, REF, speed=SPEED, ekf_settle_s=settle_s)
    send = free_base(1, 1, socket.SOCK_DGRAM)
    listen = free_base(1, 1, socket.SOCK_DGRAM) if send else 0
    while listen == send:
        listen += 1
    server = UdpVehicleServer(sim, "127.0.0.1", send, listen)
    link = await v.VehicleLink.connect(f"udpin:127.0.0.1:{send}", 3.0, link_timeout_s=5.0)
    server.open()
    task = asyncio.create_task(server.run())
    try:
        await link.wait_heartbeat(5.0)
        assert await link.request_interval(33, 0.1) == 0
        assert await link.request_interval(32, 0.1) == 0
        return await asyncio.wait_for(body(link, sim, Setpoints(link)), WALL_S)
    finally:
        await link.close()
        server.stopped.set()
        await task
        server.close()


async def _until(cond: Any, sim: VehicleSim, vehicle_s: float) -> bool:
    """Wait until ``cond()`` or ``vehicle_s`` of vehicle time (bounded in count: the body is
    bounded by WALL_S too)."""
    end = sim.t + vehicle_s
    for _ in range(int(WALL_S / 0.01)):
        if cond() or sim.t >= end:
            break
        await asyncio.sleep(0.01)
    return bool(cond())


def _spy_modes(sim: VehicleSim) -> list[tuple[float, int]]:
    """Record ``(vehicle time, mode)`` at each mode change of ``sim``."""
    changes: list[tuple[float, int]] = []
    enter = sim._enter

    def spy(mode: int) -> None:
        changes.append((sim.t, mode))
        enter(mode)

    sim._enter = spy  # type: ignore[method-assign]
    return changes


def test_px4_offboard_rules_takeoff_loss_and_land() -> None:
    mu = v.mavutil().mavlink
    beats: list[Any] = []

    async def body(link: v.VehicleLink, sim: VehicleSim, sp: Setpoints) -> dict[str, Any]:
        out: dict[str, Any] = {}
        modes = _spy_modes(sim)
        link.on("HEARTBEAT", beats.append)
        out["flavour"] = link.flavour.name
        out["boot"] = link.mode
        # OFFBOARD without a set-point stream: refused
        out["refused"] = await link.command(mu.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        out["mode_after_refusal"] = sim.mode
        # arming before the estimator is ready: refused, and the prerequisites are missing
        out["arm_early"] = await link.command(mu.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)
        out["missing_early"] = link.prearm_missing()
        # stream zeros (10 Hz of vehicle time) past the estimator's settling: OFFBOARD is
        # accepted, still disarmed
        sp.vel = (0.0, 0.0, 0.0)
        await _until(lambda: sim.t > 6.5, sim, 10.0)
        out["accepted"] = await link.command(mu.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        await link.next_heartbeat(5.0)
        await link.next_heartbeat(5.0)
        out["offboard_mode"] = link.mode
        out["armed_in_offboard"] = link.armed
        await link.request_message(242)
        await _until(lambda: not link.prearm_missing(), sim, 5.0)
        out["missing_late"] = link.prearm_missing()
        out["arm"] = await link.command(mu.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)
        # take off by an upward velocity set-point
        sp.vel = (0.0, 0.0, 2.0)
        t_up = sim.t
        await _until(lambda: sim.t > t_up + 4.0, sim, 5.0)
        out["climbed"] = float(sim.pos[0, 2])
        out["offboard_while_streaming"] = sim.mode
        # set-points stop: OFFBOARD ends COM_OF_LOSS_T (vehicle s) after the last one
        sp.vel = None
        await _until(lambda: sim.mode != ap.PX4_OFFBOARD, sim, 5.0)
        out["last_setpoint"] = sim.cmd_t
        out["changes"] = list(modes)
        await link.next_heartbeat(5.0)
        await link.next_heartbeat(5.0)
        out["mode_after_loss"] = link.mode
        # MAV_CMD_NAV_LAND: AUTO.LAND, and it disarms on the ground by itself
        await link.land(timeout_s=10.0)
        out["land_mode"] = link.mode
        await _until(lambda: not link.armed, sim, 30.0)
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
    assert out["climbed"] > 4.0 and out["offboard_while_streaming"] == ap.PX4_OFFBOARD
    # the mode changes: OFFBOARD once (no loss while streaming), then Hold after the loss
    changes = out["changes"]
    assert [m for _, m in changes] == [ap.PX4_OFFBOARD, ap.PX4_HOLD], changes
    loss_after = changes[-1][0] - out["last_setpoint"]
    assert COM_OF_LOSS_T_S < loss_after <= COM_OF_LOSS_T_S + 0.05 + 1e-6  # one physics step
    assert out["mode_after_loss"] == ap.PX4_HOLD == 0x03040000
    assert out["land_mode"] == 0x06040000
    assert out["disarmed"] and out["z_end"] == pytest.approx(0.0, abs=0.05)


async def _fly_fast(sim: VehicleSim, sp: Setpoints, enter: Any) -> float:
    """Climb, command 15 m/s east for 6 vehicle s; the horizontal speed reached."""
    await enter()
    for vel, vehicle_s in (((0.0, 0.0, 2.0), 3.0), ((15.0, 0.0, 0.0), 6.0)):
        sp.vel = vel
        t0 = sim.t
        await _until(lambda t0=t0, s=vehicle_s: sim.t >= t0 + s, sim, vehicle_s + 1.0)
    return float(np.hypot(sim.vel[0, 0], sim.vel[0, 1]))


def test_px4_speed_cap_default_set_and_read() -> None:
    async def body(link: v.VehicleLink, sim: VehicleSim, sp: Setpoints) -> dict[str, Any]:
        mu = v.mavutil().mavlink
        out = {"default": await link.get_param("MPC_XY_VEL_MAX")}
        out["up"] = await link.get_param("MPC_Z_VEL_MAX_UP")
        out["set"] = await link.set_param("MPC_XY_VEL_MAX", 6.0)
        await _until(lambda: sim.has_fix, sim, 5.0)

        async def enter() -> None:
            sp.vel = (0.0, 0.0, 0.0)
            await _until(lambda: sim.offboard_signal(), sim, 3.0)  # type: ignore[attr-defined]
            await link.command(mu.MAV_CMD_DO_SET_MODE, 1, 6, 0)
            await link.command(mu.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)

        out["speed"] = await _fly_fast(sim, sp, enter)
        out["mode"] = sim.mode
        return out

    out = asyncio.run(_with_px4(body))
    assert out["default"] == pytest.approx(12.0)  # PX4's MPC_XY_VEL_MAX default
    assert out["up"] == pytest.approx(3.0)
    assert out["set"] == pytest.approx(6.0)
    assert out["mode"] == ap.PX4_OFFBOARD
    assert out["speed"] == pytest.approx(6.0, abs=0.3)  # capped at the new value, not 15


def test_ardupilot_wpnav_speed_caps_guided_velocity() -> None:
    async def main() -> dict[str, Any]:
        sc = scenario.load("prototype", CALM)
        sim = VehicleSim(sc, 1, REF, speed=SPEED, ekf_settle_s=1.0)
        port = free_base(1, 1)
        server = VehicleServer(sim, "127.0.0.1", port)
        server.open()
        task = asyncio.create_task(server.run())
        link = await v.VehicleLink.connect(f"tcp:127.0.0.1:{port}", 3.0, link_timeout_s=5.0)
        try:
            await link.wait_heartbeat(5.0)
            assert await link.request_interval(33, 0.1) == 0
            sp = Setpoints(link)
            out = {"default": await link.get_param("WPNAV_SPEED")}
            out["unknown"] = await link.get_param("NOT_A_PARAM", timeout_s=0.2, tries=1)

            async def enter() -> None:
                await link.set_mode(v.GUIDED)
                await link.arm(timeout_s=10.0, retry_s=0.1, log=lambda s: None)
                await link.takeoff(5.0)
                await _until(lambda: sim.pos[0, 2] > 4.8, sim, 10.0)

            out["speed"] = await asyncio.wait_for(_fly_fast(sim, sp, enter), WALL_S)
            out["mode"] = sim.mode
            return out
        finally:
            await link.close()
            server.stopped.set()
            await task
            server.close()

    out = asyncio.run(main())
    assert out["default"] == pytest.approx(1000.0)  # cm/s, ArduPilot's default
    assert out["unknown"] is None
    assert out["mode"] == v.GUIDED
    assert out["speed"] == pytest.approx(10.0, abs=0.3)  # 15 m/s asked, WPNAV_SPEED allowed

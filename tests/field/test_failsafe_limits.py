"""The orphan failsafe's decision, the speed-cap verdicts, and a dead agent's status.

Pure functions, checked against hand-computed cases: when a follower without a leader gives
up (simfc.field.failsafe), how the autopilot's caps compare with a scenario's needs
(simfc.field.limits, with the firmware defaults of simfc.field.autopilot), and the status
file swarm up rewrites for an agent that died.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from simfc import scenario
from simfc.field import autopilot as ap
from simfc.field.failsafe import OrphanPolicy, orphan_action
from simfc.field.limits import judge, raised_values
from simfc.field.swarm_up import folder_table, mark_dead, parse_autopilots
from simfc.world import build_world


def test_orphan_lands_after_the_timeout_unless_a_successor_exists() -> None:
    pol = OrphanPolicy(timeout_s=30.0, start_timeout_s=60.0)
    assert orphan_action(29.9, True, False, pol) == "hold"
    assert orphan_action(30.0, True, False, pol) == "land"
    assert orphan_action(1e6, True, True, pol) == "hold"  # the election found a new leader
    # a leader never heard gets the start time-out too (it may still be arming)
    assert orphan_action(89.9, False, False, pol) == "hold"
    assert orphan_action(90.0, False, False, pol) == "land"


def test_px4_custom_mode_packing() -> None:
    assert ap.PX4_OFFBOARD == 0x00060000 and ap.PX4_LAND == 0x06040000
    assert ap.px4_split(ap.PX4_LAND) == (4, 6)
    assert ap.PX4.set_mode_params(ap.PX4_LAND) == (1.0, 4.0, 6.0)
    assert ap.ARDUPILOT.set_mode_params(ap.GUIDED) == (1.0, 4.0, 0.0)
    assert ap.detect(12) is ap.PX4 and ap.detect(3) is ap.ARDUPILOT


def test_limit_verdicts_against_the_scenario() -> None:
    # the 9-UAV line's situation: v_max 15 m/s, the root cruising at 10 m/s
    sc = scenario.load("prototype", ["flocking.v_max_mps=15"])
    world = build_world(sc)
    cruise = float(max(world.trajectory.speed))
    defaults = {p.name: p.default for p in ap.ARDUPILOT.limits}
    by_name = {c.param.name: c for c in judge(ap.ARDUPILOT, defaults, sc, world)}
    assert by_name["WPNAV_SPEED"].verdict == "warn"  # 10 m/s < v_max 15 m/s
    slow = {**defaults, "WPNAV_SPEED": 100.0 * cruise - 50.0}  # below the root's cruise
    checks = judge(ap.ARDUPILOT, slow, sc, world)
    assert next(c for c in checks if c.param.name == "WPNAV_SPEED").verdict == "refuse"
    raised = raised_values(checks)
    assert raised["WPNAV_SPEED"] == 1500  # cm/s: up to v_max
    px4 = judge(ap.PX4, {p.name: p.default for p in ap.PX4.limits}, sc, world)
    assert next(c for c in px4 if c.param.name == "MPC_XY_VEL_MAX").verdict == "warn"  # 12 < 15
    unread = judge(ap.PX4, {}, sc, world)
    assert {c.verdict for c in unread} == {"unknown"}


def test_dead_agent_status_is_rewritten(tmp_path: Path) -> None:
    status = tmp_path / "status"
    status.mkdir()
    alive = {"id": "L12", "phase": "FLOCKING", "mode": "GUIDED", "armed": True,
             "link": "ok", "heartbeat_age_s": 0.1, "finished": False, "pid": 2**22 + 7}  # fmt: skip
    (status / "L12.json").write_text(json.dumps(alive))
    done = {**alive, "id": "L11", "phase": "LANDING", "finished": True, "exit": 0}
    (status / "L11.json").write_text(json.dumps(done))
    mark_dead(status / "L12.json", -9)
    mark_dead(status / "L11.json", 0)  # finished: left alone
    st = json.loads((status / "L12.json").read_text())
    assert st["phase"] == "DEAD" and st["armed"] is None and st["exit"] == -9
    assert "signal 9" in st["reason"] and "FLOCKING" in st["reason"]
    assert json.loads((status / "L11.json").read_text())["phase"] == "LANDING"
    # swarm status: an unfinished agent whose process is gone is shown DEAD too
    (status / "F11.json").write_text(json.dumps({**alive, "id": "F11"}))
    from rich.console import Console

    console = Console(record=True, width=250)
    console.print(folder_table(tmp_path))
    text = console.export_text()
    row = next(line for line in text.splitlines() if "F11" in line)
    assert "DEAD" in row and "FLOCKING" not in row.split("DEAD")[0]


def test_autopilot_lists() -> None:
    assert parse_autopilots("px4", 3) == ("px4", "px4", "px4")
    assert parse_autopilots("ardupilot,px4", 2) == ("ardupilot", "px4")
    from simfc.errors import InputError

    with pytest.raises(InputError, match="--autopilot"):
        parse_autopilots("ardupilot,px4", 3)
    with pytest.raises(InputError, match="--autopilot"):
        parse_autopilots("inav", 1)

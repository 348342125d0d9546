"""Scenarios: built-ins, TOML round trip, ``--set`` overrides, and refusal of bad input."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

import pytest

from simfc import scenario as sc
from simfc import world
from simfc.errors import InputError
from simfc.world import build_world


def test_builtins_are_line_and_circle_with_table_1_values() -> None:
    names = sc.builtin_names()
    assert {"line", "circle"} <= set(names) and names == sorted(names)
    for name, length in (("line", 1000.0), ("circle", 3000.0)):
        s = sc.load(name)
        assert s.scenario.name == name
        assert s.trajectory.kind == name and s.trajectory.length_m == length
        assert s.swarm.shape == [3, 2]  # 9 UAVs
        f = s.flocking
        assert (f.r1_m, f.r2_m, f.v_max_mps, s.trajectory.speed_mps) == (2.0, 70.0, 15.0, 10.0)
        assert (s.timing.T21_s, s.timing.T22_s) == (3.0, 5.0)
    assert world.steps(sc.load("line")) == 1000  # 1000 m at 10 m/s in T0 = 0.1 s periods
    assert world.steps(sc.load("circle")) == 3000


def test_unknown_builtin_is_refused_naming_the_builtins() -> None:
    with pytest.raises(InputError) as exc:
        sc.load("no-such-scenario")
    assert exc.value.field == "scenario" and "line" in str(exc.value)


@pytest.mark.parametrize("name", ["line", "circle"])
def test_dump_toml_round_trips_builtins(name: str) -> None:
    s = sc.load(name)
    text = sc.dump_toml(s)
    again = sc.validate(tomllib.loads(text))
    assert again == s
    assert sc.dump_toml(again) == text


def test_dump_toml_round_trips_every_optional_form(tmp_path: Path) -> None:
    track = tmp_path / "track.csv"
    track.write_text("t,x,y\n0,0,0\n1,1,1\n")
    raws: list[dict[str, Any]] = [
        {
            "scenario": {"name": "explicit", "seed": 3, "duration_s": 12.5},
            "swarm": {
                "uav": [
                    {"id": "A", "layer": 1, "position_m": [0.0, 0.0]},
                    {"id": "B", "layer": 2, "follows": "A", "position_m": [5.0, -1.5]},
                    {"id": "C", "layer": 2, "follows": "A"},
                ],
                "initial_jitter_m": 0.5,
            },
            "trajectory": {"kind": "waypoints", "waypoints_m": [[0, 0], [10, 5]], "speed_mps": 3},
        },
        {
            "swarm": {"size": 25, "backbone": 5},
            "trajectory": {"kind": "circle", "length_m": 500, "turn": "right", "laps": 2.5},
            "flocking": {"threat_scope": "layer", "k1": 1.25},
        },
        {"swarm": {"shape": [2, 2, 2]}, "trajectory": {"kind": "track", "file": str(track)}},
    ]
    for raw in raws:
        s = sc.validate(raw)
        assert sc.validate(tomllib.loads(sc.dump_toml(s))) == s


def test_overrides_set_values_and_forms(tiny_raw: dict[str, Any]) -> None:
    before = copy.deepcopy(tiny_raw)
    raw = sc.apply_overrides(
        tiny_raw,
        [
            "timing.T0_s=0.2",
            "flocking.r2_m=80",
            "swarm.size=25",
            "swarm.backbone=5",
            "scenario.name=renamed",
            "trajectory.start_m=[1.0, 2.0]",
            "wind.mean_mps = 3.5",
        ],
    )
    assert tiny_raw == before  # the input is not modified
    s = sc.validate(raw)
    assert s.timing.T0_s == 0.2 and s.flocking.r2_m == 80.0 and s.wind.mean_mps == 3.5
    assert s.swarm.size == 25 and s.swarm.backbone == 5 and s.swarm.shape is None
    assert s.scenario.name == "renamed" and s.trajectory.start_m == (1.0, 2.0)
    # setting the shape drops size and backbone, and a new section can be created
    s = sc.validate(sc.apply_overrides(raw, ["swarm.shape=[4, 3]", "vehicle.tau_s=0.25"]))
    assert s.swarm.shape == [4, 3] and s.swarm.size is None and s.swarm.backbone is None
    assert s.vehicle.tau_s == 0.25
    # load applies them too
    assert sc.load("line", ["flocking.k1=2.0"]).flocking.k1 == 2.0


@pytest.mark.parametrize(
    "override",
    [
        "flocking.nope=1",
        "nope.r1_m=1",
        "flocking",
        "=3",
        "flocking=3",
        "flocking.r1_m.x=1",
        "swarm.uav.0.id=A",
    ],
)
def test_bad_overrides_are_refused(tiny_raw: dict[str, Any], override: str) -> None:
    with pytest.raises(InputError) as exc:
        sc.apply_overrides(tiny_raw, [override])
    assert exc.value.field == "--set"


def test_override_with_a_bad_value_is_refused_by_validation() -> None:
    with pytest.raises(InputError) as exc:
        sc.load("line", ["timing.T0_s=fast"])
    assert exc.value.field == "timing.T0_s"


LINE_TOML = """
[swarm]
shape = [3, 2]
[trajectory]
kind = "line"
length_m = 1000.0
"""


@pytest.mark.parametrize(
    ("text", "field", "reason"),
    [
        ("this is [not toml", None, "not valid TOML"),
        (LINE_TOML + "[flocking]\nr1 = 2.0\n", "flocking.r1", "unknown key"),
        ("nonsense = 1\n" + LINE_TOML, "nonsense", "unknown key"),
        (LINE_TOML + "[flocking]\nr1_m = 70.0\nr2_m = 70.0\n", "flocking", "r1_m"),
        (LINE_TOML + "[flocking]\nr1_m = 80.0\n", "flocking", "r1_m"),
        (LINE_TOML + "[timing]\nT0_s = -0.1\n", "timing.T0_s", "greater than or equal to 0.001"),
        (LINE_TOML + "[timing]\nT1_s = -1\n", "timing.T1_s", "greater than 0"),
        (LINE_TOML + "[metrics]\ninterval_s = 0\n", "metrics.interval_s", "greater than 0"),
        ('[swarm]\nuav = []\n[trajectory]\nkind = "line"\nlength_m = 10.0\n', "swarm", "empty"),
        (LINE_TOML + "[timing]\nT21_s = 6.0\nT22_s = 5.0\n", "timing", "T21_s"),
        ('[trajectory]\nkind = "line"\nlength_m = 10.0\n', "swarm", "missing"),
        (LINE_TOML.replace("length_m = 1000.0", ""), "trajectory", "length_m"),
        (LINE_TOML + "[swarm.extra]\n", "swarm.extra", "unknown key"),
    ],
)
def test_bad_scenario_files_are_refused_naming_the_field(
    tmp_path: Path, text: str, field: str | None, reason: str
) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(InputError) as exc:
        sc.load(str(f))
    assert exc.value.field == (field if field is not None else str(f))
    assert reason in str(exc.value)
    assert "\n" not in str(exc.value)


def test_the_tiny_scenario_file_loads(tmp_path: Path) -> None:
    f = tmp_path / "ok.toml"
    f.write_text(LINE_TOML)
    s = sc.load(str(f))
    assert s.swarm.shape == [3, 2] and s.trajectory.length_m == 1000.0


def test_unknown_controller_is_refused_before_the_run() -> None:
    s = sc.load("line", ["flocking.controller=nope"])
    with pytest.raises(InputError) as exc:
        build_world(s)
    assert exc.value.field == "flocking.controller"
    assert "simfc" in str(exc.value)


def test_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError) as exc:
        sc.load(str(tmp_path / "nope.toml"))
    assert exc.value.field == "scenario"


def test_relative_track_file_resolves_against_the_scenario_folder(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "track.csv").write_text("t,x,y\n0,0,0\n10,100,0\n")
    f = tmp_path / "sub" / "s.toml"
    f.write_text('[swarm]\nshape = [1, 1]\n[trajectory]\nkind = "track"\nfile = "track.csv"\n')
    s = sc.load(str(f))
    assert s.trajectory.file == str((tmp_path / "sub" / "track.csv").resolve())
    assert math.isclose(world.run_duration_s(s), 10.0)


def test_duration_and_steps() -> None:
    s = sc.load("line", ["scenario.duration_s=12.34", "timing.T0_s=0.1"])
    assert world.run_duration_s(s) == 12.34 and world.steps(s) == 124
    assert world.steps(sc.load("line", ["scenario.duration_s=10"])) == 100

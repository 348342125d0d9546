"""Every bad input of issue 13's campaign, refused in one line with exit status 2, nothing written.

Each case of the issue's "Found" list is a named test here. They run in-process through
:func:`simfc.cli.main`, the function the ``simfc`` command calls; the property checked is the
contract of ``DESIGN.md``: exit status 2, exactly one line on stderr that names the field,
nothing on stdout, and the folder the command ran in exactly as it was (no run folder, no
temporary folder, no ledger, no file of the user's moved or changed).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

from simfc import cli, limits, outdir, results
from simfc import scenario as sc
from simfc.experiments.sweep import expand, parse_sweep

TINY = (
    '[scenario]\nname = "tiny"\nduration_s = 2.0\n'
    "[swarm]\nshape = [2, 1]\n"
    '[trajectory]\nkind = "line"\nlength_m = 30.0\n'
    "[wind]\nmean_mps = 0.0\ngust_sigma_mps = 0.0\n"
)


def _snapshot(folder: Path) -> dict[str, tuple[bool, bytes | None]]:
    """Every entry under ``folder`` (hidden ones too), with the bytes of each file."""
    return {
        str(p.relative_to(folder)): (p.is_dir(), None if p.is_dir() else p.read_bytes())
        for p in sorted(folder.rglob("*"))
    }


def refused(argv: list[str], field: str, folder: Path, capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``simfc ARGV`` in ``folder``; assert the refusal contract; return the line."""
    before = _snapshot(folder)
    capsys.readouterr()
    assert cli.main(argv) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("simfc: error: ")
    assert field in lines[0], lines[0]
    assert out == ""
    assert _snapshot(folder) == before  # nothing written, moved or changed
    return lines[0]


@pytest.fixture
def here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh working folder holding ``s.toml`` (the tiny scenario)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(TINY)
    return tmp_path


# --------------------------------------------------------------------------- numbers

SET_CASES = [
    pytest.param("swarm.layer_altitude_m=[nan, 90]", "swarm.layer_altitude_m.0", id="altitude-nan"),
    pytest.param("trajectory.heading_deg=nan", "trajectory.heading_deg", id="heading-nan"),
    pytest.param("trajectory.start_m=[inf, 0]", "trajectory.start_m.0", id="start-inf"),
    pytest.param("wind.direction_deg=inf", "wind.direction_deg", id="wind-direction-inf"),
    pytest.param("metrics.interval_s=1e308", "metrics.interval_s", id="metric-interval-1e308"),
    pytest.param("timing.T0_s=1e-308", "timing.T0_s", id="T0-1e-308"),
    pytest.param(
        "scenario.duration_s=9223372036854775807", "scenario.duration_s", id="duration-2^63"
    ),
    pytest.param(
        "protocol.location_bytes=9223372036854775808", "protocol.location_bytes", id="bytes-2^63"
    ),
    pytest.param(
        "network.channel.cluster_channels=[-1]",
        "network.channel.cluster_channels",
        id="cluster-channel-minus-1",
    ),
    pytest.param("swarm.initial_jitter_m=1e300", "swarm.initial_jitter_m", id="jitter-1e300"),
    pytest.param(
        "network.channel.noise_floor_dbm=1000000",
        "network.channel.noise_floor_dbm",
        id="noise-floor-1e6",
    ),
    pytest.param("sensing.rss.A_2g4_dbm=nan", "sensing.rss.A_2g4_dbm", id="rss-A-nan"),
    pytest.param(
        "network.channel.noise_floor_dbm=nan", "network.channel.noise_floor_dbm", id="noise-nan"
    ),
    pytest.param("network.channel.sinr_50_db=nan", "network.channel.sinr_50_db", id="sinr50-nan"),
    pytest.param(
        "network.channel.cs_threshold_dbm=inf", "network.channel.cs_threshold_dbm", id="cs-inf"
    ),
    pytest.param(
        "network.channel.backbone_channel=-5",
        "network.channel.backbone_channel",
        id="backbone-channel-minus-5",
    ),
    pytest.param(
        "network.channel.cluster_channels=[]",
        "network.channel.cluster_channels",
        id="cluster-channels-empty",
    ),
    pytest.param("flocking.v_max_mps=5", "flocking.v_max_mps", id="v-max-below-path-speed"),
    pytest.param("vehicle.rotor_area_m2=1e-308", "vehicle.rotor_area_m2", id="rotor-area-1e-308"),
    pytest.param("scenario.name=../../etc", "scenario.name", id="name-escapes-runs"),
    pytest.param("swarm.shape=[100000000]", "swarm.shape.0", id="swarm-1e8"),
    pytest.param("swarm.shape=[1000, 1000, 1000]", "swarm", id="swarm-1e9-by-shape"),
    pytest.param("scenario.seed=18446744073709551617", "scenario.seed", id="seed-2^64"),
    pytest.param(
        'swarm.uav=[{id = "L11", layer = 1, position_m = [nan, inf]}]',
        "swarm.uav.0.position_m.0",
        id="uav-position-nan-inf",
    ),
]


@pytest.mark.parametrize(("override", "field"), SET_CASES)
def test_set_override_is_refused(
    here: Path, override: str, field: str, capsys: pytest.CaptureFixture[str]
) -> None:
    refused(["run", "s.toml", "--out", "o", "--set", override], field, here, capsys)


@pytest.mark.parametrize(("override", "field"), SET_CASES)
def test_the_same_value_in_a_scenario_file_is_refused(override: str, field: str) -> None:
    key, _, value = override.partition("=")
    raw = sc.apply_overrides(tomllib.loads(TINY), [f"{key}={value}"])
    with pytest.raises(sc.InputError) as exc:
        sc.validate(raw)
    assert exc.value.field.startswith(field)


def test_a_default_output_folder_stays_under_runs(here: Path) -> None:
    """The name is the default folder's name: a plain one lands in runs/, nothing escapes."""
    assert cli.main(["run", "s.toml", "--set", "scenario.name=a.b-c_d", "--quiet"]) == 0
    assert [p.name for p in (here / "runs").iterdir()] == ["a.b-c_d-seed1"]


def test_v_max_equal_to_the_path_speed_is_accepted() -> None:
    s = sc.validate(tomllib.loads(TINY + "[flocking]\nv_max_mps = 10.0\n"))
    assert s.flocking.v_max_mps == s.trajectory.speed_mps


@pytest.mark.parametrize(
    ("rows", "reason"),
    [
        pytest.param("t,x,y\n0,0,0\n1,1e300,0\n", "position beyond", id="track-1e300"),
        pytest.param("t,x,y\n0,0,0\n1,2e6,0\n", "position beyond", id="track-too-far"),
        pytest.param("t,x,y\n0,0,0\n1,500,0\n", "m/s", id="track-too-fast"),
        pytest.param("t,x,y\n0,0,0\n1,nan,0\n", "finite", id="track-nan"),
    ],
)
def test_a_track_with_absurd_numbers_is_refused(
    here: Path, rows: str, reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "track.csv").write_text(rows)
    (here / "t.toml").write_text(
        TINY.replace('kind = "line"\nlength_m = 30.0', 'kind = "track"\nfile = "track.csv"')
    )
    line = refused(["run", "t.toml", "--out", "o"], "trajectory.file", here, capsys)
    assert reason in line


def test_a_track_with_a_non_utf8_byte_is_refused(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "track.csv").write_bytes(b"t,x,y\n0,0,0\n1,\xff1,0\n")
    (here / "t.toml").write_text(
        TINY.replace('kind = "line"\nlength_m = 30.0', 'kind = "track"\nfile = "track.csv"')
    )
    line = refused(["run", "t.toml", "--out", "o"], "trajectory.file", here, capsys)
    assert "UTF-8" in line


def test_a_track_slower_than_v_max_on_average_is_required(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "track.csv").write_text("t,x,y\n0,0,0\n1,20,0\n2,40,0\n")  # 20 m/s
    (here / "t.toml").write_text(
        TINY.replace('kind = "line"\nlength_m = 30.0', 'kind = "track"\nfile = "track.csv"')
    )
    line = refused(["run", "t.toml", "--out", "o"], "flocking.v_max_mps", here, capsys)
    assert "mean speed (20 m/s)" in line


def test_vehicle_sim_ekf_settle_nan_is_refused(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["vehicle-sim", "--id", "L11", "--port", "5760", "--ekf-settle", "nan"]
    refused(argv, "--ekf-settle", here, capsys)


def test_a_swarm_too_big_for_memory_is_refused_with_the_estimate(
    here: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 2**30)  # 1 GiB free
    line = refused(
        ["run", "s.toml", "--out", "o", "--set", "swarm.shape=[100000]"], "swarm", here, capsys
    )
    s = sc.load("s.toml", ["swarm.shape=[100000]"])
    estimate = limits.memory_estimate_bytes(s)
    assert f"{estimate / 2**30:.1f} GiB" in line and "1.0 GiB available" in line
    assert "100000 UAVs" in line


def test_the_memory_estimate_grows_with_uavs_and_samples() -> None:
    """The model of memory_estimate_bytes, recomputed: base + n (per UAV + per sample)."""
    s = sc.validate(tomllib.loads(TINY))
    n = limits.swarm_size(s.swarm)
    assert n == 2 + 2 * 1
    records = 2.0 / 1.0 + 1  # a 2 s run recorded every 1 s
    per_uav = limits.BYTES_PER_UAV + records * (
        limits.BYTES_PER_RECORD + limits.BYTES_PER_METRIC_SAMPLE
    )
    assert limits.memory_estimate_bytes(s) == int(limits.BASE_BYTES + n * per_uav)
    assert limits.memory_estimate_bytes(s, 10 * n) > limits.memory_estimate_bytes(s)
    limits.check_memory(s, available=limits.memory_estimate_bytes(s))  # exactly enough: fine
    with pytest.raises(sc.InputError):
        limits.check_memory(s, available=limits.memory_estimate_bytes(s) - 1)


@pytest.mark.parametrize(
    ("shape", "n"), [([3], 3), ([3, 2], 9), ([2, 2, 2], 14), ([1, 1, 1, 1], 4)]
)
def test_swarm_size_matches_the_built_hierarchy(shape: list[int], n: int) -> None:
    from simfc.swarm import build_hierarchy

    section = sc.SwarmSection(shape=shape)
    assert limits.swarm_size(section) == n == build_hierarchy(section).n


# --------------------------------------------------------------------------- output paths


@pytest.mark.parametrize(
    ("out", "reason"),
    [
        pytest.param(".", "current folder", id="out-dot"),
        pytest.param("", "an empty path ('')", id="out-empty"),
        pytest.param("  ", "an empty path", id="out-blank"),
        pytest.param("/proc/x", "cannot create", id="out-proc"),
        pytest.param("plainfile/sub", "is a file", id="out-through-a-file"),
        pytest.param("a" * 300, "too long", id="out-300-characters"),
        pytest.param("b" * 250, "too long", id="out-too-long-with-the-temporary-name"),
        pytest.param("plainfile", "existing file", id="out-existing-file"),
        pytest.param("s.toml", "input file", id="out-the-input-file"),
        pytest.param("userdir", "other content", id="out-a-folder-of-the-users"),
        pytest.param("..", "parents", id="out-a-parent"),
    ],
)
def test_an_unsafe_out_is_refused_before_the_run(
    here: Path, out: str, reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "plainfile").write_text("the user's file\n")
    (here / "userdir").mkdir()
    (here / "userdir" / "notes.txt").write_text("the user's notes\n")
    line = refused(["run", "s.toml", "--out", out, "--quiet"], "--out", here, capsys)
    assert reason in line


def test_an_out_folder_holding_the_track_is_refused(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "o").mkdir()
    (here / "o" / "metrics.json").write_text("{}")
    (here / "o" / "scenario.toml").write_text(
        TINY.replace('kind = "line"\nlength_m = 30.0', 'kind = "track"\nfile = "track.csv"')
    )
    (here / "o" / "track.csv").write_text("t,x,y\n0,0,0\n3,6,0\n")
    line = refused(["run", "o/scenario.toml", "--out", "o"], "--out", here, capsys)
    assert "input file" in line


def test_a_symlinked_out_is_refused(here: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (here / "real").mkdir()
    (here / "link").symlink_to(here / "real")
    refused(["run", "s.toml", "--out", "link"], "symbolic link", here, capsys)


def test_out_is_checked_before_the_simulation(
    here: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import simfc.simulation

    def never(*_a: object, **_k: object) -> None:
        raise AssertionError("the simulation ran before --out was checked")

    monkeypatch.setattr(simfc.simulation, "simulate", never)
    (here / "plainfile").write_text("x")
    refused(["run", "s.toml", "--out", "plainfile"], "--out", here, capsys)


def test_run_files_agree() -> None:
    assert outdir.RUN_FILES == results.RUN_FILES


def test_check_folder_takes_a_folder_with_content_but_not_a_file(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x").write_text("x")
    assert outdir.check_folder(tmp_path / "d") == tmp_path / "d"
    (tmp_path / "f").write_text("x")
    with pytest.raises(sc.InputError, match="existing file"):
        outdir.check_folder(tmp_path / "f")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "f"]  # the probe left nothing


# --------------------------------------------------------------------------- sweeps, metrics

SWEEP = 'base = "s.toml"\n[set]\n"scenario.duration_s" = 1\n[grid]\n"timing.T22_s" = [5, 8]\n'


def test_sweep_dask_garbage_is_refused(here: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (here / "sw.toml").write_text(SWEEP)
    refused(["sweep", "sw.toml", "--out", "sw", "--dask", "garbage"], "--dask", here, capsys)


@pytest.mark.parametrize(
    "address", ["tcp://", "tcp://host", "tcp://host:0", "tcp://host:99999", "http://h:1"]
)
def test_malformed_dask_addresses_are_refused(
    here: Path, address: str, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "sw.toml").write_text(SWEEP)
    refused(["sweep", "sw.toml", "--out", "sw", "--dask", address], "--dask", here, capsys)


def test_sweep_huge_seed_is_refused_and_leaves_no_ledger(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "sw.toml").write_text("seeds = [18446744073709551617]\n" + SWEEP)
    refused(["sweep", "sw.toml", "--out", "sw", "--workers", "1"], "seeds.0", here, capsys)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "[1.0, nan]"])
def test_sweep_non_finite_grid_values_are_refused_up_front(
    here: Path, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    text = f'base = "s.toml"\n[grid]\n"trajectory.start_m" = [[0.0, 0.0], {value}]\n'
    if not value.startswith("["):
        text = f'base = "s.toml"\n[grid]\n"wind.direction_deg" = [0.0, {value}]\n'
    (here / "sw.toml").write_text(text)
    line = refused(["sweep", "sw.toml", "--out", "sw", "--workers", "1"], "grid.", here, capsys)
    assert "not a finite number" in line


def test_sweep_into_a_users_folder_is_refused(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "sw.toml").write_text(SWEEP)
    (here / "mine").mkdir()
    (here / "mine" / "thesis.tex").write_text("x")
    refused(["sweep", "sw.toml", "--out", "mine", "--workers", "1"], "--out", here, capsys)


def test_reproduce_workers_0_leaves_no_ledger(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    refused(["reproduce", "table2", "--workers", "0", "--out", "rp"], "--workers", here, capsys)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        pytest.param('[1, 2]\n"x"\n3\nnull\n{"a": 1}\n', "a.jsonl", id="json-not-records"),
        pytest.param('{"type": "meta"}\n', "a.jsonl", id="meta-without-scenario"),
        pytest.param(
            '{"type": "meta", "id": "L11", "scenario": "[[["}\n', "flight log", id="meta-bad-toml"
        ),
        pytest.param(
            '{"type": "meta", "id": "L11", "scenario": "x = 1"}\n{"type": "sample", "t": "a"}\n',
            "line 2",
            id="sample-not-numbers",
        ),
    ],
)
def test_metrics_of_arbitrary_json_lines_is_refused(
    here: Path, text: str, field: str, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "log").mkdir()
    (here / "log" / "a.jsonl").write_text(text)
    refused(["metrics", "log/a.jsonl", "--out", "m"], field, here, capsys)


def test_metrics_of_a_non_utf8_log_is_refused(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "a.jsonl").write_bytes(b'{"type": "meta"\xff}\n')
    line = refused(["metrics", "a.jsonl", "--out", "m"], "a.jsonl", here, capsys)
    assert "cannot be read" in line


# --------------------------------------------------------------------------- ns-3, docs


def test_ns3_installed_under_a_test_path_is_named_in_one_line(
    here: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    real = importlib.util.find_spec
    fake = importlib.machinery.ModuleSpec("ns3", None, is_package=True)
    fake.submodule_search_locations = ["/tmp/test-env/lib/python3.11/site-packages/ns3"]

    def find_spec(name: str, *args: Any, **kw: Any) -> Any:
        return fake if name == "ns3" else real(name, *args, **kw)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)
    argv = ["run", "s.toml", "--out", "o", "--set", "network.backend=ns3"]
    line = refused(argv, "network.backend", here, capsys)
    assert "/tmp/test-env/" in line and "'test'" in line


def test_ns3_elsewhere_is_no_problem(monkeypatch: pytest.MonkeyPatch) -> None:
    from simfc import network

    real = importlib.util.find_spec
    fake = importlib.machinery.ModuleSpec("ns3", None, is_package=True)
    fake.submodule_search_locations = ["/opt/env/lib/python3.11/site-packages/ns3"]
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a, **k: fake if n == "ns3" else real(n, *a, **k)
    )
    assert network.ns3_install_problem() is None


def _toml_blocks(text: str) -> list[str]:
    return re.findall(r"```toml\n(.*?)```", text, flags=re.S)


def test_the_sweep_example_of_the_docs_runs_as_written() -> None:
    doc = Path(__file__).parents[1] / "docs" / "sweeps.md"
    (block,) = _toml_blocks(doc.read_text())
    items = expand(parse_sweep(block))
    assert len(items) == 2 * 3 * 2 * 3  # cases x T22 values x controllers x seeds
    assert all(it.scenario.timing.T21_s <= it.scenario.timing.T22_s for it in items)


def test_the_sweep_example_of_the_module_docstring_runs_as_written() -> None:
    import textwrap

    from simfc.experiments import sweep

    doc = sweep.__doc__ or ""
    block = textwrap.dedent(doc[doc.index("TOML::") + 6 : doc.index("The runs are")])
    spec = parse_sweep(block)
    assert spec.cases and spec.grid
    items = expand(spec)
    assert len(items) == 1 * 3 * 2 * 3  # one case x T22 values x controllers x seeds
    assert all(it.scenario.timing.T21_s <= it.scenario.timing.T22_s for it in items)


def test_metrics_json_holds_no_nan() -> None:
    text = results.metrics_json({"a": math.nan, "b": [1.0, math.inf], "c": {"d": 2.0}})
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": {"d": 2.0}}


def test_a_root_path_longer_than_a_day_is_refused(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "s.toml", "--out", "o", "--set", "trajectory.speed_mps=1e-300"]
    argv += ["--set", "scenario.duration_s=nan"]
    refused(argv, "scenario.duration_s", here, capsys)
    (here / "s.toml").write_text(TINY.replace("duration_s = 2.0\n", ""))
    line = refused(
        ["run", "s.toml", "--out", "o", "--set", "trajectory.speed_mps=1e-300"],
        "trajectory",
        here,
        capsys,
    )
    assert "3e+301 s" in line  # 30 m at 1e-300 m/s


def test_a_plotted_run_folder_can_be_rerun_and_keeps_its_figures(here: Path) -> None:
    assert cli.main(["run", "s.toml", "--out", "o", "--quiet"]) == 0
    (here / "o" / "snapshots.png").write_bytes(b"png")
    (here / "o" / "animation.gif").write_bytes(b"gif")
    assert cli.main(["run", "s.toml", "--out", "o", "--quiet"]) == 0
    assert (here / "o" / "snapshots.png").read_bytes() == b"png"  # not deleted, not renamed
    assert sorted(p.name for p in (here / "o").iterdir()) == sorted(
        [*results.RUN_FILES, *outdir.REPLAY_FILES, "animation.gif", "snapshots.png"]
    )


def test_swarm_up_into_a_users_folder_is_refused(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (here / "mine").mkdir()
    (here / "mine" / "notes.txt").write_text("x")
    refused(["swarm", "up", "prototype", "--out", "mine", "--quiet"], "--out", here, capsys)


def test_a_message_with_a_newline_still_is_one_line(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    refused(["run", "no\nsuch\nscenario", "--out", "o"], "scenario", here, capsys)


@pytest.mark.parametrize(
    ("table", "seconds"),
    [
        ({"kind": "line", "length_m": 100.0, "speed_mps": 4.0}, 25.0),
        ({"kind": "circle", "length_m": 100.0, "speed_mps": 5.0, "laps": 3.0}, 60.0),
        (
            {
                "kind": "waypoints",
                "waypoints_m": [[0, 0], [30, 40], [30, 0]],
                "speed_mps": 5.0,
                "turn_rate_dps": 0.0,
            },
            18.0,
        ),
    ],
)
def test_path_duration_is_length_over_speed(table: dict[str, Any], seconds: float) -> None:
    from simfc.trajectory import build

    section = sc.TrajectorySection(**table)
    assert limits.path_duration_s(section) == pytest.approx(seconds)
    assert build(section).duration_s == pytest.approx(seconds)  # what the run will fly
    if section.kind == "waypoints":  # arcs at the corners: shorter, never longer
        arcs = section.model_copy(update={"turn_rate_dps": 6.0})
        assert build(arcs).duration_s < limits.path_duration_s(arcs)


@pytest.mark.parametrize(
    ("head", "field"),
    [
        pytest.param("seeds = 1000000000000\n", "seeds", id="seed-count-1e12"),
        pytest.param("seeds = 1000\n", "grid", id="runs-over-a-million"),
    ],
)
def test_a_sweep_too_big_to_expand_is_refused(
    here: Path, head: str, field: str, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = '[grid]\n"wind.mean_mps" = [' + ", ".join(str(k / 100) for k in range(1001)) + "]\n"
    (here / "sw.toml").write_text(head + 'base = "s.toml"\n' + grid)
    refused(["sweep", "sw.toml", "--out", "sw", "--workers", "1"], field, here, capsys)

"""Plugins: a package installed with an entry point adds a controller by name, and the local
pool's and Dask's worker processes (fresh interpreters) find it.

The test writes a tiny package into a temporary folder, pip-installs it into this interpreter
(no network: ``--no-deps --no-build-isolation``), runs a sweep that names its controller on the
local pool and on a real Dask cluster on 127.0.0.1, and uninstalls it at the end.
"""

from __future__ import annotations

import importlib
import sqlite3
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

import simfc
from simfc import controllers, plugins, trajectory
from simfc.experiments.sweep import load_sweep, run_sweep
from simfc.scenario import TrajectorySection, load
from simfc.simulation import simulate

TINY = """
[scenario]
name = "tiny"
seed = 7
duration_s = 5.0

[swarm]
shape = [2, 2]
layer_altitude_m = [100.0, 90.0]

[trajectory]
kind = "line"
length_m = 500.0
speed_mps = 10.0

[sensing]
mode = "ideal"

[network]
backend = "ideal"
"""

MODULE = '''
"""A third-party controller (SIMFC's command, slowed to 60 %) and trajectory (due north)."""
import math

from simfc import trajectory
from simfc.controllers import ControllerSpec, get

_simfc = get("simfc")


def control(obs, params):
    return 0.6 * _simfc(obs, params)


SPEC = ControllerSpec(control=control)


def north(section):
    return trajectory.line(section.start_m, math.pi / 2, section.length_m, section.speed_mps)
'''


def _pip(*args: str) -> None:
    subprocess.run(
        [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q", *args],
        check=True,
        timeout=300,
        capture_output=True,
    )


@pytest.fixture
def plugin(tmp_path: Path) -> Iterator[str]:
    """Install a package registering controller ``probe-<hex>`` and trajectory
    ``north-<hex>``; yields the tag."""
    tag = uuid.uuid4().hex[:8]
    name, module = f"probe-{tag}", f"simfc_probe_{tag}"
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / f"{module}.py").write_text(MODULE)
    (pkg / "pyproject.toml").write_text(
        f"""[build-system]
requires = ["setuptools"]
build-backend = "setuptools.build_meta"

[project]
name = "simfc-probe-{tag}"
version = "0.1"

[tool.setuptools]
py-modules = ["{module}"]

[project.entry-points."simfc.controllers"]
{name} = "{module}:SPEC"

[project.entry-points."simfc.trajectories"]
north-{tag} = "{module}:north"
"""
    )
    assert name not in controllers.names()
    _pip("install", "--no-deps", "--no-build-isolation", str(pkg))
    importlib.invalidate_caches()
    try:
        yield tag
    finally:
        _pip("uninstall", "-y", f"simfc-probe-{tag}")
        controllers.registry._REGISTRY.pop(name, None)
        trajectory._REGISTRY.pop(f"north-{tag}", None)
        importlib.invalidate_caches()


def _metrics(out: Path) -> dict[str, str]:
    db = sqlite3.connect(out / "ledger.sqlite")
    try:
        return dict(db.execute("SELECT key, metrics FROM runs").fetchall())
    finally:
        db.close()


@pytest.mark.slow
def test_an_installed_controller_runs_by_name_on_the_pool_and_on_dask(
    plugin: str, tmp_path: Path
) -> None:
    distributed = pytest.importorskip("distributed")
    tag = plugin
    plugin, north = f"probe-{tag}", f"north-{tag}"
    assert plugin in controllers.names()
    assert north in plugins.trajectory_kinds()
    controllers.check_controller(plugin)  # the public checker accepts it
    (tmp_path / "tiny.toml").write_text(TINY)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f'base = "tiny.toml"\nseeds = 2\n\n[grid]\n"flocking.controller" = ["simfc", "{plugin}"]\n'
        f'"trajectory.kind" = ["line", "{north}"]\n'
    )
    spec = load_sweep(sweep)
    local = run_sweep(spec, tmp_path / "local", workers=2, progress=False)
    assert local.num_rows == 8
    assert set(local.column("status").to_pylist()) == {"done"}
    with distributed.LocalCluster(
        host="127.0.0.1",
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = run_sweep(
            spec, tmp_path / "dask", dask_address=cluster.scheduler_address, progress=False
        )
    assert set(remote.column("status").to_pylist()) == {"done"}
    assert _metrics(tmp_path / "dask") == _metrics(tmp_path / "local")
    # the workers flew the plugin: each of its runs is this process's run of it, not SIMFC's
    got = [_as_json(m) for m in _metrics(tmp_path / "local").values()]
    probe_runs = [m for m in got if m["controller"] == plugin]
    assert len(probe_runs) == 4
    ntad = {(m["seed"], m["NTAD"]) for m in probe_runs}
    for seed in {m["seed"] for m in probe_runs}:
        sets = [f"flocking.controller={plugin}", f"scenario.seed={seed}"]
        here = simulate(load(str(tmp_path / "tiny.toml"), sets))
        ref = simulate(load(str(tmp_path / "tiny.toml"), [f"scenario.seed={seed}"]))
        assert (seed, here.metrics["NTAD"]) in ntad
        assert here.metrics["NTAD"] != ref.metrics["NTAD"]
    # the plugin trajectory flew north in the workers too: the same metrics as here
    sets = [f"trajectory.kind={north}", f"scenario.seed={probe_runs[0]['seed']}"]
    went = simulate(load(str(tmp_path / "tiny.toml"), sets))
    root = went.trajectory_frame().query("id == 'L11'")
    assert root["y"].iloc[-1] > 40.0 and abs(root["x"].iloc[-1]) < 1.0
    assert any(
        m["D_L"] == went.metrics["D_L"] and m["NTAD"] == went.metrics["NTAD"]
        for m in got
        if m["controller"] == "simfc"
    )


def _as_json(text: str) -> dict[str, object]:
    import json

    out: dict[str, object] = json.loads(text)
    return out


def test_a_trajectory_registered_at_run_time_is_flown() -> None:
    def square(section: TrajectorySection) -> trajectory.Trajectory:
        a = section.length_m or 100.0
        return trajectory.waypoints([(0.0, 0.0), (a, 0.0), (a, a), (0.0, a)], section.speed_mps)

    trajectory.register("test-square", square)
    try:
        res = simfc.run("line", ["trajectory.kind=test-square", "trajectory.length_m=60"])
        root = res.trajectory_frame().query("id == 'L11'")
        assert root["x"].max() > 55.0 and root["y"].max() > 55.0  # both legs flown
        assert res.metrics["duration"] == pytest.approx(180.0 / 10.0, abs=1.0)
    finally:
        trajectory._REGISTRY.pop("test-square", None)
        plugins.registered_trajectories.discard("test-square")
    with pytest.raises(simfc.InputError, match="unknown trajectory kind 'test-square'"):
        simfc.load("line", ["trajectory.kind=test-square"])

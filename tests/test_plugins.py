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

from simfc import controllers
from simfc.experiments.sweep import load_sweep, run_sweep
from simfc.scenario import load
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
"""A third-party controller: SIMFC's command, slowed to 60 %."""
from simfc.controllers import ControllerSpec, get

_simfc = get("simfc")


def control(obs, params):
    return 0.6 * _simfc(obs, params)


SPEC = ControllerSpec(control=control)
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
    """Install a package registering controller ``probe-<hex>``; yields its name."""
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
"""
    )
    assert name not in controllers.names()
    _pip("install", "--no-deps", "--no-build-isolation", str(pkg))
    importlib.invalidate_caches()
    try:
        yield name
    finally:
        _pip("uninstall", "-y", f"simfc-probe-{tag}")
        controllers.registry._REGISTRY.pop(name, None)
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
    assert plugin in controllers.names()
    controllers.check_controller(plugin)  # the public checker accepts it
    (tmp_path / "tiny.toml").write_text(TINY)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f'base = "tiny.toml"\nseeds = 2\n\n[grid]\n"flocking.controller" = ["simfc", "{plugin}"]\n'
    )
    spec = load_sweep(sweep)
    local = run_sweep(spec, tmp_path / "local", workers=2, progress=False)
    assert local.num_rows == 4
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
    assert len(probe_runs) == 2
    for m in probe_runs:
        seed = f"scenario.seed={m['seed']}"
        here = simulate(load(str(tmp_path / "tiny.toml"), [f"flocking.controller={plugin}", seed]))
        ref = simulate(load(str(tmp_path / "tiny.toml"), [seed]))
        assert m["NTAD"] == here.metrics["NTAD"] != ref.metrics["NTAD"]
        assert m["D_L"] == here.metrics["D_L"]


def _as_json(text: str) -> dict[str, object]:
    import json

    out: dict[str, object] = json.loads(text)
    return out

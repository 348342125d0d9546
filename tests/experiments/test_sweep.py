"""Sweeps: grid expansion, the ledger and resuming, failures, SIGKILL, Dask, bad sweep files."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from simfc import controllers
from simfc.controllers.base import FlockingParams, Observation
from simfc.errors import InputError
from simfc.experiments import (
    RunItem,
    SerialExecutor,
    SweepSpec,
    cli_sweep,
    expand,
    load_sweep,
    parse_sweep,
    run_key,
    run_many,
    run_sweep,
    scenario_key,
)
from simfc.experiments.executors import RunFn, make_executor

TINY_TOML = """
[scenario]
name = "tiny"
seed = 7
duration_s = {duration}

[swarm]
shape = [2, 2]
layer_altitude_m = [100.0, 90.0]

[trajectory]
kind = "line"
length_m = 500.0
speed_mps = 10.0

[wind]
mean_mps = 1.0
gust_sigma_mps = 0.3

[sensing]
mode = "ideal"

[network]
backend = "ideal"

[metrics]
warmup_s = 2.0
"""

GRID = """
base = "tiny.toml"
seeds = {seeds}

[grid]
"timing.T22_s" = [3, 5]
"flocking.controller" = ["simfc", "boids"]
"""


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    """A folder with ``tiny.toml`` (6 UAVs, 5 s) beside the sweep files."""
    (tmp_path / "tiny.toml").write_text(TINY_TOML.format(duration=5.0))
    return tmp_path


def write(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def ledger_rows(out: Path) -> list[tuple[Any, ...]]:
    db = sqlite3.connect(out / "ledger.sqlite", timeout=30.0)
    try:
        return db.execute(
            "SELECT key, status, seed, overrides, wall_s, error FROM runs ORDER BY key"
        ).fetchall()
    finally:
        db.close()


class CountingExecutor(SerialExecutor):
    """In-process, counting the runs it is given."""

    def __init__(self) -> None:
        self.ran: list[str] = []

    def run(self, fn: RunFn, args: Sequence[Any], keys: Sequence[str]) -> Iterator[tuple[int, Any]]:
        self.ran.extend(keys)
        yield from super().run(fn, args, keys)


# --------------------------------------------------------------------------- expansion


def test_grid_expansion_is_the_cartesian_product(folder: Path) -> None:
    spec = load_sweep(write(folder, GRID.format(seeds=3)))
    assert spec.seeds == [1, 2, 3]
    assert Path(spec.base) == (folder / "tiny.toml").resolve()
    items = expand(spec)
    assert len(items) == 2 * 2 * 3
    combos = [
        (it.params["timing.T22_s"], it.params["flocking.controller"], it.seed) for it in items
    ]
    assert combos[:4] == [(3, "simfc", 1), (3, "simfc", 2), (3, "simfc", 3), (3, "boids", 1)]
    assert combos[-1] == (5, "boids", 3)
    assert len(set(combos)) == 12
    assert len({it.key for it in items}) == 12
    for it in items:
        assert it.scenario.timing.T22_s == it.params["timing.T22_s"]
        assert it.scenario.flocking.controller == it.params["flocking.controller"]
        assert it.scenario.scenario.seed == it.seed
    assert [it.key for it in expand(spec)] == [it.key for it in items]  # stable


def test_seeds_list_set_and_cases(folder: Path) -> None:
    text = """
base = "tiny.toml"
seeds = [4, 9]
[set]
"scenario.duration_s" = 3.0
[[cases]]
"timing.T21_s" = 1
"timing.T22_s" = 1
[[cases]]
"timing.T21_s" = 3
"timing.T22_s" = 5
[grid]
"wind.mean_mps" = [0.0, 2.0, 0.0]
"""
    items = expand(load_sweep(write(folder, text)))
    assert len(items) == 2 * 2 * 2  # the repeated grid value runs once
    assert {(it.scenario.timing.T21_s, it.scenario.timing.T22_s) for it in items} == {
        (1.0, 1.0),
        (3.0, 5.0),
    }
    assert {it.seed for it in items} == {4, 9}
    assert all(it.scenario.scenario.duration_s == 3.0 for it in items)
    assert all("scenario.duration_s" not in it.params for it in items)  # fixed, not a column
    assert all(it.overrides["scenario.duration_s"] == 3.0 for it in items)
    assert list(items[0].params) == ["timing.T21_s", "timing.T22_s", "wind.mean_mps"]


def test_default_seed_is_the_base_scenarios(folder: Path) -> None:
    items = expand(parse_sweep('base = "line"\n[grid]\n"timing.T22_s" = [5]'))
    assert [it.seed for it in items] == [1]
    assert items[0].scenario.scenario.name == "line"


def test_run_key_depends_on_base_text_overrides_and_seed() -> None:
    k = run_key("a", {"x.y": 1}, 1)
    assert k == run_key("a", {"x.y": 1}, 1)
    assert len(k) == 16
    assert len({k, run_key("b", {"x.y": 1}, 1), run_key("a", {"x.y": 2}, 1)}) == 3
    assert run_key("a", {"x.y": 1}, 2) != k
    assert run_key("a", {"p.q": 1, "x.y": 2}, 1) == run_key("a", {"x.y": 2, "p.q": 1}, 1)


def test_sweep_spec_is_frozen_and_strict() -> None:
    spec = SweepSpec(base="line", grid={"timing.T22_s": [1]})
    with pytest.raises(ValueError, match="frozen"):
        spec.base = "circle"  # type: ignore[misc]
    with pytest.raises(ValueError, match="extra"):
        SweepSpec(base="line", grid={"timing.T22_s": [1]}, bogus=1)  # type: ignore[call-arg]


# --------------------------------------------------------------------------- running, ledger


def test_sweep_writes_ledger_and_table(folder: Path) -> None:
    out = folder / "out"
    spec = load_sweep(write(folder, GRID.format(seeds=2)))
    table = run_sweep(spec, out, workers=1, progress=False)
    assert table.num_rows == 8
    assert table.column_names[:4] == ["key", "timing.T22_s", "flocking.controller", "seed"]
    for col in ("status", "error", "wall_s", "NTAD", "NAAD", "D_L", "min_separation", "collisions"):
        assert col in table.column_names
    assert set(table.column("status").to_pylist()) == {"done"}
    assert pq.read_table(out / "results.parquet").equals(table)
    rows = ledger_rows(out)
    assert len(rows) == 8
    assert sorted(table.column("key").to_pylist()) == [r[0] for r in rows]
    db = sqlite3.connect(out / "ledger.sqlite")
    try:
        key, metrics = db.execute("SELECT key, metrics FROM runs LIMIT 1").fetchone()
    finally:
        db.close()
    m = json.loads(metrics)
    row = next(r for r in table.to_pylist() if r["key"] == key)
    assert row["NTAD"] == m["NTAD"]
    assert row["collisions"] == m["collisions"]


def test_rerun_resumes_with_zero_new_runs(folder: Path) -> None:
    out = folder / "out"
    spec = load_sweep(write(folder, GRID.format(seeds=2)))
    first = CountingExecutor()
    t1 = run_many(expand(spec), out, progress=False, executor=first)
    assert len(first.ran) == 8
    before = ledger_rows(out)
    again = CountingExecutor()
    t2 = run_many(expand(spec), out, progress=False, executor=again)
    assert again.ran == []
    assert ledger_rows(out) == before  # nothing rewritten
    assert t2.equals(t1)


def test_growing_a_sweep_runs_only_the_new_runs(folder: Path) -> None:
    out = folder / "out"
    ex = CountingExecutor()
    run_sweep(load_sweep(write(folder, GRID.format(seeds=1))), out, workers=1, progress=False)
    table = run_many(
        expand(load_sweep(write(folder, GRID.format(seeds=2)))), out, progress=False, executor=ex
    )
    assert len(ex.ran) == 4
    assert table.num_rows == 8
    assert sorted(table.column("seed").to_pylist()) == [1] * 4 + [2] * 4


def test_run_many_takes_whole_scenarios(folder: Path) -> None:
    from simfc import scenario

    scs = [scenario.load(str(folder / "tiny.toml"), [f"scenario.seed={s}"]) for s in (1, 2, 1)]
    table = run_many(scs, folder / "out", workers=1, progress=False)
    assert table.num_rows == 2
    assert table.column("key").to_pylist() == [scenario_key(scs[0]), scenario_key(scs[1])]


def _track_sweep(folder: Path) -> Path:
    t = np.arange(0.0, 6.0, 0.5)
    rows = "\n".join(f"{ti},{10.0 * ti},0.0" for ti in t)
    (folder / "good.csv").write_text("t,x,y\n" + rows + "\n")
    text = """
base = "tiny.toml"
seeds = [1, 2]
[set]
"trajectory.kind" = "track"
[grid]
"trajectory.file" = ["good.csv", "missing.csv"]
"""
    return write(folder, text)


def test_failing_run_is_recorded_and_the_others_finish(folder: Path) -> None:
    out = folder / "out"
    table = run_sweep(load_sweep(_track_sweep(folder)), out, workers=2, progress=False)
    rows = table.to_pylist()
    assert len(rows) == 4
    good = [r for r in rows if r["trajectory.file"] == "good.csv"]
    bad = [r for r in rows if r["trajectory.file"] == "missing.csv"]
    assert [r["status"] for r in good] == ["done", "done"]
    assert all(r["NTAD"] is not None for r in good)
    assert [r["status"] for r in bad] == ["failed", "failed"]
    for r in bad:
        assert r["error"].startswith("InputError: trajectory.file: cannot read")
        assert "\n" not in r["error"]
        assert r["NTAD"] is None
    db = sqlite3.connect(out / "ledger.sqlite")
    try:
        tb = db.execute("SELECT traceback FROM runs WHERE status = 'failed'").fetchall()
    finally:
        db.close()
    assert len(tb) == 2
    assert all("Traceback" in x[0] for x in tb)


def test_failed_runs_stay_failed_unless_retried(folder: Path) -> None:
    out = folder / "out"
    spec = load_sweep(_track_sweep(folder))
    run_sweep(spec, out, workers=1, progress=False)
    (folder / "missing.csv").write_text((folder / "good.csv").read_text())
    ex = CountingExecutor()
    table = run_many(expand(spec), out, progress=False, executor=ex)
    assert ex.ran == []
    assert table.column("status").to_pylist().count("failed") == 2
    table = run_many(expand(spec), out, progress=False, executor=ex, retry_failed=True)
    assert len(ex.ran) == 2
    assert set(table.column("status").to_pylist()) == {"done"}
    assert len(ledger_rows(out)) == 4


def test_a_controller_that_raises_fails_only_its_runs(
    folder: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def explode(obs: Observation, params: FlockingParams) -> np.ndarray:
        raise RuntimeError("boom")

    monkeypatch.setitem(
        controllers._REGISTRY, "explode", controllers.ControllerSpec(control=explode)
    )
    text = 'base = "tiny.toml"\n[grid]\n"flocking.controller" = ["simfc", "explode", "boids"]'
    table = run_sweep(load_sweep(write(folder, text)), folder / "out", workers=1, progress=False)
    rows = {r["flocking.controller"]: r for r in table.to_pylist()}
    assert rows["simfc"]["status"] == rows["boids"]["status"] == "done"
    assert rows["explode"]["status"] == "failed"
    assert rows["explode"]["error"] == "RuntimeError: boom"


class LosingExecutor(SerialExecutor):
    """Loses its second run, as a pool whose worker died would."""

    def run(self, fn: RunFn, args: Sequence[Any], keys: Sequence[str]) -> Iterator[tuple[int, Any]]:
        for i, (idx, outcome) in enumerate(super().run(fn, args, keys)):
            yield idx, (OSError("worker died") if i == 1 else outcome)


def test_runs_lost_by_the_executor_are_not_recorded(folder: Path) -> None:
    out = folder / "out"
    items = expand(load_sweep(write(folder, GRID.format(seeds=1))))
    table = run_many(items, out, progress=False, executor=LosingExecutor())
    assert table.num_rows == 3
    assert len(ledger_rows(out)) == 3
    ex = CountingExecutor()
    table = run_many(items, out, progress=False, executor=ex)
    assert ex.ran == [items[1].key]
    assert table.num_rows == 4


def test_executor_choice() -> None:
    assert isinstance(make_executor(1), SerialExecutor)
    assert "2 processes" in make_executor(2).description
    with pytest.raises(InputError, match="--workers"):
        make_executor(0)
    with pytest.raises(InputError, match="not both"):
        make_executor(2, "tcp://127.0.0.1:1")


# --------------------------------------------------------------------------- command line


def sweep_command() -> list[str]:
    """``simfc sweep`` once cli.py lists it, else the module that provides it."""
    from simfc import cli

    if "sweep" in getattr(cli, "COMMANDS", {}):
        return [sys.executable, "-m", "simfc.cli", "sweep"]
    return [sys.executable, "-m", "simfc", "sweep"]


def run_cli(argv: list[str]) -> int:
    from simfc import cli

    if "sweep" in getattr(cli, "COMMANDS", {}):
        return cli.main(["sweep", *argv])
    return cli.main(["sweep", *argv])


def test_cli_runs_then_resumes(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sweep = write(folder, GRID.format(seeds=1))
    out = folder / "out"
    assert run_cli([str(sweep), "--out", str(out), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert "4 done, 0 failed" in captured.out
    assert "running 4 runs" in captured.err
    assert run_cli([str(sweep), "--out", str(out), "--workers", "1"]) == 0
    assert "all 4 runs already finished" in capsys.readouterr().err


def test_cli_exit_status_1_when_a_run_failed(
    folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = _track_sweep(folder)
    assert run_cli([str(sweep), "--out", str(folder / "out"), "--workers", "1"]) == 1
    captured = capsys.readouterr()
    assert "2 done, 2 failed" in captured.out
    assert "cannot read" in captured.err


def test_add_sweep_command_to_a_parser() -> None:
    import argparse

    parser = argparse.ArgumentParser(prog="simfc")
    sub = parser.add_subparsers(dest="command", required=True)
    cli_sweep.add_sweep_command(sub)
    args = parser.parse_args(["sweep", "s.toml", "--out", "d", "--workers", "3"])
    assert args.func is cli_sweep.cmd_sweep
    assert (args.sweep, args.out, args.workers, args.dask) == (Path("s.toml"), Path("d"), 3, None)
    args = parser.parse_args(["sweep", "s.toml", "--dask", "tcp://127.0.0.1:8786"])
    assert args.dask == "tcp://127.0.0.1:8786"
    assert args.workers is None


BAD_SWEEPS = {
    "not TOML": ('base = "tiny.toml', "sweep.toml: not valid TOML"),
    "no base": ('[grid]\n"timing.T22_s" = [1]', "base: required key is missing"),
    "empty grid": ('base = "tiny.toml"\n[grid]', "grid: is empty"),
    "no grid": ('base = "tiny.toml"', "grid: required"),
    "scalar value": ('base = "tiny.toml"\n[grid]\n"timing.T22_s" = 3', "must be a list"),
    "empty list": ('base = "tiny.toml"\n[grid]\n"timing.T22_s" = []', "list of values is empty"),
    "unknown grid key": (
        'base = "tiny.toml"\n[grid]\n"timing.T99_s" = [1]',
        'grid."timing.T99_s": not a key of the scenario schema',
    ),
    "section as key": ('base = "tiny.toml"\n[grid]\ntiming = [1]', "grid.timing: 'timing' is a"),
    "unknown top-level key": (
        'base = "tiny.toml"\nbogus = 1\n[grid]\n"timing.T22_s" = [1]',
        "bogus: unknown key",
    ),
    "unknown base": ('base = "nope"\n[grid]\n"timing.T22_s" = [1]', "base: 'nope' is neither"),
    "base not a scenario": (  # (the sweep file itself)
        'base = "sweep.toml"\n[grid]\n"timing.T22_s" = [1]',
        "sweep.toml is not a valid scenario: ",
    ),
    "bad value": (
        'base = "tiny.toml"\n[grid]\n"timing.T21_s" = [1, 9]',
        "timing: T21_s (9.0) must not exceed T22_s (5.0) (in the run timing.T21_s=9",
    ),
    "unknown controller": (
        'base = "tiny.toml"\n[grid]\n"flocking.controller" = ["nope"]',
        "flocking.controller: unknown controller 'nope'",
    ),
    "seed in grid": ('base = "tiny.toml"\n[grid]\n"scenario.seed" = [1]', "give seeds with"),
    "zero seeds": ('base = "tiny.toml"\nseeds = 0\n[grid]\n"timing.T22_s" = [1]', "seeds:"),
}


@pytest.mark.parametrize("case", list(BAD_SWEEPS))
def test_bad_sweep_files_give_one_line_and_exit_2(
    folder: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    text, message = BAD_SWEEPS[case]
    sweep = write(folder, text)
    out = folder / "out"
    assert run_cli([str(sweep), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("simfc: error: ")
    assert message in err
    assert "Traceback" not in err
    assert not out.exists()


def test_missing_sweep_file_and_bad_flags(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli([str(folder / "none.toml")]) == 2
    assert "cannot be read" in capsys.readouterr().err
    sweep = write(folder, GRID.format(seeds=1))
    assert run_cli([str(sweep), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert run_cli([str(sweep), "--workers", "2", "--dask", "tcp://127.0.0.1:1"]) == 2
    capsys.readouterr()


# --------------------------------------------------------------------------- SIGKILL


def _done(out: Path) -> int:
    path = out / "ledger.sqlite"
    if not path.exists():
        return 0
    db = sqlite3.connect(path, timeout=5.0)
    try:
        return int(db.execute("SELECT count(*) FROM runs WHERE status = 'done'").fetchone()[0])
    except sqlite3.OperationalError:  # the table is not created yet
        return 0
    finally:
        db.close()


@pytest.mark.slow
def test_sigkill_mid_sweep_loses_and_duplicates_nothing(folder: Path) -> None:
    (folder / "tiny.toml").write_text(TINY_TOML.format(duration=30.0))
    sweep = write(folder, GRID.format(seeds=3))  # 12 runs of ~0.3 s each
    out = folder / "out"
    cmd = [*sweep_command(), str(sweep), "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120.0
    try:
        while _done(out) < 3:
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            assert time.monotonic() < deadline, "the sweep never finished 3 runs"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
        if proc.stderr:
            proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    before = {r[0]: r for r in ledger_rows(out)}
    assert 3 <= len(before) < 12, "the sweep was not killed mid-way"
    assert not (out / "results.parquet").exists()

    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    after = ledger_rows(out)
    keys = [r[0] for r in after]
    assert len(keys) == len(set(keys)) == 12
    assert all(r[1] == "done" for r in after)
    for r in after:  # the runs finished before the kill were not run again
        if r[0] in before:
            assert r == before[r[0]]
    table = pq.read_table(out / "results.parquet")
    assert sorted(table.column("key").to_pylist()) == sorted(keys)
    assert {it.key for it in expand(load_sweep(sweep))} == set(keys)


@pytest.mark.slow
def test_sigkill_of_a_pool_sweep_leaves_no_worker_behind(folder: Path) -> None:
    psutil = pytest.importorskip("psutil")
    (folder / "tiny.toml").write_text(TINY_TOML.format(duration=30.0))
    sweep = write(folder, GRID.format(seeds=3))
    out = folder / "out"
    cmd = [*sweep_command(), str(sweep), "--out", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120.0
    try:
        while _done(out) < 2:
            assert proc.poll() is None
            assert time.monotonic() < deadline, "the sweep never finished 2 runs"
            time.sleep(0.02)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert len(children) >= 2  # the pool's workers (and the fork server)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    _, alive = psutil.wait_procs(children, timeout=15.0)
    for p in alive:  # do not leak them into the rest of the test session
        p.kill()
    assert alive == []
    assert 2 <= len(ledger_rows(out)) < 12


# --------------------------------------------------------------------------- Dask


@pytest.mark.slow
def test_dask_cluster_gives_the_local_pools_results(folder: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = load_sweep(write(folder, GRID.format(seeds=2)))
    local = run_sweep(spec, folder / "local", workers=2, progress=False)
    with distributed.LocalCluster(
        host="127.0.0.1",
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        remote = run_sweep(spec, folder / "dask", dask_address=address, progress=False)
    assert remote.num_rows == local.num_rows == 8
    assert remote.drop_columns(["wall_s"]).equals(local.drop_columns(["wall_s"]))

    def metrics(out: Path) -> dict[str, str]:
        db = sqlite3.connect(out / "ledger.sqlite")
        try:
            return dict(db.execute("SELECT key, metrics FROM runs").fetchall())
        finally:
            db.close()

    assert metrics(folder / "dask") == metrics(folder / "local")  # byte-identical metrics.json


def test_unreachable_scheduler_is_an_input_error(folder: Path) -> None:
    pytest.importorskip("distributed")
    from simfc.experiments.executors import DaskExecutor

    with pytest.raises(InputError, match="cannot reach the scheduler"):
        DaskExecutor("tcp://127.0.0.1:1", timeout_s=0.5)


def test_items_are_picklable_for_workers(folder: Path) -> None:
    import pickle

    items = expand(load_sweep(write(folder, GRID.format(seeds=1))))
    again: list[RunItem] = pickle.loads(pickle.dumps(items))
    assert [it.scenario for it in again] == [it.scenario for it in items]


@pytest.mark.parametrize(
    "value",
    [1, -3, 2.5, 1e-300, 0.1, True, False, "boids", 'quo"te', [3, 2], [[0.0, 1.0], [2.0, 3.0]]],
)
def test_override_values_round_trip_through_toml(value: Any) -> None:
    from simfc.experiments.sweep import toml_value
    from simfc.scenario import parse_value

    assert parse_value(toml_value(value)) == value


def test_experiments_exports_are_sorted_and_exist() -> None:
    from simfc import experiments

    assert experiments.__all__ == sorted(experiments.__all__)
    assert all(hasattr(experiments, name) for name in experiments.__all__)

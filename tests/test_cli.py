"""The ``simfc`` command: outputs of ``run``, ``scenarios``, ``show``, and refusal of bad input."""

from __future__ import annotations

import json
import tomllib
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from simfc import cli, outdir, results
from simfc import scenario as sc

COLUMNS = ["t", "id", "x", "y", "z", "vx", "vy", "vz"]


def test_console_script_points_at_main() -> None:
    (ep,) = entry_points(group="console_scripts", name="simfc")
    assert ep.value == "simfc.cli:main"
    assert ep.load() is cli.main


@pytest.mark.slow  # two whole line flights in fresh interpreters
def test_run_writes_the_three_files_and_reruns_identically(tmp_path: Path, simfc_cli: Any) -> None:
    out = tmp_path / "run"
    p = simfc_cli("run", "line", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert sorted(f.name for f in out.iterdir()) == [
        "broadcasts.parquet",  # the two optional replay files (docs/viewer.md)
        "leader_age.parquet",
        "metrics.json",
        "scenario.toml",
        "trajectory.parquet",
    ]
    assert str(out) in p.stdout  # the report says where the results are
    met = json.loads((out / "metrics.json").read_text())
    n, k = met["n_uavs"], 101  # 9 UAVs, sampled every second for 100 s (0 to 100 inclusive)
    table = pq.read_table(out / "trajectory.parquet")
    assert table.column_names == COLUMNS
    assert table.num_rows == n * k
    t = table.column("t").to_numpy()
    ids = [str(x) for x in table.column("id").to_pylist()]
    assert len(set(zip(t.tolist(), ids, strict=True))) == n * k  # one row per UAV per sample
    assert sorted(set(ids)) == sorted(
        ["L11", "L12", "L13", "F11", "F12", "F21", "F22", "F31", "F32"]
    )
    np.testing.assert_allclose(np.unique(t), np.arange(k, dtype=float), atol=1e-9)
    for c in ("x", "y", "z", "vx", "vy", "vz"):
        assert np.all(np.isfinite(table.column(c).to_numpy()))
    # the root's x at the end of the line
    last = table.filter(
        (table.column("t").to_numpy() == t.max()) & np.array([i == "L11" for i in ids])
    )
    assert last.column("x").to_numpy()[0] == pytest.approx(1000.0, abs=5.0)
    # scenario.toml is the resolved scenario: loading it gives the same model ...
    again = sc.load(str(out / "scenario.toml"))
    assert again == sc.load("line")
    # ... and running it gives byte-identical metrics
    out2 = tmp_path / "rerun"
    p = simfc_cli("run", str(out / "scenario.toml"), "--out", str(out2), "--quiet")
    assert p.returncode == 0, p.stderr
    assert p.stdout == ""  # --quiet
    assert (out2 / "metrics.json").read_bytes() == (out / "metrics.json").read_bytes()


def test_scenarios_lists_the_builtins(simfc_cli: Any) -> None:
    p = simfc_cli("scenarios")
    assert p.returncode == 0, p.stderr
    names = [line.split()[0] for line in p.stdout.splitlines() if line.strip()]
    assert {"line", "circle"} <= set(names)


@pytest.mark.parametrize("name", ["line", "circle"])
def test_show_prints_toml_that_validates(name: str, simfc_cli: Any) -> None:
    p = simfc_cli("show", name)
    assert p.returncode == 0, p.stderr
    assert sc.validate(tomllib.loads(p.stdout)) == sc.load(name)


def test_a_rerun_replaces_the_run_files_in_place(tmp_path: Path) -> None:
    out = tmp_path / "run"
    f = _tiny_file(tmp_path)
    assert cli.main(["run", str(f), "--out", str(out), "--quiet"]) == 0
    inode = out.stat().st_ino
    (out / "metrics.json").write_text("stale")
    assert cli.main(["run", str(f), "--out", str(out), "--quiet"]) == 0
    assert out.stat().st_ino == inode  # the folder itself was not renamed
    assert json.loads((out / "metrics.json").read_text())["n_uavs"] == 2 + 2  # the stale one went
    assert sorted(p.name for p in out.iterdir()) == sorted(
        (*results.RUN_FILES, *outdir.REPLAY_FILES)
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "tiny.toml"]  # no temp folder


def test_a_folder_with_other_content_is_refused_untouched(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    assert cli.main(["run", str(_tiny_file(tmp_path)), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "stale.txt" in err[0]
    assert sorted(p.name for p in out.iterdir()) == ["stale.txt"]
    assert (out / "stale.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "tiny.toml"]


def test_a_failed_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*_a: object, **_k: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(results.pq, "write_table", boom)
    out = tmp_path / "run"
    with pytest.raises(OSError):
        cli.main(["run", str(_tiny_file(tmp_path)), "--out", str(out), "--quiet"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]


def _tiny_file(folder: Path) -> Path:
    f = folder / "tiny.toml"
    f.write_text(
        '[swarm]\nshape = [2, 1]\n[trajectory]\nkind = "line"\nlength_m = 30.0\n'
        "[wind]\nmean_mps = 0.0\ngust_sigma_mps = 0.0\n"
    )
    return f


GOOD = '[swarm]\nshape = [3, 2]\n[trajectory]\nkind = "line"\nlength_m = 100.0\n'

BAD_INPUTS = {
    "not-toml": ("this is [not toml", [], None),
    "unknown-key": (GOOD + "[flocking]\nr1 = 2.0\n", [], "flocking.r1"),
    "r1-ge-r2": (GOOD + "[flocking]\nr1_m = 70.0\nr2_m = 70.0\n", [], "r1_m"),
    "negative-period": (GOOD + "[timing]\nT0_s = -0.1\n", [], "timing.T0_s"),
    "empty-swarm": (
        '[swarm]\nuav = []\n[trajectory]\nkind = "line"\nlength_m = 1.0\n',
        [],
        "swarm",
    ),
    "unknown-controller": (GOOD + '[flocking]\ncontroller = "nope"\n', [], "flocking.controller"),
    "unknown-backend": (GOOD + '[network]\nbackend = "nope"\n', [], "network.backend"),
    "set-unknown-key": (GOOD, ["--set", "flocking.nope=1"], "flocking.nope"),
    "set-not-key-value": (GOOD, ["--set", "flocking.r1_m"], "--set"),
    "t21-above-t22": (GOOD + "[timing]\nT21_s = 9.0\n", [], "T21_s"),
    "bad-track": (
        '[swarm]\nshape = [1, 1]\n[trajectory]\nkind = "track"\nfile = "missing.csv"\n',
        [],
        "trajectory.file",
    ),
}


def _bad_case(tmp_path: Path, case: str) -> tuple[list[str], Path, str]:
    text, extra, field = BAD_INPUTS[case]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    return ["run", str(f), "--out", str(out), *extra], out, field or str(f)


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_one_line_exit_2_nothing_written(
    tmp_path: Path, case: str, simfc_cli: Any
) -> None:
    argv, out, field = _bad_case(tmp_path, case)
    p = simfc_cli(*argv, cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert field in lines[0]
    assert lines[0].startswith("simfc: error: ")
    assert "Traceback" not in p.stderr
    assert not out.exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.toml"]  # no temp folder, no runs/
    assert p.stdout == ""


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_in_process(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    argv, out, field = _bad_case(tmp_path, case)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and field in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["run", "no-such-scenario"], "scenario"),
        (["show", "no-such-scenario"], "scenario"),
        (["run", "line", "--set", "scenario.seed=-1"], "scenario.seed"),
        (["frobnicate"], "usage"),
        ([], "usage"),
        (["run", "line", "--bogus-flag"], "usage"),
    ],
)
def test_other_bad_commands_exit_2_with_one_line(
    tmp_path: Path, argv: list[str], field: str, simfc_cli: Any
) -> None:
    p = simfc_cli(*argv, cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []

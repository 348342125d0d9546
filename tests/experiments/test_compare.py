"""``simfc compare-backends``: the same runs on two backends, means and differences."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from simfc import scenario as sc
from simfc.experiments.compare import compare_backends
from simfc.simulation import simulate

SHORT = ["scenario.duration_s=15", "pingall.start_s=2"]


def test_means_and_differences_are_those_of_the_runs() -> None:
    r = compare_backends("line", seeds=2, backends=("ideal", "channel"), overrides=SHORT)
    assert r["backends"] == ["ideal", "channel"] and r["seeds"] == 2
    for b in r["backends"]:
        for seed, row in zip((1, 2), r["runs"][b], strict=True):
            m = simulate(
                sc.load("line", [*SHORT, f"network.backend={b}", f"scenario.seed={seed}"])
            ).metrics
            assert row["NTAD"] == m["NTAD"] and row["ACM"] == m["ACM"] and row["NLP"] == m["NLP"]
            status = m["messages"]["status"]
            assert row["status_delivery"] == status["delivery_ratio"]
            assert row["status_delay_ms"] == pytest.approx(1e3 * status["delay_mean_s"])
        for k, v in r["mean"][b].items():
            vals = [row[k] for row in r["runs"][b]]
            if all(math.isnan(x) for x in vals):
                assert math.isnan(v)
            else:
                assert v == pytest.approx(np.nanmean(vals))
    for k, d in r["difference"].items():
        a, b = r["mean"]["ideal"][k], r["mean"]["channel"][k]
        assert (math.isnan(d) and (math.isnan(a) or math.isnan(b))) or d == pytest.approx(b - a)
    # the ideal network delivers everything as it leaves its UAV, U[0, 2 ms) after the tick
    # (a delay is counted from the tick); the radio takes longer
    ideal = r["mean"]["ideal"]
    assert ideal["status_delivery"] == 1.0 and ideal["ping_request_delivery"] == 1.0
    assert 0.0 < ideal["status_delay_ms"] < 2.0
    assert ideal["status_delay_ms"] < r["mean"]["channel"]["status_delay_ms"]


def test_the_command_prints_the_table_and_writes_compare_json(
    tmp_path: Path, simfc_cli: Any
) -> None:
    sets = [x for s in SHORT for x in ("--set", s)]
    p = simfc_cli("compare-backends", "line", "--backends", "ideal,channel", "--seeds", "1",
            "--out", str(tmp_path), *sets)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "ideal vs channel" in p.stdout and "NTAD" in p.stdout
    data = json.loads((tmp_path / "compare.json").read_text())
    assert data["backends"] == ["ideal", "channel"]
    # the kinds nothing was offered of (NaN, written as null) are named, not tabled: the
    # 15 s line has no location message to a threat set
    empty = [k for k, v in data["mean"]["ideal"].items() if v is None]
    assert "location_delivery" in empty
    assert all(data["mean"]["channel"][k] is None for k in empty)
    marker = "no receptions offered on either backend: "
    assert p.stdout.count(marker) == 1
    note = p.stdout.split(marker, 1)[1].split("written", 1)[0]  # rich wraps it at 80 columns
    assert sorted(" ".join(note.split()).split(", ")) == sorted(empty)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--backends", "channel"], "--backends"),
        (["--backends", "channel,bogus"], "bogus"),
        (["--seeds", "0"], "--seeds"),
        (["--set", "pingall.pattern=sideways"], "pingall.pattern"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, args: list[str], field: str, simfc_cli: Any
) -> None:
    p = simfc_cli("compare-backends", "line", "--out", str(tmp_path / "out"), *args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], p.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.ns3
def test_channel_and_ns3_fly_the_same_flock() -> None:
    r = compare_backends("line", seeds=1, backends=("channel", "ns3"), overrides=SHORT)
    ch, ns = r["mean"]["channel"], r["mean"]["ns3"]
    assert ch["ACM"] == pytest.approx(ns["ACM"], rel=0.05)
    assert ch["NTAD"] == pytest.approx(ns["NTAD"], rel=0.05)
    assert ns["status_delivery"] > 0.95 and ns["ping_request_delivery"] > 0.95
    assert 0.0 < ns["status_delay_ms"] < 10.0

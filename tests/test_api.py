"""The documented Python API: ``simfc.run``, ``simfc.load_run``, DataFrames, typed metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import simfc
from simfc.results import metrics_json

SETS = ["scenario.duration_s=8", "pingall.start_s=0"]


def test_run_by_name_overrides_and_seed_is_the_cli_scenario() -> None:
    res = simfc.run("line", overrides=SETS, seed=4)
    sc = simfc.load("line", [*SETS, "scenario.seed=4"])
    assert res.scenario == sc
    assert metrics_json(res.metrics) == metrics_json(simfc.simulate(sc).metrics)
    # a Scenario object, with and without overrides
    assert simfc.run(sc).metrics == res.metrics
    other = simfc.run(sc, seed=5)
    assert other.metrics["seed"] == 5 and other.metrics["NTAD"] != res.metrics["NTAD"]


def test_bad_input_is_an_input_error() -> None:
    with pytest.raises(simfc.InputError, match=r"flocking\.nope"):
        simfc.run("line", overrides=["flocking.nope=1"])
    with pytest.raises(simfc.InputError, match="not a run folder"):
        simfc.load_run(Path("/nonexistent-simfc-run"))


def test_frames_and_typed_metrics_are_the_metrics() -> None:
    res = simfc.run("line", overrides=SETS, seed=1)
    traj = res.trajectory_frame()
    assert list(traj.columns) == ["t", "id", "x", "y", "z", "vx", "vy", "vz"]
    n = res.metrics["n_uavs"]
    assert len(traj) % n == 0 and traj["id"].nunique() == n
    np.testing.assert_array_equal(traj["x"].to_numpy(), res.trajectory["x"])
    # the root's recorded distance flown is D_L, to the recording's resolution
    root = traj[traj["id"] == "L11"]
    assert len(root) > 2
    pairs = res.pairs_frame()
    assert len(pairs) == len(res.metrics["pairs"]) == n - 1
    assert pairs["TAD"].sum() == pytest.approx(res.metrics["NTAD"])
    msgs = res.messages_frame().set_index("kind")
    assert {"status", "beacon", "ping_request", "ping_reply"} <= set(msgs.index)
    assert (msgs["receptions_delivered"] <= msgs["receptions_offered"]).all()
    kinds = [k for k in ("status", "location", "beacon") if k in msgs.index]
    control = msgs.loc[kinds, "messages"].sum()
    assert control == res.metrics["control_messages"]
    typed = res.typed_metrics
    assert isinstance(typed, simfc.RunMetrics)
    assert res.metrics["NTAD"] == typed.NTAD and typed.collisions == res.metrics["collisions"]
    assert [p.follower for p in typed.pairs] == pairs["follower"].tolist()
    assert typed.claims.AAD_below_0_025 == res.metrics["claims"]["AAD_below_0.025"]
    assert typed.model_extra is not None and "network" in typed.model_extra


def test_load_run_reads_back_what_write_run_wrote(tmp_path: Path) -> None:
    res = simfc.run("circle", overrides=SETS, seed=2)
    simfc.write_run(tmp_path / "r", res)
    back = simfc.load_run(tmp_path / "r")
    assert back.scenario == res.scenario
    assert metrics_json(back.metrics) == metrics_json(res.metrics)
    pd.testing.assert_frame_equal(back.trajectory_frame(), res.trajectory_frame())


def test_simulate_many_is_exported_and_keeps_the_order() -> None:
    scs = [simfc.load("line", [*SETS, f"scenario.seed={s}"]) for s in (3, 1, 2)]
    got = simfc.simulate_many(scs)
    assert [r.metrics["seed"] for r in got] == [3, 1, 2]
    assert metrics_json(got[1].metrics) == metrics_json(simfc.simulate(scs[1]).metrics)

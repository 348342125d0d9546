"""Whole runs: the paper's flocking claims, metrics that agree with the trajectory, determinism."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from simfc import cli
from simfc import metrics as m
from simfc import scenario as sc
from simfc.results import metrics_json, write_run
from simfc.simulation import RunResult, simulate

CALM = ["wind.mean_mps=0", "wind.gust_sigma_mps=0"]
WARMUP_S = 10.0


def positions(result: RunResult) -> tuple[np.ndarray, list[str], np.ndarray]:
    """The recorded trajectory as ``times (K,)``, ``ids``, ``positions (K, n, 3)``."""
    tr = result.trajectory
    n = result.metrics["n_uavs"]
    t = np.asarray(tr["t"], dtype=float).reshape(-1, n)
    ids = [str(x) for x in tr["id"][:n]]
    xyz = np.column_stack([tr["x"], tr["y"], tr["z"]]).reshape(-1, n, 3)
    assert np.all(t == t[:, :1])  # one row per UAV per sample, the same time in a sample
    return t[:, 0], ids, xyz


def pair_distances(result: RunResult) -> tuple[np.ndarray, np.ndarray]:
    """Follower-leader distances recomputed from the trajectory: ``times (K,)``, ``(K, p)``."""
    t, ids, xyz = positions(result)
    where = {u: k for k, u in enumerate(ids)}
    f = [where[p["follower"]] for p in result.metrics["pairs"]]
    lead = [where[p["leader"]] for p in result.metrics["pairs"]]
    return t, np.linalg.norm(xyz[:, f] - xyz[:, lead], axis=2)


@pytest.fixture(scope="module")
def calm_runs() -> dict[str, RunResult]:
    return {name: simulate(sc.load(name, CALM)) for name in ("line", "circle")}


@pytest.fixture(scope="module")
def windy_line() -> RunResult:
    return simulate(sc.load("line"))


@pytest.mark.slow  # whole line and circle flights with the full default stack
@pytest.mark.parametrize("name", ["line", "circle"])
def test_calm_runs_keep_every_pair_within_r1_r2(calm_runs, name: str) -> None:
    r = calm_runs[name]
    met = r.metrics
    r1, r2 = r.scenario.flocking.r1_m, r.scenario.flocking.r2_m
    assert met["max_outside_fraction"] == 0.0
    assert all(p["outside_fraction"] == 0.0 for p in met["pairs"])
    # recomputed from the trajectory, independently of the recorder
    t, d = pair_distances(r)
    after = t >= WARMUP_S
    assert after.sum() >= 90
    assert np.all(d[after] >= r1) and np.all(d[after] <= r2)
    # no two UAVs closer than r1, ever
    assert met["collisions"] == 0 and met["collision_pairs"] == []
    assert met["min_separation"] >= r1
    _, _, xyz = positions(r)
    closest = min(
        float(np.min(np.linalg.norm(x[:, None] - x[None, :], axis=2) + np.eye(len(x)) * 1e9))
        for x in xyz
    )
    assert closest >= r1
    assert met["min_separation"] <= closest + 1e-9  # the recorder sees every step, not just samples


@pytest.mark.slow  # whole line and circle flights with the full default stack
def test_calm_line_root_flies_its_path(calm_runs) -> None:
    r = calm_runs["line"]
    t, ids, xyz = positions(r)
    root = ids.index("L11")
    np.testing.assert_allclose(xyz[:, root, 0], 10.0 * t, atol=1e-6)
    np.testing.assert_allclose(xyz[:, root, 1], 0.0, atol=1e-9)
    assert math.isclose(r.metrics["D_L"], 1000.0, rel_tol=1e-6)
    # each layer at its altitude
    z = {"L": 100.0, "F": 90.0}
    for k, uid in enumerate(ids):
        np.testing.assert_allclose(xyz[:, k, 2], z[uid[0]], atol=1e-6)


@pytest.mark.slow  # whole line and circle flights with the full default stack
def test_calm_circle_root_flies_round_and_closes(calm_runs) -> None:
    r = calm_runs["circle"]
    _, ids, xyz = positions(r)
    root = ids.index("L11")
    R = 3000.0 / (2 * math.pi)
    np.testing.assert_allclose(np.hypot(xyz[:, root, 0], xyz[:, root, 1] - R), R, rtol=1e-3)
    np.testing.assert_allclose(xyz[-1, root, :2], [0.0, 0.0], atol=0.5)
    assert math.isclose(r.metrics["D_L"], 3000.0, rel_tol=2e-3)
    assert r.metrics["order"]["min"] > 0.95


def test_windy_line_reports_the_eecr_claim_honestly(windy_line) -> None:
    """The paper's EECR < 3 % claim, on the default (realistic sensing) line run.

    With realistic sensing followers fly a leader state up to T22 = 5 s old, predicted by eq.
    (9), and gusts make them drift: a few pairs land near or above 3 %. Whatever the numbers,
    the run must say whether the claim holds, and the report line must agree.
    """
    from simfc.report import claim_lines

    pairs = windy_line.metrics["pairs"]
    assert len(pairs) == 8
    eecr = [p["EECR"] for p in pairs]
    assert all(0.0 < e < 0.06 for e in eecr), eecr  # the same order as the paper's 0.6-2.2 %
    holds = all(e < 0.03 for e in eecr)
    assert windy_line.metrics["claims"]["EECR_below_3pct"] is holds
    line = next(x for x in claim_lines(windy_line.metrics) if x.startswith("EECR"))
    assert ("does not hold" in line) is (not holds)
    assert f"{100 * max(eecr):.2f} %" in line
    assert windy_line.metrics["collisions"] == 0


def test_windy_line_with_ideal_knowledge_every_pair_eecr_below_3_percent() -> None:
    met = simulate(sc.load("line", ["sensing.mode=ideal"])).metrics
    eecr = [p["EECR"] for p in met["pairs"]]
    assert len(eecr) == 8
    assert all(0.0 < e < 0.03 for e in eecr), eecr  # the paper's claim (Sec. V-A)
    assert met["claims"]["EECR_below_3pct"] is True
    assert met["collisions"] == 0


def test_metrics_agree_with_the_recorded_trajectory(windy_line) -> None:
    met = windy_line.metrics
    assert met["metric_interval"] == 1.0
    t, d = pair_distances(windy_line)  # recorded every second: the metric interval
    np.testing.assert_allclose(np.diff(t), 1.0)
    ad = np.abs(np.diff(d, axis=0))
    flight = ad.shape[0] * 1.0
    assert met["duration"] == flight == 100.0
    for k, p in enumerate(met["pairs"]):
        assert math.isclose(p["TAD"], ad[:, k].sum(), rel_tol=1e-9)  # eq (15), |AD|
        assert math.isclose(p["MAD"], ad[:, k].max(), rel_tol=1e-9)  # eq (17)
        assert math.isclose(p["AAD"], ad[:, k].sum() / flight, rel_tol=1e-9)  # eq (16)
        assert math.isclose(p["EECR"], p["TAD"] / met["D_L"], rel_tol=1e-12)  # eq (20)
        assert p["min_distance"] <= d[:, k].min() + 1e-9
        assert p["max_distance"] >= d[:, k].max() - 1e-9
    ntad = sum(p["TAD"] for p in met["pairs"])
    assert math.isclose(met["NTAD"], ntad, rel_tol=1e-12)  # eq (18)
    assert math.isclose(met["NAAD"], ntad / flight, rel_tol=1e-12)  # eq (19)
    # D_L, the root's flown distance, is at least the polyline through its samples
    _, ids, xyz = positions(windy_line)
    root = xyz[:, ids.index("L11"), :]
    poly = float(np.linalg.norm(np.diff(root, axis=0), axis=1).sum())
    assert poly <= met["D_L"] <= poly * 1.01


def test_metrics_json_has_the_documented_fields(windy_line) -> None:
    met = windy_line.metrics
    for key in ("pairs", "NTAD", "NAAD", "D_L", "duration", "min_separation", "collisions"):
        assert key in met
    assert met["n_uavs"] == 9 and met["steps"] == 1000 and met["seed"] == 1
    assert [(p["follower"], p["leader"]) for p in met["pairs"]] == [
        ("L12", "L11"),
        ("L13", "L11"),
        ("F11", "L11"),
        ("F12", "L11"),
        ("F21", "L12"),
        ("F22", "L12"),
        ("F31", "L13"),
        ("F32", "L13"),
    ]
    for p in met["pairs"]:
        assert {"follower", "leader", "TAD", "AAD", "MAD", "EECR"} <= set(p)
    json.loads(metrics_json(met))  # serialisable as strict JSON (no NaN)


def test_threat_avoidance_separates_siblings_that_start_too_close(tiny_raw) -> None:
    def run(k2: float) -> tuple[RunResult, np.ndarray]:
        raw: dict[str, Any] = dict(tiny_raw)
        raw["swarm"] = {
            "uav": [
                {"id": "A", "layer": 1},
                {"id": "B", "layer": 2, "follows": "A", "position_m": [0.0, 20.0]},
                {"id": "C", "layer": 2, "follows": "A", "position_m": [1.0, 20.0]},
            ]
        }
        raw["flocking"] = {**raw["flocking"], "k2": k2, "threat_scope": "siblings"}
        # ideal knowledge: this is about eq (5) in the closed loop, not about ranging at 1 m
        # with a GNSS whose error is larger than the separation
        raw["sensing"] = {"mode": "ideal"}
        r = simulate(sc.validate(raw))
        _, ids, xyz = positions(r)
        return r, np.linalg.norm(xyz[:, ids.index("B")] - xyz[:, ids.index("C")], axis=1)

    r, d = run(0.5)
    assert d[0] == pytest.approx(1.0)
    assert d[-1] >= r.scenario.flocking.r1_m  # pushed apart by eq (5)
    assert r.metrics["collision_pairs"] == [["B", "C"]]
    assert r.metrics["min_separation"] == pytest.approx(1.0)
    # with (almost) no threat gain they stay where they started
    _, d_off = run(1e-9)
    assert d_off[-1] == pytest.approx(1.0, abs=1e-3)


def test_outside_fraction_counts_the_time_outside_r1_r2_after_warmup(make_scenario) -> None:
    # r2 = 30 m: B starts 45 m from the root (an explicit position: generated formations
    # start inside the annulus), so it spends a while beyond r2 before the controller pulls
    # it in
    r = simulate(
        make_scenario(
            "swarm.shape=null",
            "swarm.uav=[{id='A',layer=1},{id='B',layer=1,follows='A',position_m=[0,45]},"
            "{id='C',layer=2,follows='A'},{id='D',layer=2,follows='B'}]",
            "flocking.r2_m=30",
            "metrics.record_interval_s=0.1",
            "metrics.warmup_s=2",
            "sensing.mode=ideal",
        )
    )
    t, d = pair_distances(r)  # every control period
    after = t >= 2.0 - 1e-9
    outside = ((d < 2.0) | (d > 30.0))[after].mean(axis=0)
    got = [p["outside_fraction"] for p in r.metrics["pairs"]]
    np.testing.assert_allclose(got, outside, rtol=1e-12)
    assert max(got) > 0.1 and min(got) == 0.0
    assert r.metrics["max_outside_fraction"] == max(got)
    assert r.metrics["claims"]["within_r1_r2_after_warmup"] is False
    # by the end every pair is back within [r1, r2]
    assert np.all(d[-1] <= 30.0)


def test_a_run_within_its_warm_up_does_not_claim_the_annulus(make_scenario) -> None:  # type: ignore[no-untyped-def]
    """No sample after ``metrics.warmup_s``: the annulus claim is not measured (None, and the
    printed line says so), not "holds" on zero samples; one period past it, it is measured."""
    from simfc.report import claim_lines

    short = simulate(make_scenario("scenario.duration_s=2", "metrics.warmup_s=5"))
    assert short.metrics["claims"]["within_r1_r2_after_warmup"] is None
    line = next(x for x in claim_lines(short.metrics) if "after warm-up" in x)
    assert "not measured" in line and "holds" not in line
    longer = simulate(make_scenario("scenario.duration_s=2", "metrics.warmup_s=1"))
    assert longer.metrics["claims"]["within_r1_r2_after_warmup"] is True


def test_the_tiny_scenario_runs_and_keeps_its_formation(tiny) -> None:
    r = simulate(tiny)
    assert r.metrics["n_uavs"] == 6 and r.metrics["steps"] == 100
    assert r.metrics["max_outside_fraction"] == 0.0 and r.metrics["collisions"] == 0
    assert len(r.trajectory["t"]) == 6 * 11


# ----------------------------------------------------------------- determinism


def test_same_seed_same_metrics_in_process(make_scenario) -> None:
    s = make_scenario("wind.mean_mps=2", "wind.gust_sigma_mps=0.5")
    a, b = simulate(s), simulate(s)
    assert metrics_json(a.metrics) == metrics_json(b.metrics)
    for col in ("x", "y", "vx"):
        np.testing.assert_array_equal(a.trajectory[col], b.trajectory[col])
    c = simulate(make_scenario("wind.mean_mps=2", "wind.gust_sigma_mps=0.5", "scenario.seed=8"))
    assert c.metrics["NTAD"] != a.metrics["NTAD"]
    assert metrics_json(c.metrics) != metrics_json(a.metrics)


def test_runs_in_threads_of_one_process_give_their_serial_numbers() -> None:
    """Two runs stepped at once in two threads (a Dask worker with several threads) give the
    numbers each gives alone: no state of one run leaks into the other's."""
    from concurrent.futures import ThreadPoolExecutor

    cases = [
        sc.load("line", ["scenario.duration_s=20", "scenario.seed=3"]),
        sc.load("circle", ["scenario.duration_s=20", "swarm.size=30", "scenario.seed=4"]),
    ]
    alone = [simulate(c) for c in cases]
    with ThreadPoolExecutor(max_workers=2) as pool:
        together = list(pool.map(simulate, cases * 2))
    for k, res in enumerate(together):
        ref = alone[k % 2]
        assert metrics_json(res.metrics) == metrics_json(ref.metrics)
        np.testing.assert_array_equal(res.trajectory["x"], ref.trajectory["x"])
    assert metrics_json(alone[0].metrics) != metrics_json(alone[1].metrics)


@pytest.mark.slow  # five runs, three of them in fresh interpreters
def test_same_seed_byte_identical_metrics_across_processes(tmp_path: Path, simfc_cli: Any) -> None:
    # the line scenario with every default (wind, sensing, network), cut to 30 s to stay fast
    short = ["--set", "scenario.duration_s=30"]
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        p = simfc_cli("run", "line", "--out", str(out), "--quiet", *short)
        assert p.returncode == 0, p.stderr
    first = (outs[0] / "metrics.json").read_bytes()
    assert first == (outs[1] / "metrics.json").read_bytes()
    # ... and in this process, through the CLI and through the library
    assert cli.main(["run", "line", "--out", str(tmp_path / "c"), "--quiet", *short]) == 0
    assert (tmp_path / "c" / "metrics.json").read_bytes() == first
    write_run(tmp_path / "d", simulate(sc.load("line", ["scenario.duration_s=30"])))
    assert (tmp_path / "d" / "metrics.json").read_bytes() == first
    # a different seed gives different numbers
    p = simfc_cli(
        "run", "line", "--out", str(tmp_path / "e"), "--quiet", *short, "--set", "scenario.seed=2"
    )
    assert p.returncode == 0, p.stderr
    other = json.loads((tmp_path / "e" / "metrics.json").read_text())
    base = json.loads(first)
    assert other["seed"] == 2
    assert other["NTAD"] != base["NTAD"]
    assert [p["TAD"] for p in other["pairs"]] != [p["TAD"] for p in base["pairs"]]


def test_order_parameter_is_recomputable(windy_line) -> None:
    _, _, xyz = positions(windy_line)
    vel = np.column_stack(
        [windy_line.trajectory["vx"], windy_line.trajectory["vy"], windy_line.trajectory["vz"]]
    ).reshape(xyz.shape)
    # sampled at the same instants as the metrics (every second)
    order = [m.order_parameter(v) for v in vel]
    assert windy_line.metrics["order"]["min"] == pytest.approx(min(order), rel=1e-12)
    assert windy_line.metrics["order"]["mean"] == pytest.approx(np.mean(order), rel=1e-12)
    assert 0.9 < windy_line.metrics["order"]["mean"] < 1.0


# B1 starts 95 m from its leader B, on the far side of the root's cluster: on its way back it
# flies through A1..A3 (another cluster of its layer), whom the paper's sibling-only threat
# set never sees
CROSSING = [
    "swarm.uav=[{id='A',layer=1},{id='B',layer=1,follows='A',position_m=[0,45]},"
    "{id='A1',layer=2,follows='A',position_m=[-8,-20]},"
    "{id='A2',layer=2,follows='A',position_m=[0,-20]},"
    "{id='A3',layer=2,follows='A',position_m=[8,-20]},"
    "{id='B1',layer=2,follows='B',position_m=[0,-50]},"
    "{id='B2',layer=2,follows='B',position_m=[10,55]}]",
    "trajectory.kind=waypoints",
    "trajectory.waypoints_m=[[0,0],[150,0],[150,150]]",
    "pingall.enabled=false",
    "scenario.duration_s=40",
]


@pytest.mark.parametrize("seed", [1, 2])
def test_crossing_clusters_keep_apart_with_the_layer_scheme(seed: int) -> None:
    """Two clusters' paths cross (realistic sensing): no UAV comes closer than r1 with the
    default separation; with the paper's sibling-only scheme the same flight collides, so
    the test can tell the two apart."""
    from conftest import PAPER_SCHEME

    layer = simulate(sc.load("line", [*CROSSING, f"scenario.seed={seed}"]))
    r1 = sc.load("line").flocking.r1_m
    assert layer.metrics["collisions"] == 0
    assert layer.metrics["min_separation"] >= r1
    paper = simulate(sc.load("line", [*CROSSING, *PAPER_SCHEME, f"scenario.seed={seed}"]))
    assert paper.metrics["collisions"] > 0

"""The layers and sensitivity studies' summaries, on synthetic metrics."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import pytest

from simfc.experiments import layers, paper, sensitivity
from simfc.experiments import reproduce as reproduce_module
from simfc.experiments.sensitivity import Point


def _points(nlp: list[float], ci: float = 1.0) -> list[Point]:
    return [
        Point("c", "channel", a, b, v, ci, 100.0, 200.0, 3)
        for (a, b), v in zip(paper.TABLE3_PERIODS, nlp, strict=True)
    ]


def test_u_shape_needs_an_inner_minimum_and_higher_ends() -> None:
    # the paper's own line column: 21, 15, 12, 4, 6, 25 -> a U, lowest at (3, 5)
    assert sensitivity.u_shape(_points([21, 15, 12, 4, 6, 25])) == (
        True,
        "lowest 4.0 at (3 s, 5 s)",
    )
    # constant: no pattern at all
    is_u, where = sensitivity.u_shape(_points([0, 0, 0, 0, 0, 0]))
    assert not is_u and where == "NLP 0 everywhere"
    # lowest at an end: monotone, not a U
    assert not sensitivity.u_shape(_points([1, 2, 3, 4, 5, 6]))[0]
    # inner minimum but an end within the confidence intervals of it: not shown
    assert not sensitivity.u_shape(_points([5, 9, 9, 4, 9, 9], ci=1.0))[0]
    assert sensitivity.u_shape(_points([7, 9, 9, 4, 9, 9], ci=1.0))[0]


def test_most_varying_condition() -> None:
    pts = [Point("paper", "channel", a, b, 0.0, 0.0, 1.0, 1.0, 3) for a, b in paper.TABLE3_PERIODS]
    lossy = [
        Point("tx -36 dB", "channel", a, b, v, 1.0, 1.0, 1.0, 3)
        for (a, b), v in zip(paper.TABLE3_PERIODS, [30, 10, 9, 8, 9, 40], strict=True)
    ]
    mild = [
        Point("ping 10x rate", "channel", a, b, 1.0, 1.0, 1.0, 1.0, 3)
        for a, b in paper.TABLE3_PERIODS
    ]
    assert sensitivity.most_varying(pts + lossy + mild) == "tx -36 dB"


def test_sensitivity_runs_cover_every_condition_and_period() -> None:
    runs = sensitivity.runs([1, 2])
    assert len(runs) == len(sensitivity.CONDITIONS) * 6 * 2
    r = next(x for x in runs if x.labels["condition"] == "tx -32 dB")
    assert (
        r.scenario.sensing.rss.A_2g4_dbm == -52.0
        and r.scenario.sensing.rss.A_5g_dbm == pytest.approx(-58.4)
    )
    big = next(x for x in runs if x.labels["condition"] == "30 UAVs")
    assert big.scenario.swarm.shape == [3, 9]


def _metrics(tads: dict[tuple[str, str], float], ntad: float) -> dict[str, object]:
    return {
        "pairs": [
            {"follower": f, "leader": lead, "TAD": t, "MAD": t / 10}
            for (f, lead), t in tads.items()
        ],
        "NTAD": ntad,
    }


def test_layers_summary_splits_root_led_pairs_from_the_others() -> None:
    runs = [
        r
        for r in layers.runs([1, 2])
        if r.labels["target"] == "line (T2)" and r.labels["profile"] == "default"
    ]
    assert len(runs) == 2
    results = {
        runs[0].key: _metrics(
            {("F11", "L11"): 30.0, ("L12", "L11"): 10.0, ("F21", "L12"): 5.0}, 45.0
        ),
        runs[1].key: _metrics(
            {("F11", "L11"): 20.0, ("L12", "L11"): 20.0, ("F21", "L12"): 15.0}, 55.0
        ),
    }
    (row,) = layers.summarise(results, runs)
    assert row.root_tad_m == pytest.approx(20.0)  # (30 + 10 + 20 + 20) / 4
    assert row.other_tad_m == pytest.approx(10.0)  # (5 + 15) / 2
    assert row.ratio == pytest.approx(2.0)
    assert row.ntad_m == pytest.approx(50.0)
    # the paper's line: (20.69 + 22.03 + 21.05 + 17.42) / 4 over (8.98 + 10.06 + 5.97 + 8.10) / 4
    assert row.paper_ratio == pytest.approx(20.2975 / 8.2775, rel=1e-4)
    assert row.paper_ntad_m == 114.31
    assert math.isclose(row.ntad_ci95_m, paper.ci_halfwidth(math.sqrt(50.0), 2))


def test_sensitivity_overrides_come_before_the_condition_and_the_backend() -> None:
    extra = ["scenario.duration_s=7", "pingall.interval_s=5", "network.backend=ideal"]
    runs = sensitivity.runs([1, 2], backend="channel", extra=extra)
    assert {r.scenario.scenario.duration_s for r in runs} == {7.0}
    assert {r.scenario.network.backend for r in runs} == {"channel"}  # the labels' backend wins
    interval = {r.labels["condition"]: r.scenario.pingall.interval_s for r in runs}
    assert interval["paper"] == 5.0  # the override where the condition says nothing
    assert interval["ping 10x rate"] == 0.1  # the condition's own key wins
    assert {r.scenario.scenario.seed for r in runs} == {1, 2}


def _fake_nlp(labels: dict[str, Any]) -> float:
    """A synthetic NLP: only ``tx -36 dB`` varies over the periods (so it is the most varying)."""
    return float(labels["T22_s"]) if labels["condition"] == "tx -36 dB" else 0.0


@pytest.mark.parametrize(
    ("seeds", "ns3_seeds", "installed", "expected", "header"),
    [
        (3, 2, True, [1, 2], "3 seeds on channel; 2 on ns3 for paper, tx -36 dB"),
        (2, None, True, [1], "2 seeds on channel; 1 on ns3 for paper, tx -36 dB"),  # default 1
        (2, 0, True, [], "2 seeds on channel; no ns-3 points (--ns3-seeds 0)"),
        (2, 2, False, [], "2 seeds on channel; no ns-3 points (ns-3 is not installed)"),
    ],
)
def test_sensitivity_study_runs_its_ns3_points_over_the_first_ns3_seeds(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    seeds: int,
    ns3_seeds: int | None,
    installed: bool,
    expected: list[int],
    header: str,
) -> None:
    """The study's plumbing, with the runs faked: which runs it asks for, on which backend,
    with which overrides, and what it reports having run."""
    calls: list[tuple[list[paper.Run], int | None]] = []

    def fake_run_keyed(
        runs: list[paper.Run], out: Path, workers: int | None = None, *_: Any
    ) -> tuple[dict[str, dict[str, Any]], list[str], list[paper.Run]]:
        calls.append((list(runs), workers))
        out.mkdir(parents=True, exist_ok=True)  # (as run_keyed makes its folder)
        metrics = {"pings_sent": 800, "NTAD": 200.0}
        return {r.key: {"NLP": _fake_nlp(r.labels), **metrics} for r in runs}, [], list(runs)

    monkeypatch.setattr(reproduce_module, "run_keyed", fake_run_keyed)
    monkeypatch.setattr(reproduce_module, "ns3_installed", lambda: installed)
    out = tmp_path / "s"
    rep = reproduce_module.reproduce(
        "sensitivity",
        seeds=seeds,
        out=out,
        workers=2,  # the channel runs' pool; the ns-3 points run in one process all the same
        progress=False,
        echo=False,
        overrides=["scenario.duration_s=4", "wind.mean_mps=3"],
        ns3_seeds=ns3_seeds,
    )
    channel = calls[0][0]
    assert len(channel) == len(sensitivity.CONDITIONS) * 6 * seeds
    assert {r.scenario.network.backend for r in channel} == {"channel"}
    assert {r.labels["seed"] for r in channel} == set(range(1, seeds + 1))
    ns3 = [r for runs, _ in calls[1:] for r in runs]
    assert sorted({r.labels["seed"] for r in ns3}) == expected
    if expected:
        assert len(calls) == 2 and calls[1][1] == 1  # one process: ns-3 has global state
        assert {r.labels["condition"] for r in ns3} == {"paper", "tx -36 dB"}
        assert {r.scenario.network.backend for r in ns3} == {"ns3"}
        assert len(ns3) == 2 * 6 * len(expected)
    for r in channel + ns3:  # --set reaches every run, before the condition's own keys
        assert r.scenario.scenario.duration_s == 4.0
        windy = r.labels["condition"] == "wind 8 m/s, gusts 2 m/s"
        assert r.scenario.wind.mean_mps == (8.0 if windy else 3.0)
    rows = list(csv.DictReader((out / "sensitivity.csv").read_text().splitlines()))
    assert {r["backend"] for r in rows} == ({"channel", "ns3"} if expected else {"channel"})
    assert f"({header})" in (out / "REPORT.md").read_text()
    assert rep.runs == len(channel) + len(ns3)

"""``simfc reproduce``: every row of the paper's tables, mean and 95 % CI over seeds, claims."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from simfc.experiments import paper
from simfc.experiments.reproduce import reproduce

SHORT = ["scenario.duration_s=15", "pingall.start_s=2"]


@pytest.fixture(scope="module")
def rep(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("rep")
    return reproduce(
        "all", seeds=2, out=out, backend="ideal", progress=False, echo=False, overrides=SHORT
    ), out


def test_every_row_of_the_papers_tables_with_mean_and_std(rep) -> None:  # type: ignore[no-untyped-def]
    r, _ = rep
    t2, t3, t4 = r.tables["table2"], r.tables["table3"], r.tables["table4"]
    t6, t6_totals = r.tables["table6"], r.tables["table6_totals"]
    assert len(t2.rows) == len(paper.paper_table("table2_metrics_by_trajectory")) == 16
    assert len(t3.rows) == len(paper.paper_table("table3_broadcast_periods")) == 12
    assert len(t4.rows) == 12  # 6 sizes x (simfc, apf-lf)
    assert [(x["follower"], x["leader"]) for x in t6.rows] == [
        ("F11", "L11"),
        ("L12", "L11"),
        ("F21", "L12"),
    ]
    assert t6_totals.rows[0]["NTAD_m_paper"] == 253.24
    for t in (t2, t3, t4, t6, t6_totals):
        for row in t.rows:
            for c in t.columns:
                assert row[f"{c}_n"] == 2
                assert math.isfinite(row[f"{c}_mean"]) and row[f"{c}_std"] >= 0.0
                # two seeds: the 95 % half-width is t_{0.975, 1} s / sqrt(2) = 12.706 s / 1.414
                assert row[f"{c}_ci95"] == pytest.approx(12.7062047 * row[f"{c}_std"] / 2**0.5)
    # Table 6's NTAD is the sum of its three pairs' TAD, seed by seed, so in the mean too
    assert t6_totals.rows[0]["NTAD_m_mean"] == pytest.approx(sum(x["TAD_m_mean"] for x in t6.rows))
    # the paper's values sit beside ours
    f11 = next(x for x in t2.rows if x["follower"] == "F11" and x["trajectory"] == "line")
    assert f11["TAD_m_paper"] == 20.69 and f11["EECR_percent_paper"] == 2.0
    ref = next(x for x in t4.rows if x["method"] == "apf-lf" and x["number_of_uavs"] == 30)
    assert ref["ACM_pkts_per_s_paper"] == 41.0
    # the apf-lf pattern: every UAV broadcasts once per T1 (1 s): ACM = N exactly
    assert ref["ACM_pkts_per_s_mean"] == pytest.approx(30.0, rel=0.05)
    # beside Table 4, ACM by kind: the kinds sum to ACM, row by row
    kinds = r.tables["table4_messages"]
    assert [(x["number_of_uavs"], x["method"]) for x in kinds.rows] == [
        (x["number_of_uavs"], x["method"]) for x in t4.rows
    ]
    for k, a in zip(kinds.rows, t4.rows, strict=True):
        total = sum(k[f"{c}_per_s_mean"] for c in paper.MESSAGE_KINDS)
        assert total == pytest.approx(a["ACM_pkts_per_s_mean"], rel=1e-9)
        assert k["beacon_per_s_paper"] is None and math.isnan(k["beacon_per_s_ratio"])
        if k["method"] == "apf-lf":  # [24]'s pattern: state broadcasts only
            assert k["beacon_per_s_mean"] == 0.0 and k["location_per_s_mean"] == 0.0


def test_report_files_and_claims(rep) -> None:  # type: ignore[no-untyped-def]
    r, out = rep
    names = ("table2", "table2_totals", "table3", "table4", "table4_messages", "table6")
    for name in (*names, "table6_totals"):
        rows = list(csv.DictReader((out / f"{name}.csv").read_text().splitlines()))
        assert len(rows) == len(r.tables[name].rows)
        assert pq.read_table(out / f"{name}.parquet").num_rows == len(rows)
    text = (out / "REPORT.md").read_text()
    assert "Table 3" in text and "| 3 | 5 | line |" in text and "## Table 6" in text
    assert "TAD_m ours/paper" in text and "95 % confidence interval" in text
    # a column the paper has no value for is ours alone, never a column of dashes
    assert "| beacon_per_s ours |" in text and "beacon_per_s paper" not in text
    texts = {c.text for c in r.claims}
    assert {
        "EECR < 3 % for every pair",
        "AAD < 0.025 m/s for every pair",
        "NTAD rises with T22 (line)",
        "NLP lowest near (3 s, 5 s) (round)",
        "ACM grows with N (simfc)",
        "NTAD grows with N (apf-lf)",
        "AAD at most 0.21 m/s for every pair",
    } <= texts
    for c in r.claims:
        assert f"**{c.text}** ({c.table}): {c.verdict};" in text
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert pngs == [
        "line_distances.png",
        "line_snapshots.png",
        "round_distances.png",
        "round_snapshots.png",
    ]


def test_rerun_resumes_from_the_ledger(rep) -> None:  # type: ignore[no-untyped-def]
    r, out = rep
    again = reproduce(
        "table3", seeds=2, out=out, backend="ideal", progress=False, echo=False, overrides=SHORT
    )
    assert [x["NTAD_m_mean"] for x in again.tables["table3"].rows] == [
        x["NTAD_m_mean"] for x in r.tables["table3"].rows
    ]


def test_bad_reproduce_input_is_one_line(tmp_path: Path, simfc_cli: Any) -> None:
    for args in (
        ["table9"],
        ["--seeds", "0"],
        ["table4", "--controllers", "simfc,nope"],
        ["table4", "--controllers", ","],
        ["--backend", "carrier-pigeon"],
    ):
        p = simfc_cli("reproduce", *args, "--out", str(tmp_path / "o"))
        assert p.returncode == 2, (args, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
        assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("args", "start"),
    [
        (["table2", "--ns3-seeds", "1"], "--ns3-seeds: only the sensitivity study"),
        (["layers", "--ns3-seeds", "0"], "--ns3-seeds: only the sensitivity study"),
        (["sensitivity", "--seeds", "2", "--ns3-seeds", "3"], "--ns3-seeds: must be between 0"),
        (["sensitivity", "--ns3-seeds", "-1"], "--ns3-seeds: must be between 0"),
        (["sensitivity", "--ns3-seeds", "one"], "--ns3-seeds: invalid int"),
        # the study picks its own backends
        (["sensitivity", "--backend", "ns3"], "--backend: the sensitivity study runs"),
        (["sensitivity", "--backend", "channel"], "--backend: the sensitivity study runs"),
        # a bad override is refused before the study writes its folder
        (["sensitivity", "--set", "scenario.duration_s=-5"], "scenario.duration_s"),
        (["layers", "--set", "scenario.nope=1"], "scenario.nope"),
        (["resilience", "--set", "timing.T0_s=0"], "timing.T0_s"),
    ],
)
def test_bad_study_input_is_one_line(
    tmp_path: Path, simfc_cli: Any, args: list[str], start: str
) -> None:
    out = tmp_path / "o"
    p = simfc_cli("reproduce", *args, "--out", str(out), "--quiet")
    assert p.returncode == 2, (args, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert start in lines[0], lines[0]  # the field, then the reason
    assert not out.exists()


@pytest.mark.parametrize("which", ["table2", "resilience"])
def test_an_unreachable_scheduler_leaves_no_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, which: str
) -> None:
    """``--dask`` to a scheduler nobody listens on: one InputError, and neither the folder nor
    its ledger is left behind (the connection is made before anything is written)."""
    pytest.importorskip("distributed")
    import functools

    from simfc.errors import InputError
    from simfc.experiments import executors

    quick = functools.partial(executors.DaskExecutor, timeout_s=0.5)
    monkeypatch.setattr(executors, "DaskExecutor", quick)
    out = tmp_path / "o"
    with pytest.raises(InputError, match="cannot reach the scheduler"):
        reproduce(which, seeds=1, out=out, dask_address="tcp://127.0.0.1:1", progress=False)
    assert not out.exists()


def test_set_reaches_every_run_and_failures_exit_1(tmp_path: Path, simfc_cli: Any) -> None:
    """``--set`` applies to every run; runs that fail leave empty cells and exit status 1."""
    common = ("reproduce", "table2", "--seeds", "1", "--backend", "ideal", "--quiet")
    ok = simfc_cli(*common, "--set", "scenario.duration_s=5", "--out", str(tmp_path / "a"))
    assert ok.returncode == 0, ok.stderr
    rows = list(csv.DictReader((tmp_path / "a" / "table2_totals.csv").read_text().splitlines()))
    assert all(
        float(r["NAAD_m_per_s_mean"]) * 5.0 == pytest.approx(float(r["NTAD_m_mean"])) for r in rows
    )  # NAAD = NTAD / 5 s: the runs were 5 s long
    bad = simfc_cli(
        *common,
        "--set",
        'trajectory.kind="track"',
        "--set",
        'trajectory.file="missing.csv"',
        "--out",
        str(tmp_path / "b"),
    )
    assert bad.returncode in (1, 2), bad.stderr
    assert "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_the_report_names_the_separation_scheme(rep) -> None:  # type: ignore[no-untyped-def]
    from simfc.experiments.reproduce import separation_line

    _, out = rep
    text = (out / "REPORT.md").read_text()
    assert "Separation: the layer scheme" in text and "threat radius 7.59 m" in text
    assert "chasing clear of threats" in text
    # exact fixes: no widening for the receivers' errors, same chase
    ideal = separation_line(["sensing.mode=ideal"])
    assert "threat radius 6 m" in ideal and "chasing clear" in ideal
    paper_line = separation_line(["flocking.threat_scope=siblings"])
    assert paper_line.startswith("Separation: the paper's scheme") and "2 m = r1" in paper_line
    # the leaders' statuses beyond Algorithm 2's, as the runs' protocol section has them
    assert "on a drift of 3 m from eq. (9), a change's status sent twice" in text
    assert "a change sent at once on T21 too" in text
    printed = separation_line(
        [
            "protocol.status_drift_m=0",
            "protocol.status_repeats=0",
            "protocol.changes_at_once=false",
        ]
    )
    assert "drift of" not in printed and "sent twice" not in printed
    assert "at once on T21 too" not in printed
    assert "a drift of 5 m" in separation_line(["protocol.status_drift_m=5"])
    assert "sent 3 times" in separation_line(["protocol.status_repeats=2"])
    assert "beacons slowed on a channel busier than 0.5" in text
    assert "beacons slowed" not in separation_line(["protocol.beacon_busy_target=0"])

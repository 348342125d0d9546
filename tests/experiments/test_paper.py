"""The report's statistics on synthetic tables: confidence intervals, ratios, flags, verdicts."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

from simfc.experiments import paper
from simfc.experiments.reproduce import Reproduction, report_markdown, table_markdown


def _row(table: paper.Table, paper_value: float, values: list[float], **labels: Any) -> None:
    row: dict[str, Any] = dict(labels)
    paper._cell(row, table.columns[0], paper_value, list(values))
    table.rows.append(row)


def test_confidence_interval_is_students_t_over_the_seeds() -> None:
    values = [3.0, 5.0, 4.0, 8.0]
    row: dict[str, Any] = {}
    paper._cell(row, "X", 2.0, list(values))
    s = float(np.std(values, ddof=1))
    # by hand: t_{0.975, 3} = 3.182446305...
    assert row["X_ci95"] == pytest.approx(3.1824463 * s / 2.0, rel=1e-6)
    lo, hi = stats.t.interval(0.95, 3, loc=np.mean(values), scale=s / 2.0)
    assert row["X_mean"] - row["X_ci95"] == pytest.approx(lo)
    assert row["X_mean"] + row["X_ci95"] == pytest.approx(hi)
    one: dict[str, Any] = {}
    paper._cell(one, "X", 2.0, [4.0])
    assert math.isnan(one["X_ci95"])  # one seed: no interval


@pytest.mark.parametrize(
    ("ours", "paper_value", "flagged"),
    [(3.0, 1.0, True), (1.0, 3.0, True), (1.9, 1.0, False), (1.0, 1.9, False), (2.0, 1.0, False)],
)
def test_ratio_and_flag(ours: float, paper_value: float, flagged: bool) -> None:
    row: dict[str, Any] = {}
    paper._cell(row, "X", paper_value, [ours, ours])
    assert row["X_ratio"] == pytest.approx(ours / paper_value)
    assert row["X_flag"] is flagged


def test_no_paper_value_gives_no_ratio() -> None:
    row: dict[str, Any] = {}
    paper._cell(row, "X", None, [1.0, 2.0])
    assert math.isnan(row["X_ratio"]) and row["X_flag"] is False


def _table3(nlp: dict[tuple[float, float], list[float]]) -> paper.Table:
    t = paper.Table("table3", ["NTAD_m", "NAAD_m_per_s", "NLP_packets"])
    for traj in paper.TRAJECTORIES:
        for (T21, T22), values in nlp.items():
            row: dict[str, Any] = {"T21_s": T21, "T22_s": T22, "trajectory": traj}
            paper._cell(row, "NTAD_m", 100.0, [100.0 + T22, 101.0 + T22])
            paper._cell(row, "NAAD_m_per_s", 0.1, [0.1, 0.1])
            paper._cell(row, "NLP_packets", 10.0, values)
            t.rows.append(row)
    return t


def test_constant_metric_cannot_be_tested_and_a_3x_gap_is_flagged(tmp_path: Path) -> None:
    t3 = _table3({p: [0.0, 0.0] for p in paper.TABLE3_PERIODS})
    found = {c.text: c for c in paper.claims(None, t3, None)}
    nlp = found["NLP lowest near (3 s, 5 s) (line)"]
    assert nlp.verdict == "cannot be tested" and not nlp.holds
    assert "every row" in nlp.evidence
    assert found["NTAD rises with T22 (line)"].verdict == "holds"  # NTAD does vary
    # a 3x gap: NTAD ours 3x the paper's in every row
    t = paper.Table("table2_totals", ["NTAD_m"])
    _row(t, 100.0, [290.0, 310.0], trajectory="line")
    _row(t, 100.0, [150.0, 160.0], trajectory="round")
    md = table_markdown(t, ["trajectory"])
    assert "| line | 100.00 | 300.00 ± " in md and "**3.00 (>2x)** |" in md
    assert "| 1.55 |" in md  # 155 / 100: within 2x, not flagged
    assert paper.magnitude_gaps(t) == [("NTAD_m", pytest.approx(1.55), pytest.approx(3.0), 1)]
    rep = Reproduction(
        tables={"table3": t3, "table2_totals": t},
        claims=list(found.values()),
        wall_s=1.0,
        runs=2,
        files=[],
    )
    text = report_markdown(rep, 2, ["simfc"], None, tmp_path)
    assert "**NLP lowest near (3 s, 5 s) (line)** (table3): cannot be tested;" in text
    assert "- table2_totals NTAD_m: 1 of 2 rows flagged; ratio 1.55 to 3.00" in text
    assert "- table3 NLP_packets: 12 of 12 rows flagged" in text  # 0 against 10: ratio 0


def test_varying_metric_is_tested() -> None:
    nlp = {p: [5.0, 5.0] for p in paper.TABLE3_PERIODS}
    nlp[(3.0, 5.0)] = [1.0, 2.0]
    found = {c.text: c for c in paper.claims(None, _table3(nlp), None)}
    assert found["NLP lowest near (3 s, 5 s) (round)"].verdict == "holds"
    nlp[(3.0, 5.0)] = [5.0, 5.0]
    nlp[(1.0, 1.0)] = [0.0, 1.0]
    found = {c.text: c for c in paper.claims(None, _table3(nlp), None)}
    assert found["NLP lowest near (3 s, 5 s) (round)"].verdict == "does not hold"


def test_a_trend_over_a_constant_metric_cannot_be_tested() -> None:
    t4 = paper.Table("table4", ["NTAD_m", "ACM_pkts_per_s"])
    for n in paper.TABLE4_SIZES:
        row: dict[str, Any] = {"number_of_uavs": n, "method": "simfc"}
        paper._cell(row, "NTAD_m", 100.0, [float(n), float(n) + 1.0])
        paper._cell(row, "ACM_pkts_per_s", 5.0, [4.0, 4.0])
        t4.rows.append(row)
    found = {c.text: c for c in paper.claims(None, None, t4)}
    assert found["NTAD grows with N (simfc)"].verdict == "holds"
    assert found["ACM grows with N (simfc)"].verdict == "cannot be tested"

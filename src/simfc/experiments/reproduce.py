"""``simfc reproduce``: regenerate the paper's Tables 2-4 and Figures 4/5, beside the paper's.

Runs go through the sweep engine (:func:`simfc.experiments.sweep.run_many`): a resumable ledger
in ``DIR/ledger.sqlite``, a local pool or a Dask cluster, compatible runs batched into one
vectorised state. Then every table is printed with the paper's value and ours (mean +- std over
the seeds), and ``DIR`` receives ``REPORT.md`` (tables, figures, the paper's claims as holds /
does not hold), each table as CSV and Parquet, and the figures as PNG.
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from simfc.errors import InputError
from simfc.experiments import paper
from simfc.experiments.ledger import LEDGER_NAME, Ledger
from simfc.experiments.sweep import RunItem, run_many, scenario_key

WHICH = ("table2", "table3", "table4", "figures", "all")
BATCH_SIZE = 64


@dataclass
class Reproduction:
    """What a reproduction produced."""

    tables: dict[str, paper.Table]
    claims: list[paper.Claim]
    wall_s: float
    runs: int
    files: list[Path]
    failed: list[str] = field(default_factory=list)  # the errors of runs that failed


def _fmt(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}f}"


DIGITS = {
    "AAD_m_per_s": 3,
    "NAAD_m_per_s": 3,
    "EECR_percent": 2,
    "NLP_packets": 1,
    "ACM_pkts_per_s": 2,
}


def table_markdown(t: paper.Table, labels: list[str]) -> str:
    """A reproduced table as Markdown: labels, then ``paper | ours (mean +- std)`` per column."""
    head = labels + [f"{c} paper | {c} ours" for c in t.columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * (len(labels) + 2 * len(t.columns))]
    for r in t.rows:
        cells = [str(r[k]) if not isinstance(r[k], float) else f"{r[k]:g}" for k in labels]
        for c in t.columns:
            d = DIGITS.get(c, 2)
            cells.append(
                f"{_fmt(r[c + '_paper'], d)} | {_fmt(r[c + '_mean'], d)} +- "
                f"{_fmt(r[c + '_std'], d)}"
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


LABELS = {
    "table2": ["follower", "leader", "trajectory"],
    "table2_totals": ["trajectory"],
    "table3": ["T21_s", "T22_s", "trajectory"],
    "table4": ["number_of_uavs", "method"],
}


def print_table(t: paper.Table) -> None:
    from rich.console import Console
    from rich.table import Table as RichTable

    rt = RichTable(title=f"{t.name}: paper | ours (mean +- std)")
    labels = LABELS[t.name]
    for k in labels:
        rt.add_column(k)
    for c in t.columns:
        rt.add_column(f"{c}\npaper", justify="right")
        rt.add_column(f"{c}\nours", justify="right")
    for r in t.rows:
        cells = [str(r[k]) if not isinstance(r[k], float) else f"{r[k]:g}" for k in labels]
        for c in t.columns:
            d = DIGITS.get(c, 2)
            cells += [
                _fmt(r[c + "_paper"], d),
                f"{_fmt(r[c + '_mean'], d)} ± {_fmt(r[c + '_std'], d)}",
            ]
        rt.add_row(*cells)
    Console().print(rt)


def _write_table(t: paper.Table, out: Path) -> list[Path]:
    rows = t.records()
    cols = list(rows[0]) if rows else []
    csv_path, pq_path = out / f"{t.name}.csv", out / f"{t.name}.parquet"
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows(rows)
    csv_path.write_text(buf.getvalue())
    pq.write_table(pa.Table.from_pylist(rows), pq_path)
    return [csv_path, pq_path]


def _figures(out: Path, seed: int, extra: list[str]) -> list[Path]:
    """Figs. 4 and 5: a run of each trajectory, its topology snapshots and distances."""
    from simfc import plots
    from simfc import scenario as sc
    from simfc.results import write_run
    from simfc.simulation import simulate

    files = []
    for traj, base in paper.TRAJECTORIES.items():
        run_dir = out / "runs" / traj
        result = simulate(sc.load(base, [f"scenario.seed={seed}", *extra]))
        write_run(run_dir, result)
        written = plots.plot_run(run_dir, out / "figures")
        for p in written:
            target = p.with_name(f"{traj}_{p.name}")
            p.replace(target)
            files.append(target)
    return files


def reproduce(
    which: str = "all",
    seeds: int = 10,
    out: str | Path = "reproduction",
    controllers: list[str] | None = None,
    backend: str | None = None,
    workers: int | None = None,
    dask_address: str | None = None,
    progress: bool = True,
    echo: bool = True,
    overrides: list[str] | None = None,
) -> Reproduction:
    """Run the experiments of ``which`` over ``seeds`` seeds and write the report into ``out``.

    ``overrides`` (``key=value``) apply to every run, e.g. a shorter ``scenario.duration_s``.

    Raises:
        InputError: for an unknown table, fewer than one seed, an unknown controller/backend.
    """
    from simfc import controllers as ctrl_registry
    from simfc import network

    if which not in WHICH:
        raise InputError("reproduce", f"unknown part {which!r} (valid: {', '.join(WHICH)})")
    if seeds < 1:
        raise InputError("--seeds", "must be at least 1")
    ctrls = controllers or ["simfc", "apf-lf"]
    for name in ctrls:
        ctrl_registry.spec(name)
    extra = list(overrides or [])
    if backend is not None:
        network.check(backend)
        extra.append(f"network.backend={backend}")
    seed_list = list(range(1, seeds + 1))
    t0 = time.perf_counter()
    runs: list[paper.Run] = []
    if which in ("table2", "all"):
        runs += [
            r
            for r in paper.table3_runs(seed_list, extra)
            if (r.labels["T21_s"], r.labels["T22_s"]) == (3.0, 5.0)
        ]
    if which in ("table3", "all"):
        runs += paper.table3_runs(seed_list, extra)
    if which in ("table4", "all"):
        runs += paper.table4_runs(seed_list, ctrls, extra)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keyed: dict[str, paper.Run] = {}
    for r in runs:
        keyed.setdefault(r.key, r)
    items = [
        RunItem(scenario_key(r.scenario), r.scenario, {}, {}, r.scenario.scenario.seed)
        for r in keyed.values()
    ]
    key_of = {r.key: it.key for r, it in zip(keyed.values(), items, strict=True)}
    if items:
        run_many(
            items,
            out,
            workers=workers,
            dask_address=dask_address,
            progress=progress,
            batch_size=BATCH_SIZE,
        )
    with Ledger(out / LEDGER_NAME) as ledger:
        ledger_rows = ledger.rows(list(key_of.values()))
        rows = {row.key: row.metrics_dict() for row in ledger_rows}
        failed = [row.error or "failed" for row in ledger_rows if row.status == "failed"]
    results: dict[str, dict[str, Any]] = {}
    for k, v in key_of.items():
        m = rows.get(v)
        if m is not None:
            results[k] = m
    runs = list(keyed.values())
    tables: dict[str, paper.Table] = {}
    if which in ("table2", "all"):
        tables["table2"], tables["table2_totals"] = paper.table2(results, runs)
    if which in ("table3", "all"):
        tables["table3"] = paper.table3(results, runs)
    if which in ("table4", "all"):
        tables["table4"] = paper.table4(results, runs, ctrls)
    found = paper.claims(tables.get("table2"), tables.get("table3"), tables.get("table4"))
    files: list[Path] = []
    for t in tables.values():
        files += _write_table(t, out)
    if which in ("figures", "all"):
        files += _figures(out, 1, extra)
    wall = time.perf_counter() - t0
    rep = Reproduction(
        tables=tables, claims=found, wall_s=wall, runs=len(items), files=files, failed=failed
    )
    report = out / "REPORT.md"
    report.write_text(report_markdown(rep, seeds, ctrls, backend, out))
    rep.files.append(report)
    if echo:
        for t in tables.values():
            print_table(t)
        for claim in found:
            verdict = "holds" if claim.holds else "does not hold"
            print(f"[{claim.table}] {claim.text}: {verdict} ({claim.evidence})")
        print(f"{len(items)} runs, {wall:.1f} s; report in {report}")
    return rep


def report_markdown(
    rep: Reproduction, seeds: int, ctrls: list[str], backend: str | None, out: Path
) -> str:
    """``REPORT.md``: every table beside the paper's, the figures, and the claims."""
    parts = [
        "# Reproduction of the SIMFC paper's experiments\n",
        f"{rep.runs} runs, {seeds} seeds each, network backend "
        f"`{backend or 'channel'}`; {rep.wall_s:.1f} s wall. Cells: the paper's value, then "
        "ours as mean +- standard deviation over the seeds. Metric definitions: "
        "`docs/model.md` (AAD and NAAD divide by the flight time, which the paper's own numbers "
        "do not).\n",
    ]
    titles = {
        "table2": "Table 2: metrics per follower-leader pair, (T21, T22) = (3 s, 5 s)",
        "table2_totals": "Table 2: network totals",
        "table3": "Table 3: leader broadcast periods",
        "table4": f"Table 4: methods by swarm size (round trajectory; {', '.join(ctrls)})",
    }
    for name, t in rep.tables.items():
        parts.append(f"## {titles[name]}\n\n{table_markdown(t, LABELS[name])}\n")
    if rep.claims:
        parts.append("## The paper's claims\n")
        parts += [
            f"- **{c.text}** ({c.table}): {'holds' if c.holds else 'does not hold'}; {c.evidence}."
            for c in rep.claims
        ]
        parts.append("")
    figs = sorted(p for p in rep.files if p.suffix == ".png")
    if figs:
        parts.append("## Figures\n")
        parts.append("Each figure is also written as SVG and PDF beside its PNG.\n")
        parts += [f"![{p.stem}]({p.relative_to(out).as_posix()})" for p in figs]
        parts.append("")
    return "\n".join(parts) + "\n"

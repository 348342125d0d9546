"""``simfc reproduce``: regenerate the paper's Tables 2-4 and 6 and Figures 4/5, beside the paper's.

Runs go through the sweep engine (:func:`simfc.experiments.sweep.run_many`): a resumable ledger
in ``DIR/ledger.sqlite``, a local pool or a Dask cluster, compatible runs batched into one
vectorised state. Then every table is printed with the paper's value and ours (mean +- the 95 %
confidence interval over the seeds, and the ratio ours / paper, flagged where it is off by more
than 2x), and ``DIR`` receives ``REPORT.md`` (tables, magnitude gaps, figures, the paper's
claims as holds / does not hold / cannot be tested), each table as CSV and Parquet, and the
figures as PNG.
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.parquet as pq

from simfc.errors import InputError
from simfc.experiments import paper
from simfc.experiments.executors import check_executor_args
from simfc.experiments.ledger import LEDGER_NAME, Ledger
from simfc.experiments.sweep import SWEEP_FILES, RunItem, run_many, scenario_key
from simfc.outdir import check_out_dir

if TYPE_CHECKING:
    from simfc.scenario import ProtocolSection

WHICH = (
    "table2",
    "table3",
    "table4",
    "table6",
    "figures",
    "all",
    "layers",
    "sensitivity",
    "resilience",
)
STUDIES = (
    "layers",
    "sensitivity",
    "resilience",
)  # experiments beyond the paper's tables, not in ``all``
BATCH_SIZE = 64
MAX_SEEDS = 10_000
# what a reproduction folder holds (an existing folder with anything else is refused)
REPRODUCTION_FILES = (
    *SWEEP_FILES,
    "table*.csv",
    "table*.parquet",
    "resilience_*.csv",
    "layers.csv",
    "layers.md",
    "sensitivity.csv",
    "sensitivity.md",
    "REPORT.md",
    "runs",
    "figures",
)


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


def _ratio_cell(r: dict[str, Any], c: str) -> str:
    x = r.get(f"{c}_ratio", float("nan"))
    if x is None or math.isnan(x):
        return "-"
    return f"**{x:.2f} (>2x)**" if r.get(f"{c}_flag") else f"{x:.2f}"


def _ours_cell(r: dict[str, Any], c: str, d: int) -> str:
    ci = r.get(f"{c}_ci95", float("nan"))
    return f"{_fmt(r[c + '_mean'], d)} ± {_fmt(ci, d)}"


def _ours_only(t: paper.Table, c: str) -> bool:
    """A column the paper gives no value for in any row (shown as ours alone)."""
    return all(r[c + "_paper"] is None for r in t.rows)


def table_markdown(t: paper.Table, labels: list[str]) -> str:
    """A reproduced table as Markdown: labels, then ``paper | ours (mean ± 95 % CI) | ours/paper``
    per column, the ratio in bold where it is off by more than 2x; a column the paper has no
    value for is ours alone."""
    head = list(labels)
    for c in t.columns:
        head.append(f"{c} ours" if _ours_only(t, c) else f"{c} paper | {c} ours | {c} ours/paper")
    width = len(labels) + sum(1 if _ours_only(t, c) else 3 for c in t.columns)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * width]
    for r in t.rows:
        cells = [str(r[k]) if not isinstance(r[k], float) else f"{r[k]:g}" for k in labels]
        for c in t.columns:
            d = DIGITS.get(c, 2)
            if _ours_only(t, c):
                cells.append(_ours_cell(r, c, d))
                continue
            paper_value = _fmt(r[c + "_paper"], d)
            cells.append(f"{paper_value} | {_ours_cell(r, c, d)} | {_ratio_cell(r, c)}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


LABELS = {
    "table2": ["follower", "leader", "trajectory"],
    "table2_totals": ["trajectory"],
    "table3": ["T21_s", "T22_s", "trajectory"],
    "table4": ["number_of_uavs", "method"],
    "table4_messages": ["number_of_uavs", "method"],
    "table6": ["follower", "leader"],
    "table6_totals": ["scenario"],
}


def print_table(t: paper.Table) -> None:
    from rich.console import Console
    from rich.table import Table as RichTable

    rt = RichTable(title=f"{t.name}: paper | ours (mean ± 95 % CI) | ours/paper")
    labels = LABELS[t.name]
    for k in labels:
        rt.add_column(k)
    for c in t.columns:
        if _ours_only(t, c):
            rt.add_column(f"{c}\nours", justify="right")
            continue
        rt.add_column(f"{c}\npaper", justify="right")
        rt.add_column(f"{c}\nours", justify="right")
        rt.add_column(f"{c}\nratio", justify="right")
    for r in t.rows:
        cells = [str(r[k]) if not isinstance(r[k], float) else f"{r[k]:g}" for k in labels]
        for c in t.columns:
            d = DIGITS.get(c, 2)
            if _ours_only(t, c):
                cells.append(_ours_cell(r, c, d))
                continue
            cells += [_fmt(r[c + "_paper"], d), _ours_cell(r, c, d), _ratio_cell(r, c)]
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


def run_keyed(
    runs: list[paper.Run],
    out: Path,
    workers: int | None = None,
    dask_address: str | None = None,
    progress: bool = True,
) -> tuple[dict[str, dict[str, Any]], list[str], list[paper.Run]]:
    """Run ``runs`` (one per distinct key) through the ledger in ``out``, which it makes
    (after connecting to a scheduler: an unreachable one leaves no folder behind).

    Returns the metrics of the finished runs by run key, the errors of the failed ones, and
    the distinct runs.
    """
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
    out.mkdir(parents=True, exist_ok=True)  # (run_many made it, unless nothing was to run)
    with Ledger(out / LEDGER_NAME) as ledger:
        ledger_rows = ledger.rows(list(key_of.values()))
        rows = {row.key: row.metrics_dict() for row in ledger_rows}
        failed = [row.error or "failed" for row in ledger_rows if row.status == "failed"]
    results: dict[str, dict[str, Any]] = {}
    for k, v in key_of.items():
        m = rows.get(v)
        if m is not None:
            results[k] = m
    return results, failed, list(keyed.values())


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
    ns3_seeds: int | None = None,
) -> Reproduction:
    """Run the experiments of ``which`` over ``seeds`` seeds and write the report into ``out``.

    ``overrides`` (``key=value``) apply to every run, e.g. a shorter ``scenario.duration_s``.
    ``ns3_seeds`` (``sensitivity`` only; default 1): how many of the seeds the study's ns-3
    points run (0: none).

    Raises:
        InputError: for an unknown table, fewer than one seed, an unknown controller/backend,
            ``ns3_seeds`` outside [0, seeds] or given to another part, a ``backend`` given to
            ``sensitivity`` (which picks its own).
    """
    from simfc import controllers as ctrl_registry
    from simfc import network

    if which not in WHICH:
        raise InputError("reproduce", f"unknown part {which!r} (valid: {', '.join(WHICH)})")
    if not 1 <= seeds <= MAX_SEEDS:
        raise InputError("--seeds", f"must be between 1 and {MAX_SEEDS} (got {seeds})")
    if ns3_seeds is not None and which != "sensitivity":
        raise InputError("--ns3-seeds", "only the sensitivity study runs ns-3 points")
    if ns3_seeds is not None and not 0 <= ns3_seeds <= seeds:
        raise InputError("--ns3-seeds", f"must be between 0 and --seeds ({seeds}), got {ns3_seeds}")
    if backend is not None and which == "sensitivity":
        raise InputError(
            "--backend",
            "the sensitivity study runs every condition on channel and a few on ns3 "
            "(--ns3-seeds sets how many seeds)",
        )
    check_executor_args(workers, dask_address)
    check_out_dir(out, REPRODUCTION_FILES)
    if controllers is not None and not controllers:
        raise InputError("--controllers", "names no controller (give e.g. simfc,apf-lf)")
    ctrls = controllers or ["simfc", "apf-lf"]
    for name in ctrls:
        ctrl_registry.spec(name)
    extra = list(overrides or [])
    if backend is not None:
        network.check(backend)
        extra.append(f"network.backend={backend}")
    seed_list = list(range(1, seeds + 1))
    t0 = time.perf_counter()
    if which in STUDIES:
        study = StudyArgs(
            seeds=seed_list,
            out=Path(out),
            extra=extra,
            workers=workers,
            dask_address=dask_address,
            progress=progress,
            echo=echo,
            ns3_seeds=1 if ns3_seeds is None else ns3_seeds,
        )
        return _study(which, study)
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
    if which in ("table6", "all"):
        runs += paper.table6_runs(seed_list, extra)
    out = Path(out)
    results, failed, runs = run_keyed(runs, out, workers, dask_address, progress)
    tables: dict[str, paper.Table] = {}
    if which in ("table2", "all"):
        tables["table2"], tables["table2_totals"] = paper.table2(results, runs)
    if which in ("table3", "all"):
        tables["table3"] = paper.table3(results, runs)
    if which in ("table4", "all"):
        tables["table4"] = paper.table4(results, runs, ctrls)
        tables["table4_messages"] = paper.table4_messages(results, runs, ctrls)
    if which in ("table6", "all"):
        tables["table6"], tables["table6_totals"] = paper.table6(results, runs)
    found = paper.claims(
        tables.get("table2"), tables.get("table3"), tables.get("table4"), tables.get("table6")
    )
    files: list[Path] = []
    for t in tables.values():
        files += _write_table(t, out)
    if which in ("figures", "all"):
        files += _figures(out, 1, extra)
    wall = time.perf_counter() - t0
    rep = Reproduction(
        tables=tables, claims=found, wall_s=wall, runs=len(runs), files=files, failed=failed
    )
    report = out / "REPORT.md"
    report.write_text(report_markdown(rep, seeds, ctrls, backend, out, extra))
    rep.files.append(report)
    if echo:
        for t in tables.values():
            print_table(t)
        for claim in found:
            print(f"[{claim.table}] {claim.text}: {claim.verdict} ({claim.evidence})")
        print(f"{len(runs)} runs, {wall:.1f} s; report in {report}")
    return rep


@dataclass(frozen=True)
class StudyArgs:
    """What a study (``layers``, ``sensitivity``, ``resilience``) runs with."""

    seeds: list[int]
    out: Path
    extra: list[str]  # overrides of every run
    workers: int | None
    dask_address: str | None
    progress: bool
    echo: bool
    ns3_seeds: int = 1  # sensitivity: seeds of the ns-3 points (0: none)


def _study(which: str, a: StudyArgs) -> Reproduction:
    """``layers`` (per-layer TAD hypotheses), ``sensitivity`` (NLP over (T21, T22)) or
    ``resilience`` (faults and re-election)."""
    from simfc.experiments import layers, resilience, sensitivity

    t0 = time.perf_counter()
    # every scenario is built (so every override checked) before anything is written
    if which == "layers":
        planned = layers.runs(a.seeds, a.extra)
    elif which == "resilience":
        planned = resilience.runs(a.seeds, a.extra)
    else:
        planned = sensitivity.runs(a.seeds, extra=a.extra)
    results, failed, runs = run_keyed(planned, a.out, a.workers, a.dask_address, a.progress)
    header = f"{len(a.seeds)} seeds"
    if which == "layers":
        rows = layers.summarise(results, runs)
        files = layers.write(rows, a.out)
        text = layers.markdown(rows)
    elif which == "resilience":
        kills, degrade, times = resilience.summarise(results, runs)
        files = resilience.write(kills, degrade, a.out)
        files += resilience.figure(times, degrade, a.out)
        text = resilience.markdown(kills, degrade, "figures/resilience.png")
    else:
        points = sensitivity.summarise(results, runs)
        more = ["paper", sensitivity.most_varying(points)]
        ns3_seeds = a.seeds[: a.ns3_seeds]
        ns3_runs = _ns3_points([c for c in more if c is not None], ns3_seeds, a.extra)
        if ns3_runs:
            # ns-3 holds process-wide state: one run at a time, in one process
            r3, f3, ns3_runs = run_keyed(ns3_runs, a.out, 1, a.dask_address, a.progress)
            failed += f3
            points += sensitivity.summarise(r3, ns3_runs)
            runs += ns3_runs
            conds = ", ".join(dict.fromkeys(r.labels["condition"] for r in ns3_runs))
            header += f" on channel; {len(ns3_seeds)} on ns3 for {conds}"
        elif ns3_seeds:
            header += " on channel; no ns-3 points (ns-3 is not installed)"
        else:
            header += " on channel; no ns-3 points (--ns3-seeds 0)"
        files = sensitivity.write(points, a.out)
        text = sensitivity.markdown(points)
    wall = time.perf_counter() - t0
    report = a.out / "REPORT.md"
    report.write_text(
        f"# simfc reproduce {which}\n\n{len(runs)} runs ({header}), {wall:.1f} s wall.\n\n{text}"
    )
    if a.echo:
        print(text)
        print(f"{len(runs)} runs, {wall:.1f} s; report in {report}")
    return Reproduction(
        tables={}, claims=[], wall_s=wall, runs=len(runs), files=[*files, report], failed=failed
    )


def ns3_installed() -> bool:
    """Whether the optional ``ns3`` backend can be loaded here."""
    from simfc import network

    try:
        network.get("ns3")
    except InputError:  # an optional backend: missing is not an error of the study
        return False
    return True


def _ns3_points(conditions: list[str], seeds: list[int], extra: list[str]) -> list[paper.Run]:
    """``conditions`` over ``seeds`` on ns-3, or nothing when ns-3 is not installed."""
    from simfc.experiments import sensitivity

    if not seeds or not ns3_installed():
        return []
    return sensitivity.runs(seeds, backend="ns3", conditions=conditions, extra=extra)


def separation_line(overrides: list[str]) -> str:
    """One sentence naming the separation scheme the runs used (``docs/safety.md``)."""
    from simfc import scenario as scn
    from simfc.controllers.base import FlockingParams
    from simfc.network.topology import plan_of
    from simfc.swarm import hierarchy_of

    s = scn.load("line", overrides)
    f = s.flocking
    p = FlockingParams.from_section(f, s.sensing)  # what the runs' controllers use
    plan = plan_of(s.network.channel, hierarchy_of(s))
    chase = ", threatened followers outside their band chasing clear of threats"
    if f.threat_scope == "siblings":
        return (
            f"Separation: the paper's scheme (siblings only, threat radius {p.threat:g} "
            f"m = r1; channel plan {plan}; clock phases spread over "
            f"{s.network.tick_spread_s * 1e3:g} ms)."
        )
    return (
        f"Separation: the layer scheme (docs/safety.md): every UAV of one's layer heard on the "
        f"layer's channel (channel plan {plan}), threat radius "
        f"{p.threat:.3g} m now or within {f.threat_horizon_s:g} s, vertical "
        f"resolution{chase if p.chase_clear else ''}; clock phases spread over "
        f"{s.network.tick_spread_s * 1e3:g} ms{_statuses(s.protocol)}. The paper's scheme: --set "
        "flocking.threat_scope=siblings --set network.channel.channel_plan=per-cluster --set "
        "network.tick_spread_s=0 (and --set protocol.status_request_s=0 --set "
        "protocol.status_drift_m=0 --set protocol.status_repeats=0 --set "
        "protocol.changes_at_once=false --set protocol.beacon_busy_target=0: Algorithm 2 "
        "without status requests, statuses on drift, copies of a change's status, changes "
        "sent at once on T21 or slowed beacons)."
    )


def _statuses(p: ProtocolSection) -> str:
    """The leaders' statuses beyond Algorithm 2's, as REPORT.md's separation line names them."""
    parts = []
    if p.status_drift_m > 0:
        parts.append(
            f"a leader's status also sent on a drift of {p.status_drift_m:g} m from eq. (9)"
        )
    if p.status_repeats > 0:
        times = "twice" if p.status_repeats == 1 else f"{p.status_repeats + 1} times"
        parts.append(f"a change's status sent {times}")
    if p.changes_at_once:
        parts.append("a change sent at once on T21 too")
    if p.beacon_busy_target > 0:
        parts.append(f"beacons slowed on a channel busier than {p.beacon_busy_target:g}")
    return "; " + ", ".join(parts) if parts else ""


def report_markdown(
    rep: Reproduction,
    seeds: int,
    ctrls: list[str],
    backend: str | None,
    out: Path,
    overrides: list[str] | None = None,
) -> str:
    """``REPORT.md``: the tables beside the paper's, magnitude gaps, figures and claims."""
    parts = [
        "# Reproduction of the SIMFC paper's experiments\n",
        separation_line(list(overrides or [])) + "\n",
        f"{rep.runs} runs, {seeds} seeds each, network backend "
        f"`{backend or 'channel'}`; {rep.wall_s:.1f} s wall. Cells: the paper's value; ours as "
        "the mean over the seeds ± the half-width of its 95 % confidence interval (Student's t, "
        "n - 1 degrees of freedom; `-` with one seed); and the ratio ours / paper, in bold and "
        f"marked `>2x` where the magnitude is off by more than {paper.MAGNITUDE_FACTOR:g}x "
        "either way. Metric definitions: `docs/model.md` (AAD and NAAD divide by the flight "
        "time, which the paper's own numbers do not).\n",
    ]
    titles = {
        "table2": "Table 2: metrics per follower-leader pair, (T21, T22) = (3 s, 5 s)",
        "table2_totals": "Table 2: network totals",
        "table3": "Table 3: leader broadcast periods",
        "table4": f"Table 4: methods by swarm size (round trajectory; {', '.join(ctrls)})",
        "table4_messages": "Table 4 beside: control messages per second by kind (ours; their "
        "sum is ACM) and the beacons' receptions per second (`docs/model.md`)",
        "table6": "Table 6: the prototype (built-in `prototype` scenario, Table 5), per pair",
        "table6_totals": "Table 6: network totals",
    }
    for name, t in rep.tables.items():
        parts.append(f"## {titles[name]}\n\n{table_markdown(t, LABELS[name])}\n")
    gaps = [(name, g) for name, t in rep.tables.items() for g in paper.magnitude_gaps(t)]
    if gaps:
        parts.append(f"## Magnitude gaps (ours / paper beyond {paper.MAGNITUDE_FACTOR:g}x)\n")
        parts += [
            f"- {name} {col}: {n} of {len(rep.tables[name].rows)} rows flagged; ratio "
            f"{lo:.2f} to {hi:.2f}"
            for name, (col, lo, hi, n) in gaps
        ]
        parts.append("")
    if rep.claims:
        parts.append("## The paper's claims\n")
        parts += [f"- **{c.text}** ({c.table}): {c.verdict}; {c.evidence}." for c in rep.claims]
        parts.append("")
    figs = sorted(p for p in rep.files if p.suffix == ".png")
    if figs:
        parts.append("## Figures\n")
        parts.append("Each figure is also written as SVG and PDF beside its PNG.\n")
        parts += [f"![{p.stem}]({p.relative_to(out).as_posix()})" for p in figs]
        parts.append("")
    return "\n".join(parts) + "\n"

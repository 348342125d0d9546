"""Human-readable reports of runs: the paper's Table-2 layout in the terminal."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

MAX_PAIR_ROWS = 40


def run_table(metrics: dict[str, Any]) -> Table:
    """Table 2's columns for every follower-leader pair, then the network totals."""
    t = Table(
        title=f"{metrics['scenario']} (seed {metrics['seed']}, {metrics['controller']}, "
        f"{metrics['n_uavs']} UAVs, {metrics['duration']:.0f} s)"
    )
    for col in ("F", "L", "TAD (m)", "AAD (m/s)", "MAD (m)", "EECR"):
        t.add_column(col, justify="right" if "(" in col or col == "EECR" else "left")
    pairs = metrics["pairs"]
    for p in pairs[:MAX_PAIR_ROWS]:
        eecr = "-" if p["EECR"] is None else f"{100 * p['EECR']:.1f}%"
        t.add_row(
            p["follower"],
            p["leader"],
            f"{p['TAD']:.2f}",
            f"{p['AAD']:.3f}",
            f"{p['MAD']:.2f}",
            eecr,
        )
    if len(pairs) > MAX_PAIR_ROWS:
        t.add_row("...", f"({len(pairs) - MAX_PAIR_ROWS} more)", "", "", "", "")
    t.add_section()
    t.add_row("NTAD (m)", "", f"{metrics['NTAD']:.2f}", "", "", "")
    t.add_row("NAAD (m/s)", "", "", f"{metrics['NAAD']:.3f}", "", "")
    for key, label in (("NLP", "NLP (pkts)"), ("ACM", "ACM (pkts/s)")):
        if key in metrics:
            t.add_row(
                label,
                "",
                f"{metrics[key]:.2f}" if isinstance(metrics[key], float) else str(metrics[key]),
                "",
                "",
                "",
            )
    return t


def claim_lines(metrics: dict[str, Any]) -> list[str]:
    """The paper's claims for this run, each as holds / does not hold, with the figure."""
    pairs = metrics["pairs"]
    out = []
    if pairs:
        eecr = max((p["EECR"] or 0.0) for p in pairs)
        aad = max(p["AAD"] for p in pairs)
        out.append(
            f"EECR < 3 % for every pair: {'holds' if eecr < 0.03 else 'does not hold'} "
            f"(max {100 * eecr:.2f} %)"
        )
        out.append(
            f"AAD < 0.025 m/s for every pair: {'holds' if aad < 0.025 else 'does not hold'}"
            f" (max {aad:.3f} m/s)"
        )
        within = metrics.get("claims", {}).get("within_r1_r2_after_warmup", True)
        out.append(
            "every pair within [r1, r2] after warm-up: not measured (the run ends within "
            "metrics.warmup_s)"
            if within is None
            else f"every pair within [r1, r2] after warm-up: "
            f"{'holds' if metrics['max_outside_fraction'] == 0 else 'does not hold'} "
            f"(worst pair outside {100 * metrics['max_outside_fraction']:.1f} % of the time)"
        )
    sep = metrics["min_separation"]
    out.append(
        f"collisions (closer than r1): {metrics['collisions']}; minimum separation "
        f"{'-' if sep is None else f'{sep:.2f} m'}"
    )
    return out


def print_run(metrics: dict[str, Any], out: Path, console: Console | None = None) -> None:
    console = console or Console()
    console.print(run_table(metrics))
    for line in claim_lines(metrics):
        console.print(line, markup=False, highlight=False)
    console.print(f"results in {out}/ (metrics.json, trajectory.parquet, scenario.toml)")

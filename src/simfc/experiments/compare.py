"""``simfc compare-backends SCENARIO``: the same runs on two network backends, side by side.

Each seed runs once per backend (default ``channel`` and ``ns3``), with the same scenario
otherwise, so the flights differ only through what the networks deliver. Reported per backend:
NLP, ACM, NTAD, and for every message type the delivery ratio and mean delay; then the
differences (second backend minus first).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from simfc import network
from simfc import scenario as sc
from simfc.errors import InputError

KINDS = ("status", "beacon", "location", "ping_request", "ping_reply")


def _row(metrics: dict[str, Any]) -> dict[str, float]:
    row = {
        "NLP": float(metrics.get("NLP", math.nan)),
        "ACM": float(metrics["ACM"]),
        "NTAD": float(metrics["NTAD"]),
    }
    for k in KINDS:
        m = metrics.get("messages", {}).get(k)
        ratio = m.get("delivery_ratio") if m else None
        delay = m.get("delay_mean_s") if m else None
        row[f"{k}_delivery"] = math.nan if ratio is None else float(ratio)
        row[f"{k}_delay_ms"] = math.nan if delay is None else 1e3 * float(delay)
    return row


def compare_backends(
    spec: str,
    seeds: int = 3,
    backends: tuple[str, str] = ("channel", "ns3"),
    overrides: list[str] | None = None,
) -> dict[str, Any]:
    """Run ``spec`` over ``seeds`` seeds on both backends; return means and differences.

    Raises:
        InputError: bad scenario, unknown backend, fewer than one seed.
    """
    if seeds < 1:
        raise InputError("--seeds", "must be at least 1")
    for b in backends:
        network.check(b)
    base = [*(overrides or [])]
    scenarios = {
        b: [
            sc.load(spec, [*base, f"network.backend={b}", f"scenario.seed={s}"])
            for s in range(1, seeds + 1)
        ]
        for b in backends
    }
    for b in backends:
        network.get(b)  # a missing optional backend fails here, before any run
    from simfc.simulation import simulate

    rows: dict[str, list[dict[str, float]]] = {}
    for b in backends:
        rows[b] = [_row(simulate(s).metrics) for s in scenarios[b]]
    keys = list(rows[backends[0]][0])
    mean = {
        b: {
            k: float(np.nanmean([r[k] for r in rows[b]]))
            if any(not math.isnan(r[k]) for r in rows[b])
            else math.nan
            for k in keys
        }
        for b in backends
    }
    diff = {k: mean[backends[1]][k] - mean[backends[0]][k] for k in keys}
    return {
        "scenario": spec,
        "seeds": seeds,
        "backends": list(backends),
        "mean": mean,
        "difference": diff,
        "runs": rows,
    }


def print_comparison(result: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    a, b = result["backends"]
    t = Table(title=f"{result['scenario']}: {a} vs {b} (mean over {result['seeds']} seeds)")
    for col in ("metric", a, b, f"{b} - {a}"):
        t.add_column(col, justify="left" if col == "metric" else "right")
    empty = []
    for k, va in result["mean"][a].items():
        vb = result["mean"][b][k]
        if math.isnan(va) and math.isnan(vb):  # nothing of this kind was offered on either
            empty.append(k)
            continue
        t.add_row(k, f"{va:.3f}", f"{vb:.3f}", f"{result['difference'][k]:+.3f}")
    console = Console()
    console.print(t)
    if empty:
        console.print(f"no receptions offered on either backend: {', '.join(empty)}")


def write_comparison(result: dict[str, Any], out: Path) -> Path:
    """``out/compare.json``: the result, sorted keys, NaN as null, written atomically."""
    from simfc.results import atomic_file, metrics_json

    out.mkdir(parents=True, exist_ok=True)
    path = out / "compare.json"
    with atomic_file(path) as tmp:
        tmp.write_text(metrics_json(result))
    return path

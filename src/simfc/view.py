"""The replay viewer: one self-contained ``view.html`` of a run, a flight or a sweep.

``simfc view DIR`` reads a simulation run folder or a field flight folder
(:func:`simfc.replay.load_run`) and writes ``DIR/view.html``: a page that works offline, its
only script the ``plotly.js`` bundle that the ``plotly`` Python package ships
(``plotly/package_data/plotly.min.js``), embedded with the page's own script
(``data/view/view.js``) and the flight's data. Nothing is fetched when the page is opened.

The page shows a top view and a 3-D view with a time slider (play, pause, speed), UAVs coloured
by layer, follower-leader links, the r1/r2 rings of the selected UAV, links outside the annulus
``[r1, r2]`` and pairs closer than r1 highlighted at the samples where they happen, the leaders'
status broadcasts as they go out (a ring round the leader for a second), a timeline of all of
these, and, on hover or click, a UAV's id, leader, distance to its leader and leader age.

Scale: both views are WebGL (``scattergl`` and ``scatter3d``), so the page draws 10^4 UAVs and
their links at every frame; the samples are thinned in time, evenly, when UAVs x samples
exceeds ``MAX_POINTS`` (the page says so), and the 3-D view starts switched off above
``THREE_D_MAX_UAVS`` (one click turns it on). Positions travel as little-endian float32 in
base64 (12 bytes per UAV and sample).

``simfc view SWEEP_DIR`` on a sweep or reproduction folder (``results.parquet``) writes
``view.html`` listing every run of the sweep with its key metrics, and every run folder under
it with its metrics and a link to its own view (written beside it).
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import math
import re
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from simfc.errors import InputError, path_arg, positive_int
from simfc.replay import RunData, is_flight_folder, is_run_folder, load_run
from simfc.results import atomic_file

VIEW_NAME = "view.html"
MAX_POINTS = 2_000_000  # UAVs x samples kept in a page
THREE_D_MAX_UAVS = 3000
SWEEP_METRICS = ("NTAD", "NAAD", "D_L", "min_separation", "collisions", "ACM", "NLP")
RUN_METRICS = ("n_uavs", "duration", "NTAD", "NAAD", "min_separation", "collisions", "ACM", "NLP")
MAX_RUN_FOLDERS = 200
MAX_COLLISION_MARKS = 20_000
LAYER_COLORS = ("#D55E00", "#0072B2", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")


def plotly_js() -> str:
    """The plotly.js bundle shipped in the ``plotly`` package.

    Raises:
        InputError: the ``plotly`` package (the ``view`` extra) is not installed.
    """
    try:
        ref = resources.files("plotly") / "package_data" / "plotly.min.js"
        return ref.read_text(encoding="utf-8")
    except (ModuleNotFoundError, FileNotFoundError):
        raise InputError(
            "view", "needs the plotly package; install it with: pip install 'simfc[view]'"
        ) from None


def _asset(name: str) -> str:
    return (resources.files("simfc") / "data" / "view" / name).read_text(encoding="utf-8")


def _b64(a: NDArray[Any]) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


def sample_stride(k: int, n: int, max_points: int = MAX_POINTS) -> int:
    """Keep every ``stride``-th of ``k`` samples so that ``n`` UAVs x samples fit ``max_points``."""
    return max(1, math.ceil(k * n / max(max_points, 1)))


def kept_samples(k: int, stride: int) -> NDArray[np.int64]:
    """The sample indices kept: every ``stride``-th, and always the last."""
    idx = np.arange(0, k, stride, dtype=np.int64)
    if k and idx[-1] != k - 1:
        idx = np.append(idx, k - 1)
    return idx


def close_pairs(pos: NDArray[np.float64], r1: float) -> tuple[NDArray[np.int64], ...]:
    """Pairs closer than r1 at each sample of ``pos`` ``(K, n, 3)``: ``(k, i, j)`` arrays."""
    ks, iis, js = [], [], []
    for k in range(pos.shape[0]):
        ok = np.all(np.isfinite(pos[k]), axis=1)
        where = np.flatnonzero(ok)
        if len(where) < 2:
            continue
        p = cKDTree(pos[k, where]).query_pairs(r1, output_type="ndarray").astype(np.int64)
        if len(p):
            d = np.linalg.norm(pos[k, where[p[:, 0]]] - pos[k, where[p[:, 1]]], axis=1)
            p = p[d < r1]
            ks.append(np.full(len(p), k))
            iis.append(where[p[:, 0]])
            js.append(where[p[:, 1]])
    if not ks:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    return np.concatenate(ks), np.concatenate(iis), np.concatenate(js)


def outside_counts(data: RunData, kept: NDArray[np.int64]) -> NDArray[np.int64]:
    """Follower-leader pairs outside ``[r1, r2]`` at each kept sample."""
    f, lead = data.hierarchy.pairs()
    r1, r2 = data.scenario.flocking.r1_m, data.scenario.flocking.r2_m
    d = np.linalg.norm(data.pos[kept][:, f] - data.pos[kept][:, lead], axis=2)
    return np.sum((d < r1) | (d > r2), axis=1).astype(np.int64)


def _clean(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _summary(metrics: dict[str, Any]) -> dict[str, Any]:
    keys = (*RUN_METRICS, "scenario", "seed", "controller", "max_outside_fraction")
    return {
        k: _clean(metrics[k]) for k in keys if k in metrics and not isinstance(metrics[k], dict)
    }


def page_data(data: RunData, max_points: int = MAX_POINTS) -> dict[str, Any]:
    """What the page needs, as JSON-ready values (positions as base64 float32)."""
    from simfc import trajectory

    h = data.hierarchy
    K = len(data.t)
    stride = sample_stride(K, h.n, max_points)
    kept = kept_samples(K, stride)
    t = data.t[kept]
    pos = data.pos[kept]
    sc = data.scenario
    r1, r2 = sc.flocking.r1_m, sc.flocking.r2_m
    ck, ci, cj = close_pairs(pos, r1)
    path = trajectory.build(sc.trajectory).sample(np.linspace(0.0, float(data.t[-1]), 400)).pos
    age = None if data.leader_age is None else _b64(np.nan_to_num(data.leader_age[kept], nan=-1))
    parent = h.parent.astype(int).tolist()
    return {
        "title": f"{data.metrics.get('scenario', sc.scenario.name)}",
        "kind": data.kind,
        "controller": sc.flocking.controller,
        "seed": sc.scenario.seed,
        "ids": list(h.ids),
        "layer": h.layer.astype(int).tolist(),
        "parent": parent,
        "root": int(h.root),
        "depth": int(h.depth),
        "layer_colors": [LAYER_COLORS[(k - 1) % len(LAYER_COLORS)] for k in range(1, h.depth + 1)],
        "r1": r1,
        "r2": r2,
        "t": [round(float(x), 4) for x in t],
        "samples_total": K,
        "stride": stride,
        "pos": _b64(np.nan_to_num(pos, nan=0.0)),
        "age": age,
        "broadcast_t": [round(float(x), 4) for x in data.broadcast_t],
        "broadcast_uav": data.broadcast_uav.astype(int).tolist(),
        "close": [ck.tolist(), ci.tolist(), cj.tolist()],
        "outside": outside_counts(data, kept).tolist(),
        "path": np.round(path, 2).tolist(),
        "metrics": _summary(data.metrics),
        "collision_pairs": data.metrics.get("collision_pairs", [])[:50],
        "three_d": h.n <= THREE_D_MAX_UAVS,
    }


def _script_json(obj: Any) -> str:
    """JSON safe inside a ``<script>`` element."""
    text = json.dumps(obj, separators=(",", ":"), allow_nan=False)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def render_page(payload: dict[str, Any]) -> str:
    """The replay page: the template with plotly.js, the page's script and the data inlined
    (one pass over the template, so nothing inserted is read as a placeholder)."""
    parts = {
        "TITLE": html.escape(f"simfc view: {payload['title']}"),
        "STYLE": _asset("view.css"),
        "PLOTLY": plotly_js().replace("</script", "<\\/script"),
        "APP": _asset("view.js"),
        "DATA": _script_json(payload),
    }
    return _fill("view.html", parts)


def _fill(template: str, parts: dict[str, str]) -> str:
    """``template`` with each ``/*__NAME__*/`` replaced by ``parts[NAME]``, in one pass."""
    return re.sub(r"/\*__([A-Z]+)__\*/", lambda m: parts[m.group(1)], _asset(template))


def _check_out(out: Path) -> None:
    if out.is_dir():
        raise InputError(str(out), "is a folder; give the HTML file to write")
    parent = out.parent
    if parent.exists() and not parent.is_dir():
        raise InputError(str(out), f"{parent} is not a folder")


def write_view(
    run_dir: str | Path, out: str | Path | None = None, max_points: int = MAX_POINTS
) -> Path:
    """Write the replay page of a run or flight folder (default ``DIR/view.html``)."""
    data = load_run(run_dir)
    target = Path(out) if out is not None else data.path / VIEW_NAME
    _check_out(target)
    text = render_page(page_data(data, max_points))
    _write(target, text)
    return target


def _write(target: Path, text: str) -> None:
    """Write ``text`` to ``target`` atomically; an unwritable place is bad input."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(target) as tmp:
            tmp.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(str(target), f"cannot write it ({exc.strerror or exc})") from None


# --------------------------------------------------------------------------- sweeps


def is_sweep_folder(d: Path) -> bool:
    """A sweep (or reproduction) folder: it has ``results.parquet``, or run folders below it."""
    return d.is_dir() and ((d / "results.parquet").is_file() or bool(run_folders(d)))


def run_folders(d: Path) -> list[Path]:
    """Run and flight folders below ``d`` (three levels at most), sorted, at most
    ``MAX_RUN_FOLDERS``."""
    found: list[Path] = []
    for depth in ("*", "*/*", "*/*/*"):
        for p in sorted(d.glob(depth)):
            if p.is_dir() and (is_run_folder(p) or (p / "flight.parquet").is_file()):
                found.append(p)
    return found[:MAX_RUN_FOLDERS]


def _cell(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, float):
        return f"{x:.4g}"
    return html.escape(str(x))


def _table(head: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="sortable"><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>'


def sweep_page(folder: Path, views: dict[Path, Path]) -> str:
    """The index of a sweep folder: its runs (``results.parquet``) and its run folders."""
    parts = [f"<h1>simfc sweep: {html.escape(folder.name)}</h1>"]
    res = folder / "results.parquet"
    if res.is_file():
        import pyarrow.parquet as pq

        rows = pq.read_table(res).to_pylist()
        fixed = {"key", "seed", "status", "error", "wall_s", *SWEEP_METRICS}
        grid = [c for c in (rows[0] if rows else {}) if c not in fixed]
        metrics = [m for m in SWEEP_METRICS if rows and m in rows[0]]
        head = ["key", *grid, "seed", "status", *metrics, "wall (s)"]
        body = [
            [_cell(str(r["key"])[:8])]
            + [_cell(r.get(c)) for c in grid]
            + [_cell(r.get("seed")), _cell(r.get("status"))]
            + [_cell(r.get(m)) for m in metrics]
            + [_cell(r.get("wall_s"))]
            for r in rows
        ]
        done = sum(1 for r in rows if r.get("status") == "done")
        parts.append(f"<h2>Runs of the sweep ({done} done of {len(rows)})</h2>")
        parts.append(
            "<p>Runs of a sweep keep no trajectory; to look at one, run its scenario with "
            "<code>simfc run</code> (its overrides and seed are in the row) and "
            "<code>simfc view</code> the folder.</p>"
        )
        parts.append(_table(head, body))
    if views:
        body = []
        for run, page in views.items():
            m = _metrics_of(run)
            link = f'<a href="{html.escape(page.relative_to(folder).as_posix())}">view</a>'
            body.append(
                [html.escape(run.relative_to(folder).as_posix()), link]
                + [_cell(m.get(k)) for k in RUN_METRICS]
            )
        parts.append(f"<h2>Run folders ({len(views)})</h2>")
        parts.append(_table(["folder", "replay", *RUN_METRICS], body))
    return _fill(
        "sweep.html",
        {"TITLE": html.escape(f"simfc sweep: {folder.name}"), "BODY": "\n".join(parts)},
    )


def _metrics_of(run: Path) -> dict[str, Any]:
    try:
        m = json.loads((run / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}
    return m if isinstance(m, dict) else {}


def write_sweep_view(folder: Path, out: Path | None = None, max_points: int = MAX_POINTS) -> Path:
    """Write ``view.html`` of a sweep folder and a view of every run folder below it."""
    target = out if out is not None else folder / VIEW_NAME
    _check_out(target)
    views = {run: write_view(run, max_points=max_points) for run in run_folders(folder)}
    _write(target, sweep_page(folder, views))
    return target


# --------------------------------------------------------------------------- command line


def add_view_command(subparsers: Any) -> None:
    """Add ``view`` to ``simfc``'s subparsers (``func`` is set)."""
    p = subparsers.add_parser(
        "view", help="write an interactive replay (view.html) of a run, a flight or a sweep"
    )
    p.add_argument(
        "run_dir",
        type=Path,
        help="a run folder (simfc run), a field flight folder (simfc swarm up) or a sweep folder",
    )
    p.add_argument("--out", type=path_arg, default=None, help="the page (default: DIR/view.html)")
    p.add_argument(
        "--max-points",
        type=positive_int,
        default=MAX_POINTS,
        help=f"UAVs x samples kept in the page; more are thinned in time (default {MAX_POINTS})",
    )
    p.set_defaults(func=cmd_view)


def cmd_view(args: argparse.Namespace) -> int:
    """``simfc view DIR [--out FILE] [--max-points N]``."""
    d: Path = args.run_dir
    plotly_js()  # the dependency first: nothing is written without it
    if d.is_dir() and not is_run_folder(d) and not is_flight_folder(d) and is_sweep_folder(d):
        print(write_sweep_view(d, args.out, args.max_points))
    else:
        print(write_view(d, args.out, args.max_points))
    return 0

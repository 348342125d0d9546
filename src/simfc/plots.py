"""Figures of one run: topology snapshots (paper Figs. 4 and 5), distances, an animated GIF.

Every figure is drawn from a run folder written by ``simfc run`` (``metrics.json``,
``trajectory.parquet``, ``scenario.toml``); the hierarchy is rebuilt from the resolved
scenario. Figures are drawn on matplotlib :class:`~matplotlib.figure.Figure` objects with the
Agg canvas, never through ``pyplot``, so nothing needs a display and no global state is touched;
matplotlib (the ``plots`` extra) is imported only when a figure is drawn.

- :func:`snapshots_figure`: the swarm from above at four instants, UAVs coloured by layer (the
  root a star), L-F links (each UAV to its leader) solid, backbone links (layer-1 pairs within
  r2, the 2.4 GHz ad hoc network) dashed, the last seconds of each UAV's track and the root's
  planned path;
- :func:`distances_figure`: every follower-leader pair's distance over time against the shaded
  band ``[r1, r2]`` of eq. (1), and each UAV's distance to its nearest neighbour against r1;
- :func:`animate`: the top view as a GIF (matplotlib's ``PillowWriter``), the view following
  the swarm.

``simfc plot RUN_DIR`` and ``simfc animate RUN_DIR`` (:func:`add_plot_commands`) write them.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from simfc.errors import InputError, positive_int
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = NDArray[np.float64]

# layer colours (layer 1 first), colour-blind-safe (Okabe-Ito); repeated past the last
LAYER_COLORS = ("#D55E00", "#0072B2", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")
SNAPSHOT_SIZE_IN = (16.0, 4.8)
DISTANCES_SIZE_IN = (10.0, 7.0)
ANIMATION_SIZE_IN = (6.0, 6.0)
DPI = 100
ANIMATION_DPI = 80
TRAIL_S = 10.0
MAX_LABELS = 30  # UAV ids are written next to the dots for swarms up to this size
MAX_LEGEND = 12  # distance curves get their own colour and legend entry up to this many
PAIR_COLORS = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
    "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#637939",
)  # fmt: skip
RUN_FILES = ("metrics.json", "trajectory.parquet", "scenario.toml")


def _cycle(i: int) -> str:
    return PAIR_COLORS[i % len(PAIR_COLORS)]


def layer_color(layer: int) -> str:
    """The colour of ``layer`` (1 is the backbone)."""
    return LAYER_COLORS[(layer - 1) % len(LAYER_COLORS)]


@dataclass(frozen=True)
class RunData:
    """One run, read back.

    Attributes:
        scenario: the resolved scenario. hierarchy: its hierarchy.
        t: sample times ``(K,)`` (s). pos, vel: ``(K, n, 3)`` (m, m/s), UAVs in hierarchy order.
        metrics: the run's ``metrics.json``.
    """

    scenario: Scenario
    hierarchy: Hierarchy
    t: FloatArray
    pos: FloatArray
    vel: FloatArray
    metrics: dict[str, Any]


def load_run(run_dir: str | Path) -> RunData:
    """Read a run folder written by ``simfc run``.

    Raises:
        InputError: the folder is missing a run file, or the files do not match.
    """
    import pyarrow.parquet as pq

    from simfc import scenario as scn
    from simfc.swarm import build_hierarchy

    d = Path(run_dir)
    missing = [f for f in RUN_FILES if not (d / f).is_file()]
    if missing:
        raise InputError(str(d), f"not a run folder (no {', '.join(missing)})")
    sc = scn.load(str(d / "scenario.toml"))
    h = build_hierarchy(sc.swarm, sc.flocking)
    try:
        table = pq.read_table(d / "trajectory.parquet")
        metrics = json.loads((d / "metrics.json").read_text())
    except (OSError, ValueError) as exc:
        raise InputError(str(d), f"cannot read the run ({exc})") from None
    cols = {c: table.column(c) for c in ("t", "id", "x", "y", "z", "vx", "vy", "vz")}
    ids = [str(x) for x in cols["id"].to_pylist()]
    where = {uid: k for k, uid in enumerate(h.ids)}
    unknown = sorted(set(ids) - set(where))
    if unknown:
        raise InputError(str(d), f"trajectory has UAVs not in the scenario ({unknown[0]}, ...)")
    t_all = cols["t"].to_numpy().astype(np.float64)
    t, k = np.unique(t_all, return_inverse=True)
    idx = np.fromiter((where[u] for u in ids), dtype=np.int64, count=len(ids))
    pos = np.full((len(t), h.n, 3), np.nan)
    vel = np.full((len(t), h.n, 3), np.nan)
    for c, name in enumerate(("x", "y", "z")):
        pos[k, idx, c] = cols[name].to_numpy()
        vel[k, idx, c] = cols["v" + name].to_numpy()
    return RunData(scenario=sc, hierarchy=h, t=t, pos=pos, vel=vel, metrics=metrics)


def snapshot_indices(data: RunData, count: int = 4, times: list[float] | None = None) -> list[int]:
    """Sample indices of the snapshots: at ``times`` (nearest sample), else evenly spread."""
    if times:
        return [int(np.argmin(np.abs(data.t - x))) for x in times]
    return [int(x) for x in np.rint(np.linspace(0, len(data.t) - 1, count))]


def backbone_links(data: RunData, k: int) -> NDArray[np.int64]:
    """Layer-1 pairs ``(m, 2)`` closer than r2 at sample ``k`` (the ad hoc backbone's links)."""
    lead = np.flatnonzero(data.hierarchy.layer == 1)
    if len(lead) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = cKDTree(data.pos[k, lead]).query_pairs(
        data.scenario.flocking.r2_m, output_type="ndarray"
    )
    return lead[pairs.astype(np.int64)]


def _root_path(data: RunData) -> FloatArray:
    from simfc import trajectory

    tr = trajectory.build(data.scenario.trajectory)
    ts = np.linspace(0.0, float(data.t[-1]), 400)
    return tr.sample(ts).pos


def _view(points: FloatArray, half: float | None = None) -> tuple[float, float, float, float]:
    """Square limits round ``points`` ``(m, 2)``: ``half`` wide each side, or fitted."""
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    mid = 0.5 * (lo + hi)
    if half is None:
        half = max(0.5 * float(np.max(hi - lo)) * 1.15, 10.0)
    return mid[0] - half, mid[0] + half, mid[1] - half, mid[1] + half


def draw_topology(
    ax: Axes, data: RunData, k: int, path: FloatArray | None = None, half: float | None = None
) -> None:
    """The top view of sample ``k`` on ``ax``: links, tracks, UAVs coloured by layer."""
    from matplotlib.collections import LineCollection

    h = data.hierarchy
    xy = data.pos[k, :, :2]
    x0, x1, y0, y1 = _view(xy, half)
    if path is not None:
        ax.plot(path[:, 0], path[:, 1], ls=":", color="0.55", lw=1.0, label="root path")
    first = int(np.searchsorted(data.t, data.t[k] - TRAIL_S))
    trail = data.pos[first : k + 1, :, :2]
    if len(trail) > 1:
        segs = np.swapaxes(trail, 0, 1)
        colors = [layer_color(int(layer)) for layer in h.layer]
        ax.add_collection(LineCollection(list(segs), colors=colors, linewidths=0.8, alpha=0.35))
    f, lead = h.pairs()
    if len(f):
        lf = np.stack([xy[f], xy[lead]], axis=1)
        ax.add_collection(
            LineCollection(list(lf), colors="0.25", linewidths=1.0, label="L-F link", zorder=2)
        )
    bb = backbone_links(data, k)
    if len(bb):
        segs_bb = np.stack([xy[bb[:, 0]], xy[bb[:, 1]]], axis=1)
        ax.add_collection(
            LineCollection(
                list(segs_bb),
                colors=layer_color(1),
                linewidths=1.6,
                linestyles="--",
                label="backbone link (< r2)",
                zorder=2,
            )
        )
    for layer in range(1, h.depth + 1):
        sel = (h.layer == layer) & (np.arange(h.n) != h.root)
        ax.scatter(
            xy[sel, 0],
            xy[sel, 1],
            s=36,
            color=layer_color(layer),
            edgecolors="black",
            linewidths=0.5,
            zorder=3,
            label=f"layer {layer}" + (" (backbone)" if layer == 1 else ""),
        )
    ax.scatter(
        xy[h.root, 0],
        xy[h.root, 1],
        s=160,
        marker="*",
        color=layer_color(1),
        edgecolors="black",
        linewidths=0.6,
        zorder=4,
        label="root",
    )
    if h.n <= MAX_LABELS:
        for i, uid in enumerate(h.ids):
            ax.annotate(uid, xy[i], xytext=(4, 4), textcoords="offset points", fontsize=7, zorder=5)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(f"t = {data.t[k]:.0f} s", fontsize=10)
    ax.set_xlabel("east (m)")
    ax.grid(True, lw=0.3, alpha=0.5)


def _title(data: RunData) -> str:
    m = data.metrics
    name = m.get("scenario", data.scenario.scenario.name)
    return (
        f"{name}: {m.get('controller', data.scenario.flocking.controller)}, "
        f"{data.hierarchy.n} UAVs, seed {m.get('seed', data.scenario.scenario.seed)}"
    )


def _require_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise InputError(
            "plots", "need matplotlib; install it with: pip install 'simfc[plots]'"
        ) from None


def _figure(size: tuple[float, float], dpi: int) -> Figure:
    _require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def snapshots_figure(data: RunData, times: list[float] | None = None) -> Figure:
    """Figs. 4/5: the topology at four instants (or at ``times``), side by side."""
    idx = snapshot_indices(data, 4, times)
    fig = _figure(SNAPSHOT_SIZE_IN, DPI)
    axes = fig.subplots(1, len(idx), squeeze=False)[0]
    path = _root_path(data)
    for ax, k in zip(axes, idx, strict=True):
        draw_topology(ax, data, k, path)
    axes[0].set_ylabel("north (m)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.suptitle(_title(data), fontsize=11)
    fig.subplots_adjust(left=0.05, right=0.99, top=0.86, bottom=0.2, wspace=0.25)
    return fig


def nearest_distances(data: RunData) -> FloatArray:
    """Each UAV's distance to its nearest other UAV at every sample ``(K, n)`` (m)."""
    out = np.full((len(data.t), data.hierarchy.n), np.inf)
    if data.hierarchy.n < 2:
        return out
    for k in range(len(data.t)):
        d, _ = cKDTree(data.pos[k]).query(data.pos[k], k=2)
        out[k] = d[:, 1]
    return out


def distances_figure(data: RunData) -> Figure:
    """Every L-F pair's distance over time in the ``[r1, r2]`` band; nearest neighbours vs r1."""
    h = data.hierarchy
    r1, r2 = data.scenario.flocking.r1_m, data.scenario.flocking.r2_m
    fig = _figure(DISTANCES_SIZE_IN, DPI)
    top, bottom = fig.subplots(2, 1, sharex=True)
    f, lead = h.pairs()
    d = np.linalg.norm(data.pos[:, f] - data.pos[:, lead], axis=2)
    top.axhspan(r1, r2, color="#009E73", alpha=0.12, label="[r1, r2]")
    for y in (r1, r2):
        top.axhline(y, color="#009E73", lw=0.8)
    many = len(f) > MAX_LEGEND
    for p in range(len(f)):
        color = layer_color(int(h.layer[f[p]])) if many else _cycle(p)
        label = None if many else f"{h.ids[f[p]]}-{h.ids[lead[p]]}"
        top.plot(data.t, d[:, p], lw=0.6 if many else 1.2, color=color, alpha=0.85, label=label)
    top.set_ylabel("follower-leader distance (m)")
    top.set_ylim(0.0, max(r2 * 1.1, float(np.nanmax(d)) * 1.05 if d.size else r2 * 1.1))
    top.legend(fontsize=7, ncol=5, loc="upper right")
    top.grid(True, lw=0.3, alpha=0.5)
    top.set_title(_title(data), fontsize=11)
    near = nearest_distances(data)
    many = h.n > MAX_LEGEND
    for i in range(h.n):
        color = layer_color(int(h.layer[i])) if many else _cycle(i)
        label = None if many else h.ids[i]
        bottom.plot(data.t, near[:, i], lw=0.8, color=color, alpha=0.85, label=label)
    bottom.axhspan(0.0, r1, color="#D55E00", alpha=0.15, label="closer than r1 (collision)")
    bottom.set_ylim(0.0, max(3.0 * r1, float(np.max(near[np.isfinite(near)], initial=0.0)) * 1.05))
    bottom.set_ylabel("nearest neighbour (m)")
    bottom.set_xlabel("time (s)")
    bottom.legend(fontsize=7, ncol=5, loc="upper right")
    bottom.grid(True, lw=0.3, alpha=0.5)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.94, bottom=0.08, hspace=0.08)
    return fig


def plot_run(
    run_dir: str | Path, out_dir: str | Path | None = None, times: list[float] | None = None
) -> list[Path]:
    """Write ``snapshots.png`` and ``distances.png`` of a run into ``out_dir`` (default: the run).

    Returns the paths written.
    """
    data = load_run(run_dir)
    out = Path(out_dir) if out_dir is not None else Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in (
        ("snapshots.png", snapshots_figure(data, times)),
        ("distances.png", distances_figure(data)),
    ):
        fig.savefig(out / name, dpi=DPI)
        written.append(out / name)
    return written


def animation_frames(data: RunData, max_frames: int) -> list[int]:
    """The sample indices an animation shows: every sample, thinned to ``max_frames``."""
    k = len(data.t)
    if k <= max_frames:
        return list(range(k))
    return sorted({int(x) for x in np.rint(np.linspace(0, k - 1, max_frames))})


def animate(
    run_dir: str | Path, out_gif: str | Path | None = None, fps: int = 10, max_frames: int = 100
) -> Path:
    """Write a GIF of the run's top view (default ``RUN_DIR/animation.gif``); returns its path.

    One frame per recorded sample (thinned to ``max_frames``), ``fps`` frames per second; the
    view is a square of fixed size that follows the swarm.
    """
    _require_matplotlib()
    from matplotlib.animation import FuncAnimation, PillowWriter

    data = load_run(run_dir)
    out = Path(out_gif) if out_gif is not None else Path(run_dir) / "animation.gif"
    out.parent.mkdir(parents=True, exist_ok=True)
    frames = animation_frames(data, max_frames)
    xy = data.pos[:, :, :2]
    span = np.nanmax(xy, axis=1) - np.nanmin(xy, axis=1)
    half = max(0.5 * float(np.nanmax(span)) * 1.15, 10.0)
    path = _root_path(data)
    fig = _figure(ANIMATION_SIZE_IN, ANIMATION_DPI)
    ax = fig.add_subplot()
    fig.subplots_adjust(left=0.12, right=0.97, top=0.9, bottom=0.1)

    def draw(k: int) -> list[Any]:
        ax.clear()
        draw_topology(ax, data, k, path, half)
        ax.set_ylabel("north (m)")
        ax.set_title(f"{_title(data)}\nt = {data.t[k]:.0f} s", fontsize=9)
        ax.legend(fontsize=6, loc="upper left", framealpha=0.7)
        return []

    anim = FuncAnimation(fig, draw, frames=frames, blit=False, repeat=False)
    anim.save(str(out), writer=PillowWriter(fps=fps), dpi=ANIMATION_DPI)
    return out


# --------------------------------------------------------------------------- command line


def add_plot_commands(subparsers: Any) -> None:
    """Add ``plot`` and ``animate`` to ``simfc``'s subparsers (``func`` is set on each)."""
    p = subparsers.add_parser(
        "plot", help="draw a run's topology snapshots (Figs. 4/5) and distances as PNG"
    )
    p.add_argument("run_dir", type=Path, help="a folder written by simfc run")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: the run folder)")
    p.add_argument(
        "--times",
        type=float,
        nargs="+",
        default=None,
        metavar="T",
        help="snapshot instants in seconds (default: four, evenly spread)",
    )
    p.set_defaults(func=cmd_plot)
    a = subparsers.add_parser("animate", help="write a GIF of a run's top view")
    a.add_argument("run_dir", type=Path, help="a folder written by simfc run")
    a.add_argument(
        "--out", type=Path, default=None, help="the GIF (default: RUN_DIR/animation.gif)"
    )
    a.add_argument("--fps", type=positive_int, default=10, help="frames per second")
    a.add_argument(
        "--max-frames", type=positive_int, default=100, help="thin the samples to this many"
    )
    a.set_defaults(func=cmd_animate)


def cmd_plot(args: argparse.Namespace) -> int:
    """``simfc plot RUN_DIR [--out DIR] [--times T ...]``."""
    for path in plot_run(args.run_dir, args.out, args.times):
        print(path)
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    """``simfc animate RUN_DIR [--out FILE.gif]``."""
    print(animate(args.run_dir, args.out, fps=args.fps, max_frames=args.max_frames))
    return 0

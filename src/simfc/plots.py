"""Figures of one flight: topology snapshots (paper Figs. 4 and 5), distances, an animated GIF.

Every figure is drawn from a simulation run folder (``simfc run``) or a field flight folder
(``simfc swarm up``), read by :func:`simfc.replay.load_run`. Figures are drawn on matplotlib
:class:`~matplotlib.figure.Figure` objects with the Agg canvas, never through ``pyplot``, so
nothing needs a display and no global state is touched; matplotlib (the ``plots`` extra) is
imported only when a figure is drawn.

The figures are sized for a two-column paper (IEEE: 3.5 in a column, 7.16 in the page) with
8 pt text at that size, and written as PNG (300 dpi), SVG and PDF:

- :func:`snapshots_figure`: the swarm from above at four instants, page width. Every panel has
  the same extent (width and height in metres, the largest the instants need): the swarm flies
  a kilometre or more, so one set of absolute limits would shrink it to a dot, and a common
  scale is what makes the formations comparable; each panel is centred on the swarm and its
  axes keep the absolute east/north coordinates. UAVs coloured by layer (the root a star), L-F
  links (each UAV to its leader) solid, backbone links (layer-1 pairs within r2, the 2.4 GHz ad
  hoc network) dashed, the last seconds of each UAV's track, the root's planned path; one legend
  for all panels names every one of them.
- :func:`distances_figure`: column width. Follower-leader distances against the band
  ``[r1, r2]`` of eq. (1), and each UAV's distance to its nearest neighbour against r1, as the
  mean and the min-max band over the UAVs of each layer (every pair's line only on request,
  ``all_lines``).
- :func:`animate`: the top view as a GIF at slide size (1280 x 720 px), the legend beside the
  view, never over it; the view follows the swarm at a fixed scale.

``simfc plot DIR`` and ``simfc animate DIR`` (:func:`add_plot_commands`) write them.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from simfc.errors import InputError, path_arg, positive_int
from simfc.replay import RunData, load_run

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = NDArray[np.float64]

__all__ = ["RunData", "animate", "distances_figure", "load_run", "plot_run", "snapshots_figure"]

# layer colours (layer 1 first), colour-blind-safe (Okabe-Ito); repeated past the last
LAYER_COLORS = ("#D55E00", "#0072B2", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")
COLUMN_IN = 3.5  # one column of a two-column paper (IEEE)
PAGE_IN = 7.16  # the page width
SNAPSHOT_SIZE_IN = (PAGE_IN, 2.75)
DISTANCES_SIZE_IN = (COLUMN_IN, 4.6)
ANIMATION_SIZE_IN = (12.8, 7.2)  # 1280 x 720 px at ANIMATION_DPI: a 16:9 slide
DPI = 300
ANIMATION_DPI = 100
FORMATS = ("png", "svg", "pdf")
TRAIL_S = 10.0
MAX_LABELS = 12  # UAV ids are written next to the dots for swarms up to this size
BAND_ALPHA = 0.25
ANNULUS_COLOR = "#009E73"
COLLISION_COLOR = "#D55E00"
PAPER_RC = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "font.family": "DejaVu Sans",
    "svg.fonttype": "none",  # SVG text stays text
    "pdf.fonttype": 42,  # TrueType in the PDF, as journals ask
    "axes.linewidth": 0.6,
}
SLIDE_RC = {**PAPER_RC, "font.size": 14, "axes.titlesize": 15, "axes.labelsize": 14,
            "xtick.labelsize": 12, "ytick.labelsize": 12, "legend.fontsize": 13}  # fmt: skip


def layer_color(layer: int) -> str:
    """The colour of ``layer`` (1 is the backbone)."""
    return LAYER_COLORS[(layer - 1) % len(LAYER_COLORS)]


@contextmanager
def _style(rc: dict[str, Any]) -> Iterator[None]:
    _require_matplotlib()
    import matplotlib as mpl

    with mpl.rc_context(rc):  # type: ignore[arg-type]
        yield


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


def common_half_width(data: RunData, idx: list[int]) -> float:
    """Half the side of the one square extent every snapshot shares (m): the largest half-span
    of the swarm at the instants ``idx``, plus a margin for the trails."""
    xy = data.pos[idx, :, :2]
    span = np.nanmax(xy, axis=1) - np.nanmin(xy, axis=1)
    return max(0.5 * float(np.nanmax(span)) * 1.15 + 5.0, 10.0)


def view_limits(points: FloatArray, half: float) -> tuple[float, float, float, float]:
    """The square ``(x0, x1, y0, y1)``, ``half`` each side of the centre of ``points``."""
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    mid = 0.5 * (lo + hi)
    return mid[0] - half, mid[0] + half, mid[1] - half, mid[1] + half


def _sizes(n: int, slide: bool) -> dict[str, float]:
    """Marker sizes and line widths that keep a big swarm readable."""
    crowd = min(1.0, (12.0 / max(n, 1)) ** 0.5)  # 9 UAVs: full size; 51: half; 500: 0.15
    scale = 2.2 if slide else 1.0
    return {
        "dot": scale * max(3.0, 16.0 * crowd),
        "star": scale * max(30.0, 70.0 * crowd),
        "lf": (1.4 if slide else 0.6) * max(0.6, crowd),
        "bb": 2.2 if slide else 1.0,
        "trail": (1.2 if slide else 0.5) * max(0.5, crowd),
        "edge": 0.4 if n <= 30 else 0.2,
    }


def legend_handles(data: RunData, slide: bool = False) -> list[Any]:
    """One handle per kind of mark in a top view: path, track, links, each layer, the root."""
    from matplotlib.lines import Line2D

    h = data.hierarchy
    z = _sizes(h.n, slide)
    dot = (z["dot"] ** 0.5) * 1.2
    handles: list[Any] = [
        Line2D([], [], ls=":", color="0.45", lw=z["bb"], label="root path (planned)"),
        Line2D(
            [], [], color="0.5", lw=z["trail"] * 2, alpha=0.6, label=f"track, last {TRAIL_S:.0f} s"
        ),
        Line2D([], [], color="0.25", lw=z["lf"] * 1.5, label="follower-leader link"),
        Line2D([], [], color=layer_color(1), lw=z["bb"], ls="--", label="backbone link (< r2)"),
    ]
    for layer in range(1, h.depth + 1):
        name = f"layer {layer}" + (" (backbone)" if layer == 1 else "")
        handles.append(
            Line2D([], [], ls="", marker="o", ms=dot, color=layer_color(layer),
                   markeredgecolor="black", markeredgewidth=0.4, label=name)
        )  # fmt: skip
    handles.append(
        Line2D([], [], ls="", marker="*", ms=dot * 1.7, color=layer_color(1),
               markeredgecolor="black", markeredgewidth=0.4, label="root")
    )  # fmt: skip
    return handles


def draw_topology(
    ax: Axes,
    data: RunData,
    k: int,
    path: FloatArray | None = None,
    half: float | None = None,
    slide: bool = False,
) -> None:
    """The top view of sample ``k`` on ``ax``: links, tracks, UAVs coloured by layer.

    ``half``: half the side of the square view (m), centred on the swarm; default: fitted.
    """
    from matplotlib.collections import LineCollection

    h = data.hierarchy
    z = _sizes(h.n, slide)
    xy = data.pos[k, :, :2]
    if half is None:
        half = common_half_width(data, [k])
    x0, x1, y0, y1 = view_limits(xy, half)
    if path is not None:
        ax.plot(path[:, 0], path[:, 1], ls=":", color="0.45", lw=z["bb"], zorder=1)
    first = int(np.searchsorted(data.t, data.t[k] - TRAIL_S))
    trail = data.pos[first : k + 1, :, :2]
    if len(trail) > 1:
        segs = np.swapaxes(trail, 0, 1)
        colors = [layer_color(int(layer)) for layer in h.layer]
        ax.add_collection(
            LineCollection(list(segs), colors=colors, linewidths=z["trail"], alpha=0.35, zorder=1)
        )
    f, lead = h.pairs()
    if len(f):
        lf = np.stack([xy[f], xy[lead]], axis=1)
        ax.add_collection(LineCollection(list(lf), colors="0.25", linewidths=z["lf"], zorder=2))
    bb = backbone_links(data, k)
    if len(bb):
        segs_bb = np.stack([xy[bb[:, 0]], xy[bb[:, 1]]], axis=1)
        ax.add_collection(
            LineCollection(
                list(segs_bb), colors=layer_color(1), linewidths=z["bb"], linestyles="--", zorder=2
            )
        )
    for layer in range(1, h.depth + 1):
        sel = (h.layer == layer) & (np.arange(h.n) != h.root)
        ax.scatter(
            xy[sel, 0], xy[sel, 1], s=z["dot"], color=layer_color(layer),
            edgecolors="black", linewidths=z["edge"], zorder=3,
        )  # fmt: skip
    ax.scatter(
        xy[h.root, 0], xy[h.root, 1], s=z["star"], marker="*", color=layer_color(1),
        edgecolors="black", linewidths=0.5, zorder=4,
    )  # fmt: skip
    if h.n <= MAX_LABELS:
        for i, uid in enumerate(h.ids):
            ax.annotate(uid, xy[i], xytext=(3, 3), textcoords="offset points",
                        fontsize="x-small", zorder=5)  # fmt: skip
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(f"t = {data.t[k]:.0f} s")
    ax.set_xlabel("east (m)")
    ax.grid(True, lw=0.3, alpha=0.5)


def _title(data: RunData) -> str:
    m = data.metrics
    name = m.get("scenario", data.scenario.scenario.name)
    field = " (field flight)" if data.kind == "field" else ""
    return (
        f"{name}{field}: {m.get('controller', data.scenario.flocking.controller)}, "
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
    """Figs. 4/5: the topology at four instants (or at ``times``), side by side, one extent."""
    idx = snapshot_indices(data, 4, times)
    half = common_half_width(data, idx)
    with _style(PAPER_RC):
        fig = _figure(SNAPSHOT_SIZE_IN, DPI)
        axes = fig.subplots(1, len(idx), squeeze=False)[0]
        path = _root_path(data)
        for ax, k in zip(axes, idx, strict=True):
            draw_topology(ax, data, k, path, half)
        axes[0].set_ylabel("north (m)")
        handles = legend_handles(data)
        fig.legend(handles=handles, loc="lower center", ncol=(len(handles) + 1) // 2,
                   frameon=False, handlelength=2.2, columnspacing=1.2)  # fmt: skip
        side = f"{2 * half:.0f} m"
        fig.suptitle(
            f"{_title(data)}; every panel {side} x {side}, centred on the swarm", fontsize="medium"
        )
        fig.subplots_adjust(left=0.075, right=0.99, top=0.84, bottom=0.27, wspace=0.35)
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


def layer_bands(values: FloatArray, layers: NDArray[np.int64]) -> dict[int, FloatArray]:
    """Per layer, ``(3, K)``: the mean, min and max over the columns of ``values`` ``(K, m)``
    whose ``layers`` entry is that layer."""
    out = {}
    for layer in np.unique(layers).tolist():
        v = values[:, layers == layer]
        out[int(layer)] = np.stack([v.mean(axis=1), v.min(axis=1), v.max(axis=1)])
    return out


def _draw_bands(ax: Axes, t: FloatArray, bands: dict[int, FloatArray]) -> None:
    for layer, (mean, lo, hi) in bands.items():
        c = layer_color(layer)
        ax.fill_between(t, lo, hi, color=c, alpha=BAND_ALPHA, lw=0)
        for edge in (lo, hi):
            ax.plot(t, edge, color=c, lw=0.4, alpha=0.8)
        ax.plot(t, mean, color=c, lw=1.2)


def _band_legend(data: RunData) -> tuple[list[Any], list[str]]:
    """Handles and labels of the distance figure: the two bands, and each layer's (band, line)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [
        Patch(color=ANNULUS_COLOR, alpha=0.15),
        Patch(color=COLLISION_COLOR, alpha=0.2),
    ]
    labels = ["[r1, r2] (top)", "closer than r1 (bottom)"]
    for layer in range(1, data.hierarchy.depth + 1):
        c = layer_color(layer)
        handles.append((Patch(color=c, alpha=BAND_ALPHA, lw=0), Line2D([], [], color=c, lw=1.2)))
        labels.append(f"layer {layer}" + (" (backbone)" if layer == 1 else ""))
    return handles, labels


def distances_figure(data: RunData, all_lines: bool = False) -> Figure:
    """L-F distances in the ``[r1, r2]`` band and nearest neighbours against r1, per layer.

    Each layer's UAVs (top: followers, their distance to their leader, so layer 1 is the
    backbone leaders to the root; bottom: every UAV's distance to its nearest neighbour) as a
    mean line over a min-max band; ``all_lines`` adds every pair's own line.
    """
    from matplotlib.legend_handler import HandlerTuple

    h = data.hierarchy
    r1, r2 = data.scenario.flocking.r1_m, data.scenario.flocking.r2_m
    f, lead = h.pairs()
    d = np.linalg.norm(data.pos[:, f] - data.pos[:, lead], axis=2)
    near = nearest_distances(data)
    with _style(PAPER_RC):
        fig = _figure(DISTANCES_SIZE_IN, DPI)
        top, bottom = fig.subplots(2, 1, sharex=True)
        top.axhspan(r1, r2, color=ANNULUS_COLOR, alpha=0.1, lw=0)
        for y in (r1, r2):
            top.axhline(y, color=ANNULUS_COLOR, lw=0.6)
        if len(f):
            _draw_bands(top, data.t, layer_bands(d, h.layer[f]))
        if all_lines:
            for p in range(len(f)):
                top.plot(data.t, d[:, p], lw=0.4, alpha=0.7, color=layer_color(int(h.layer[f[p]])))
        top.set_ylabel("distance to leader (m)")
        top.set_ylim(0.0, max(r2 * 1.1, float(np.nanmax(d)) * 1.05 if d.size else r2 * 1.1))
        top.grid(True, lw=0.3, alpha=0.5)
        top.set_title(_title(data))
        bottom.axhspan(0.0, r1, color=COLLISION_COLOR, alpha=0.15, lw=0)
        finite = np.where(np.isfinite(near), near, np.nan)
        _draw_bands(bottom, data.t, layer_bands(finite, h.layer))
        if all_lines:
            for i in range(h.n):
                bottom.plot(data.t, finite[:, i], lw=0.4, alpha=0.7,
                            color=layer_color(int(h.layer[i])))  # fmt: skip
        top_y = float(np.nanmax(finite)) if np.isfinite(finite).any() else 0.0
        bottom.set_ylim(0.0, max(3.0 * r1, top_y * 1.05))
        bottom.set_ylabel("to nearest UAV (m)")
        bottom.set_xlabel("time (s)")
        bottom.grid(True, lw=0.3, alpha=0.5)
        handles, labels = _band_legend(data)
        fig.legend(
            handles,
            labels,
            handler_map={tuple: HandlerTuple(ndivide=1, pad=0.0)},
            loc="lower center",
            ncol=2,
            frameon=False,
            title="per layer: mean (line), min to max (band)"
            + ("; thin: every UAV" if all_lines else ""),
            title_fontsize="small",
        )
        fig.subplots_adjust(left=0.15, right=0.97, top=0.94, bottom=0.22, hspace=0.12)
    return fig


def _save(fig: Figure, stem: Path, formats: tuple[str, ...]) -> list[Path]:
    out = []
    with _style(PAPER_RC):
        for fmt in formats:
            path = stem.with_suffix(f".{fmt}")
            fig.savefig(path, dpi=DPI, format=fmt, metadata={"Software": None} if fmt == "png"
                        else None)  # fmt: skip
            out.append(path)
    return out


def plot_run(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    times: list[float] | None = None,
    formats: tuple[str, ...] = FORMATS,
    all_lines: bool = False,
) -> list[Path]:
    """Write ``snapshots`` and ``distances`` of a run or flight in ``formats`` into ``out_dir``
    (default: the folder read). Returns the paths written.

    Raises:
        InputError: not a run or flight folder, an unknown format, or a time outside the
            run's samples.
    """
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise InputError("--format", f"{bad[0] if bad else 'none'!r}: use {', '.join(FORMATS)}")
    data = load_run(run_dir)
    if times and len(data.t):
        # the nearest sample to each time: within the samples, half an interval either side
        half = float(np.diff(data.t).min()) / 2.0 if len(data.t) > 1 else 0.0
        lo, hi = float(data.t[0]), float(data.t[-1])
        for x in times:
            if not (lo - half <= x <= hi + half):  # (NaN too)
                raise InputError("--times", f"{x:g} s is not within the run ({lo:g} to {hi:g} s)")
    out = Path(out_dir) if out_dir is not None else data.path
    out.mkdir(parents=True, exist_ok=True)
    written = []
    written += _save(snapshots_figure(data, times), out / "snapshots", formats)
    written += _save(distances_figure(data, all_lines), out / "distances", formats)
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
    """Write a GIF of the top view (default ``DIR/animation.gif``); returns its path.

    One frame per recorded sample (thinned to ``max_frames``), ``fps`` frames per second, at
    slide size (1280 x 720 px); the view is a square of fixed size that follows the swarm and
    the legend stands beside it.
    """
    _require_matplotlib()
    from matplotlib.animation import FuncAnimation, PillowWriter

    data = load_run(run_dir)
    out = Path(out_gif) if out_gif is not None else data.path / "animation.gif"
    out.parent.mkdir(parents=True, exist_ok=True)
    frames = animation_frames(data, max_frames)
    half = common_half_width(data, list(range(len(data.t))))
    path = _root_path(data)
    with _style(SLIDE_RC):
        fig = _figure(ANIMATION_SIZE_IN, ANIMATION_DPI)
        ax = fig.add_axes((0.06, 0.08, 0.52, 0.86))
        fig.legend(handles=legend_handles(data, slide=True), loc="center left",
                   bbox_to_anchor=(0.62, 0.5), frameon=False)  # fmt: skip
        fig.text(0.62, 0.92, _title(data), fontsize="large", va="top")

        def draw(k: int) -> list[Any]:
            ax.clear()
            draw_topology(ax, data, k, path, half, slide=True)
            ax.set_ylabel("north (m)")
            return []

        anim = FuncAnimation(fig, draw, frames=frames, blit=False, repeat=False)
        anim.save(str(out), writer=PillowWriter(fps=fps), dpi=ANIMATION_DPI)
    return out


# --------------------------------------------------------------------------- command line


def add_plot_commands(subparsers: Any) -> None:
    """Add ``plot`` and ``animate`` to ``simfc``'s subparsers (``func`` is set on each)."""
    what = "a folder written by simfc run, or a field flight folder (simfc swarm up)"
    p = subparsers.add_parser(
        "plot", help="draw the topology snapshots (Figs. 4/5) and distances (PNG, SVG, PDF)"
    )
    p.add_argument("run_dir", type=Path, help=what)
    p.add_argument(
        "--out", type=path_arg, default=None, help="output folder (default: the run folder)"
    )
    p.add_argument(
        "--times",
        type=float,
        nargs="+",
        default=None,
        metavar="T",
        help="snapshot instants in seconds (default: four, evenly spread)",
    )
    p.add_argument(
        "--format",
        default=",".join(FORMATS),
        help=f"comma-separated file formats (default {','.join(FORMATS)})",
    )
    p.add_argument(
        "--all-lines",
        action="store_true",
        help="draw every pair's distance, not only each layer's mean and band",
    )
    p.set_defaults(func=cmd_plot)
    a = subparsers.add_parser("animate", help="write a GIF of the top view (slide size)")
    a.add_argument("run_dir", type=Path, help=what)
    a.add_argument(
        "--out", type=path_arg, default=None, help="the GIF (default: RUN_DIR/animation.gif)"
    )
    a.add_argument("--fps", type=positive_int, default=10, help="frames per second")
    a.add_argument(
        "--max-frames", type=positive_int, default=100, help="thin the samples to this many"
    )
    a.set_defaults(func=cmd_animate)


def cmd_plot(args: argparse.Namespace) -> int:
    """``simfc plot DIR [--out DIR] [--times T ...] [--format png,svg,pdf] [--all-lines]``."""
    formats = tuple(f.strip().lower() for f in args.format.split(",") if f.strip())
    for path in plot_run(args.run_dir, args.out, args.times, formats, args.all_lines):
        print(path)
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    """``simfc animate DIR [--out FILE.gif]``."""
    print(animate(args.run_dir, args.out, fps=args.fps, max_frames=args.max_frames))
    return 0

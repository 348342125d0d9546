"""Figures: snapshots and distances PNGs and the GIF are written, sized, and show the swarm."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from PIL import Image

from replay_helpers import write_flight_logs
from simfc import plots, scenario, simulate, write_run
from simfc.errors import InputError

DURATION_S = 20.0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 6-UAV, 20 s run of the line scenario, written as ``simfc run`` writes it."""
    sc = scenario.load(
        "line",
        [
            "swarm.shape=[2, 2]",
            f"scenario.duration_s={DURATION_S}",
            'sensing.mode="ideal"',
            'network.backend="ideal"',
        ],
    )
    return write_run(tmp_path_factory.mktemp("plots") / "run", simulate(sc))


def rgb(path: Path, frame: int = 0) -> np.ndarray:
    with Image.open(path) as im:
        im.seek(frame)
        return np.asarray(im.convert("RGB"), dtype=np.int64)


def color_pixels(img: np.ndarray, hex_color: str, tol: int = 30) -> int:
    """How many pixels are within ``tol`` (per channel) of ``hex_color``."""
    c = np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)])
    return int(np.sum(np.all(np.abs(img - c) <= tol, axis=-1)))


def test_load_run_rebuilds_samples_in_hierarchy_order(run_dir: Path) -> None:
    data = plots.load_run(run_dir)
    n = data.hierarchy.n
    assert n == 6
    assert data.pos.shape == data.vel.shape == (len(data.t), n, 3)
    assert len(data.t) == int(DURATION_S) + 1  # one sample a second, both ends
    assert not np.isnan(data.pos).any()
    table = pq.read_table(run_dir / "trajectory.parquet").to_pylist()
    row = next(r for r in table if r["id"] == "F21" and r["t"] == data.t[5])
    k = data.hierarchy.index("F21")
    np.testing.assert_array_equal(data.pos[5, k], [row["x"], row["y"], row["z"]])
    assert data.metrics["n_uavs"] == 6


def test_load_run_refuses_a_folder_that_is_not_a_run(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not a run folder"):
        plots.load_run(tmp_path)


def test_snapshot_instants() -> None:
    class Fake:
        t = np.arange(0.0, 101.0)

    fake = Fake()
    assert plots.snapshot_indices(fake, 4) == [0, 33, 67, 100]  # type: ignore[arg-type]
    assert plots.snapshot_indices(fake, 4, [10.2, 50.0]) == [10, 50]  # type: ignore[arg-type]


def test_backbone_links_are_layer_1_pairs_within_r2(run_dir: Path) -> None:
    data = plots.load_run(run_dir)
    links = plots.backbone_links(data, 0)
    assert len(links) == 1  # the two backbone leaders, 40 m apart
    assert all(data.hierarchy.layer[i] == 1 for i in links.ravel())


def test_plot_writes_snapshots_and_distances(run_dir: Path, tmp_path: Path) -> None:
    written = plots.plot_run(run_dir, tmp_path / "figs")
    assert [p.name for p in written] == [
        "snapshots.png", "snapshots.svg", "snapshots.pdf",
        "distances.png", "distances.svg", "distances.pdf",
    ]  # fmt: skip
    sizes = {
        "snapshots.png": tuple(round(x * plots.DPI) for x in plots.SNAPSHOT_SIZE_IN),
        "distances.png": tuple(round(x * plots.DPI) for x in plots.DISTANCES_SIZE_IN),
    }
    for path in written:
        assert path.stat().st_size > 10_000
        if path.suffix == ".pdf":
            assert path.read_bytes()[:5] == b"%PDF-"
            continue
        if path.suffix == ".svg":
            import xml.etree.ElementTree as ET

            root = ET.parse(path).getroot()
            assert root.tag.endswith("svg")
            want = "east (m)" if path.stem == "snapshots" else "time (s)"
            assert want in path.read_text()  # text stays text (svg.fonttype none)
            continue
        with Image.open(path) as im:
            assert im.format == "PNG"
            assert im.size == sizes[path.name]
        img = rgb(path)
        assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # not a blank canvas
    snap = rgb(written[0])
    # both layers' UAV colours are drawn (dots, links, tracks), in every panel
    for layer in (1, 2):
        color = plots.layer_color(layer)
        assert color_pixels(snap, color) > 200
        quarters = np.array_split(snap, 4, axis=1)
        assert all(color_pixels(q, color) > 20 for q in quarters)
    dist = rgb(written[3])
    assert color_pixels(dist, "#E5F5F0", tol=10) > 10_000  # the shaded [r1, r2] band


def test_snapshot_panels_share_one_extent_and_a_full_legend(run_dir: Path) -> None:
    data = plots.load_run(run_dir)
    fig = plots.snapshots_figure(data)
    axes = fig.axes
    assert len(axes) == 4
    widths = {round(ax.get_xlim()[1] - ax.get_xlim()[0], 6) for ax in axes}
    heights = {round(ax.get_ylim()[1] - ax.get_ylim()[0], 6) for ax in axes}
    assert len(widths) == 1 and widths == heights  # one square extent for every panel
    idx = plots.snapshot_indices(data, 4)
    for ax, k in zip(axes, idx, strict=True):
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        xy = data.pos[k, :, :2]
        assert np.all((xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1))
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    for want in ("follower-leader link", "backbone link (< r2)", "root path (planned)",
                 "layer 1 (backbone)", "layer 2", "root", "track, last 10 s"):  # fmt: skip
        assert want in labels
    assert f"every panel {next(iter(widths)):.0f} m" in fig.texts[0].get_text()


def test_distance_bands_are_per_layer_mean_min_and_max() -> None:
    values = np.array([[1.0, 3.0, 10.0], [2.0, 6.0, 20.0]])
    layers = np.array([2, 2, 3])
    bands = plots.layer_bands(values, layers)
    np.testing.assert_allclose(bands[2], [[2.0, 4.0], [1.0, 2.0], [3.0, 6.0]])
    np.testing.assert_allclose(bands[3], [[10.0, 20.0]] * 3)


def test_distances_show_bands_and_every_line_only_on_request(run_dir: Path) -> None:
    data = plots.load_run(run_dir)
    lean = plots.distances_figure(data)
    full = plots.distances_figure(data, all_lines=True)
    f, _ = data.hierarchy.pairs()
    top_lean, top_full = lean.axes[0], full.axes[0]
    # per layer: a mean line and the two band edges, beside the r1/r2 lines
    assert len(top_full.lines) - len(top_lean.lines) == len(f)
    assert len(full.axes[1].lines) - len(lean.axes[1].lines) == data.hierarchy.n
    layers = len(np.unique(data.hierarchy.layer[f]))
    assert len(top_lean.lines) == 2 + 3 * layers
    assert len(top_lean.collections) == layers  # one band per layer
    labels = [t.get_text() for t in lean.legends[0].get_texts()]
    assert "layer 1 (backbone)" in labels and "layer 2" in labels
    assert all(t.get_fontsize() >= 7 for t in lean.legends[0].get_texts())  # readable at 3.5 in
    assert lean.get_size_inches()[0] == pytest.approx(3.5)


def test_plot_defaults_to_the_run_folder(run_dir: Path) -> None:
    written = plots.plot_run(run_dir)
    assert all(p.parent == run_dir for p in written)
    for p in written:
        p.unlink()


def test_animate_writes_a_gif_with_one_frame_per_sample(run_dir: Path, tmp_path: Path) -> None:
    out = plots.animate(run_dir, tmp_path / "run.gif", fps=5, max_frames=8)
    assert out == tmp_path / "run.gif"
    assert out.stat().st_size > 5_000
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == 8
        assert im.size == (1280, 720)  # a 16:9 slide
        assert im.info["duration"] == pytest.approx(200, abs=10)  # 5 frames per second
    first, last = rgb(out, 0), rgb(out, 7)
    assert not np.array_equal(first, last)  # the swarm moved
    for frame in (first, last):
        assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
        assert color_pixels(frame, plots.layer_color(1), tol=40) > 30
        assert color_pixels(frame, plots.layer_color(2), tol=40) > 30


def test_animation_frames_thin_evenly() -> None:
    class Fake:
        t = np.arange(0.0, 300.0)

    frames = plots.animation_frames(Fake(), 100)  # type: ignore[arg-type]
    assert len(frames) == 100
    assert frames[0] == 0
    assert frames[-1] == 299
    assert plots.animation_frames(Fake(), 1000) == list(range(300))  # type: ignore[arg-type]


def test_plot_commands(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="simfc")
    sub = parser.add_subparsers(dest="command", required=True)
    plots.add_plot_commands(sub)
    args = parser.parse_args(["plot", str(run_dir), "--out", str(tmp_path / "p")])
    assert args.func(args) == 0
    for name in ("snapshots", "distances"):
        assert {p.name for p in (tmp_path / "p").glob(f"{name}.*")} == {
            f"{name}.png",
            f"{name}.svg",
            f"{name}.pdf",
        }
    args = parser.parse_args(
        ["plot", str(run_dir), "--out", str(tmp_path / "q"), "--times", "5", "--format", "png"]
    )
    assert args.func(args) == 0
    assert sorted(p.name for p in (tmp_path / "q").iterdir()) == ["distances.png", "snapshots.png"]
    args = parser.parse_args(["plot", str(run_dir), "--format", "jpg"])
    with pytest.raises(InputError, match="--format"):
        args.func(args)
    for bad in ("-5", "nan", "1e9", str(DURATION_S + 5)):  # not an instant of the run
        args = parser.parse_args(
            ["plot", str(run_dir), "--out", str(tmp_path / "r"), "--times", bad]
        )
        with pytest.raises(InputError, match=r"--times: .* is not within the run"):
            args.func(args)
    assert not (tmp_path / "r").exists()
    gif = tmp_path / "a.gif"
    args = parser.parse_args(["animate", str(run_dir), "--out", str(gif), "--max-frames", "3"])
    assert args.func(args) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 3
    out = capsys.readouterr().out
    assert str(gif) in out
    args = parser.parse_args(["animate", str(tmp_path)])
    with pytest.raises(InputError, match="not a run folder"):
        args.func(args)


def test_plot_and_animate_take_a_field_flight_folder(tmp_path: Path) -> None:
    write_flight_logs(tmp_path / "flight", duration_s=12.0)
    written = plots.plot_run(tmp_path / "flight", tmp_path / "figs", formats=("png",))
    assert [p.name for p in written] == ["snapshots.png", "distances.png"]
    snap = rgb(written[0])
    assert color_pixels(snap, plots.layer_color(1)) > 200
    assert color_pixels(snap, plots.layer_color(2)) > 50
    gif = plots.animate(tmp_path / "flight", tmp_path / "f.gif", max_frames=4)
    with Image.open(gif) as im:
        assert im.n_frames == 4
    assert (
        "(field flight)"
        in plots.snapshots_figure(plots.load_run(tmp_path / "flight")).texts[0].get_text()
    )

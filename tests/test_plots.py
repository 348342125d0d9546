"""Figures: snapshots and distances PNGs and the GIF are written, sized, and show the swarm."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from PIL import Image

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
    assert [p.name for p in written] == ["snapshots.png", "distances.png"]
    sizes = {
        "snapshots.png": tuple(int(x * plots.DPI) for x in plots.SNAPSHOT_SIZE_IN),
        "distances.png": tuple(int(x * plots.DPI) for x in plots.DISTANCES_SIZE_IN),
    }
    for path in written:
        assert path.stat().st_size > 10_000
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
    dist = rgb(written[1])
    assert color_pixels(dist, "#DFF1EA", tol=12) > 10_000  # the shaded [r1, r2] band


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
        size = tuple(int(x * plots.ANIMATION_DPI) for x in plots.ANIMATION_SIZE_IN)
        assert im.size == size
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
    assert (tmp_path / "p" / "snapshots.png").is_file()
    assert (tmp_path / "p" / "distances.png").is_file()
    args = parser.parse_args(["plot", str(run_dir), "--out", str(tmp_path / "q"), "--times", "5"])
    assert args.func(args) == 0
    with Image.open(tmp_path / "q" / "snapshots.png") as im:
        assert im.size[0] > 0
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

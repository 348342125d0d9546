"""The replay viewer: the optional replay files, the page's data, the sweep index, the command,
and the page itself in a real browser (headless Chromium driven by Playwright).

The browser tests need Debian's ``chromium`` and the ``playwright`` package (``.ci/run``
installs both; Playwright never downloads a browser here). Outside CI they are skipped when
either is missing; in CI (``CI`` set) a missing browser is a failure.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from replay_helpers import write_flight_logs
from simfc import scenario, simulate, write_run
from simfc import view as viewer
from simfc.replay import load_run

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


# --------------------------------------------------------------------------- runs to look at


@pytest.fixture(scope="module")
def line_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper's line (9 UAVs, 100 s, seed 1), written as ``simfc run`` writes it."""
    return write_run(tmp_path_factory.mktemp("view") / "line", simulate(scenario.load("line")))


def positions_at(run: Path, t: float) -> dict[str, tuple[float, float, float]]:
    """``trajectory.parquet``'s positions at sample time ``t``, read independently."""
    rows = pq.read_table(run / "trajectory.parquet").to_pylist()
    return {str(r["id"]): (r["x"], r["y"], r["z"]) for r in rows if abs(r["t"] - t) < 1e-9}


@pytest.fixture(scope="module")
def collision_run(line_run: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The line run with F22 moved onto F21 (0.5 m east of it) at t = 50 s: a known collision."""
    out = tmp_path_factory.mktemp("view") / "collision"
    shutil.copytree(line_run, out)
    table = pq.read_table(out / "trajectory.parquet")
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in ("t", "x", "y", "z")}
    ids = np.asarray([str(x) for x in table.column("id").to_pylist()])
    at = np.abs(cols["t"] - 50.0) < 1e-9
    src = np.flatnonzero(at & (ids == "F21"))[0]
    dst = np.flatnonzero(at & (ids == "F22"))[0]
    x = cols["x"].copy()
    y = cols["y"].copy()
    z = cols["z"].copy()
    x[dst], y[dst], z[dst] = x[src] + 0.5, y[src], z[src]
    names = table.column_names
    arrays = [
        pa.array(x) if n == "x" else pa.array(y) if n == "y" else pa.array(z) if n == "z" else
        table.column(n)
        for n in names
    ]  # fmt: skip
    pq.write_table(pa.table(arrays, names=names), out / "trajectory.parquet")
    return out


@pytest.fixture(scope="module")
def flight_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    d = tmp_path_factory.mktemp("flight")
    _, result = write_flight_logs(d)
    return d, result


# --------------------------------------------------------------------------- replay files


def test_broadcasts_and_leader_ages_are_recorded(line_run: Path) -> None:
    metrics = json.loads((line_run / "metrics.json").read_text())
    sent = pq.read_table(line_run / "broadcasts.parquet").to_pylist()
    assert len(sent) == metrics["status_broadcasts"]
    sc = scenario.load(str(line_run / "scenario.toml"))
    T21, T22, T0 = sc.timing.T21_s, sc.timing.T22_s, sc.timing.T0_s
    for leader in ("L11", "L12", "L13"):
        times = np.array([r["t"] for r in sent if r["id"] == leader])
        assert times[0] == 0.0  # start-up broadcast (Algorithm 2 line 5)
        gaps = np.diff(times)
        assert np.all(gaps <= T22 + T0 + 1e-9)  # never longer than T22 (timers fire on a tick)
        assert np.all(gaps > 0)
        on_period = np.isclose(gaps, T22, atol=T0 + 1e-9) | np.isclose(gaps, T21, atol=T0 + 1e-9)
        copies = np.isclose(gaps, T0)  # a change's status is sent again a period later
        # mostly on T21/T22 or a change's copy; the rest are immediate changes and drifts
        assert (on_period | copies).mean() > 0.5
    assert {r["id"] for r in sent} == {"L11", "L12", "L13"}  # only the leaders
    ages = pq.read_table(line_run / "leader_age.parquet")
    assert ages.num_rows == 8 * 101  # every follower at every recorded sample
    age = ages.column("leader_age").to_numpy()
    assert np.all(age >= 0)
    assert age.max() <= T22 + 0.5  # a status at least every T22, delivered within ms
    assert age.max() >= T21  # and it does grow between statuses
    assert metrics["leader_age_max_s"] == pytest.approx(age.max(), abs=0.11)


def test_the_replay_reads_the_optional_files_back(line_run: Path) -> None:
    data = load_run(line_run)
    assert data.kind == "simulation"
    assert data.leader_age is not None
    assert np.isnan(data.leader_age[:, data.hierarchy.root]).all()
    rows = pq.read_table(line_run / "leader_age.parquet").to_pylist()
    row = next(r for r in rows if r["id"] == "F31" and r["t"] == 42.0)
    assert data.leader_age[42, data.hierarchy.index("F31")] == row["leader_age"]
    sent = pq.read_table(line_run / "broadcasts.parquet").to_pylist()
    assert [data.hierarchy.ids[i] for i in data.broadcast_uav] == [r["id"] for r in sent]


def test_a_run_folder_without_the_optional_files_still_replays(
    line_run: Path, tmp_path: Path
) -> None:
    old = tmp_path / "old"
    shutil.copytree(line_run, old)
    (old / "broadcasts.parquet").unlink()
    (old / "leader_age.parquet").unlink()
    data = load_run(old)
    assert data.leader_age is None and len(data.broadcast_t) == 0
    payload = viewer.page_data(data)
    assert payload["age"] is None and payload["broadcast_t"] == []


def test_a_field_flight_replays_on_the_common_clock(flight_dir: tuple[Path, Any]) -> None:
    d, result = flight_dir
    data = load_run(d)
    assert data.kind == "field"
    tr = result.trajectory
    k = int(np.argmin(np.abs(data.t - 7.0)))
    for uid in ("L11", "F21"):
        sel = (tr["id"] == uid) & np.isclose(tr["t"], data.t[k])
        want = np.array([tr["x"][sel][0], tr["y"][sel][0], tr["z"][sel][0]])
        np.testing.assert_allclose(data.pos[k, data.hierarchy.index(uid)], want, atol=1e-6)
    assert data.leader_age is not None
    follower = data.hierarchy.index("F21")
    assert np.nanmax(np.abs(data.leader_age[:, follower] - 0.25)) == 0.0
    np.testing.assert_allclose(
        np.sort(data.broadcast_t), np.sort(result.broadcasts["t"]), atol=1e-9
    )


# --------------------------------------------------------------------------- the page's data


def _decode(b64: str, shape: tuple[int, ...]) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype="<f4").reshape(shape)


def test_page_data_carries_the_positions(line_run: Path) -> None:
    data = load_run(line_run)
    payload = viewer.page_data(data)
    pos = _decode(payload["pos"], (len(payload["t"]), data.hierarchy.n, 3))
    np.testing.assert_allclose(pos, data.pos, rtol=1e-6, atol=1e-3)  # float32
    assert payload["ids"] == list(data.hierarchy.ids)
    assert payload["stride"] == 1


def test_samples_are_thinned_evenly_past_the_budget(line_run: Path) -> None:
    data = load_run(line_run)  # 101 samples x 9 UAVs
    payload = viewer.page_data(data, max_points=9 * 30)
    assert payload["stride"] == 4  # ceil(909 / 270)
    kept = np.asarray(payload["t"])
    assert kept[0] == 0.0 and kept[-1] == 100.0  # the last sample is always kept
    np.testing.assert_allclose(np.diff(kept[:-1]), 4.0)
    assert len(kept) * 9 <= 9 * 30 + 9


def test_close_pairs_and_outside_counts_match_brute_force(collision_run: Path) -> None:
    data = load_run(collision_run)
    r1 = data.scenario.flocking.r1_m
    k, i, j = viewer.close_pairs(data.pos, r1)
    n = data.hierarchy.n
    want = []
    for s in range(len(data.t)):
        for a in range(n):
            for b in range(a + 1, n):
                if np.linalg.norm(data.pos[s, a] - data.pos[s, b]) < r1:
                    want.append((s, a, b))
    assert sorted(zip(k.tolist(), i.tolist(), j.tolist(), strict=True)) == want
    ids = data.hierarchy.ids
    assert [(data.t[s], {ids[a], ids[b]}) for s, a, b in want] == [(50.0, {"F21", "F22"})]
    f, lead = data.hierarchy.pairs()
    r2 = data.scenario.flocking.r2_m
    counts = viewer.outside_counts(data, np.arange(len(data.t)))
    for s in (0, 50, 77):
        d = [np.linalg.norm(data.pos[s, a] - data.pos[s, b]) for a, b in zip(f, lead, strict=True)]
        assert counts[s] == sum(1 for x in d if x < r1 or x > r2)


def test_the_page_is_self_contained(line_run: Path, tmp_path: Path) -> None:
    out = viewer.write_view(line_run, tmp_path / "v.html")
    text = out.read_text()
    assert "plotly.js v" in text[:100_000] or "plotly.js v" in text  # the bundle is inlined
    assert "<script src" not in text and "http://" not in text.split("simfc-data")[1][:1000]
    payload = text.split('id="simfc-data">')[1].split("</script>")[0]
    assert json.loads(payload)["ids"] == list(load_run(line_run).hierarchy.ids)


# --------------------------------------------------------------------------- sweeps, commands


def test_a_sweep_folder_lists_its_runs_and_links_run_views(line_run: Path, tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    (sweep / "runs").mkdir(parents=True)
    shutil.copytree(line_run, sweep / "runs" / "line")
    rows = [
        {"key": "a" * 16, "timing.T22_s": 3.0, "seed": 1, "status": "done", "error": None,
         "wall_s": 1.5, "NTAD": 123.25, "NAAD": 1.2, "D_L": 1000.0, "min_separation": 9.5,
         "collisions": 0},
        {"key": "b" * 16, "timing.T22_s": 5.0, "seed": 1, "status": "failed", "error": "boom",
         "wall_s": 0.1, "NTAD": None, "NAAD": None, "D_L": None, "min_separation": None,
         "collisions": None},
    ]  # fmt: skip
    pq.write_table(pa.Table.from_pylist(rows), sweep / "results.parquet")
    out = viewer.write_sweep_view(sweep)
    text = out.read_text()
    assert out == sweep / "view.html"
    assert "Runs of the sweep (1 done of 2)" in text
    assert "123.2" in text and "timing.T22_s" in text and "failed" in text
    assert 'href="runs/line/view.html"' in text
    assert (sweep / "runs" / "line" / "view.html").is_file()
    ntad = json.loads((line_run / "metrics.json").read_text())["NTAD"]
    assert f"{ntad:.4g}" in text


def test_view_command_writes_the_page(line_run: Path, tmp_path: Path, simfc_cli: Any) -> None:
    out = tmp_path / "page.html"
    p = simfc_cli("view", str(line_run), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == str(out)
    assert out.stat().st_size > 1_000_000  # plotly.js inside


def test_view_command_refuses_bad_input(tmp_path: Path, simfc_cli: Any, line_run: Path) -> None:
    p = simfc_cli("view", str(tmp_path / "nothing"))
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert "not a run folder" in p.stderr
    folder = tmp_path / "a-folder"
    folder.mkdir()
    p = simfc_cli("view", str(line_run), "--out", str(folder))
    assert p.returncode == 2 and "is a folder" in p.stderr
    assert list(folder.iterdir()) == []


# --------------------------------------------------------------------------- in a browser


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Debian's Chromium, headless, with a fresh profile, driven by Playwright."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if os.environ.get("CI"):
            raise
        pytest.skip("playwright is not installed")
    if not Path(CHROMIUM).is_file():
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} is missing (.ci/run installs Debian's chromium)")
        pytest.skip("no system chromium")
    profile = tempfile.mkdtemp(prefix="simfc-chromium-")
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1400, "height": 900},
        )
        try:
            yield ctx
        finally:
            ctx.close()
            shutil.rmtree(profile, ignore_errors=True)


def open_view(browser: Any, page_path: Path) -> tuple[Any, list[str]]:
    """Open a page; the console errors and uncaught exceptions it gives are collected."""
    page = browser.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(page_path.resolve().as_uri())
    page.wait_for_function("window.simfcView && window.simfcView.ready", timeout=120_000)
    return page, errors


def not_blank(png: bytes) -> int:
    """Distinct colours in a screenshot (a blank page has one or two)."""
    import io

    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3)
    return len(np.unique(img, axis=0))


def check_positions(page: Any, want: dict[str, tuple[float, float, float]]) -> None:
    drawn = page.evaluate("simfcView.markers()")
    assert len(drawn) == len(want)
    for m in drawn:
        x, y, _ = want[m["id"]]
        assert m["x"] == pytest.approx(x, abs=1e-3)  # float32 of metres
        assert m["y"] == pytest.approx(y, abs=1e-3)
    for m in page.evaluate("simfcView.markers3d()"):
        assert m["z"] == pytest.approx(want[m["id"]][2], abs=1e-3)


def click_uav(page: Any, uid: str) -> str:
    i = page.evaluate(f"simfcView.ids.indexOf({json.dumps(uid)})")
    pt = page.evaluate(f"simfcView.screenPoint({i})")
    page.mouse.move(pt["x"], pt["y"])
    page.wait_for_timeout(300)
    page.mouse.click(pt["x"], pt["y"])
    page.wait_for_function(f"simfcView.selected() === {i}", timeout=10_000)
    return str(page.evaluate("simfcView.infoText()"))


@pytest.mark.slow
def test_the_line_in_a_browser(browser: Any, line_run: Path, tmp_path: Path) -> None:
    page, errors = open_view(browser, viewer.write_view(line_run, tmp_path / "line.html"))
    assert page.evaluate("simfcView.N") == 9
    assert len(page.evaluate("simfcView.markers()")) == 9  # one marker per UAV
    for t in (0.0, 37.0, 100.0):
        k = page.evaluate(f"simfcView.setTime({t})")
        assert page.evaluate("simfcView.time()") == t and k == int(t)
        check_positions(page, positions_at(line_run, t))
    page.evaluate("simfcView.setTime(37)")
    text = click_uav(page, "F31")
    assert "F31" in text and "L13" in text  # its id and its leader
    assert "distance to leader" in text and "leader age" in text
    hl = page.evaluate("simfcView.highlighted()")
    assert hl["rings"] == 2 * 65  # r1 and r2 round the selected UAV
    assert hl["close"] == [] and hl["closeMarks"] == 0  # the paper's line has no collision
    page.evaluate("simfcView.setTime(50)")  # the leaders that broadcast in (49, 50] s show
    times = pq.read_table(line_run / "broadcasts.parquet").to_pylist()
    at = sorted(r["id"] for r in times if 49.0 < r["t"] <= 50.0 + 1e-9)
    assert sorted(page.evaluate("simfcView.highlighted()")["broadcasting"]) == at
    page.wait_for_timeout(300)
    assert not_blank(page.screenshot()) > 50
    assert errors == []
    page.close()


@pytest.mark.slow
def test_a_known_collision_is_highlighted(
    browser: Any, collision_run: Path, tmp_path: Path
) -> None:
    page, errors = open_view(browser, viewer.write_view(collision_run, tmp_path / "c.html"))
    page.evaluate("simfcView.setTime(49)")
    assert page.evaluate("simfcView.highlighted()")["close"] == []
    page.evaluate("simfcView.setTime(50)")
    hl = page.evaluate("simfcView.highlighted()")
    assert [sorted(p) for p in hl["close"]] == [["F21", "F22"]]
    assert hl["closeMarks"] == 1  # the red mark where it happens
    text = page.locator("#collisions").inner_text()
    assert "t = 50.0 s: F21 - F22" in text
    page.locator("#collisions li").first.click()
    assert page.evaluate("simfcView.time()") == 50.0
    assert "closer than r1 to" in page.evaluate("simfcView.infoText()")
    assert not_blank(page.screenshot()) > 50
    assert errors == []
    page.close()


@pytest.mark.slow
def test_a_field_flight_in_a_browser(
    browser: Any, flight_dir: tuple[Path, Any], tmp_path: Path
) -> None:
    d, result = flight_dir
    data = load_run(d)
    page, errors = open_view(browser, viewer.write_view(d, tmp_path / "f.html"))
    assert page.evaluate("simfcView.N") == data.hierarchy.n
    assert len(page.evaluate("simfcView.markers()")) == data.hierarchy.n
    tr = result.trajectory
    for t in (0.0, 7.5, 15.0):
        page.evaluate(f"simfcView.setTime({t})")
        assert page.evaluate("simfcView.time()") == pytest.approx(t)
        sel = np.isclose(tr["t"], t)
        want = {
            str(u): (float(x), float(y), float(z))
            for u, x, y, z in zip(
                tr["id"][sel], tr["x"][sel], tr["y"][sel], tr["z"][sel], strict=True
            )
        }
        check_positions(page, want)
    text = click_uav(page, "F21")
    assert "F21" in text and "L12" in text and "0.25 s" in text  # the agent's own leader age
    first = float(np.min(result.broadcasts["t"][result.broadcasts["t"] > 1.0]))
    page.evaluate(f"simfcView.setTime({first})")
    assert page.evaluate("simfcView.highlighted()")["broadcasting"]
    assert "(field flight)" in page.locator("#title").inner_text()
    assert not_blank(page.screenshot()) > 50
    assert errors == []
    page.close()

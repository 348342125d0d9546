"""Benchmark of the replay page (``simfc view``): its size, build time, load time and frame time.

Three runs: the paper's line (9 UAVs, 100 s, the built-in scenario as it is), and the ``line``
scenario with a generated hierarchy of 1,000 and 10,000 UAVs (``swarm.size=N``,
``swarm.backbone=round(sqrt(N))``, ``flocking.r2_m`` wide enough for the spread-out backbone,
ideal sensing and network, no PingAll, a sample every second for 100 s). For each: the time to
write ``view.html``, its size, the time from opening it in headless Chromium (Debian's
``chromium``, driven by Playwright) to the page being ready, and the mean time of one frame
(moving the slider one sample): ``script`` is the page's own work and plotly.js's (what a
machine with a GPU pays, plus a few milliseconds of drawing), ``drawn`` waits for two animation
frames after each, so it includes the WebGL drawing, here in software (``--disable-gpu``:
SwiftShader on the CPU), the bulk of it at 10^4 UAVs.

It is a script, not a test (pytest does not collect it)::

    python benchmarks/bench_view.py                # 9, 1,000 and 10,000 UAVs
    python benchmarks/bench_view.py --sizes 1000   # the paper's line and 1,000 UAVs
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from simfc import scenario, simulate, write_run
from simfc.view import write_view

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
DURATION_S = 100.0
FRAMES = 10


def run_folder(n: int | None, root: Path) -> Path:
    """Simulate and write the run of ``n`` UAVs (None: the paper's line)."""
    if n is None:
        sc = scenario.load("line")
    else:
        sc = scenario.load(
            "line",
            [
                f"swarm.size={n}",
                f"swarm.backbone={round(math.sqrt(n))}",
                "flocking.r2_m=5000",
                "metrics.record_interval_s=1",
                f"scenario.duration_s={DURATION_S}",
                "sensing.mode=ideal",
                "network.backend=ideal",
                "pingall.enabled=false",
            ],
        )
    return write_run(root / f"run-{n or 'line'}", simulate(sc))


def measure_page(browser: Any, page_path: Path) -> tuple[float, float, float, int]:
    """Load time (s), script and drawn time of one frame (ms), UAV markers of a page."""
    page = browser.new_page()
    t0 = time.perf_counter()
    page.goto(page_path.resolve().as_uri())
    page.wait_for_function("window.simfcView && window.simfcView.ready", timeout=600_000)
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    load_s = time.perf_counter() - t0
    script_ms, drawn_ms = page.evaluate(
        """async (frames) => {
            const raf = () => new Promise(r => requestAnimationFrame(r));
            let t0 = performance.now();
            for (let k = 1; k <= frames; k++) simfcView.setFrame(k);
            const script = (performance.now() - t0) / frames;
            await raf(); await raf();
            t0 = performance.now();
            for (let k = 1; k <= frames; k++) { simfcView.setFrame(k); await raf(); await raf(); }
            return [script, (performance.now() - t0) / frames];
        }""",
        FRAMES,
    )
    markers = int(page.evaluate("simfcView.markers().length"))
    page.close()
    return load_s, float(script_ms), float(drawn_ms), markers


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000])
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    root = Path(tempfile.mkdtemp(prefix="simfc-bench-view-"))
    profile = Path(tempfile.mkdtemp(prefix="simfc-chromium-"))
    print(f"python {platform.python_version()}, {platform.machine()}; chromium {CHROMIUM}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'UAVs':>6} {'samples':>7} {'build s':>8} {'page MB':>8} {'load s':>7} "
          f"{'script ms':>9} {'drawn ms':>9} {'markers':>8}")  # fmt: skip
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch_persistent_context(
                str(profile), executable_path=CHROMIUM, headless=True, args=ARGS,
                viewport={"width": 1400, "height": 900},
            )  # fmt: skip
            for n in [None, *args.sizes]:
                run = run_folder(n, root)
                t0 = time.perf_counter()
                page = write_view(run)
                build_s = time.perf_counter() - t0
                load_s, script_ms, drawn_ms, markers = measure_page(browser, page)
                import json

                meta = json.loads((run / "metrics.json").read_text())
                samples = int(meta["duration"]) + 1
                print(
                    f"{meta['n_uavs']:>6} {samples:>7} {build_s:>8.2f} "
                    f"{page.stat().st_size / 1e6:>8.1f} {load_s:>7.2f} {script_ms:>9.1f} "
                    f"{drawn_ms:>9.1f} {markers:>8}",
                    flush=True,
                )
            browser.close()
    finally:
        shutil.rmtree(root, ignore_errors=True)
        shutil.rmtree(profile, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

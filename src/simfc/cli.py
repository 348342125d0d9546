"""The ``simfc`` command: parse, load the scenario, call the library, print.

Every flag lives here. Bad input of any kind (a scenario, an override, a flag) ends in one line
on stderr naming the field and the reason, exit status 2, and nothing written.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from simfc.errors import InputError, add_overrides, path_arg, positive_int

EXIT_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise InputError("usage", message)


def _add_run(sub: Any) -> None:
    p = sub.add_parser("run", help="run one scenario and write its results")
    p.add_argument("scenario", help="a built-in scenario name or a TOML file")
    p.add_argument(
        "--out", type=path_arg, default=None, help="output folder (default: runs/NAME-seedSEED)"
    )
    add_overrides(p, "override a scenario key, e.g. --set timing.T0_s=0.2 (repeatable)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="simfc", description="SIMFC flocking control for UAV networks")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_run(sub)
    sub.add_parser("scenarios", help="list the built-in scenarios")
    show = sub.add_parser("show", help="print a built-in scenario as TOML")
    show.add_argument("name")
    from simfc.experiments.cli_sweep import add_sweep_command
    from simfc.field.cli import add_field_commands
    from simfc.plots import add_plot_commands
    from simfc.view import add_view_command

    add_sweep_command(sub)
    add_plot_commands(sub)
    add_view_command(sub)
    add_field_commands(sub)
    rp = sub.add_parser("reproduce", help="regenerate the paper's tables and figures")
    rp.add_argument(
        "part",
        nargs="?",
        default="all",
        help="table2 | table3 | table4 | table6 | figures | all (default) | layers | sensitivity "
        "| resilience",
    )
    rp.add_argument("--seeds", type=int, default=10, help="seeds per experiment (default 10)")
    rp.add_argument("--out", type=path_arg, default=Path("reproduction"), help="output folder")
    rp.add_argument(
        "--controllers",
        default="simfc,apf-lf",
        help="Table 4's methods, comma-separated (default simfc,apf-lf)",
    )
    rp.add_argument("--backend", default=None, help="network backend (default: the scenario's)")
    rp.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    rp.add_argument(
        "--dask", default=None, metavar="tcp://HOST:PORT", help="run on a Dask scheduler"
    )
    add_overrides(rp, "override a key in every run (repeatable)")
    rp.add_argument(
        "--ns3-seeds",
        type=int,
        default=None,
        help="sensitivity only: seeds of its ns-3 points (default 1; 0: none)",
    )
    rp.add_argument("--quiet", action="store_true")
    cb = sub.add_parser(
        "compare-backends", help="run a scenario on two network backends and compare them"
    )
    cb.add_argument("scenario", help="a built-in scenario name or a TOML file")
    cb.add_argument("--seeds", type=positive_int, default=3)
    cb.add_argument("--backends", default="channel,ns3", help="two backends (default channel,ns3)")
    add_overrides(cb, "override a key in every run (repeatable)")
    cb.add_argument("--out", type=path_arg, default=None, help="also write DIR/compare.json")
    return parser


PROGRESS_LINE_S = 10.0  # wall seconds between progress lines when stderr is not a terminal


def _progress_lines() -> Callable[[float, float], None]:
    """Plain progress lines on stderr (a pipe, a log file): one every ``PROGRESS_LINE_S`` of
    wall time, after the first ``PROGRESS_LINE_S``, with the simulated time and the rate."""
    start = time.perf_counter()
    state = {"next": start + PROGRESS_LINE_S}

    def update(done: float, total: float) -> None:
        now = time.perf_counter()
        if now < state["next"]:
            return
        state["next"] = now + PROGRESS_LINE_S
        rate = done / max(now - start, 1e-9)
        left = (total - done) / rate if rate > 0 else float("inf")
        print(
            f"simulating: {done:.0f}/{total:.0f} s simulated, {now - start:.0f} s wall, "
            f"about {left:.0f} s left",
            file=sys.stderr,
            flush=True,
        )

    return update


def _progress_runner(quiet: bool) -> tuple[Callable[[float, float], None] | None, Any]:
    """A rich progress bar that appears only for runs longer than about a second; plain
    lines on stderr when stderr is not a terminal."""
    if quiet:
        return None, None
    if not sys.stderr.isatty():
        return _progress_lines(), None
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(
        TextColumn("simulating"),
        BarColumn(),
        TextColumn("{task.fields[t]}"),
        TimeRemainingColumn(),
        transient=True,
    )
    state: dict[str, Any] = {"task": None, "start": time.perf_counter()}

    def update(done: float, total: float) -> None:
        if state["task"] is None:
            if time.perf_counter() - state["start"] < 1.0:
                return
            bar.start()
            state["task"] = bar.add_task("run", total=total, t="")
        bar.update(state["task"], completed=done, t=f"{done:.0f}/{total:.0f} s")

    return update, bar


def cmd_run(args: argparse.Namespace) -> int:
    from simfc import report, scenario
    from simfc.outdir import RUN_FOLDER, check_out_dir
    from simfc.results import write_run
    from simfc.simulation import simulate
    from simfc.world import build_world

    sc = scenario.load(args.scenario, args.overrides)
    build_world(sc)  # every input check before anything runs or is written
    out = args.out or Path("runs") / f"{sc.scenario.name}-seed{sc.scenario.seed}"
    check_out_dir(out, RUN_FOLDER, scenario_inputs(args.scenario, sc))
    progress, bar = _progress_runner(args.quiet)
    try:
        result = simulate(sc, progress)
    finally:
        if bar is not None:
            bar.stop()
    write_run(out, result)
    if not args.quiet:
        report.print_run(result.metrics, out)
    return 0


def scenario_inputs(spec: str, sc: Any) -> list[Path]:
    """The files a run reads: the scenario file (unless a built-in) and a recorded track."""
    files = [Path(spec)] if Path(spec).is_file() else []
    if sc.trajectory.kind == "track" and sc.trajectory.file:
        files.append(Path(sc.trajectory.file))
    return files


def cmd_scenarios(_: argparse.Namespace) -> int:
    from simfc import scenario

    for name in scenario.builtin_names():
        first = scenario.builtin_text(name).splitlines()[0].lstrip("# ")
        print(f"{name:12s} {first}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from simfc import scenario

    sys.stdout.write(scenario.builtin_text(args.name))
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from simfc.experiments.reproduce import reproduce

    rep = reproduce(
        args.part,
        seeds=args.seeds,
        out=args.out,
        controllers=[c.strip() for c in args.controllers.split(",") if c.strip()],
        backend=args.backend,
        workers=args.workers,
        dask_address=args.dask,
        progress=not args.quiet,
        echo=not args.quiet,
        overrides=args.overrides,
        ns3_seeds=args.ns3_seeds,
    )
    if rep.failed:
        print(
            f"simfc: {len(rep.failed)} runs failed (first: {rep.failed[0]}); their cells are "
            "empty; a rerun retries nothing, --set or a fix and a new --out does",
            file=sys.stderr,
        )
        return 1
    return 0


def cmd_compare_backends(args: argparse.Namespace) -> int:
    from simfc.experiments.compare import compare_backends, print_comparison, write_comparison

    pair = [b.strip() for b in args.backends.split(",") if b.strip()]
    if len(pair) != 2:
        raise InputError("--backends", f"expected two backends, got {args.backends!r}")
    if args.out is not None:
        from simfc.outdir import check_folder

        check_folder(args.out)  # before the runs, not after
    result = compare_backends(args.scenario, args.seeds, (pair[0], pair[1]), args.overrides)
    print_comparison(result)
    if args.out is not None:
        print(f"written {write_comparison(result, args.out)}")
    return 0


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "compare-backends": cmd_compare_backends,
    "reproduce": cmd_reproduce,
    "run": cmd_run,
    "scenarios": cmd_scenarios,
    "show": cmd_show,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``simfc`` console script."""
    try:
        args = build_parser().parse_args(argv)
        from simfc.field.cli import FIELD_COMMANDS

        handler = COMMANDS.get(args.command) or FIELD_COMMANDS.get(args.command) or args.func
        return int(handler(args))
    except InputError as exc:
        one_line = " ".join(part.strip() for part in str(exc).splitlines() if part.strip())
        print(f"simfc: error: {one_line}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("simfc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

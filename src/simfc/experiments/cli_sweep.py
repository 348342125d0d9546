"""``simfc sweep SWEEP.toml --out DIR``: the command line of :mod:`simfc.experiments.sweep`.

:func:`add_sweep_command` adds the subcommand to ``simfc``'s parser and :func:`cmd_sweep` runs
it. Exit status: 0 when every run finished ``done``; 1 when some failed or were lost (a rerun
resumes, and ``--retry-failed`` runs the failed ones again); 2 on bad input, before anything
runs; 130 when interrupted (the finished runs stay in the ledger).

``python -m simfc sweep ARGS`` is the same as ``simfc sweep ARGS``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from simfc.errors import path_arg, positive_int

EXIT_INPUT = 2
EXIT_FAILED = 1


def add_sweep_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to ``simfc``'s subparsers; returns its parser (``func`` is set)."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "sweep",
        help="run a grid of scenarios x seeds, resumably, on local cores or a Dask cluster",
        description="Run every combination of a sweep file's [grid] (and [[cases]]) with every "
        "seed; finished runs are kept in DIR/ledger.sqlite, so running the same command again "
        "resumes. Results: DIR/results.parquet.",
    )
    p.add_argument("sweep", type=Path, help="the sweep file (TOML: base, seeds, [grid])")
    p.add_argument(
        "--out", type=path_arg, default=None, help="sweep folder (default: runs/sweep-NAME)"
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        metavar="N",
        help="local worker processes (default: all cores; 1 runs serially in-process)",
    )
    where.add_argument(
        "--dask",
        default=None,
        metavar="tcp://HOST:PORT",
        help="submit the runs to this running Dask distributed scheduler",
    )
    p.add_argument(
        "--retry-failed", action="store_true", help="run again the runs that failed before"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=cmd_sweep)
    return p


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run ``simfc sweep``; raises :class:`InputError` on bad input (the CLI exits 2)."""
    from simfc.experiments.executors import check_executor_args, make_executor
    from simfc.experiments.sweep import SWEEP_FILES, expand, load_sweep, run_many
    from simfc.outdir import check_out_dir

    check_executor_args(args.workers, args.dask)
    spec = load_sweep(args.sweep)
    items = expand(spec)  # every check before anything runs or is written
    out = args.out or Path("runs") / f"sweep-{spec.name or _stem(args.sweep)}"
    base = Path(spec.base)
    check_out_dir(out, SWEEP_FILES, [args.sweep, base if base.is_file() else None])
    executor = make_executor(args.workers, args.dask)  # an unreachable scheduler fails here
    try:
        table = run_many(
            items,
            out,
            progress=not args.quiet,
            retry_failed=args.retry_failed,
            executor=executor,
        )
    finally:
        executor.close()
    status = table.column("status").to_pylist()
    done, failed = status.count("done"), status.count("failed")
    lost = len({it.key for it in items}) - len(status)
    if not args.quiet:
        line = f"{done} done, {failed} failed"
        if lost:
            line += f", {lost} not finished (lost by the executor; rerun to retry)"
        print(f"{line}; results in {out}/results.parquet, ledger {out}/ledger.sqlite")
        for key, err in zip(
            table.column("key").to_pylist(), table.column("error").to_pylist(), strict=True
        ):
            if err is not None:
                print(f"  failed {key}: {err}", file=sys.stderr)
    return EXIT_FAILED if failed or lost else 0


def _stem(path: Path) -> str:
    """The sweep file's name as a folder name (``runs/sweep-NAME``)."""
    from simfc.errors import InputError
    from simfc.limits import check_name

    try:
        return check_name(path.stem)
    except ValueError:
        raise InputError(
            "name", f'{path.name!r} cannot name the sweep folder; give name = "..." or --out'
        ) from None

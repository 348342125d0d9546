"""Errors that reach the user as one line.

Every problem with what a user gave simfc (a scenario file, a ``--set`` override, a command-line
flag) is raised as :class:`InputError`, which names the field and the reason. The CLI turns it
into one line on stderr and exit status 2, before anything is written.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


class InputError(ValueError):
    """Bad input: ``field`` names what was wrong, ``reason`` says why.

    Args:
        field: dotted name of the offending key or flag (``flocking.r1_m``, ``--set``).
        reason: a short sentence, no trailing full stop.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}" if field else reason)

    def __reduce__(self) -> tuple[type[InputError], tuple[str, str]]:
        # picklable, so that a worker process (pool, Dask) hands it back as it was raised
        return (type(self), (self.field, self.reason))


def path_arg(text: str) -> Path:
    """An argparse ``type``: a path that is not empty (``Path("")`` would be the current
    folder, and the message would name ``.`` where the user typed nothing)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"an empty path ({text!r}); give a path")
    return Path(text)


def positive_int(text: str) -> int:
    """An argparse ``type``: a whole number >= 1 (argparse reports the error as one line)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def positive_number(text: str) -> float:
    """An argparse ``type``: a finite number > 0."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (x > 0 and math.isfinite(x)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return x


def non_negative_number(text: str) -> float:
    """An argparse ``type``: a finite number >= 0."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (x >= 0 and math.isfinite(x)):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return x


def add_overrides(parser: argparse.ArgumentParser, help: str) -> None:
    """The repeatable ``--set KEY=VALUE`` scenario override (into ``args.overrides``)."""
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help
    )

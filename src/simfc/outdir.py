"""Output folders: checked before any work, so that no file of the user's is ever touched.

Every command that writes a folder (``simfc run --out``, ``sweep``, ``reproduce``) calls
:func:`check_out_dir` first. A folder is refused (one line, exit status 2) when it is:

- empty or ``.``, or the current folder or one of its parents;
- an existing file, or a path through a file (``plainfile/sub``), or a symbolic link;
- the input file, or a folder that holds an input file;
- an existing folder with content that is not the command's own (a run folder holds
  ``metrics.json``, ``trajectory.parquet`` and ``scenario.toml``, and what ``simfc plot`` and
  ``simfc animate`` add to it);
- somewhere this process cannot create a folder (read-only, ``/proc``, no permission);
- a name too long for the file system (with the temporary folder's extra characters).

The check creates nothing: it probes writability with a temporary folder that it removes at
once. An existing folder of the command's own kind is then rewritten by replacing its files one
by one (:func:`simfc.results.atomic_dir`); nothing else in it, or beside it, is renamed or
deleted.
"""

from __future__ import annotations

import fnmatch
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

from simfc.errors import InputError

RUN_FILES = ("metrics.json", "scenario.toml", "trajectory.parquet")  # = results.RUN_FILES
# the run's optional replay files (results.write_run), then `simfc plot`, `animate` and `view`
REPLAY_FILES = ("broadcasts.parquet", "leader_age.parquet")
PLOT_FILES = (
    *(f"{name}.{ext}" for name in ("snapshots", "distances") for ext in ("png", "svg", "pdf")),
    "animation.gif",
    "view.html",
)
RUN_FOLDER = (*RUN_FILES, *REPLAY_FILES, *PLOT_FILES, ".*.tmp")
TMP_EXTRA = 16  # characters a temporary sibling adds to a name: ".NAME.XXXXXXXX.tmp"
DEFAULT_NAME_MAX = 255
DEFAULT_PATH_MAX = 4096


def _pathconf(folder: Path, name: str, default: int) -> int:
    try:
        value = os.pathconf(folder, name)
    except (OSError, ValueError, AttributeError):
        return default
    return value if value > 0 else default


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and not p.is_symlink():
        if p.parent == p:
            break
        p = p.parent
    return p


def _probe(folder: Path, field: str, shown: Path) -> None:
    """Create and remove a temporary folder in ``folder``: can this process write there?"""
    try:
        tmp = tempfile.mkdtemp(prefix=".simfc-probe.", dir=folder)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(
            field, f"cannot create folders in {folder} for {shown} ({reason})"
        ) from None
    os.rmdir(tmp)


def check_out_dir(
    out: Path | str,
    own: Sequence[str] = RUN_FOLDER,
    inputs: Iterable[Path | str | None] = (),
    field: str = "--out",
) -> Path:
    """Refuse an output folder that is not safe to write (see the module docstring).

    Args:
        out: the folder the command will write.
        own: names (glob patterns) of the entries the command itself writes there; an existing
            folder holding anything else is refused.
        inputs: files the command reads (the scenario, a track): ``out`` must be none of them
            and hold none of them.
        field: the flag named in the message.

    Returns:
        ``out`` as given (a :class:`~pathlib.Path`).

    Raises:
        InputError: one line naming ``field`` and the reason.
    """
    text = str(out)
    if text.strip() in ("", "."):
        raise InputError(field, f"{text!r} is the current folder; give a new folder to write")
    out = Path(out)
    shown = out
    full = Path(os.path.abspath(out))
    _check_lengths(full, field, DEFAULT_NAME_MAX, DEFAULT_PATH_MAX)  # before any system call
    if out.is_symlink():
        raise InputError(field, f"{shown} is a symbolic link; give a plain folder")
    cwd = Path.cwd()
    if cwd == full or full in cwd.parents:
        raise InputError(field, f"{shown} is the current folder or one of its parents")
    real = full.resolve()
    for f in inputs:
        if f is None:
            continue
        src = Path(f).resolve()
        if src == real:
            raise InputError(field, f"{shown} is the input file {f}")
        if real in src.parents:
            raise InputError(field, f"{shown} holds the input file {f}; give another folder")
    top = _nearest_existing(full.parent)
    if not top.is_dir():
        raise InputError(field, f"{top} is a file, not a folder, so {shown} cannot be made")
    _check_lengths(
        full,
        field,
        _pathconf(top, "PC_NAME_MAX", DEFAULT_NAME_MAX),
        _pathconf(top, "PC_PATH_MAX", DEFAULT_PATH_MAX),
    )
    if full.exists():
        if not full.is_dir():
            raise InputError(field, f"{shown} is an existing file, not a folder; give a folder")
        others = sorted(e for e in os.listdir(full) if not _is_own(e, own))
        if others:
            listed = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
            raise InputError(
                field,
                f"{shown} is a folder with other content ({listed}), not one this command "
                "wrote; give a new or empty folder",
            )
        _probe(full, field, shown)
    _probe(top, field, shown)
    return out


def _check_lengths(full: Path, field: str, name_max: int, path_max: int) -> None:
    for part in full.parts[1:]:
        if len(os.fsencode(part)) + (TMP_EXTRA if part == full.name else 0) > name_max:
            raise InputError(
                field,
                f"the name {part[:40]!r}... is {len(part)} characters, too long for the file "
                f"system (at most {name_max - TMP_EXTRA})",
            )
    if len(os.fsencode(str(full))) + TMP_EXTRA >= path_max:
        raise InputError(field, f"the path {str(full)[:40]!r}... is too long for the file system")


def check_folder(out: Path | str, field: str = "--out") -> Path:
    """A folder a command adds one file to (``simfc metrics --out``): it may exist and hold
    anything, but must be a folder (or creatable as one) that this process can write.

    Raises:
        InputError: one line naming ``field`` and the reason.
    """
    out = Path(out)
    full = Path(os.path.abspath(out))
    _check_lengths(full, field, DEFAULT_NAME_MAX, DEFAULT_PATH_MAX)
    if full.exists() and not full.is_dir():
        raise InputError(field, f"{out} is an existing file, not a folder; give a folder")
    top = _nearest_existing(full)
    if not top.is_dir():
        raise InputError(field, f"{top} is a file, not a folder, so {out} cannot be made")
    _probe(top, field, out)
    return out


def _is_own(entry: str, own: Sequence[str]) -> bool:
    return any(fnmatch.fnmatchcase(entry, pattern) for pattern in own)

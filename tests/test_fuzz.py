"""A fuzz suite over the scenario schema and the ``simfc`` command line (hypothesis).

Every field of the schema (found by walking the models, so a key added later is fuzzed too) is
mutated to NaN, +-inf, huge, tiny, negative, zero, a wrong type or missing, one or two at a
time, in a scenario file, in ``--set`` overrides, and with output paths of every kind. The
property, for every case: either

- exit status 2, exactly one line on stderr (``simfc: error: FIELD: REASON``), and the working
  folder exactly as it was (no run folder, no temporary folder, nothing of the user's touched);
- or exit status 0 and a run folder holding exactly the three run files, whose
  ``metrics.json`` holds only finite numbers, or a null where ``docs/model.md`` says what a
  null means there ("Nulls in metrics.json").

No traceback, no other exit status, no warning. Every key meets every bad value once
(about 2,300 cases), hypothesis draws combinations of one or two (with plausible values among
them) and ``--set`` texts, and output paths of every kind; all of these run in-process
through :func:`simfc.cli.main` (what the ``simfc`` script calls), and a smaller set through
real subprocesses. Together about 2,800 cases per run.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from simfc import cli
from simfc import scenario as sc
from simfc.outdir import REPLAY_FILES
from simfc.results import RUN_FILES

BASE: dict[str, Any] = {
    "scenario": {"name": "fuzz", "seed": 3, "duration_s": 1.0},
    "swarm": {"shape": [2, 1], "layer_altitude_m": [50.0, 45.0]},
    "flocking": {"v_max_mps": 12.0},
    "trajectory": {"kind": "line", "length_m": 10.0, "speed_mps": 10.0},
    "wind": {"mean_mps": 1.0, "gust_sigma_mps": 0.2},
    "timing": {"T0_s": 0.1},
    "metrics": {"interval_s": 0.5, "warmup_s": 0.2, "record_interval_s": 0.5},
    "pingall": {"start_s": 0.0},
}

# Where metrics.json may hold null, and what it means (docs/model.md, "Nulls in metrics.json").
NULL_OK = {
    "pairs.*.EECR",  # the root flew no distance (D_L = 0): TAD / D_L is undefined
    "min_separation",  # a swarm of one UAV has no pair
    "claims.within_r1_r2_after_warmup",  # no sample after the warm-up (a run no longer)
    "connectivity.components_max",  # not sampled (more UAVs than connectivity_max_uavs)
    "connectivity.algebraic_min",
    "connectivity.algebraic_mean",
    "NLP",  # no ping was judged (pingall off, or the run ended before a ping could be)
    "ping_loss_ratio",
    "ping_rtt_mean_s",  # no ping came back
    "ping_rtt_p95_s",
    "messages.*.delivery_ratio",  # no reception of that kind was offered
    "messages.*.delay_mean_s",  # ... or none was delivered
    "messages.*.delay_p95_s",
    "messages.*.delay_max_s",
    "network.kinds.*.delay_mean_s",  # the backend delivered no message of that kind
    "network.kinds.*.delay_p95_s",
    "faults.events.*.until_s",  # a crash, or radio silence to the end: the radio never comes back
    "faults.events.*.detect_s",  # nobody declared the failed UAV lost (it led nobody, or too late)
    "faults.events.*.reform_s",  # the flock was not whole again before the end
    "faults.inside_r1_r2_fraction",  # no follower sample after the warm-up
    "faults.leaders.*",  # a root follows nobody
}


def leaf_keys(model: type[BaseModel] = sc.Scenario, prefix: str = "") -> list[str]:
    """Every dotted key of the schema that holds a value (not a section)."""
    keys: list[str] = []
    for name, info in model.model_fields.items():
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            keys += leaf_keys(ann, f"{prefix}{name}.")
        else:
            keys.append(prefix + name)
    return keys


KEYS = leaf_keys()
MISSING = object()

SCALARS = [
    math.nan,
    math.inf,
    -math.inf,
    1e308,
    -1e308,
    1e-308,
    10**30,
    2**63,
    2**64 + 1,
    -1,
    -1e9,
    0,
    0.0,
    "abc",
    "",
    "../../etc",
    True,
]
weird = st.sampled_from(SCALARS)
plausible = st.one_of(
    st.floats(min_value=-1e4, max_value=1e4, allow_nan=False),
    st.integers(min_value=-5, max_value=200),
)
values = st.one_of(
    weird,
    plausible,
    st.lists(st.one_of(weird, plausible), min_size=0, max_size=3),
    st.just({}),
    st.just(MISSING),
)
mutations = st.lists(st.tuples(st.sampled_from(KEYS), values), min_size=1, max_size=2)


def mutate(raw: dict[str, Any], key: str, value: Any) -> None:
    """Set (or, for MISSING, delete) ``key`` in the nested table ``raw``."""
    *path, last = key.split(".")
    node = raw
    for part in path:
        child = node.get(part)
        if not isinstance(child, dict):
            child = node[part] = {}
        node = child
    if value is MISSING:
        node.pop(last, None)
    else:
        node[last] = value


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {
        str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes())
        for p in sorted(folder.rglob("*"))
    }


def _paths(obj: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Every leaf of a JSON value with its dotted path (list items and map keys as ``*``)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, f"{prefix}{k}.")
    elif isinstance(obj, list):
        for v in obj:
            yield from _paths(v, f"{prefix}*.")
    else:
        yield prefix[:-1], obj


def _generic(path: str) -> str:
    parts = path.split(".")
    if len(parts) >= 3 and parts[0] == "messages":
        parts[1] = "*"
    if len(parts) >= 4 and parts[:2] == ["network", "kinds"]:
        parts[2] = "*"
    if len(parts) == 3 and parts[:2] == ["faults", "leaders"]:
        parts[2] = "*"
    return ".".join(parts)


def check_metrics(text: str) -> None:
    """metrics.json: only finite numbers, or null where the docs say what it means."""
    data = json.loads(text)  # json.loads of the file: NaN would need allow_nan (refused at write)
    for path, v in _paths(data):
        if v is None:
            assert _generic(path) in NULL_OK, f"undocumented null at {path}"
        elif isinstance(v, float):
            assert math.isfinite(v), path


def check_outcome(code: int, err: str, folder: Path, out: Path, before: dict[str, Any]) -> None:
    """The property of the module docstring, for one finished command."""
    assert "Traceback" not in err, err
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith("simfc: error: ") and len(lines[0]) > len("simfc: error: ")
        assert _snapshot(folder) == before  # nothing written, moved or changed
        return
    assert code == 0, err
    assert err.strip() == "", err
    assert sorted(p.name for p in out.iterdir()) == sorted((*RUN_FILES, *REPLAY_FILES))
    check_metrics((out / "metrics.json").read_text())
    leftovers = [p.name for p in out.parent.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []


def run_in_process(argv: list[str]) -> tuple[int, str]:
    """``simfc ARGV`` through :func:`simfc.cli.main`: exit status and stderr."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse's --help and friends
            code = int(exc.code or 0)
    return code, err.getvalue()


@contextlib.contextmanager
def workdir() -> Iterator[Path]:
    """A fresh working folder, the process's cwd while the block runs."""
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)
        try:
            yield Path(tmp)
        finally:
            os.chdir(here)


def _scenario_file(folder: Path, raw: dict[str, Any]) -> Path:
    f = folder / "s.toml"
    f.write_text(tomli_w.dumps(raw))
    return f


FUZZ = settings(
    max_examples=300,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(autouse=True, scope="module")
def _one_parser() -> Iterator[None]:
    """Build the argument parser once: argparse's gettext look-ups cost ~50 ms a parser, more
    than a refused case; a parser is stateless between ``parse_args`` calls."""
    import functools

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cli, "build_parser", functools.lru_cache(maxsize=1)(cli.build_parser))
        yield


EVERY_VALUE = [*SCALARS, MISSING, [math.nan], [1e300, 0.0], [], {}]


@pytest.mark.parametrize("key", KEYS)
def test_every_field_with_every_bad_value(key: str) -> None:
    """Each key of the schema, set to each value of the list (about 2,300 cases in all)."""
    for value in EVERY_VALUE:
        raw = copy.deepcopy(BASE)
        mutate(raw, key, value)
        with workdir() as here:
            f = _scenario_file(here, raw)
            before = _snapshot(here)
            code, err = run_in_process(["run", str(f), "--out", "o", "--quiet"])
            try:
                check_outcome(code, err, here, here / "o", before)
            except AssertionError as exc:
                raise AssertionError(f"{key} = {value!r}: {exc}") from None


def test_the_schema_walk_finds_every_section() -> None:
    assert {"scenario.name", "timing.T0_s", "sensing.rss.q", "network.channel.cw_max"} <= set(KEYS)
    assert len(KEYS) > 90
    for key in KEYS:  # every key is one --set accepts as a key
        sc._section_model(key.split("."))


def test_the_base_case_runs_and_its_metrics_pass() -> None:
    with workdir() as here:
        before = _snapshot(here)
        f = _scenario_file(here, BASE)
        before = _snapshot(here)
        code, err = run_in_process(["run", str(f), "--out", "o", "--quiet"])
        assert code == 0, err
        check_outcome(code, err, here, here / "o", before)


@FUZZ
@given(mutations)
def test_fuzz_scenario_files(muts: list[tuple[str, Any]]) -> None:
    raw = copy.deepcopy(BASE)
    for key, value in muts:
        mutate(raw, key, value)
    with workdir() as here:
        f = _scenario_file(here, raw)
        before = _snapshot(here)
        code, err = run_in_process(["run", str(f), "--out", "o", "--quiet"])
        check_outcome(code, err, here, here / "o", before)


SET_TEXT = st.one_of(
    st.sampled_from(
        [
            *("nan", "inf", "-inf", "1e999", "1e308", "-1", "0", "9223372036854775808"),
            *("[nan, 1]", "[]", "[[]]", "{}", '"x"', "true", "[", "abc", "", "1e-308"),
            *("[1e300, 0]", "{a = 1}"),
        ]
    ),
    plausible.map(repr),
)


@settings(max_examples=200, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(KEYS), SET_TEXT), min_size=1, max_size=2))
def test_fuzz_set_overrides(sets: list[tuple[str, str]]) -> None:
    with workdir() as here:
        f = _scenario_file(here, BASE)
        before = _snapshot(here)
        argv = ["run", str(f), "--out", "o", "--quiet"]
        for key, text in sets:
            argv += ["--set", f"{key}={text}"]
        code, err = run_in_process(argv)
        check_outcome(code, err, here, here / "o", before)


OUT_KINDS = [
    ".",
    "",
    "..",
    "s.toml",
    "plainfile",
    "plainfile/sub",
    "userdir",
    "emptydir",
    "rundir",
    "/proc/simfc-fuzz",
    "x" * 300,
    "y" * 240,
    "new/deeper/run",
    "link",
    "/",
]


@settings(max_examples=100, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(OUT_KINDS), st.booleans())
def test_fuzz_out_paths(kind: str, prefix_with_dot_slash: bool) -> None:
    with workdir() as here:
        f = _scenario_file(here, BASE)
        (here / "plainfile").write_text("the user's file\n")
        (here / "userdir").mkdir()
        (here / "userdir" / "notes.txt").write_text("the user's notes\n")
        (here / "emptydir").mkdir()
        (here / "rundir").mkdir()
        (here / "rundir" / "metrics.json").write_text("{}")
        (here / "link").symlink_to(here / "emptydir")
        out = f"./{kind}" if prefix_with_dot_slash and kind and not kind.startswith("/") else kind
        before = _snapshot(here)
        code, err = run_in_process(["run", str(f), "--out", out, "--quiet"])
        if code == 0:
            assert kind in ("emptydir", "rundir", "new/deeper/run", "y" * 240)
            check_outcome(code, err, here, here / out, before)
            assert (here / "userdir" / "notes.txt").read_text() == "the user's notes\n"
            assert (here / "plainfile").read_text() == "the user's file\n"
        else:
            check_outcome(code, err, here, here / "o", before)


SUBPROCESS_CASES = [
    ("swarm.layer_altitude_m", [math.nan, 90.0]),
    ("trajectory.heading_deg", math.nan),
    ("trajectory.start_m", [math.inf, 0.0]),
    ("wind.direction_deg", math.inf),
    ("metrics.interval_s", 1e308),
    ("timing.T0_s", 1e-308),
    ("scenario.duration_s", 9223372036854775807),
    ("protocol.location_bytes", 9223372036854775808),
    ("network.channel.cluster_channels", [-1]),
    ("swarm.initial_jitter_m", 1e300),
    ("scenario.name", "../../etc"),
    ("flocking.v_max_mps", 0.0),
    ("swarm.shape", MISSING),
    ("vehicle.mass_kg", 500.0),  # accepted: a heavy vehicle, the run must still be finite
]


@pytest.mark.parametrize(("key", "value"), SUBPROCESS_CASES, ids=[k for k, _ in SUBPROCESS_CASES])
def test_fuzz_through_the_real_command(key: str, value: Any, tmp_path: Path) -> None:
    raw = copy.deepcopy(BASE)
    mutate(raw, key, value)
    f = _scenario_file(tmp_path, raw)
    before = _snapshot(tmp_path)
    p = subprocess.run(
        [sys.executable, "-m", "simfc.cli", "run", str(f), "--out", "o", "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=tmp_path,
    )
    assert p.stdout == ""
    check_outcome(p.returncode, p.stderr, tmp_path, tmp_path / "o", before)

"""Bad input to the field commands: one line on stderr, exit status 2, before any flight."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import pytest

from simfc.cli import main

from .helpers import free_base, run_cli

KEY_HEX = "ab" * 32


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    p = tmp_path / "swarm.key"
    p.write_text(KEY_HEX)
    return p


def _one_line_error(proc: object, needle: str) -> None:
    err = proc.stderr.strip().splitlines()  # type: ignore[attr-defined]
    assert proc.returncode == 2, proc.stderr  # type: ignore[attr-defined]
    assert len(err) == 1 and err[0].startswith("simfc: error: ") and needle in err[0], err
    assert "Traceback" not in proc.stderr  # type: ignore[attr-defined]


def test_unknown_id(key_file: Path) -> None:
    proc = run_cli(
        "agent",
        "--scenario",
        "prototype",
        "--id",
        "F99",
        "--mavlink",
        "tcp:127.0.0.1:5760",
        "--key-file",
        str(key_file),
    )
    _one_line_error(proc, "no UAV called 'F99'")


def test_unreachable_mavlink_endpoint(key_file: Path, tmp_path: Path) -> None:
    port = free_base(1, 1)  # nothing listens there
    peers = tmp_path / "peers.json"
    rport = free_base(4, 1, kind=socket.SOCK_DGRAM)
    ids = ("L11", "L12", "F11", "F21")
    peers.write_text(json.dumps({u: f"127.0.0.1:{rport + k}" for k, u in enumerate(ids)}))
    proc = run_cli(
        "agent",
        "--scenario",
        "prototype",
        "--id",
        "F11",
        "--mavlink",
        f"tcp:127.0.0.1:{port}",
        "--connect-timeout",
        "1",
        "--key-file",
        str(key_file),
        "--radio",
        f"udp://127.0.0.1:{rport + 2}",
        "--peers",
        str(peers),
        "--status",
        str(tmp_path / "F11.json"),
    )
    _one_line_error(proc, f"cannot connect to tcp:127.0.0.1:{port} within 1 s")


def test_missing_swarm_key() -> None:
    env = {k: v for k, v in os.environ.items() if k != "SIMFC_SWARM_KEY"}
    proc = run_cli(
        "agent",
        "--scenario",
        "prototype",
        "--id",
        "F11",
        "--mavlink",
        "tcp:127.0.0.1:5760",
        env=env,
    )
    _one_line_error(proc, "--key-file: no swarm key")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--radio", "udp://nowhere:1"], "--radio"),
        (["--radio", "udp://127.0.0.1:14650"], "--peers"),
        (["--mavlink", "bluetooth:x"], "--mavlink"),
        (["--ref", "100,0,0"], "--ref"),
        (["--set", "flocking.r1_m=90"], "r1_m"),
    ],
)
def test_other_bad_agent_input(
    key_file: Path, capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    base = [
        "agent",
        "--scenario",
        "prototype",
        "--id",
        "F11",
        "--mavlink",
        "tcp:127.0.0.1:5760",
        "--key-file",
        str(key_file),
    ]
    assert main([*base, *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_metrics_of_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["metrics", str(tmp_path / "missing"), "--out", str(tmp_path / "m")]) == 2
    assert main(["metrics", str(tmp_path), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "does not exist" in err[0] and "no agent logs" in err[1]
    assert not (tmp_path / "m").exists()


def test_swarm_down_without_a_swarm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["swarm", "down", str(tmp_path)]) == 2
    assert "no running swarm" in capsys.readouterr().err


def test_swarm_homes_lists_sitl_instances(capsys: pytest.CaptureFixture[str]) -> None:
    """Not an error: where each ArduPilot SITL instance must start (``-I i``, its home)."""
    assert main(["swarm", "homes", "prototype", "--ref=-35.363261,149.16523,584"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split(":")[0] for line in lines] == ["L11", "L12", "F11", "F21"]
    assert "-I 0 --sysid 1 --custom-location=-35.3632610,149.1652300,584.00,0" in lines[0]
    assert all(f"-I {k} " in line for k, line in enumerate(lines))

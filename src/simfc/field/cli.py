"""The field commands: ``agent``, ``vehicle-sim``, ``swarm up|down|homes``, ``metrics``.

:func:`add_field_commands` adds them to the ``simfc`` command's subparsers and
:data:`FIELD_COMMANDS` maps each name to its ``cmd_*`` function (``args -> exit status``).
``python -m simfc ...`` runs them as ``simfc`` does (``swarm up`` starts
its processes that way). Every input check happens before any I/O: bad input is an
:class:`~simfc.errors.InputError`, one line and exit status 2.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from simfc.errors import InputError, add_overrides, non_negative_number, path_arg, positive_number
from simfc.field.frames import DEFAULT_REF, Reference

DEFAULT_RADIO = "udp://239.255.76.67:14650"
EXIT_INPUT = 2


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ref",
        default=",".join(str(x) for x in DEFAULT_REF),
        metavar="LAT,LON,ALT",
        help="swarm reference point (deg, deg, m MSL) of the common ENU frame "
        "(default: ArduPilot SITL's home)",
    )
    add_overrides(p, "override a scenario key (repeatable)")


def add_field_commands(subparsers: Any) -> None:
    """Add ``agent``, ``vehicle-sim``, ``swarm`` and ``metrics`` to ``subparsers``."""
    a = subparsers.add_parser("agent", help="fly one UAV: SIMFC over UDP, the vehicle over MAVLink")
    a.add_argument("--scenario", required=True, help="a built-in scenario name or a TOML file")
    a.add_argument("--id", required=True, dest="uav_id", help="this UAV's id in the scenario")
    a.add_argument(
        "--mavlink", required=True, help="tcp:HOST:PORT, udpin:, udpout: or serial:DEV:BAUD"
    )
    a.add_argument(
        "--radio",
        default=DEFAULT_RADIO,
        help=f"udp://HOST:PORT[?iface=ADDR&ttl=N] (default {DEFAULT_RADIO})",
    )
    a.add_argument(
        "--peers", type=Path, help="JSON peer list {id: 'host:port'} for a unicast radio"
    )
    a.add_argument("--key-file", type=Path, help="the swarm key (hex); else $SIMFC_SWARM_KEY")
    a.add_argument("--log", type=Path, help="flight log (JSON lines) to append to")
    a.add_argument("--status", type=Path, help="status file (JSON) to keep current")
    a.add_argument(
        "--duration",
        type=positive_number,
        help="mission length (s of vehicle time; default: the scenario's duration)",
    )
    a.add_argument(
        "--connect-timeout", type=positive_number, default=10.0, help="s to reach the vehicle"
    )
    a.add_argument(
        "--link-timeout", type=positive_number, default=5.0, help="s without heartbeat = link lost"
    )
    a.add_argument(
        "--arm-timeout", type=positive_number, default=120.0, help="s to keep asking to arm"
    )
    a.add_argument(
        "--start-timeout",
        type=positive_number,
        default=60.0,
        help="root: vehicle s to wait for the swarm",
    )
    a.add_argument("--on-stop", choices=("land", "loiter", "none"), default="land")
    a.add_argument(
        "--autopilot",
        choices=("auto", "ardupilot", "px4"),
        default="auto",
        help="the vehicle's autopilot (default: from its heartbeat)",
    )
    a.add_argument(
        "--orphan-timeout",
        type=positive_number,
        default=30.0,
        help="vehicle s a follower holds without leader or successor before it lands",
    )
    a.add_argument(
        "--set-vehicle-limits",
        action="store_true",
        help="raise the autopilot's speed caps to the scenario's needs for the flight",
    )
    a.add_argument("--rss", default="auto", help="auto | model | iw:IFACE (RSS source)")
    a.add_argument(
        "--max-age", type=positive_number, default=2.0, help="s: older radio messages are stale"
    )
    _common(a)

    s = subparsers.add_parser(
        "vehicle-sim", help="a simulated ArduPilot Copter or PX4 multicopter speaking MAVLink 2"
    )
    s.add_argument("--scenario", default="prototype", help="scenario (for home, dynamics, wind)")
    s.add_argument("--id", required=True, dest="uav_id", help="the UAV it is")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument(
        "--port",
        type=int,
        required=True,
        help="ArduPilot: TCP port to listen on; PX4: UDP port to send to (14540 + i)",
    )
    s.add_argument(
        "--listen-port", type=int, help="PX4: UDP port to listen on (default: --port + 40)"
    )
    s.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    s.add_argument(
        "--param",
        dest="params",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a limit parameter (WPNAV_SPEED=500, MPC_XY_VEL_MAX=8, ...)",
    )
    s.add_argument(
        "--speed", type=positive_number, default=1.0, help="vehicle seconds per wall second"
    )
    s.add_argument(
        "--ekf-settle",
        type=non_negative_number,
        default=None,
        help="vehicle s before arming is accepted (default 20 ArduPilot, 3 PX4)",
    )
    s.add_argument("--dt", type=positive_number, default=0.05, help="physics step (vehicle s)")
    _common(s)

    w = subparsers.add_parser("swarm", help="start or stop a whole swarm")
    wsub = w.add_subparsers(dest="swarm_command", required=True, parser_class=type(w))
    up = wsub.add_parser("up", help="one agent (and vehicle) per UAV, a live table, a flight log")
    up.add_argument("scenario", help="a built-in scenario name or a TOML file")
    up.add_argument("--vehicles", choices=("sim", "external"), default="sim")
    up.add_argument(
        "--mavlink-base", default="tcp:127.0.0.1:5760", help="ArduPilot UAV i at port + 10 i"
    )
    up.add_argument(
        "--px4-base",
        default="udpin:127.0.0.1:14540",
        help="PX4 UAV i at udpin port + i (its vehicle listens on port + 40 + i)",
    )
    up.add_argument(
        "--autopilot",
        default="ardupilot",
        help="ardupilot, px4, or one per UAV in scenario order (ardupilot,ardupilot,px4,px4)",
    )
    up.add_argument("--radio", default=None, help="a multicast udp:// URL for every agent")
    up.add_argument(
        "--radio-base", default="127.0.0.1:14650", help="unicast HOST:PORT, UAV i at port + i"
    )
    up.add_argument(
        "--out", type=path_arg, default=None, help="run folder (default runs/field-NAME)"
    )
    up.add_argument(
        "--duration",
        type=positive_number,
        help="mission length (s of vehicle time; default: the scenario's duration)",
    )
    up.add_argument("--speed", type=positive_number, default=1.0, help="vehicle-sim speed-up")
    up.add_argument(
        "--ekf-settle",
        type=non_negative_number,
        default=None,
        help="vehicle-sim: s before arming (default 20 ArduPilot, 3 PX4)",
    )
    up.add_argument(
        "--key-file", type=Path, help="swarm key (default: a fresh one in the run folder)"
    )
    up.add_argument(
        "--timeout", type=positive_number, help="wall s after which everything is stopped"
    )
    up.add_argument("--quiet", action="store_true", help="no live table, no summary")
    up.add_argument(
        "--agent-flag",
        dest="agent_flags",
        action="append",
        default=[],
        metavar="FLAG",
        help="pass a flag to every agent, e.g. --agent-flag=--start-timeout=30",
    )
    _common(up)
    down = wsub.add_parser("down", help="land and stop the swarm of a run folder")
    down.add_argument("run_dir", type=Path, nargs="?", default=None)
    down.add_argument("--timeout", type=positive_number, default=90.0)
    homes = wsub.add_parser("homes", help="where each SITL instance must start")
    homes.add_argument("scenario")
    homes.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    _common(homes)
    kill = wsub.add_parser("kill", help="stage a UAV's failure: kill its agent (SIGKILL)")
    kill.add_argument("id", help="the UAV, e.g. L12")
    kill.add_argument("run_dir", type=Path, nargs="?", default=None)
    kill.add_argument("--vehicle", action="store_true", help="kill its vehicle-sim too")
    status = wsub.add_parser("status", help="the agents' status of a run folder, dead ones too")
    status.add_argument("run_dir", type=Path, nargs="?", default=None)

    m = subparsers.add_parser("metrics", help="metrics.json from a field flight log")
    m.add_argument("flight_log", type=Path, help="flight.parquet, a run folder, or an agent log")
    m.add_argument("--out", type=path_arg, required=True, help="folder to write metrics.json into")


# --------------------------------------------------------------------------- commands


def _scenario(spec: str, overrides: list[str]) -> Any:
    from simfc import scenario
    from simfc.world import build_world

    sc = scenario.load(spec, overrides)
    build_world(sc)
    return sc


def cmd_agent(args: argparse.Namespace) -> int:
    from simfc.field.agent import AgentConfig, run_agent
    from simfc.field.radio import RadioSpec, load_peers
    from simfc.field.vehicle import parse_endpoint
    from simfc.field.wire import load_key
    from simfc.world import build_world, run_duration_s

    sc = _scenario(args.scenario, args.overrides)
    h = build_world(sc).hierarchy
    index = h.index(args.uav_id)
    ref = Reference.parse(args.ref)
    key = load_key(args.key_file)
    radio = RadioSpec.parse(args.radio)
    peers = load_peers(args.peers, h) if args.peers is not None else None
    if not radio.multicast and peers is None:
        raise InputError("--peers", "a unicast --radio needs a peer list (--peers FILE)")
    parse_endpoint(args.mavlink)
    if not (args.rss in ("auto", "model") or args.rss.startswith("iw:")):
        raise InputError("--rss", f"expected auto, model or iw:IFACE, got {args.rss!r}")
    cfg = AgentConfig(
        scenario=sc,
        index=index,
        mavlink=args.mavlink,
        radio=radio,
        peers=peers,
        key=key,
        ref=ref,
        log_path=args.log,
        status_path=args.status,
        duration_s=args.duration or run_duration_s(sc),
        connect_timeout_s=args.connect_timeout,
        link_timeout_s=args.link_timeout,
        arm_timeout_s=args.arm_timeout,
        start_timeout_s=args.start_timeout,
        on_stop=args.on_stop,
        rss=args.rss,
        max_age_s=args.max_age,
        autopilot=args.autopilot,
        orphan_timeout_s=args.orphan_timeout,
        set_vehicle_limits=args.set_vehicle_limits,
    )
    if args.status is not None:
        args.status.parent.mkdir(parents=True, exist_ok=True)
    return run_agent(cfg)


def cmd_vehicle_sim(args: argparse.Namespace) -> int:
    import signal

    from simfc.field import autopilot
    from simfc.field.vehicle_server import UdpVehicleServer, VehicleServer
    from simfc.field.vehicle_sim import VehicleSim, parse_params
    from simfc.field.vehicle_sim_px4 import PX4Sim
    from simfc.world import build_world

    sc = _scenario(args.scenario, args.overrides)
    index = build_world(sc).hierarchy.index(args.uav_id)
    ref = Reference.parse(args.ref)
    px4 = args.autopilot == "px4"
    listen = args.listen_port if args.listen_port is not None else args.port + 40
    for flag, port in (("--port", args.port), ("--listen-port", listen)):
        if not 0 < port < 65536:
            raise InputError(flag, f"not a port: {port}")
    params = parse_params(args.params, autopilot.get(args.autopilot))
    kind = PX4Sim if px4 else VehicleSim
    sim = kind(
        sc, index, ref, speed=args.speed, ekf_settle_s=args.ekf_settle, dt_s=args.dt, params=params
    )

    async def main() -> None:
        server: VehicleServer | UdpVehicleServer = (
            UdpVehicleServer(sim, args.host, args.port, listen)
            if px4
            else VehicleServer(sim, args.host, args.port)
        )
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, server.stopped.set)
        try:
            server.open()
        except OSError as exc:
            raise InputError(
                "--port", f"cannot listen on {args.host}:{args.port} ({exc.strerror or exc})"
            ) from None
        print(
            f"vehicle {args.uav_id} (home {sim.home}) on {server.endpoint}, x{args.speed:g}",
            flush=True,
        )
        try:
            await server.run()
        finally:
            server.close()

    asyncio.run(main())
    return 0


def cmd_swarm(args: argparse.Namespace) -> int:
    from simfc.field import swarm_up
    from simfc.world import build_world, run_duration_s

    if args.swarm_command == "down":
        run_dir = args.run_dir or _latest_run()
        return swarm_up.down(run_dir, args.timeout)
    if args.swarm_command == "kill":
        return swarm_up.kill(args.run_dir or _latest_run(), args.id, args.vehicle)
    if args.swarm_command == "status":
        from rich.console import Console

        run_dir = args.run_dir or _latest_run()
        if not (run_dir / "status").is_dir():
            raise InputError("run_dir", f"{run_dir} is not a swarm run folder (no status/)")
        Console().print(swarm_up.folder_table(run_dir))
        return 0
    sc = _scenario(args.scenario, args.overrides)
    ref = Reference.parse(args.ref)
    if args.swarm_command == "homes":
        for uid, k, home in swarm_up.sitl_homes(sc, ref):
            if args.autopilot == "px4":
                print(
                    f"{uid}: PX4_HOME_LAT={home.lat_deg:.7f} PX4_HOME_LON={home.lon_deg:.7f} "
                    f"PX4_HOME_ALT={home.alt_m:.2f} PX4_SIM_MODEL=sihsim_quadx "
                    f"build/px4_sitl_default/bin/px4 -i {k}"
                    f"   # MAV_SYS_ID {k + 1}; offboard link udpin:127.0.0.1:{14540 + k}"
                )
            else:
                print(
                    f"{uid}: sim_vehicle.py -v ArduCopter -I {k} --sysid {k + 1} "
                    f"--custom-location={home},0"
                )
        return 0
    host, port = swarm_up.parse_mavlink_base(args.mavlink_base)
    px4_host, px4_port = swarm_up.parse_px4_base(args.px4_base)
    autopilots = swarm_up.parse_autopilots(args.autopilot, len(build_world(sc).hierarchy.ids))
    r_host, _, r_port = args.radio_base.rpartition(":")
    if not r_host or not r_port.isdigit():
        raise InputError("--radio-base", f"expected HOST:PORT, got {args.radio_base!r}")
    if args.radio is not None:
        from simfc.field.radio import RadioSpec

        if not RadioSpec.parse(args.radio).multicast:
            raise InputError(
                "--radio", "swarm up takes a multicast group here (unicast: --radio-base)"
            )
    if args.key_file is not None:
        from simfc.field.wire import load_key

        load_key(args.key_file)
    out = args.out or Path("runs") / f"field-{sc.scenario.name}"
    from simfc.outdir import check_out_dir

    spec = Path(args.scenario)
    check_out_dir(out, swarm_up.RUN_FOLDER_FILES, [spec if spec.is_file() else None])
    cfg = swarm_up.SwarmConfig(
        scenario=sc,
        vehicles=args.vehicles,
        mavlink_host=host,
        mavlink_port=port,
        autopilots=autopilots,
        px4_host=px4_host,
        px4_port=px4_port,
        out=out,
        ref=ref,
        radio=args.radio,
        radio_host=r_host,
        radio_port=int(r_port),
        duration_s=args.duration or run_duration_s(sc),
        speed=args.speed,
        ekf_settle_s=args.ekf_settle,
        key_file=args.key_file.resolve() if args.key_file else None,
        timeout_s=args.timeout,
        live=not args.quiet and sys.stdout.isatty(),
        agent_flags=tuple(args.agent_flags),
    )
    code = swarm_up.run_up(cfg)
    if not args.quiet:
        _print_summary(cfg.out)
    return code


def _latest_run() -> Path:
    runs = sorted(Path("runs").glob("field-*/swarm.pid"), key=lambda p: p.stat().st_mtime)
    if not runs:
        raise InputError("run_dir", "no running swarm under runs/ (give the run folder)")
    return runs[-1].parent


def _print_summary(out: Path) -> None:
    import json

    from simfc import report

    try:
        metrics = json.loads((out / "metrics.json").read_text())
    except (OSError, ValueError):
        return
    from rich.console import Console

    console = Console()
    console.print(report.run_table(metrics))
    for line in report.claim_lines(metrics):
        console.print(line, markup=False, highlight=False)
    console.print(f"flight in {out}/ (flight.parquet, events.jsonl, metrics.json, log/)")


def cmd_metrics(args: argparse.Namespace) -> int:
    from simfc.field.flightlog import flight_metrics, read_flight
    from simfc.outdir import check_folder
    from simfc.results import atomic_file, metrics_json

    if not args.flight_log.exists():
        raise InputError("FLIGHT_LOG", f"{args.flight_log} does not exist")
    check_folder(args.out)
    metrics = flight_metrics(read_flight(args.flight_log))
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_file(args.out / "metrics.json") as tmp:
        tmp.write_text(metrics_json(metrics))
    print(f"metrics in {args.out / 'metrics.json'}")
    return 0


FIELD_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "agent": cmd_agent,
    "vehicle-sim": cmd_vehicle_sim,
    "swarm": cmd_swarm,
    "metrics": cmd_metrics,
}

"""``bench hub``: serve a bench bus in the socketcand protocol (see :mod:`bench.bus.socketcand`)."""

from __future__ import annotations

import argparse
import json
import sys

from bench.cli._common import command_parser
from bench.cli.options import (
    add_bus_arguments,
    add_duration_argument,
    add_listen_address_argument,
    add_quiet_argument,
    add_session_arguments,
    add_stats_json_argument,
    add_tx_safety_arguments,
    bus_settings,
    tx_safety,
)


def add_subparser(sub) -> None:
    p = command_parser(
        sub,
        "hub",
        help="serve a bus on a loopback TCP port (socketcand protocol) for can.viewer, cantools monitor, bench dash",
        description="Serve a bus on a TCP port in the socketcand protocol, so that anything python-can "
        "speaks to can join it from another process without vcan or root: 'bench dash --bus "
        "socketcand:127.0.0.1:29536', 'python -m can.viewer -i socketcand -c can0 --bus-kwargs "
        "host=127.0.0.1 port=29536', 'cantools monitor -i socketcand -c can0 --bus-kwargs host=127.0.0.1 "
        "port=29536 DBC', a script with can.Bus(interface='socketcand', host=..., port=..., channel='can0'). "
        "Without --bus or --channel it serves a new in-process bus, channel can0, that its clients share. "
        "Each client has a bounded queue: a client that reads too slowly loses (and is told in the stats "
        "line) its oldest frames instead of holding up the bus. Frames from clients pass the transmit "
        "guard: any id on a simulated bus (in-process, virtual:, vcan*), the allow-list of --session's "
        "--node where given, nothing on a real bus without one. Ctrl-C or SIGTERM stops it.",
        examples="""
        bench hub
        bench hub 127.0.0.1:29537 --channel can0 --channel can1
        bench hub --bus vcan0
        bench hub --channel car=pcan:PCAN_USBBUS1 --bitrate 500000 --listen-only
        bench hub --channel can0=vcan0 --session sessions/bench_bms_hil.yaml --node dashboard
        bench hub --listen-address 0.0.0.0 --port 29536
        """,
    )
    p.add_argument(
        "address",
        nargs="?",
        metavar="[HOST:]PORT",
        help="where to listen: a loopback address and port (default 127.0.0.1:29536, socketcand's; "
        "port 0 = any free port, printed at start)",
    )
    add_listen_address_argument(p)
    p.add_argument("--port", type=int, default=None, metavar="N", help="the port (instead of [HOST:]PORT)")
    p.add_argument(
        "--channel",
        action="append",
        default=[],
        metavar="NAME[=BUS]",
        help="serve bus BUS (a --bus spec) under channel NAME, or with NAME alone a new in-process bus "
        "(repeatable; default: can0, in-process)",
    )
    add_bus_arguments(
        p,
        help_suffix=". Served as channel DEVICE for SocketCAN devices (vcan0), else as can0 (like --channel)",
        interface_flags=False,  # --channel names a served channel here
    )
    add_tx_safety_arguments(
        p,
        listen_only_help="clients may not send anything (their frames are dropped and counted)",
        allow_tx_help="with --session: clients may send the node's allow-list on a real interface",
    )
    add_session_arguments(
        p,
        session_help="with --node: clients may send only the ids the session assigns to that node",
        node_help="the session node whose allow-list the clients get (e.g. a dashboard with commands: true)",
    )
    p.add_argument(
        "--queue",
        type=int,
        default=None,
        metavar="FRAMES",
        help="frames queued per client before its oldest are dropped (default 10000)",
    )
    p.add_argument(
        "--stats-every",
        type=float,
        default=10.0,
        metavar="S",
        help="print the stats line every S seconds (default 10; 0 = only at the end)",
    )
    add_duration_argument(p, help="stop after S seconds")
    add_stats_json_argument(p, help="write the hub's figures (clients, frames, drops, refusals) as JSON")
    add_quiet_argument(p, help="print only the start line and errors")
    p.set_defaults(func=run)


def _channels(args: argparse.Namespace) -> list[tuple[str, str | None]]:
    from bench.bus.socketcand import channel_name_for
    from bench.core.errors import ParameterError

    out: list[tuple[str, str | None]] = []
    for item in args.channel:
        name, sep, spec = item.partition("=")
        name, spec = name.strip(), spec.strip()
        if not name or (sep and not spec):
            raise ParameterError(f"--channel {item!r}: expected NAME or NAME=BUS, e.g. can0 or can1=vcan1")
        out.append((name, spec or None))
    if args.bus:
        out.append((channel_name_for(args.bus), args.bus))
    return out or [(channel_name_for(None), None)]


def run(args: argparse.Namespace) -> int:
    from bench.bus.socketcand import DEFAULT_QUEUE_FRAMES, HubJob, parse_serve_address, run_hub
    from bench.core.errors import ParameterError
    from bench.core.outputs import open_output

    address = args.address
    if args.port is not None:
        host_only = address is not None and (
            (address.startswith("[") and address.endswith("]")) or (":" not in address and not address.isdigit())
        )
        if address is not None and not host_only:
            raise ParameterError("give the port once: in [HOST:]PORT or with --port")
        address = f"{address}:{args.port}" if address else str(args.port)
    host, port = parse_serve_address(address, listen_address=args.listen_address)
    if not args.stats_every >= 0:
        raise ParameterError(f"--stats-every must be >= 0 s, got {args.stats_every}")
    job = HubJob(
        channels=_channels(args),
        host=host,
        port=port,
        bus=bus_settings(args),
        tx=tx_safety(args),
        session=args.session,
        node=args.node,
        queue_frames=DEFAULT_QUEUE_FRAMES if args.queue is None else args.queue,
        duration_s=args.duration,
        stats_every_s=args.stats_every,
    )

    def log(line: str) -> None:
        if not args.quiet or line.startswith("hub: serving"):
            print(line, file=sys.stderr, flush=True)

    summary = run_hub(job, log=log)
    if args.stats_json:
        with open_output(args.stats_json, flag="--stats-json") as f:
            json.dump(summary, f, indent=2)
    return 0

"""``bench dash``: the live terminal dashboard of a bus (see :mod:`bench.dashboard`)."""

from __future__ import annotations

import argparse

from bench.bus.load import Stuffing
from bench.cli._common import command_parser
from bench.cli.options import (
    add_bus_arguments,
    add_duration_argument,
    add_loop_argument,
    add_speed_argument,
    add_strict_argument,
    add_tx_safety_arguments,
    add_vehicle_argument,
    bus_settings,
    tx_safety,
)


def add_subparser(sub) -> None:
    p = command_parser(
        sub,
        "dash",
        help="live bus monitor and bench dashboard: frame table, trace, signals, bus load, node health",
        description="A CAN monitor of a bus (or of a log played into one): a frame table with one row per "
        "channel and id (count, rate, cycle time and jitter against the DBC's GenMsgCycleTime, DLC, data "
        "with changed bytes highlighted, decoded signals), a trace like 'candump -ta', sparklines of picked "
        "signals, and the bus load per channel in the log's time. When a bench run feeds the bus it adds the "
        "bench panels: logged vehicle against the simulated powertrain, battery energy, node health. Keys: "
        "tab (or 1/2/3) views, / filter as you type, s sort, arrows/PgUp/PgDn scroll, p pause the trace, "
        "g pick a signal, q quit; with a bench run also space pause/resume the replay, r reset the energy "
        "counters, c clear faults (sent as BENCH_CMD frames).",
        examples="""
        bench dash --bus vcan0 --vehicle dbc/c30_electric.yaml
        bench dash --bus can0 --listen-only --dbc my_car.dbc --bitrate 500000
        bench dash --from-log recordings/S2.blf --vehicle dbc/c30_electric.yaml --speed 5
        bench dash --from-log logger.blf --dbc body.dbc --dbc chassis.dbc
        """,
    )
    add_bus_arguments(p)
    add_tx_safety_arguments(p)
    add_vehicle_argument(p, required=False, help="logged-vehicle profile (YAML) whose signals are shown as 'logged'")
    p.add_argument(
        "--dbc",
        metavar="FILE",
        action="append",
        default=[],
        help="DBC to decode with (repeatable); its GenMsgCycleTime is the cycle the jitter is measured against",
    )
    add_strict_argument(p)
    p.add_argument(
        "--bms-soc",
        metavar="MSG.SIGNAL",
        help="an external BMS's SOC [%%] in one of the --dbc files "
        "(default: BMS_Status.SOC when dbc/ecu_bms.dbc is given)",
    )
    p.add_argument(
        "--stuffing",
        choices=[s.value for s in Stuffing],
        default=Stuffing.WORST.value,
        help="stuff bits counted in the bus load: worst (default, as canbusload), none, or exact "
        "(the frame's real stuff bits; about 25 µs of CPU per new payload)",
    )
    p.add_argument(
        "--refresh",
        type=float,
        default=10.0,
        metavar="HZ",
        help="redraw rate, 1-60 Hz (default 10; what a screen costs is on the Performance page of the docs)",
    )
    add_duration_argument(p)
    p.add_argument("--ascii", action="store_true", help="ASCII sparklines (for terminals without UTF-8)")
    g = p.add_argument_group("playing a log (no bus needed)")
    g.add_argument(
        "--from-log",
        metavar="REC",
        help="play REC into an in-process virtual bus and show it "
        "(the player obeys the pause/resume keys, as the replay node does)",
    )
    add_speed_argument(
        g,
        allow_max=False,
        help="with --from-log: time scale (default 1); with --bus: the speed of the replay feeding the bus, "
        "so rates and load are shown per second of the log (the wall rate beside)",
    )
    add_loop_argument(g, help="with --from-log: passes, 0 = forever (default 1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from bench.dashboard.live import DashJob, run_live_dashboard

    return run_live_dashboard(
        DashJob(
            bus=bus_settings(args),
            tx=tx_safety(args),
            vehicle=args.vehicle,
            dbcs=list(args.dbc),
            dbc_strict=args.dbc_strict,
            bms_soc=args.bms_soc,
            stuffing=args.stuffing,
            refresh_hz=args.refresh,
            duration_s=args.duration,
            ascii_only=True if args.ascii else None,
            from_log=args.from_log,
            speed=args.speed,
            loop=args.loop,
        )
    )

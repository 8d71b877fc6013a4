"""``bench ecu bms|inverter --bus SPEC``: emulate an external ECU, optionally misbehaving."""

from __future__ import annotations

import argparse
import sys

from bench.cli._common import command_parser
from bench.cli.options import (
    add_bus_arguments,
    add_duration_argument,
    add_session_arguments,
    add_strict_argument,
    add_tx_safety_arguments,
    babble_rate_hz,
    bus_settings,
    finite_number,
    nonneg_seconds,
    tx_safety,
)
from bench.ecu.faults import KINDS, FaultSpec


def add_subparser(sub) -> None:
    p = command_parser(
        sub,
        "ecu",
        help="emulate a BMS or an inverter controller (with fault injection)",
        description="Emulate an external ECU on a bus for tests and demos. The BMS reads BMS_PackMeas "
        "(pack current, voltage, cell temperature), counts coulombs and derates, and sends BMS_Status and "
        "BMS_Limits; the inverter reads INV_TrqReq and INV_RigState and sends INV_Status (actual torque, "
        "speed, DC current). Frames carry the alive counters and checksums their DBC defines. "
        f"--fault injects one misbehaviour ({', '.join(KINDS)}) from --fault-at for --fault-for seconds.",
        examples="""
        bench ecu bms --bus virtual:hil
        bench ecu inverter --bus vcan0 --fault silence --fault-at 10 --fault-for 2
        bench ecu bms --bus virtual:hil --fault out_of_range --fault-signal SOC --fault-at 5
        bench ecu bms --bus virtual:hil --fault babble --babble-hz 5000 --duration 20
        bench ecu --session sessions/bench_bms_hil.yaml --node bms_emulator
        """,
    )
    p.add_argument("kind", nargs="?", choices=("bms", "inverter"), help="which ECU (or take it from --session)")
    add_session_arguments(
        p,
        session_help="run the emulator node NODE of this session file "
        "(its ECU, DBC, bus and faults; command-line flags add to them)",
        node_help="with --session: which emulator node (default: the only one)",
        node_metavar="NODE",
    )
    add_bus_arguments(p)
    add_tx_safety_arguments(p)
    p.add_argument(
        "--dbc", metavar="FILE", help="the ECU's database (default: dbc/ecu_bms.dbc or dbc/ecu_inverter.dbc)"
    )
    add_strict_argument(p)
    add_duration_argument(p, help="stop after S seconds (default: until Ctrl-C)")
    g = p.add_argument_group("fault injection")
    g.add_argument("--fault", choices=KINDS, help="misbehaviour to inject")
    g.add_argument(
        "--fault-at", type=nonneg_seconds, default=0.0, metavar="S", help="start it S seconds after start (default 0)"
    )
    g.add_argument("--fault-for", type=nonneg_seconds, metavar="S", help="for S seconds (default: until the end)")
    g.add_argument(
        "--fault-message", metavar="NAME", help="message to disturb (default: the main one; 'all' for every message)"
    )
    g.add_argument("--fault-signal", metavar="NAME", help="out_of_range: the signal (default: SOC / TorqueAct)")
    g.add_argument("--delay", type=nonneg_seconds, metavar="S", help="delay: added latency (default 5 cycle times)")
    g.add_argument(
        "--babble-hz",
        type=babble_rate_hz,
        default=2000.0,
        metavar="HZ",
        help="babble: repeated frames per second (default 2000); at most what the bus carries: "
        "10638 at 500 kbit/s (and without --bitrate), 21276 at 1 Mbit/s",
    )
    p.add_argument("--soc0", type=finite_number, metavar="PCT", help="bms: initial SOC [%%] (default 80)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from bench.hil.ecu_runner import EcuJob, run_emulator

    faults = []
    if args.fault:
        faults.append(
            FaultSpec(
                args.fault,
                at_s=args.fault_at,
                for_s=args.fault_for or None,
                message=args.fault_message,
                signal=args.fault_signal,
                delay_s=args.delay,
                babble_hz=args.babble_hz,
            )
        )
    job = EcuJob(
        kind=args.kind,
        session=args.session,
        node=args.node,
        bus=bus_settings(args),
        tx=tx_safety(args),
        dbc=args.dbc,
        dbc_strict=args.dbc_strict,
        faults=faults,
        soc0_pct=args.soc0,
        duration_s=args.duration,
    )
    r = run_emulator(job, on_start=lambda line: print(line, file=sys.stderr))
    held = f", {r.refused} held back (listen-only)" if r.listen_only else ""
    print(
        f"bench ecu {r.kind}: sent {r.sent} frames ({r.failed} failed{held}), {r.injected} altered by the fault, "
        f"{r.bad_inputs} bad input frames",
        file=sys.stderr,
    )
    return 0

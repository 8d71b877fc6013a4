"""``bench ecu bms|inverter --bus SPEC``: emulate an external ECU, optionally misbehaving."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading

from bench.bus.spec import add_bus_arguments, bus_from_args, parse_bus_spec
from bench.cli._common import command_parser
from bench.core.clock import MonotonicClock
from bench.codec.protected import ProtectedDatabase
from bench.ecu.faults import KINDS, FaultSpec
from bench.core.errors import SessionError
from bench.hil.session import DEFAULT_DBC, ECU_NODE, emulator_class
from bench.bus.txsafety import add_tx_safety_arguments, make_tx_guard


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError("must be >= 0 seconds")
    return v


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
    p.add_argument("--session", metavar="FILE", help="run the emulator node NODE of this session file "
                   "(its ECU, DBC, bus and faults; command-line flags add to them)")
    p.add_argument("--node", metavar="NODE", help="with --session: which emulator node (default: the only one)")
    add_bus_arguments(p)
    add_tx_safety_arguments(p)
    p.add_argument("--dbc", metavar="FILE", help="the ECU's database (default: dbc/ecu_bms.dbc or dbc/ecu_inverter.dbc)")
    p.add_argument("--duration", type=_seconds, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    g = p.add_argument_group("fault injection")
    g.add_argument("--fault", choices=KINDS, help="misbehaviour to inject")
    g.add_argument("--fault-at", type=_seconds, default=0.0, metavar="S", help="start it S seconds after start (default 0)")
    g.add_argument("--fault-for", type=_seconds, metavar="S", help="for S seconds (default: until the end)")
    g.add_argument("--fault-message", metavar="NAME", help="message to disturb (default: the main one; 'all' for every message)")
    g.add_argument("--fault-signal", metavar="NAME", help="out_of_range: the signal (default: SOC / TorqueAct)")
    g.add_argument("--delay", type=_seconds, metavar="S", help="delay: added latency (default 5 cycle times)")
    g.add_argument("--babble-hz", type=float, default=2000.0, metavar="HZ", help="babble: repeated frames per second (default 2000)")
    p.add_argument("--soc0", type=float, metavar="PCT", help="bms: initial SOC [%%] (default 80)")
    p.set_defaults(func=run)


def _from_session(args: argparse.Namespace) -> tuple[ProtectedDatabase, list[FaultSpec]]:
    """Kind, bus and faults of an emulator node of ``--session`` (sets them on ``args``)."""
    from bench.hil.session_file import load_session

    s = load_session(args.session)
    emus = [n for n in s.nodes.values() if n.kind == "ecu"]
    if args.node is None:
        if len(emus) != 1:
            names = ", ".join(n.name for n in emus) or "none"
            raise SessionError(f"{args.session}: name the emulator node with --node (emulator nodes: {names})")
        node = emus[0]
    else:
        node = s.nodes.get(args.node)
        if node is None or node.kind != "ecu":
            names = ", ".join(n.name for n in emus) or "none"
            raise SessionError(f"{args.session}: no emulator node {args.node!r} (emulator nodes: {names})")
    kind = node.emulate
    if args.kind is not None and args.kind != kind:
        raise SessionError(f"{args.session}: node {node.name} emulates kind {kind}, not {args.kind}")
    args.kind = kind
    bus = s.buses[node.bus]
    if args.bus is None:
        args.bus = str(bus.spec)
        args.bitrate = args.bitrate or bus.bitrate
    args.listen_only = args.listen_only or bus.listen_only
    args.allow_tx = args.allow_tx or bus.allow_tx
    if node.db is None:  # the loader gives every emulator node its DBC
        raise SessionError(f"{args.session}: node {node.name}: no DBC")
    return node.db, s.emulator_faults(node.name)


def run(args: argparse.Namespace) -> int:
    if args.session:
        db, faults = _from_session(args)
    elif args.kind is None:
        raise SessionError("name the ECU (bms or inverter), or give --session FILE")
    else:
        db, faults = ProtectedDatabase(args.dbc or DEFAULT_DBC[args.kind]), []
    if args.fault:
        faults = faults + [FaultSpec(args.fault, at_s=args.fault_at, for_s=args.fault_for or None, message=args.fault_message,
                                signal=args.fault_signal, delay_s=args.delay, babble_hz=args.babble_hz)]
    kw = {}
    if args.kind == "bms" and args.soc0 is not None:
        from bench.ecu.bms import BmsParams

        kw["params"] = BmsParams(soc0_pct=args.soc0)
    cls = emulator_class(args.kind)
    cls(db, None, faults=faults, **kw)  # validate before touching the bus
    spec = parse_bus_spec(args.bus)
    ids = [pm.frame_id for pm in db.sent_by(ECU_NODE[args.kind])]
    stop = threading.Event()
    with bus_from_args(args) as bus:
        tx = make_tx_guard(bus, spec, ids, args, name=f"ecu {args.kind}")
        emu = cls(db, tx, faults=faults, **kw)
        old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
        try:
            what = "listen-only, sending nothing" if tx.listen_only else "sending " + ", ".join(pm.name for pm in emu.outputs)
            plan = "; ".join(f"fault {f.kind} at {f.at_s:g} s" + (f" for {f.for_s:g} s" if f.for_s else "") for f in faults)
            print(f"bench ecu {args.kind}: on {spec}, {what}" + (f"; {plan}" if plan else ""), file=sys.stderr)
            emu.run(bus, MonotonicClock(), stop, duration_s=args.duration)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, old)
        injected = sum(i.injected for i in emu.injectors)
        held = f", {tx.refused} held back (listen-only)" if tx.listen_only else ""
        print(f"bench ecu {args.kind}: sent {tx.sent} frames ({tx.failed} failed{held}), {injected} altered by the fault, "
              f"{emu.bad_inputs} bad input frames", file=sys.stderr)
    return 0

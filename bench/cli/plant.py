"""``bench plant``: the simulated electric powertrain as a real-time node on a CAN bus."""

from __future__ import annotations

import sys
import threading

from bench.bus.spec import add_bus_arguments, bus_from_args, parse_bus_spec
from bench.cli._common import add_node_run_arguments, command_parser, node_clock, stop_on_signals, write_stats_json


def add_subparser(sub) -> None:
    p = command_parser(
        sub,
        "plant",
        help="run a plant (simulated EV powertrain) in real time on the bus",
        description=(
            "Step the plant every --dt seconds on absolute deadlines. Inputs: BENCH_FEXT (F_ext and the "
            "reference speed, from bench estimate) and BENCH_AUX (auxiliary current, optional). Outputs: "
            "BENCH_DRIVER, BENCH_MOTOR, BENCH_BATT, BENCH_SOC, BENCH_STATUS_PLANT, BENCH_HEALTH_PLANT at "
            "their dbc/bench.dbc cycle times. A missing BENCH_FEXT is held for --hold seconds, then the "
            "plant goes safe (zero torque, NodeState SAFE, fault bit 0) until it returns. Ctrl-C or "
            "SIGTERM stops and prints step compute time and lateness (p50/p99/max) and late steps."
        ),
        examples="""
            bench plant --bus virtual:demo --plant c30_electric
            bench plant --bus vcan0 --plant v60_ev --hold 0.3 --stats-json plant.json
            bench plant --bus vcan0 --plant c30_range_extender --soc-initial 0.32 --set genset.soc_on=0.3
            bench plant --session sessions/bench_bms_hil.yaml --stats-json plant.json
            bench plant --session sessions/bench_inverter_hil.yaml --node plant --bus virtual:rig
        """,
    )
    p.add_argument("--plant", metavar="PLANT", help="plant name (plants/NAME.yaml) or path (default: the session's)")
    p.add_argument("--session", metavar="FILE",
                   help="run the plant node of this session file: its bus, plant, step and tx policy, and its "
                        "external ECUs in the loop (BMS limits / inverter torque; their faults → torque 0)")
    p.add_argument("--node", metavar="NAME", help="with --session: which plant node (default: the only one)")
    add_bus_arguments(p)
    from bench.bus.txsafety import add_tx_safety_arguments

    add_tx_safety_arguments(p)
    p.add_argument("--dt", type=float, default=None, metavar="S", help="fixed step [s] (default: the session's step_ms, else 0.01)")
    p.add_argument("--hold", type=float, default=0.5, metavar="S", help="hold a missing input this long before the safe state (default 0.5)")
    p.add_argument("--aux-current", type=float, default=0.0, metavar="A", help="aux current without BENCH_AUX [A] (default 0)")
    p.add_argument("--soc-initial", type=float, default=None, metavar="SOC", help="start SOC 0..1 (default: the plant's)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE", help="override a plant parameter (repeatable)")
    add_node_run_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.core.errors import BenchError, ParameterError
    from bench.plant.params import load_plant, parse_overrides
    from bench.hil.plant_node import PlantNode
    from bench.bus.txsafety import make_tx_guard

    session = node_cfg = None
    if args.session:
        session, node_cfg = _session_node(args)
    elif args.node:
        raise ParameterError("--node needs --session")
    if args.plant is None:
        raise ParameterError("give --plant PLANT (or --session FILE)")
    if args.bus is None:
        raise ParameterError("give --bus SPEC (or --session FILE)")
    if args.dt is None:
        args.dt = session.step_s if session is not None else 0.01
    if not 0.0005 <= args.dt <= 1.0:
        raise ParameterError(f"--dt must be within [0.0005, 1] s (got {args.dt})")
    if not args.hold >= 0:
        raise ParameterError(f"--hold must be >= 0 s (got {args.hold})")
    if args.duration is not None and not args.duration > 0:
        raise ParameterError(f"--duration must be > 0 s (got {args.duration})")
    overrides = parse_overrides(args.sets)
    if args.soc_initial is not None:
        overrides["battery.soc_initial"] = args.soc_initial
    params = load_plant(args.plant, overrides)
    clock = node_clock(args)
    spec = parse_bus_spec(args.bus)
    stop = threading.Event()
    with bus_from_args(args) as bus:
        hil = external_motor = None
        ids = None
        if session is not None:
            hil = session.make_hil_node(None)
            if hil is not None:
                hil.step_s = args.dt
            external_motor = session.plant_sources.get("motor") is not None
            ids = session.allow_list(node_cfg.name)
            pol = session.tx_policy(node_cfg.name).as_args(args)
            for k, v in vars(pol).items():
                setattr(args, k, v)
        node = PlantNode(params, None, clock, dt_s=args.dt, hold_s=args.hold, aux_default_a=args.aux_current,
                         hil=hil, external_motor=bool(external_motor))
        if ids is not None and not args.listen_only:
            missing = set(node.ids()) - set(ids)
            if missing:  # the session loader builds both from the same adapters; never expected
                raise BenchError(f"{session.path}: node {node_cfg.name}: allow-list lacks " + ", ".join(f"0x{i:X}" for i in sorted(missing)))
        node.tx = make_tx_guard(bus, spec, node.ids() if ids is None else sorted(ids), args, name="plant")
        if hil is not None:
            hil.tx = node.tx
        if not args.quiet:
            ext = "" if hil is None else "; in the loop: " + ", ".join(f"{a.component} = ECU {a.ecu}" for a in hil.adapters)
            print(f"plant: {params.name} on {spec}, step {args.dt * 1e3:g} ms, hold {args.hold:g} s{ext}", file=sys.stderr)
        with stop_on_signals(stop):
            max_steps = None if args.duration is None else int(round(args.duration / args.dt))
            summary = node.run(bus, stop, max_steps=max_steps)
    if args.stats_json:
        write_stats_json(args.stats_json, summary)
    if not args.quiet:
        s = summary
        print(f"steps {s['steps']} (safe {s['safe_steps']}), frames in {s['rx_frames']} (bad {s['bad_frames']}, "
              f"counter errors {s['counter_errors']}), send failures {s['send_failures']}", file=sys.stderr)
        print(f"step compute p50 {s['compute_us_p50']:.0f} us, p99 {s['compute_us_p99']:.0f} us, max {s['compute_us_max']:.0f} us; "
              f"lateness p50 {s['lateness_us_p50']:.0f} us, p99 {s['lateness_us_p99']:.0f} us, max {s['lateness_us_max']:.0f} us; "
              f"late steps {s['late_steps']}, deadline misses {s['deadline_misses']}", file=sys.stderr)
        print(f"SOC {100 * s['soc']:.2f} %, {s['dist_km']:.3f} km, battery energy {s['energy_kwh']:.4f} kWh", file=sys.stderr)
        if "hil_safe_steps" in s:
            bms = "" if s.get("soc_bms") is None else f", BMS SOC {100 * s['soc_bms']:.2f} %"
            print(f"HIL: {s['hil_safe_steps']} safe steps, {s['hil_frames_sent']} frames sent to the ECUs/status, "
                  f"session state {s['hil_state']}, fault flags 0x{s['hil_fault_flags']:X}{bms}", file=sys.stderr)
    return 0


def _session_node(args):
    """The session and its plant node; fills --plant and --bus (and --bitrate) from them.

    :raises SessionError: no plant node, several without --node, an unknown or non-plant node.
    """
    from bench.core.errors import SessionError
    from bench.hil.session_file import load_session

    s = load_session(args.session)
    plants = [n for n in s.nodes.values() if n.kind == "plant"]
    if args.node is None:
        if len(plants) != 1:
            names = ", ".join(n.name for n in plants) or "none"
            raise SessionError(f"{args.session}: name the plant node with --node (plant nodes: {names})")
        node = plants[0]
    else:
        node = s.nodes.get(args.node)
        if node is None or node.kind != "plant":
            names = ", ".join(n.name for n in plants) or "none"
            raise SessionError(f"{args.session}: no plant node {args.node!r} (plant nodes: {names})")
    if args.plant is None and node.plant_path is not None:
        args.plant = str(node.plant_path)
    bus = s.buses[node.bus]
    if args.bus is None:
        args.bus = str(bus.spec)
        args.bitrate = args.bitrate or bus.bitrate
    return s, node

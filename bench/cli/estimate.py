"""``bench estimate``: the real-time F_ext estimator node on a bus."""

from __future__ import annotations

import sys
import threading

from bench.bus.spec import add_bus_arguments, bus_from_args, parse_bus_spec
from bench.cli._common import add_estimator_arguments, add_node_run_arguments, command_parser, node_clock, stop_on_signals, write_stats_json


def add_subparser(sub) -> None:
    from bench.bus.txsafety import add_tx_safety_arguments

    p = command_parser(
        sub,
        "estimate",
        help="estimate F_ext in real time from a logged vehicle's frames and publish BENCH_FEXT",
        description=(
            "Subscribe to the bus, decode the vehicle profile's signals and publish the road load "
            "F_ext = (T_prop - T_brake - m*r*dv/dt)/r and T_ext (thesis 4.3-4.9) in BENCH_FEXT with a "
            "validity flag and a stale mask, plus BENCH_AUX (electric: I_aux = I_batt - I_inv), the "
            "on-line road-load RLS (BENCH_ROADLOAD, BENCH_ROADLOAD_MG), BENCH_STATUS_EST and "
            "BENCH_HEALTH_EST (dbc/bench.dbc). Speed, T_prop and T_brake pass the same causal "
            "Butterworth filter, so the output is the low-passed F_ext delayed by the filter's group "
            "delay plus half a step (printed at start). A signal older than --stale-factor of its "
            "cycle times makes F_ext invalid until it returns. Ctrl-C or SIGTERM stops and prints the "
            "summary (latency from input frame to F_ext frame, compute time, stale events)."
        ),
        examples="""
            bench estimate --bus virtual:demo --vehicle dbc/c30_electric.yaml
            bench estimate --bus vcan0 --vehicle dbc/c30_diesel.yaml --cutoff 1.5 --stats-json est.json
            bench estimate --bus vcan0 --vehicle dbc/c30_electric.yaml --sync clock --rate 50 --duration 60
        """,
    )
    p.add_argument("--vehicle", required=True, metavar="PROFILE", help="the logged vehicle's profile: a YAML file, or a shipped name (c30_electric, c30_diesel)")
    add_bus_arguments(p)
    add_tx_safety_arguments(p)
    p.add_argument("--rate", type=float, default=100.0, metavar="HZ", help="output rate and filter design rate (default 100)")
    p.add_argument("--cutoff", type=float, default=2.0, metavar="HZ", help="Butterworth cutoff for speed and torques (default 2)")
    p.add_argument("--order", type=int, default=2, metavar="N", help="Butterworth order (default 2)")
    p.add_argument("--stale-factor", type=float, default=10.0, metavar="N",
                   help="a signal older than N cycle times (GenMsgCycleTime) is stale (default 10)")
    p.add_argument("--sync", choices=("frame", "clock"), default="frame",
                   help="step right after a needed input frame (default; falls back to the clock after 1.5 periods) "
                        "or strictly on the clock")
    add_estimator_arguments(p)
    add_node_run_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.core.errors import ParameterError
    from bench.estimator.realtime import EstimatorNode, RealtimeEstimator
    from bench.codec.profile import load_profile
    from bench.bus.txsafety import make_tx_guard

    if args.order < 1 or args.order > 8:
        raise ParameterError(f"--order must be 1..8 (got {args.order})")
    if args.duration is not None and not args.duration > 0:
        raise ParameterError(f"--duration must be > 0 s (got {args.duration})")
    profile = load_profile(args.vehicle)
    est = RealtimeEstimator(profile, rate_hz=args.rate, cutoff_hz=args.cutoff, order=args.order,
                            stale_factor=args.stale_factor, correct_diesel=not args.no_diesel_correction,
                            mass_compensate_kg=args.mass_compensate, inertia=_inertia(args, profile),
                            auto_zero=not args.no_auto_zero, engine_balance=not args.no_engine_balance)
    clock = node_clock(args)
    spec = parse_bus_spec(args.bus)
    stop = threading.Event()
    with bus_from_args(args) as bus:
        node = EstimatorNode(est, None, clock, sync=args.sync)
        node.tx = make_tx_guard(bus, spec, node.ids(), args, name="estimate")
        if not args.quiet:
            print(f"estimate: {profile.name} on {spec}, {args.rate:g} Hz, cutoff {args.cutoff:g} Hz, "
                  f"output delay {est.delay_s * 1e3:.0f} ms, stale after {args.stale_factor:g} cycles, sync {args.sync}",
                  file=sys.stderr)
        with stop_on_signals(stop):
            summary = node.run(bus, stop, duration_s=args.duration)
    if args.stats_json:
        write_stats_json(args.stats_json, summary)
    if not args.quiet:
        _print_summary(summary)
    return 0


def _inertia(args, profile):
    from bench.cli.forces import _inertia as parse

    return parse(args, profile)


def _print_summary(s: dict) -> None:
    e = s["estimator"]
    stale = ", ".join(f"{k} {v}" for k, v in e["stale_events"].items() if v) or "none"
    print(f"steps {s['steps']} (valid {e['valid_steps']}, invalid {e['invalid_steps']}), frames in {s['rx_frames']}, "
          f"send failures {s['send_failures']}", file=sys.stderr)
    print(f"latency input->F_ext p50 {s['latency_us_p50']:.0f} us, p99 {s['latency_us_p99']:.0f} us, max {s['latency_us_max']:.0f} us; "
          f"compute p99 {s['compute_us_p99']:.0f} us; late steps {s['late_steps']}, deadline misses {s['deadline_misses']}",
          file=sys.stderr)
    print(f"stale events: {stale}; decode: wrong length {e['decode']['wrong_length']}, bad values {e['decode']['bad_value']}",
          file=sys.stderr)
    if "rls" in s:
        r = s["rls"]
        print(f"road load (RLS): A {r['rls_a_n']:.1f} N, B {r['rls_b_n_per_mps']:.3f} N/(m/s), C {r['rls_c_n_per_mps2']:.4f} N/(m/s)^2"
              f" ({'valid' if r['rls_valid'] else 'not yet valid'}), mass {r['rls_mass_kg']:.0f} kg", file=sys.stderr)

"""``bench record --bus SPEC OUT``: log a bus to any python-can format."""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import threading

from bench.bus.spec import add_bus_arguments, bus_from_args
from bench.cli._common import command_parser, stop_on_signals
from bench.core.errors import ParameterError
from bench.recording.idfilter import selector_from_args
from bench.recording.reader import READ_SUFFIXES
from bench.recording.recorder import record


def _size(text: str) -> int:
    t = text.strip().upper()
    mult = 1
    for suffix, m in (("K", 1 << 10), ("M", 1 << 20), ("G", 1 << 30)):
        if t.endswith(suffix):
            t, mult = t[:-1], m
            break
    try:
        v = float(t) * mult
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a size (e.g. 500000, 100M, 2G)") from None
    if v <= 0:
        raise argparse.ArgumentTypeError("size must be > 0")
    return int(v)


def _duration(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError("duration must be > 0 seconds")
    return v


def add_subparser(sub) -> None:
    p = command_parser(
        sub,
        "record",
        help="record a bus to a log file (.blf .asc .log .trc .csv .mf4 .db)",
        description="Record every frame on a bus to OUT, in the python-can format OUT's suffix names "
        f"({' '.join(READ_SUFFIXES)}, text formats optionally .gz). Ctrl-C or SIGTERM stops the recording "
        "and closes the file properly, so it is complete and readable.",
        examples="""
        bench record --bus vcan0 drive.blf
        bench record --bus virtual:demo out.asc --duration 60 --exclude 0x7DF
        bench record --bus pcan:PCAN_USBBUS1 --bitrate 500000 long.blf --max-bytes 500M
        """,
    )
    p.add_argument("out", metavar="OUT", help="output file; its suffix picks the format")
    add_bus_arguments(p)
    p.add_argument("--duration", type=_duration, metavar="S", help="stop after S seconds")
    p.add_argument("--include", metavar="IDS", help="only these ids (hex, lists and ranges: 0x100-0x1FF,0x3A0)")
    p.add_argument("--exclude", metavar="IDS", help="never these ids")
    p.add_argument("--max-bytes", type=_size, default=0, metavar="SIZE",
                   help="rotate to a new file at this size (500000, 100M, 2G); files are named OUT_TIMESTAMP_#NNN.SFX")
    p.add_argument("--quiet", "-q", action="store_true", help="no messages except errors")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    selector = selector_from_args(args.include, args.exclude)
    sfx = [s.lower() for s in pathlib.Path(args.out).suffixes]
    fmt = sfx[-2] if sfx[-1:] == [".gz"] and len(sfx) > 1 else (sfx[-1] if sfx else "")
    if fmt not in READ_SUFFIXES:
        raise ParameterError(f"{args.out}: unknown log format {fmt or '(no suffix)'!r} (known: {', '.join(READ_SUFFIXES)})")
    stop = threading.Event()
    bus = bus_from_args(args)
    try:
        with stop_on_signals(stop):
            if not args.quiet:
                until = f" for {args.duration:g} s" if args.duration else " (Ctrl-C to stop)"
                print(f"recording {bus.channel_info} to {args.out}{until}", file=sys.stderr, flush=True)
            rec = record(bus, args.out, stop, duration_s=args.duration, selector=selector, max_bytes=args.max_bytes)
    finally:
        bus.shutdown()
    if not args.quiet:
        span = (rec.last_ts - rec.first_ts) if rec.first_ts is not None else 0.0
        print(f"recorded {rec.recorded:,} frames ({rec.filtered:,} filtered out) spanning {span:.3f} s to {args.out}", file=sys.stderr)
        for e in rec.bus_errors:
            print(f"warning: bus error while recording: {e}", file=sys.stderr)
    return 0

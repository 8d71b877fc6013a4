"""``bench replay REC [REC ...] --bus SPEC``: put recordings back on buses with their own timing."""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import os
import pathlib
import select
import signal
import sys
import threading
from typing import Any

import can

from bench.bus.spec import add_bus_arguments, bus_from_args, parse_bus_spec
from bench.core.clock import MonotonicClock
from bench.cli._common import command_parser
from bench.core.errors import BenchError, ParameterError, RecordingError
from bench.recording.idfilter import selector_from_args
from bench.recording.reader import ReadStats, check_log_path, read_log
from bench.replay.scheduler import Replayer, ReplayOptions, ReplayStats, set_realtime, set_timer_slack


#: Recordings up to this size [bytes] are read through once before replay starts, so a bad
#: record fails the command before any frame is sent (about 1 s for a BLF this size here).
PRECHECK_MAX_BYTES = 32 << 20


#: How the sender waits before each deadline, as (spin, fine, hold) windows [µs] (see
#: bench.core.clock.MonotonicClock): stop sleeping ``spin`` before the deadline, nap with
#: sleep(0) until ``fine`` before it, spin with sched_yield until ``hold`` before it, and keep
#: the GIL for the last ``hold``. Chosen per priority from benchmarks/replay_timing.py runs on
#: the shared 2-core VM (2026-12-15, load 5-8):
#:
#: * under SCHED_FIFO: a 300 µs window covers the wake-up latency (sleep overshoot p99
#:   ≈ 200 µs there); p50/p90/p95 lateness 1.4/4/16 µs, against 2.4/29-38/55-82 µs with a
#:   plain sched_yield spin and no hold (other threads grab the GIL at the deadline);
#: * at normal priority every yield or nap hands the CPU to other processes and every
#:   µs spun is charged by the fair scheduler, so one sleep (1 ns timer slack) and a 30 µs
#:   GIL-holding spin: p50 55 µs against 570-680 µs with 60-100 µs spins and 520-730 µs
#:   with 300 µs of naps or sched_yield.
WAIT_US_REALTIME = (300.0, 60.0, 20.0)
WAIT_US_NORMAL = (30.0, 30.0, 30.0)


def replay_clock(realtime: bool, spin_us: float | None = None, fine_us: float | None = None,
                 hold_us: float | None = None) -> MonotonicClock:
    """The clock ``bench replay`` waits on: the windows for its priority, any of them overridden [µs].

    Each window is capped by the one it is part of (hold <= fine <= spin).
    """
    d_spin, d_fine, d_hold = WAIT_US_REALTIME if realtime else WAIT_US_NORMAL
    spin = d_spin if spin_us is None else spin_us
    fine = min(spin, d_fine if fine_us is None else fine_us)
    hold = min(fine, d_hold if hold_us is None else hold_us)
    return MonotonicClock(spin_s=spin * 1e-6, fine_s=fine * 1e-6, hold_s=hold * 1e-6)


@contextlib.contextmanager
def frozen_heap():
    """No full garbage collection over the start-up objects while the block runs.

    ``gc.freeze()`` moves every object alive now (python-can's, and asammdf's and pandas' when
    python-can imports them) out of the collector's reach: a full collection over them costs
    ≈ 200 ms on the shared 2-core VM, and the collector would run one at an arbitrary frame
    of a long replay. Objects made later are collected as usual; ``gc.unfreeze()`` at the end.
    """
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def prepare_sender_thread(realtime: int | None) -> None:
    """Set up the calling (sending) thread: ``SCHED_FIFO`` at ``realtime`` if given, and a
    1 ns timer slack either way (what the benchmark also does for bench).

    :raises ParameterError: ``realtime`` given but not permitted.
    """
    if realtime is not None:
        set_realtime(realtime)
    set_timer_slack(1)


def _speed(text: str) -> float:
    if text.lower() in ("max", "inf"):
        return math.inf
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number or 'max'") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError("speed must be a positive number or 'max'")
    return v


def _nonneg(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError("must be a number >= 0")
    return v


def _loops(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError("must be >= 0 (0 = forever)")
    return v


def add_subparser(sub) -> None:
    p = command_parser(
        sub,
        "replay",
        help="replay CAN recordings onto buses with the recording's timing",
        description="Replay one or more python-can recordings (.blf .asc .log .trc .csv .mf4 .db, "
        "optionally .gz) onto a bus, sending each frame at its absolute deadline "
        "t0 + (timestamp - first timestamp) / speed. Several files play back to back. "
        "Frames are streamed, so any size of log replays in constant memory. "
        "Pause/resume: SIGUSR1, the space key on a terminal, or BENCH_CMD frames on the bus (bench dash --commands); "
        "Ctrl-C/SIGTERM stop and print the summary. "
        "Exit code: 0 all frames sent, 1 some could not be sent, 2 bad input.",
        examples="""
        bench replay drive.blf --bus vcan0
        bench replay drive.blf --bus virtual:demo --speed max --stats-json stats.json
        bench replay drive.asc --bus vcan0 --speed 2 --loop 0 --include 0x100-0x1FF,0x3A0
        bench replay two_channels.blf --map 1=vcan0 --map 2=vcan1 --start 60 --end 120
        bench replay drive.blf --bus pcan:PCAN_USBBUS1 --bitrate 500000 --tx-only --skip-gaps 1
        """,
    )
    p.add_argument("recordings", nargs="+", metavar="REC", help="recording(s) to replay, one after the other")
    add_bus_arguments(p, help_suffix="; with --map, the bus for channels not mapped")
    p.add_argument("--map", action="append", default=[], metavar="CH=SPEC",
                   help="send recording channel CH to bus SPEC (repeatable). CH is the channel as the logging tool "
                   "numbers it (1 = CAN 1 in BLF/ASC/TRC) or a channel name from a candump log (can0=vcan1)")
    g = p.add_argument_group("timing")
    g.add_argument("--speed", type=_speed, default=1.0, metavar="F|max", help="time scale (0.5, 2, 10 ...) or 'max' (as fast as the bus accepts); default 1")
    g.add_argument("--loop", type=_loops, default=1, metavar="N", help="play N times, 0 = forever; timestamps continue across loops (default 1)")
    g.add_argument("--start", type=_nonneg, default=0.0, metavar="S", help="start at this offset into the recording [s]")
    g.add_argument("--end", type=_nonneg, default=None, metavar="S", help="stop at this offset into the recording [s]")
    g.add_argument("--skip-gaps", type=_nonneg, default=None, metavar="S", help="cap silent gaps to S seconds")
    f = p.add_argument_group("frames")
    f.add_argument("--include", metavar="IDS", help="only these ids (hex, lists and ranges: 0x100-0x1FF,0x3A0)")
    f.add_argument("--exclude", metavar="IDS", help="never these ids (e.g. the ids of real ECUs on the bus)")
    f.add_argument("--tx-only", action="store_true", help="only frames the log marks as transmitted (Tx)")
    f.add_argument("--lenient", action="store_true", help="skip and count bad records instead of stopping at the first")
    f.add_argument("--retry-for", type=_nonneg, default=0.5, metavar="S",
                   help="keep retrying a frame the bus refuses (full transmit queue) for up to S seconds, "
                   "with back-off, before counting it as not sent (default 0.5)")
    f.add_argument("--realtime", type=int, nargs="?", const=50, default=None, metavar="PRIO",
                   help="send from a SCHED_FIFO real-time thread (priority PRIO, default 50; needs root or "
                   "CAP_SYS_NICE): much lower lateness on a busy machine")
    f.add_argument("--spin-us", type=_nonneg, default=None, metavar="US",
                   help="stop sleeping this long before each deadline and spin (default %g µs, %g with --realtime)"
                   % (WAIT_US_NORMAL[0], WAIT_US_REALTIME[0]))
    f.add_argument("--fine-us", type=_nonneg, default=None, metavar="US",
                   help="of the spin, the last US µs yield with sched_yield; before that the sender naps with "
                   "sleep(0) (default %g µs, %g with --realtime)" % (WAIT_US_NORMAL[1], WAIT_US_REALTIME[1]))
    f.add_argument("--hold-us", type=_nonneg, default=None, metavar="US",
                   help="of the spin, the last US µs keep the GIL, so no other thread of the process holds it at "
                   "the deadline (default %g µs, %g with --realtime)" % (WAIT_US_NORMAL[2], WAIT_US_REALTIME[2]))
    f.add_argument("--no-commands", dest="commands", action="store_false",
                   help="ignore BENCH_CMD Pause/Resume frames on the bus (by default the replay obeys those "
                   "for ALL or REPLAY, e.g. the space key of `bench dash --commands` on another terminal)")
    o = p.add_argument_group("output")
    o.add_argument("--quiet", "-q", action="store_true", help="no progress bar and no summary")
    o.add_argument("--stats-json", metavar="PATH", help="write the summary figures as JSON to PATH")
    p.set_defaults(func=run)


def _channel_key(ch: str) -> Any:
    """Recording channel as typed on the command line → python-can's channel value."""
    ch = ch.strip()
    if ch.isdigit():
        n = int(ch)
        if n < 1:
            raise ParameterError(f"--map {ch}=...: channels are numbered from 1 (CAN 1)")
        return n - 1
    return ch


def _parse_maps(maps: list[str]) -> list[tuple[Any, str, str]]:
    out = []
    seen = set()
    for item in maps:
        if "=" not in item:
            raise ParameterError(f"--map {item!r}: expected CH=SPEC, e.g. 1=vcan0")
        ch, spec = item.split("=", 1)
        if not ch.strip() or not spec.strip():
            raise ParameterError(f"--map {item!r}: expected CH=SPEC, e.g. 1=vcan0")
        key = _channel_key(ch)
        if key in seen:
            raise ParameterError(f"--map {item!r}: channel {ch.strip()} is mapped twice")
        seen.add(key)
        parse_bus_spec(spec.strip())  # fail on a bad spec before opening anything
        out.append((key, ch.strip(), spec.strip()))
    return out


class _Keys:
    """Space toggles pause, q stops, when stdin is a terminal (cbreak mode, restored on exit)."""

    def __init__(self, pause: threading.Event, stop: threading.Event) -> None:
        self.pause, self.stop = pause, stop
        self._saved = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> "_Keys":
        try:
            import termios
            import tty

            if not sys.stdin.isatty():
                return self
            fd = sys.stdin.fileno()
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        except (ImportError, OSError, ValueError):
            self._saved = None
            return self
        self._thread = threading.Thread(target=self._loop, name="replay-keys", daemon=True)
        self._thread.start()
        return self

    def _loop(self) -> None:
        fd = sys.stdin.fileno()
        while not self._done.is_set():
            r, _, _ = select.select([fd], [], [], 0.1)
            if not r:
                continue
            ch = os.read(fd, 1)
            if ch == b" ":
                if self.pause.is_set():
                    self.pause.clear()
                else:
                    self.pause.set()
            elif ch in (b"q", b"Q"):
                self.stop.set()
            elif not ch:
                return

    def __exit__(self, *exc) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(0.5)
        if self._saved is not None:
            import termios

            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._saved)


class _BusCommands:
    """Obey ``BENCH_CMD`` Pause/Resume frames arriving on the replay's buses.

    One thread per bus blocks in ``recv`` (the GIL is free meanwhile); the bus is filtered
    to the BENCH_CMD id, in the kernel on SocketCAN, so the replay's traffic costs nothing.
    """

    def __init__(self, buses: list[can.BusABC], pause: threading.Event, stop: threading.Event) -> None:
        from bench.codec.frames import BenchCodec

        self.codec, self.pause, self.stop = BenchCodec(), pause, stop
        self.buses = buses
        self.obeyed: list[str] = []
        self._threads: list[threading.Thread] = []

    def __enter__(self) -> "_BusCommands":
        cmd_id = self.codec.frame_id("BENCH_CMD")
        for bus in self.buses:
            try:
                bus.set_filters([{"can_id": cmd_id, "can_mask": 0x7FF, "extended": False}])
            except (can.CanError, NotImplementedError, OSError):
                # an interface without filters: every frame reaches _loop, obey_command drops the rest
                print(f"note: {getattr(bus, 'channel_info', bus)}: no id filter; BENCH_CMD is picked out of "
                      "every received frame", file=sys.stderr)
            t = threading.Thread(target=self._loop, args=(bus,), name="replay-commands", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def _loop(self, bus: can.BusABC) -> None:
        from bench.replay.scheduler import obey_command

        while not self.stop.is_set():
            try:
                msg = bus.recv(0.1)
            except (can.CanError, OSError, ValueError):
                return  # the bus went away: the replay's own send reports it
            if msg is not None and (done := obey_command(self.codec, msg, self.pause)):
                self.obeyed.append(done)

    def __exit__(self, *exc) -> None:
        self.stop.set()
        for t in self._threads:
            t.join(timeout=1.0)


@contextlib.contextmanager
def _signals(stop: threading.Event, pause: threading.Event):
    """SIGINT/SIGTERM stop, SIGUSR1 toggles pause (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_stop(signum, frame):
        stop.set()

    def on_usr1(signum, frame):
        if pause.is_set():
            pause.clear()
        else:
            pause.set()

    old = {}
    for sig, h in ((signal.SIGINT, on_stop), (signal.SIGTERM, on_stop), (getattr(signal, "SIGUSR1", None), on_usr1)):
        if sig is not None:
            old[sig] = signal.signal(sig, h)
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def format_summary(st: ReplayStats, *, speed: float, read: list[tuple[str, ReadStats]] | None = None) -> str:
    """The human summary printed at the end of a replay."""
    sp = "max" if math.isinf(speed) else f"{speed:g}"
    not_sent = f"{st.frames_failed:,}"
    lines = [
        f"frames sent      {st.frames_sent:,}   (skipped {st.frames_skipped:,}, error frames {st.error_frames:,}, not sent {not_sent})",
        f"duration         {st.duration_s:.3f} s   (log time {st.log_time_s:.3f} s, speed {sp}, loops {st.loops_done}"
        + (f", paused {st.paused_s:.1f} s" if st.paused_s else "") + ")",
        f"achieved         {st.fps:,.1f} frames/s",
    ]
    if math.isinf(speed):
        lines.append("lateness         n/a at --speed max")
    else:
        h = st.lateness
        lines.append(f"lateness         p50 {h.percentile_us(50):,.1f} µs   p99 {h.percentile_us(99):,.1f} µs   max {h.max_us:,.1f} µs")
    lines.append(f"tx retries       {st.tx_retries:,}")
    if len(st.sent_by_bus) > 1:
        lines.append("per bus          " + ", ".join(f"{k}: {v:,}" for k, v in st.sent_by_bus.items()))
    for path, rs in read or []:
        if rs.skipped or rs.reordered or rs.truncated:
            lines.append(f"lenient          {path}: {rs.skipped:,} bad records skipped, {rs.reordered:,} timestamps clamped"
                         + (", file truncated" if rs.truncated else ""))
            lines.extend(f"                   {p}" for p in rs.problems[:5])
    if st.frames_failed:
        lines.append(f"NOT SENT         {st.frames_failed:,} frames could not be sent; first errors:")
        lines.extend(f"                   {e}" for e in st.errors[:5])
    if st.stopped:
        lines.append("stopped          by request before the end of the recording")
    return "\n".join(lines)


class _Progress:
    """rich live progress line (log time, frames/s, lateness); only on a terminal."""

    def __init__(self, speed: float) -> None:
        from rich.console import Console
        from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        self.console = Console()
        self.speed = speed
        self.progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                                 console=self.console, transient=True, refresh_per_second=8)
        self.task = self.progress.add_task("starting", total=None)

    def __enter__(self) -> "_Progress":
        self.progress.start()
        return self

    def __exit__(self, *exc) -> None:
        self.progress.stop()

    def update(self, st: ReplayStats) -> None:
        lat = "" if math.isinf(self.speed) else f"  lateness p99 {st.lateness.percentile_us(99):,.0f} µs"
        state = "  [yellow]PAUSED[/] (space/SIGUSR1)" if getattr(self, "paused", None) is not None and self.paused.is_set() else ""
        self.progress.update(self.task, description=f"log {st.log_time_s:9.3f} s  sent {st.frames_sent:,}  {st.fps:,.0f} f/s{lat}"
                             + (f"  [red]not sent {st.frames_failed}[/]" if st.frames_failed else "") + state)


def run(args: argparse.Namespace) -> int:
    # Validate everything before opening a bus: files, ids, maps, window.
    paths = [check_log_path(r)[0] for r in args.recordings]
    selector = selector_from_args(args.include, args.exclude)
    maps = _parse_maps(args.map)
    if args.end is not None and args.end <= args.start:
        raise ParameterError(f"--end {args.end:g} must be after --start {args.start:g}")
    options = ReplayOptions(speed=args.speed, loop=args.loop, start_s=args.start, end_s=args.end,
                            skip_gaps_s=args.skip_gaps, selector=selector, tx_only=args.tx_only,
                            retry_budget_s=args.retry_for)
    read_stats: list[tuple[str, ReadStats]] = []

    def source_for(path: pathlib.Path):
        rs = ReadStats()
        read_stats.append((str(path), rs))

        def source():
            rs.__init__()  # a fresh count for every loop; the last pass's figures are reported
            return read_log(path, lenient=args.lenient, stats=rs)

        # Bad input should fail before the first frame goes out: small files are read through
        # once up front; bigger ones are checked as they stream (a BLF's header still up front).
        if args.lenient or path.stat().st_size > PRECHECK_MAX_BYTES:
            read_log(path, lenient=args.lenient, stats=ReadStats()).close()
        else:
            for _ in read_log(path):
                pass
        return source

    sources = [source_for(p) for p in paths]

    opened: list[can.BusABC] = []
    try:
        by_spec: dict[str, can.BusABC] = {}
        if maps:
            routes: dict[Any, can.BusABC] = {}
            for key, _, spec in maps:
                if spec not in by_spec:
                    by_spec[spec] = bus_from_args(args, spec)
                    opened.append(by_spec[spec])
                routes[key] = by_spec[spec]
            buses: Any = routes
            if args.bus:
                default = bus_from_args(args)
                opened.append(default)
                buses = _DefaultRoutes(routes, default)
        else:
            buses = bus_from_args(args)
            opened.append(buses)

        stop, pause = threading.Event(), threading.Event()
        show = not args.quiet and sys.stdout.isatty()
        progress = _Progress(args.speed) if show else None
        if progress is not None:
            progress.paused = pause
        prepare_sender_thread(args.realtime)
        clock = replay_clock(args.realtime is not None, args.spin_us, args.fine_us, args.hold_us)
        replayer = Replayer(sources, buses, clock, options, on_progress=progress.update if progress else None)
        error: BenchError | None = None
        unique = list({id(b): b for b in opened}.values())
        commands = _BusCommands(unique, pause, threading.Event()) if args.commands else contextlib.nullcontext()
        with _signals(stop, pause), _Keys(pause, stop), commands, (progress or contextlib.nullcontext()):
            if not args.quiet:
                keys = "space or SIGUSR1 pauses" if sys.stdin.isatty() else "SIGUSR1 pauses"
                print(f"replaying {len(paths)} recording(s) ({keys}, Ctrl-C stops)", file=sys.stderr, flush=True)
            try:
                with frozen_heap():
                    st = replayer.run(stop, pause)
            except RecordingError as exc:
                error = exc
                st = replayer.stats
    finally:
        for b in opened:
            b.shutdown()

    if not args.quiet:
        print(format_summary(st, speed=args.speed, read=read_stats))
    if args.stats_json:
        doc = st.as_dict()
        doc["speed"] = "max" if math.isinf(args.speed) else args.speed
        doc["recordings"] = [str(p) for p in paths]
        doc["bad_records_skipped"] = sum(rs.skipped for _, rs in read_stats)
        if error is not None:
            doc["error"] = str(error)
        try:
            pathlib.Path(args.stats_json).write_text(json.dumps(doc, indent=2) + "\n")
        except OSError as exc:
            raise ParameterError(f"--stats-json {args.stats_json}: cannot write: {exc.strerror or exc}") from None
    if error is not None:
        raise error
    return 1 if st.frames_failed else 0


class _DefaultRoutes(dict):
    """Channel → bus mapping that sends unmapped channels to a default bus."""

    def __init__(self, routes: dict, default: can.BusABC) -> None:
        super().__init__(routes)
        self.default = default

    def get(self, key, _=None):
        return super().get(key, self.default)

    def values(self):
        return list(super().values()) + [self.default]

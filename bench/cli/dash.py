"""``bench dash``: the live terminal dashboard of a bus (see :mod:`bench.dashboard`)."""

from __future__ import annotations

import argparse
import pathlib
import signal
import threading
import uuid

import can

from bench.bus.spec import BusSpec, add_bus_arguments, bus_from_args, parse_bus_spec
from bench.bus.load import Stuffing
from bench.cli._common import command_parser
from bench.core.errors import ParameterError
from bench.bus.txsafety import add_tx_safety_arguments, make_tx_guard

DEFAULT_BITRATE = 500_000


def add_subparser(sub) -> None:
    p = command_parser(
        sub,
        "dash",
        help="live terminal dashboard: decoded signals, simulated vs logged, bus load, node health",
        description="Show what is happening on a bus at 10-20 Hz: the logged vehicle against the simulated "
        "electric powertrain (speed, F_ext, torque, SOC, battery energy, kWh/100 km), 60-s sparklines, frames/s "
        "per id, bus load with worst-case bit stuffing, and the health of the bench's nodes. With only --dbc it "
        "is a decoded live view of any bus, like 'cantools monitor'. Keys: space pause/resume the replay, "
        "r reset the energy counters, c clear faults (sent as BENCH_CMD frames), q quit. In a terminal of "
        "80x24 it shows fewer panels; from 120x28 all of them.",
        examples="""
        bench dash --bus vcan0 --vehicle dbc/c30_electric.yaml
        bench dash --bus can0 --listen-only --dbc my_car.dbc --bitrate 500000
        bench dash --from-log recordings/S2.blf --vehicle dbc/c30_electric.yaml --speed 5
        """,
    )
    add_bus_arguments(p)
    add_tx_safety_arguments(p)  # --listen-only, --allow-tx, --listen-before-tx (bench.bus.txsafety)
    p.add_argument("--vehicle", metavar="PROFILE", help="logged-vehicle profile (YAML) whose signals are shown as 'logged'")
    p.add_argument("--dbc", metavar="FILE", action="append", default=[], help="extra DBC to decode with (repeatable)")
    p.add_argument("--bms-soc", metavar="MSG.SIGNAL", help="an external BMS's SOC [%%] in one of the --dbc files "
                   "(default: BMS_Status.SOC when dbc/ecu_bms.dbc is given)")
    p.add_argument("--stuffing", choices=[s.value for s in Stuffing], default=Stuffing.WORST.value,
                   help="stuff bits counted in the bus load: worst (default, as canbusload), none, or exact "
                   "(the frame's real stuff bits; about 25 µs of CPU per new payload)")
    p.add_argument("--refresh", type=float, default=10.0, metavar="HZ", help="redraw rate, 1-60 Hz (default 10; "
                   "a 160x40 screen costs about 20 ms to draw)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--ascii", action="store_true", help="ASCII sparklines (for terminals without UTF-8)")
    g = p.add_argument_group("playing a log (no bus needed)")
    g.add_argument("--from-log", metavar="REC", help="play REC into an in-process virtual bus and show it "
                   "(the player obeys the pause/resume keys, as the replay node does)")
    g.add_argument("--speed", type=float, default=1.0, help="with --from-log: time scale (default 1)")
    g.add_argument("--loop", type=int, default=1, metavar="N", help="with --from-log: passes, 0 = forever (default 1)")
    p.set_defaults(func=run)


class LogFeeder:
    """Plays a recording onto an in-process virtual channel, as a stand-in for the replay node:
    it obeys BENCH_CMD Pause/Resume frames it receives on that channel (drained every 20 ms by
    its own thread; the listener only enqueues).

    :raises RecordingError: the file is missing, empty or of an unknown format.
    """

    def __init__(self, path: str, *, speed: float, loop: int) -> None:
        from bench.core.clock import MonotonicClock
        from bench.codec.frames import BenchCodec
        from bench.recording.reader import check_log_path, read_log
        from bench.bus.node import RxQueue
        from bench.replay.scheduler import Replayer, ReplayOptions

        check_log_path(path)
        try:
            options = ReplayOptions(speed=speed, loop=loop)
        except ValueError as exc:
            raise ParameterError(f"--speed/--loop: {exc}") from None
        self.channel = f"dash-{uuid.uuid4().hex[:8]}"
        self.bus = can.Bus(interface="virtual", channel=self.channel)
        self.codec = BenchCodec()
        self.replayer = Replayer(lambda: read_log(path), self.bus, MonotonicClock(), options)
        self.stop = threading.Event()
        self.pause = threading.Event()
        self.done = threading.Event()
        self.error: BaseException | None = None
        self._rx = RxQueue()
        self._notifier = can.Notifier(self.bus, [self._rx], timeout=0.05)
        self._threads = [threading.Thread(target=self._play, name="dash-log", daemon=True),
                         threading.Thread(target=self._commands, name="dash-log-cmd", daemon=True)]

    def start(self) -> "LogFeeder":
        for t in self._threads:
            t.start()
        return self

    def _play(self) -> None:
        try:
            self.replayer.run(self.stop, self.pause)
        except BaseException as exc:  # noqa: BLE001 -- reported by the command after the dashboard ends
            self.error = exc
        finally:
            self.done.set()

    def _commands(self) -> None:
        from bench.replay.scheduler import obey_command

        while not self.stop.wait(0.02):
            for msg in self._rx.drain():
                obey_command(self.codec, msg, self.pause)

    def close(self) -> None:
        self.stop.set()
        for t in self._threads:
            if t.ident is not None:  # started
                t.join(timeout=2.0)
        self._notifier.stop()
        self.bus.shutdown()


def run(args: argparse.Namespace) -> int:
    from bench.codec.protected import load_dbc
    from bench.dashboard import run_dashboard

    profile = None
    if args.vehicle:
        from bench.codec.profile import load_profile

        profile = load_profile(args.vehicle)
    dbcs = [load_dbc(p) for p in args.dbc]
    if args.from_log and args.bus:
        raise ParameterError("--from-log plays into its own in-process bus: give either --bus or --from-log")
    if args.refresh is not None and not 1.0 <= args.refresh <= 60.0:
        raise ParameterError(f"--refresh must be 1-60 Hz, not {args.refresh:g}")
    if args.duration is not None and args.duration <= 0:
        raise ParameterError("--duration must be > 0 s")
    bitrate = args.bitrate or DEFAULT_BITRATE
    feeder = None
    note = ""
    if args.from_log:
        feeder = LogFeeder(args.from_log, speed=args.speed, loop=args.loop)
        spec = BusSpec("virtual", feeder.channel)
        bus_name = f"log {pathlib.Path(args.from_log).name} x{args.speed:g}"
    else:
        spec = parse_bus_spec(args.bus)
        bus_name = str(spec)
        if spec.is_real and not args.allow_tx and not args.listen_only:
            # a real bus may reach ECUs: without --allow-tx the dashboard only listens
            args.listen_only = True
            note = "real bus: keys need --allow-tx"
    if not args.bitrate:
        bus_name += f" (bitrate assumed {bitrate / 1000:g} kbit/s)"
    bus = can.Bus(interface="virtual", channel=feeder.channel) if feeder is not None else bus_from_args(args)
    stop = threading.Event()
    old_term = None
    try:
        old_term = signal.signal(signal.SIGTERM, lambda *_: stop.set())  # leave the terminal as it was
    except ValueError:  # not the main thread (tests)
        pass
    try:
        from bench.codec.frames import BenchCodec

        guard = make_tx_guard(bus, spec, [BenchCodec().frame_id("BENCH_CMD")], args, name="dashboard")
        if feeder is not None:
            feeder.start()
        run_dashboard(
            bus,
            stop_event=stop,
            send=None if guard.listen_only else guard.send,
            listen_only=guard.listen_only,
            note=note,
            profile=profile,
            dbcs=dbcs,
            bitrate=bitrate,
            data_bitrate=args.data_bitrate,
            stuffing=args.stuffing,
            refresh_hz=args.refresh,
            bus_name=bus_name,
            bms_soc=args.bms_soc,
            duration_s=args.duration,
            ascii_only=True if args.ascii else None,
        )
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if feeder is not None:
            feeder.close()
        bus.shutdown()
    if feeder is not None and feeder.error is not None:
        raise feeder.error
    return 0

"""``bench dash`` as one call: open the bus (or play a log into one), guard its transmits, show
the dashboard. :func:`run_live_dashboard` takes a :class:`DashJob`."""

from __future__ import annotations

import dataclasses
import math
import pathlib
import signal
import threading

import can

from bench.bus.node import RxQueue
from bench.bus.spec import BusSettings, BusSpec, parse_bus_spec
from bench.bus.txsafety import TxSafety, make_tx_guard
from bench.codec.database import load_dbc
from bench.core.clock import MonotonicClock
from bench.core.errors import ParameterError

#: Bitrate assumed for the bus load when none is given [bit/s].
DEFAULT_BITRATE = 500_000


@dataclasses.dataclass
class DashJob:
    """What ``bench dash`` shows.

    :param from_log: play this recording into private virtual buses (one per recording channel)
        instead of opening ``bus``.
    :param speed: with ``from_log``: time scale; ``loop``: passes, 0 = forever. With ``bus``: the
        time scale of the replay feeding it, so that rates and load are in the log's time.
    :param refresh_hz: redraw rate, 1-60 Hz.
    :param ascii_only: ASCII sparklines (None: decide from the terminal).
    """

    bus: BusSettings = dataclasses.field(default_factory=BusSettings)
    tx: TxSafety = dataclasses.field(default_factory=TxSafety)
    vehicle: str | None = None
    dbcs: list[str] = dataclasses.field(default_factory=list)
    dbc_strict: bool = True
    bms_soc: str | None = None
    stuffing: str = "worst"
    refresh_hz: float = 10.0
    duration_s: float | None = None
    ascii_only: bool | None = None
    from_log: str | None = None
    speed: float = 1.0
    loop: int = 1


def run_live_dashboard(job: DashJob) -> int:
    """Show the dashboard of ``job`` until ``q``, SIGTERM or ``duration_s``; 0.

    A real bus without ``tx.allow_tx`` is only listened to (the keys send nothing there).

    :raises BenchError: bad settings, a bus that cannot be opened, the played log's error.
    """
    from bench.codec.frames import BenchCodec
    from bench.dashboard.app import run_dashboard
    from bench.dashboard.feeder import LogFeeder

    profile = None
    if job.vehicle:
        from bench.codec.profile import load_profile

        profile = load_profile(job.vehicle)
    dbcs = [load_dbc(p, strict=job.dbc_strict) for p in job.dbcs]
    if job.from_log and job.bus.spec:
        raise ParameterError("--from-log plays into its own in-process bus: give either --bus or --from-log")
    if job.refresh_hz is not None and not 1.0 <= job.refresh_hz <= 60.0:
        raise ParameterError(f"--refresh must be 1-60 Hz, not {job.refresh_hz:g}")
    if job.duration_s is not None and job.duration_s <= 0:
        raise ParameterError("--duration must be > 0 s")
    if not (math.isfinite(job.speed) and job.speed > 0):
        raise ParameterError(f"--speed must be a finite number > 0, not {job.speed:g}")
    bitrate = job.bus.bitrate or DEFAULT_BITRATE
    tx = job.tx
    feeder = None
    note = ""
    stop = threading.Event()
    rx_buses: list[can.BusABC] = []
    notifier: can.Notifier | None = None
    rxq = RxQueue(clock=MonotonicClock())  # receive times place the log-stamped frames (log_time)
    lock = threading.Lock()

    def listen_on(name: str) -> None:  # called by the player before a channel's first frame
        bus = can.Bus(interface="virtual", channel=name, preserve_timestamps=True)
        with lock:
            rx_buses.append(bus)
            if notifier is not None:
                notifier.add_bus(bus)

    if job.from_log:
        from bench.replay.runner import precheck_recording

        # a bad log is reported as one line before the screen is drawn (one read of a small log;
        # a big one's later error stops the dashboard and is reported after it)
        feeder = LogFeeder(job.from_log, speed=job.speed, loop=job.loop, on_channel=listen_on, on_error=stop)
        try:
            precheck_recording(job.from_log)
        except BaseException:
            feeder.close()
            raise
        spec = BusSpec("virtual", feeder.channel)
        bus_name = f"log {pathlib.Path(job.from_log).name} x{job.speed:g}"
    else:
        spec = parse_bus_spec(job.bus.spec)
        bus_name = str(spec)
        if spec.is_real and not tx.allow_tx and not tx.listen_only:
            # a real bus may reach ECUs: without --allow-tx the dashboard only listens
            tx = dataclasses.replace(tx, listen_only=True)
            note = "real bus: keys need --allow-tx"
    if not job.bus.bitrate:
        bus_name += f" (bitrate assumed {bitrate / 1000:g} kbit/s)"
    bus = can.Bus(interface="virtual", channel=feeder.channel) if feeder is not None else job.bus.open()
    old_term = None
    try:
        old_term = signal.signal(signal.SIGTERM, lambda *_: stop.set())  # leave the terminal as it was
    except ValueError:  # not the main thread (tests)
        pass
    try:
        guard = make_tx_guard(bus, spec, [BenchCodec().frame_id("BENCH_CMD")], tx, name="dashboard")
        source: can.BusABC | RxQueue = bus
        if feeder is not None:
            with lock:
                notifier = can.Notifier([], [rxq], timeout=0.1)
            source = rxq
            feeder.start()
        run_dashboard(
            source,
            stop_event=stop,
            send=None if guard.listen_only else guard.send,
            listen_only=guard.listen_only,
            note=note,
            profile=profile,
            dbcs=dbcs,
            bitrate=bitrate,
            data_bitrate=job.bus.data_bitrate,
            stuffing=job.stuffing,
            refresh_hz=job.refresh_hz,
            bus_name=bus_name,
            bms_soc=job.bms_soc,
            duration_s=job.duration_s,
            ascii_only=job.ascii_only,
            speed=job.speed,
            log_time=feeder is not None,
            ended=feeder.ended if feeder is not None else None,
            channel_label=feeder.label if feeder is not None else None,
        )
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if feeder is not None:
            feeder.close()  # first: it opens the listening buses of new channels
        if notifier is not None:
            notifier.stop()
        for b in rx_buses:
            b.shutdown()
        bus.shutdown()
    if feeder is not None and feeder.error is not None:
        raise feeder.error
    return 0

"""A whole replay as one call: check the recordings, open the buses, set up the sending
thread, obey pause/resume, send, close. ``bench replay`` and ``bench run``'s replay node call
:func:`run_replay` with a :class:`ReplayJob`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import pathlib
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import can

from bench.bus.spec import BusSettings, parse_bus_spec
from bench.core.errors import ParameterError, RecordingError
from bench.recording.idfilter import selector_from_args
from bench.recording.reader import ReadStats, check_log_path, read_log
from bench.replay.control import BusCommands, TerminalKeys, replay_signals
from bench.replay.realtime import frozen_heap, prepare_sender_thread, replay_clock
from bench.replay.scheduler import Replayer, ReplayOptions, ReplayStats

#: Recordings up to this size [bytes] are read through once before replay starts, so a bad
#: record fails the command before any frame is sent (about 1 s for a BLF this size here).
PRECHECK_MAX_BYTES = 32 << 20


@dataclasses.dataclass(frozen=True)
class ChannelRoute:
    """Recording channel ``channel`` (python-can's value: 0-based number or a name) goes to bus ``spec``.

    ``label`` is the channel as the user gave it (1 = CAN 1 in BLF/ASC/TRC, or a candump name).
    """

    channel: int | str
    label: str
    spec: str


def channel_routes(pairs: Iterable[tuple[str, str]]) -> list[ChannelRoute]:
    """``(channel, bus spec)`` pairs as the user numbers channels (from 1, or by name) → routes.

    :raises ParameterError: channel 0, a channel mapped twice, or an empty part.
    :raises BusError: a bad bus spec (before anything is opened).
    """
    out: list[ChannelRoute] = []
    seen: set[int | str] = set()
    for ch, spec in pairs:
        ch, spec = ch.strip(), spec.strip()
        item = f"{ch}={spec}"
        if not ch or not spec:
            raise ParameterError(f"--map {item!r}: expected CH=SPEC, e.g. 1=vcan0")
        key: int | str = ch
        if ch.isdigit():
            n = int(ch)
            if n < 1:
                raise ParameterError(f"--map {ch}=...: channels are numbered from 1 (CAN 1)")
            key = n - 1
        if key in seen:
            raise ParameterError(f"--map {item!r}: channel {ch} is mapped twice")
        seen.add(key)
        parse_bus_spec(spec)
        out.append(ChannelRoute(key, ch, spec))
    return out


@dataclasses.dataclass
class ReplayJob:
    """What to replay and how (every field JSON-serialisable).

    :param recordings: the logs, played one after the other.
    :param bus: the bus for every frame, or with ``maps`` for the channels not mapped
        (``bus.spec`` None with ``maps``: no default bus).
    :param maps: ``(recording channel, bus spec)``; channels numbered from 1 or by name.
    :param include: ids to replay only (``0x100-0x1FF,0x3A0``), see :func:`bench.recording.idfilter.parse_id_list`.
    :param exclude: ids never to replay.
    :param lenient: skip and count bad records instead of failing.
    :param realtime: ``SCHED_FIFO`` priority of the sending thread; None = normal.
    :param spin_us: wait windows [µs] (None: :func:`bench.replay.realtime.replay_clock`'s defaults).
    :param commands: obey ``BENCH_CMD`` Pause/Resume frames on the buses.
    :param keys: space/q on a terminal pause/stop.
    :param signals: SIGINT/SIGTERM stop, SIGUSR1 toggles pause (main thread only).
    """

    recordings: list[str]
    bus: BusSettings = dataclasses.field(default_factory=BusSettings)
    maps: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    speed: float = 1.0
    loop: int = 1
    start_s: float = 0.0
    end_s: float | None = None
    skip_gaps_s: float | None = None
    include: str | None = None
    exclude: str | None = None
    tx_only: bool = False
    retry_budget_s: float = 0.5
    lenient: bool = False
    realtime: int | None = None
    spin_us: float | None = None
    fine_us: float | None = None
    hold_us: float | None = None
    commands: bool = True
    keys: bool = True
    signals: bool = True


@dataclasses.dataclass
class ReplayResult:
    """What a replay did: the sender's figures, each recording's read figures (last pass), and
    the recording error that ended it early, if one did."""

    stats: ReplayStats
    speed: float
    recordings: list[str]
    read: list[tuple[str, ReadStats]]
    error: RecordingError | None = None

    def as_dict(self) -> dict[str, Any]:
        """The summary as ``bench replay --stats-json`` writes it."""
        doc = self.stats.as_dict()
        doc["speed"] = "max" if math.isinf(self.speed) else self.speed
        doc["recordings"] = list(self.recordings)
        doc["bad_records_skipped"] = sum(rs.skipped for _, rs in self.read)
        by_kind: dict[str, int] = {}
        for _, rs in self.read:
            for kind, n in rs.kinds.items():
                by_kind[kind] = by_kind.get(kind, 0) + n
        doc["bad_records_by_kind"] = by_kind
        if self.error is not None:
            doc["error"] = str(self.error)
        return doc


class _DefaultRoutes(dict[Any, can.BusABC]):
    """Channel → bus mapping that sends unmapped channels to a default bus."""

    def __init__(self, routes: dict[Any, can.BusABC], default: can.BusABC) -> None:
        super().__init__(routes)
        self.default = default

    def get(self, key: Any, _: Any = None) -> can.BusABC:
        return super().get(key, self.default)

    def values(self) -> list[can.BusABC]:  # type: ignore[override]
        return list(super().values()) + [self.default]


def _source(
    path: pathlib.Path, lenient: bool, read: list[tuple[str, ReadStats]]
) -> Callable[[], Iterator[can.Message]]:
    """A replay source for ``path``, after checking the file (small ones read through)."""
    rs = ReadStats()
    read.append((str(path), rs))

    def source() -> Iterator[can.Message]:
        # a fresh count for every loop; the last pass's figures are reported
        vars(rs).update(vars(ReadStats()))
        return read_log(path, lenient=lenient, stats=rs)

    precheck_recording(path, lenient=lenient)
    return source


def precheck_recording(path: str | pathlib.Path, *, lenient: bool = False) -> None:
    """Fail on bad input before the first frame goes out: a recording up to
    :data:`PRECHECK_MAX_BYTES` is read through once; a bigger one (or any with ``lenient``)
    has only its path and header checked here, the rest as it streams.

    :raises RecordingError: the first bad record, naming the file and the place.
    """
    p = pathlib.Path(path)
    if lenient or p.stat().st_size > PRECHECK_MAX_BYTES:
        read_log(p, lenient=lenient, stats=ReadStats()).close()  # type: ignore[attr-defined]  # a generator
    else:
        for _ in read_log(p):
            pass


def run_replay(
    job: ReplayJob,
    *,
    stop: threading.Event | None = None,
    pause: threading.Event | None = None,
    on_progress: Callable[[ReplayStats], None] | None = None,
    on_start: Callable[[], None] | None = None,
) -> ReplayResult:
    """Replay ``job`` in the calling thread (its sending thread) and return what it did.

    Everything is checked before a bus is opened (files, ids, maps, window); a recording error
    during the replay ends it and is returned in :attr:`ReplayResult.error`.

    :param on_progress: called with the figures so far, about every 0.25 s.
    :param on_start: called once the buses are open, just before the first frame.
    :raises BenchError: bad input, a bus that cannot be opened, ``realtime`` not permitted.
    """
    paths = [check_log_path(r)[0] for r in job.recordings]
    selector = selector_from_args(job.include, job.exclude)
    routes = channel_routes(job.maps)
    if job.end_s is not None and job.end_s <= job.start_s:
        raise ParameterError(f"--end {job.end_s:g} must be after --start {job.start_s:g}")
    options = ReplayOptions(
        speed=job.speed,
        loop=job.loop,
        start_s=job.start_s,
        end_s=job.end_s,
        skip_gaps_s=job.skip_gaps_s,
        selector=selector,
        tx_only=job.tx_only,
        retry_budget_s=job.retry_budget_s,
    )
    read: list[tuple[str, ReadStats]] = []
    sources = [_source(p, job.lenient, read) for p in paths]
    stop = stop or threading.Event()
    pause = pause or threading.Event()

    opened: list[can.BusABC] = []
    error: RecordingError | None = None
    try:
        buses: Any
        if routes:
            by_spec: dict[str, can.BusABC] = {}
            mapped: dict[Any, can.BusABC] = {}
            for r in routes:
                if r.spec not in by_spec:
                    by_spec[r.spec] = job.bus.open(r.spec)
                    opened.append(by_spec[r.spec])
                mapped[r.channel] = by_spec[r.spec]
            buses = mapped
            if job.bus.spec:
                default = job.bus.open()
                opened.append(default)
                buses = _DefaultRoutes(mapped, default)
        else:
            buses = job.bus.open()
            opened.append(buses)

        prepare_sender_thread(job.realtime)
        clock = replay_clock(job.realtime is not None, job.spin_us, job.fine_us, job.hold_us)
        replayer = Replayer(sources, buses, clock, options, on_progress=on_progress)
        unique = list({id(b): b for b in opened}.values())
        with contextlib.ExitStack() as ctx:
            if job.signals:
                ctx.enter_context(replay_signals(stop, pause))
            if job.keys:
                ctx.enter_context(TerminalKeys(pause, stop))
            if job.commands:
                ctx.enter_context(BusCommands(unique, pause, threading.Event()))
            if on_start is not None:
                on_start()
            try:
                with frozen_heap():
                    st = replayer.run(stop, pause)
            except RecordingError as exc:
                error = exc
                st = replayer.stats
    finally:
        for b in opened:
            b.shutdown()
    return ReplayResult(st, job.speed, [str(p) for p in paths], read, error)

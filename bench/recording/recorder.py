"""Recording a bus to any python-can log format.

:class:`Recorder` is a :class:`can.Listener` that only enqueues (python-can's
Notifier thread calls it); its own writer thread drains the queue into a
python-can writer chosen by the file's suffix (:func:`bench.recording.writer.open_writer`),
applying the id filter there. :meth:`Recorder.stop` drains what is queued and
closes the writer, so a recording ended by Ctrl-C or SIGTERM is complete and
readable (a BLF gets its final container and header).
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import os
import pathlib
import threading
from collections.abc import Callable
from typing import Any

import can

from bench.bus.spec import BusSettings
from bench.core.errors import RecordingError
from bench.recording.idfilter import IdSelector
from bench.recording.writer import open_writer


class Recorder(can.Listener):
    """Write every frame it hears to ``path`` (format by suffix), filtered by ``selector``.

    :param max_bytes: rotate files at this size [bytes] (0 = one file).
    :raises RecordingError: the file cannot be created (at construction) or written
        (re-raised by :meth:`stop`).
    """

    def __init__(
        self, path: str | os.PathLike, *, selector: IdSelector | None = None, max_bytes: int = 0, **writer_kw: Any
    ) -> None:
        self.path = path
        self.selector = selector if selector is not None and not selector.passes_all else None
        self.writer = open_writer(path, max_bytes=max_bytes, **writer_kw)
        sfx = [x.lower() for x in pathlib.Path(path).suffixes]
        fmt = sfx[-2] if sfx[-1:] == [".gz"] and len(sfx) > 1 else (sfx[-1] if sfx else "")
        # BLF/ASC/TRC/MF4 store a channel number; python-can would parse digits out of a
        # channel *name* (virtual:test-123 -> 124, overflowing BLF's 16-bit field), so frames
        # whose channel is a name are written on the writer's default channel (CAN 1).
        self._numeric_channels = fmt in (".blf", ".asc", ".trc", ".mf4")
        self._q: collections.deque[can.Message] = collections.deque()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self.received = 0
        self.recorded = 0
        self.filtered = 0
        self.first_ts: float | None = None
        self.last_ts: float | None = None
        self.error: BaseException | None = None
        self.bus_errors: list[str] = []
        self._thread = threading.Thread(target=self._drain_loop, name="recorder-writer", daemon=True)
        self._thread.start()

    # Listener API: the Notifier thread only enqueues.
    def on_message_received(self, msg: can.Message) -> None:
        self._q.append(msg)
        self.received += 1
        if len(self._q) == 1:
            self._wake.set()

    def on_error(self, exc: Exception) -> None:
        if len(self.bus_errors) < 10:
            self.bus_errors.append(str(exc) or type(exc).__name__)

    def _drain_loop(self) -> None:
        q = self._q
        sel = self.selector
        write = self.writer.on_message_received
        numeric = self._numeric_channels
        try:
            while True:
                self._wake.wait(0.1)
                self._wake.clear()
                while q:
                    msg = q.popleft()
                    if sel is not None and not msg.is_error_frame and not sel(msg.arbitration_id, msg.is_extended_id):
                        self.filtered += 1
                        continue
                    if numeric and msg.channel is not None and not isinstance(msg.channel, int):
                        msg = copy.copy(msg)  # the Notifier hands the same object to every listener
                        msg.channel = None
                    write(msg)
                    self.recorded += 1
                    if self.first_ts is None:
                        self.first_ts = msg.timestamp
                    self.last_ts = msg.timestamp
                if self._stopping.is_set() and not q:
                    return
        except BaseException as exc:  # noqa: BLE001 -- reported by stop()
            self.error = exc

    def stop(self) -> None:
        """Write what is queued and close the file; idempotent (python-can's Notifier.stop
        calls it too)."""
        if self._stopping.is_set():
            self._check()
            return
        self._stopping.set()
        self._wake.set()
        self._thread.join()
        try:
            self.writer.stop()
        except (OSError, ValueError) as exc:
            if self.error is None:
                self.error = exc
        self._check()

    def _check(self) -> None:
        if self.error is not None:
            err = self.error
            raise RecordingError(f"{self.path}: writing failed: {getattr(err, 'strerror', None) or err}") from None


def record(
    bus: can.BusABC,
    path: str | os.PathLike,
    stop: threading.Event,
    *,
    duration_s: float | None = None,
    selector: IdSelector | None = None,
    max_bytes: int = 0,
) -> Recorder:
    """Record ``bus`` to ``path`` until ``stop`` is set or ``duration_s`` [s, wall time] passed.

    :returns: the stopped :class:`Recorder` (its counts and first/last timestamps).
    :raises RecordingError: the file cannot be written.
    """
    rec = Recorder(path, selector=selector, max_bytes=max_bytes)
    notifier = can.Notifier(bus, [rec], timeout=0.05)
    try:
        stop.wait(duration_s)
    finally:
        notifier.stop()
        rec.stop()
    return rec


@dataclasses.dataclass
class RecordJob:
    """A bus to record to ``out`` (format by suffix; every field JSON-serialisable).

    :param duration_s: stop after this long [s, wall time]; None = until ``stop``.
    :param include: ids to record only (``0x100-0x1FF,0x3A0``); ``exclude``: ids never to record.
    :param max_bytes: rotate files at this size [bytes] (0 = one file).
    """

    out: str
    bus: BusSettings = dataclasses.field(default_factory=BusSettings)
    duration_s: float | None = None
    include: str | None = None
    exclude: str | None = None
    max_bytes: int = 0


def check_out_path(out: str) -> None:
    """Fail now if ``out``'s suffix names no format we write.

    :raises ParameterError: unknown or no suffix.
    """
    from bench.core.errors import ParameterError
    from bench.recording.reader import READ_SUFFIXES

    sfx = [s.lower() for s in pathlib.Path(out).suffixes]
    fmt = sfx[-2] if sfx[-1:] == [".gz"] and len(sfx) > 1 else (sfx[-1] if sfx else "")
    if fmt not in READ_SUFFIXES:
        raise ParameterError(f"{out}: unknown log format {fmt or '(no suffix)'!r} (known: {', '.join(READ_SUFFIXES)})")


def run_record(
    job: RecordJob, stop: threading.Event | None = None, *, on_start: Callable[[can.BusABC], None] | None = None
) -> Recorder:
    """Record ``job``'s bus until ``stop`` (or SIGINT/SIGTERM in the main thread) or ``duration_s``.

    :param on_start: called with the open bus just before recording starts.
    :returns: the stopped :class:`Recorder`.
    :raises BenchError: bad settings, a bus that cannot be opened, the file cannot be written.
    """
    from bench.core.signals import stop_on_signals
    from bench.recording.idfilter import selector_from_args

    selector = selector_from_args(job.include, job.exclude)
    check_out_path(job.out)
    stop = stop or threading.Event()
    bus = job.bus.open()
    try:
        with stop_on_signals(stop):
            if on_start is not None:
                on_start(bus)
            return record(bus, job.out, stop, duration_s=job.duration_s, selector=selector, max_bytes=job.max_bytes)
    finally:
        bus.shutdown()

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
import os
import pathlib
import threading
from typing import Any

import can

from bench.core.errors import RecordingError
from bench.recording.idfilter import IdSelector
from bench.recording.writer import open_writer


class Recorder(can.Listener):
    """Write every frame it hears to ``path`` (format by suffix), filtered by ``selector``.

    :param max_bytes: rotate files at this size [bytes] (0 = one file).
    :raises RecordingError: the file cannot be created (at construction) or written
        (re-raised by :meth:`stop`).
    """

    def __init__(self, path: str | os.PathLike, *, selector: IdSelector | None = None, max_bytes: int = 0, **writer_kw: Any) -> None:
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
                    if sel is not None and not msg.is_error_frame and not sel(msg.arbitration_id):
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


def record(bus: can.BusABC, path: str | os.PathLike, stop: threading.Event, *, duration_s: float | None = None,
           selector: IdSelector | None = None, max_bytes: int = 0) -> Recorder:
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

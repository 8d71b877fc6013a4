"""Pause, resume and stop a running replay: ``BENCH_CMD`` frames, the terminal's keys, signals.

Each control only sets or clears the replay's ``pause`` and ``stop`` events
(:meth:`bench.replay.scheduler.Replayer.run` watches them).
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from types import FrameType, TracebackType
from typing import Any, Protocol

import can

#: ``BENCH_CMD.CmdTarget`` values a replay obeys (dbc/bench.dbc: 0 ALL, 3 REPLAY)
CMD_TARGETS = (0, 3)


class _Codec(Protocol):
    def frame_id(self, name: str) -> int: ...

    def decode(self, msg: can.Message) -> tuple[str, dict[str, Any]]: ...


def obey_command(codec: _Codec, msg: can.Message, pause: threading.Event) -> str | None:
    """Apply a ``BENCH_CMD`` frame's Pause/Resume to ``pause``; what was done, or None.

    Frames of other ids, for another target, or failing the bench frame checks (length,
    CRC-8) are ignored, as a node ignores them.
    :param codec: a :class:`bench.codec.frames.BenchCodec`.
    """
    from bench.core.errors import DecodeError

    if msg.is_extended_id or msg.arbitration_id != codec.frame_id("BENCH_CMD"):
        return None
    try:
        _, v = codec.decode(msg)
    except DecodeError:
        return None
    if v.get("CmdTarget") not in CMD_TARGETS:
        return None
    if v.get("Pause"):
        pause.set()
        return "pause"
    if v.get("Resume"):
        pause.clear()
        return "resume"
    return None


def toggle(event: threading.Event) -> None:
    """Set ``event`` if clear, else clear it."""
    if event.is_set():
        event.clear()
    else:
        event.set()


class TerminalKeys:
    """Space toggles pause, q stops, when stdin is a terminal (cbreak mode, restored on exit)."""

    def __init__(self, pause: threading.Event, stop: threading.Event) -> None:
        self.pause, self.stop = pause, stop
        self._saved: Any = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> TerminalKeys:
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
                toggle(self.pause)
            elif ch in (b"q", b"Q"):
                self.stop.set()
            elif not ch:
                return

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(0.5)
        if self._saved is not None:
            import termios

            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._saved)


class BusCommands:
    """Obey ``BENCH_CMD`` Pause/Resume frames arriving on the replay's buses.

    One thread per bus blocks in ``recv`` (the GIL is free meanwhile); the bus is filtered
    to the BENCH_CMD id, in the kernel on SocketCAN, so the replay's traffic costs nothing.
    ``stop`` ends the threads (and is set on exit).
    """

    def __init__(self, buses: list[can.BusABC], pause: threading.Event, stop: threading.Event) -> None:
        from bench.codec.frames import BenchCodec

        self.codec, self.pause, self.stop = BenchCodec(), pause, stop
        self.buses = buses
        self.obeyed: list[str] = []
        self._threads: list[threading.Thread] = []

    def __enter__(self) -> BusCommands:
        cmd_id = self.codec.frame_id("BENCH_CMD")
        for bus in self.buses:
            try:
                bus.set_filters([{"can_id": cmd_id, "can_mask": 0x7FF, "extended": False}])
            except (can.CanError, NotImplementedError, OSError):
                # an interface without filters: every frame reaches _loop, obey_command drops the rest
                print(
                    f"note: {getattr(bus, 'channel_info', bus)}: no id filter; BENCH_CMD is picked out of "
                    "every received frame",
                    file=sys.stderr,
                )
            t = threading.Thread(target=self._loop, args=(bus,), name="replay-commands", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def _loop(self, bus: can.BusABC) -> None:
        while not self.stop.is_set():
            try:
                msg = bus.recv(0.1)
            except (can.CanError, OSError, ValueError):
                return  # the bus went away: the replay's own send reports it
            if msg is not None and (done := obey_command(self.codec, msg, self.pause)):
                self.obeyed.append(done)

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop.set()
        for t in self._threads:
            t.join(timeout=1.0)


@contextlib.contextmanager
def replay_signals(stop: threading.Event, pause: threading.Event) -> Iterator[None]:
    """SIGINT/SIGTERM stop, SIGUSR1 toggles pause (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_stop(signum: int, frame: FrameType | None) -> None:
        stop.set()

    def on_usr1(signum: int, frame: FrameType | None) -> None:
        toggle(pause)

    old: dict[int, Any] = {}
    handlers: list[tuple[int, Callable[[int, FrameType | None], None]]] = [
        (signal.SIGINT, on_stop),
        (signal.SIGTERM, on_stop),
    ]
    usr1: int | None = getattr(signal, "SIGUSR1", None)
    if usr1 is not None:
        handlers.append((usr1, on_usr1))
    for sig, h in handlers:
        old[sig] = signal.signal(sig, h)
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)

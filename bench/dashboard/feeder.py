"""Play a recording into an in-process virtual bus for the dashboard (``bench dash --from-log``)."""

from __future__ import annotations

import threading
import uuid

import can

from bench.core.errors import ParameterError


class LogFeeder:
    """Plays a recording onto an in-process virtual channel, as a stand-in for the replay node:
    it obeys BENCH_CMD Pause/Resume frames it receives on that channel (drained every 20 ms by
    its own thread; the listener only enqueues).

    :param on_error: set when the player fails (a bad record mid-way), so the dashboard stops.
    :raises RecordingError: the file is missing, empty or of an unknown format.
    """

    def __init__(self, path: str, *, speed: float, loop: int, on_error: threading.Event | None = None) -> None:
        from bench.bus.node import RxQueue
        from bench.codec.frames import BenchCodec
        from bench.core.clock import MonotonicClock
        from bench.recording.reader import check_log_path, read_log
        from bench.replay import Replayer, ReplayOptions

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
        self._on_error = on_error
        self._rx = RxQueue()
        self._notifier = can.Notifier(self.bus, [self._rx], timeout=0.05)
        self._threads = [
            threading.Thread(target=self._play, name="dash-log", daemon=True),
            threading.Thread(target=self._commands, name="dash-log-cmd", daemon=True),
        ]

    def start(self) -> LogFeeder:
        for t in self._threads:
            t.start()
        return self

    def _play(self) -> None:
        try:
            self.replayer.run(self.stop, self.pause)
        except BaseException as exc:  # noqa: BLE001 -- reported by the command after the dashboard ends
            self.error = exc
            if self._on_error is not None:
                self._on_error.set()
        finally:
            self.done.set()

    def _commands(self) -> None:
        from bench.replay.control import obey_command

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

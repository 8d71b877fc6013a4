"""The live dashboard loop: drain frames, take a snapshot, draw it, read keys.

API for commands that run nodes (``bench run --dashboard``)::

    from bench.dashboard import run_dashboard
    rc = run_dashboard(
        source,                    # a can.BusABC to listen on (the dashboard adds its own
                                   #   Notifier), or an object with .drain() -> list[can.Message]
                                   #   (bench.bus.node.RxQueue) that the caller's Notifier feeds
        profile=profile,           # bench.codec.profile.VehicleProfile or None
        dbcs=[db, ...],            # extra cantools databases
        bitrate=500_000,           # for bus load [bit/s]; data_bitrate= for CAN FD
        listen_only=False,         # True: no key transmits; the keys are shown disabled
        send=None,                 # with a queue source: a callable(can.Message) that sends a
                                   #   BENCH_CMD frame (e.g. a TxGuard's send); None = listen-only
        stop_event=stop,           # threading.Event: set it to end the dashboard; the dashboard
                                   #   sets it itself when the operator presses q
        note="",                   # shown in the header, e.g. why the keys are disabled
        on_command=None,           # callable(name: str) called after each command is sent
                                   #   ("pause", "resume", "reset_energy", "clear_fault")
        refresh_hz=10,             # redraw rate [Hz], 1–60; 10–20 Hz is the useful range
        bus_name="vcan0",          # shown in the header
        bms_soc=None,              # "MSG.SIGNAL" of an external BMS's SOC in dbcs (default
                                   #   BMS_Status.SOC of dbc/ecu_bms.dbc when given)
    )                              # returns 0

It runs in the calling thread (main thread or a thread of its own); it only reads frames
from its queue and draws snapshots of its own model, so it never blocks a node. With python-
can's virtual bus the simplest wiring is a second ``virtual:NAME`` bus instance on the same
channel, passed as ``source``: it receives every frame the nodes send. Keys come from the
controlling terminal (raw ``stdin`` in cbreak mode, so it works over SSH); when stdin is not a
terminal there are no keys and ``q``/Ctrl-C do not apply — set ``stop_event``.

Keys: space pauses/resumes (BENCH_CMD Pause/Resume to all nodes), ``r`` resets the energy
counters (ResetEnergy to the plant; the dashboard restarts its kWh/100 km and logged-energy
counters too), ``c`` clears latched faults (ClearFault to all), ``q`` quits.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import sys
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

import can
from rich.console import Console
from rich.live import Live

from bench.bus.load import Stuffing
from bench.dashboard.model import DashboardModel
from bench.dashboard.render import render

#: CmdTarget values of BENCH_CMD (dbc/bench.dbc VAL_ table).
TARGET_ALL, TARGET_PLANT = 0, 2
COMMANDS = {
    "pause": ({"Pause": 1}, TARGET_ALL),
    "resume": ({"Resume": 1}, TARGET_ALL),
    "reset_energy": ({"ResetEnergy": 1}, TARGET_PLANT),
    "clear_fault": ({"ClearFault": 1}, TARGET_ALL),
}
#: Timestamps further than this from the wall clock are not on the wall-clock timeline
#: (an interface with its own time base): rates are then taken at the newest frame's time.
WALL_CLOCK_SLACK_S = 86_400.0
#: With no new frame and no key, redraw at most this often [s].
IDLE_REDRAW_S = 0.5


def command_frame(codec: Any, name: str) -> can.Message:
    """The BENCH_CMD frame for operator command ``name`` (counter and checksum filled).

    :raises KeyError: unknown command name.
    """
    bits, target = COMMANDS[name]
    values = {"CmdTarget": target, "Pause": 0, "Resume": 0, "ResetEnergy": 0, "ClearFault": 0}
    values.update(bits)
    return codec.encode("BENCH_CMD", values)


class KeyReader:
    """Single key presses from a terminal file descriptor (cbreak mode while open); does
    nothing when the descriptor is not a terminal."""

    def __init__(self, fd: int | None = None) -> None:
        if fd is None:
            try:
                fd = sys.stdin.fileno()
            except (AttributeError, ValueError, OSError):
                fd = -1
        self.fd = fd
        self.active = fd >= 0 and os.isatty(fd)
        self._saved: list[Any] | None = None

    def __enter__(self) -> KeyReader:
        if self.active:
            import termios
            import tty

            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None

    def poll(self) -> str:
        """Whatever keys were pressed since the last poll ('' if none); never blocks."""
        if not self.active:
            return ""
        out = b""
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:
                break
            out += chunk
        return out.decode("utf-8", "replace")


class Dashboard:
    """Model, command sending and key handling of one dashboard (no drawing, no I/O loop),
    so the key → command → model path is testable without a terminal.

    :param send: callable sending a frame, or None when listen-only.
    """

    def __init__(
        self,
        model: DashboardModel,
        *,
        send: Callable[[can.Message], Any] | None = None,
        listen_only: bool = False,
        on_command: Callable[[str], Any] | None = None,
    ) -> None:
        self.model = model
        self.listen_only = listen_only or send is None or model.codec is None
        self.send = send
        self.on_command = on_command
        self.quit = False
        self.sent: list[str] = []
        model.set_operator(listen_only=self.listen_only)

    def command(self, name: str, at: float | None = None) -> bool:
        """Send operator command ``name``; False (and nothing sent) when listen-only."""
        if self.listen_only:
            self.model.set_operator(note=f"listen-only: {name.replace('_', ' ')} not sent")
            return False
        frame = command_frame(self.model.codec, name)
        assert self.send is not None  # listen_only is set when there is no send
        try:
            ok = self.send(frame)
        except Exception as exc:  # noqa: BLE001 -- a refused or failed send is shown, not fatal
            self.model.set_operator(note=f"{name.replace('_', ' ')} not sent: {exc}")
            return False
        if ok is False:  # TxGuard.send: the bus did not take it (transmit queue full)
            self.model.set_operator(note=f"{name.replace('_', ' ')} not sent: bus busy, press again")
            return False
        self.sent.append(name)
        changes: dict[str, Any] = {"last_command": name.replace("_", " "), "last_command_at": at, "note": ""}
        if name == "pause":
            changes["paused"] = True
        elif name == "resume":
            changes["paused"] = False
        elif name == "reset_energy":
            self.model.reset_energy()
        self.model.set_operator(**changes)
        if self.on_command is not None:
            self.on_command(name)
        return True

    def key(self, ch: str, at: float | None = None) -> None:
        """Handle one key press."""
        if ch in ("q", "Q"):
            self.quit = True
        elif ch == " ":
            self.command("resume" if self.model.operator.paused else "pause", at)
        elif ch in ("r", "R"):
            self.command("reset_energy", at)
        elif ch in ("c", "C"):
            self.command("clear_fault", at)


def run_dashboard(
    source: Any,
    *,
    profile: Any = None,
    dbcs: Iterable[Any] = (),
    bitrate: float = 500_000,
    data_bitrate: float | None = None,
    stuffing: Stuffing | str = Stuffing.WORST,
    listen_only: bool = False,
    send: Callable[[can.Message], Any] | None = None,
    stop_event: threading.Event | None = None,
    on_command: Callable[[str], Any] | None = None,
    refresh_hz: float = 10.0,
    bus_name: str = "",
    console: Console | None = None,
    keys: KeyReader | None = None,
    duration_s: float | None = None,
    ascii_only: bool | None = None,
    wall: Callable[[], float] = time.time,
    title: str = "xev-bench dash",
    bms_soc: str | None = None,
    note: str = "",
) -> int:
    """Run the live dashboard until ``q``, ``stop_event`` or ``duration_s``; see module docstring.

    When ``console`` is not a terminal nothing is drawn live; the last screen is printed
    once at the end (for logs and tests). Returns 0.

    :raises ValueError: ``refresh_hz`` outside 1–60.
    """
    if not 1.0 <= refresh_hz <= 60.0:
        raise ValueError(f"refresh rate must be 1–60 Hz, not {refresh_hz}")
    from bench.bus.node import RxQueue, TxGuard

    stop = stop_event if stop_event is not None else threading.Event()
    model = DashboardModel(
        profile=profile,
        dbs=dbcs,
        bitrate=bitrate,
        data_bitrate=data_bitrate,
        stuffing=stuffing,
        title=title,
        bms_soc=bms_soc,
    )
    notifier = None
    if isinstance(source, can.BusABC):
        rxq = RxQueue()
        notifier = can.Notifier(source, [rxq], timeout=0.1)
        if send is None and not listen_only and model.codec is not None:
            guard = TxGuard(source, [model.codec.frame_id("BENCH_CMD")], name="dashboard")
            send = guard.send
    else:
        rxq = source
    dash = Dashboard(model, send=None if listen_only else send, listen_only=listen_only, on_command=on_command)
    if note:
        model.set_operator(note=note)
    console = console or Console()
    if ascii_only is None:
        ascii_only = not (console.encoding or "").lower().startswith("utf")
    keys = keys if keys is not None else KeyReader()
    period = 1.0 / refresh_hz
    t_end = None if duration_s is None else time.monotonic() + duration_s

    def now_for_model() -> float | None:
        w = wall()
        last = model.last_ts
        return w if last is None or abs(w - last) < WALL_CLOCK_SLACK_S else None

    def frame() -> Any:
        return render(
            model.snapshot(now_for_model()), console.width, console.height, bus_name=bus_name, ascii_only=ascii_only
        )

    try:
        live_ctx = (
            Live(console=console, screen=True, auto_refresh=False, redirect_stdout=False, redirect_stderr=False)
            if console.is_terminal
            else contextlib.nullcontext()
        )
        with keys, live_ctx as live:
            next_t = time.monotonic()
            last_draw = -math.inf
            size = None
            while not stop.is_set():
                pressed = keys.poll()
                for ch in pressed:
                    dash.key(ch, wall())
                if dash.quit:
                    stop.set()
                    break
                fed = model.feed_all(rxq.drain())
                t = time.monotonic()
                # an idle bus is redrawn at IDLE_REDRAW_S only (ages and rates still move)
                if live is not None and (fed or pressed or t - last_draw >= IDLE_REDRAW_S or size != console.size):
                    size = console.size
                    live.update(frame(), refresh=True)
                    last_draw = t
                if t_end is not None and time.monotonic() >= t_end:
                    break
                next_t += period
                delay = next_t - time.monotonic()
                if delay < 0:  # drawing took longer than a period: do not try to catch up
                    next_t = time.monotonic()
                    delay = 0.0
                stop.wait(delay)
        if not console.is_terminal:
            console.print(frame())
    finally:
        if notifier is not None:
            notifier.stop()
    return 0

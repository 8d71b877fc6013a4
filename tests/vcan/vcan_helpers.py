"""Helpers for the SocketCAN (vcan) tests: frames as comparable tuples, candump as a witness,
small recordings, and commands with timeouts scaled for the emulated guest CPU."""

from __future__ import annotations

import dataclasses
import pathlib
import random
import re
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time

import can

from vcan_support import SLOWDOWN

CAN_EFF_FLAG = 0x80000000
#: Marker frames the tests send around a capture (29-bit id no recording here uses).
SENTINEL_ID = 0x1FFFFF5A
SYNC_DATA = b"XEV-SYNC"
END_DATA = b"XEV-END!"


@dataclasses.dataclass(frozen=True)
class Frame:
    """What a frame is on the bus, without its timestamp: the unit the tests compare."""

    arbitration_id: int
    is_extended_id: bool
    is_remote_frame: bool
    is_fd: bool
    bitrate_switch: bool
    dlc: int
    data: bytes

    @classmethod
    def of(cls, msg: can.Message) -> Frame:
        fd = bool(msg.is_fd)
        return cls(
            msg.arbitration_id,
            bool(msg.is_extended_id),
            bool(msg.is_remote_frame),
            fd,
            bool(msg.bitrate_switch) if fd else False,
            msg.dlc,
            b"" if msg.is_remote_frame else bytes(msg.data),
        )


# `bench COMMAND ...` through bench.cli.main, with only COMMAND's module registered: the
# console script imports every subcommand (cantools, scipy, rich, ...) to build its help,
# which costs about 45 s more per process on the guest's emulated CPU than the command's own.
_ONE_COMMAND = (
    "import sys, bench.cli as c\n"
    "if hasattr(c, '_command_modules'): c._command_modules = lambda: [sys.argv[1]]\n"
    "sys.exit(c.main(sys.argv[1:]))"
)


def bench(command: str, *args: str) -> list[str]:
    """The command line of ``bench COMMAND ARGS`` run with this interpreter (same parser,
    same error handling and exit codes as the console script)."""
    return [sys.executable, "-c", _ONE_COMMAND, command, *args]


def timeout_s(host_s: float, realtime_s: float = 0.0) -> float:
    """A hang guard for work that needs about ``host_s`` of host CPU (scaled by the guest's
    slowdown) plus ``realtime_s`` of wall time that does not scale (a paced replay)."""
    return host_s * SLOWDOWN + realtime_s


def run(cmd: list[str], host_s: float, realtime_s: float = 0.0, **kw) -> subprocess.CompletedProcess:
    """Run ``cmd`` to completion under :func:`timeout_s`; output captured as text."""
    return subprocess.run(
        cmd, capture_output=True, text=True, timeout=timeout_s(host_s, realtime_s), stdin=subprocess.DEVNULL, **kw
    )


# --------------------------------------------------------------------------- recordings


def make_messages(n: int, rate_fps: float, *, seed: int = 7, fd: bool = True) -> list[can.Message]:
    """``n`` deterministic frames at about ``rate_fps``: 11- and 29-bit ids, DLC 0-8, remote
    frames, and (``fd``) some CAN FD frames with and without bit-rate switch."""
    rng = random.Random(seed)
    std_ids = rng.sample(range(0x080, 0x7F0), 30)
    ext_ids = [rng.randrange(0x800, 0x1FFFFF00) for _ in range(8)]
    msgs = []
    t = 1_700_000_000.0
    for _ in range(n):
        t += rng.uniform(0.2, 1.8) / rate_fps
        ext = rng.random() < 0.2
        aid = rng.choice(ext_ids if ext else std_ids)
        kind = rng.random()
        if kind < 0.04:
            msgs.append(
                can.Message(
                    timestamp=t,
                    arbitration_id=aid,
                    is_extended_id=ext,
                    is_remote_frame=True,
                    dlc=rng.randrange(0, 9),
                    channel=1,
                )
            )
        elif fd and kind < 0.12:
            size = rng.choice([12, 16, 20, 24, 32, 48, 64])
            msgs.append(
                can.Message(
                    timestamp=t,
                    arbitration_id=aid,
                    is_extended_id=ext,
                    is_fd=True,
                    bitrate_switch=rng.random() < 0.5,
                    data=rng.randbytes(size),
                    channel=1,
                )
            )
        else:
            msgs.append(
                can.Message(
                    timestamp=t,
                    arbitration_id=aid,
                    is_extended_id=ext,
                    data=rng.randbytes(rng.randrange(0, 9)),
                    channel=1,
                )
            )
    return msgs


def write_blf(path: pathlib.Path, msgs: list[can.Message]) -> pathlib.Path:
    """Write ``msgs`` with python-can's own BLF writer."""
    with can.BLFWriter(str(path)) as w:
        for m in msgs:
            w.on_message_received(m)
    return path


def read_frames(path: pathlib.Path) -> list[can.Message]:
    """All frames of a log, with python-can's reader for its suffix."""
    with can.LogReader(str(path)) as r:
        return list(r)


def write_canplayer_log(path: pathlib.Path, msgs: list[can.Message], channel: str = "vcan0") -> pathlib.Path:
    """Write ``msgs`` in can-utils' log format (what ``candump -L`` prints, ``canplayer -I`` reads);
    remote frames keep their DLC (``123#R4``)."""
    lines = []
    for m in msgs:
        aid = f"{m.arbitration_id:08X}" if m.is_extended_id else f"{m.arbitration_id:03X}"
        if m.is_remote_frame:
            body = f"R{m.dlc}" if m.dlc else "R"
        elif m.is_fd:
            body = f"#{1 if m.bitrate_switch else 0:X}{bytes(m.data).hex().upper()}"
        else:
            body = bytes(m.data).hex().upper()
        lines.append(f"({m.timestamp:.6f}) {channel} {aid}#{body}\n")
    path.write_text("".join(lines))
    return path


_LINE = re.compile(r"^\((?P<ts>[0-9.]+)\)\s+(?P<dev>\S+)\s+(?P<id>[0-9A-Fa-f]+)#(?P<body>\S*)")


def parse_candump_line(line: str) -> tuple[float, Frame] | None:
    """One ``candump -L`` line as (timestamp, Frame); None for anything else.

    :raises ValueError: a line in the log format whose frame part is malformed.
    """
    m = _LINE.match(line.strip())
    if not m:
        return None
    ident, body = m.group("id"), m.group("body")
    ext = len(ident) == 8
    aid = int(ident, 16)
    if body.startswith("#"):
        flags = int(body[1], 16)
        data = bytes.fromhex(body[2:])
        return float(m.group("ts")), Frame(aid, ext, False, True, bool(flags & 1), len(data), data)
    if body[:1] in ("R", "r"):
        dlc = int(body[1:], 16) if len(body) > 1 else 0
        return float(m.group("ts")), Frame(aid, ext, True, False, False, dlc, b"")
    data = bytes.fromhex(body)
    return float(m.group("ts")), Frame(aid, ext, False, False, False, len(data), data)


# --------------------------------------------------------------------------- sockets


def raw_send(channel: str, arbitration_id: int, data: bytes, *, extended: bool = True) -> None:
    """Send one classic frame through a raw AF_CAN socket (no python-can, no import cost)."""
    with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as s:
        s.bind((channel,))
        can_id = arbitration_id | (CAN_EFF_FLAG if extended else 0)
        s.send(struct.pack("=IB3x8s", can_id, len(data), data.ljust(8, b"\x00")))


def is_sentinel(f: Frame) -> bool:
    return f.arbitration_id == SENTINEL_ID and f.is_extended_id and f.data in (SYNC_DATA, END_DATA)


def wait_frames(channel: str, count: int, host_s: float) -> int:
    """Receive on ``channel`` until ``count`` frames arrived or the scaled timeout passed; return how many."""
    with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as s:
        s.bind((channel,))
        s.settimeout(0.2)
        got, end = 0, time.monotonic() + timeout_s(host_s)
        while got < count and time.monotonic() < end:
            try:
                s.recv(72)
                got += 1
            except TimeoutError:
                pass
        return got


class Candump:
    """``candump -L`` on a device as an independent witness of what was on the bus.

    ``start()`` returns once candump provably listens (a marker frame came back through it);
    ``stop()`` sends an end marker, waits until candump printed it (so every earlier frame is
    in), stops candump and returns the frames seen in between, markers left out.
    """

    def __init__(self, path: pathlib.Path, channel: str = "vcan0") -> None:
        if shutil.which("candump") is None:
            raise RuntimeError("candump not found (apt: can-utils)")
        self.path, self.channel = path, channel
        self.proc: subprocess.Popen | None = None

    def start(self) -> Candump:
        out = open(self.path, "w")
        # line-buffered so the markers can be seen while it runs; 8 MB receive buffer as root
        cmd = ["candump", "-L", "-r", str(8 << 20), self.channel]
        if shutil.which("stdbuf"):
            cmd = ["stdbuf", "-oL", *cmd]
        self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        out.close()
        self._await(SYNC_DATA, "start")
        return self

    def _await(self, data: bytes, what: str) -> None:
        end = time.monotonic() + timeout_s(3)
        while time.monotonic() < end:
            raw_send(self.channel, SENTINEL_ID, data)
            time.sleep(0.05)
            if any(is_sentinel(f) and f.data == data for f in self._read()):
                return
            if self.proc.poll() is not None:
                raise RuntimeError(f"candump exited ({self.proc.returncode}): {self.path.read_text()[-500:]}")
        raise RuntimeError(f"candump did not see the {what} marker on {self.channel}")

    def _read(self) -> list[Frame]:
        frames = []
        for line in self.path.read_text().splitlines():
            parsed = parse_candump_line(line)
            if parsed:
                frames.append(parsed[1])
        return frames

    def stop(self) -> list[Frame]:
        try:
            self._await(END_DATA, "end")
        finally:
            self.kill()
        return [f for f in self._read() if not is_sentinel(f)]

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout_s(5))
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


class StderrWatcher(threading.Thread):
    """Collect a child's stderr lines; ``wait_for(text)`` blocks until one contains ``text``."""

    def __init__(self, proc: subprocess.Popen) -> None:
        super().__init__(daemon=True)
        self.proc = proc
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self.start()

    def run(self) -> None:
        for line in self.proc.stderr:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self.lines.append("")
            self._cond.notify_all()

    def wait_for(self, text: str, host_s: float) -> bool:
        end = time.monotonic() + timeout_s(host_s)
        with self._cond:
            while not any(text in ln for ln in self.lines):
                if (self.lines and self.lines[-1] == "") or not self._cond.wait(max(0.0, end - time.monotonic())):
                    return any(text in ln for ln in self.lines)
                if time.monotonic() > end:
                    return False
        return True

    @property
    def text(self) -> str:
        with self._cond:
            return "".join(self.lines)

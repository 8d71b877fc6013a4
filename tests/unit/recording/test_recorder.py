"""`bench record` and the Recorder: clean close on real signals, filters, rotation, record → replay → record."""

from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import can
import pytest

from bench.cli import main
from bench.core.clock import FakeClock
from bench.recording.idfilter import selector_from_args
from bench.recording.reader import read_log
from bench.recording.recorder import Recorder
from bench.replay.scheduler import Replayer, ReplayOptions

# A process that fills a virtual bus from a thread and records it with `bench record`
# in its main thread (a virtual bus cannot be shared between processes).
RECORDER = textwrap.dedent(
    """
    import sys, threading, time, can
    from bench.cli import main

    def sender():
        with can.Bus(interface="virtual", channel="rec") as b:
            k = 0
            while True:
                b.send(can.Message(arbitration_id=0x100 + k % 50, is_extended_id=False, data=k.to_bytes(4, "little")))
                k += 1
                time.sleep(0.0005)

    threading.Thread(target=sender, daemon=True).start()
    raise SystemExit(main(["record", "--bus", "virtual:rec", sys.argv[1]]))
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("suffix, sig", [(".blf", signal.SIGTERM), (".asc", signal.SIGINT), (".log", signal.SIGTERM)])
def test_a_signal_leaves_a_complete_readable_file(tmp_path, suffix, sig):
    out = tmp_path / f"rec{suffix}"
    p = subprocess.Popen(
        [sys.executable, "-c", RECORDER, str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    try:
        assert p.stderr.readline().startswith("recording Virtual bus channel rec to ")
        time.sleep(0.7)
        p.send_signal(sig)
        _, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "Traceback" not in err
    msgs = list(read_log(out))  # strict: a cut BLF, a partial line, a missing header would raise
    n = int(err.split("recorded ")[1].split(" frames")[0].replace(",", ""))
    assert len(msgs) == n > 0
    counters = [int.from_bytes(m.data, "little") for m in msgs]
    assert counters == list(range(counters[0], counters[0] + n))  # nothing lost or reordered


def test_record_duration_filters_and_exit_code(vchannel, tmp_path, capsys):
    out = tmp_path / "d.asc"
    stop = threading.Event()

    def feed():
        with can.Bus(interface="virtual", channel=vchannel) as b:
            k = 0
            while not stop.is_set():
                b.send(can.Message(arbitration_id=0x100 + k % 4, is_extended_id=False, data=bytes([k % 256])))
                k += 1
                time.sleep(0.001)

    t = threading.Thread(target=feed)
    t.start()
    try:
        rc = main(["record", "--bus", f"virtual:{vchannel}", str(out), "--duration", "0.4", "--exclude", "0x101-0x102"])
    finally:
        stop.set()
        t.join()
    assert rc == 0
    ids = {m.arbitration_id for m in read_log(out)}
    assert ids == {0x100, 0x103}
    assert "filtered out" in capsys.readouterr().err


def test_record_unknown_suffix_is_exit_2(vchannel, tmp_path, capsys):
    assert main(["record", "--bus", f"virtual:{vchannel}", str(tmp_path / "x.txt"), "--duration", "0.1"]) == 2
    assert capsys.readouterr().err.startswith(f"error: {tmp_path / 'x.txt'}: unknown log format '.txt'")


def test_rotation_by_size(tmp_path):
    rec = Recorder(tmp_path / "rot.asc", max_bytes=4000)
    for k in range(400):
        rec.on_message_received(
            can.Message(timestamp=1.0 + k * 0.001, arbitration_id=0x100, is_extended_id=False, data=bytes(8))
        )
    rec.stop()
    files = sorted(tmp_path.glob("rot*.asc"))
    assert len(files) > 3
    assert sum(sum(1 for _ in read_log(f)) for f in files) == 400


class StampingBus:
    """Sends through a virtual bus that keeps timestamps, stamping each frame with the FakeClock:
    a stand-in for a bus whose driver timestamps frames on transmit."""

    def __init__(self, bus, clock) -> None:
        self.bus, self.clock = bus, clock

    def send(self, msg, timeout=None):
        m = copy.copy(msg)
        m.timestamp = 1_800_000_000.0 + self.clock.now()
        self.bus.send(m)


@pytest.mark.parametrize("suffix", [".blf", ".asc"])
def test_record_replay_record_round_trip(data_dir, vchannel, tmp_path, suffix):
    """Recorder listener + Replayer on a virtual bus, in one process: same frames, ids, data,
    flags and (speed 1, FakeClock) the same timing."""
    original = [m for m in read_log(data_dir / "replay_mixed.blf") if not m.is_error_frame]
    out = tmp_path / f"again{suffix}"
    clock = FakeClock(0.0)
    tx = can.Bus(interface="virtual", channel=vchannel, preserve_timestamps=True)
    rx = can.Bus(interface="virtual", channel=vchannel)
    rec = Recorder(out)
    notifier = can.Notifier(rx, [rec], timeout=0.05)
    try:
        st = Replayer(lambda: original, StampingBus(tx, clock), clock, ReplayOptions(speed=1.0)).run()
        deadline = time.monotonic() + 10
        while rec.received < len(original) and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        notifier.stop()
        rec.stop()
        tx.shutdown()
        rx.shutdown()
    assert st.frames_sent == len(original)
    again = list(read_log(out))

    def key(m):
        return (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_fd, m.bitrate_switch, m.dlc, bytes(m.data))

    assert [key(m) for m in again] == [key(m) for m in original]
    t0a, t0o = again[0].timestamp, original[0].timestamp
    for a, o in zip(again, original):
        assert a.timestamp - t0a == pytest.approx(o.timestamp - t0o, abs=2e-6)


def test_recorder_filter_and_counts(tmp_path):
    rec = Recorder(tmp_path / "f.blf", selector=selector_from_args("0x100-0x1FF", None))
    for i in (0x100, 0x200, 0x1FF, 0x300):
        rec.on_message_received(can.Message(arbitration_id=i, is_extended_id=False, data=b"\x01"))
    rec.stop()
    rec.stop()  # idempotent: python-can's Notifier.stop() calls it as well
    assert (rec.received, rec.recorded, rec.filtered) == (4, 2, 2)
    assert [m.arbitration_id for m in read_log(tmp_path / "f.blf")] == [0x100, 0x1FF]

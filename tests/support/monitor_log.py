"""A two-bus logger recording for the monitor tests: 165 ids on two channels, with a DBC.

Channel 0 (CAN 1) carries ids 0x100-0x163 (100 ids), channel 1 (CAN 2) ids 0x300-0x340 (65
ids) and 0x123 as well, so one id is on both buses (two rows). Every id has a GenMsgCycleTime
of 50, 100, 200, 500 or 1000 ms and a random phase, and two signals: ``Count`` (8-bit unsigned,
+1 per frame) and ``Level`` (12-bit signed, scale 0.1, −204.8…204.7). 0x101 keeps ``Level`` at
its field's top (saturated); 0x102 is listed with a 100 ms cycle but sent every 300 ms (late).
"""

from __future__ import annotations

import pathlib
import random

import can
import cantools
from cantools.database.can import Database, Message, Signal

from bench.bus.load import message_bits

CYCLES_MS = (50, 100, 200, 500, 1000)
CH1_IDS = tuple(range(0x100, 0x164))
CH2_IDS = (*range(0x300, 0x341), 0x123)
LATE_ID = 0x102


def monitor_dbc() -> Database:
    """The DBC of the recording (one message per id; 0x123 is the same message on both buses)."""
    messages = []
    for i, fid in enumerate(sorted(set(CH1_IDS) | set(CH2_IDS))):
        name = f"{'BODY' if fid < 0x300 else 'CHASSIS'}_{fid:03X}"
        signals = [
            Signal("Count", start=0, length=8, is_signed=False, minimum=0, maximum=255),
            Signal(
                "Level", start=8, length=12, is_signed=True, conversion=None, minimum=-204.8, maximum=204.7, unit="%"
            ),
        ]
        signals[1].conversion = cantools.database.conversion.LinearConversion(scale=0.1, offset=0, is_float=False)
        messages.append(
            Message(
                frame_id=fid, name=name, length=8, signals=signals, cycle_time=CYCLES_MS[i % len(CYCLES_MS)], senders=[]
            )
        )
    return Database(messages=messages)


def write_dbc(path: pathlib.Path) -> pathlib.Path:
    path.write_text(monitor_dbc().as_dbc_string())
    return path


def monitor_frames(duration_s: float = 20.0, *, seed: int = 0) -> list[can.Message]:
    """The recording's frames, time-ordered, timestamps from 0 [s]."""
    db = monitor_dbc()
    rnd = random.Random(seed)
    out: list[tuple[float, int, can.Message]] = []
    for channel, ids in ((0, CH1_IDS), (1, CH2_IDS)):
        for fid in ids:
            msg = db.get_message_by_frame_id(fid)
            period = msg.cycle_time / 1000.0 * (3 if fid == LATE_ID else 1)
            t = rnd.uniform(0, period)
            k = 0
            while t < duration_s:
                level = 204.7 if fid == 0x101 else round(((k * 7 + fid) % 400 - 200) * 0.1, 1)
                data = bytearray(msg.encode({"Count": k % 256, "Level": level}))
                data[3:8] = bytes([fid & 0xFF, channel, 0, 0, 0])
                out.append(
                    (
                        t,
                        channel,
                        can.Message(timestamp=t, arbitration_id=fid, is_extended_id=False, data=data, channel=channel),
                    )
                )
                k += 1
                t += period
    out.sort(key=lambda x: (x[0], x[1]))
    return [m for _, _, m in out]


def channel_load_pct(frames: list[can.Message], duration_s: float, bitrate: float = 500_000) -> dict[int, float]:
    """Mean bus load per channel over the recording [%] (worst-case stuffing)."""
    busy: dict[int, float] = {}
    for f in frames:
        busy[f.channel] = busy.get(f.channel, 0.0) + message_bits(f).time_s(bitrate)
    return {ch: 100.0 * b / duration_s for ch, b in busy.items()}


def write_monitor_log(path: pathlib.Path, duration_s: float = 20.0) -> pathlib.Path:
    """Write the recording with bench's writer (BLF, ASC … by suffix)."""
    from bench.recording.writer import open_writer

    writer = open_writer(path)
    for f in monitor_frames(duration_s):
        writer.on_message_received(f)
    writer.stop()
    return path

"""Regenerate the replay/recording-reader test files in this folder (deterministic; run from anywhere).

Good files are written by python-can's own writers (BLFWriter, ASCWriter,
CanutilsLogWriter) and by our Recorder; bad ones are derived from them by cutting
or damaging bytes/lines at known places, so the tests can pin exact messages.

    .venv/bin/python tests/data/make_replay_data.py
"""

from __future__ import annotations

import pathlib
import random
import threading
import time

import can

HERE = pathlib.Path(__file__).resolve().parent
T0 = 1_700_000_000.0  # unix time of the first frame [s]


def mixed_frames() -> list[can.Message]:
    """~300 frames on 2 channels: std/ext ids, CAN FD (BRS), remote, error frames, Rx and Tx."""
    rng = random.Random(7)
    out = []
    t = T0
    for i in range(300):
        t += rng.choice([0.0, 0.0005, 0.001, 0.002, 0.01])  # bursts (0.0: due together) and gaps
        kind = i % 15
        ch = 0 if i % 4 else 1
        if kind == 5:
            m = can.Message(
                timestamp=t,
                arbitration_id=0x18DAF100 + i % 16,
                is_extended_id=True,
                data=bytes([i % 256, 1, 2, 3]),
                channel=ch,
                is_rx=False,
            )
        elif kind == 7:
            m = can.Message(
                timestamp=t,
                arbitration_id=0x300 + i % 8,
                is_extended_id=False,
                is_fd=True,
                bitrate_switch=True,
                data=bytes((i + k) % 256 for k in range(32)),
                channel=ch,
            )
        elif kind == 9:
            m = can.Message(
                timestamp=t, arbitration_id=0x7DF, is_extended_id=False, is_remote_frame=True, dlc=8, channel=ch
            )
        elif kind == 14 and i == 149:
            m = can.Message(timestamp=t, is_error_frame=True, channel=ch)
        else:
            m = can.Message(
                timestamp=t,
                arbitration_id=0x100 + i % 40,
                is_extended_id=False,
                data=bytes([(i * 7 + k) % 256 for k in range(8)]),
                channel=ch,
                is_rx=(i % 3 != 0),
            )
        out.append(m)
    return out


def write(path: pathlib.Path, frames: list[can.Message], **kw) -> None:
    with can.Logger(str(path), **kw) as w:
        for m in frames:
            w.on_message_received(m)


def many_frames(n: int) -> list[can.Message]:
    return [
        can.Message(
            timestamp=T0 + k * 0.001,
            arbitration_id=0x100 + k % 200,
            is_extended_id=False,
            data=k.to_bytes(4, "little") + bytes(4),
        )
        for k in range(n)
    ]


def main() -> None:
    frames = mixed_frames()
    write(HERE / "replay_mixed.blf", frames)
    write(HERE / "replay_mixed.asc", frames)
    write(HERE / "replay_mixed.log", frames)

    # a multi-container BLF (small containers) to cut and damage
    multi = HERE / "replay_multi.blf"
    with can.io.BLFWriter(str(multi), max_container_size=4096) as w:
        for m in many_frames(2000):
            w.on_message_received(m)
    data = multi.read_bytes()
    (HERE / "bad_truncated.blf").write_bytes(data[: int(len(data) * 0.6)])
    # killed logger: python-can writes the final header only in stop(); restore the initial one
    head = bytearray(data)
    import struct

    struct.pack_into("<QQLL", head, 16, 144, 144, 0, 0)  # file size, uncompressed size, count, read
    (HERE / "bad_not_finalised.blf").write_bytes(bytes(head))
    corrupt = bytearray(data)
    # damage the deflate stream of the second container (object at the offset found below)
    offs = [i for i in range(144, len(data) - 4) if data[i : i + 4] == b"LOBJ"]
    second = offs[1]
    for k in range(second + 40, second + 80):
        corrupt[k] ^= 0x5A
    (HERE / "bad_corrupt.blf").write_bytes(bytes(corrupt))
    (HERE / "bad_not_blf.blf").write_bytes(b"this is not a BLF file at all\n" * 10)
    (HERE / "bad_empty.blf").write_bytes(b"")
    (HERE / "bad_unknown.xyz").write_text("1 2 3\n")

    asc = (HERE / "replay_mixed.asc").read_text().splitlines()
    bad = list(asc)
    bad.insert(9, "this line is garbage")  # line 10
    bad.insert(19, bad[19].rsplit(" ", 3)[0])  # line 20: a frame cut short (fewer data bytes than its DLC)
    (HERE / "bad_garbage.asc").write_text("\n".join(bad) + "\n")
    back = list(asc)
    # swap two frame lines so that a timestamp goes backwards (lines 30 and 31 of the file)
    back[29], back[30] = back[30], back[29]
    (HERE / "bad_backwards.asc").write_text("\n".join(back) + "\n")

    log = (HERE / "replay_mixed.log").read_text().splitlines()
    log.insert(4, "(1700000000.100000) can0 12G#0011")  # line 5
    (HERE / "bad_candump.log").write_text("\n".join(log) + "\n")

    # written by our recorder from a virtual bus
    from bench.recording.recorder import Recorder

    rec = Recorder(HERE / "recorded_by_bench.blf")
    chan = f"mkdata-{time.time_ns()}"
    with can.Bus(interface="virtual", channel=chan) as tx, can.Bus(interface="virtual", channel=chan) as rx:
        notifier = can.Notifier(rx, [rec])
        for k in range(100):
            tx.send(can.Message(arbitration_id=0x200 + k % 10, is_extended_id=False, data=bytes([k])))
        time.sleep(0.2)
        notifier.stop()
    rec.stop()
    assert rec.recorded == 100, rec.recorded
    _ = threading  # (kept for readers: Notifier runs its own thread)


if __name__ == "__main__":
    main()

"""candump -L logs (``.log``): ``(TIMESTAMP) CHANNEL ID#DATA [R|T]`` lines, as can-utils writes them."""

from __future__ import annotations

import pathlib
from collections.abc import Iterator

import can

from bench.recording.reader import IDENTIFIER, UNPARSABLE, ReadStats, _emit_bad, _frame_ok, _open, _text_lines

#: how a place in this format is written after the path
PLACE = ":{}"

_CAN_ERR_FLAG = 0x20000000
#: the largest id candump writes for an error frame (CAN_ERR_FLAG | CAN_ERR_MASK)
_CAN_ERR_MAX = 0x3FFFFFFF
_HEX = frozenset("0123456789abcdefABCDEF")


class _WideId(ValueError):
    """An id wider than 29 bits that is no error frame."""


def _candump_frame(temp: str) -> can.Message:
    """One ``(ts) channel id#data [R|T]`` line (python-can's CanutilsLogReader grammar)."""
    parts = temp.split()
    if len(parts) == 4:
        ts_s, channel_s, frame, direction = parts
        if direction.lower() not in ("r", "t"):
            raise ValueError(f"direction {direction!r} is neither R nor T")
        is_rx = direction.lower() == "r"
    elif len(parts) == 3:
        ts_s, channel_s, frame = parts
        is_rx = True
    else:
        raise ValueError("expected '(TIMESTAMP) CHANNEL ID#DATA'")
    if not (ts_s.startswith("(") and ts_s.endswith(")")):
        raise ValueError(f"timestamp {ts_s!r} is not in parentheses")
    ts = float(ts_s[1:-1])
    if "#" not in frame:
        raise ValueError(f"frame {frame!r} has no '#'")
    id_s, data = frame.split("#", 1)
    can_id = int(id_s, 16)
    channel: int | str = int(channel_s) if channel_s.isdigit() else channel_s
    if can_id & _CAN_ERR_FLAG and can_id <= _CAN_ERR_MAX:
        # SocketCAN's error frames: CAN_ERR_FLAG and the error class in the id, details in the data
        if len(data) % 2 or data.startswith("#"):
            raise ValueError(f"error frame data {data!r} is not hex bytes")
        return can.Message(timestamp=ts, is_error_frame=True, channel=channel, data=bytes.fromhex(data))
    if can_id > 0x1FFFFFFF:
        raise _WideId(f"id {id_s} is wider than 29 bits (and not an error frame)")
    is_fd = brs = esi = False
    if data and data[0] == "#":
        # CAN FD: '##' then one hex digit of flags (BRS 1, ESI 2), then 0-64 data bytes
        if len(data) < 2 or data[1] not in _HEX:
            raise ValueError("CAN FD frame '##' needs one hex digit of flags after it (e.g. 123##1AABB)")
        is_fd = True
        fd_flags = int(data[1], 16)
        brs, esi = bool(fd_flags & 0x01), bool(fd_flags & 0x02)
        data = data[2:]
    if data and data[0].lower() == "r":
        dlc = int(data[1:]) if len(data) > 1 else 0
        return can.Message(
            timestamp=ts,
            arbitration_id=can_id,
            is_extended_id=len(id_s) > 3,
            is_remote_frame=True,
            is_rx=is_rx,
            dlc=dlc,
            channel=channel,
        )
    if len(data) % 2:
        raise ValueError(f"odd number of hex digits in data {data!r}")
    payload = bytes.fromhex(data)
    return can.Message(
        timestamp=ts,
        arbitration_id=can_id,
        is_extended_id=len(id_s) > 3,
        is_fd=is_fd,
        is_rx=is_rx,
        bitrate_switch=brs,
        error_state_indicator=esi,
        dlc=len(payload),
        data=payload,
        channel=channel,
    )


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of a candump -L log, each with its line number."""
    f = _open(p, gz, binary=False)
    try:
        for lineno, raw in _text_lines(f, p, st, lenient):
            temp = raw.strip()
            if not temp:
                continue
            where = f":{lineno}"
            try:
                msg = _candump_frame(temp)
            except _WideId as exc:
                _emit_bad(st, lenient, p, where, f"bad candump line ({exc}): {temp[:60]!r}", IDENTIFIER)
                continue
            except (ValueError, OverflowError) as exc:
                _emit_bad(st, lenient, p, where, f"bad candump line ({exc}): {temp[:60]!r}", UNPARSABLE)
                continue
            if _frame_ok(msg, st, lenient, p, where):
                yield msg, lineno
    finally:
        f.close()

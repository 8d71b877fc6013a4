"""python-can's CSV log (``timestamp,arbitration_id,extended,remote,error,dlc,data``, data in base64)."""

from __future__ import annotations

import pathlib
from base64 import b64decode
from collections.abc import Iterator

import can

from bench.recording.reader import (
    DATA_LENGTH,
    MAX_LINE_CHARS,
    UNPARSABLE,
    ReadStats,
    _Bad,
    _emit_bad,
    _frame_ok,
    _open,
    _text_lines,
)

#: how a place in this format is written after the path
PLACE = ":{}"


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of a python-can CSV log, each with its line number."""
    f = _open(p, gz, binary=False)
    try:
        header = f.readline(MAX_LINE_CHARS)
        if not header.strip().lower().startswith("timestamp"):
            raise _Bad(
                ":1",
                "not a python-can CSV log (first line is not the 'timestamp,arbitration_id,...' header)",
                fatal=True,
            )
        for lineno, raw in _text_lines(f, p, st, lenient, first=2):
            line = raw.strip()
            if not line:
                continue
            where = f":{lineno}"
            try:
                ts, arb, ext, rtr, err, dlc, data = line.split(",")
                msg = can.Message(
                    timestamp=float(ts),
                    arbitration_id=int(arb, 16),
                    is_extended_id=ext == "1",
                    is_remote_frame=rtr == "1",
                    is_error_frame=err == "1",
                    dlc=int(dlc),
                    data=b64decode(data, validate=True),
                )
            except (ValueError, TypeError, OverflowError) as exc:
                _emit_bad(st, lenient, p, where, f"bad CSV row ({exc}): {line[:60]!r}", UNPARSABLE)
                continue
            if not 0 <= msg.dlc <= 64:
                _emit_bad(
                    st, lenient, p, where, f"DLC {msg.dlc} is not a data length (0 to 64): {line[:60]!r}", DATA_LENGTH
                )
                continue
            # python-can's writer puts the byte count in the dlc column; remote frames carry none
            if not (msg.is_remote_frame or msg.is_error_frame) and len(msg.data) != msg.dlc:
                _emit_bad(
                    st,
                    lenient,
                    p,
                    where,
                    f"row says {msg.dlc} data bytes but has {len(msg.data)}: {line[:60]!r}",
                    DATA_LENGTH,
                )
                continue
            if _frame_ok(msg, st, lenient, p, where):
                yield msg, lineno
    finally:
        f.close()

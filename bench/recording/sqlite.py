"""python-can's SQLite log (``.db``, table ``messages``), read row by row, each row checked.

The columns are python-can's ``SqliteWriter``'s (``ts, arbitration_id, extended, remote, error,
dlc, data``) and a row becomes a frame as python-can's ``SqliteReader`` makes it; a row that
cannot (a wrong type, a missing value, too few columns) is a bad record, ``file.db: row N: …``,
and with ``lenient`` skipped and counted. A database that cannot be opened or read on (no
``messages`` table, a damaged page) ends the read in both modes.
"""

from __future__ import annotations

import pathlib
import sqlite3
from collections.abc import Iterator

import can

from bench.recording.reader import UNPARSABLE, ReadStats, _Bad, _emit_bad, _frame_ok

#: how a place in this format is written after the path (a row's 1-based number)
PLACE = ": row {}"

_MAGIC = b"SQLite format 3\x00"


def _row_frame(row: tuple) -> can.Message:
    """A ``messages`` row as python-can's SqliteReader reads it; ValueError if it is not one."""
    if len(row) != 7:
        raise ValueError(f"{len(row)} columns, expected 7 (ts, arbitration_id, extended, remote, error, dlc, data)")
    ts, can_id, ext, rtr, err, dlc, data = row
    if not isinstance(ts, (int, float)):
        raise ValueError(f"timestamp {ts!r} is not a number")
    for name, v in (("arbitration_id", can_id), ("dlc", dlc)):
        if not isinstance(v, int) or v < 0:
            raise ValueError(f"{name} {v!r} is not a whole number >= 0")
    if not isinstance(data, bytes):
        raise ValueError(f"data is {type(data).__name__}, not a blob")
    return can.Message(
        timestamp=float(ts),
        is_remote_frame=bool(rtr),
        is_extended_id=bool(ext),
        is_error_frame=bool(err),
        arbitration_id=can_id,
        dlc=dlc,
        data=data,
    )


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of a python-can SQLite log, each with its 1-based row number."""
    with open(p, "rb") as fh:
        if fh.read(16) != _MAGIC:
            raise _Bad("", "cannot open as .db log: not an SQLite database", fatal=True)
    try:
        conn = sqlite3.connect(f"{p.resolve().as_uri()}?mode=ro", uri=True, check_same_thread=False)
    except sqlite3.Error as exc:
        raise _Bad("", f"cannot open as .db log: {exc}", fatal=True) from None
    try:
        try:
            cur = conn.execute("SELECT * FROM messages")
        except sqlite3.Error as exc:
            raise _Bad("", f"cannot open as .db log: no python-can 'messages' table ({exc})", fatal=True) from None
        rows = 0
        while True:
            try:
                row = cur.fetchone()
            except sqlite3.Error as exc:
                raise _Bad(f": row {rows + 1}", f"unreadable database ({exc})", fatal=True) from None
            if row is None:
                break
            rows += 1
            where = f": row {rows}"
            try:
                msg = _row_frame(row)
            except (ValueError, OverflowError) as exc:
                _emit_bad(st, lenient, p, where, f"bad row ({exc})", UNPARSABLE)
                continue
            if _frame_ok(msg, st, lenient, p, where):
                yield msg, rows
    finally:
        conn.close()

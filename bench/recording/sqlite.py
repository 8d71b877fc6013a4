"""python-can's SQLite log (``.db``, table ``messages``): python-can's SqliteReader, the database checked first."""

from __future__ import annotations

import pathlib
from collections.abc import Iterator

import can

from bench.recording.reader import ReadStats, _parse_by_reader


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of a python-can SQLite log, each with its 1-based number."""

    def factory():
        import sqlite3

        from can.io.sqlite import SqliteReader

        with open(p, "rb") as fh:
            if fh.read(16) != b"SQLite format 3\x00":
                raise ValueError("not an SQLite database")
        r = SqliteReader(str(p))
        try:
            r._cursor.execute(f"SELECT COUNT(*) FROM {r.table_name}")
        except sqlite3.Error as exc:
            r.stop()
            raise ValueError(f"no python-can 'messages' table ({exc})") from None
        return r

    return _parse_by_reader(factory, p, st, lenient)

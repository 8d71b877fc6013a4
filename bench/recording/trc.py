"""PEAK TRC logs: python-can's TRCReader's header and column parsers, each record checked."""

from __future__ import annotations

import pathlib
from collections.abc import Iterator

import can
from can.io.trc import TRCReader
from can.util import dlc2len

from bench.recording.reader import DATA_LENGTH, UNPARSABLE, ReadStats, _Bad, _emit_bad, _frame_ok, _open

#: how a place in this format is written after the path
PLACE = ":{}"


class _LineCounter:
    """Iterates a text file counting lines, for readers that take a file object."""

    def __init__(self, f) -> None:
        self.f = f
        self.lineno = 0

    def __iter__(self):
        return self

    def __next__(self) -> str:
        line = next(self.f)
        self.lineno += 1
        return line

    def readline(self) -> str:
        line = self.f.readline()
        if line:
            self.lineno += 1
        return line

    def close(self) -> None:
        self.f.close()


def _length_problem(r: TRCReader, cols: tuple[str, ...], msg: can.Message) -> str | None:
    """A 2.x record whose data bytes disagree with its length column (python-can keeps whatever
    bytes the data column has); 1.x records are parsed byte by byte for their DLC already."""
    if not r.columns or msg.is_remote_frame or msg.is_error_frame:
        return None
    n = len(msg.data)
    if "l" in r.columns:  # the data length [bytes]
        want = {int(cols[r.columns["l"]])}
    elif msg.is_fd:  # "L": the DLC code (python-can's writer puts the byte count there)
        want = {dlc2len(msg.dlc), msg.dlc}
    else:
        want = {min(8, msg.dlc)}
    if n in want:
        return None
    return f"record says {min(want)} data bytes but has {n}"


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of a TRC file, each with its line number (channels renumbered from 0)."""
    f = _LineCounter(_open(p, gz, binary=False))
    try:
        r = TRCReader(f)  # type: ignore[arg-type]  # a text file that counts its lines
        try:
            first = r._extract_header()
        except (ValueError, NotImplementedError) as exc:
            raise _Bad(f":{f.lineno}", f"bad TRC header: {exc}", fatal=True) from None

        def lines():
            if first is not None:
                yield f.lineno, first
            for raw in f:
                yield f.lineno, raw

        for lineno, raw in lines():
            temp = raw.strip()
            if not temp or temp.startswith(";"):
                continue
            where = f":{lineno}"
            cols = tuple(temp.split(maxsplit=r._num_columns))
            try:
                msg = r._parse_cols(cols)
            except (ValueError, IndexError, KeyError) as exc:
                _emit_bad(
                    st,
                    lenient,
                    p,
                    where,
                    f"bad TRC record ({str(exc) or type(exc).__name__}): {temp[:60]!r}",
                    UNPARSABLE,
                )
                continue
            if msg is None:
                st.ignored += 1
                continue
            if problem := _length_problem(r, cols, msg):
                _emit_bad(st, lenient, p, where, f"{problem}: {temp[:60]!r}", DATA_LENGTH)
                continue
            if isinstance(msg.channel, int):
                msg.channel -= 1  # TRC numbers buses from 1; python-can's BLF/ASC readers from 0
            if _frame_ok(msg, st, lenient, p, where):
                yield msg, lineno
    finally:
        f.close()

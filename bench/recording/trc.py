"""PEAK TRC logs: python-can's TRCReader's header and column parsers, each record checked."""

from __future__ import annotations

import pathlib
from collections.abc import Iterator

import can
from can.io.trc import TRCReader
from can.util import dlc2len

from bench.recording.reader import DATA_LENGTH, MAX_LINE_CHARS, UNPARSABLE, ReadStats, _Bad, _emit_bad, _frame_ok, _open

#: how a place in this format is written after the path
PLACE = ":{}"


class _LineCounter:
    """Iterates a text file counting lines, for readers that take a file object; a line longer
    than :data:`~bench.recording.reader.MAX_LINE_CHARS` is read past in pieces and comes out
    empty, its number noted in ``overlong``."""

    def __init__(self, f, lenient: bool) -> None:
        self.f = f
        self.lenient = lenient
        self.lineno = 0
        self.overlong: list[int] = []

    def __iter__(self):
        return self

    def __next__(self) -> str:
        line = self.readline()
        if not line:
            raise StopIteration
        return line

    def readline(self) -> str:
        line = self.f.readline(MAX_LINE_CHARS + 1)
        if not line:
            return line
        self.lineno += 1
        if len(line) > MAX_LINE_CHARS:
            if not self.lenient:  # reported at once (strict), not after reading all of it
                raise _Bad(f":{self.lineno}", f"line longer than {MAX_LINE_CHARS:,} characters")
            while line and not line.endswith("\n"):
                line = self.f.readline(MAX_LINE_CHARS)
            self.overlong.append(self.lineno)
            return ";\n"  # a comment to the header parser; the caller reports the line
        return line

    def too_long(self, st: ReadStats, lenient: bool, p: pathlib.Path) -> None:
        """Report the overlong lines read so far (strict: the first raises)."""
        for n in self.overlong:
            _emit_bad(st, lenient, p, f":{n}", f"line longer than {MAX_LINE_CHARS:,} characters", UNPARSABLE)
        self.overlong.clear()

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
    f = _LineCounter(_open(p, gz, binary=False), lenient)
    try:
        r = TRCReader(f)  # type: ignore[arg-type]  # a text file that counts its lines
        try:
            first = r._extract_header()
        except (ValueError, NotImplementedError, OverflowError) as exc:
            raise _Bad(f":{f.lineno}", f"bad TRC header: {exc}", fatal=True) from None

        f.too_long(st, lenient, p)

        def lines():
            if first is not None:
                yield f.lineno, first
            for raw in f:
                if f.overlong:
                    f.too_long(st, lenient, p)
                    continue
                yield f.lineno, raw

        for lineno, raw in lines():
            temp = raw.strip()
            if not temp or temp.startswith(";"):
                continue
            where = f":{lineno}"
            cols = tuple(temp.split(maxsplit=r._num_columns))
            try:
                msg = r._parse_cols(cols)
            except (ValueError, IndexError, KeyError, OverflowError) as exc:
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

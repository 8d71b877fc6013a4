"""One bad-record policy in every reader (issue 15): each kind of bad record that
docs/formats/recordings.md names, in every format that can hold it, is refused with one line
naming the file and the place, and with ``lenient`` skipped and counted under its kind while the
good frames around it are read. Inputs that are no regular file are refused before they are
opened, by the log reader and by every YAML loader."""

from __future__ import annotations

import os
import pathlib
import sqlite3
import threading

import can
import pytest

from bench.core.errors import BenchError, RecordingError
from bench.recording.reader import (
    DATA_LENGTH,
    IDENTIFIER,
    TIMESTAMP,
    UNPARSABLE,
    ReadStats,
    read_log,
)

ASC_HEAD = "date Mon Jan 1 00:00:00.000 am 2024\nbase hex  timestamps absolute\nno internal events logged\n"
TRC_HEAD = (pathlib.Path(__file__).resolve().parents[2] / "data" / "bad" / "trc_short_data.trc").read_text()
TRC_HEAD = TRC_HEAD[: TRC_HEAD.rindex("\n", 0, len(TRC_HEAD) - 1) + 1]
CSV_HEAD = "timestamp,arbitration_id,extended,remote,error,dlc,data\n"

#: format -> (header, good line at t=1 s, good line at t=3 s, {kind: bad line at t=2 s}), line of the bad one
TEXT = {
    ".log": (
        "",
        "(1.0) can0 123#0102",
        "(3.0) can0 123#0304",
        {
            UNPARSABLE: "(2.0) can0 12G#00",
            DATA_LENGTH: "(2.0) can0 123#010203040506070809",
            IDENTIFIER: "(2.0) can0 800#01",
            TIMESTAMP: "(nan) can0 123#01",
        },
    ),
    ".asc": (
        ASC_HEAD,
        "   1.000000 1  123             Rx   d 2 01 02",
        "   3.000000 1  123             Rx   d 2 03 04",
        {
            UNPARSABLE: "this line is garbage",
            DATA_LENGTH: "   2.000000 1  123             Rx   d 2 01 02 03",
            IDENTIFIER: "   2.000000 1  800             Rx   d 1 01",
        },
    ),
    ".csv": (
        CSV_HEAD,
        "1.0,0x123,0,0,0,2,AQI=",
        "3.0,0x123,0,0,0,2,AwQ=",
        {
            UNPARSABLE: "2.0,0x123,0,0",
            DATA_LENGTH: "2.0,0x123,0,0,0,8,AQI=",
            IDENTIFIER: "2.0,0x800,0,0,0,1,AQ==",
            TIMESTAMP: "nan,0x123,0,0,0,1,AQ==",
        },
    ),
    ".trc": (
        TRC_HEAD,
        "      1      1000.000 DT  1     0123 Rx -  2    01 02",
        "      3      3000.000 DT  1     0123 Rx -  2    03 04",
        {
            UNPARSABLE: "      2      2000.000 DT  1     01G3 Rx -  2    01 02",
            DATA_LENGTH: "      2      2000.000 DT  1     0123 Rx -  8    01 02",
            IDENTIFIER: "      2      2000.000 DT  1     0800 Rx -  1    01",
            TIMESTAMP: "      2           nan DT  1     0123 Rx -  1    01",
        },
    ),
}
TEXT_CASES = [(fmt, kind) for fmt, (_, _, _, bad) in TEXT.items() for kind in bad]


def _text_file(tmp_path: pathlib.Path, fmt: str, kind: str) -> tuple[pathlib.Path, int]:
    head, good1, good2, bad = TEXT[fmt]
    p = tmp_path / f"{kind.replace(' ', '_')}{fmt}"
    p.write_text(head + f"{good1}\n{bad[kind]}\n{good2}\n")
    return p, head.count("\n") + 2


@pytest.mark.parametrize("fmt,kind", TEXT_CASES, ids=[f"{f}-{k}" for f, k in TEXT_CASES])
def test_text_formats_refuse_or_count_each_kind(fmt, kind, tmp_path):
    p, line = _text_file(tmp_path, fmt, kind)
    with pytest.raises(RecordingError) as ei:
        list(read_log(p))
    assert str(ei.value).startswith(f"{p}:{line}: ") and "\n" not in str(ei.value)
    st = ReadStats()
    msgs = list(read_log(p, lenient=True, stats=st))
    assert [round(m.timestamp - msgs[0].timestamp, 6) for m in msgs] == [0.0, 2.0]  # the two good ones
    assert (st.skipped, st.kinds) == (1, {kind: 1})
    assert st.problems[0].startswith(f"{p}:{line}: ")
    assert st.summary() == f"1 bad record skipped ({kind} 1)"


def _write(path: pathlib.Path, writer, msgs: list[can.Message]) -> None:
    w = writer(str(path))
    for m in msgs:
        w.on_message_received(m)
    w.stop()


def _binary_file(tmp_path: pathlib.Path, fmt: str, kind: str) -> pathlib.Path:
    good = [can.Message(timestamp=t, arbitration_id=0x123, is_extended_id=False, data=b"\1\2") for t in (1.0, 3.0)]
    bad = {
        IDENTIFIER: can.Message(timestamp=2.0, arbitration_id=0x800, is_extended_id=False, data=b"\1"),
        # a CAN FD object whose DLC code says 12 bytes and that carries 9
        DATA_LENGTH: can.Message(timestamp=2.0, arbitration_id=0x123, is_extended_id=False, is_fd=True, data=bytes(9)),
    }[kind]
    p = tmp_path / f"{kind.replace(' ', '_')}{fmt}"
    writer = {".blf": can.BLFWriter, ".db": can.SqliteWriter, ".mf4": can.io.MF4Writer}[fmt]
    _write(p, writer, [good[0], bad, good[1]])
    return p


BINARY_CASES = [(".blf", IDENTIFIER), (".blf", DATA_LENGTH), (".db", IDENTIFIER), (".mf4", IDENTIFIER)]


@pytest.mark.parametrize("fmt,kind", BINARY_CASES, ids=[f"{f}-{k}" for f, k in BINARY_CASES])
def test_binary_formats_refuse_or_count_each_kind(fmt, kind, tmp_path):
    p = _binary_file(tmp_path, fmt, kind)
    place = ": row 2: " if fmt == ".db" else ": frame 2: "
    with pytest.raises(RecordingError) as ei:
        list(read_log(p))
    assert str(ei.value).startswith(f"{p}{place}")
    st = ReadStats()
    msgs = list(read_log(p, lenient=True, stats=st))
    assert [round(m.timestamp - msgs[0].timestamp, 6) for m in msgs] == [0.0, 2.0]
    assert (st.skipped, st.kinds) == (1, {kind: 1})


def _sqlite(tmp_path: pathlib.Path, rows: list[tuple]) -> pathlib.Path:
    p = tmp_path / "x.db"
    conn = sqlite3.connect(p)
    conn.execute("CREATE TABLE messages (ts REAL, arbitration_id INTEGER, extended INTEGER, remote INTEGER, "
                 "error INTEGER, dlc INTEGER, data BLOB)")  # fmt: skip
    conn.executemany("INSERT INTO messages VALUES (?, ?, ?, ?, ?, ?, ?)", rows)
    conn.commit()
    conn.close()
    return p


@pytest.mark.parametrize(
    "row,kind,what",
    [
        ((2.0, 0x123, 0, 0, 0, 1, "text"), UNPARSABLE, "bad row (data is str, not a blob)"),
        ((2.0, None, 0, 0, 0, 1, b"\1"), UNPARSABLE, "bad row (arbitration_id None is not a whole number >= 0)"),
        ((2.0, 0x123, 0, 0, 0, 8, b"\1\2"), DATA_LENGTH, "frame says 8 data bytes but has 2"),
        ((float("inf"), 0x123, 0, 0, 0, 1, b"\1"), TIMESTAMP, "timestamp is inf"),
    ],
)
def test_sqlite_bad_rows(row, kind, what, tmp_path):
    good = [(1.0, 0x123, 0, 0, 0, 2, b"\1\2"), (3.0, 0x123, 0, 0, 0, 2, b"\3\4")]
    p = _sqlite(tmp_path, [good[0], row, good[1]])
    with pytest.raises(RecordingError) as ei:
        list(read_log(p))
    assert str(ei.value) == f"{p}: row 2: {what}"
    st = ReadStats()
    assert [m.timestamp for m in read_log(p, lenient=True, stats=st)] == [1.0, 3.0]
    assert st.kinds == {kind: 1}


def test_sqlite_without_messages_table(tmp_path):
    p = tmp_path / "x.db"
    sqlite3.connect(p).execute("CREATE TABLE other (a)").connection.commit()
    with pytest.raises(RecordingError, match=r"x\.db: cannot open as \.db log: no python-can 'messages' table"):
        list(read_log(p, lenient=True))


def test_summary_counts_per_kind_and_clamps(tmp_path):
    p = tmp_path / "mixed.log"
    p.write_text("(1.0) can0 123#01\nxx\nyy\n(2.0) can0 800#01\n(0.5) can0 123#01\n")
    st = ReadStats()
    assert len(list(read_log(p, lenient=True, stats=st))) == 2
    assert st.summary() == "3 bad records skipped (unparsable 2, identifier 1); 1 timestamp clamped"


# ---- inputs that are no regular file ----------------------------------------------------------


@pytest.fixture
def fifo(tmp_path):
    """A FIFO no one writes to: opening it for reading would block for ever."""
    made = []

    def make(name: str) -> pathlib.Path:
        p = tmp_path / name
        os.mkfifo(p)
        made.append(p)
        return p

    yield make
    for p in made:  # unblock anything that did open it, so a failing test cannot hang the run
        try:
            fd = os.open(p, os.O_WRONLY | os.O_NONBLOCK)
            os.close(fd)
        except OSError:
            pass


def _in_thread(fn) -> BaseException | None:
    """Run ``fn`` in a thread for at most 10 s; its exception (None if it returned)."""
    out: list[BaseException | None] = []

    def run():
        try:
            fn()
            out.append(None)
        except BaseException as exc:
            out.append(exc)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(10)
    assert out, "blocked on the input"
    return out[0]


@pytest.mark.parametrize("name", ["drive.blf", "drive.asc", "drive.log.gz", "drive.db", "drive.mf4"])
def test_fifo_recording_is_refused(name, fifo):
    p = fifo(name)
    exc = _in_thread(lambda: list(read_log(p)))
    assert isinstance(exc, RecordingError) and str(exc) == f"{p}: is a FIFO (named pipe), not a regular file"


def test_device_recording_is_refused():
    exc = _in_thread(lambda: list(read_log("/dev/zero")))
    assert isinstance(exc, RecordingError) and str(exc) == "/dev/zero: is a character device, not a regular file"


def _loaders():
    from bench.codec.profile import load_profile
    from bench.hil.session_file import load_session
    from bench.plant.battery_fit import load_fit
    from bench.plant.component_file import ComponentFile
    from bench.plant.params import load_plant

    return {
        "profile": load_profile,
        "plant": load_plant,
        "session": load_session,
        "battery fit": load_fit,
        "component": lambda p: ComponentFile(p, "motor"),
    }


@pytest.mark.parametrize("what", ["profile", "plant", "session", "battery fit", "component"])
def test_fifo_yaml_is_refused(what, fifo):
    p = fifo("x.yaml")
    exc = _in_thread(lambda: _loaders()[what](p))
    assert isinstance(exc, BenchError), exc
    assert str(exc).startswith(f"{p}: cannot read") and str(exc).endswith("is a FIFO (named pipe), not a regular file")


# ---- lines too long to hold ----------------------------------------------------------------


@pytest.mark.parametrize("fmt", sorted(TEXT))
def test_overlong_line_is_a_bad_record(fmt, tmp_path):
    """A line longer than MAX_LINE_CHARS is refused at once (strict) or read past in pieces and
    counted (lenient), never held whole."""
    from bench.recording.reader import MAX_LINE_CHARS

    head, good1, good2, _ = TEXT[fmt]
    p = tmp_path / f"long{fmt}"
    p.write_text(head + f"{good1}\n{'7' * (3 * MAX_LINE_CHARS)}\n{good2}\n")
    line = head.count("\n") + 2
    with pytest.raises(RecordingError) as ei:
        list(read_log(p))
    assert str(ei.value) == f"{p}:{line}: line longer than {MAX_LINE_CHARS:,} characters"
    st = ReadStats()
    assert len(list(read_log(p, lenient=True, stats=st))) == 2
    assert st.kinds == {UNPARSABLE: 1}


def test_gzip_bomb_of_one_line(tmp_path):
    """8 MB of one line in a 8 kB .log.gz: refused at the line, after reading one piece of it."""
    import gzip

    p = tmp_path / "bomb.log.gz"
    with gzip.open(p, "wb") as f:
        f.write(b"(1.0) can0 123#00\n")
        for _ in range(8):
            f.write(b"A" * (1 << 20))
    assert p.stat().st_size < 64 * 1024
    with pytest.raises(RecordingError, match=r"bomb\.log\.gz:2: line longer than"):
        list(read_log(p))
    st = ReadStats()
    assert len(list(read_log(p, lenient=True, stats=st))) == 1 and st.skipped == 1

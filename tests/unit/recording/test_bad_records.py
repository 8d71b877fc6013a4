"""Bad records python-can's readers accept (issue 15, item 6): refused naming file:line, or with
``lenient`` skipped and counted, in every text format. The files are tests/data/bad/<case>."""

from __future__ import annotations

import pathlib

import pytest

from bench.recording.reader import read_log
from log_errors import assert_strict_error, read_lenient

BAD = pathlib.Path(__file__).resolve().parents[2] / "data" / "bad"

#: case file -> (the error after the path, the lines that make a good frame before the bad one)
CASES = {
    "candump_fd_no_flags.log": (
        ":1: bad candump line (CAN FD frame '##' needs one hex digit of flags after it (e.g. 123##1AABB)): "
        "'(1.0) can0 130##'",
        "(0.5) can0 130##1AABB\n",
    ),
    "candump_fd_bad_flags.log": (
        ":1: bad candump line (CAN FD frame '##' needs one hex digit of flags after it (e.g. 123##1AABB)): "
        "'(1.0) can0 130##x0'",
        "(0.5) can0 130##1AABB\n",
    ),
    "candump_fd_odd_data.log": (
        ":1: bad candump line (odd number of hex digits in data 'ABC'): '(1.0) can0 130##1ABC'",
        "(0.5) can0 130##1AABB\n",
    ),
    "candump_id_over_29_bits.log": (
        ":1: bad candump line (id 1FFFFFFFF is wider than 29 bits (and not an error frame)): '(1.0) can0 1FFFFFFFF#00'",
        "(0.5) can0 12345678#00\n",
    ),
    "asc_classic_dlc9.asc": (
        ":4: classic CAN frame with 9 data bytes (max 8): '1.000000 1  123             Rx   d 9 01 02 03 04 05 06 07 08'",
        None,
    ),
    "trc_short_data.trc": (
        ":19: record says 8 data bytes but has 2: '1       100.000 DT  1     0123 Rx -  8    00 01'",
        None,
    ),
    "csv_short_data.csv": (":2: row says 8 data bytes but has 2: '1.0,0x123,0,0,0,8,AAE='", None),
    "csv_negative_dlc.csv": (":2: DLC -3 is not a data length (0 to 64): '1.0,0x123,0,0,0,-3,AAE='", None),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_strict_names_the_file_and_line(case):
    assert_strict_error(BAD / case, CASES[case][0])


def _with_a_good_frame(case: str, tmp_path: pathlib.Path) -> pathlib.Path:
    """The case file with one good frame before its bad record (ASC, TRC, CSV: one after it)."""
    text = (BAD / case).read_text()
    good = CASES[case][1]
    if good is not None:
        text = good + text
    elif case.endswith(".asc"):
        text += "   2.000000 1  123             Rx   d 2 01 02\n"
    elif case.endswith(".trc"):
        text += "      2       200.000 DT  1     0123 Rx -  2    00 01\n"
    else:
        text += "2.0,0x123,0,0,0,2,AAE=\n"
    out = tmp_path / case
    out.write_text(text)
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_lenient_skips_and_counts(case, tmp_path):
    n, st = read_lenient(_with_a_good_frame(case, tmp_path))
    assert (n, st.skipped) == (1, 1)
    assert len(st.problems) == 1


def test_zero_byte_fd_frame_is_a_frame(tmp_path):
    """``130##1`` is a CAN FD frame with BRS and no data bytes, as can-utils' cansend and
    candump -L write it (lib.c parse_canframe): a frame, not a bad record."""
    p = tmp_path / "fd0.log"
    p.write_text("(1.0) can0 130##1\n(1.1) can0 130##0\n")
    a, b = list(read_log(p))
    assert (a.is_fd, a.bitrate_switch, a.dlc, bytes(a.data)) == (True, True, 0, b"")
    assert (b.is_fd, b.bitrate_switch) == (True, False)


def test_candump_error_frames_of_every_class(tmp_path):
    """An id with CAN_ERR_FLAG (0x20000000) is a SocketCAN error frame whatever its error class,
    not a data frame with the flag masked off."""
    p = tmp_path / "err.log"
    p.write_text("(1.0) can0 20000080#0000000000000000\n(1.1) can0 20000004#0004000000000000\n(1.2) can0 123#01\n")
    msgs = list(read_log(p))
    assert [m.is_error_frame for m in msgs] == [True, True, False]
    assert msgs[2].arbitration_id == 0x123


def test_asc_classic_dlc_over_8_with_8_bytes_is_a_frame(tmp_path):
    """DLC 9..15 on classic CAN means 8 data bytes (ISO 11898-1): 8 bytes given is a frame."""
    text = (BAD / "asc_classic_dlc9.asc").read_text().replace(" 08 09", " 08")
    p = tmp_path / "ok.asc"
    p.write_text(text)
    (m,) = list(read_log(p))
    assert bytes(m.data) == bytes(range(1, 9))


def test_asc_more_bytes_than_the_dlc(tmp_path):
    text = (BAD / "asc_classic_dlc9.asc").read_text().replace("d 9 01 02 03 04 05 06 07 08 09", "d 2 01 02 03")
    p = tmp_path / "more.asc"
    p.write_text(text)
    assert_strict_error(p, ":4: frame says 2 data bytes but has 3: '1.000000 1  123             Rx   d 2 01 02 03'")

"""read_log / open_writer / id lists: real files from python-can's writers and our recorder, and bad ones."""

from __future__ import annotations

import gzip

import can
import pytest

from bench.core.errors import ParameterError, RecordingError
from bench.recording.idfilter import IdSelector, parse_id_list, selector_from_args
from bench.recording.reader import ReadStats, open_writer, read_log


def _key(m: can.Message):
    return (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_error_frame, m.is_fd,
            m.bitrate_switch, m.dlc, bytes(m.data), m.channel)


# ----------------------------------------------------------------------------- good files

def test_blf_asc_and_candump_hold_the_same_frames(data_dir):
    blf = list(read_log(data_dir / "replay_mixed.blf"))
    asc = list(read_log(data_dir / "replay_mixed.asc"))
    log = list(read_log(data_dir / "replay_mixed.log"))
    assert len(blf) == len(asc) == len(log) == 300
    # candump names channels can0/can1; BLF and ASC number them (python-can: from 0)
    assert [_key(m) for m in blf] == [_key(m) for m in asc]
    # python-can's candump writer drops a remote frame's DLC ("7DF#R"), so compare it without
    no_rtr_dlc = lambda m: _key(m)[:6] + ((0 if m.is_remote_frame else m.dlc),) + _key(m)[7:-1]  # noqa: E731
    assert [no_rtr_dlc(m) for m in blf] == [no_rtr_dlc(m) for m in log]
    assert {m.channel for m in log} == {"can0", "can1"}
    t0b, t0a = blf[0].timestamp, asc[0].timestamp
    for b, a in zip(blf, asc):
        assert b.timestamp - t0b == pytest.approx(a.timestamp - t0a, abs=2e-6)


def test_flags_survive_reading(data_dir):
    msgs = list(read_log(data_dir / "replay_mixed.blf"))
    fd = [m for m in msgs if m.is_fd]
    assert fd and all(m.bitrate_switch and len(m.data) == 32 for m in fd)
    assert any(m.is_extended_id and m.arbitration_id >= 0x18DAF100 for m in msgs)
    rtr = [m for m in msgs if m.is_remote_frame]
    assert rtr and all(m.arbitration_id == 0x7DF and m.dlc == 8 for m in rtr)
    assert sum(m.is_error_frame for m in msgs) == 1
    assert {m.is_rx for m in msgs} == {True, False}
    assert {m.channel for m in msgs} == {0, 1}


def test_file_written_by_our_recorder_reads_back(data_dir):
    msgs = list(read_log(data_dir / "recorded_by_bench.blf"))
    assert [m.data[0] for m in msgs] == list(range(100))
    assert [m.arbitration_id for m in msgs[:10]] == list(range(0x200, 0x20A))


def test_read_is_lazy_and_counts(data_dir):
    st = ReadStats()
    it = read_log(data_dir / "replay_multi.blf", stats=st)
    first = next(it)
    assert first.arbitration_id == 0x100 and st.frames == 1
    assert sum(1 for _ in it) == 1999 and st.frames == 2000 and st.skipped == 0


@pytest.mark.parametrize("suffix", [".asc.gz", ".log.gz", ".trc", ".csv", ".db", ".mf4"])
def test_write_read_round_trip_other_formats(tmp_path, suffix):
    frames = [can.Message(timestamp=1000.0 + k * 0.01, arbitration_id=0x100 + k, is_extended_id=False,
                          data=bytes([k, 1, 2])) for k in range(20)]
    path = tmp_path / f"x{suffix}"
    w = open_writer(path)
    for m in frames:
        w.on_message_received(m)
    w.stop()
    got = list(read_log(path))
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in frames]
    assert got[-1].timestamp - got[0].timestamp == pytest.approx(0.19, abs=1e-3)


# ----------------------------------------------------------------------------- bad files (strict)

BAD = {
    "bad_truncated.blf": "bad_truncated.blf: truncated BLF: header says 20310 bytes, the file has 12186 (--lenient replays the readable frames)",
    "bad_not_finalised.blf": "bad_not_finalised.blf: truncated BLF: its header was never finalised (the logger did not close the file); --lenient replays the readable frames",
    "bad_corrupt.blf": "bad_corrupt.blf: corrupt BLF container at byte 1002 (after frame 85): Error -3 while decompressing data: invalid code lengths set",
    "bad_not_blf.blf": "bad_not_blf.blf: not a BLF file (no LOGG signature)",
    "bad_empty.blf": "bad_empty.blf: empty file",
    "bad_unknown.xyz": "bad_unknown.xyz: unknown log format '.xyz' (known: .asc, .blf, .csv, .db, .log, .mf4, .trc, each optionally .gz)",
    "bad_garbage.asc": "bad_garbage.asc:10: not an ASC record: 'this line is garbage'",
    "bad_backwards.asc": "bad_backwards.asc:31: timestamp 0.061000 s goes back 0.010000 s from the previous frame's (pass --lenient to clamp it)",
    "bad_candump.log": "bad_candump.log:5: bad candump line (invalid literal for int() with base 16: '12G'): '(1700000000.100000) can0 12G#0011'",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_file_is_one_line_naming_file_and_place(data_dir, name):
    with pytest.raises(RecordingError) as ei:
        for _ in read_log(data_dir / name):
            pass
    want = f"{data_dir / name}{BAD[name][len(name):]}"
    if name == "bad_corrupt.blf":  # the tail is zlib's own wording, which depends on the zlib build
        want = want.split(": Error -3")[0]
        assert str(ei.value).startswith(want + ": Error -3 while decompressing data: ")
    else:
        assert str(ei.value) == want
    assert "\n" not in str(ei.value)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(RecordingError, match=r"nope\.blf: no such file$"):
        read_log(tmp_path / "nope.blf")
    with pytest.raises(RecordingError, match=r": is a directory, not a log file$"):
        read_log(tmp_path)


def test_nan_timestamp_and_oversized_frame(tmp_path):
    p = tmp_path / "nan.log"
    p.write_text("(1.0) can0 100#00\n(nan) can0 101#00\n(2.0) can0 102#001122334455667788\n(3.0) can0 103#00\n")
    with pytest.raises(RecordingError, match=r"nan\.log: frame 2|nan\.log:2: timestamp is nan"):
        list(read_log(p))
    st = ReadStats()
    got = list(read_log(p, lenient=True, stats=st))
    assert [m.arbitration_id for m in got] == [0x100, 0x103]
    assert st.skipped == 2
    assert any("9 data bytes (max 8)" in s for s in st.problems)


def test_gzip_cut_short(tmp_path, data_dir):
    p = tmp_path / "cut.asc.gz"
    whole = gzip.compress((data_dir / "replay_mixed.asc").read_bytes())
    p.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(RecordingError, match=r"cut\.asc\.gz: compressed stream is truncated or corrupt after frame \d+"):
        list(read_log(p))
    st = ReadStats()
    got = list(read_log(p, lenient=True, stats=st))
    assert 0 < len(got) < 300 and st.truncated


def test_file_with_no_frames(tmp_path):
    p = tmp_path / "header_only.asc"
    p.write_text("date Mon Dec 14 10:00:00.000 2026\nbase hex  timestamps absolute\ninternal events logged\n")
    with pytest.raises(RecordingError, match=r"header_only\.asc: contains no CAN frames$"):
        list(read_log(p))


# ----------------------------------------------------------------------------- lenient

def test_lenient_counts_instead_of_failing(data_dir):
    cases = {
        "bad_garbage.asc": (300, 2, False),
        "bad_candump.log": (300, 1, False),
        "bad_truncated.blf": (1194, 1, True),
        "bad_not_finalised.blf": (2000, 1, True),
    }
    for name, (frames, skipped, truncated) in cases.items():
        st = ReadStats()
        n = sum(1 for _ in read_log(data_dir / name, lenient=True, stats=st))
        assert (n, st.skipped, st.truncated) == (frames, skipped, truncated), name
        assert st.problems and st.problems[0].startswith(str(data_dir / name))


def test_lenient_corrupt_blf_resumes_at_a_later_container(data_dir):
    st = ReadStats()
    got = list(read_log(data_dir / "bad_corrupt.blf", lenient=True, stats=st))
    ids = [int.from_bytes(m.data[:4], "little") for m in got]
    assert ids[:85] == list(range(85))  # everything before the damaged container
    assert ids[-1] == 1999  # and the end of the file
    assert st.skipped >= 1 and 1500 < len(got) < 2000


def test_lenient_clamps_backwards_timestamps(data_dir):
    st = ReadStats()
    got = list(read_log(data_dir / "bad_backwards.asc", lenient=True, stats=st))
    assert st.reordered == 1 and len(got) == 300
    assert all(b.timestamp >= a.timestamp for a, b in zip(got, got[1:]))


# ----------------------------------------------------------------------------- writer, ids

def test_open_writer_unknown_suffix(tmp_path):
    with pytest.raises(RecordingError, match=r"out\.txt: unknown log format '\.txt'"):
        open_writer(tmp_path / "out.txt")


def test_parse_id_list():
    f = parse_id_list("0x100-0x1FF,0x3A0, 3a1,7E8")
    assert str(f) == "0x100-0x1FF,0x3A0-0x3A1,0x7E8"
    assert 0x100 in f and 0x1FF in f and 0x3A1 in f and 0x7E8 in f
    assert 0xFF not in f and 0x200 not in f and 0x7E9 not in f
    for bad, msg in [("0x100-", "empty id"), ("12G", "not a hexadecimal"), ("0x200-0x100", "ends before"),
                     ("0x20000000", "outside")]:
        with pytest.raises(ParameterError, match=msg):
            parse_id_list(bad)


def test_selector_include_exclude():
    s = selector_from_args("0x100-0x1FF", "0x150")
    assert s(0x100) and not s(0x150) and not s(0x200)
    assert IdSelector().passes_all and IdSelector()(0x123)

"""read_log's one policy for every format: dispatch by suffix, path checks, time order, lazy counting."""

from __future__ import annotations

import gzip

import can
import pytest

from bench.core.errors import RecordingError
from bench.recording.reader import ReadStats, read_log
from log_errors import assert_strict_error


def _key(m: can.Message):
    return (
        m.arbitration_id,
        m.is_extended_id,
        m.is_remote_frame,
        m.is_error_frame,
        m.is_fd,
        m.bitrate_switch,
        m.dlc,
        bytes(m.data),
        m.channel,
    )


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
    for b, a in zip(blf, asc, strict=True):
        assert b.timestamp - t0b == pytest.approx(a.timestamp - t0a, abs=2e-6)


def test_read_is_lazy_and_counts(data_dir):
    st = ReadStats()
    it = read_log(data_dir / "replay_multi.blf", stats=st)
    first = next(it)
    assert first.arbitration_id == 0x100 and st.frames == 1
    assert sum(1 for _ in it) == 1999 and st.frames == 2000 and st.skipped == 0


def test_package_face_names_the_same_functions():
    import bench.recording
    from bench.recording import reader, writer

    assert bench.recording.read_log is reader.read_log and bench.recording.ReadStats is reader.ReadStats
    assert bench.recording.check_log_path is reader.check_log_path and bench.recording.open_writer is writer.open_writer


# ----------------------------------------------------------------------------- bad files (strict)

BAD = {
    "bad_empty.blf": ": empty file",
    "bad_unknown.xyz": ": unknown log format '.xyz' (known: .asc, .blf, .csv, .db, .log, .mf4, .trc, each optionally .gz)",
    "bad_backwards.asc": ":31: timestamp 0.061000 s goes back 0.010000 s from the previous frame's (pass --lenient to clamp it)",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_file_is_one_line_naming_file_and_place(data_dir, name):
    assert_strict_error(data_dir / name, BAD[name])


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
    with pytest.raises(
        RecordingError, match=r"cut\.asc\.gz: compressed stream is truncated or corrupt after frame \d+"
    ):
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


def test_lenient_clamps_backwards_timestamps(data_dir):
    st = ReadStats()
    got = list(read_log(data_dir / "bad_backwards.asc", lenient=True, stats=st))
    assert st.reordered == 1 and len(got) == 300
    assert all(b.timestamp >= a.timestamp for a, b in zip(got, got[1:], strict=False))

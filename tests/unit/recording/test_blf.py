"""BLF: flags and channels as python-can writes them, and truncated, unfinalised and corrupt files."""

from __future__ import annotations

import pytest

from bench.core.errors import RecordingError
from bench.recording.reader import ReadStats, read_log
from log_errors import assert_strict_error, read_lenient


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


BAD = {
    "bad_truncated.blf": ": truncated BLF: header says 20310 bytes, the file has 12186 (--lenient replays the readable frames)",
    "bad_not_finalised.blf": ": truncated BLF: its header was never finalised (the logger did not close the file); --lenient replays the readable frames",
    "bad_not_blf.blf": ": not a BLF file (no LOGG signature)",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_file_is_one_line_naming_file_and_place(data_dir, name):
    assert_strict_error(data_dir / name, BAD[name])


def test_corrupt_container_names_its_byte_and_frame(data_dir):
    path = data_dir / "bad_corrupt.blf"
    with pytest.raises(RecordingError) as ei:
        for _ in read_log(path):
            pass
    # the tail is zlib's own wording, which depends on the zlib build
    assert str(ei.value).startswith(
        f"{path}: corrupt BLF container at byte 1002 (after frame 85): Error -3 while decompressing data: "
    )
    assert "\n" not in str(ei.value)


@pytest.mark.parametrize("name, frames", [("bad_truncated.blf", 1194), ("bad_not_finalised.blf", 2000)])
def test_lenient_replays_a_truncated_file(data_dir, name, frames):
    n, st = read_lenient(data_dir / name)
    assert (n, st.skipped, st.truncated) == (frames, 1, True)
    assert st.problems


def test_lenient_corrupt_blf_resumes_at_a_later_container(data_dir):
    st = ReadStats()
    got = list(read_log(data_dir / "bad_corrupt.blf", lenient=True, stats=st))
    ids = [int.from_bytes(m.data[:4], "little") for m in got]
    assert ids[:85] == list(range(85))  # everything before the damaged container
    assert ids[-1] == 1999  # and the end of the file
    assert st.skipped >= 1 and 1500 < len(got) < 2000

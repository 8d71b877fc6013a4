"""BLF: flags and channels as python-can writes them; truncated, unfinalised, corrupt files and bad objects."""

from __future__ import annotations

import importlib.util
import logging

import can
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


# tests/data/bad/blf_*.blf (made by tests/data/bad/make_bad_blf.py from replay_multi.blf): python-can's
# parser loops forever on the first two inner cases, floods stderr on the third, and the header size 0
# was a traceback; each is one error naming the object, or the file header's field, and its place.
_INNER = "object 172 at byte 16 of the container at byte 1854 (after frame 171)"
_CONTAINER = "corrupt BLF container at byte 1854 (after frame 170)"
BAD_OBJECTS = {
    "blf_obj_size_zero.blf": f": {_INNER}: size 0 (a CAN_MESSAGE object is at least 48 bytes)",
    "blf_obj_size_short.blf": f": {_INNER}: size 20 (a CAN_MESSAGE object is at least 48 bytes)",
    "blf_obj_size_huge.blf": f": {_INNER}: size 4294967295 (at most 16777216)",
    "blf_unknown_header_version.blf": f": {_INNER}: unknown object header version 7 (known: 1, 2)",
    "blf_unknown_version_size_zero.blf": f": {_INNER}: unknown object header version 7 (known: 1, 2)",
    "blf_header_size_zero.blf": ": byte 4: file header size 0 (a BLF file header is at least 72 bytes)",
    "blf_header_size_huge.blf": ": byte 4: file header size 2147483647 (the file has 20310 bytes)",
    "blf_container_size_huge.blf": ": corrupt BLF: object at byte 1854 has size 4294967280, the file has 18456 bytes from there (after frame 170)",
    "blf_container_header_version.blf": f": {_CONTAINER}: unknown object header version 9 (known: 1, 2)",
    "blf_container_uncompressed_size.blf": f": {_CONTAINER}: container holds more than the 100 bytes its header says",
}
#: (frames a lenient read keeps, how its one problem note ends): an inner object's container is
#: skipped from that object on (frame 171 began before it), a damaged container whole (and the frame
#: that continues out of it), a bad header size not at all (reading starts at the first object)
_REST = list(range(256, 2000))
LENIENT = {
    "blf_obj_size_zero.blf": (list(range(171)) + _REST, "rest of the container skipped"),
    "blf_obj_size_short.blf": (list(range(171)) + _REST, "rest of the container skipped"),
    "blf_obj_size_huge.blf": (list(range(171)) + _REST, "rest of the container skipped"),
    "blf_unknown_header_version.blf": (list(range(171)) + _REST, "rest of the container skipped"),
    "blf_unknown_version_size_zero.blf": (list(range(171)) + _REST, "rest of the container skipped"),
    "blf_header_size_zero.blf": (list(range(2000)), "reading from the first object"),
    "blf_header_size_huge.blf": (list(range(2000)), "reading from the first object"),
    "blf_container_size_huge.blf": (list(range(170)) + _REST, "resynchronising"),
    "blf_container_header_version.blf": (list(range(170)) + _REST, "container skipped"),
    "blf_container_uncompressed_size.blf": (list(range(170)) + _REST, "container skipped"),
}


@pytest.mark.timeout(10)
@pytest.mark.parametrize("name", sorted(BAD_OBJECTS))
def test_bad_object_is_one_error(data_dir, name):
    assert_strict_error(data_dir / "bad" / name, BAD_OBJECTS[name])


@pytest.mark.timeout(10)
@pytest.mark.parametrize("name", sorted(BAD_OBJECTS))
def test_lenient_skips_a_bad_object_to_the_next_container(data_dir, name):
    path = data_dir / "bad" / name
    st = ReadStats()
    ids = [int.from_bytes(m.data[:4], "little") for m in read_log(path, lenient=True, stats=st)]
    kept, note = LENIENT[name]
    assert ids == kept
    assert (st.frames, st.skipped, st.truncated, st.reordered) == (len(kept), 1, False, 0)
    assert st.problems == [f"{path}{BAD_OBJECTS[name]}; {note}"]


def test_bad_files_are_what_their_generator_makes(data_dir):
    spec = importlib.util.spec_from_file_location("make_bad_blf", data_dir / "bad" / "make_bad_blf.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert sorted(gen.CASES) == sorted(BAD_OBJECTS)
    for name, data in gen.CASES.items():
        assert (data_dir / "bad" / name).read_bytes() == data, name


@pytest.mark.timeout(10)
def test_python_can_logs_nothing_on_unknown_objects(data_dir, caplog):
    """python-can's parser logs a warning per object of an unknown header version; ours raises or counts."""
    caplog.set_level(logging.DEBUG, logger="can")
    read_lenient(data_dir / "bad" / "blf_unknown_version_size_zero.blf")
    assert caplog.records == []


@pytest.mark.parametrize("name", ["replay_mixed.blf", "replay_multi.blf", "recorded_by_bench.blf"])
def test_frames_are_python_cans(data_dir, name):
    """Every field, timestamps exactly, as python-can's BLFReader reads a good file (FD, error, remote frames)."""
    fields = (
        "timestamp arbitration_id is_extended_id is_remote_frame is_rx dlc data channel is_fd bitrate_switch"
        " error_state_indicator is_error_frame"
    ).split()
    ours = [tuple(getattr(m, f) for f in fields) for m in read_log(data_dir / name)]
    theirs = [tuple(getattr(m, f) for f in fields) for m in can.BLFReader(data_dir / name)]
    assert ours == theirs

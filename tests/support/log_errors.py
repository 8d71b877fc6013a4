"""Reading a bad log both ways, for the per-format reader tests (tests/unit/recording)."""

from __future__ import annotations

import pathlib

import pytest

from bench.core.errors import RecordingError
from bench.recording.reader import ReadStats, read_log


def assert_strict_error(path: pathlib.Path, tail: str) -> None:
    """Reading ``path`` raises one line: the path, then ``tail`` (e.g. ``:10: not an ASC record: ...``)."""
    with pytest.raises(RecordingError) as ei:
        for _ in read_log(path):
            pass
    assert str(ei.value) == f"{path}{tail}"
    assert "\n" not in str(ei.value)


def read_lenient(path: pathlib.Path) -> tuple[int, ReadStats]:
    """(frames read, stats) of a lenient read; every problem it notes names the file."""
    st = ReadStats()
    n = sum(1 for _ in read_log(path, lenient=True, stats=st))
    assert all(s.startswith(str(path)) for s in st.problems)
    return n, st

"""ASC: a line that is no ASC record is a bad record; comments and non-CAN events are not."""

from __future__ import annotations

from log_errors import assert_strict_error, read_lenient


def test_garbage_line_is_named_by_its_line(data_dir):
    assert_strict_error(data_dir / "bad_garbage.asc", ":10: not an ASC record: 'this line is garbage'")


def test_lenient_skips_and_counts_garbage_lines(data_dir):
    n, st = read_lenient(data_dir / "bad_garbage.asc")
    assert (n, st.skipped, st.truncated) == (300, 2, False)
    assert st.problems

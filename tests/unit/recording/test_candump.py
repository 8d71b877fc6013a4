"""candump -L logs: a line that does not parse names its line and the reason."""

from __future__ import annotations

from log_errors import assert_strict_error, read_lenient


def test_bad_line_is_named_by_its_line(data_dir):
    assert_strict_error(
        data_dir / "bad_candump.log",
        ":5: bad candump line (invalid literal for int() with base 16: '12G'): '(1700000000.100000) can0 12G#0011'",
    )


def test_lenient_skips_and_counts_bad_lines(data_dir):
    n, st = read_lenient(data_dir / "bad_candump.log")
    assert (n, st.skipped, st.truncated) == (300, 1, False)
    assert st.problems

"""bench.core: errors as one printable line; an output checked for writing before the work."""

from __future__ import annotations

import pytest

from bench.core.errors import BenchError, one_line
from bench.core.outputs import check_writable


def test_one_line_joins_lines_and_escapes_control_bytes():
    assert one_line("a\n  b\tc") == "a b c"
    assert one_line("bad \x00\x1b[2J byte") == "bad \\x00\\x1b[2J byte"
    assert one_line("Särö ok") == "Särö ok"


def test_check_writable(tmp_path):
    assert check_writable(tmp_path / "new" / "deeper" / "x.csv") == tmp_path / "new" / "deeper" / "x.csv"
    assert not (tmp_path / "new").exists()  # checked, not made
    assert list(tmp_path.iterdir()) == []  # the probe file is gone
    with pytest.raises(BenchError, match=r"^--out /proc/x.csv: cannot create a file in /proc \("):
        check_writable("/proc/x.csv")
    with pytest.raises(BenchError, match="is a folder, not a file"):
        check_writable(tmp_path)
    (tmp_path / "f").write_text("")
    with pytest.raises(BenchError, match=r"^--thesis .*/f: is a file, not a folder"):
        check_writable(tmp_path / "f", flag="--thesis", folder=True)
    with pytest.raises(BenchError, match=r"f is a file, not a folder"):
        check_writable(tmp_path / "f" / "x.blf")

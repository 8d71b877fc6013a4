"""The output guard: same-file refusal (path, ./, symlink, hard link) and the temp+rename writer."""

from __future__ import annotations

import os

import pytest

from bench.core.errors import OutputError
from bench.core.outputs import (
    InputFile,
    check_output,
    input_files,
    open_output,
    output_path,
    referenced_files,
    write_text_output,
)


@pytest.fixture
def rec(tmp_path):
    p = tmp_path / "drive.blf"
    p.write_bytes(b"LOGG" + bytes(range(256)))
    return p


def _aliases(rec, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "link.json").symlink_to(rec)
    os.link(rec, tmp_path / "hard.json")
    return [str(rec), f"./{rec.name}", "link.json", "hard.json", str(tmp_path / "sub" / ".." / rec.name)]


def test_check_output_refuses_every_alias_of_an_input(rec, tmp_path, monkeypatch):
    for out in _aliases(rec, tmp_path, monkeypatch):
        with pytest.raises(OutputError) as ei:
            check_output("--json", out, input_files("recording", [rec]))
        msg = str(ei.value)
        assert msg.startswith(f"--json {out}: would overwrite the recording ") and "\n" not in msg


def test_check_output_passes_other_files_and_none(rec, tmp_path):
    check_output("--json", tmp_path / "out.json", input_files("recording", [rec]))
    check_output("--json", None, input_files("recording", [rec]))
    (tmp_path / "other.json").write_text("{}")
    check_output("--json", tmp_path / "other.json", input_files("recording", [rec]))


def test_referenced_files_of_yaml(tmp_path):
    (tmp_path / "car.dbc").write_text('VERSION ""\n')
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "motor.yaml").write_text("table: ../car.dbc\n")
    (tmp_path / "p.yaml").write_text("dbc: car.dbc\ncomponents: {motor: sub/motor.yaml}\nname: not-a-file\n")
    files = referenced_files(tmp_path / "p.yaml")
    assert files == {(tmp_path / n).resolve() for n in ("p.yaml", "car.dbc", "sub/motor.yaml")}
    ins = input_files("plant file", [tmp_path / "p.yaml"], references=True)
    with pytest.raises(OutputError, match=r"car\.dbc, named by the plant file .*p\.yaml"):
        check_output("--csv", tmp_path / "car.dbc", ins)
    assert InputFile(tmp_path / "x", "session").describe() == f"the session {tmp_path / 'x'}"


def test_normal_write_replaces_and_keeps_mode(tmp_path):
    out = tmp_path / "out.json"
    write_text_output(out, "one")
    assert out.read_text() == "one"
    out.chmod(0o640)
    with open_output(out, flag="--json") as fh:
        fh.write("two")
    assert out.read_text() == "two"
    assert (out.stat().st_mode & 0o777) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_write_through_symlink_keeps_the_link(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    (tmp_path / "l.json").symlink_to(target)
    write_text_output(tmp_path / "l.json", "new")
    assert (tmp_path / "l.json").is_symlink() and target.read_text() == "new"


def test_temp_file_keeps_the_suffix(tmp_path):
    with output_path(tmp_path / "plot.png") as tmp:
        assert tmp.parent == tmp_path and tmp.name.endswith("plot.png") and tmp.exists()
        tmp.write_bytes(b"png")
    assert (tmp_path / "plot.png").read_bytes() == b"png"


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt(), SystemExit(3)])
def test_failing_writer_leaves_no_partial_output_nor_temp(tmp_path, exc):
    new, old = tmp_path / "new.csv", tmp_path / "old.csv"
    old.write_text("keep")
    for out in (new, old):
        with pytest.raises(type(exc)):
            with open_output(out) as fh:
                fh.write("half")
                fh.flush()
                raise exc
    assert not new.exists() and old.read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.csv"]


def test_oserror_while_writing_is_one_line_naming_flag_and_file(tmp_path):
    with pytest.raises(OutputError, match=r"^--csv .*x\.csv: cannot write: disk full$"):
        with output_path(tmp_path / "x.csv", flag="--csv"):
            raise OSError(28, "disk full")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(OutputError, match=r"^--out .*nodir.*: cannot write: "):
        write_text_output(tmp_path / "nodir" / "x.json", "x", flag="--out")
    with pytest.raises(OutputError, match="is a directory"):
        write_text_output(tmp_path, "x")


def test_device_is_written_directly():
    write_text_output("/dev/null", "x")


def test_read_only_file_is_not_replaced(tmp_path, monkeypatch):
    out = tmp_path / "ro.json"
    out.write_text("keep")
    out.chmod(0o444)
    monkeypatch.setattr(os, "access", lambda p, mode: False)  # as for a user who is not root
    with pytest.raises(OutputError, match="Permission denied"):
        write_text_output(out, "new")
    assert out.read_text() == "keep"

"""The regression corpus (issue 15): every file in tests/data/bad/ is listed in its MANIFEST.tsv
with the bench command that reads it and a fragment of the one ``error:`` line (exit 2) it must
give (or, for a row marked ``exit 0``, a line of its report); each row is run here, and a file added without a row fails the listing test."""

from __future__ import annotations

import pathlib

import pytest

from bench.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[2]
BAD = ROOT / "tests" / "data" / "bad"
#: files in tests/data/bad/ that are no case: the manifest, the scripts that make the BLF and
#: drive cases, and the DBC and profile the speed_sna_code.blf case reads
NOT_CASES = {"MANIFEST.tsv", "make_bad_blf.py", "make_bad_drives.py", "speed_sna.dbc", "profile_speed_sna.yaml"}


def _rows() -> list[tuple[str, str, str, int]]:
    rows = []
    for line in (BAD / "MANIFEST.tsv").read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            name, command, fragment, *rest = line.split("\t")
            assert rest in ([], ["exit 0"]), line
            rows.append((name, command, fragment, 0 if rest else 2))
    return rows


ROWS = _rows()


def test_every_file_has_a_row():
    listed = [name for name, *_ in ROWS]
    assert len(listed) == len(set(listed)), "a file is listed twice"
    files = {p.name for p in BAD.iterdir() if p.is_file() and p.name not in NOT_CASES and p.suffix != ".pyc"}
    assert files - set(listed) == set(), "files in tests/data/bad/ without a MANIFEST.tsv row"
    assert set(listed) - files == set(), "MANIFEST.tsv rows without a file"


@pytest.mark.parametrize("name,command,fragment,exit_code", ROWS, ids=[r[0] for r in ROWS])
def test_case_gives_one_error_line(name, command, fragment, exit_code, capsys):
    argv = [a.format(f=BAD / name, bad=BAD, S=ROOT / "recordings" / "S.blf") for a in command.split(" ")]
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    out, err_text = capsys.readouterr()
    err = err_text.splitlines()
    if exit_code == 0:  # a documented report: the line is in the output, no error
        assert rc == 0, (rc, err)
        assert fragment in out.splitlines(), out
        assert not any(line.startswith("error:") for line in err), err
        return
    assert rc == 2, (rc, err)
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert err[0].isprintable(), err[0]
    assert fragment in err[0], err[0]

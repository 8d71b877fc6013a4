"""The regression corpus (issue 15): every file in tests/data/bad/ is listed in its MANIFEST.tsv
with the bench command that reads it and a fragment of the one ``error:`` line (exit 2) it must
give; each row is run here, and a file added without a row fails the listing test."""

from __future__ import annotations

import pathlib

import pytest

from bench.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[2]
BAD = ROOT / "tests" / "data" / "bad"
#: files in tests/data/bad/ that are no case: the manifest and the script that makes the BLF cases
NOT_CASES = {"MANIFEST.tsv", "make_bad_blf.py"}


def _rows() -> list[tuple[str, str, str]]:
    rows = []
    for line in (BAD / "MANIFEST.tsv").read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            name, command, fragment = line.split("\t")
            rows.append((name, command, fragment))
    return rows


ROWS = _rows()


def test_every_file_has_a_row():
    listed = [name for name, _, _ in ROWS]
    assert len(listed) == len(set(listed)), "a file is listed twice"
    files = {p.name for p in BAD.iterdir() if p.is_file() and p.name not in NOT_CASES and p.suffix != ".pyc"}
    assert files - set(listed) == set(), "files in tests/data/bad/ without a MANIFEST.tsv row"
    assert set(listed) - files == set(), "MANIFEST.tsv rows without a file"


@pytest.mark.parametrize("name,command,fragment", ROWS, ids=[r[0] for r in ROWS])
def test_case_gives_one_error_line(name, command, fragment, capsys):
    argv = [a.format(f=BAD / name, bad=BAD, S=ROOT / "recordings" / "S.blf") for a in command.split(" ")]
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    err = capsys.readouterr().err.splitlines()
    assert rc == 2, (rc, err)
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert err[0].isprintable(), err[0]
    assert fragment in err[0], err[0]

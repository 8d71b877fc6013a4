"""bench forces and bench replay on each bad BLF (tests/data/bad/blf_*.blf): one error line, exit 2, no hang."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from fext_synth import ROOT

BAD = sorted((ROOT / "tests" / "data" / "bad").glob("blf_*.blf"))
COMMANDS = {
    "forces": ["forces", "{}", "--vehicle", "c30_diesel"],
    "replay": ["replay", "{}", "--bus", "virtual:x", "--speed", "max"],
}


def _bench(args: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # python-can's own parser looped forever on some of these files: the timeout is the test
    return subprocess.run(
        [sys.executable, "-m", "bench", *args], capture_output=True, text=True, timeout=60, env=env, cwd=ROOT
    )


def test_there_are_bad_blfs():
    assert len(BAD) >= 3


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("path", BAD, ids=[p.name for p in BAD])
def test_one_error_line_and_exit_2(path, command):
    r = _bench([a.format(path) for a in COMMANDS[command]])
    lines = r.stderr.splitlines()
    assert r.returncode == 2, r.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: "), r.stderr[-2000:]
    assert r.stdout == ""

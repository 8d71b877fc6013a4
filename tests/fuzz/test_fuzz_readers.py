"""Fuzz every log reader (issue 15): mutations of real logs — byte flips, truncations, inserted
garbage lines and bytes, tokens replaced by huge, negative or non-numbers, BLF object-header
fields set to edge values — each read strictly and leniently in a worker bounded to 10 s and
1 GB (tests/fuzz/fuzz_harness.py), must end as frames or one bench error of one line."""

from __future__ import annotations

import gzip
import pathlib

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from bench.core.errors import BenchError
from bench.recording.reader import ReadStats, read_log
from fuzz_harness import Worker, check, mutated

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"


def _read_both_ways(path: pathlib.Path) -> str:
    """Read ``path`` leniently and strictly; raise the first bench error either gave."""
    counts, errors = [], []
    for lenient in (True, False):
        try:
            counts.append(sum(1 for _ in read_log(path, lenient=lenient, stats=ReadStats())))
        except BenchError as exc:
            errors.append(exc)
    for exc in errors:
        if "\n" in str(exc) or not str(exc).isprintable():
            raise exc
    if errors:
        raise errors[0]
    return f"{counts} frames"


@pytest.fixture(scope="module")
def worker():
    w = Worker({"read": _read_both_ways})
    yield w
    w.stop()


def _frames() -> list[can.Message]:
    return list(can.LogReader(str(DATA / "replay_mixed.log")))[:60]


def _written(tmp: pathlib.Path, suffix: str, writer, msgs: list[can.Message], **kw) -> bytes:
    p = tmp / f"seed{suffix}"
    w = writer(str(p), **kw)
    for m in msgs:
        w.on_message_received(m)
    w.stop()
    return p.read_bytes()


def _head(p: pathlib.Path, n: int = 6000) -> bytes:
    """The whole lines in the first ``n`` bytes of a text log."""
    b = p.read_bytes()[:n]
    return b[: b.rindex(b"\n") + 1]


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, list[bytes]]:
    """Valid logs of every format: the test data's, and ones python-can's writers make from it."""
    tmp = tmp_path_factory.mktemp("seeds")
    msgs = _frames()
    classic = [m for m in msgs if not m.is_fd]
    out = {
        ".blf": [
            (DATA / "replay_mixed.blf").read_bytes(),
            (DATA / "recorded_by_bench.blf").read_bytes(),
            # uncompressed containers, so a mutation lands on object headers and frames
            _written(tmp, ".blf", can.BLFWriter, msgs, compression_level=0),
        ],
        ".asc": [_head(DATA / "replay_mixed.asc")],
        ".log": [_head(DATA / "replay_mixed.log")],
        ".log.gz": [gzip.compress(_head(DATA / "replay_mixed.log"), mtime=0)],
        ".csv": [_written(tmp, ".csv", can.CSVWriter, classic)],  # python-can CSV and SQLite keep no FD flag
        ".trc": [_written(tmp, ".trc", can.TRCWriter, classic)],
        ".db": [_written(tmp, ".db", can.SqliteWriter, classic)],
    }
    try:
        out[".mf4"] = [_written(tmp, ".mf4", can.io.MF4Writer, msgs)]
    except ImportError:  # pragma: no cover - asammdf is in the test extra
        pass
    for sfx, blobs in out.items():
        for b in blobs:
            p = tmp / f"check{sfx}"
            p.write_bytes(b)
            assert sum(1 for _ in read_log(p)) > 0, sfx  # each seed is a good log
    return out


KIND = {
    ".log.gz": "binary",
    ".blf": "blf",
    ".asc": "text",
    ".log": "text",
    ".csv": "text",
    ".trc": "text",
    ".db": "binary",
    ".mf4": "binary",
}


def _fuzz(suffix: str):
    @given(data=st.data())
    def test(data, worker, seeds, tmp_path_factory):
        if suffix not in seeds:
            pytest.skip(f"no {suffix} writer")
        blob = data.draw(mutated(seeds[suffix], KIND[suffix]), label="input")
        check(worker, "read", blob, tmp_path_factory.getbasetemp() / f"fuzz{suffix}")

    test.__name__ = f"test_fuzz_{suffix[1:].replace('.', '_')}"
    return test


test_fuzz_blf = _fuzz(".blf")
test_fuzz_asc = _fuzz(".asc")
test_fuzz_candump = _fuzz(".log")
test_fuzz_gzip = _fuzz(".log.gz")
test_fuzz_csv = _fuzz(".csv")
test_fuzz_trc = _fuzz(".trc")
test_fuzz_sqlite = _fuzz(".db")
test_fuzz_mf4 = _fuzz(".mf4")


def test_harness_catches_a_traceback_a_hang_and_memory(tmp_path):
    """The harness itself: a crash, a hang and a big allocation are failures, a bench error is not."""
    import time

    def boom(p):
        raise IndexError("x")

    def hang(p):
        time.sleep(60)

    def hog(p):
        return str(len(bytearray(2 << 30)))

    def fine(p):
        raise BenchError(f"{p}: one line")

    w = Worker({"boom": boom, "hang": hang, "hog": hog, "fine": fine})
    try:
        for name, kind in (("boom", "crash"), ("hog", "memory"), ("hang", "hang")):
            with pytest.raises(AssertionError, match=f"{name} on .*: {kind}: "):
                check(w, name, b"x", tmp_path / "in.log")
        assert check(w, "fine", b"x", tmp_path / "in.log").kind == "bench"
    finally:
        w.stop()

"""The fuzz harness: run a reader on one input in a worker process, bounded in time and memory,
and say how it ended; and the hypothesis strategies that mutate real files into bad ones.

Each input is written to a file and handed to a forked worker (:class:`Worker`) that runs one
target (read a recording strictly and leniently, load a YAML file) and reports one of:

* ``ok`` — it read frames (or loaded the file);
* ``bench`` — it raised a :class:`bench.core.errors.BenchError` (its class and message);
* ``crash`` — any other exception (its traceback), ``memory`` — a MemoryError;
* ``hang`` — no answer within :data:`WALL_S` (the worker is killed and a new one forked).

The worker forks a fresh child for each input (the imports are done once, in the worker), so
the bounds hold per input. The memory bound is sound for every allocation (Python's, numpy's,
zlib's, SQLite's, asammdf's): the child's address space is limited with ``RLIMIT_AS`` to what
it had after the fork plus :data:`MEMORY_BYTES`, so an input that makes a reader allocate more
fails with MemoryError instead of growing the machine's memory (tracemalloc would see only
Python's heap, and a long-lived worker would carry one input's leftovers into the next).
"""

from __future__ import annotations

import dataclasses
import hashlib
import multiprocessing
import os
import pathlib
import pickle
import resource
import select
import signal
import struct
import time
import traceback
from collections.abc import Callable
from typing import Any

from hypothesis import strategies as st

#: a reader must finish one input within this [s] (issue 15: no hang over 10 s)
WALL_S = 10.0
#: and allocate at most this much on top of what the worker had when it started [bytes]
MEMORY_BYTES = 1 << 30
#: where an input that failed is kept (named by its hash) to be added to tests/data/bad/
FOUND = pathlib.Path(os.environ.get("BENCH_FUZZ_FOUND", "/tmp/bench-fuzz-found"))


@dataclasses.dataclass
class Outcome:
    kind: str  #: ok, bench, crash, memory, hang
    detail: str  #: what it read, the error's message, or the traceback


def _vm_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmSize in /proc/self/status")


def _run_one(targets: dict[str, Callable[[pathlib.Path], str]], name: str, path: str) -> Outcome:
    """Run one target in this (fresh) process, its address space bounded."""
    resource.setrlimit(resource.RLIMIT_AS, (_vm_bytes() + MEMORY_BYTES, resource.getrlimit(resource.RLIMIT_AS)[1]))
    from bench.core.errors import BenchError

    try:
        return Outcome("ok", targets[name](pathlib.Path(path)))
    except BenchError as exc:
        return Outcome("bench", f"{type(exc).__name__}: {exc}")
    except MemoryError:
        return Outcome("memory", traceback.format_exc(limit=-8))
    except BaseException:  # noqa: B036 - anything else is what the fuzzer looks for
        return Outcome("crash", traceback.format_exc(limit=-8))


def _serve(conn: Any, targets: dict[str, Callable[[pathlib.Path], str]]) -> None:
    """The worker: for each job fork a child (imports already done, so it is cheap) that runs it
    with its own memory bound, and kill it when it takes longer than :data:`WALL_S`; so neither
    the time nor the memory bound carries over from one input to the next."""
    while True:
        try:
            name, path = conn.recv()
        except EOFError:
            return
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child
            os.close(r)
            try:
                blob = pickle.dumps(_run_one(targets, name, path))
            except BaseException:  # noqa: B036
                blob = pickle.dumps(Outcome("crash", traceback.format_exc(limit=-8)))
            with os.fdopen(w, "wb") as f:
                f.write(blob)
            os._exit(0)
        os.close(w)
        conn.send(_collect(pid, r))


def _collect(pid: int, r: int) -> Outcome:
    """The child's outcome from pipe ``r``: what it wrote, or a hang (killed after WALL_S), or its death."""
    deadline = time.monotonic() + WALL_S
    chunks = []
    with os.fdopen(r, "rb") as f:
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([f], [], [], left)[0]:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                return Outcome("hang", f"no answer within {WALL_S:g} s")
            chunk = os.read(f.fileno(), 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
    _, status = os.waitpid(pid, 0)
    if not chunks:
        return Outcome("crash", f"the child died (wait status {status})")
    return pickle.loads(b"".join(chunks))


class Worker:
    """A forked process that runs targets on files, one at a time (see the module docstring)."""

    def __init__(self, targets: dict[str, Callable[[pathlib.Path], str]]) -> None:
        self.targets = targets
        self.ctx = multiprocessing.get_context("fork")
        self.proc: Any = None
        self.conn: Any = None

    def _start(self) -> None:
        parent, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=_serve, args=(child, self.targets), daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent

    def run(self, name: str, path: pathlib.Path) -> Outcome:
        if self.proc is None or not self.proc.is_alive():
            self._start()
        self.conn.send((name, str(path)))
        if self.conn.poll(WALL_S + 10):  # the worker itself kills a child at WALL_S
            try:
                return self.conn.recv()
            except EOFError:
                pass  # the worker died (a signal, an abort in C)
            code = self.proc.exitcode
            self.stop()
            return Outcome("crash", f"the worker died (exit code {code})")
        self.stop()
        return Outcome("hang", f"no answer within {WALL_S:g} s")

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.join(5)
            self.conn.close()
            self.proc = None


def check(worker: Worker, target: str, data: bytes, path: pathlib.Path) -> Outcome:
    """Write ``data`` to ``path``, run ``target`` on it, and assert it ended as frames or one
    bench error of one printable line; a failing input is kept in :data:`FOUND`."""
    path.write_bytes(data)
    out = worker.run(target, path)
    ok = out.kind == "ok" or (out.kind == "bench" and "\n" not in out.detail and out.detail.isprintable())
    if not ok:
        FOUND.mkdir(parents=True, exist_ok=True)
        keep = FOUND / f"{target.replace(' ', '_')}-{hashlib.sha1(data).hexdigest()[:12]}{''.join(path.suffixes)}"
        keep.write_bytes(data)
        raise AssertionError(f"{target} on {keep} ({len(data)} bytes): {out.kind}: {out.detail}")
    return out


# ---- mutations ---------------------------------------------------------------------------------

#: values a field or token may be replaced with: edges, huge, negative, not a number
WEIRD_TOKENS = [
    "",
    "0",
    "-1",
    "-3",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "1e999",
    "-1e999",
    "99999999999999999999999",
    "9" * 5000,
    "0x" + "F" * 40,
    "FFFFFFFF",
    "1FFFFFFFF",
    "#",
    "##",
    "R",
    "(",
    ")",
    "\x00",
    "\x1b[2J",
    "é",
    ",",
    ";",
]
#: YAML values and lines besides those: other types, tags, anchors and aliases
YAML_TOKENS = [
    "[]",
    "{}",
    "~",
    ".nan",
    "-.inf",
    "!!binary AAAA",
    "!!python/object:os.system",
    "*undefined",
    "&a [*a]",
    "? [a]",
    "2026-12-16",
    "'",
    '"\\x00"',
    "- -",
    ": :",
    "|",
]
#: a document that is tiny as text and huge as a tree (aliases of aliases): a YAML bomb
YAML_BOMB = "".join(
    ["lol0: &l0 [x, x, x, x, x, x, x, x, x, x]\n"]
    + [f"lol{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]\n" for i in range(1, 9)]
)
GARBAGE_LINES = [
    "this line is garbage",
    "\x00\x01\x02\xff",
    "(1.0) can0 130##",
    "(1.0) can0 1FFFFFFFF#00",
    "   1.000000 1  123             Rx   d 9 01 02 03 04 05 06 07 08 09",
    "1.0,0x123,0,0,0,-3,AAE=",
    "      1       100.000 DT  1     0123 Rx -  8    00 01",
    "99999999999.0 1 7FF Rx d 8 00 00 00 00 00 00 00 00",
    "(31536000.0) can0 123#00",
    "key: [unclosed",
    "  - nested: {a: 1, a: 2}",
]
#: values for the uint16/uint32 fields of a BLF object header
BLF_VALUES = [0, 1, 2, 3, 7, 15, 16, 31, 32, 40, 47, 48, 64, 255, 0xFFFF, 0x7FFFFFFF, 0xFFFFFFFF]
#: (offset from b"LOBJ", struct) of the object header's fields: header size, version, size, type
BLF_FIELDS = [(4, "<H"), (6, "<H"), (8, "<L"), (12, "<L")]


def _flip(draw, data: bytearray) -> bytearray:
    if data:
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    return data


def _truncate(draw, data: bytearray) -> bytearray:
    return data[: draw(st.integers(0, len(data)))]


def _insert_bytes(draw, data: bytearray) -> bytearray:
    at = draw(st.integers(0, len(data)))
    return data[:at] + draw(st.binary(min_size=1, max_size=48)) + data[at:]


def _lines(data: bytearray) -> list[bytes]:
    return bytes(data).split(b"\n")


def _insert_line(draw, data: bytearray, extra: list[str]) -> bytearray:
    lines = _lines(data)
    at = draw(st.integers(0, len(lines)))
    line = draw(st.sampled_from(GARBAGE_LINES + extra) | st.text(max_size=60))
    lines.insert(at, line.encode("utf-8", "surrogatepass"))
    return bytearray(b"\n".join(lines))


def _drop_or_repeat_line(draw, data: bytearray) -> bytearray:
    lines = _lines(data)
    i = draw(st.integers(0, len(lines) - 1))
    if draw(st.booleans()):
        del lines[i]
    else:
        lines.insert(i, lines[i])
    return bytearray(b"\n".join(lines))


def _replace_token(draw, data: bytearray, tokens: list[str]) -> bytearray:
    """Replace one whitespace-separated token (or a part between ``#``, ``,``, ``:``) of one line."""
    lines = _lines(data)
    i = draw(st.integers(0, len(lines) - 1))
    parts = lines[i].split(b" ")
    j = draw(st.integers(0, len(parts) - 1))
    for sep in (b"#", b",", b":"):
        if sep in parts[j] and draw(st.booleans()):
            sub = parts[j].split(sep)
            sub[draw(st.integers(0, len(sub) - 1))] = draw(st.sampled_from(tokens)).encode()
            parts[j] = sep.join(sub)
            break
    else:
        parts[j] = draw(st.sampled_from(tokens)).encode()
    lines[i] = b" ".join(parts)
    return bytearray(b"\n".join(lines))


def _blf_field(draw, data: bytearray) -> bytearray:
    """Set one header field of one object (``LOBJ``) to an edge value."""
    starts = [i for i in range(len(data) - 16) if data[i : i + 4] == b"LOBJ"]
    if not starts:
        return _flip(draw, data)
    at = draw(st.sampled_from(starts))
    off, fmt = draw(st.sampled_from(BLF_FIELDS))
    value = draw(st.sampled_from(BLF_VALUES)) & (0xFFFF if fmt == "<H" else 0xFFFFFFFF)
    struct.pack_into(fmt, data, at + off, value)
    return data


def _yaml_bomb(draw, data: bytearray) -> bytearray:
    lines = _lines(data)
    at = draw(st.integers(0, len(lines)))
    lines.insert(at, YAML_BOMB.rstrip("\n").encode())
    return bytearray(b"\n".join(lines))


@st.composite
def mutated(draw, seeds: list[bytes], kind: str) -> bytes:
    """One of ``seeds`` with one to four mutations; ``kind`` is ``binary``, ``blf``, ``text`` or ``yaml``."""
    data = bytearray(draw(st.sampled_from(seeds)))
    ops: list[Callable[[Any, bytearray], bytearray]] = [_flip, _truncate, _insert_bytes]
    if kind == "blf":
        ops += [_blf_field] * 3
    if kind in ("text", "yaml"):
        tokens = WEIRD_TOKENS + (YAML_TOKENS if kind == "yaml" else [])
        extra = YAML_TOKENS if kind == "yaml" else []
        ops += [
            lambda d, x: _insert_line(d, x, extra),
            _drop_or_repeat_line,
            lambda d, x: _replace_token(d, x, tokens),
            lambda d, x: _replace_token(d, x, tokens),
        ]
    if kind == "yaml":
        ops.append(_yaml_bomb)
    for _ in range(draw(st.integers(1, 4))):
        data = draw(st.sampled_from(ops))(draw, data)
    return bytes(data)

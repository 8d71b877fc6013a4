"""Tasks and what runs them on a worker: :class:`Task`, :class:`FileBundle`, :func:`run_task`.

A combination that raises becomes a row with ``status == "error"`` and the one-line error
(:func:`error_line`); ``timeout_s`` ends one that runs too long (local workers). With
``ship_files`` each file's bytes go to the workers once (:class:`FileBundle`) and are written
into a cache directory there, keeping their relative layout so that a plant still finds its
tables and a profile its DBC.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import pathlib
import signal
import socket
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from bench.core.errors import BenchError
from bench.orchestrate.sweep.grid import INPUT_COLUMNS, OPT_PREFIX, SET_PREFIX, Combination, FileRef, _common_root
from bench.orchestrate.sweep.simulation import simulate_summary

#: Signature of a simulation run by a worker: (recording, vehicle profile, plant, overrides,
#: options) → flat dict of figures. The production one is :func:`simulate_summary`.
SimulateFn = Callable[[pathlib.Path, pathlib.Path, pathlib.Path, dict, dict], dict]
#: Columns about the run itself, last in the table.
RUN_COLUMNS = ("worker", "elapsed_s", "cpu_s")


@dataclasses.dataclass(frozen=True)
class Task:
    """What a worker receives: the key, the three file paths (absolute) and the overrides."""

    key: str
    recording: str
    vehicle: str
    plant: str
    overrides: tuple[tuple[str, Any], ...]
    options: tuple[tuple[str, Any], ...] = ()
    #: (recording digest, vehicle digest): what the F_ext estimate depends on besides options
    trace_key: tuple[str, str] | None = None
    #: give up on the combination after this long [s] (local workers only; see :func:`run_task`)
    timeout_s: float | None = None

    @classmethod
    def of(cls, c: Combination, timeout_s: float | None = None) -> Task:
        return cls(
            c.key,
            str(c.recording.path),
            str(c.vehicle.path),
            str(c.plant.path),
            c.overrides,
            c.options,
            (c.recording.digest, c.vehicle.digest),
            timeout_s,
        )


@dataclasses.dataclass(frozen=True)
class FileBundle:
    """A file and the files it references, as bytes, for workers without the filesystem.

    :param digest: the :class:`FileRef` digest (names the cache directory on the worker).
    :param main: the file's path relative to the bundle's root.
    :param files: relative path → bytes.
    :param origin: the bundle's root directory where it was made (errors name it, not the copy).
    """

    digest: str
    main: str
    files: dict[str, bytes]
    origin: str = ""

    @classmethod
    def of(cls, ref: FileRef) -> FileBundle:
        root = _common_root(ref.files)
        files = {f.relative_to(root).as_posix(): f.read_bytes() for f in ref.files}
        return cls(ref.digest, ref.path.relative_to(root).as_posix(), files, str(root))

    def materialize(self, cache_dir: pathlib.Path | None = None) -> pathlib.Path:
        """Write the files under ``cache_dir/<digest>/`` (once; atomically); the main file's path."""
        base = pathlib.Path(
            cache_dir
            or os.environ.get("XEV_BENCH_SWEEP_CACHE")
            or pathlib.Path(tempfile.gettempdir()) / "xev-bench-sweep"
        )
        dest = base / self.digest
        if not dest.is_dir():
            base.mkdir(parents=True, exist_ok=True)
            tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{self.digest[:12]}-", dir=base))
            for rel, data in self.files.items():
                target = tmp / rel
                if ".." in pathlib.PurePosixPath(rel).parts or pathlib.PurePosixPath(rel).is_absolute():
                    raise BenchError(f"shipped file name {rel!r} leaves its bundle")
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
            try:
                os.rename(tmp, dest)
            except OSError:
                # another task on this worker got there first; its copy is identical
                _rmtree(tmp)
        return dest / self.main


def _rmtree(path: pathlib.Path) -> None:
    import shutil

    shutil.rmtree(path, ignore_errors=True)


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_task(task: Task, simulate: SimulateFn | None = None, *inputs: Any) -> dict:
    """Run one combination in a worker; never raises for the combination's own failure.

    :param inputs: optional (recording, vehicle, plant) to use instead of the task's paths:
        a :class:`FileBundle` (``ship_files``: written here, its path used), a loaded
        object (:class:`Prepared`: passed to ``simulate`` as it is), or None (the path).
    :returns: ``status`` ("ok"/"error"), ``error`` (one line, or None), ``worker``,
        ``elapsed_s`` (wall) and ``cpu_s`` (this process's CPU time) [s] and, when ok, every
        figure of the simulation's summary.

    ``task.timeout_s`` is enforced with SIGALRM, so only where tasks run on a process's
    main thread (local workers; not Dask's worker threads): the simulation is interrupted
    and the combination gets an error row, the worker goes on.
    """
    t0 = time.perf_counter()
    c0 = time.process_time()
    fn = simulate or simulate_summary
    copies: dict[str, str] = {}  # worker copy's directory → where the user has the files
    try:
        paths = [pathlib.Path(task.recording), pathlib.Path(task.vehicle), pathlib.Path(task.plant)]
        for i, b in enumerate(inputs[:3]):
            if isinstance(b, FileBundle):
                paths[i] = b.materialize()
                copies[str(paths[i].parents[len(pathlib.PurePosixPath(b.main).parts) - 1])] = b.origin
            elif b is not None:
                paths[i] = b
        with _time_limit(task.timeout_s):
            if fn is simulate_summary:
                figures = fn(
                    paths[0], paths[1], paths[2], dict(task.overrides), dict(task.options), trace_key=task.trace_key
                )
            else:
                figures = fn(paths[0], paths[1], paths[2], dict(task.overrides), dict(task.options))
        if not isinstance(figures, dict):
            raise TypeError(f"simulation returned {type(figures).__name__}, not a dict of figures")
        row: dict[str, Any] = {"status": "ok", "error": None}
        row.update(flatten_figures(figures))
    except Exception as exc:  # noqa: BLE001 -- every failure becomes the combination's row
        msg = error_line(exc)
        for copy, origin in copies.items():
            if origin:
                msg = msg.replace(copy, origin)
        row = {"status": "error", "error": msg}
    row["worker"] = _worker_name()
    row["elapsed_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.process_time() - c0
    return row


class CombinationTimeout(Exception):
    """A combination ran longer than its ``timeout_s``."""


@contextlib.contextmanager
def _time_limit(seconds: float | None) -> Iterator[None]:
    if not seconds or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def on_alarm(signum, frame):
        raise CombinationTimeout(f"gave up after {seconds:g} s (--timeout)")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def error_line(exc: BaseException) -> str:
    """``Type: message`` on one line; BenchError messages already name the file and place."""
    msg = " ".join(str(exc).split()) or repr(exc)
    if isinstance(exc, (BenchError, CombinationTimeout)):
        return f"{type(exc).__name__}: {msg}"
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {pathlib.Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(exc).__name__}: {msg}{where}"


def flatten_figures(figures: dict, prefix: str = "") -> dict[str, Any]:
    """Flatten nested dicts with dotted names; numpy scalars → Python; lists → JSON text."""
    out: dict[str, Any] = {}
    for k, v in figures.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_figures(v, name + "."))
            continue
        if hasattr(v, "item") and callable(v.item) and getattr(v, "ndim", 0) == 0:
            v = v.item()
        elif isinstance(v, (list, tuple)) or hasattr(v, "tolist"):
            v = json.dumps(v.tolist() if hasattr(v, "tolist") else list(v), default=str)
        elif v is not None and not isinstance(v, (bool, int, float, str)):
            v = str(v)
        if name in INPUT_COLUMNS or name in RUN_COLUMNS or name.startswith((SET_PREFIX, OPT_PREFIX)):
            name = "sim." + name  # a figure never overwrites an input column
        out[name] = v
    return out


def failed_row(error: str) -> dict:
    """The row of a combination that never got a result from its worker (no worker, no timings)."""
    return {"status": "error", "error": error, "worker": None, "elapsed_s": None, "cpu_s": None}


def plan_units(tasks: Sequence[Task], slots: int) -> list[list[Task]]:
    """Group the tasks of one drive (same F_ext estimate) into units run by one worker, so
    the drive is estimated once per unit; units hold at most ⌈N / (2·slots)⌉ tasks, so
    that there are enough of them to keep ``slots`` workers busy."""
    size = max(1, math.ceil(len(tasks) / (2 * max(1, slots))))
    groups: dict[Any, list[Task]] = {}
    for t in tasks:
        groups.setdefault(t.trace_key or t.key, []).append(t)
    return [g[i : i + size] for g in groups.values() for i in range(0, len(g), size)]


def run_unit(tasks: Sequence[Task], simulate: SimulateFn | None, inputs: Sequence[tuple]) -> list[dict]:
    """:func:`run_task` for each task of a unit, in order (the worker's caches shared)."""
    return [run_task(t, simulate, *inp) for t, inp in zip(tasks, inputs, strict=True)]

"""Fleet sweeps: every recording × every plant × every override value, in one table.

A sweep is the cartesian product of recordings, plant files and ``--set KEY=V1,V2,...``
override lists. Each combination runs the offline simulation (``bench simulate``) in a
local worker process (:class:`concurrent.futures.ProcessPoolExecutor`) or on a Dask
cluster (``dask.distributed``, the optional extra ``dask``), and becomes one row of a
results table (Parquet or CSV, chosen by the file's suffix) holding its inputs and every
figure the simulation reports.

* **Keys.** A combination's key is a SHA-256 over the *contents* of the recording, the
  vehicle profile, the plant file (each with the files it references: DBC, component
  tables), the override values and simulation options, plus the bench version. A file
  changed since the last run therefore gives a new key and is simulated again; a moved or
  renamed one does not.
* **Resume.** Rows already in the table with ``status == "ok"`` are skipped; error rows
  are run again; rows of combinations no longer asked for are kept.
* **Failures.** A combination that raises becomes a row with ``status == "error"`` and
  the one-line error beside its inputs; the others go on. A worker process that dies
  (segfault, out of memory) is replaced, and the combinations that were running with it
  are retried one at a time so that only the one that kills a worker is reported.
* **Writes** are atomic (temporary file + rename) every ``flush_every`` results, every
  ``flush_s`` seconds and at the end, so an interrupted sweep (Ctrl-C) leaves a readable
  table holding every finished result.
* **Inputs on the workers.** Profiles and plants are loaded (and validated) once in the
  sweep's process (:func:`prepare_inputs`) and sent to the workers as objects; recordings
  go as absolute paths (a shared filesystem). With ``ship_files`` each file's bytes go to
  the workers once (scattered on Dask) and are written into a cache directory there,
  keeping their relative layout so that a plant still finds its tables and a profile its DBC.
* **Worker start.** Local workers come from multiprocessing's forkserver, started early
  with the simulation's modules preloaded, so a worker starts in milliseconds.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import pathlib
import signal
import socket
import sys
import tempfile
import threading
import time
import traceback
import types
from collections import deque
from fnmatch import fnmatch
from typing import Any, Callable, Iterable, Iterator, Sequence

import yaml

from bench import __version__
from bench.core.errors import BenchError, ParameterError, ProfileError, RecordingError

#: Signature of a simulation run by a worker: (recording, vehicle profile, plant, overrides,
#: options) → flat dict of figures. The production one is :func:`simulate_summary`.
SimulateFn = Callable[[pathlib.Path, pathlib.Path, pathlib.Path, dict, dict], dict]

#: Columns every row has, in table order (override columns ``set.KEY`` follow them).
INPUT_COLUMNS = (
    "key", "status", "error",
    "recording", "recording_sha256",
    "vehicle", "vehicle_sha256",
    "plant", "plant_sha256",
)
#: Columns about the run itself, last in the table.
RUN_COLUMNS = ("worker", "elapsed_s", "cpu_s")
SET_PREFIX = "set."
OPT_PREFIX = "opt."
#: Simulation options of ``bench simulate`` a sweep passes on (same for every combination).
SIM_OPTIONS = ("dt_s", "mass_compensate_kg", "aux_current_a", "aux_mode", "soc_initial")
_YAML_SUFFIXES = (".yaml", ".yml")


# --------------------------------------------------------------------------- inputs


@dataclasses.dataclass(frozen=True)
class FileRef:
    """A sweep input file and the files it references, with one digest over all of them.

    :param path: the file, absolute.
    :param digest: SHA-256 (hex) over the relative names and bytes of ``files``.
    :param files: the file first, then every file it references (absolute), sorted.
    """

    path: pathlib.Path
    digest: str
    files: tuple[pathlib.Path, ...]


@dataclasses.dataclass(frozen=True)
class Combination:
    """One cell of the grid: a recording, its vehicle profile, a plant and override values."""

    recording: FileRef
    vehicle: FileRef
    plant: FileRef
    overrides: tuple[tuple[str, Any], ...]
    key: str
    options: tuple[tuple[str, Any], ...] = ()

    def inputs(self) -> dict[str, Any]:
        """The row's input columns (absolute paths, digests, ``set.KEY`` per override, ``opt.KEY`` per option)."""
        row: dict[str, Any] = {
            "key": self.key,
            "recording": str(self.recording.path),
            "recording_sha256": self.recording.digest,
            "vehicle": str(self.vehicle.path),
            "vehicle_sha256": self.vehicle.digest,
            "plant": str(self.plant.path),
            "plant_sha256": self.plant.digest,
        }
        for k, v in self.overrides:
            row[SET_PREFIX + k] = v
        for k, v in self.options:
            row[OPT_PREFIX + k] = v
        return row

    def label(self) -> str:
        """Short human name: ``REC × PLANT [k=v ...]``."""
        sets = " ".join(f"{k}={v}" for k, v in self.overrides)
        return f"{self.recording.path.name} × {self.plant.path.name}" + (f" [{sets}]" if sets else "")


def parse_value(text: str) -> Any:
    """An override value as YAML reads a scalar: ``0.8`` → float, ``3`` → int, ``true`` → bool."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if value is None or isinstance(value, (list, dict)):
        return text
    return value


def parse_set(spec: str) -> tuple[str, list[Any]]:
    """Parse ``KEY=V1,V2,...`` (one ``--set``) into the dotted key and its values.

    :raises ParameterError: no ``=``, an empty key or value, or a value given twice.
    """
    key, sep, values = spec.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise ParameterError(f"--set {spec!r}: expected KEY=V1,V2,... (e.g. motor.torque_scale=0.8,1.0,1.2)")
    parts = [p.strip() for p in values.split(",")]
    if any(not p for p in parts):
        raise ParameterError(f"--set {spec!r}: empty value in the list")
    parsed = [parse_value(p) for p in parts]
    seen: set[str] = set()
    for p, v in zip(parts, parsed):
        canon = _canonical(v)
        if canon in seen:
            raise ParameterError(f"--set {spec!r}: value {p!r} given twice")
        seen.add(canon)
    return key, parsed


def parse_sets(specs: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """Parse every ``--set``; a key given in two ``--set`` raises :class:`ParameterError`."""
    out: list[tuple[str, list[Any]]] = []
    for spec in specs:
        key, values = parse_set(spec)
        if any(k == key for k, _ in out):
            raise ParameterError(f"--set {spec!r}: key {key!r} given twice; list all its values in one --set")
        out.append((key, values))
    return out


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def _referenced_files(path: pathlib.Path, seen: set[pathlib.Path]) -> None:
    """Add ``path`` and, for YAML, every existing file a string in it names (recursively)."""
    path = path.resolve()
    if path in seen:
        return
    seen.add(path)
    if path.suffix.lower() not in _YAML_SUFFIXES:
        return
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return  # the file's own loader reports it with its line; here it is only hashed

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
        elif isinstance(node, str) and 0 < len(node) < 4096 and "\n" not in node:
            cand = pathlib.Path(node)
            cand = cand if cand.is_absolute() else path.parent / cand
            try:
                if cand.is_file():
                    _referenced_files(cand, seen)
            except OSError:
                pass

    walk(doc)


def _digest_files(files: Sequence[pathlib.Path]) -> str:
    # the main file by content alone (renaming it keeps its key); referenced files also by
    # their place relative to it, since that is how the main file finds them
    h = hashlib.sha256()
    base = files[0].parent
    for i, f in enumerate(files):
        name = "" if i == 0 else pathlib.Path(os.path.relpath(f, base)).as_posix()
        h.update(name.encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        h.update(b"\0")
    return h.hexdigest()


def _common_root(files: Sequence[pathlib.Path]) -> pathlib.Path:
    return pathlib.Path(os.path.commonpath([str(f.parent) for f in files]))


def file_ref(path: str | os.PathLike, *, what: str, error: type[BenchError] = BenchError,
             also: Iterable[Any] = ()) -> FileRef:
    """Hash a sweep input and what it references.

    :param what: its role for the error message ("recording", "plant", "vehicle profile").
    :param also: further names (e.g. override values like ``components.battery=b.yaml``)
        taken as references when they name a file relative to this one.
    :raises BenchError: (of class ``error``) when the file is missing or unreadable.
    """
    p = pathlib.Path(path).expanduser()
    if not p.is_file():
        raise error(f"{p}: {what} not found" if not p.exists() else f"{p}: {what} is not a file")
    p = p.resolve()
    seen: set[pathlib.Path] = set()
    _referenced_files(p, seen)
    for name in also:
        if isinstance(name, str) and name and "\n" not in name:
            cand = pathlib.Path(name) if pathlib.Path(name).is_absolute() else p.parent / name
            if cand.is_file():
                _referenced_files(cand, seen)
    files = (p, *sorted(seen - {p}))
    try:
        digest = _digest_files(files)
    except OSError as exc:
        raise error(f"{p}: cannot read {what}: {exc.strerror or exc}") from None
    return FileRef(p, digest, files)


def pick_vehicle(recording: pathlib.Path, vehicles: Sequence[str]) -> str:
    """The profile for ``recording`` from ``--vehicle`` values: ``PATTERN=PROFILE`` entries
    (fnmatch on the file name, first match wins), else the one plain ``PROFILE``.

    :raises ProfileError: no entry matches and there is no plain default.
    """
    default = None
    for v in vehicles:
        pattern, sep, profile = v.partition("=")
        if sep and not os.path.exists(v):
            if fnmatch(recording.name, pattern) or fnmatch(str(recording), pattern):
                return profile
        elif default is None:
            default = v
    if default is None:
        raise ProfileError(f"{recording}: no --vehicle PATTERN=PROFILE matches this recording and no default --vehicle PROFILE is given")
    return default


def build_grid(
    recordings: Sequence[str | os.PathLike],
    vehicles: Sequence[str] | str,
    plants: Sequence[str | os.PathLike],
    sets: Sequence[tuple[str, list[Any]]] = (),
    options: dict[str, Any] | None = None,
) -> list[Combination]:
    """Every recording × plant × override combination, in argument order, duplicates dropped.

    :param vehicles: one profile path for all recordings, or ``--vehicle`` values
        (``PATTERN=PROFILE`` entries and at most one plain default; see :func:`pick_vehicle`).
    :param sets: parsed ``--set`` lists (:func:`parse_sets`).
    :param options: simulation options for every combination (:data:`SIM_OPTIONS`; None values dropped).
    :raises RecordingError: a recording is missing. :raises ProfileError: a profile is missing.
    :raises ParameterError: a plant is missing, or nothing to sweep.
    """
    if isinstance(vehicles, (str, os.PathLike)):
        vehicles = [str(vehicles)]
    if not recordings:
        raise RecordingError("no recordings given")
    if not plants:
        raise ParameterError("no plant files given")
    cache: dict[str, FileRef] = {}

    def ref(p: str | os.PathLike, what: str, err: type[BenchError]) -> FileRef:
        k = f"{what}:{os.fspath(p)}"
        if k not in cache:
            cache[k] = file_ref(p, what=what, error=err)
        return cache[k]

    # a --set value naming a file (components.battery=other.yaml) is part of the plant's inputs
    set_names = [v for _, vals in sets for v in vals if isinstance(v, str)]
    opts = tuple(sorted((k, v) for k, v in (options or {}).items() if v is not None))
    for k, _ in opts:
        if k not in SIM_OPTIONS:
            raise ParameterError(f"unknown simulation option {k!r} (known: {', '.join(SIM_OPTIONS)})")
    plant_refs = [file_ref(_plant_path(p), what="plant", error=ParameterError, also=set_names) for p in plants]
    keys = [k for k, _ in sets]
    value_lists = [vals for _, vals in sets]
    combos: list[Combination] = []
    seen: set[str] = set()
    for rec in recordings:
        rec_ref = ref(rec, "recording", RecordingError)
        veh_ref = ref(pick_vehicle(pathlib.Path(rec), list(vehicles)), "vehicle profile", ProfileError)
        for plant_ref in plant_refs:
            for values in itertools.product(*value_lists):
                overrides = tuple(zip(keys, values))
                key = combination_key(rec_ref, veh_ref, plant_ref, overrides, opts)
                if key in seen:
                    continue
                seen.add(key)
                combos.append(Combination(rec_ref, veh_ref, plant_ref, overrides, key, opts))
    return combos


def _plant_path(name_or_path: str | os.PathLike) -> str | os.PathLike:
    # plant names as bench simulate takes them: "c30_electric" → plants/c30_electric.yaml
    p = pathlib.Path(name_or_path)
    if p.exists() or p.suffix:
        return name_or_path
    try:
        from bench.plant.params import resolve_plant_path
    except ImportError:
        return name_or_path
    return resolve_plant_path(name_or_path)


def combination_key(rec: FileRef, vehicle: FileRef, plant: FileRef, overrides: Iterable[tuple[str, Any]],
                    options: Iterable[tuple[str, Any]] = ()) -> str:
    """The stable key of a combination: SHA-256 (first 32 hex digits) over file contents,
    sorted override values, simulation options and the bench version."""
    payload: dict[str, Any] = {
        "bench": __version__,
        "recording": rec.digest,
        "vehicle": vehicle.digest,
        "plant": plant.digest,
        "overrides": sorted((k, _canonical(v)) for k, v in overrides),
    }
    opts = sorted((k, _canonical(v)) for k, v in options)
    if opts:  # no options: the same key as before options existed
        payload["options"] = opts
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:32]


# --------------------------------------------------------------------------- the simulation


def simulate_summary(recording: pathlib.Path, vehicle: pathlib.Path, plant: pathlib.Path, overrides: dict,
                     options: dict | None = None, *, trace_key: tuple | None = None) -> dict:
    """Run ``bench simulate`` on one combination; its flat figures (:meth:`bench.orchestrate.simulate.SimResult.summary`).

    ``vehicle`` and ``plant`` are paths (loaded here, once per worker, the plant with its
    overrides) or objects already loaded (:func:`prepare_inputs`; the overrides already
    applied). ``options`` are :func:`bench.orchestrate.simulate.simulate_recording`'s keyword arguments
    (:data:`SIM_OPTIONS`).

    The F_ext estimate of a recording is the same for every powertrain (it is ~2/3 of the
    CPU time of a combination), so a worker keeps the last two, by ``trace_key`` (content
    digests of the recording and profile) and the options it depends on.

    :raises BenchError: whatever loading or simulating raises (bad recording, bad parameter).
    """
    from bench.orchestrate.simulate import simulate_recording

    if isinstance(vehicle, (str, os.PathLike)):
        profile = _load_profile_cached(str(vehicle), _stamp(vehicle))
    else:
        profile = vehicle
    if isinstance(plant, (str, os.PathLike)):
        params = _load_plant_cached(str(plant), _stamp(plant), tuple(sorted(overrides.items(), key=lambda kv: kv[0])))
    else:
        params = plant
    opts = dict(options or {})
    trace = None
    if trace_key and all(trace_key):
        from bench.estimator.offline import forces_from_log

        dt_s = float(opts.get("dt_s", 0.01))
        mass_kg = opts.get("mass_compensate_kg") or None
        tk = (*trace_key, dt_s, mass_kg)
        trace = _TRACE_CACHE.get(tk)
        if trace is None:
            # exactly as simulate_recording estimates it when given no trace
            trace = forces_from_log([recording], profile, dt_s=dt_s, mass_compensate_kg=mass_kg)
            if len(_TRACE_CACHE) >= 2:
                _TRACE_CACHE.pop(next(iter(_TRACE_CACHE)))
            _TRACE_CACHE[tk] = trace
    result = simulate_recording([recording], profile, params, trace=trace, **opts)
    figures = dict(result.summary())
    # the inputs are columns already; the summary's "plant" is the plant's display name
    figures.pop("recording", None)
    if "plant" in figures:
        figures["plant_name"] = figures.pop("plant")
    return figures


@dataclasses.dataclass
class Prepared:
    """Vehicle profiles and plants (with their overrides) loaded once, in the sweep's process.

    Workers then get these objects (pickled, tens of kB) instead of parsing the files
    again for every override set, and need neither the profiles nor the plant files.
    """

    vehicles: dict[str, Any] = dataclasses.field(default_factory=dict)
    plants: dict[tuple, Any] = dataclasses.field(default_factory=dict)

    def of(self, c: Combination) -> tuple[Any, Any]:
        """(profile, plant) for a combination."""
        return self.vehicles[c.vehicle.digest], self.plants[(c.plant.digest, c.overrides)]


def prepare_inputs(combos: Sequence[Combination]) -> Prepared:
    """Load every vehicle profile and every plant with every override set once, before
    anything runs, so a bad key stops the sweep with the file and key named.

    :raises BenchError: the loader's error (ProfileError, ParameterError), naming the
        ``--set`` values with which a plant failed.
    """
    from bench.plant.params import load_plant
    from bench.codec.profile import load_profile

    prep = Prepared()
    for c in combos:
        if c.vehicle.digest not in prep.vehicles:
            prep.vehicles[c.vehicle.digest] = load_profile(c.vehicle.path)
        k = (c.plant.digest, c.overrides)
        if k not in prep.plants:
            try:
                prep.plants[k] = load_plant(c.plant.path, overrides=dict(c.overrides) or None)
            except BenchError as exc:
                if c.overrides:
                    sets = ", ".join(f"{k}={v}" for k, v in c.overrides)
                    raise type(exc)(f"{exc} (with --set {sets})") from None
                raise
    return prep


def validate_inputs(combos: Sequence[Combination]) -> None:
    """:func:`prepare_inputs`, keeping nothing."""
    prepare_inputs(combos)


def _stamp(path: pathlib.Path) -> tuple[int, int]:
    st = os.stat(path)
    return st.st_mtime_ns, st.st_size


_PROFILE_CACHE: dict[tuple, Any] = {}
_TRACE_CACHE: dict[tuple, Any] = {}
_PLANT_CACHE: dict[tuple, Any] = {}


def _load_profile_cached(path: str, stamp: tuple[int, int]) -> Any:
    # a long-lived (Dask) worker sees many tasks with the same profile; reload only on change
    key = (path, stamp)
    if key not in _PROFILE_CACHE:
        from bench.codec.profile import load_profile

        if len(_PROFILE_CACHE) > 16:
            _PROFILE_CACHE.clear()
        _PROFILE_CACHE[key] = load_profile(path)
    return _PROFILE_CACHE[key]


def _load_plant_cached(path: str, stamp: tuple[int, int], overrides: tuple[tuple[str, Any], ...]) -> Any:
    key = (path, stamp, overrides)
    if key not in _PLANT_CACHE:
        from bench.plant.params import load_plant

        if len(_PLANT_CACHE) > 64:
            _PLANT_CACHE.clear()
        _PLANT_CACHE[key] = load_plant(path, overrides=dict(overrides) or None)
    return _PLANT_CACHE[key]


# --------------------------------------------------------------------------- tasks and workers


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
    def of(cls, c: Combination, timeout_s: float | None = None) -> "Task":
        return cls(c.key, str(c.recording.path), str(c.vehicle.path), str(c.plant.path), c.overrides, c.options,
                   (c.recording.digest, c.vehicle.digest), timeout_s)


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
    def of(cls, ref: FileRef) -> "FileBundle":
        root = _common_root(ref.files)
        files = {f.relative_to(root).as_posix(): f.read_bytes() for f in ref.files}
        return cls(ref.digest, ref.path.relative_to(root).as_posix(), files, str(root))

    def materialize(self, cache_dir: pathlib.Path | None = None) -> pathlib.Path:
        """Write the files under ``cache_dir/<digest>/`` (once; atomically); the main file's path."""
        base = pathlib.Path(cache_dir or os.environ.get("XEV_BENCH_SWEEP_CACHE") or pathlib.Path(tempfile.gettempdir()) / "xev-bench-sweep")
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
                figures = fn(paths[0], paths[1], paths[2], dict(task.overrides), dict(task.options), trace_key=task.trace_key)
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


def _ignore_sigint() -> None:
    # Ctrl-C goes to the whole process group; the parent handles it and ends the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: What the default simulation imports (some lazily); preloaded once in the forkserver.
_SIM_MODULES = ("bench.orchestrate.simulate", "bench.estimator.offline", "bench.codec.decode", "bench.recording.reader", "bench.codec.profile", "bench.plant.params")


def _main_imports() -> list[str]:
    # a forkserver child re-runs the main script (python -m pytest, bin/bench), importing what
    # it imports unless the server already has it; preloading those once saves seconds a worker
    main = sys.modules.get("__main__")
    names: set[str] = set()
    for v in vars(main).values() if main is not None else ():
        mod = v.__name__ if isinstance(v, types.ModuleType) else getattr(v, "__module__", None)
        if isinstance(mod, str) and mod not in ("__main__", "__mp_main__", "builtins") and mod in sys.modules:
            names.add(mod)
    return sorted(names)


def _start_forkserver(preload: Sequence[str]) -> bool:
    """Start multiprocessing's forkserver (if not running) with ``preload`` imported once.

    A forkserver child re-runs the main script (``bin/bench``, ``python -m pytest``) and
    imports the simulation (scipy.signal & co., seconds); with those preloaded in the
    server, each worker starts in milliseconds. Python < 3.12 does not give the server the
    parent's ``sys.path``, so it is passed in ``PYTHONPATH`` for the server's start.
    :returns: False where there is no forkserver (then use spawn).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return False
    from multiprocessing import forkserver

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["bench.orchestrate.sweep", *preload, *_main_imports()])  # no effect once running
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
    try:
        forkserver.ensure_running()
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old
    return True


def _local_pool(workers: int, preload: Sequence[str] = ()) -> cf.ProcessPoolExecutor:
    # forkserver: children do not inherit the parent's threads (progress bar) mid-lock
    ctx = multiprocessing.get_context("forkserver" if _start_forkserver(preload) else "spawn")
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_ignore_sigint)


def warm_up_local(simulate: SimulateFn | None = None) -> None:
    """Start the forkserver now, so that it imports the simulation while this process still
    loads profiles and plants (call before :func:`prepare_inputs`; harmless if it runs)."""
    _start_forkserver([*_SIM_MODULES, *([simulate.__module__] if simulate else [])])


def _kill_pool(pool: cf.ProcessPoolExecutor) -> None:
    terminate = getattr(pool, "terminate_workers", None)  # Python ≥ 3.14
    if terminate is not None:
        terminate()
        return
    for p in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            p.terminate()
        except Exception:  # noqa: BLE001 -- already gone
            pass
    pool.shutdown(wait=False, cancel_futures=True)


def plan_units(tasks: Sequence[Task], slots: int) -> list[list[Task]]:
    """Group the tasks of one drive (same F_ext estimate) into units run by one worker, so
    the drive is estimated once per unit; units hold at most ⌈N / (2·slots)⌉ tasks, so
    that there are enough of them to keep ``slots`` workers busy."""
    size = max(1, math.ceil(len(tasks) / (2 * max(1, slots))))
    groups: dict[Any, list[Task]] = {}
    for t in tasks:
        groups.setdefault(t.trace_key or t.key, []).append(t)
    return [g[i:i + size] for g in groups.values() for i in range(0, len(g), size)]


def run_unit(tasks: Sequence[Task], simulate: SimulateFn | None, inputs: Sequence[tuple]) -> list[dict]:
    """:func:`run_task` for each task of a unit, in order (the worker's caches shared)."""
    return [run_task(t, simulate, *inp) for t, inp in zip(tasks, inputs)]


def execute_local(tasks: Sequence[Task], workers: int, simulate: SimulateFn | None = None,
                  bundles: dict[str, tuple] | None = None) -> Iterator[tuple[Task, dict]]:
    """Run tasks in ``workers`` local processes; yields (task, row) as they finish.

    Tasks go in units (:func:`plan_units`), at most ``2·workers`` units queued at once.
    When a worker process dies the pool is replaced and the tasks that were in flight are
    retried one at a time; one that kills its worker alone gets an error row.
    """
    pending: deque[list[Task]] = deque(plan_units(tasks, workers))
    suspects: deque[Task] = deque()
    inflight: dict[cf.Future, list[Task]] = {}
    pool: cf.ProcessPoolExecutor | None = None
    bundles = bundles or {}

    def submit(unit: list[Task]) -> None:
        inflight[pool.submit(run_unit, unit, simulate, [bundles.get(t.key, ()) for t in unit])] = unit

    try:
        while pending or suspects or inflight:
            if pool is None:
                pool = _local_pool(workers, [*_SIM_MODULES, *([simulate.__module__] if simulate else [])])
            if suspects:
                if not inflight:
                    submit([suspects.popleft()])
            else:
                while pending and len(inflight) < 2 * workers:
                    submit(pending.popleft())
            # a pool that breaks with a single task in it was broken by that task
            solo = len(inflight) == 1 and len(next(iter(inflight.values()))) == 1
            done, _ = cf.wait(list(inflight), return_when=cf.FIRST_COMPLETED)
            broken = False
            for f in done:
                unit = inflight.pop(f)
                exc = f.exception()
                if exc is None:
                    yield from zip(unit, f.result())
                elif isinstance(exc, cf.process.BrokenProcessPool):
                    broken = True
                    if solo:
                        yield unit[0], _died_row(exc)
                    else:
                        suspects.extend(unit)
                else:  # a result that would not unpickle, and the like
                    for t in unit:
                        yield t, {"status": "error", "error": error_line(exc), "worker": None, "elapsed_s": None, "cpu_s": None}
            if broken:
                for f, unit in list(inflight.items()):
                    if f.done() and f.exception() is None:
                        yield from zip(unit, f.result())
                    else:
                        suspects.extend(unit)
                inflight.clear()
                _kill_pool(pool)
                pool = None
    finally:
        if pool is not None:
            if inflight or pending or suspects:
                _kill_pool(pool)
            else:
                pool.shutdown(wait=True)


def _died_row(exc: BaseException) -> dict:
    return {"status": "error", "error": f"worker process died while simulating this combination ({type(exc).__name__})",
            "worker": None, "elapsed_s": None, "cpu_s": None}


def execute_dask(tasks: Sequence[Task], address: str, simulate: SimulateFn | None = None,
                 bundles: dict[str, tuple] | None = None, *, connect_timeout_s: float = 30.0,
                 wait_workers_s: float = 60.0, client: Any = None) -> Iterator[tuple[Task, dict]]:
    """Run tasks on the Dask cluster whose scheduler is at ``address``; yields (task, row).

    File bundles and loaded inputs are scattered to the cluster once each and shared by
    the tasks that need them. A task whose worker keeps dying ends as an error row (Dask's KilledWorker).

    :raises BenchError: dask is not installed, the scheduler cannot be reached, or no
        worker joins within ``wait_workers_s``.
    """
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise BenchError("--scheduler needs dask.distributed: pip install 'xev-bench[dask]'") from None
    own = client is None
    if own:
        try:
            client = Client(address, timeout=connect_timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise BenchError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    futures: dict[Any, list[Task]] = {}
    try:
        try:
            client.wait_for_workers(1, timeout=wait_workers_s)
        except (TimeoutError, OSError):
            raise BenchError(f"no Dask worker joined the scheduler at {address} within {wait_workers_s:g} s "
                             f"(start one with: dask worker {address})") from None
        scattered: dict[str, Any] = {}

        def remote(b: Any) -> Any:
            if b is None:
                return None
            k = b.digest if isinstance(b, FileBundle) else id(b)
            if k not in scattered:
                scattered[k] = client.scatter(b, hash=False)
            return scattered[k]

        bundles = bundles or {}
        slots = sum(client.nthreads().values()) or 1
        for unit in plan_units(tasks, slots):
            args = [[remote(b) for b in bundles.get(t.key, ())] for t in unit]
            f = client.submit(run_unit, unit, simulate, args, key=f"bench-sweep-{unit[0].key}-{os.urandom(4).hex()}",
                              pure=False)
            futures[f] = unit
        for f in as_completed(list(futures), loop=client.loop):
            unit = futures.pop(f)
            if f.status == "error":
                exc = f.exception()
                for t in unit:
                    yield t, {"status": "error", "error": error_line(exc), "worker": None, "elapsed_s": None, "cpu_s": None}
            elif f.status == "cancelled":
                for t in unit:
                    yield t, {"status": "error", "error": "cancelled on the cluster", "worker": None, "elapsed_s": None,
                              "cpu_s": None}
            else:
                yield from zip(unit, f.result())
            f.release()
    finally:
        if futures:
            try:
                client.cancel(list(futures), force=True)
            except Exception:  # noqa: BLE001 -- closing anyway
                pass
        if own:
            client.close()


# --------------------------------------------------------------------------- the table


class ResultTable:
    """The results file: Parquet (``.parquet``/``.pq``, needs pyarrow) or CSV (``.csv``).

    Rows are dicts; :meth:`write` replaces the whole file atomically (temporary file in
    the same directory, fsync, rename), so a reader never sees a half-written table.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = pathlib.Path(path)
        suffix = self.path.suffix.lower()
        if suffix in (".parquet", ".pq"):
            self.format = "parquet"
        elif suffix == ".csv":
            self.format = "csv"
        else:
            raise BenchError(f"{self.path}: results table must end in .parquet, .pq or .csv")
        if self.format == "parquet":
            _pyarrow()

    def read(self) -> list[dict]:
        """The rows already in the file ([] if it does not exist).

        :raises BenchError: the file exists but is not a readable results table.
        """
        if not self.path.exists():
            return []
        try:
            if self.format == "parquet":
                pa, pq = _pyarrow()
                rows = pq.read_table(self.path).to_pylist()
            else:
                with open(self.path, newline="", encoding="utf-8") as fh:
                    rows = [{k: (v if v != "" else None) for k, v in r.items()} for r in csv.DictReader(fh)]
        except Exception as exc:  # noqa: BLE001 -- any parse failure means the same thing to the user
            raise BenchError(f"{self.path}: cannot read the existing results table ({error_line(exc)}); "
                             "move it away or pass --no-resume") from None
        if rows and ("key" not in rows[0] or "status" not in rows[0]):
            raise BenchError(f"{self.path}: not a sweep results table (no 'key'/'status' columns); "
                             "move it away or pass --no-resume")
        return rows

    def write(self, rows: Sequence[dict]) -> None:
        """Replace the file with ``rows`` (columns: inputs, ``set.*``, figures, run info)."""
        columns = order_columns(rows)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                if self.format == "parquet":
                    _write_parquet(fh, rows, columns)
                else:
                    text = io.StringIO()
                    w = csv.DictWriter(text, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
                    w.writeheader()
                    for r in rows:
                        w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in columns})
                    fh.write(text.getvalue().encode("utf-8"))
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise


def order_columns(rows: Sequence[dict]) -> list[str]:
    """Inputs first, then ``set.*`` and ``opt.*`` (first-seen order), figures (first-seen), run info."""
    seen: dict[str, None] = {}
    for r in rows:
        for k in r:
            seen.setdefault(k, None)
    sets = [k for k in seen if k.startswith(SET_PREFIX)]
    opts = [k for k in seen if k.startswith(OPT_PREFIX)]
    fixed = set(INPUT_COLUMNS) | set(RUN_COLUMNS) | set(sets) | set(opts)
    figures = [k for k in seen if k not in fixed]
    return [*INPUT_COLUMNS, *sets, *opts, *figures, *RUN_COLUMNS]


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise BenchError("Parquet output needs pyarrow: pip install 'xev-bench[dask]', or write a .csv table") from None
    return pa, pq


def _column_type(values: Iterable[Any]):
    pa, _ = _pyarrow()
    kinds = {("bool" if isinstance(v, bool) else "int" if isinstance(v, int) else
              "float" if isinstance(v, float) else "str") for v in values if v is not None}
    if not kinds:
        return pa.string()
    if kinds == {"bool"}:
        return pa.bool_()
    if kinds == {"int"}:
        return pa.int64()
    if kinds <= {"int", "float"}:
        return pa.float64()
    return pa.string()


def _write_parquet(fh, rows: Sequence[dict], columns: Sequence[str]) -> None:
    pa, pq = _pyarrow()
    arrays = []
    for c in columns:
        values = [r.get(c) for r in rows]
        typ = _column_type(values)
        if typ == pa.string():
            values = [None if v is None else str(v) for v in values]
        elif typ == pa.float64():
            values = [None if v is None else float(v) for v in values]
        arrays.append(pa.array(values, type=typ))
    pq.write_table(pa.table(arrays, names=list(columns)), fh)


# --------------------------------------------------------------------------- the sweep


@dataclasses.dataclass
class SweepReport:
    """What a sweep did: counts, where the table is, wall time [s]."""

    out: pathlib.Path
    total: int = 0
    skipped: int = 0
    ok: int = 0
    errors: int = 0
    wall_s: float = 0.0
    interrupted: bool = False
    error_rows: list[dict] = dataclasses.field(default_factory=list)

    def line(self) -> str:
        ran = self.ok + self.errors
        s = (f"sweep: {self.total} combinations, {self.skipped} already in the table, {ran} run "
             f"({self.ok} ok, {self.errors} failed) in {self.wall_s:.1f} s → {self.out}")
        return s + (" (interrupted)" if self.interrupted else "")


def run_sweep(
    combos: Sequence[Combination],
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    ship_files: bool = False,
    simulate: SimulateFn | None = None,
    resume: bool = True,
    flush_every: int = 10,
    flush_s: float = 30.0,
    progress: bool | None = None,
    console: Any = None,
    dask_client: Any = None,
    dask_timeout_s: float = 30.0,
    prepared: Prepared | None = None,
    timeout_s: float | None = None,
) -> SweepReport:
    """Run every combination not already in ``out`` and write its row there.

    :param workers: local worker processes (default: CPU count); ignored with ``scheduler``.
    :param scheduler: Dask scheduler address (``tcp://HOST:8786``): run on that cluster.
    :param ship_files: send file contents to the workers instead of paths.
    :param simulate: the per-combination simulation (default :func:`simulate_summary`);
        a module-level function so that it pickles.
    :param resume: skip combinations whose row in ``out`` is ok; else start a new table.
    :param flush_every: rewrite the table after this many new results (and every ``flush_s`` [s]).
    :param progress: draw a progress bar (default: when the console is a terminal).
    :param dask_client: an existing ``dask.distributed.Client`` to use instead of connecting.
    :param dask_timeout_s: how long to try to reach the scheduler [s].
    :param prepared: profiles and plants already loaded (:func:`prepare_inputs`): sent to
        the workers instead of their paths (then only recordings need shipping).
    :param timeout_s: give up on a combination after this long [s] (error row); local
        workers only (Dask runs tasks on threads, where it is not enforced).
    :raises BenchError: the table cannot be read/written, or the cluster cannot be used.
    :returns: the report; on Ctrl-C, after writing every finished result, with ``interrupted``.
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    t0 = time.perf_counter()
    table = ResultTable(out)
    report = SweepReport(table.path, total=len(combos))
    existing = table.read() if resume else []
    rows: dict[str, dict] = {}
    for r in existing:
        rows[str(r.get("key"))] = r
    todo = [c for c in combos if rows.get(c.key, {}).get("status") != "ok"]
    report.skipped = len(combos) - len(todo)
    by_key = {c.key: c for c in todo}
    tasks = [Task.of(c, timeout_s) for c in todo]
    cache: dict[str, FileBundle] = {}

    def bundle(ref: FileRef) -> FileBundle | None:
        if not ship_files:
            return None
        if ref.digest not in cache:
            cache[ref.digest] = FileBundle.of(ref)
        return cache[ref.digest]

    bundles: dict[str, tuple] = {}
    if ship_files or prepared is not None:
        for c in todo:
            veh, plant = prepared.of(c) if prepared is not None else (bundle(c.vehicle), bundle(c.plant))
            bundles[c.key] = (bundle(c.recording), veh, plant)

    console = console or Console(stderr=True)
    show = console.is_terminal if progress is None else progress
    if not tasks:
        if not resume or not table.path.exists():
            table.write(list(rows.values()))
        report.wall_s = time.perf_counter() - t0
        return report

    if scheduler is not None or dask_client is not None:
        results = execute_dask(tasks, scheduler or "", simulate, bundles, client=dask_client,
                               connect_timeout_s=dask_timeout_s)
        where = f"on {scheduler}" if scheduler else "on the Dask cluster"
    else:
        n = max(1, int(workers or os.cpu_count() or 1))
        results = execute_local(tasks, n, simulate, bundles)
        where = f"in {n} local worker{'s' if n != 1 else ''}"

    unflushed = 0
    last_flush = time.monotonic()
    bar = Progress(TextColumn("[bold]sweep[/] {task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("ok {task.fields[ok]} · failed {task.fields[err]}"),
                   TimeElapsedColumn(), TimeRemainingColumn(), console=console, disable=not show, transient=False)
    try:
        with bar:
            pid = bar.add_task(where, total=len(tasks), ok=0, err=0)
            for task, result in results:
                c = by_key[task.key]
                row = c.inputs()
                row.update(result)
                row["key"] = c.key
                rows[c.key] = row
                if row.get("status") == "ok":
                    report.ok += 1
                else:
                    report.errors += 1
                    report.error_rows.append(row)
                bar.update(pid, advance=1, ok=report.ok, err=report.errors)
                unflushed += 1
                if unflushed >= flush_every or time.monotonic() - last_flush >= flush_s:
                    table.write(list(rows.values()))
                    unflushed, last_flush = 0, time.monotonic()
    except KeyboardInterrupt:
        report.interrupted = True
        results.close()
    finally:
        results.close()
    table.write(list(rows.values()))
    report.wall_s = time.perf_counter() - t0
    return report


def drive_duration_s(figures: dict) -> float | None:
    """The drive's duration [s] from a row, if the simulation reported one."""
    for k in ("duration_s", "drive_s", "time_s", "t_end_s"):
        v = figures.get(k)
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    return None

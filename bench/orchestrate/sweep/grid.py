"""The sweep's grid: every recording × plant × ``--set`` value, each combination keyed by its files' contents.

A combination's key is a SHA-256 over the *contents* of the recording, the vehicle profile,
the plant file (each with the files it references: DBC, component tables), the override
values and simulation options, plus the bench version. A file changed since the last run
therefore gives a new key and is simulated again; a moved or renamed one does not.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
import pathlib
from collections.abc import Iterable, Sequence
from fnmatch import fnmatch
from typing import Any

import yaml

from bench import __version__
from bench.core.errors import BenchError, ParameterError, ProfileError, RecordingError
from bench.core.outputs import referenced_files

#: Columns every row has, in table order (override columns ``set.KEY`` follow them).
INPUT_COLUMNS = (
    "key",
    "status",
    "error",
    "recording",
    "recording_sha256",
    "vehicle",
    "vehicle_sha256",
    "plant",
    "plant_sha256",
)
SET_PREFIX = "set."
OPT_PREFIX = "opt."
#: Simulation options of ``bench simulate`` a sweep passes on (same for every combination).
SIM_OPTIONS = ("dt_s", "mass_compensate_kg", "aux_current_a", "aux_mode", "soc_initial")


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
    for p, v in zip(parts, parsed, strict=True):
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


def file_ref(
    path: str | os.PathLike, *, what: str, error: type[BenchError] = BenchError, also: Iterable[Any] = ()
) -> FileRef:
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
    referenced_files(p, seen)
    for name in also:
        if isinstance(name, str) and name and "\n" not in name:
            cand = pathlib.Path(name) if pathlib.Path(name).is_absolute() else p.parent / name
            if cand.is_file():
                referenced_files(cand, seen)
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
        raise ProfileError(
            f"{recording}: no --vehicle PATTERN=PROFILE matches this recording and no default --vehicle PROFILE is given"
        )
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
                overrides = tuple(zip(keys, values, strict=True))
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
    return resolve_plant_path(os.fspath(name_or_path))


def combination_key(
    rec: FileRef,
    vehicle: FileRef,
    plant: FileRef,
    overrides: Iterable[tuple[str, Any]],
    options: Iterable[tuple[str, Any]] = (),
) -> str:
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

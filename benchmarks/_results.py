"""Result files of the benchmarks: ``benchmarks/results/<name>.json``, what ``render.py`` reads.

Every benchmark in this folder computes one JSON object (the one its ``--json`` prints) and,
whenever it runs, also writes that object to ``benchmarks/results/<name>.json`` wrapped with
where and when it was measured::

    {"schema": 1, "name": "frame_codec", "date": "2026-12-16T15:20:03Z", "duration_s": 41.2,
     "machine": {"platform": ..., "machine": "x86_64", "python": "3.11.7", "implementation": "CPython",
                 "cpu_count": 2, "cpu_model": "..."},
     "load_average": {"start": [1min, 5min, 15min], "end": [...]},
     "git": {"commit": "<sha>", "dirty": false, "dirty_files": []},
     "command": "python benchmarks/frame_codec.py --json", "env": {...}, "bench_package": "bench",
     "result": {...the benchmark's own object, unchanged...}}

What is printed does not change: ``--json`` still prints the benchmark's own object (not the
wrapper), and the table is still printed without it; the path of the file written goes to
stderr. ``--no-save`` writes nothing; ``--results-dir DIR`` writes to DIR instead (tests).

**One file per benchmark, overwritten** (not one per run with a timestamp in its name), because:

* the file *is* "the newest result": the renderer needs no rule to pick one among many, so
  ``render.py --check`` depends on the committed files only, not on clocks or directory order;
* the history is kept where it belongs, in git: every committed result stays reachable with
  ``git log -p benchmarks/results/<name>.json``, and a new run shows as a diff against the last;
* the folder does not grow with every run made while developing (a run one does not want to
  keep is undone with ``git checkout`` or avoided with ``--no-save``).

``git.dirty`` tells whether tracked files differed from the commit when the benchmark ran
(the results folder and ``docs/performance.md`` excluded: writing results is not a change of
the code measured); untracked files are not counted.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

SCHEMA = 1
ROOT = pathlib.Path(__file__).resolve().parent.parent
RESULTS_DIR = ROOT / "benchmarks" / "results"
#: paths not counted for ``git.dirty``: the outputs of the benchmarks and of the renderer
NOT_CODE = ("benchmarks/results", "docs/performance.md")
#: environment variables recorded with a result (they change what some benchmarks measure)
ENV_PREFIXES = ("REPLAY_TIMING_",)


def utc_now_iso() -> str:
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):  # not on every platform
        return None


def cpu_model() -> str | None:
    """The CPU's model name (Linux: /proc/cpuinfo), else what ``platform`` knows, else None."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() in ("model name", "Hardware", "cpu model") and value.strip():
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or None


def machine_info() -> dict:
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "cpu_count": os.cpu_count(),
        "cpu_model": cpu_model(),
    }


def machine_line() -> str:
    """One line for a benchmark's table: architecture, CPU count and model, Python version."""
    m = machine_info()
    model = f" ({m['cpu_model']})" if m["cpu_model"] else ""
    return f"{m['machine']}, {m['cpu_count']} CPUs{model}, Python {m['python']}"


def _git(root: pathlib.Path, *args: str) -> str | None:
    try:
        r = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout if r.returncode == 0 else None


def git_info(root: pathlib.Path = ROOT) -> dict:
    """``{"commit": sha or None, "dirty": bool or None, "dirty_files": [...]}`` of the tree at ``root``."""
    sha = _git(root, "rev-parse", "HEAD")
    if sha is None:
        return {"commit": None, "dirty": None, "dirty_files": []}
    status = _git(
        root, "status", "--porcelain", "--untracked-files=no", "--", ".", *(f":(exclude){p}" for p in NOT_CODE)
    )
    files = [line[3:] for line in (status or "").splitlines() if line.strip()]
    return {"commit": sha.strip(), "dirty": None if status is None else bool(files), "dirty_files": files[:20]}


def bench_package(root: pathlib.Path = ROOT) -> str | None:
    """Where the ``bench`` package measured was imported from: relative to ``root`` if inside it
    (``bench``), else the absolute path (another checkout: then ``git`` is not the code measured)."""
    mod = sys.modules.get("bench")
    f = getattr(mod, "__file__", None)
    if f is None:  # not imported by this process (its children import it): where it would come from
        try:
            import importlib.util

            spec = importlib.util.find_spec("bench")
            f = spec.origin if spec is not None else None
        except (ImportError, ValueError):
            f = None
    if not f:
        return None
    d = pathlib.Path(f).resolve().parent
    try:
        return str(d.relative_to(root.resolve()))
    except ValueError:
        return str(d)


def command_line(argv: Sequence[str], root: pathlib.Path = ROOT) -> str:
    """``python benchmarks/X.py ARGS`` for ``argv`` (``sys.argv``), the script relative to ``root``."""
    if not argv:
        return "python"
    script = pathlib.Path(argv[0])
    try:
        script_s = str(script.resolve().relative_to(root.resolve()))
    except (ValueError, OSError):
        script_s = str(argv[0])
    return shlex.join(["python", script_s, *argv[1:]])


def wrap(name: str, result: Any, *, started: dict, argv: Sequence[str], root: pathlib.Path = ROOT) -> dict:
    """The result file's object: ``result`` with what, where and when (``started`` from :func:`start_info`)."""
    return {
        "schema": SCHEMA,
        "name": name,
        "date": started["date"],
        "duration_s": round(time.monotonic() - started["t0"], 1),
        "machine": machine_info(),
        "load_average": {"start": started["load"], "end": load_average()},
        "git": git_info(root),
        "command": command_line(argv, root),
        "env": {k: v for k, v in sorted(os.environ.items()) if k.startswith(ENV_PREFIXES)},
        "bench_package": bench_package(root),
        "result": result,
    }


def start_info() -> dict:
    return {"date": utc_now_iso(), "t0": time.monotonic(), "load": load_average()}


def result_path(name: str, results_dir: str | os.PathLike | None = None) -> pathlib.Path:
    return pathlib.Path(results_dir if results_dir is not None else RESULTS_DIR) / f"{name}.json"


def write_result(path: pathlib.Path, doc: dict) -> pathlib.Path:
    """Write ``doc`` to ``path`` (folders made; replaced atomically, so a reader never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def read_result(name: str, results_dir: str | os.PathLike | None = None) -> dict | None:
    """The newest result of benchmark ``name``, or None if it has none (never measured)."""
    p = result_path(name, results_dir)
    if not p.exists():
        return None
    return json.loads(p.read_text(encoding="utf-8"))


class Results:
    """One benchmark run's result file. In a benchmark's ``main()``::

        from _results import Results  # benchmarks/_results.py
        ap = argparse.ArgumentParser(...)
        ...
        results = Results("frame_codec", ap)   # adds --no-save, --results-dir; notes date and load
        args = ap.parse_args()
        ...
        results.save(out, args)                # before printing: writes benchmarks/results/frame_codec.json

    The start (date, load average) is taken when the object is made, so make it before the work.
    """

    def __init__(self, name: str, parser: argparse.ArgumentParser | None = None, argv: Sequence[str] | None = None):
        self.name = name
        self.argv = list(sys.argv if argv is None else [sys.argv[0], *argv])
        self.started = start_info()
        if parser is not None:
            add_arguments(parser)

    def save(self, result: Any, args: argparse.Namespace | None = None) -> pathlib.Path | None:
        """Write the result file unless ``args.no_save``; returns its path (None if not written)."""
        if args is not None and getattr(args, "no_save", False):
            return None
        doc = wrap(self.name, result, started=self.started, argv=self.argv)
        path = write_result(result_path(self.name, getattr(args, "results_dir", None)), doc)
        print(f"result written to {path}", file=sys.stderr)
        return path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--no-save", action="store_true", help="do not write the result file (default: benchmarks/results/NAME.json)"
    )
    parser.add_argument(
        "--results-dir", default=None, metavar="DIR", help="write the result file to DIR instead of benchmarks/results/"
    )

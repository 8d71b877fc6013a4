"""One node of ``bench run``'s multi-process mode, in a process of its own.

The supervisor (:mod:`bench.orchestrate.run`) starts ``python -m bench.orchestrate.node KIND
CONFIG``, where CONFIG is the node's typed job (:class:`~bench.replay.runner.ReplayJob`,
:class:`~bench.estimator.runner.EstimateJob`, :class:`~bench.hil.runner.PlantJob`,
:class:`~bench.recording.recorder.RecordJob`) serialised as JSON by :func:`node_argv`. The
child calls the same stage API the ``bench`` commands call; no command-line flags are parsed
again. SIGTERM (and SIGINT) stop the node cleanly: its summary goes to ``stats_json`` and a
recording is closed. Errors print one line ``error: ...`` on stderr (the supervisor reports the
last line) and exit with the error's code; a replay that could not send every frame exits 1.
A node whose supervisor is gone (killed with SIGKILL, say) stops itself as on SIGTERM within
about a second (:func:`stop_with_parent`), so no orphan keeps sending on the bus.
On a python-can ``virtual`` bus, which exists only inside one process, ``bench run`` runs the
same jobs as threads of its own process, through :func:`run_node` with a ``stop`` event.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sys
import threading
import time
import typing
from collections.abc import Callable
from typing import Any

#: KIND → (module, job class) of each node the supervisor can start.
JOBS = {
    "replay": ("bench.replay.runner", "ReplayJob"),
    "estimate": ("bench.estimator.runner", "EstimateJob"),
    "plant": ("bench.hil.runner", "PlantJob"),
    "record": ("bench.recording.recorder", "RecordJob"),
}


def _job_class(kind: str) -> type:
    import importlib

    if kind not in JOBS:
        raise ValueError(f"unknown node kind {kind!r} (known: {', '.join(JOBS)})")
    module, name = JOBS[kind]
    cls: type = getattr(importlib.import_module(module), name)
    return cls


def _build(cls: Any, data: Any) -> Any:
    """``data`` (parsed JSON) as an instance of ``cls``: nested dataclasses, lists of tuples."""
    if dataclasses.is_dataclass(cls) and isinstance(cls, type):
        hints = typing.get_type_hints(cls)
        return cls(**{f.name: _build(hints[f.name], data[f.name]) for f in dataclasses.fields(cls) if f.name in data})
    origin = typing.get_origin(cls)
    if origin is list and isinstance(data, list):
        (item,) = typing.get_args(cls)
        return [_build(item, v) for v in data]
    if origin is tuple and isinstance(data, list):
        args = typing.get_args(cls)
        if len(args) == 2 and args[1] is Ellipsis:  # tuple[X, ...]: e.g. BusSettings.kwargs
            return tuple(_build(args[0], v) for v in data)
        if len(args) == len(data):
            return tuple(_build(a, v) for a, v in zip(args, data, strict=True))
        return tuple(data)
    return data


def encode(kind: str, job: Any, stats_json: str | None = None) -> str:
    """The JSON a node process is started with."""
    if not isinstance(job, _job_class(kind)):
        raise TypeError(f"a {kind} node takes a {JOBS[kind][1]}, not {type(job).__name__}")
    return json.dumps({"kind": kind, "job": dataclasses.asdict(job), "stats_json": stats_json})  # type: ignore[call-overload]


def decode(text: str) -> tuple[str, Any, str | None]:
    """``(kind, job, stats_json)`` from :func:`encode`'s JSON."""
    doc = json.loads(text)
    kind = doc["kind"]
    return kind, _build(_job_class(kind), doc["job"]), doc.get("stats_json")


def node_argv(kind: str, job: Any, stats_json: str | None = None) -> list[str]:
    """The command line that runs ``job`` as a ``kind`` node in a new Python process."""
    return [sys.executable, "-m", "bench.orchestrate.node", kind, encode(kind, job, stats_json)]


def _write_json(path: str | None, doc: dict[str, Any]) -> None:
    if path is None:
        return
    from bench.core.outputs import open_output

    with open_output(path) as f:
        json.dump(doc, f, indent=2)


def _started(line: str) -> None:
    """The node's one start-up line on stderr (the supervisor's per-node log): from here on it
    obeys SIGTERM."""
    print(line, file=sys.stderr, flush=True)


def run_node(
    kind: str,
    job: Any,
    stats_json: str | None = None,
    *,
    stop: threading.Event | None = None,
    pause: threading.Event | None = None,
    on_start: Callable[[str], None] = _started,
) -> int:
    """Run one node in this process (quietly); its exit code.

    :param stop: ends the node (a node in a thread of ``bench run``; a process has SIGTERM).
    :param pause: pauses the replay while set (a process has SIGUSR1).
    :param on_start: gets the node's one start-up line.
    :raises BenchError: as the node's stage API raises.
    """
    if kind == "replay":
        from bench.replay.runner import run_replay

        result = run_replay(job, stop=stop, pause=pause)
        _write_json(stats_json, result.as_dict())
        if result.error is not None:
            raise result.error
        return 1 if result.stats.frames_failed else 0
    if kind == "estimate":
        from bench.estimator.runner import run_estimator_node

        _write_json(stats_json, run_estimator_node(job, stop, on_start=on_start))
        return 0
    if kind == "plant":
        from bench.hil.runner import run_plant_node

        _write_json(stats_json, run_plant_node(job, stop, on_start=on_start))
        return 0
    if kind == "record":
        from bench.recording.recorder import run_record

        run_record(job, stop)
        return 0
    raise ValueError(f"unknown node kind {kind!r}")


def stop_with_parent(poll_s: float = 0.25) -> threading.Thread:
    """Watch the parent process: once this process is re-parented (the supervisor died without
    stopping its nodes), send ourselves SIGTERM, which stops the node cleanly (its summary
    written, a recording closed). Polls :func:`os.getppid` every ``poll_s`` [s] from a daemon
    thread (portable, unlike ``PR_SET_PDEATHSIG``, which fires when the *thread* that started
    the child ends)."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os.kill(os.getpid(), signal.SIGTERM)

    t = threading.Thread(target=watch, name="parent-watch", daemon=True)
    t.start()
    return t


def main(argv: list[str] | None = None) -> int:
    """``python -m bench.orchestrate.node KIND CONFIG``; the node's exit code."""
    from bench.core.errors import BenchError, one_line

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m bench.orchestrate.node KIND CONFIG_JSON (started by bench run)", file=sys.stderr)
        return 2
    stop_with_parent()
    try:
        kind, job, stats_json = decode(args[1])
        if kind != args[0]:
            raise ValueError(f"node kind {args[0]!r} does not match its config ({kind!r})")
        return run_node(kind, job, stats_json)
    except BenchError as exc:
        print(f"error: {one_line(str(exc))}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

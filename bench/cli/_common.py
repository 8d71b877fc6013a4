"""Helpers shared by subcommand modules."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import textwrap
import threading


def command_parser(sub, name: str, *, help: str, description: str, examples: str) -> argparse.ArgumentParser:
    """Add subcommand ``name`` with a description and an 'examples:' epilog, plus ``--debug``."""
    p = sub.add_parser(
        name,
        help=help,
        description=description,
        epilog="examples:\n" + textwrap.indent(textwrap.dedent(examples).strip("\n"), "  "),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--debug", dest="debug_sub", action="store_true", help="show tracebacks instead of one-line errors")
    return p


@contextlib.contextmanager
def stop_on_signals(stop: threading.Event, signals=(signal.SIGINT, signal.SIGTERM)):
    """Within the block, the given signals set ``stop`` instead of killing the process.

    A node's loop then ends cleanly and its summary, recording or stats file is written.
    Outside the main thread (tests calling ``main``) signals cannot be handled; the block
    then runs unchanged.
    """
    old = {}
    for sig in signals:
        try:
            old[sig] = signal.signal(sig, lambda *_: stop.set())
        except ValueError:  # not the main thread
            pass
    try:
        yield stop
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def write_stats_json(path: str, summary: dict) -> None:
    """Write a node's exit summary as JSON.

    :raises BenchError: the file cannot be written (one line naming it).
    """
    from bench.errors import BenchError

    try:
        with open(path, "w") as f:
            json.dump(summary, f, indent=2)
    except OSError as exc:
        raise BenchError(f"{path}: cannot write: {exc.strerror or exc}") from None

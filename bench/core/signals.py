"""Signals that stop a command cleanly instead of killing its process.

:func:`exit_on_sigterm` (installed by the ``bench`` console script) makes SIGTERM raise
:class:`Terminated`, a ``KeyboardInterrupt``, in the main thread: ``finally`` blocks run, so an
output being written through :mod:`bench.core.outputs` is removed, not left as a ``.tmp.*``
file, and whatever a command does on Ctrl-C (a sweep writes the results so far) it does on
SIGTERM too; the exit code is 143 (128 + 15) instead of 130. A node's loop uses :func:`stop_on_signals` instead, which ends the loop
and still writes the node's summary.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterable, Iterator
from typing import Any


class Terminated(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM (:func:`exit_on_sigterm`): handled as Ctrl-C is."""


_terminated = threading.Event()


def _raise_terminated(signum: int, frame: Any) -> None:
    _terminated.set()
    raise Terminated(f"signal {signum}")


def interrupted_exit_code() -> int:
    """The exit code of a command that stopped early on a signal: 143 after SIGTERM, else 130."""
    return 143 if _terminated.is_set() else 130


def exit_on_sigterm() -> None:
    """From now on SIGTERM raises :class:`Terminated` in the main thread (a no-op elsewhere);
    a SIGTERM that was ignored when the process started stays ignored."""
    _terminated.clear()
    try:
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN:
            signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread
        pass


@contextlib.contextmanager
def stop_on_signals(
    stop: threading.Event, signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM)
) -> Iterator[threading.Event]:
    """Within the block, the given signals set ``stop`` instead of killing the process.

    A node's loop then ends cleanly and its summary, recording or stats file is written.
    Outside the main thread (tests calling ``main``) signals cannot be handled; the block
    then runs unchanged.
    """
    old: dict[int, Any] = {}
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

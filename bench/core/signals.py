"""Signals that stop a node cleanly instead of killing its process."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterable, Iterator
from typing import Any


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

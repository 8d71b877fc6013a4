"""Recordings: log readers (one error policy for every format), writers, the recorder, id filters.

:func:`read_log`, :class:`ReadStats`, :func:`check_log_path` (:mod:`bench.recording.reader`)
and :func:`open_writer` (:mod:`bench.recording.writer`) are importable from here; they are
loaded on first use, so importing ``bench.recording.idfilter`` does not import python-can.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from bench.recording.reader import ReadStats, check_log_path, read_log
    from bench.recording.writer import open_writer

__all__ = ["ReadStats", "check_log_path", "open_writer", "read_log"]

_HOME = {"ReadStats": "reader", "check_log_path": "reader", "read_log": "reader", "open_writer": "writer"}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    globals()[name] = value
    return value

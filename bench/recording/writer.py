"""Writing logs: a python-can writer chosen by the file's suffix (the formats :func:`~bench.recording.reader.read_log` reads)."""

from __future__ import annotations

import os
import pathlib
from typing import Any

import can

from bench.core.errors import RecordingError
from bench.recording.reader import READ_SUFFIXES


def open_writer(path: str | os.PathLike, *, max_bytes: int = 0, **kwargs: Any) -> can.Listener:
    """A python-can writer (a :class:`can.Listener`) chosen by ``path``'s suffix.

    :param max_bytes: rotate to a new file when this size [bytes] is reached
        (python-can's :class:`~can.SizedRotatingLogger`, files named ``NAME_TIMESTAMP_#NNN.SFX``); 0 = never.
    :raises RecordingError: unknown suffix, or the file cannot be created.
    """
    p = pathlib.Path(path)
    sfx = [s.lower() for s in p.suffixes]
    fmt = sfx[-2] if sfx[-1:] == [".gz"] and len(sfx) >= 2 else (sfx[-1] if sfx else "")
    if fmt not in READ_SUFFIXES:
        raise RecordingError(
            f"{p}: unknown log format {''.join(p.suffixes) or '(no suffix)'!r} (known: {', '.join(READ_SUFFIXES)})"
        )
    if p.is_dir():
        raise RecordingError(f"{p}: is a directory")
    try:
        if max_bytes:
            return can.SizedRotatingLogger(base_filename=str(p), max_bytes=max_bytes, **kwargs)
        return can.Logger(str(p), **kwargs)
    except ImportError as exc:
        raise RecordingError(f"{p}: cannot write this format: {exc} (pip install 'xev-bench[mf4]')") from None
    except (ValueError, OSError) as exc:
        raise RecordingError(f"{p}: cannot write: {getattr(exc, 'strerror', None) or exc}") from None

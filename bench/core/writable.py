"""Checking, before a command starts its work, that it will be able to write its output.

A command that computes for minutes and then cannot write (``--out /proc/x.csv``, a
read-only folder) should say so at once, in one line.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from bench.core.errors import BenchError


def check_writable(path: str | os.PathLike, *, flag: str = "--out", folder: bool = False) -> Path:
    """Check that file ``path`` (or, with ``folder``, the folder ``path``) can be written.

    Folders that do not exist yet count as writable if the nearest existing one above takes a
    new file (the commands make them). That is probed by creating and removing a temporary
    file, since permission bits say nothing to root or on special filesystems (``/proc``).

    :returns: ``path`` as a :class:`~pathlib.Path`.
    :raises BenchError: ``<flag> <path>: <why>`` (exit 2).
    """
    p = Path(path)
    if folder:
        if p.exists() and not p.is_dir():
            raise BenchError(f"{flag} {p}: is a file, not a folder")
        where = p
    else:
        if p.is_dir():
            raise BenchError(f"{flag} {p}: is a folder, not a file")
        where = p.parent
    where = Path(os.path.abspath(where))
    while not where.exists():
        where = where.parent
    if not where.is_dir():
        raise BenchError(f"{flag} {p}: {where} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".bench-write-check-", dir=where)
    except OSError as exc:
        raise BenchError(f"{flag} {p}: cannot create a file in {where} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
    if not folder and p.exists() and not os.access(p, os.W_OK):
        raise BenchError(f"{flag} {p}: the file is not writable")
    return p

"""Input files are regular files: what every reader checks before it opens one.

Opening a FIFO blocks until a writer comes, a character device (``/dev/zero``) never ends and a
socket cannot be read as a file, so a log reader or a YAML loader given one would hang or fill
memory. :func:`not_a_regular_file` says why a path is no regular file (symlinks followed) without
opening it; each reader raises it as its own :class:`~bench.core.errors.BenchError`.
"""

from __future__ import annotations

import os
import stat

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def not_a_regular_file(path: str | os.PathLike[str]) -> str | None:
    """``"is a FIFO (named pipe), not a regular file"`` (or directory, device, socket) for a path
    that exists and is no regular file; None for a regular file or a path that does not exist
    (the caller's open says so in its own words)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    if stat.S_ISREG(mode):
        return None
    for test, kind in _KINDS:
        if test(mode):
            return f"is {kind}, not a regular file"
    return "is not a regular file"

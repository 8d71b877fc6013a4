"""Input files are regular files: what every reader checks before it opens one.

Opening a FIFO blocks until a writer comes, a character device (``/dev/zero``) never ends and a
socket cannot be read as a file, so a log reader or a YAML loader given one would hang or fill
memory. :func:`not_a_regular_file` says why a path is no regular file (symlinks followed) without
opening it; each reader raises it as its own :class:`~bench.core.errors.BenchError`.
"""

from __future__ import annotations

import functools
import math
import os
import stat
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from bench.core.errors import BenchError, one_line

_P = ParamSpec("_P")
_R = TypeVar("_R")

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


#: The most values a YAML input may hold once its aliases are expanded (the biggest shipped
#: file, a motor map, holds about 10,000), and how deep it may nest.
MAX_YAML_VALUES = 1_000_000
MAX_YAML_DEPTH = 64


def yaml_shape_problem(doc: object) -> str | None:
    """Why a composed (:class:`yaml.Node`) or loaded YAML document cannot be an input, or None.

    Aliases make a document a graph: ten lines of aliases of aliases are 10⁹ values to any code
    that walks it (a "YAML bomb"), and an alias inside its own anchor is a cycle. This walks
    every distinct node once (iteratively: no recursion limit) and counts what the expanded
    tree would hold.
    """
    import yaml

    def kids(x: object) -> list[object] | None:
        if isinstance(x, yaml.MappingNode):
            return [c for kv in x.value for c in kv]
        if isinstance(x, yaml.SequenceNode):
            return list(x.value)
        if isinstance(x, dict):
            return [*x.keys(), *x.values()]
        if isinstance(x, list):
            return list(x)
        return None

    size: dict[int, float] = {}  # expanded size of each container; inf while it is being counted
    stack: list[tuple[object, bool, int]] = [(doc, False, 1)]
    while stack:
        x, counted, depth = stack.pop()
        children = kids(x)
        if children is None:
            continue
        if counted:
            size[id(x)] = 1 + sum(1 if kids(c) is None else size[id(c)] for c in children)
            continue
        if id(x) in size:
            continue
        if depth > MAX_YAML_DEPTH:
            return f"invalid YAML (nested more than {MAX_YAML_DEPTH} levels deep)"
        size[id(x)] = math.inf
        stack.append((x, True, depth))
        stack.extend((c, False, depth + 1) for c in children if kids(c) is not None and id(c) not in size)
    total = size.get(id(doc), 1)
    if total == math.inf:
        return "invalid YAML (an alias refers to a value that contains it)"
    if total > MAX_YAML_VALUES:
        return f"invalid YAML (aliases expand it to more than {MAX_YAML_VALUES:,} values)"
    return None


def yaml_value_problem(exc: Exception) -> str:
    """A value PyYAML parsed but cannot build (an integer of more than 4300 digits, a date such as
    2026-02-30), as the rest of an ``invalid YAML (...)`` message, one line."""
    return "invalid YAML (a value it cannot read: " + " ".join(str(exc).split()) + ")"


def one_line_errors(load: Callable[_P, _R]) -> Callable[_P, _R]:
    """Decorate a loader so any :class:`~bench.core.errors.BenchError` it raises leaves as one
    printable line (:func:`~bench.core.errors.one_line`), whatever a message quotes from the file
    (a key of NUL bytes, a newline inside a string); the error's class is kept."""

    @functools.wraps(load)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        try:
            return load(*args, **kwargs)
        except BenchError as exc:
            text = str(exc)
            if "\n" in text or not text.isprintable():
                raise type(exc)(one_line(text)) from None
            raise

    return wrapper

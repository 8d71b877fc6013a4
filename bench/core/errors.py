"""The bench's exception tree.

Every error a user can cause (a bad file, a bad flag, a missing device) is a
:class:`BenchError`; the CLI prints its message on one line as ``error: ...``
and exits with :attr:`BenchError.exit_code` (2 unless stated), showing the
traceback only with ``--debug``. Messages name the file and the place
(``path:line``, ``path: frame 1234``) wherever the format tells.
"""

from __future__ import annotations


class BenchError(Exception):
    """Base of all bench errors; ``exit_code`` is what the CLI returns."""

    exit_code = 2


class RecordingError(BenchError):
    """A log file is missing, unreadable, of an unknown format, truncated or corrupt."""


class ProfileError(BenchError):
    """A logged-vehicle profile (YAML) is invalid or names a signal its DBC lacks."""


class DatabaseError(BenchError):
    """A DBC file cannot be loaded or lacks a message or signal."""


class DecodeError(BenchError):
    """A frame cannot be decoded (wrong length, bad checksum) where that is fatal."""


class BusError(BenchError):
    """A bus cannot be opened (unknown interface, missing device) or went away."""


class ParameterError(BenchError):
    """A plant, session or table file is invalid; the message names file and key."""


class SessionError(BenchError):
    """A bench session file is invalid, or the session refuses to start (transmit safety)."""


class OutputError(BenchError):
    """An output file would overwrite an input of the same command, or cannot be written."""


def yaml_error_place(path: object, exc: BaseException) -> str:
    """``path:LINE: invalid YAML (problem)`` for a PyYAML error, one line, for any loader's message
    (a character YAML does not allow, e.g. a NUL byte, is named by its code and character offset)."""
    mark = getattr(exc, "problem_mark", None)
    at = f":{mark.line + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None)
    if problem is None and hasattr(exc, "reason") and hasattr(exc, "position"):  # yaml.reader.ReaderError
        char = getattr(exc, "character", None)
        code = f"#x{char:04x}" if isinstance(char, int) else f"#x{ord(char):04x}" if isinstance(char, str) else "?"
        problem = f"unacceptable character {code} at character {exc.position}: {exc.reason}"
    return one_line(f"{path}{at}: invalid YAML ({problem or exc})")


def one_line(text: str) -> str:
    """``text`` as one printable line: whitespace runs (newlines too) become one space and any
    other non-printable character is escaped (``\\x00``), so a binary file's bytes quoted in an
    error (cantools, YAML) cannot garble the terminal."""
    out = " ".join(text.split())
    if out.isprintable():
        return out
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in out)

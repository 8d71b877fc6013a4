"""The output guard: no command writes over one of its inputs, and no output is left half-written.

:func:`check_output` refuses an output path that is an input of the same command: the same file
after :func:`os.path.realpath` (``./`` prefixes, ``..``, symlinks), or for an existing file the
same ``(st_dev, st_ino)`` (hard links). :func:`output_path` and :func:`open_output` write through a
temporary file in the target's folder and rename it into place (:func:`os.replace`) on success; on
an error, Ctrl-C or ``SystemExit`` the temporary file is removed and the old file, if any, is
left as it was. :func:`referenced_files` finds the files a YAML input names (a profile's DBC, a
plant's component files, a session's recording), which are inputs too. :func:`check_writable`
says before a long job starts that its output can be written at all.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import pathlib
import secrets
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import yaml

from bench.core.errors import OutputError
from bench.core.inputs import not_a_regular_file, yaml_shape_problem

_YAML_SUFFIXES = (".yaml", ".yml")
PathLike = str | os.PathLike[str]


@dataclasses.dataclass(frozen=True)
class InputFile:
    """An input file of a command, for the message when an output would overwrite it.

    :param path: the file as the user named it (or as found, for a referenced file).
    :param what: its role: ``recording``, ``vehicle profile``, ``plant file`` …
    :param via: the input file that names this one (a profile's DBC), if any.
    """

    path: pathlib.Path
    what: str
    via: pathlib.Path | None = None

    def describe(self) -> str:
        if self.via is not None:
            return f"{self.path}, named by the {self.what} {self.via}"
        return f"the {self.what} {self.path}"


def input_files(what: str, paths: Iterable[PathLike | None], *, references: bool = False) -> list[InputFile]:
    """``paths`` (None skipped) as :class:`InputFile` s of role ``what``; with ``references``,
    also every file each one names (:func:`referenced_files`)."""
    out = []
    for p in paths:
        if p is None:
            continue
        path = pathlib.Path(p)
        out.append(InputFile(path, what))
        if references:
            try:
                main = path.resolve()
            except OSError:
                continue
            out.extend(InputFile(f, what, via=path) for f in sorted(referenced_files(path) - {main}))
    return out


def referenced_files(path: PathLike, seen: set[pathlib.Path] | None = None) -> set[pathlib.Path]:
    """``path`` (resolved) and, for YAML, every existing file a string in it names, relative to
    it or absolute (recursively); added to ``seen``, which is returned. Unreadable files are
    taken as they are (their own loader reports them)."""
    seen = set() if seen is None else seen
    p = pathlib.Path(path).resolve()
    if p in seen:
        return seen
    seen.add(p)
    if p.suffix.lower() not in _YAML_SUFFIXES or not_a_regular_file(p):
        return seen
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, ValueError, OverflowError, yaml.YAMLError, RecursionError):
        return seen
    if yaml_shape_problem(doc):  # aliases of aliases or a cycle: walked, it would never end
        return seen

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
        elif isinstance(node, str) and 0 < len(node) < 4096 and "\n" not in node:
            cand = pathlib.Path(node)
            cand = cand if cand.is_absolute() else p.parent / cand
            try:
                if cand.is_file():
                    referenced_files(cand, seen)
            except OSError:
                pass

    walk(doc)
    return seen


def _file_id(path: PathLike) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def check_output(flag: str, path: PathLike | None, inputs: Iterable[InputFile]) -> None:
    """Refuse ``path`` (the value of ``flag``) if it is one of ``inputs``.

    :raises OutputError: ``--json x.blf: would overwrite the recording x.blf (an input of this command)``.
    """
    if path is None:
        return
    real = os.path.realpath(path)
    ident = _file_id(path)
    for f in inputs:
        if os.path.realpath(f.path) == real or (ident is not None and _file_id(f.path) == ident):
            raise OutputError(f"{flag} {path}: would overwrite {f.describe()} (an input of this command)")


def check_outputs(outputs: Iterable[tuple[str, PathLike | None]], inputs: Iterable[InputFile]) -> None:
    """:func:`check_output` for every ``(flag, path)`` of ``outputs`` (None paths and ``-``, stdout,
    skipped), and refuse two outputs that name one file (realpath, or an existing file's inode).

    :raises OutputError: ``--csv x.csv and --json x.csv name the same file: give each output its own``.
    """
    ins = list(inputs)
    seen: list[tuple[str, PathLike, str, tuple[int, int] | None]] = []
    for flag, path in outputs:
        check_output(flag, path, ins)
        if path is None or str(path) == "-":
            continue
        real, ident = os.path.realpath(path), _file_id(path)
        for flag0, path0, real0, ident0 in seen:
            if real == real0 or (ident is not None and ident == ident0):
                raise OutputError(f"{flag0} {path0} and {flag} {path} name the same file: give each output its own")
        seen.append((flag, path, real, ident))


def _label(path: PathLike, flag: str | None) -> str:
    return f"{flag} {path}" if flag else str(path)


@contextlib.contextmanager
def output_path(path: PathLike, *, flag: str | None = None) -> Iterator[pathlib.Path]:
    """A temporary path to write ``path``'s new contents to; renamed into place on success.

    The temporary file is in the folder of the file ``path`` resolves to (so a symlink keeps
    pointing at the new file) and ends with the same name (so a writer that picks its format
    by suffix, as matplotlib does, sees the real one). On any exception, Ctrl-C and
    ``SystemExit`` included, it is removed and ``path`` is left as it was. An existing file
    that is not a regular file (``/dev/null``, a FIFO, a terminal) is written directly.

    :param flag: the option that named ``path``, for the error message.
    :raises OutputError: ``path`` is a directory, or cannot be written (one line naming it).
    """
    label = _label(path, flag)
    try:
        st: os.stat_result | None = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"{label}: cannot write: {exc.strerror or exc}") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{label}: is a directory")
    if st is not None and not stat.S_ISREG(st.st_mode):
        try:
            yield pathlib.Path(path)
        except OSError as exc:
            raise OutputError(f"{label}: cannot write: {exc.strerror or exc}") from None
        return
    if st is not None and not os.access(path, os.W_OK):
        raise OutputError(f"{label}: cannot write: Permission denied")  # a read-only file stays so
    target = pathlib.Path(os.path.realpath(path))
    tmp = target.with_name(f".tmp.{secrets.token_hex(4)}.{target.name}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise OutputError(f"{label}: cannot write: {exc.strerror or exc}") from None
    try:
        if st is not None:
            os.fchmod(fd, stat.S_IMODE(st.st_mode))  # replacing a file keeps its permissions
    finally:
        os.close(fd)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except OSError as exc:
        _unlink(tmp)
        raise OutputError(f"{label}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        _unlink(tmp)
        raise


def _unlink(path: pathlib.Path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


@contextlib.contextmanager
def open_output(path: PathLike, mode: str = "w", *, flag: str | None = None, **open_kw: Any) -> Iterator[IO[Any]]:
    """``open(path, mode)`` through :func:`output_path`: the file appears, complete, when the block ends.

    :raises OutputError: as :func:`output_path`.
    """
    with output_path(path, flag=flag) as tmp, open(tmp, mode, **open_kw) as fh:
        yield fh


def write_text_output(path: PathLike, text: str, *, flag: str | None = None) -> None:
    """Write ``text`` to ``path`` through :func:`output_path`.

    :raises OutputError: as :func:`output_path`.
    """
    with open_output(path, "w", flag=flag, encoding="utf-8") as fh:
        fh.write(text)


# A command that computes for minutes and then cannot write (``--out /proc/x.csv``, a read-only
# folder) says so at once, in one line.
def check_writable(path: str | os.PathLike, *, flag: str = "--out", folder: bool = False) -> Path:
    """Check that file ``path`` (or, with ``folder``, the folder ``path``) can be written.

    Folders that do not exist yet count as writable if the nearest existing one above takes a
    new file (the commands make them). That is probed by creating and removing a temporary
    file, since permission bits say nothing to root or on special filesystems (``/proc``).

    :returns: ``path`` as a :class:`~pathlib.Path`.
    :raises OutputError: ``<flag> <path>: <why>`` (exit 2).
    """
    p = Path(path)
    if folder:
        if p.exists() and not p.is_dir():
            raise OutputError(f"{flag} {p}: is a file, not a folder")
        where = p
    else:
        if p.is_dir():
            raise OutputError(f"{flag} {p}: is a folder, not a file")
        where = p.parent
    where = Path(os.path.abspath(where))
    while not where.exists():
        where = where.parent
    if not where.is_dir():
        raise OutputError(f"{flag} {p}: {where} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".bench-write-check-", dir=where)
    except OSError as exc:
        raise OutputError(f"{flag} {p}: cannot create a file in {where} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
    if not folder and p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"{flag} {p}: the file is not writable")
    return p

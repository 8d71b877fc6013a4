"""Reading and writing python-can logs with one error policy for every format.

:func:`read_log` lazily yields :class:`can.Message` from ``.blf .asc .log .trc
.csv .mf4 .db`` (and ``.asc.gz``, ``.log.gz``, ``.blf.gz`` …). python-can's
readers treat bad input three different ways (ASC skips bad lines silently,
candump raises a bare ``ValueError``, BLF raises an empty ``BLFParseError`` or
just stops at a truncated end), so the text formats are parsed here line by line
and BLF's container layer is checked here, with python-can's parsers underneath.

The policy, the same for all formats:

* by default the first bad record raises :class:`~bench.core.errors.RecordingError`
  naming the file and the place (``path:LINE`` for text formats, ``frame N`` —
  1-based, counting the frames before it — and the byte offset for BLF);
* with ``lenient=True`` bad records are skipped and counted in :class:`ReadStats`
  (a corrupt BLF container is skipped whole and reading resumes at the next one);
* a missing file, a directory, an empty file, an unknown suffix, a file without a
  single CAN frame and a truncated file (a BLF whose header size or object count
  disagrees with what was read, a cut gzip stream) raise in both modes, except that
  ``lenient=True`` replays what was readable from a truncated file and sets
  :attr:`ReadStats.truncated`;
* time order: a frame whose timestamp is earlier than the previous frame's is a
  bad record (strict: error; lenient: kept, its timestamp clamped to the previous
  one, counted in :attr:`ReadStats.reordered`). NaN or infinite timestamps are bad.
"""

from __future__ import annotations

import dataclasses
import gzip
import math
import os
import pathlib
import re
import struct
import zlib
from base64 import b64decode
from collections.abc import Iterator
from typing import Any

import can
from can.io import blf as _blf
from can.io.asc import ASC_MESSAGE_REGEX, ASC_TRIGGER_REGEX, ASCReader
from can.io.trc import TRCReader
from can.util import dlc2len

from bench.core.errors import RecordingError

#: Suffixes read_log understands (before an optional ``.gz``).
READ_SUFFIXES = (".asc", ".blf", ".csv", ".db", ".log", ".mf4", ".trc")

#: How many problem descriptions :class:`ReadStats` keeps (the count is exact).
MAX_PROBLEMS = 20


@dataclasses.dataclass
class ReadStats:
    """What :func:`read_log` saw: frames yielded, bad records skipped, and why."""

    frames: int = 0  #: frames yielded
    skipped: int = 0  #: bad records skipped (lenient mode)
    reordered: int = 0  #: frames whose timestamp went backwards (lenient: clamped)
    ignored: int = 0  #: non-frame records the format allows (comments, events, markers)
    truncated: bool = False  #: the file ended early (lenient mode read what it could)
    problems: list[str] = dataclasses.field(default_factory=list)  #: first MAX_PROBLEMS messages

    def note(self, text: str) -> None:
        if len(self.problems) < MAX_PROBLEMS:
            self.problems.append(text)


class _Bad(Exception):
    """A bad record inside a format parser; ``where`` is e.g. ``:12`` or ``: frame 7``."""

    def __init__(self, where: str, what: str, *, fatal: bool = False, truncated: bool = False) -> None:
        super().__init__(what)
        self.where = where
        self.what = what
        self.fatal = fatal
        self.truncated = truncated


def _suffixes(path: pathlib.Path) -> tuple[str, bool]:
    """Return (format suffix, gzipped)."""
    sfx = [s.lower() for s in path.suffixes]
    if sfx and sfx[-1] == ".gz":
        if len(sfx) < 2 or sfx[-2] not in READ_SUFFIXES:
            raise RecordingError(f"{path}: unknown log format {''.join(path.suffixes)!r} (known: {', '.join(READ_SUFFIXES)}, each optionally .gz)")
        if sfx[-2] in (".db", ".mf4"):
            raise RecordingError(f"{path}: {sfx[-2]} logs cannot be read gzipped; decompress it first")
        return sfx[-2], True
    if not sfx or sfx[-1] not in READ_SUFFIXES:
        shown = path.suffix or "(no suffix)"
        raise RecordingError(f"{path}: unknown log format {shown!r} (known: {', '.join(READ_SUFFIXES)}, each optionally .gz)")
    return sfx[-1], False


def check_log_path(path: str | os.PathLike) -> tuple[pathlib.Path, str, bool]:
    """Validate that ``path`` is a readable, non-empty log of a known format.

    :returns: (path, format suffix, gzipped)
    :raises RecordingError: missing, a directory, empty, or unknown suffix.
    """
    p = pathlib.Path(path)
    if p.is_dir():
        raise RecordingError(f"{p}: is a directory, not a log file")
    if not p.exists():
        raise RecordingError(f"{p}: no such file")
    fmt, gz = _suffixes(p)
    try:
        size = p.stat().st_size
        with open(p, "rb"):
            pass
    except OSError as exc:
        raise RecordingError(f"{p}: cannot open: {exc.strerror or exc}") from None
    if size == 0:
        raise RecordingError(f"{p}: empty file")
    return p, fmt, gz


def read_log(path: str | os.PathLike, *, lenient: bool = False, stats: ReadStats | None = None) -> Iterator[can.Message]:
    """Lazily yield every frame of a python-can log, in file order (see module docstring).

    Messages keep python-can's fields: ``timestamp`` (log time [s]), ``channel``
    (0-based for BLF/ASC, as python-can reads them), ``is_rx``, ``is_fd``,
    ``is_extended_id``, ``is_remote_frame``, ``is_error_frame``, ``bitrate_switch``, ``dlc``.

    The path is checked when this is called (missing, directory, empty, suffix);
    the contents as they are read.

    :raises RecordingError: naming the file and the line or frame (see module docstring).
    """
    p, fmt, gz = check_log_path(path)
    st = stats if stats is not None else ReadStats()
    if fmt == ".blf" and not gz and not lenient:
        _probe_blf_header(p)
    return _read(p, fmt, gz, lenient, st)


def _probe_blf_header(p: pathlib.Path) -> None:
    """Fail before the first frame when a BLF header already shows the file is cut short."""
    with open(p, "rb") as f:
        head = f.read(_blf.FILE_HEADER_STRUCT.size)
    if len(head) < _blf.FILE_HEADER_STRUCT.size or head[:4] != b"LOGG":
        return  # reported with its reason when read
    header = _blf.FILE_HEADER_STRUCT.unpack(head)
    size_hdr, count = header[10], header[12]
    actual = p.stat().st_size
    if count == 0 and size_hdr == _blf.FILE_HEADER_SIZE and actual > size_hdr:
        raise RecordingError(
            f"{p}: truncated BLF: its header was never finalised (the logger did not close the file); --lenient replays the readable frames"
        )
    if size_hdr and size_hdr != actual:
        raise RecordingError(f"{p}: truncated BLF: header says {size_hdr} bytes, the file has {actual} (--lenient replays the readable frames)")


def _open(p: pathlib.Path, gz: bool, binary: bool):
    if gz:
        return gzip.open(p, "rb" if binary else "rt", encoding=None if binary else "utf-8", errors=None if binary else "replace")
    return open(p, "rb") if binary else open(p, encoding="utf-8", errors="replace", newline=None)


_PARSERS: dict[str, Any] = {}
_LINE_FORMATS = (".asc", ".log", ".csv", ".trc")


def _read(p: pathlib.Path, fmt: str, gz: bool, lenient: bool, st: ReadStats) -> Iterator[can.Message]:
    parser = _PARSERS[fmt]
    # parsers yield (frame, place): a line number for text formats, else a 1-based frame number
    place = ":{}" if fmt in _LINE_FORMATS else ": frame {}"
    last_ts = -math.inf
    isfinite = math.isfinite
    yielded = 0
    try:
        gen = parser(p, gz, st, lenient)
        while True:
            try:
                for msg, loc in gen:
                    ts = msg.timestamp
                    if not isfinite(ts):
                        raise _Bad(place.format(loc), f"timestamp is {ts}")
                    if ts < last_ts:
                        where = place.format(loc)
                        if not lenient:
                            raise _Bad(where, f"timestamp {ts:.6f} s goes back {last_ts - ts:.6f} s from the previous frame's (pass --lenient to clamp it)")
                        st.reordered += 1
                        st.note(f"{p}{where}: timestamp goes back {last_ts - ts:.6f} s; clamped")
                        msg.timestamp = ts = last_ts
                    last_ts = ts
                    yielded += 1
                    st.frames = yielded
                    yield msg
                break
            except _Bad as bad:
                if bad.truncated:
                    st.truncated = True
                if not lenient or bad.fatal:
                    raise RecordingError(f"{p}{bad.where}: {bad.what}") from None
                # A record-level problem the parser could not resume from by itself
                # (e.g. a NaN timestamp found here): skip it and continue the generator.
                st.skipped += 1
                st.note(f"{p}{bad.where}: {bad.what}")
                if bad.truncated:
                    break
                continue
            except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
                what = f"compressed stream is truncated or corrupt after frame {yielded}: {exc}"
                if not lenient:
                    raise RecordingError(f"{p}: {what}") from None
                st.truncated = True
                st.skipped += 1
                st.note(f"{p}: {what}")
                break
    except RecordingError:
        raise
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{p}: not a text file ({exc.reason}) after frame {yielded}") from None
    except OSError as exc:
        raise RecordingError(f"{p}: read error after frame {yielded}: {exc.strerror or exc}") from None
    if yielded == 0:
        raise RecordingError(f"{p}: contains no CAN frames" + (f" ({st.skipped} bad records skipped)" if st.skipped else ""))


def _emit_bad(st: ReadStats, lenient: bool, p: pathlib.Path, where: str, what: str) -> None:
    """Raise a bad record (strict) or count it (lenient)."""
    if not lenient:
        raise _Bad(where, what)
    st.skipped += 1
    st.note(f"{p}{where}: {what}")


def _check_frame(msg: can.Message) -> str | None:
    """Cheap structural checks python-can's readers do not make; returns a problem or None."""
    if msg.is_error_frame:
        return None
    n = len(msg.data)
    if msg.is_fd:
        if n > 64:
            return f"CAN FD frame with {n} data bytes (max 64)"
    elif n > 8:
        return f"classic CAN frame with {n} data bytes (max 8)"
    if msg.arbitration_id > (0x1FFFFFFF if msg.is_extended_id else 0x7FF):
        kind = "29-bit" if msg.is_extended_id else "11-bit"
        return f"id 0x{msg.arbitration_id:X} does not fit a {kind} identifier"
    return None


# --------------------------------------------------------------------------- BLF


class _CheckedBLFReader(_blf.BLFReader):
    """python-can's BLFReader with its container layer checked (truncation, corruption)."""

    def iter_checked(self, p: pathlib.Path, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
        f = self.file
        base = _blf.OBJ_HEADER_BASE_STRUCT
        frames = 0
        offset = self.header_size
        hdr_finalised = not (self.object_count == 0 and self.file_size_hdr == _blf.FILE_HEADER_SIZE)
        while True:
            data = f.read(base.size)
            if not data:
                break
            if len(data) < base.size:
                raise _Bad(f": byte {offset}", f"truncated BLF: file ends inside an object header after frame {frames}", fatal=not lenient, truncated=True)
            signature, _, _, obj_size, obj_type = base.unpack(data)
            if signature != b"LOBJ" or obj_size < base.size:
                what = f"corrupt BLF: no object at byte {offset} (after frame {frames})"
                if not lenient:
                    raise _Bad("", what)
                st.skipped += 1
                st.note(f"{p}: {what}; resynchronising")
                resumed = self._resync(f, offset + 1)
                if resumed is None:
                    return
                offset = resumed
                continue
            obj_data = f.read(obj_size - base.size)
            if len(obj_data) < obj_size - base.size:
                if lenient and obj_type == _blf.LOG_CONTAINER:
                    yield from self._salvage(obj_data, st, frames, p)
                raise _Bad(
                    "",
                    f"truncated BLF: object at byte {offset} needs {obj_size} bytes, file ends after {base.size + len(obj_data)} (after frame {frames})",
                    fatal=not lenient,
                    truncated=True,
                )
            pad = obj_size % 4
            f.read(pad)
            obj_offset = offset
            offset += obj_size + pad
            if obj_type != _blf.LOG_CONTAINER:
                st.ignored += 1
                continue
            try:
                method, size_uncompressed = _blf.LOG_CONTAINER_STRUCT.unpack_from(obj_data)
                body = obj_data[_blf.LOG_CONTAINER_STRUCT.size :]
                if method == _blf.NO_COMPRESSION:
                    plain = body
                elif method == _blf.ZLIB_DEFLATE:
                    plain = zlib.decompress(body)
                else:
                    raise ValueError(f"unknown compression method {method}")
                if size_uncompressed and len(plain) != size_uncompressed:
                    raise ValueError(f"container holds {len(plain)} bytes, its header says {size_uncompressed}")
                for msg in self._parse_container(plain):
                    frames += 1
                    if len(msg.data) > 8 or msg.arbitration_id > 0x7FF:
                        problem = _check_frame(msg)  # only frames that might be wrong pay for the check
                        if problem:
                            _emit_bad(st, lenient, p, f": frame {frames}", problem)
                            continue
                    yield msg, frames
            except (zlib.error, ValueError, struct.error, _blf.BLFParseError) as exc:
                what = f"corrupt BLF container at byte {obj_offset} (after frame {frames}): {str(exc) or type(exc).__name__}"
                if not lenient:
                    raise _Bad("", what) from None
                st.skipped += 1
                st.note(f"{p}: {what}; container skipped")
                self._tail = b""
        if self._tail:
            raise _Bad("", f"truncated BLF: file ends inside a frame after frame {frames}", fatal=not lenient, truncated=True)
        if not hdr_finalised:
            raise _Bad(
                "",
                f"truncated BLF: its header was never finalised (the logger did not close the file; {frames} frames readable, --lenient replays them)",
                fatal=not lenient,
                truncated=True,
            )
        if self.file_size_hdr and offset != self.file_size_hdr:
            raise _Bad(
                "",
                f"truncated BLF: header says {self.file_size_hdr} bytes, {offset} read (after frame {frames})",
                fatal=not lenient,
                truncated=True,
            )

    def _salvage(self, obj_data: bytes, st: ReadStats, frames: int, p: pathlib.Path) -> Iterator[tuple[can.Message, int]]:
        """Lenient: yield the whole frames of a container the file cut short."""
        try:
            method, _ = _blf.LOG_CONTAINER_STRUCT.unpack_from(obj_data)
            body = obj_data[_blf.LOG_CONTAINER_STRUCT.size :]
            plain = zlib.decompressobj().decompress(body) if method == _blf.ZLIB_DEFLATE else body
            for msg in self._parse_container(plain):
                frames += 1
                if _check_frame(msg) is None:
                    yield msg, frames
        except (zlib.error, struct.error, _blf.BLFParseError):
            pass
        self._tail = b""

    @staticmethod
    def _resync(f, offset: int) -> int | None:
        """Seek to the next b"LOBJ" at or after ``offset``; return its offset or None at EOF."""
        f.seek(offset)
        carry = b""
        pos = offset
        while True:
            chunk = f.read(1 << 16)
            if not chunk:
                return None
            buf = carry + chunk
            i = buf.find(b"LOBJ")
            if i >= 0:
                start = pos - len(carry) + i
                f.seek(start)
                return start
            carry = buf[-3:]
            pos += len(chunk)


def _parse_blf(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    f = _open(p, gz, binary=True)
    try:
        head = f.read(_blf.FILE_HEADER_STRUCT.size)
        if len(head) < _blf.FILE_HEADER_STRUCT.size or head[:4] != b"LOGG":
            what = "file too short for a BLF header" if len(head) < _blf.FILE_HEADER_STRUCT.size else "not a BLF file (no LOGG signature)"
            raise _Bad("", what, fatal=True)
        f.seek(0)
        reader = _CheckedBLFReader(f)
        header = _blf.FILE_HEADER_STRUCT.unpack(head)
        reader.header_size = header[1]
        reader.file_size_hdr = header[10]
        yield from reader.iter_checked(p, st, lenient)
    finally:
        f.close()


_PARSERS[".blf"] = _parse_blf


# --------------------------------------------------------------------------- ASC

_ASC_DATE = re.compile(r"date\s+\w+\s+(?P<datetime_string>.+)", re.IGNORECASE)
_ASC_BASE = re.compile(r"base\s+(?P<base>hex|dec)(?:\s+timestamps\s+(?P<timestamp_format>absolute|relative))?", re.IGNORECASE)
_ASC_EVENTS = re.compile(r"(?P<no_events>no)?\s*internal\s+events\s+logged", re.IGNORECASE)
_ASC_FRAMELIKE = re.compile(r"\d+\.\d+\s+\d+\s+[0-9a-f]+x?(\s|$)", re.IGNORECASE)
_ASC_OTHER = re.compile(r"(//|end\s+triggerblock|\d+\.\d+\s)", re.IGNORECASE)


def _parse_asc(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    # python-can's ASCReader.__iter__ skips every line it cannot parse; this loop
    # classifies each line instead and uses the reader's per-frame parsers.
    f = _open(p, gz, binary=False)
    try:
        r = ASCReader(f)
        for lineno, raw in enumerate(f, 1):
            line = raw.strip()
            if not line:
                continue
            where = f":{lineno}"
            if m := ASC_TRIGGER_REGEX.match(line):
                try:
                    r.start_time = 0.0 if r.relative_timestamp else r._datetime_to_timestamp(m.group("datetime_string"))
                except ValueError as exc:
                    _emit_bad(st, lenient, p, where, f"bad trigger block date: {exc}")
                continue
            if m := _ASC_DATE.match(line):
                try:
                    r.date = m.group("datetime_string")
                    r.start_time = 0.0 if r.relative_timestamp else r._datetime_to_timestamp(r.date)
                except ValueError as exc:
                    _emit_bad(st, lenient, p, where, f"bad date: {exc}")
                continue
            if m := _ASC_BASE.match(line):
                r.base = m.group("base").lower()
                r._converted_base = r._check_base(r.base)
                r.timestamps_format = m.group("timestamp_format") or "absolute"
                continue
            if _ASC_EVENTS.match(line):
                continue
            if not ASC_MESSAGE_REGEX.match(line):
                if _ASC_FRAMELIKE.match(line):
                    _emit_bad(st, lenient, p, where, f"incomplete CAN frame: {line[:60]!r}")
                    continue
                if _ASC_OTHER.match(line):
                    st.ignored += 1  # comment, end of block, or a non-CAN event (statistics, J1939 …)
                    continue
                _emit_bad(st, lenient, p, where, f"not an ASC record: {line[:60]!r}")
                continue
            kwargs: dict[str, Any] = {}
            try:
                ts_s, channel, rest = line.split(None, 2)
                kwargs["timestamp"] = float(ts_s) + r.start_time
                if channel.upper() == "CANFD":
                    kwargs["is_fd"] = True
                    msg = r._process_fd_can_frame(rest, kwargs)
                    want = msg.dlc if not msg.is_remote_frame and not msg.is_error_frame else 0
                else:
                    kwargs["channel"] = int(channel) - 1
                    msg = r._process_classic_can_frame(rest, kwargs)
                    want = 0 if msg.is_remote_frame or msg.is_error_frame else min(8, dlc2len(msg.dlc))
            except (ValueError, IndexError) as exc:
                _emit_bad(st, lenient, p, where, f"bad CAN frame ({exc}): {line[:60]!r}")
                continue
            if len(msg.data) != want:
                _emit_bad(st, lenient, p, where, f"frame says {want} data bytes but has {len(msg.data)}: {line[:60]!r}")
                continue
            problem = _check_frame(msg)
            if problem:
                _emit_bad(st, lenient, p, where, problem)
                continue
            yield msg, lineno
    finally:
        f.close()


_PARSERS[".asc"] = _parse_asc


# --------------------------------------------------------------------------- candump -L (.log)

_CAN_ERR_FLAG = 0x20000000
_CAN_ERR_BUSERROR = 0x00000080


def _candump_frame(temp: str) -> can.Message:
    """One ``(ts) channel id#data [R|T]`` line (python-can's CanutilsLogReader grammar)."""
    parts = temp.split()
    if len(parts) == 4:
        ts_s, channel_s, frame, direction = parts
        if direction.lower() not in ("r", "t"):
            raise ValueError(f"direction {direction!r} is neither R nor T")
        is_rx = direction.lower() == "r"
    elif len(parts) == 3:
        ts_s, channel_s, frame = parts
        is_rx = True
    else:
        raise ValueError("expected '(TIMESTAMP) CHANNEL ID#DATA'")
    if not (ts_s.startswith("(") and ts_s.endswith(")")):
        raise ValueError(f"timestamp {ts_s!r} is not in parentheses")
    ts = float(ts_s[1:-1])
    if "#" not in frame:
        raise ValueError(f"frame {frame!r} has no '#'")
    id_s, data = frame.split("#", 1)
    can_id = int(id_s, 16)
    channel: int | str = int(channel_s) if channel_s.isdigit() else channel_s
    is_fd = brs = esi = False
    if data and data[0] == "#":
        is_fd = True
        fd_flags = int(data[1], 16)
        brs, esi = bool(fd_flags & 0x01), bool(fd_flags & 0x02)
        data = data[2:]
    if data and data[0].lower() == "r":
        dlc = int(data[1:]) if len(data) > 1 else 0
        if can_id & _CAN_ERR_FLAG and can_id & _CAN_ERR_BUSERROR:
            return can.Message(timestamp=ts, is_error_frame=True, channel=channel)
        return can.Message(timestamp=ts, arbitration_id=can_id & 0x1FFFFFFF, is_extended_id=len(id_s) > 3,
                           is_remote_frame=True, is_rx=is_rx, dlc=dlc, channel=channel)
    if len(data) % 2:
        raise ValueError(f"odd number of hex digits in data {data!r}")
    payload = bytes.fromhex(data)
    if can_id & _CAN_ERR_FLAG and can_id & _CAN_ERR_BUSERROR:
        return can.Message(timestamp=ts, is_error_frame=True, channel=channel, data=payload)
    return can.Message(timestamp=ts, arbitration_id=can_id & 0x1FFFFFFF, is_extended_id=len(id_s) > 3,
                       is_fd=is_fd, is_rx=is_rx, bitrate_switch=brs, error_state_indicator=esi,
                       dlc=len(payload), data=payload, channel=channel)


def _parse_candump(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    f = _open(p, gz, binary=False)
    try:
        for lineno, raw in enumerate(f, 1):
            temp = raw.strip()
            if not temp:
                continue
            where = f":{lineno}"
            try:
                msg = _candump_frame(temp)
            except ValueError as exc:
                _emit_bad(st, lenient, p, where, f"bad candump line ({exc}): {temp[:60]!r}")
                continue
            problem = _check_frame(msg)
            if problem:
                _emit_bad(st, lenient, p, where, problem)
                continue
            yield msg, lineno
    finally:
        f.close()


_PARSERS[".log"] = _parse_candump


# --------------------------------------------------------------------------- CSV


def _parse_csv(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    f = _open(p, gz, binary=False)
    try:
        header = f.readline()
        if not header.strip().lower().startswith("timestamp"):
            raise _Bad(":1", "not a python-can CSV log (first line is not the 'timestamp,arbitration_id,...' header)", fatal=True)
        for lineno, raw in enumerate(f, 2):
            line = raw.strip()
            if not line:
                continue
            where = f":{lineno}"
            try:
                ts, arb, ext, rtr, err, dlc, data = line.split(",")
                msg = can.Message(timestamp=float(ts), arbitration_id=int(arb, 16), is_extended_id=ext == "1",
                                  is_remote_frame=rtr == "1", is_error_frame=err == "1", dlc=int(dlc),
                                  data=b64decode(data, validate=True))
            except (ValueError, TypeError) as exc:
                _emit_bad(st, lenient, p, where, f"bad CSV row ({exc}): {line[:60]!r}")
                continue
            problem = _check_frame(msg)
            if problem:
                _emit_bad(st, lenient, p, where, problem)
                continue
            yield msg, lineno
    finally:
        f.close()


_PARSERS[".csv"] = _parse_csv


# --------------------------------------------------------------------------- TRC


class _LineCounter:
    """Iterates a text file counting lines, for readers that take a file object."""

    def __init__(self, f) -> None:
        self.f = f
        self.lineno = 0

    def __iter__(self):
        return self

    def __next__(self) -> str:
        line = next(self.f)
        self.lineno += 1
        return line

    def readline(self) -> str:
        line = self.f.readline()
        if line:
            self.lineno += 1
        return line

    def close(self) -> None:
        self.f.close()


def _parse_trc(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    f = _LineCounter(_open(p, gz, binary=False))
    try:
        r = TRCReader(f)
        try:
            first = r._extract_header()
        except (ValueError, NotImplementedError) as exc:
            raise _Bad(f":{f.lineno}", f"bad TRC header: {exc}", fatal=True) from None

        def lines():
            if first is not None:
                yield f.lineno, first
            for raw in f:
                yield f.lineno, raw

        for lineno, raw in lines():
            temp = raw.strip()
            if not temp or temp.startswith(";"):
                continue
            where = f":{lineno}"
            try:
                msg = r._parse_cols(tuple(temp.split(maxsplit=r._num_columns)))
            except (ValueError, IndexError, KeyError) as exc:
                _emit_bad(st, lenient, p, where, f"bad TRC record ({str(exc) or type(exc).__name__}): {temp[:60]!r}")
                continue
            if msg is None:
                st.ignored += 1
                continue
            if isinstance(msg.channel, int):
                msg.channel -= 1  # TRC numbers buses from 1; python-can's BLF/ASC readers from 0
            problem = _check_frame(msg)
            if problem:
                _emit_bad(st, lenient, p, where, problem)
                continue
            yield msg, lineno
    finally:
        f.close()


_PARSERS[".trc"] = _parse_trc


# --------------------------------------------------------------------------- MF4, SQLite


def _parse_by_reader(reader_factory, p: pathlib.Path, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    try:
        reader = reader_factory()
    except ImportError as exc:
        raise _Bad("", f"cannot read this format: {exc} (pip install 'xev-bench[mf4]')", fatal=True) from None
    except Exception as exc:  # python-can's readers raise whatever their library raises
        raise _Bad("", f"cannot open as {p.suffix} log: {str(exc) or type(exc).__name__}", fatal=True) from None
    frames = 0
    try:
        it = iter(reader)
        while True:
            try:
                msg = next(it)
            except StopIteration:
                break
            except Exception as exc:
                raise _Bad(f": frame {frames + 1}", f"unreadable record: {str(exc) or type(exc).__name__}", fatal=True) from None
            frames += 1
            problem = _check_frame(msg)
            if problem:
                _emit_bad(st, lenient, p, f": frame {frames}", problem)
                continue
            yield msg, frames
    finally:
        try:
            reader.stop()
        except Exception:
            pass


def _parse_mf4(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool):
    def factory():
        from can.io.mf4 import MF4Reader

        return MF4Reader(str(p))

    return _parse_by_reader(factory, p, st, lenient)


def _parse_db(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool):
    def factory():
        import sqlite3

        from can.io.sqlite import SqliteReader

        with open(p, "rb") as fh:
            if fh.read(16) != b"SQLite format 3\x00":
                raise ValueError("not an SQLite database")
        r = SqliteReader(str(p))
        try:
            r._cursor.execute(f"SELECT COUNT(*) FROM {r.table_name}")
        except sqlite3.Error as exc:
            r.stop()
            raise ValueError(f"no python-can 'messages' table ({exc})") from None
        return r

    return _parse_by_reader(factory, p, st, lenient)


_PARSERS[".mf4"] = _parse_mf4
_PARSERS[".db"] = _parse_db


# --------------------------------------------------------------------------- writing


def open_writer(path: str | os.PathLike, *, max_bytes: int = 0, **kwargs: Any) -> can.io.MessageWriter:
    """A python-can writer (a :class:`can.Listener`) chosen by ``path``'s suffix.

    :param max_bytes: rotate to a new file when this size [bytes] is reached
        (python-can's :class:`~can.SizedRotatingLogger`, files named ``NAME_TIMESTAMP_#NNN.SFX``); 0 = never.
    :raises RecordingError: unknown suffix, or the file cannot be created.
    """
    p = pathlib.Path(path)
    sfx = [s.lower() for s in p.suffixes]
    fmt = sfx[-2] if sfx[-1:] == [".gz"] and len(sfx) >= 2 else (sfx[-1] if sfx else "")
    if fmt not in READ_SUFFIXES:
        raise RecordingError(f"{p}: unknown log format {''.join(p.suffixes) or '(no suffix)'!r} (known: {', '.join(READ_SUFFIXES)})")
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

"""BLF (Vector binary logging format): python-can's BLFReader with its container layer checked.

python-can's reader raises an empty ``BLFParseError`` on a corrupt container and just stops
at a truncated end; here every object header, container and the file header's size and
object count are checked (see :mod:`bench.recording.reader` for the policy).
"""

from __future__ import annotations

import pathlib
import struct
import zlib
from collections.abc import Iterator

import can
from can.io import blf as _blf

from bench.core.errors import RecordingError
from bench.recording.reader import ReadStats, _Bad, _check_frame, _emit_bad, _open


def probe_header(p: pathlib.Path) -> None:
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
        raise RecordingError(
            f"{p}: truncated BLF: header says {size_hdr} bytes, the file has {actual} (--lenient replays the readable frames)"
        )


class _CheckedBLFReader(_blf.BLFReader):
    """python-can's BLFReader with its container layer checked (truncation, corruption)."""

    header_size: int  #: from the file header, set by :func:`parse`
    file_size_hdr: int  #: the file's size [bytes] its header states (0: not stated)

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
                raise _Bad(
                    f": byte {offset}",
                    f"truncated BLF: file ends inside an object header after frame {frames}",
                    fatal=not lenient,
                    truncated=True,
                )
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
            raise _Bad(
                "", f"truncated BLF: file ends inside a frame after frame {frames}", fatal=not lenient, truncated=True
            )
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

    def _salvage(
        self, obj_data: bytes, st: ReadStats, frames: int, p: pathlib.Path
    ) -> Iterator[tuple[can.Message, int]]:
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


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of a BLF file, each with its 1-based number; the header, every object and container checked."""
    f = _open(p, gz, binary=True)
    try:
        head = f.read(_blf.FILE_HEADER_STRUCT.size)
        if len(head) < _blf.FILE_HEADER_STRUCT.size or head[:4] != b"LOGG":
            what = (
                "file too short for a BLF header"
                if len(head) < _blf.FILE_HEADER_STRUCT.size
                else "not a BLF file (no LOGG signature)"
            )
            raise _Bad("", what, fatal=True)
        f.seek(0)
        reader = _CheckedBLFReader(f)
        header = _blf.FILE_HEADER_STRUCT.unpack(head)
        reader.header_size = header[1]
        reader.file_size_hdr = header[10]
        yield from reader.iter_checked(p, st, lenient)
    finally:
        f.close()

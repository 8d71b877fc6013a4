"""Regenerate the bad BLF files in this folder from ../replay_multi.blf (deterministic; run from anywhere).

replay_multi.blf holds 2000 CAN_MESSAGE frames (48-byte objects, data[:4] the frame's
index) in 24 zlib containers of 4096 bytes each, so objects continue from one container
into the next. Each case damages one field; a container whose inside is damaged is
written back uncompressed (method 0), so the files do not depend on the zlib build.

    .venv/bin/python tests/data/bad/make_bad_blf.py
"""

from __future__ import annotations

import pathlib
import struct
import zlib

HERE = pathlib.Path(__file__).resolve().parent
SOURCE = HERE.parent / "replay_multi.blf"

BASE = struct.Struct("<4sHHLL")  # signature, header size, header version, object size, object type
CONTAINER = struct.Struct("<H6xL4x")  # compression method, uncompressed size
FILE_HEADER_SIZE_AT = 4  # the file header's header-size field (uint32)
FILE_SIZE_AT = 16  # the file header's file-size field (uint64)
DAMAGED = 2  # the container whose inside is damaged (the third: at byte 1854)


def containers(blf: bytes) -> tuple[bytes, list[bytes]]:
    """(file header, the containers' uncompressed data)."""
    header_size = struct.unpack_from("<L", blf, FILE_HEADER_SIZE_AT)[0]
    out, off = [], header_size
    while off < len(blf):
        _, _, _, size, _ = BASE.unpack_from(blf, off)
        method, _ = CONTAINER.unpack_from(blf, off + BASE.size)
        body = blf[off + BASE.size + CONTAINER.size : off + size]
        out.append(zlib.decompress(body) if method == 2 else body)
        off += size + size % 4
    return blf[:header_size], out


def assemble(header: bytes, plain: list[bytes], originals: list[bytes], version: int = 1) -> bytes:
    """A BLF of these containers: unchanged ones copied, changed ones uncompressed; the file size set."""
    parts = [bytearray(header)]
    for i, data in enumerate(plain):
        if i < len(originals) and data is originals[i]:
            parts.append(bytearray(_raw[i]))
            continue
        obj = BASE.pack(b"LOBJ", BASE.size, version if i == DAMAGED else 1, 0, 10) + CONTAINER.pack(0, len(data)) + data
        obj = bytearray(obj)
        struct.pack_into("<L", obj, 8, len(obj))
        parts.append(obj + b"\0" * (len(obj) % 4))
    out = bytearray(b"".join(parts))
    struct.pack_into("<Q", out, FILE_SIZE_AT, len(out))
    return bytes(out)


def first_whole_object(data: bytes, stream_start: int, size: int = 48) -> int:
    """Offset in ``data`` of the first fixed-size object that starts inside it."""
    return -stream_start % size


_blf = SOURCE.read_bytes()
_header, _plain = containers(_blf)
_raw: list[bytes] = []
_off = len(_header)
while _off < len(_blf):
    _size = BASE.unpack_from(_blf, _off)[3]
    _raw.append(_blf[_off : _off + _size + _size % 4])
    _off += _size + _size % 4


def inner_case(size: int | None = None, version: int | None = None) -> bytes:
    """The file with one object of container DAMAGED given this size and/or header version."""
    plain = list(_plain)
    data = bytearray(plain[DAMAGED])
    at = first_whole_object(data, sum(len(c) for c in plain[:DAMAGED]))
    if size is not None:
        struct.pack_into("<L", data, at + 8, size)
    if version is not None:
        struct.pack_into("<H", data, at + 6, version)
    plain[DAMAGED] = bytes(data)
    return assemble(_header, plain, _plain)


def patched(at: int, fmt: str, value: int) -> bytes:
    """The file with one header field set."""
    out = bytearray(_blf)
    struct.pack_into(fmt, out, at, value)
    return bytes(out)


def container_offset(i: int) -> int:
    return len(_header) + sum(len(r) for r in _raw[:i])


CASES = {
    # python-can loops forever on it (the object never advances)
    "blf_obj_size_zero.blf": inner_case(size=0),
    # python-can logs "Unknown object header version" per object and skips it
    "blf_unknown_header_version.blf": inner_case(version=7),
    # both: python-can logs that warning forever
    "blf_unknown_version_size_zero.blf": inner_case(size=0, version=7),
    # smaller than its header: python-can reads its header and frame out of the next objects
    "blf_obj_size_short.blf": inner_case(size=20),
    # python-can carries every later container as this object's tail and yields nothing more
    "blf_obj_size_huge.blf": inner_case(size=0xFFFFFFFF),
    # python-can reads the whole file as the header and finds no object
    "blf_header_size_zero.blf": patched(FILE_HEADER_SIZE_AT, "<L", 0),
    "blf_header_size_huge.blf": patched(FILE_HEADER_SIZE_AT, "<L", 0x7FFFFFFF),
    # a container that says it runs 4 GB past the end of a file whose header says it is whole
    "blf_container_size_huge.blf": patched(container_offset(DAMAGED) + 8, "<L", 0xFFFFFFF0),
    "blf_container_header_version.blf": patched(container_offset(DAMAGED) + 6, "<H", 9),
    # a container whose zlib data inflates to more than its header says (a zlib bomb stops there)
    "blf_container_uncompressed_size.blf": patched(container_offset(DAMAGED) + BASE.size + 8, "<L", 100),
}


def main() -> None:
    for name, data in CASES.items():
        (HERE / name).write_bytes(data)
        print(f"{name}: {len(data)} bytes")


if __name__ == "__main__":
    main()

"""ASAM MDF4 (``.mf4``): python-can's MF4Reader, imported on first use (it needs asammdf, the extra ``mf4``)."""

from __future__ import annotations

import pathlib
from collections.abc import Iterator

import can

from bench.recording.reader import ReadStats, _parse_by_reader


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of an MF4 file, each with its 1-based number."""

    def factory():
        from can.io.mf4 import MF4Reader

        return MF4Reader(str(p))

    return _parse_by_reader(factory, p, st, lenient)

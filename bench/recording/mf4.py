"""ASAM MDF4 (``.mf4``): python-can's MF4Reader, imported on first use (it needs asammdf, the extra ``mf4``).

asammdf reads a data group at a time, so a record it cannot read ends the read in both modes
(there is no next record to resume at); every frame it gives is checked like any other format's.
"""

from __future__ import annotations

import pathlib
from collections.abc import Iterator

import can

from bench.recording.reader import ReadStats, _Bad, _frame_ok

#: how a place in this format is written after the path (a frame's 1-based number)
PLACE = ": frame {}"


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of an MF4 file, each with its 1-based number."""
    try:
        from can.io.mf4 import MF4Reader

        reader = MF4Reader(str(p))
    except ImportError as exc:
        raise _Bad("", f"cannot read this format: {exc} (pip install 'xev-bench[mf4]')", fatal=True) from None
    except Exception as exc:  # asammdf raises whatever its parser meets
        raise _Bad("", f"cannot open as .mf4 log: {str(exc) or type(exc).__name__}", fatal=True) from None
    frames = 0
    try:
        it = iter(reader)
        while True:
            try:
                msg = next(it)
            except StopIteration:
                break
            except Exception as exc:
                raise _Bad(
                    f": frame {frames + 1}", f"unreadable record: {str(exc) or type(exc).__name__}", fatal=True
                ) from None
            frames += 1
            if _frame_ok(msg, st, lenient, p, f": frame {frames}"):
                yield msg, frames
    finally:
        try:
            reader.stop()
        except Exception:
            pass

"""ASC (Vector ASCII log): every line classified, python-can's ASCReader parsing the frames.

python-can's ``ASCReader.__iter__`` skips every line it cannot parse; here a line is a
frame, a header/comment/non-CAN event (counted as ignored) or a bad record.
"""

from __future__ import annotations

import pathlib
import re
from collections.abc import Iterator
from typing import Any

import can
from can.io.asc import ASC_MESSAGE_REGEX, ASC_TRIGGER_REGEX, ASCReader
from can.util import dlc2len

from bench.recording.reader import DATA_LENGTH, UNPARSABLE, ReadStats, _emit_bad, _frame_ok, _open, _text_lines

#: how a place in this format is written after the path
PLACE = ":{}"

_ASC_DATE = re.compile(r"date\s+\w+\s+(?P<datetime_string>.+)", re.IGNORECASE)
_ASC_BASE = re.compile(
    r"base\s+(?P<base>hex|dec)(?:\s+timestamps\s+(?P<timestamp_format>absolute|relative))?", re.IGNORECASE
)
_ASC_EVENTS = re.compile(r"(?P<no_events>no)?\s*internal\s+events\s+logged", re.IGNORECASE)
_ASC_FRAMELIKE = re.compile(r"\d+\.\d+\s+\d+\s+[0-9a-f]+x?(\s|$)", re.IGNORECASE)
_ASC_OTHER = re.compile(r"(//|end\s+triggerblock|\d+\.\d+\s)", re.IGNORECASE)


def _classic_data_bytes(rest: str, base: int) -> int:
    """How many data bytes a classic frame's line gives (``ID DIR d DLC B0 B1 ...``, then optional
    ``Length = ...`` fields): the byte tokens after the DLC, up to the first one that is no byte."""
    n = 0
    for tok in rest.split()[4:]:
        if len(tok) > (2 if base == 16 else 3):
            break
        try:
            if not 0 <= int(tok, base) <= 255:
                break
        except ValueError:
            break
        n += 1
    return n


def parse(p: pathlib.Path, gz: bool, st: ReadStats, lenient: bool) -> Iterator[tuple[can.Message, int]]:
    """Frames of an ASC file, each with its line number."""
    # python-can's ASCReader.__iter__ skips every line it cannot parse; this loop
    # classifies each line instead and uses the reader's per-frame parsers.
    f = _open(p, gz, binary=False)
    try:
        r = ASCReader(f)
        for lineno, raw in _text_lines(f, p, st, lenient):
            line = raw.strip()
            if not line:
                continue
            where = f":{lineno}"
            if m := ASC_TRIGGER_REGEX.match(line):
                try:
                    r.start_time = 0.0 if r.relative_timestamp else r._datetime_to_timestamp(m.group("datetime_string"))
                except (ValueError, OverflowError) as exc:
                    _emit_bad(st, lenient, p, where, f"bad trigger block date: {exc}", UNPARSABLE)
                continue
            if m := _ASC_DATE.match(line):
                try:
                    r.date = m.group("datetime_string")
                    r.start_time = 0.0 if r.relative_timestamp else r._datetime_to_timestamp(r.date)
                except (ValueError, OverflowError) as exc:
                    _emit_bad(st, lenient, p, where, f"bad date: {exc}", UNPARSABLE)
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
                    _emit_bad(st, lenient, p, where, f"incomplete CAN frame: {line[:60]!r}", UNPARSABLE)
                    continue
                if _ASC_OTHER.match(line):
                    st.ignored += 1  # comment, end of block, or a non-CAN event (statistics, J1939 …)
                    continue
                _emit_bad(st, lenient, p, where, f"not an ASC record: {line[:60]!r}", UNPARSABLE)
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
                    # python-can keeps the first min(8, DLC) bytes and drops the rest silently
                    given = want if want == 0 else _classic_data_bytes(rest, r._converted_base)
                    if given > 8:
                        _emit_bad(
                            st,
                            lenient,
                            p,
                            where,
                            f"classic CAN frame with {given} data bytes (max 8): {line[:60]!r}",
                            DATA_LENGTH,
                        )
                        continue
                    if given > want:
                        _emit_bad(
                            st,
                            lenient,
                            p,
                            where,
                            f"frame says {want} data bytes but has {given}: {line[:60]!r}",
                            DATA_LENGTH,
                        )
                        continue
            except (ValueError, IndexError, OverflowError) as exc:
                _emit_bad(st, lenient, p, where, f"bad CAN frame ({exc}): {line[:60]!r}", UNPARSABLE)
                continue
            if len(msg.data) != want:
                _emit_bad(
                    st,
                    lenient,
                    p,
                    where,
                    f"frame says {want} data bytes but has {len(msg.data)}: {line[:60]!r}",
                    DATA_LENGTH,
                )
                continue
            if _frame_ok(msg, st, lenient, p, where):
                yield msg, lineno
    finally:
        f.close()

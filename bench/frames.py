"""Codec for the bench's own frames (``dbc/bench.dbc``): alive counter and CRC-8.

Every bench frame is 8 bytes; byte 7 is ``Checksum`` = CRC-8 SAE J1850
(:func:`bench.crc.crc8_sae_j1850`) over bytes 0..6 in bus order, and
``AliveCounter`` (4 bits) counts +1 mod 16 per transmitted frame of that message.
:class:`BenchCodec` fills both on encode and checks length and CRC on decode;
:class:`CounterChecker` follows the counters of received frames and reports
stuck (repeated) and skipped counters.

    codec = BenchCodec()
    msg = codec.encode("BENCH_FEXT", {"FExt": 480.0, "TExt": 147.2, "VehSpdRef": 70.0,
                                      "FExtValid": 1, "StaleMask": 0})
    name, values = codec.decode(msg)
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import can
import cantools

from bench.crc import crc8_sae_j1850
from bench.errors import DatabaseError, DecodeError

#: The bench's database, shipped in the repository's ``dbc/`` folder.
BENCH_DBC_PATH = Path(__file__).resolve().parent.parent / "dbc" / "bench.dbc"
#: Identifier range reserved for bench frames (inclusive).
BENCH_ID_RANGE = (0x6A0, 0x6BF)

COUNTER_SIGNAL = "AliveCounter"
CHECKSUM_SIGNAL = "Checksum"
COUNTER_MODULO = 16


def load_bench_db(path: str | Path | None = None) -> cantools.database.Database:
    """Load ``dbc/bench.dbc`` (or ``path``) strictly; raises DatabaseError naming the file."""
    p = Path(path) if path is not None else BENCH_DBC_PATH
    try:
        return cantools.database.load_file(str(p), database_format="dbc", strict=True)
    except FileNotFoundError:
        raise DatabaseError(f"{p}: no such file") from None
    except Exception as exc:  # cantools raises several parse error types
        raise DatabaseError(f"{p}: {exc}") from None


@dataclass
class _Layout:
    message: object  # cantools Message
    signals: tuple
    limits: dict
    checksum_byte: int
    counter: int = 0


class BenchCodec:
    """Encode/decode bench frames with alive counter and checksum.

    ``db`` is a cantools database whose every message has an 8-bit byte-aligned
    ``Checksum`` and a 4-bit ``AliveCounter`` (the default is ``dbc/bench.dbc``).
    Raises DatabaseError when a message lacks them.
    """

    def __init__(self, db: cantools.database.Database | None = None):
        self.db = db if db is not None else load_bench_db()
        self._by_name: dict[str, _Layout] = {}
        self._by_id: dict[int, _Layout] = {}
        for m in self.db.messages:
            sigs = {s.name: s for s in m.signals}
            cs, ac = sigs.get(CHECKSUM_SIGNAL), sigs.get(COUNTER_SIGNAL)
            if cs is None or ac is None:
                raise DatabaseError(f"{m.name} (0x{m.frame_id:03X}): bench frames need signals "
                                    f"{COUNTER_SIGNAL} and {CHECKSUM_SIGNAL}")
            if cs.length != 8 or cs.byte_order != "little_endian" or cs.start % 8:
                raise DatabaseError(f"{m.name} (0x{m.frame_id:03X}): {CHECKSUM_SIGNAL} must be one whole byte")
            if ac.length != 4:
                raise DatabaseError(f"{m.name} (0x{m.frame_id:03X}): {COUNTER_SIGNAL} must be 4 bits")
            limits = {s.name: (s.minimum, s.maximum) for s in m.signals}
            lay = _Layout(m, tuple(s.name for s in m.signals), limits, cs.start // 8)
            self._by_name[m.name] = lay
            self._by_id[m.frame_id] = lay

    def frame_id(self, msg_name: str) -> int:
        """Identifier of ``msg_name``; raises DecodeError for an unknown name."""
        return self._layout(msg_name).message.frame_id

    def knows(self, frame_id: int) -> bool:
        """True when ``frame_id`` is a bench frame of this database."""
        return frame_id in self._by_id

    def _layout(self, msg_name: str) -> _Layout:
        try:
            return self._by_name[msg_name]
        except KeyError:
            raise DecodeError(f"unknown bench message {msg_name!r}; known: {', '.join(sorted(self._by_name))}") from None

    def encode(self, msg_name: str, values: Mapping[str, float], counter: int | None = None,
               timestamp: float = 0.0, channel=None) -> can.Message:
        """Encode ``values`` into a frame, filling AliveCounter and Checksum.

        Values outside a signal's [min, max] saturate (the DBC documents every field
        as saturating). ``counter=None`` uses and advances this codec's own counter for
        the message. Raises DecodeError on an unknown message, a missing signal or NaN.
        """
        lay = self._layout(msg_name)
        if counter is None:
            counter = lay.counter
            lay.counter = (counter + 1) % COUNTER_MODULO
        data = {}
        for name in lay.signals:
            if name == CHECKSUM_SIGNAL:
                data[name] = 0
                continue
            if name == COUNTER_SIGNAL:
                data[name] = int(counter) % COUNTER_MODULO
                continue
            try:
                v = values[name]
            except KeyError:
                raise DecodeError(f"{msg_name}: missing signal {name!r}") from None
            v = float(v)
            if math.isnan(v):
                raise DecodeError(f"{msg_name}: signal {name!r} is NaN")
            lo, hi = lay.limits[name]
            if lo is not None and v < lo:
                v = lo
            elif hi is not None and v > hi:
                v = hi
            data[name] = v
        payload = bytearray(lay.message.encode(data, scaling=True, padding=False, strict=True))
        i = lay.checksum_byte
        payload[i] = crc8_sae_j1850(payload[:i] + payload[i + 1:])
        return can.Message(arbitration_id=lay.message.frame_id, data=payload, is_extended_id=False,
                           dlc=len(payload), timestamp=timestamp, channel=channel)

    def decode(self, msg: can.Message, where: str = "") -> tuple[str, dict[str, float]]:
        """Decode a bench frame to (message name, {signal: value}) after checking it.

        Value-table signals decode to their integers. Raises DecodeError naming the id
        (hex) and ``where`` (e.g. a file and frame index) on an unknown id, a wrong
        length or a checksum mismatch.
        """
        lay = self._by_id.get(msg.arbitration_id)
        at = f"{where}: " if where else ""
        if lay is None or msg.is_extended_id:
            kind = "29-bit " if msg.is_extended_id else ""
            raise DecodeError(f"{at}unknown bench frame id {kind}0x{msg.arbitration_id:03X}")
        m = lay.message
        data = bytes(msg.data)
        if len(data) != m.length:
            raise DecodeError(f"{at}frame 0x{m.frame_id:03X} ({m.name}): length {len(data)}, expected {m.length}")
        i = lay.checksum_byte
        want = crc8_sae_j1850(data[:i] + data[i + 1:])
        if data[i] != want:
            raise DecodeError(f"{at}frame 0x{m.frame_id:03X} ({m.name}): checksum 0x{data[i]:02X}, expected 0x{want:02X}")
        return m.name, m.decode(data, decode_choices=False, scaling=True)


class CounterStatus(enum.Enum):
    FIRST = "first"      # first frame seen of this message
    OK = "ok"            # counter advanced by exactly one
    STUCK = "stuck"      # same counter as the previous frame
    SKIPPED = "skipped"  # counter jumped (frames lost, or a sender restarted)


@dataclass
class CounterChecker:
    """Follow alive counters per message name; counts stuck and skipped frames."""

    modulo: int = COUNTER_MODULO
    last: dict[str, int] = field(default_factory=dict)
    stuck: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)

    def check(self, msg_name: str, counter: int) -> CounterStatus:
        """Record ``counter`` for ``msg_name`` and classify it against the previous one."""
        counter = int(counter) % self.modulo
        prev = self.last.get(msg_name)
        self.last[msg_name] = counter
        if prev is None:
            return CounterStatus.FIRST
        step = (counter - prev) % self.modulo
        if step == 1:
            return CounterStatus.OK
        if step == 0:
            self.stuck[msg_name] = self.stuck.get(msg_name, 0) + 1
            return CounterStatus.STUCK
        self.skipped[msg_name] = self.skipped.get(msg_name, 0) + 1
        return CounterStatus.SKIPPED

    def reset(self, msg_name: str | None = None) -> None:
        """Forget the last counter of ``msg_name`` (or of all messages)."""
        if msg_name is None:
            self.last.clear()
        else:
            self.last.pop(msg_name, None)

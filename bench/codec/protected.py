"""Encode and check protected frames: alive counter and checksum as the DBC defines them.

A message is *protected* when its DBC gives it a checksum signal (``Checksum``) and/or an
alive-counter signal (``AliveCounter``). The checksum algorithm is the message attribute
``ChecksumAlgorithm``:

* ``CRC8_SAE_J1850`` (the default, and the bench's own frames): CRC-8 SAE J1850
  (:func:`bench.codec.crc.crc8_sae_j1850`) over every payload byte except the checksum byte,
  in bus order.
* ``AUTOSAR_E2E_P2``: AUTOSAR E2E profile 2 through ``cantools.autosar``: CRC-8H2F over
  bytes 1..n-1 and one data-ID byte, the data ID being entry *counter* of the message's
  16-entry ``E2EDataIDList`` attribute; checksum in byte 0, counter in the low nibble of byte 1.

Everything is checked once at load (:class:`ProtectedMessage` raises
:class:`~bench.core.errors.DatabaseError` naming the file and message); per frame nothing raises.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import can
import cantools
from cantools.autosar import compute_profile2_crc

from bench.codec.crc import crc8_sae_j1850
from bench.core.errors import DatabaseError

ALGORITHMS = ("CRC8_SAE_J1850", "AUTOSAR_E2E_P2")

# problems a frame can have, as reported by ProtectedMessage.check()
LENGTH = "length"
CHECKSUM = "checksum"
RANGE = "range"


def load_dbc(path: str | pathlib.Path) -> cantools.database.can.Database:
    """Load a DBC file; :raises DatabaseError: missing or unparsable (names the file)."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise DatabaseError(f"{p}: DBC file not found")
    try:
        return cantools.database.load_file(str(p), strict=True)
    except Exception as exc:  # cantools raises several types; all mean "bad file"
        raise DatabaseError(f"{p}: cannot load DBC: {exc}") from None


def _attr(msg: cantools.database.can.Message, name: str, default=None):
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    a = attrs.get(name)
    return default if a is None or a.value in (None, "") else a.value


@dataclasses.dataclass(frozen=True)
class Decoded:
    """A checked frame: physical values (None when the frame is unusable) and its problems."""

    values: dict[str, float] | None
    counter: int | None
    problems: tuple[str, ...]


class ProtectedMessage:
    """One DBC message with its counter/checksum rules and the signal ranges to check.

    :param msg: the cantools message.
    :param source: file name for error messages.
    :raises DatabaseError: unknown algorithm, checksum signal not a whole byte, a bad data-ID list.
    """

    def __init__(self, msg: cantools.database.can.Message, source: str = "<dbc>") -> None:
        self.msg = msg
        self.name = msg.name
        self.frame_id = msg.frame_id
        self.length = msg.length
        self.is_extended = msg.is_extended_frame
        where = f"{source}: message {msg.name}"
        cycle = msg.cycle_time
        self.cycle_s: float | None = cycle / 1000.0 if cycle else None
        names = {s.name: s for s in msg.signals}
        cs = names.get(_attr(msg, "ChecksumSignal", "Checksum"))
        ac = names.get(_attr(msg, "AliveCounterSignal", "AliveCounter"))
        self.checksum_signal = cs.name if cs else None
        self.counter_signal = ac.name if ac else None
        self.counter_modulo = 2**ac.length if ac else 0
        self.algorithm = _attr(msg, "ChecksumAlgorithm", "CRC8_SAE_J1850") if cs else None
        if cs is not None:
            if self.algorithm not in ALGORITHMS:
                raise DatabaseError(f"{where}: ChecksumAlgorithm {self.algorithm!r} unknown (known: {', '.join(ALGORITHMS)})")
            if cs.length != 8 or cs.start % 8 or cs.byte_order != "little_endian":
                raise DatabaseError(f"{where}: checksum signal {cs.name} must be one whole byte (start a multiple of 8, length 8)")
            self._cs_byte = cs.start // 8
        self.data_ids: tuple[int, ...] = ()
        if self.algorithm == "AUTOSAR_E2E_P2":
            raw = _attr(msg, "E2EDataIDList", "")
            try:
                ids = tuple(int(x.strip(), 0) for x in str(raw).split(",") if x.strip())
            except ValueError:
                ids = ()
            if len(ids) != 16 or not all(0 <= i <= 255 for i in ids):
                raise DatabaseError(f"{where}: AUTOSAR_E2E_P2 needs E2EDataIDList with 16 byte values, got {raw!r}")
            if self._cs_byte != 0 or ac is None or ac.start != 8 or ac.length != 4:
                raise DatabaseError(f"{where}: AUTOSAR_E2E_P2 needs Checksum in byte 0 and a 4-bit AliveCounter at bit 8")
            self.data_ids = ids
        skip = {self.checksum_signal, self.counter_signal}
        # (name, min, max) of every signal the DBC gives a real range
        self.ranges = tuple(
            (s.name, float(s.minimum), float(s.maximum))
            for s in msg.signals
            if s.name not in skip and s.minimum is not None and s.maximum is not None and s.minimum < s.maximum
        )
        self.data_signals = tuple(s.name for s in msg.signals if s.name not in skip)

    # -- checksum ---------------------------------------------------------------------------
    def checksum(self, data: bytes | bytearray, counter: int = 0) -> int:
        """The checksum the frame ``data`` should carry (its checksum byte is ignored)."""
        if self.algorithm == "AUTOSAR_E2E_P2":
            return int(compute_profile2_crc(bytes(data), self.data_ids[counter & 0xF]))
        b = self._cs_byte
        return crc8_sae_j1850(bytes(data[:b]) + bytes(data[b + 1 :]))

    def encode(self, values: dict[str, float], counter: int = 0, *, corrupt_checksum: bool = False) -> can.Message:
        """A frame with ``values`` (physical; not range-checked), ``counter`` and a correct checksum.

        ``corrupt_checksum`` inverts the checksum byte (fault injection).
        """
        full = {n: 0 for n in self.data_signals}
        full.update(values)
        if self.counter_signal:
            full[self.counter_signal] = counter % self.counter_modulo
        if self.checksum_signal:
            full[self.checksum_signal] = 0
        data = bytearray(self.msg.encode(full, scaling=True, strict=False))
        if self.checksum_signal:
            c = self.checksum(data, counter)
            data[self._cs_byte] = (c ^ 0xFF) if corrupt_checksum else c
        return can.Message(arbitration_id=self.frame_id, is_extended_id=self.is_extended, data=data)

    def check(self, data: bytes | bytearray) -> Decoded:
        """Decode and check a frame's payload: length, checksum, signal ranges (never raises)."""
        if len(data) != self.length:
            return Decoded(None, None, (LENGTH,))
        try:
            vals = self.msg.decode(bytes(data), decode_choices=False, scaling=True)
        except Exception:
            return Decoded(None, None, (LENGTH,))
        counter = int(vals[self.counter_signal]) if self.counter_signal else None
        problems = []
        if self.checksum_signal and data[self._cs_byte] != self.checksum(data, counter or 0):
            problems.append(CHECKSUM)
        for name, lo, hi in self.ranges:
            v = vals[name]
            if not (lo <= v <= hi) or (isinstance(v, float) and math.isnan(v)):
                problems.append(RANGE)
                break
        if problems:
            return Decoded(None, counter, tuple(problems))
        return Decoded({k: float(v) for k, v in vals.items()}, counter, ())

    def raw_out_of_range(self, signal: str) -> float:
        """A physical value of ``signal`` that encodes but lies outside its DBC range."""
        s = self.msg.get_signal_by_name(signal)
        if s.is_signed:
            raw_max = 2 ** (s.length - 1) - 1
        else:
            raw_max = 2**s.length - 1
        phys_max = raw_max * s.scale + s.offset
        if s.maximum is not None and phys_max > s.maximum:
            return phys_max
        raw_min = -(2 ** (s.length - 1)) if s.is_signed else 0
        phys_min = raw_min * s.scale + s.offset
        if s.minimum is not None and phys_min < s.minimum:
            return phys_min
        raise DatabaseError(f"message {self.name}: signal {signal} has no raw value outside its range")


class ProtectedDatabase:
    """A DBC's messages as :class:`ProtectedMessage`, by name and by id.

    :raises DatabaseError: the file cannot be loaded or a message's protection is malformed.
    """

    def __init__(self, path: str | pathlib.Path) -> None:
        self.path = pathlib.Path(path)
        self.db = load_dbc(self.path)
        self.by_name = {m.name: ProtectedMessage(m, str(self.path)) for m in self.db.messages}
        self.by_id = {pm.frame_id: pm for pm in self.by_name.values()}

    def __getitem__(self, name: str) -> ProtectedMessage:
        try:
            return self.by_name[name]
        except KeyError:
            known = ", ".join(sorted(self.by_name))
            raise DatabaseError(f"{self.path}: no message {name!r} (known: {known})") from None

    def sent_by(self, node: str) -> list[ProtectedMessage]:
        """Messages whose DBC sender is ``node``."""
        return [pm for pm in self.by_name.values() if node in pm.msg.senders]

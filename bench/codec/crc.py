"""CRC-8 SAE J1850, the checksum of every bench frame.

Parameters (Rocksoft model, as catalogued by reveng as ``CRC-8/SAE-J1850``):
width 8, poly 0x1D, init 0xFF, refin/refout false, xorout 0xFF; check value of
ASCII ``"123456789"`` is 0x4B. AUTOSAR's ``Crc_CalculateCRC8`` is the same CRC.
"""

from __future__ import annotations

POLY = 0x1D
INIT = 0xFF
XOROUT = 0xFF


def _make_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_TABLE = _make_table(POLY)
#: The 256-entry lookup table (MSB first): ``crc = TABLE[crc ^ byte]`` per byte, for inlined loops.
TABLE = _TABLE


def crc8_sae_j1850(data: bytes | bytearray | memoryview, init: int = INIT, xorout: int = XOROUT) -> int:
    """CRC-8 SAE J1850 of ``data`` (0..255); ``init``/``xorout`` overridable for the zero variant."""
    crc = init
    table = _TABLE
    for b in bytes(data):
        crc = table[crc ^ b]
    return crc ^ xorout

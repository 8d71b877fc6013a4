"""CRC-8 SAE J1850 against published check values; the bench frame codec."""

from __future__ import annotations

import math

import can
import pytest

from bench.codec.crc import crc8_sae_j1850
from bench.codec.frames import BenchCodec
from bench.codec.protected import CounterChecker, CounterStatus
from bench.core.errors import DecodeError


@pytest.mark.parametrize(
    "data,crc",
    [
        (b"123456789", 0x4B),  # reveng catalogue CRC-8/SAE-J1850 check value
        # AUTOSAR SWS CRC Library, 8-bit SAE J1850 test vectors
        (bytes.fromhex("00000000"), 0x59),
        (bytes.fromhex("F20183"), 0x37),
        (bytes.fromhex("0FAA0055"), 0x79),
        (bytes.fromhex("00FF5511"), 0xB8),
        (bytes.fromhex("332255AABBCCDDEEFF"), 0xCB),
        (bytes.fromhex("926B55"), 0x8C),
        (bytes.fromhex("FFFFFFFF"), 0x74),
    ],
)
def test_crc8_sae_j1850_check_values(data, crc):
    assert crc8_sae_j1850(data) == crc


def test_crc8_zero_variant_is_gsm_a():
    assert crc8_sae_j1850(b"123456789", init=0, xorout=0) == 0x37  # CRC-8/GSM-A


@pytest.fixture(scope="module")
def codec():
    return BenchCodec()


FEXT = {"FExt": 480.5, "TExt": 147.2, "VehSpdRef": 70.31, "FExtValid": 1, "StaleMask": 0b0100}


def test_encode_decode_round_trip_all_messages(codec):
    for m in codec.db.messages:
        values = {s.name: (s.minimum + s.maximum) / 2 for s in m.signals}
        msg = codec.encode(m.name, values)
        assert isinstance(msg, can.Message) and msg.dlc == 8 and not msg.is_extended_id
        name, back = codec.decode(msg)
        assert name == m.name
        for s in m.signals:
            if s.name not in ("AliveCounter", "Checksum"):
                assert back[s.name] == pytest.approx(values[s.name], abs=s.scale), (m.name, s.name)


def test_counter_advances_and_wraps(codec):
    c = BenchCodec(codec.db)
    counters = [c.decode(c.encode("BENCH_FEXT", FEXT))[1]["AliveCounter"] for _ in range(20)]
    assert counters == [i % 16 for i in range(20)]
    assert c.decode(c.encode("BENCH_FEXT", FEXT, counter=9))[1]["AliveCounter"] == 9


def test_checksum_is_crc_over_other_bytes(codec):
    msg = codec.encode("BENCH_FEXT", FEXT, counter=3)
    assert msg.data[7] == crc8_sae_j1850(bytes(msg.data[:7]))
    assert msg.data[6] >> 4 == 3


def test_decode_rejects_bad_checksum_length_and_unknown_id(codec):
    msg = codec.encode("BENCH_BATT", {"BattCurrent": 50, "BattVoltage": 360, "BattPower": 18})
    bad = bytearray(msg.data)
    bad[0] ^= 0x01
    with pytest.raises(DecodeError, match=r"0x6A3 \(BENCH_BATT\): checksum"):
        codec.decode(can.Message(arbitration_id=msg.arbitration_id, data=bad, is_extended_id=False))
    with pytest.raises(DecodeError, match=r"0x6A3.*length 7"):
        codec.decode(can.Message(arbitration_id=msg.arbitration_id, data=msg.data[:7], is_extended_id=False))
    with pytest.raises(DecodeError, match=r"S2.blf: frame 12: unknown bench frame id 0x123"):
        codec.decode(can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False), where="S2.blf: frame 12")


def test_encode_saturates_and_rejects_nan(codec):
    _, v = codec.decode(codec.encode("BENCH_FEXT", dict(FEXT, FExt=1e9)))
    assert v["FExt"] == pytest.approx(16383.5)
    with pytest.raises(DecodeError, match="FExt.*NaN"):
        codec.encode("BENCH_FEXT", dict(FEXT, FExt=math.nan))
    with pytest.raises(DecodeError, match="missing signal 'TExt'"):
        codec.encode("BENCH_FEXT", {"FExt": 1.0})
    with pytest.raises(DecodeError, match="unknown bench message"):
        codec.encode("BENCH_NOPE", {})


def test_counter_checker_reports_stuck_and_skipped():
    cc = CounterChecker()
    seq = [14, 15, 0, 0, 1, 5, 6]
    got = [cc.check("BENCH_FEXT", c) for c in seq]
    assert got == [
        CounterStatus.FIRST,
        CounterStatus.OK,
        CounterStatus.OK,
        CounterStatus.STUCK,
        CounterStatus.OK,
        CounterStatus.SKIPPED,
        CounterStatus.OK,
    ]
    assert cc.stuck == {"BENCH_FEXT": 1} and cc.skipped == {"BENCH_FEXT": 1}
    cc.reset()
    assert cc.check("BENCH_FEXT", 3) is CounterStatus.FIRST

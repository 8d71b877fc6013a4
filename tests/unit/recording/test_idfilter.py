"""Id filters (``--include``, ``--exclude``): lists, ranges, candump's ID:MASK and ID~MASK, 11 vs 29 bits."""

from __future__ import annotations

import can
import pytest

from bench.core.errors import ParameterError
from bench.recording.idfilter import IdSelector, parse_id_list, selector_from_args


def _std(i: int) -> can.Message:
    return can.Message(arbitration_id=i, is_extended_id=False)


def _ext(i: int) -> can.Message:
    return can.Message(arbitration_id=i, is_extended_id=True)


def _hit(f, msg: can.Message) -> bool:
    return f.matches(msg.arbitration_id, msg.is_extended_id)


def test_parse_id_list():
    f = parse_id_list("0x100-0x1FF,0x3A0, 3a1,7E8")
    assert str(f) == "0x100-0x1FF,0x3A0-0x3A1,0x7E8"
    for i in (0x100, 0x1FF, 0x3A1, 0x7E8):
        assert _hit(f, _std(i))
    for i in (0xFF, 0x200, 0x7E9):
        assert not _hit(f, _std(i))
    for bad, msg in [
        ("0x100-", "empty id"),
        ("12G", "not a hexadecimal"),
        ("0x200-0x100", "ends before"),
        ("0x20000000", "outside"),
        ("100:", "empty mask"),
        ("100:7FFx", "'7FFx' is not a hexadecimal CAN mask"),
        ("100~20000000", "outside"),
        ("100-1FF:7FF", "'100-1FF' is not a hexadecimal CAN id"),
    ]:
        with pytest.raises(ParameterError, match=msg):
            parse_id_list(bad)


def test_bad_filter_names_the_flag(capsys):
    with pytest.raises(ParameterError, match=r"^--include '100:xyz': 'xyz' is not a hexadecimal CAN mask$"):
        selector_from_args("100:xyz", None)
    with pytest.raises(ParameterError, match=r"^--exclude "):
        selector_from_args(None, "1-")


def test_standard_and_extended_frames_with_the_same_number_are_told_apart():
    std_only = parse_id_list("123")
    ext_8_digits = parse_id_list("00000123")
    ext_suffix = parse_id_list("123x")
    assert _hit(std_only, _std(0x123)) and not _hit(std_only, _ext(0x123))
    for f in (ext_8_digits, ext_suffix, parse_id_list("0x00000123")):
        assert _hit(f, _ext(0x123)) and not _hit(f, _std(0x123))
    # an id above 0x7FF can only be 29-bit
    big = parse_id_list("0x18DAF100-0x18DAF1FF")
    assert _hit(big, _ext(0x18DAF110)) and not _hit(big, _std(0x110))
    # a range is 29-bit when either end is
    assert _hit(parse_id_list("100-1FFx"), _ext(0x150)) and not _hit(parse_id_list("100-1FFx"), _std(0x150))
    assert str(parse_id_list("123,123x,18DAF100")) == "0x123,0x00000123,0x18DAF100"


def test_candump_mask_filters():
    # candump's example: 0x100-0x103 and 0x200-0x20F
    f = parse_id_list("100:7FC,200:7F0")
    assert [i for i in range(0x800) if _hit(f, _std(i))] == [*range(0x100, 0x104), *range(0x200, 0x210)]
    assert not _hit(f, _ext(0x100))
    # 8 digits: 29-bit, as candump's 12345678:1FFFFFFF
    e = parse_id_list("12345678:1FFFFFFF")
    assert _hit(e, _ext(0x12345678)) and not _hit(e, _ext(0x12345679))
    j1939 = parse_id_list("18DAF100:1FFFFF00")  # one source address byte free
    assert _hit(j1939, _ext(0x18DAF1AB)) and not _hit(j1939, _ext(0x18DAF2AB))
    low = parse_id_list("00000123:000007FF")  # 29-bit with the mask on the low bits only
    assert _hit(low, _ext(0x10000123)) and not _hit(low, _std(0x123))
    assert str(f) == "100:7FC,200:7F0" and str(e) == "12345678:1FFFFFFF"


def test_candump_inverse_filter_is_the_complement():
    inv = parse_id_list("123~7FF")
    assert not _hit(inv, _std(0x123))
    assert _hit(inv, _std(0x124)) and _hit(inv, _ext(0x123))  # another id, or the 29-bit 0x123
    for text in ("100:700", "00000100:1FFFFF00", "7DFx:7FF"):
        pos, neg = parse_id_list(text), parse_id_list(text.replace(":", "~"))
        for m in (_std(0x100), _std(0x1AB), _std(0x7DF), _ext(0x100), _ext(0x7DF), _ext(0x18DAF100)):
            assert _hit(pos, m) != _hit(neg, m)
    assert str(inv) == "123~7FF"


def test_selector_include_exclude():
    s = selector_from_args("0x100-0x1FF", "0x150")
    assert s(0x100, False) and not s(0x150, False) and not s(0x200, False)
    assert not s(0x100, True)  # the 29-bit 0x100 is not in an 11-bit list
    assert IdSelector().passes_all and IdSelector()(0x123, False) and IdSelector()(0x123, True)
    # the cache keeps the two kinds apart
    x = selector_from_args("150x", None)
    assert x(0x150, True) and not x(0x150, False) and x(0x150, True)
    # exclude with a mask: everything but the 0x7E0-0x7EF diagnostics
    d = selector_from_args(None, "7E0:7F0")
    assert [i for i in range(0x7D0, 0x800) if not d(i, False)] == list(range(0x7E0, 0x7F0))
    assert d(0x7E0, True)

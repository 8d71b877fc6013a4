"""Id lists (``--include``, ``--exclude``) and the selector made of them."""

from __future__ import annotations

import pytest

from bench.core.errors import ParameterError
from bench.recording.idfilter import IdSelector, parse_id_list, selector_from_args


def test_parse_id_list():
    f = parse_id_list("0x100-0x1FF,0x3A0, 3a1,7E8")
    assert str(f) == "0x100-0x1FF,0x3A0-0x3A1,0x7E8"
    assert 0x100 in f and 0x1FF in f and 0x3A1 in f and 0x7E8 in f
    assert 0xFF not in f and 0x200 not in f and 0x7E9 not in f
    for bad, msg in [
        ("0x100-", "empty id"),
        ("12G", "not a hexadecimal"),
        ("0x200-0x100", "ends before"),
        ("0x20000000", "outside"),
    ]:
        with pytest.raises(ParameterError, match=msg):
            parse_id_list(bad)


def test_selector_include_exclude():
    s = selector_from_args("0x100-0x1FF", "0x150")
    assert s(0x100) and not s(0x150) and not s(0x200)
    assert IdSelector().passes_all and IdSelector()(0x123)

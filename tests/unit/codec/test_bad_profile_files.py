"""Profile and DBC files of issue 15 (items 6, 7): tests/data/bad/<case>, one line naming the file."""

from __future__ import annotations

import pathlib

import pytest

from bench.codec.profile import load_profile
from bench.codec.protected import load_dbc
from bench.core.errors import DatabaseError, ProfileError

BAD = pathlib.Path(__file__).resolve().parents[2] / "data" / "bad"


def _one_printable_line(text: str) -> None:
    assert "\n" not in text and text.isprintable(), text


def test_duplicate_nested_key():
    p = BAD / "profile_duplicate_nested_key.yaml"
    with pytest.raises(ProfileError) as ei:
        load_profile(p)
    assert str(ei.value) == f"{p}:12: key 'inertia_kgm2.wheels' given twice (first at line 10)"


def test_duplicate_key_inside_a_signal_spec(tmp_path):
    text = (BAD / "profile_cycle_ms_negative.yaml").read_text().replace("cycle_ms: -20", "signal: VehSpdQF")
    p = tmp_path / "dup.yaml"
    p.write_text(text.replace("../../../dbc/", f"{BAD.parents[2]}/dbc/"))
    with pytest.raises(ProfileError, match=r"dup.yaml:15: key 'signals.speed.signal' given twice \(first at line 15\)"):
        load_profile(p)


def test_negative_cycle_ms_says_what_is_allowed():
    p = BAD / "profile_cycle_ms_negative.yaml"
    with pytest.raises(ProfileError) as ei:
        load_profile(p)
    assert str(ei.value) == (
        f"{p}:15: key 'signals.speed': cycle_ms -20 is not a period: give the message's cycle in ms, "
        "a number > 0 and <= 60000"
    )


def test_binary_dbc_in_a_profile_is_one_printable_line():
    p = BAD / "profile_binary_dbc.yaml"
    with pytest.raises(ProfileError) as ei:
        load_profile(p)
    msg = str(ei.value)
    assert msg.startswith(f"{p}:5: key 'dbc': {BAD / 'dbc_binary.dbc'} does not load: ")
    assert "\\x00\\x01\\x02\\x1b[2J\\x07" in msg  # the bytes escaped, not printed
    _one_printable_line(msg)


def test_binary_dbc_given_directly_is_one_printable_line():
    p = BAD / "dbc_binary.dbc"
    with pytest.raises(DatabaseError) as ei:
        load_dbc(p)
    assert str(ei.value).startswith(f"{p}: ")
    _one_printable_line(str(ei.value))

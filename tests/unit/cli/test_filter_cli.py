"""`bench replay --include/--exclude` with candump masks and 29-bit ids, on a log with both kinds."""

from __future__ import annotations

import can

from bench.cli import main


def _replay(data_dir, vchannel, *flags: str) -> list[can.Message]:
    with can.Bus(interface="virtual", channel=vchannel) as rx:
        argv = ["replay", str(data_dir / "replay_mixed.blf"), "-i", "virtual", "-c", vchannel, "--speed", "max"]
        assert main([*argv, *flags]) == 0
        out = []
        while (m := rx.recv(0)) is not None:
            out.append(m)
    return out


def test_mask_include_sends_only_the_matching_extended_frames(data_dir, vchannel):
    got = _replay(data_dir, vchannel, "--include", "18DAF100:1FFFFFF8")
    assert got and {m.arbitration_id for m in got} == set(range(0x18DAF100, 0x18DAF108))
    assert all(m.is_extended_id for m in got)


def test_inverse_exclude_keeps_only_the_standard_range(data_dir, vchannel):
    # exclude everything that is not 0x100-0x10F (11-bit): only those are sent
    got = _replay(data_dir, vchannel, "--exclude", "100~7F0")
    assert got and {m.arbitration_id for m in got} == set(range(0x100, 0x110))
    assert not any(m.is_extended_id for m in got)


def test_bad_filter_is_one_error_line(data_dir, vchannel, capsys):
    argv = ["replay", str(data_dir / "replay_mixed.blf"), "--bus", f"virtual:{vchannel}", "--include", "100:7FFx"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --include '100:7FFx': '7FFx' is not a hexadecimal CAN mask"]

"""bench info: per-channel ids, rates, jitter, flags, gaps, load and DBC matches on 2- and 3-channel
logs written by the bench's own writer (BLF, ASC, candump); the channel numbering it prints."""

from __future__ import annotations

import json
import math
import statistics

import can
import pytest

from bench.bus.load import frame_bits
from bench.cli import main
from bench.codec.protected import load_dbc
from bench.recording import open_writer
from bench.recording.info import channel_label, log_info, render_text

T0 = 1_700_000_000.0


def _plan(n_channels: int) -> list[can.Message]:
    """Frames of ``n_channels`` buses, python-can channels 0.., each with its own ids and periods.

    Channel k: id 0x100+k every 10 ms with a ±1 ms alternating jitter (8 bytes), the bench's
    BENCH_SOC (0x6A4) every 100 ms, and a 29-bit id 0x18DAF100+k every 50 ms with 3 bytes.
    Channel 1 (the second) falls silent for 1.5 s in the middle. CAN FD: channel 0 sends
    0x200 with 12 bytes and BRS every 100 ms.
    """
    out = []
    for ch in range(n_channels):
        for i in range(300):  # 3 s
            t = T0 + i * 0.010 + (0.001 if i % 2 else 0.0) + ch * 0.0001
            if ch == 1 and 1.0 <= t - T0 < 2.5:
                continue
            out.append(
                can.Message(timestamp=t, arbitration_id=0x100 + ch, data=bytes(8), channel=ch, is_extended_id=False)
            )
            if i % 10 == 0:
                out.append(
                    can.Message(
                        timestamp=t + 0.0002, arbitration_id=0x6A4, data=bytes(8), channel=ch, is_extended_id=False
                    )
                )
            if i % 5 == 0:
                out.append(
                    can.Message(
                        timestamp=t + 0.0003,
                        arbitration_id=0x18DAF100 + ch,
                        data=b"\x01\x02\x03",
                        channel=ch,
                        is_extended_id=True,
                    )
                )
            if ch == 0 and i % 10 == 0:
                out.append(
                    can.Message(
                        timestamp=t + 0.0004,
                        arbitration_id=0x200,
                        data=bytes(12),
                        channel=0,
                        is_fd=True,
                        bitrate_switch=True,
                        is_extended_id=False,
                    )
                )
    out.sort(key=lambda m: m.timestamp)
    return out


def _write(path, msgs):
    w = open_writer(path)
    for m in msgs:
        w.on_message_received(m)
    w.stop()
    return path


@pytest.mark.parametrize("n_channels", [2, 3])
@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log"])
def test_channels_ids_rates_and_numbering(tmp_path, suffix, n_channels):
    msgs = _plan(n_channels)
    path = _write(tmp_path / f"drive{suffix}", msgs)
    info = log_info(path, bitrate=500_000)
    # BLF and ASC number channels from 1 in the file (python-can reads them 0-based, the bench
    # prints them from 1); the candump writer names them can0, can1 …, which the bench keeps
    want = [str(k + 1) for k in range(n_channels)] if suffix != ".log" else [f"can{k}" for k in range(n_channels)]
    assert [c.label for c in info.channels] == want
    assert info.frames == len(msgs)
    for k, c in enumerate(info.channels):
        mine = [m for m in msgs if m.channel == k]
        assert c.frames == len(mine)
        want_ids = {(0x100 + k, False), (0x6A4, False), (0x18DAF100 + k, True)} | (
            {(0x200, False)} if k == 0 else set()
        )
        assert set(c.ids) == want_ids
        fast = c.ids[(0x100 + k, False)]
        ts = [m.timestamp for m in mine if m.arbitration_id == 0x100 + k]
        periods = [b - a for a, b in zip(ts, ts[1:])]
        assert fast.frames == len(ts) and fast.dlcs == {8}
        assert fast.period_ms == pytest.approx(1e3 * statistics.fmean(periods), abs=1e-3)
        assert fast.jitter_ms == pytest.approx(1e3 * statistics.stdev(periods), abs=2e-3)
        assert fast.rate_hz == pytest.approx((len(ts) - 1) / (ts[-1] - ts[0]), rel=1e-5)
        assert fast.max_period_s == pytest.approx(max(periods), abs=2e-6)
        ext = c.ids[(0x18DAF100 + k, True)]
        assert ext.extended and ext.dlcs == {3} and ext.flags() == "X"
        assert c.first_s - info.first_s == pytest.approx(mine[0].timestamp - msgs[0].timestamp, abs=2e-6)
        assert c.last_s - info.first_s == pytest.approx(mine[-1].timestamp - msgs[0].timestamp, abs=2e-6)
        # without a data bitrate an FD frame's data phase runs at the nominal rate too
        busy = sum(frame_bits(m.is_fd, m.is_extended_id, len(m.data)) for m in mine) / 500_000
        assert c.load_pct == pytest.approx(100 * busy / (mine[-1].timestamp - mine[0].timestamp), rel=1e-4)
        if k == 1:
            assert len(c.gaps) == 1 and c.gaps[0].length_s == pytest.approx(1.5, abs=0.011)
            assert c.gaps[0].start_s - info.first_s == pytest.approx(0.99, abs=0.011)
        else:
            assert c.gaps == []
    fd = info.channels[0].ids[(0x200, False)]
    assert (fd.fd, fd.brs, fd.dlcs, fd.flags()) == (30, 30, {12}, "FB")


def test_dbc_matches_and_unseen(tmp_path, root):
    path = _write(tmp_path / "two.blf", _plan(2))
    db = load_dbc(root / "dbc/bench.dbc")
    info = log_info(path, dbcs=[db], dbc_files=["dbc/bench.dbc"])
    for c in info.channels:
        soc = c.ids[(0x6A4, False)]
        assert (soc.dbc_name, soc.dbc_cycle_ms, soc.dbc_length) == (
            "BENCH_SOC",
            db.get_message_by_name("BENCH_SOC").cycle_time,
            8,
        )
        assert c.ids[(0x101 if c.channel == 1 else 0x100, False)].dbc_name is None
        assert "BENCH_SOC" not in c.dbc_unseen and "BENCH_FEXT" in c.dbc_unseen
        assert len(c.dbc_unseen) == len(db.messages) - 1
    text = render_text(info)
    assert "DBC: 1 of 4 id(s) match a message" in text and "BENCH_SOC" in text and "(not in DBC)" in text


def test_cli_text_and_json(tmp_path, capsys, root):
    path = _write(tmp_path / "three.asc", _plan(3))
    assert main(["info", str(path), "--dbc", str(root / "dbc/bench.dbc")]) == 0
    out = capsys.readouterr().out
    assert "3 channel(s)" in out and "numbered from 1 as CANoe/CANalyzer" in out
    for label in ("channel 1:", "channel 2:", "channel 3:"):
        assert label in out
    assert "channel 0:" not in out
    assert "gaps >= 1 s: 1 (longest 1.5" in out
    assert main(["info", str(path), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    chans = doc["logs"][0]["channels"]
    assert [(c["channel"], c["python_can_channel"]) for c in chans] == [("1", 0), ("2", 1), ("3", 2)]
    ids = {i["id"]: i for i in chans[0]["id_list"]}
    assert ids["18DAF100"]["extended"] and ids["200"]["fd_frames"] == 30 and ids["100"]["dlc"] == [8]
    assert chans[1]["gaps"][0]["length_s"] == pytest.approx(1.5, abs=0.011)
    assert math.isclose(chans[0]["load_pct"], log_info(path).channels[0].load_pct)


def test_cli_bad_input_is_one_line(tmp_path, capsys, data_dir):
    assert main(["info", str(data_dir / "bad_garbage.asc")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "bad_garbage.asc" in err[0]
    assert main(["info", str(data_dir / "replay_mixed.blf"), "--gap", "0"]) == 2
    assert "--gap must be > 0" in capsys.readouterr().err


def test_channel_label():
    assert [channel_label(c) for c in (0, 1, "can0", "vcan2", None)] == ["1", "2", "can0", "vcan2", "-"]


def test_a_dbc_cantools_refuses_strictly_loads_with_no_strict(capsys, root):
    from bench.cli import main

    toyota = str(root / "tests/data/dbc/opendbc/_toyota_2017.dbc")
    rec = str(root / "recordings/S2.blf")
    assert main(["info", rec, "--dbc", toyota]) == 2
    assert "(it loads not strict: --no-strict" in capsys.readouterr().err
    assert main(["info", rec, "--dbc", toyota, "--no-strict"]) == 0
    err = capsys.readouterr().err
    assert "not strict: tolerated 5 overlapping signals in PCS_HUD" in err

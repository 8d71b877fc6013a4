"""`bench replay`: exit codes, one-line errors, the summary and --stats-json, signals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import can
import pytest

from bench.cli import main

KEYS = (
    "frames_sent",
    "frames_skipped",
    "frames_failed",
    "duration_s",
    "lateness_us_p50",
    "lateness_us_p99",
    "lateness_us_max",
    "tx_retries",
)


def _drain(bus):
    out = []
    while (m := bus.recv(0)) is not None:
        out.append(m)
    return out


def test_replay_sends_every_frame_and_writes_stats(data_dir, vchannel, tmp_path, capsys):
    stats = tmp_path / "s.json"
    with can.Bus(interface="virtual", channel=vchannel) as rx:
        rc = main(
            [
                "replay",
                str(data_dir / "replay_mixed.blf"),
                "--bus",
                f"virtual:{vchannel}",
                "--speed",
                "max",
                "--stats-json",
                str(stats),
            ]
        )
        got = _drain(rx)
    assert rc == 0
    assert len(got) == 299  # 300 frames, one of them an error frame (counted, never sent)
    doc = json.loads(stats.read_text())
    for k in KEYS:
        assert k in doc
    assert doc["frames_sent"] == 299 and doc["frames_failed"] == 0 and doc["error_frames"] == 1
    assert doc["frames_skipped"] == 1 and doc["speed"] == "max"
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].startswith("frames sent      299   (skipped 1, error frames 1, not sent 0)")
    assert lines[1].startswith("duration ") and "speed max, loops 1" in lines[1]
    assert lines[2].startswith("achieved ") and lines[2].endswith("frames/s")
    assert lines[3] == "lateness         n/a at --speed max"
    assert lines[4] == "tx retries       0"


def test_summary_reports_lateness_at_real_speed(data_dir, vchannel, capsys):
    with can.Bus(interface="virtual", channel=vchannel) as rx:
        rc = main(
            [
                "replay",
                str(data_dir / "replay_mixed.asc"),
                "--bus",
                f"virtual:{vchannel}",
                "--speed",
                "20",
                "--include",
                "0x100-0x1FF",
            ]
        )
        got = _drain(rx)
    assert rc == 0 and got and all(0x100 <= m.arbitration_id <= 0x1FF for m in got)
    out = capsys.readouterr().out
    assert "lateness         p50 " in out and " µs   p99 " in out and " µs   max " in out


def test_map_sends_channels_to_their_buses(data_dir, vchannel, capsys):
    with (
        can.Bus(interface="virtual", channel=vchannel + "1") as a,
        can.Bus(interface="virtual", channel=vchannel + "2") as b,
    ):
        rc = main(
            [
                "replay",
                str(data_dir / "replay_mixed.blf"),
                "--speed",
                "max",
                "--map",
                f"1=virtual:{vchannel}1",
                "--map",
                f"2=virtual:{vchannel}2",
            ]
        )
        ga, gb = _drain(a), _drain(b)
    assert rc == 0
    assert len(ga) + len(gb) == 299 and ga and gb
    assert "per bus " in capsys.readouterr().out


@pytest.mark.parametrize(
    "name, message",
    [
        ("bad_truncated.blf", "truncated BLF: header says 20310 bytes, the file has 12186"),
        ("bad_corrupt.blf", "corrupt BLF container at byte 1002 (after frame 85)"),
        ("bad_garbage.asc", ":10: not an ASC record: 'this line is garbage'"),
        ("bad_empty.blf", ": empty file"),
        ("bad_unknown.xyz", ": unknown log format '.xyz'"),
        ("missing.blf", ": no such file"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(data_dir, vchannel, capsys, name, message):
    with can.Bus(interface="virtual", channel=vchannel) as rx:
        rc = main(["replay", str(data_dir / name), "--bus", f"virtual:{vchannel}", "--speed", "max"])
        got = _drain(rx)
    err = capsys.readouterr().err
    assert rc == 2
    err = "".join(line for line in err.splitlines(True) if not line.startswith("replaying "))
    assert err.count("\n") == 1 and err.startswith(f"error: {data_dir / name}") and message in err
    assert got == []  # recordings are read through before the first frame goes out


@pytest.mark.parametrize("spec, shown", [("socketcan:can0", "can0"), ("can0", "can0"), ("kvaser:0", "kvaser:0")])
def test_a_real_interface_without_allow_tx_is_one_line_and_exit_2(data_dir, monkeypatch, capsys, spec, shown):
    from bench.bus.spec import BusSettings

    def no_open(self, *a, **k):  # refused before the device is opened, so no hardware is needed
        raise AssertionError("the bus was opened")

    monkeypatch.setattr(BusSettings, "open", no_open)
    assert main(["replay", str(data_dir / "replay_mixed.blf"), "--bus", spec]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(
        f"error: replay: refusing to transmit on real interface {shown} without --allow-tx (it would send "
    )
    assert "--listen-only" not in err  # a replay has nothing to do but send


def test_allow_tx_on_a_real_interface_listens_first_then_replays(data_dir, monkeypatch, vchannel, capsys):
    from bench.bus.spec import BusSettings

    monkeypatch.setattr(BusSettings, "open", lambda self, *a, **k: can.Bus(interface="virtual", channel=vchannel))
    with can.Bus(interface="virtual", channel=vchannel) as rx:
        argv = ["replay", str(data_dir / "replay_mixed.blf"), "--bus", "can0", "--allow-tx", "--speed", "max"]
        assert main([*argv, "--listen-before-tx", "0.1", "-q"]) == 0
        assert len(_drain(rx)) > 0
    with pytest.raises(SystemExit) as e:  # a replay has nothing to do but send
        main(["replay", str(data_dir / "replay_mixed.blf"), "--bus", "can0", "--listen-only"])
    assert e.value.code == 2 and "unrecognized arguments: --listen-only" in capsys.readouterr().err


def test_directory_and_bad_flags_exit_2(data_dir, vchannel, capsys):
    assert main(["replay", str(data_dir), "--bus", f"virtual:{vchannel}"]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert (
        main(["replay", str(data_dir / "replay_mixed.blf"), "--bus", f"virtual:{vchannel}", "--include", "0x1G"]) == 2
    )
    assert "'0x1G' is not a hexadecimal CAN id" in capsys.readouterr().err
    assert main(["replay", str(data_dir / "replay_mixed.blf"), "--map", "1vcan0"]) == 2
    assert "expected CH=SPEC" in capsys.readouterr().err
    assert (
        main(
            ["replay", str(data_dir / "replay_mixed.blf"), "--bus", f"virtual:{vchannel}", "--start", "5", "--end", "2"]
        )
        == 2
    )


def test_lenient_replays_and_counts(data_dir, vchannel, capsys):
    with can.Bus(interface="virtual", channel=vchannel) as rx:
        rc = main(
            ["replay", str(data_dir / "bad_garbage.asc"), "--bus", f"virtual:{vchannel}", "--speed", "max", "--lenient"]
        )
        got = _drain(rx)
    assert rc == 0 and len(got) == 299
    out = capsys.readouterr().out
    assert "bad_garbage.asc: 2 bad records skipped" in out


def test_debug_shows_the_traceback(data_dir):
    from bench.core.errors import RecordingError

    with pytest.raises(RecordingError):
        main(["replay", str(data_dir / "bad_empty.blf"), "--bus", "virtual:x", "--debug"])


def test_exit_1_when_frames_cannot_be_sent(data_dir, vchannel, monkeypatch, capsys, tmp_path):
    from can.interfaces.virtual import VirtualBus

    def full(self, msg, timeout=None):
        raise can.CanOperationError("Transmit buffer full")

    monkeypatch.setattr(VirtualBus, "send", full)
    stats = tmp_path / "s.json"
    rc = main(
        [
            "replay",
            str(data_dir / "replay_mixed.blf"),
            "--bus",
            f"virtual:{vchannel}",
            "--speed",
            "max",
            "--end",
            "0.05",
            "--retry-for",
            "0.002",
            "--stats-json",
            str(stats),
        ]
    )
    assert rc == 1
    out = capsys.readouterr().out
    doc = json.loads(stats.read_text())
    assert doc["frames_failed"] > 0 and doc["frames_sent"] == 0 and doc["tx_retries"] > 0
    assert f"NOT SENT         {doc['frames_failed']} frames could not be sent" in out


SCRIPT = textwrap.dedent(
    """
    import sys
    from bench.cli import main
    print("ready", flush=True)
    raise SystemExit(main(["replay", sys.argv[1], "--bus", "virtual:sig", "--speed", "0.05", "--stats-json", sys.argv[2]]))
    """
)


@pytest.mark.slow
def test_sigusr1_pauses_and_sigterm_stops_with_a_summary(data_dir, tmp_path):
    stats = tmp_path / "s.json"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(data_dir / "replay_multi.blf"), str(stats)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert p.stdout.readline().strip() == "ready"
        assert p.stderr.readline().startswith("replaying 1 recording(s) (SIGUSR1 pauses, Ctrl-C stops)")
        time.sleep(0.5)
        p.send_signal(signal.SIGUSR1)  # pause
        time.sleep(0.6)
        p.send_signal(signal.SIGUSR1)  # resume
        time.sleep(0.3)
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "Traceback" not in err
    assert out.startswith("frames sent ")
    assert "stopped          by request before the end of the recording" in out
    assert "paused " in out
    doc = json.loads(stats.read_text())
    assert doc["stopped"] is True and doc["paused_s"] > 0 and 0 < doc["frames_sent"] < 2000


def test_realtime_priority_is_validated(data_dir, vchannel, capsys):
    rc = main(["replay", str(data_dir / "replay_mixed.blf"), "--bus", f"virtual:{vchannel}", "--realtime", "120"])
    assert rc == 2
    assert "--realtime 120: priority must be within 1..99" in capsys.readouterr().err


def test_spin_and_speed_flags_are_validated(data_dir, vchannel, capsys):
    for flags, msg in (
        (["--speed", "0"], "speed must be a positive number or 'max'"),
        (["--speed", "fast"], "'fast' is not a number or 'max'"),
        (["--spin-us", "-1"], "must be a number >= 0"),
        (["--fine-us", "x"], "'x' is not a number"),
        (["--hold-us", "-5"], "must be a number >= 0"),
        (["--loop", "-2"], "must be >= 0 (0 = forever)"),
    ):
        with pytest.raises(SystemExit) as ei:
            main(["replay", str(data_dir / "replay_mixed.blf"), "--bus", f"virtual:{vchannel}", *flags])
        assert ei.value.code == 2
        assert msg in capsys.readouterr().err


def _cmd(codec, **values):
    base = {"CmdTarget": 0, "Pause": 0, "Resume": 0, "ResetEnergy": 0, "ClearFault": 0}
    base.update(values)
    return codec.encode("BENCH_CMD", base)


def test_replay_obeys_bench_cmd_pause_and_resume_for_it_only(vchannel):
    import threading

    from bench.codec.frames import BenchCodec
    from bench.replay.control import BusCommands

    codec = BenchCodec()
    pause, stop = threading.Event(), threading.Event()
    with (
        can.Bus(interface="virtual", channel=vchannel) as replay_bus,
        can.Bus(interface="virtual", channel=vchannel) as ops,
    ):
        with BusCommands([replay_bus], pause, stop) as cmds:

            def sent(msg, want):
                ops.send(msg)
                deadline = time.monotonic() + 5.0
                while pause.is_set() != want and time.monotonic() < deadline:
                    time.sleep(0.005)
                return pause.is_set() == want

            assert sent(_cmd(codec, Pause=1), True)
            assert sent(_cmd(codec, Resume=1), False)
            assert sent(_cmd(codec, CmdTarget=3, Pause=1), True)  # REPLAY
            bad = _cmd(codec, Resume=1)
            bad.data[7] ^= 0xFF  # CRC-8 wrong: ignored
            ops.send(bad)
            ops.send(_cmd(codec, CmdTarget=2, Resume=1))  # for the PLANT: ignored
            ops.send(can.Message(arbitration_id=0x123, data=b"\x00" * 8, is_extended_id=False))
            assert sent(_cmd(codec, CmdTarget=0, Resume=1), False)  # only this one resumes
        assert cmds.obeyed == ["pause", "resume", "pause", "resume"]


def test_replay_cli_pauses_on_a_bench_cmd_frame(data_dir, vchannel, tmp_path, capsys):
    import threading

    from bench.codec.frames import BenchCodec

    codec = BenchCodec()
    stats = tmp_path / "s.json"
    out = {}
    with can.Bus(interface="virtual", channel=vchannel) as ops:
        t = threading.Thread(
            target=lambda: out.setdefault(
                "rc",
                main(
                    [
                        "replay",
                        str(data_dir / "replay_mixed.blf"),
                        "--bus",
                        f"virtual:{vchannel}",
                        "--quiet",
                        "--stats-json",
                        str(stats),
                    ]
                ),
            )
        )
        t.start()
        assert ops.recv(30.0) is not None  # the first replayed frame: the replay listens by now
        ops.send(_cmd(codec, Pause=1))
        time.sleep(0.3)
        ops.send(_cmd(codec, Resume=1))
        t.join(timeout=60)
    assert out["rc"] == 0
    doc = json.loads(stats.read_text())
    assert doc["paused_s"] > 0 and doc["frames_sent"] == 299 and doc["frames_failed"] == 0  # one error frame


def test_no_commands_ignores_bench_cmd(data_dir, vchannel, tmp_path):
    import threading

    from bench.codec.frames import BenchCodec

    codec = BenchCodec()
    stats = tmp_path / "s.json"
    out = {}
    with can.Bus(interface="virtual", channel=vchannel) as ops:
        t = threading.Thread(
            target=lambda: out.setdefault(
                "rc",
                main(
                    [
                        "replay",
                        str(data_dir / "replay_mixed.blf"),
                        "--bus",
                        f"virtual:{vchannel}",
                        "--quiet",
                        "--no-commands",
                        "--stats-json",
                        str(stats),
                    ]
                ),
            )
        )
        t.start()
        assert ops.recv(30.0) is not None
        ops.send(_cmd(codec, Pause=1))
        t.join(timeout=60)
    assert out["rc"] == 0 and json.loads(stats.read_text())["paused_s"] == 0

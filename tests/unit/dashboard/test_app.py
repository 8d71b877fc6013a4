"""The live dashboard loop on a virtual bus, the ``bench dash`` command, and one real run in tmux."""

from __future__ import annotations

import io
import pathlib
import shlex
import shutil
import subprocess
import sys
import threading
import time

import can
import pytest
from rich.console import Console

from bench.cli import main
from bench.codec.frames import BenchCodec
from bench.codec.profile import load_profile
from bench.dashboard import run_dashboard
from bench.recording.writer import open_writer
from dash_frames import synthetic_drive
from tmux_session import Tmux, wait_for

ROOT = pathlib.Path(__file__).resolve().parents[3]


class ScriptedKeys:
    """Stands in for the terminal: hands out one scripted key per poll once frames were seen."""

    def __init__(self, keys: str, ready: threading.Event) -> None:
        self.keys = list(keys)
        self.ready = ready

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def poll(self) -> str:
        if self.ready.is_set() and self.keys:
            return self.keys.pop(0)
        return ""


def _send_frames(bus: can.BusABC, frames, stop: threading.Event, sent: threading.Event) -> None:
    for i, f in enumerate(frames):
        if stop.is_set():
            return
        bus.send(f)
        if i == 400:
            sent.set()
    sent.set()


def test_run_dashboard_on_virtual_bus_sends_commands(vchannel):
    dash_bus = can.Bus(interface="virtual", channel=vchannel)
    node_bus = can.Bus(interface="virtual", channel=vchannel)  # plays the nodes: sends frames, hears commands
    try:
        frames = synthetic_drive(3.0)
        stop, sent = threading.Event(), threading.Event()
        feeder = threading.Thread(target=_send_frames, args=(node_bus, frames, stop, sent))
        feeder.start()
        out = io.StringIO()
        commands: list[str] = []
        rc = run_dashboard(
            dash_bus,
            console=Console(file=out, width=120, height=30, color_system=None),
            keys=ScriptedKeys(" rq", sent),
            on_command=commands.append,
            refresh_hz=20,
            bus_name=vchannel,
        )
        stop.set()
        feeder.join()
        assert rc == 0
        assert commands == ["pause", "reset_energy"]
        codec = BenchCodec()
        got = []
        while (m := node_bus.recv(timeout=0.2)) is not None:
            if m.arbitration_id == codec.frame_id("BENCH_CMD"):
                got.append(codec.decode(m)[1])
        assert [(g["Pause"], g["ResetEnergy"], g["CmdTarget"]) for g in got] == [(1, 0, 0), (0, 1, 2)]
        text = out.getvalue()  # the last screen, printed once because the console is no terminal
        assert "PAUSED" in text and "sent reset energy" in text and vchannel in text
        assert "480 N" in text and "BENCH_FEXT" in text
    finally:
        dash_bus.shutdown()
        node_bus.shutdown()


def test_listen_only_dashboard_transmits_nothing(vchannel):
    dash_bus = can.Bus(interface="virtual", channel=vchannel)
    peer = can.Bus(interface="virtual", channel=vchannel)
    try:
        ready = threading.Event()
        ready.set()
        out = io.StringIO()
        run_dashboard(
            dash_bus,
            listen_only=True,
            console=Console(file=out, width=100, height=30, color_system=None),
            keys=ScriptedKeys(" rc q", ready),
            refresh_hz=20,
        )
        assert peer.recv(timeout=0.2) is None  # counted on the bus itself: nothing was sent
        assert "listen-only" in out.getvalue()
    finally:
        dash_bus.shutdown()
        peer.shutdown()


def test_run_dashboard_stops_on_event_from_another_thread(vchannel):
    bus = can.Bus(interface="virtual", channel=vchannel)
    try:
        stop = threading.Event()
        timer = threading.Timer(0.3, stop.set)
        timer.start()
        assert (
            run_dashboard(bus, stop_event=stop, console=Console(file=io.StringIO(), width=80, height=24), refresh_hz=10)
            == 0
        )
        timer.join()
    finally:
        bus.shutdown()


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> pathlib.Path:
    """A 30-s synthetic bench session with the C30 Electric's own frames, as BLF."""
    profile = load_profile(ROOT / "dbc" / "c30_electric.yaml")
    path = tmp_path_factory.mktemp("dash") / "drive.blf"
    writer = open_writer(path)
    for f in synthetic_drive(30.0, profile=profile, t0=0.0):
        writer.on_message_received(f)
    writer.stop()
    return path


def test_cli_from_log_prints_last_screen_when_not_a_terminal(recording, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "120")
    monkeypatch.setenv("LINES", "30")
    rc = main(
        [
            "dash",
            "--from-log",
            str(recording),
            "--vehicle",
            str(ROOT / "dbc/c30_electric.yaml"),
            "--duration",
            "1.0",
            "--speed",
            "4",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "log drive.blf x4" in out and "bitrate assumed 500 kbit/s" in out
    assert "speed logged" in out and "72.1 km/h" in out and "log 50.0 A" in out
    assert "ABS_VehSpd" in out or "BENCH_" in out


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["dash", "--bus", "virtual:x", "--dbc", "nope.dbc"], "nope.dbc: no such file"),
        (["dash", "--bus", "virtual:x", "--from-log", "x.blf"], "either --bus or --from-log"),
        (["dash", "--from-log", "missing.blf"], "missing.blf"),
        (["dash", "--bus", "virtual:x", "--refresh", "100"], "--refresh"),
        (["dash", "--bus", "virtual:x", "--vehicle", "nope.yaml"], "nope.yaml"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1


def test_cli_bad_dbc_names_file(tmp_path, capsys):
    bad = tmp_path / "broken.dbc"
    bad.write_text('VERSION ""\nBO_ 12 X: 8 Y\n SG_ A : 0|99@1+ (1,0) [0|1] "" Z\n')
    assert main(["dash", "--bus", "virtual:x", "--dbc", str(bad)]) == 2
    assert "broken.dbc" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_tmux_80x24_keys_pause_reset_quit(recording, tmp_path):
    rc_file = tmp_path / "rc"
    cmd = (
        f"env -u COLUMNS -u LINES {shlex.quote(sys.executable)} -m bench dash --from-log {shlex.quote(str(recording))} "
        f"--vehicle dbc/c30_electric.yaml --loop 0; echo $? > {shlex.quote(str(rc_file))}; sleep 60"
    )
    session = Tmux(cmd, 80, 24)
    try:
        text = wait_for(session, lambda t: "BENCH_FEXT" in t and "72.1 km/h" in t)
        lines = text.rstrip("\n").split("\n")
        assert len(lines) <= 24 and max(len(x) for x in lines) <= 80
        assert "vehicle" in text and "battery" in text and "health" in text and "bus" in text
        assert "last 60 s" not in text  # 80×24: no sparklines
        session.keys(" ")
        # the log player obeyed the BENCH_CMD Pause the dashboard sent: traffic stops
        text = wait_for(session, lambda t: "PAUSED" in t and " 0 frames/s" in t)
        assert "sent pause" in text and "resume" in text
        session.keys(" ")
        wait_for(session, lambda t: "PAUSED" not in t and "sent resume" in t and " 0 frames/s" not in t)
        session.keys("r")
        wait_for(session, lambda t: "sent reset energy" in t)
        session.keys("q")
        deadline = time.monotonic() + 20
        while not rc_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert rc_file.read_text().strip() == "0"
    finally:
        session.close()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_tmux_wide_terminal_shows_every_panel(recording, tmp_path):
    rc_file = tmp_path / "rc"
    cmd = (
        f"env -u COLUMNS -u LINES {shlex.quote(sys.executable)} -m bench dash --from-log {shlex.quote(str(recording))} --loop 0 "
        f"--vehicle dbc/c30_electric.yaml --listen-only; echo $? > {shlex.quote(str(rc_file))}; sleep 60"
    )
    session = Tmux(cmd, 160, 40)
    try:
        text = wait_for(session, lambda t: "last 60 s" in t and "FExt=480 N" in t and "▄" in t)
        for word in ("vehicle", "powertrain", "battery", "health", "listen-only", "nothing is sent"):
            assert word in text
        session.keys(" ")
        text = wait_for(session, lambda t: "listen-only: pause not sent" in t)
        assert "PAUSED" not in text
        session.keys("q")
        deadline = time.monotonic() + 20
        while not rc_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert rc_file.read_text().strip() == "0"
    finally:
        session.close()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_sigterm_stops_the_dashboard_cleanly(recording, tmp_path):
    import os
    import signal as _signal

    rc_file = tmp_path / "rc"
    cmd = (
        f"env -u COLUMNS -u LINES {shlex.quote(sys.executable)} -m bench dash --from-log {shlex.quote(str(recording))} "
        f"--loop 0; echo $? > {shlex.quote(str(rc_file))}; sleep 60"
    )
    session = Tmux(cmd, 80, 24)
    try:
        wait_for(session, lambda t: "BENCH_FEXT" in t)
        shell_pid = session.run("display", "-p", "-t", "dash", "#{pane_pid}").strip()
        child = subprocess.run(["pgrep", "-P", shell_pid], capture_output=True, text=True).stdout.split()
        assert len(child) == 1  # the dashboard, a child of the pane's shell
        os.kill(int(child[0]), _signal.SIGTERM)
        deadline = time.monotonic() + 60  # generous: the suite may share the CPU with a QEMU guest
        while not rc_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert rc_file.read_text().strip() == "0"
        assert "BENCH_FEXT" not in session.capture()  # the alternate screen was left
    finally:
        session.close()

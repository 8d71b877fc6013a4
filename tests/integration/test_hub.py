"""``bench hub`` and ``bench run --serve`` as a user meets them: python-can's viewer, cantools
monitor and scripts in other processes joining a bench bus over the socketcand protocol."""

from __future__ import annotations

import json
import re
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time

import can
import pytest

from bench.cli import main
from tmux_session import Tmux

PY = sys.executable
SERVING = re.compile(r"as socketcand on 127\.0\.0\.1:(\d+)")


class HubProcess:
    """``bench hub ARGS`` in a subprocess; its stderr lines are collected as they come."""

    def __init__(self, *args: str, cwd=None) -> None:
        self.p = subprocess.Popen(
            [PY, "-m", "bench", "hub", "127.0.0.1:0", "--stats-every", "0", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=cwd,
        )
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()
        self.port = int(self.wait_line(SERVING).group(1))

    def _read(self) -> None:
        assert self.p.stderr is not None
        for line in self.p.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, pattern: re.Pattern[str] | str, timeout_s: float = 30.0) -> re.Match[str]:
        pat = re.compile(pattern) if isinstance(pattern, str) else pattern
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for ln in list(self.lines):
                m = pat.search(ln)
                if m:
                    return m
            if self.p.poll() is not None and not self._t.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pat.pattern!r}; got: {self.lines}")

    def stop(self, sig: int = signal.SIGTERM) -> int:
        if self.p.poll() is None:
            self.p.send_signal(sig)
        try:
            rc = self.p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.p.kill()
            raise
        self._t.join(5)
        return rc


def _sender_script(port: int, frames: str, n: int, period_s: float) -> list[str]:
    """A python-can script that sends ``frames`` (a Python expression of messages) ``n`` times."""
    code = (
        "import can, time\n"
        "from bench.codec.frames import BenchCodec\n"
        "codec = BenchCodec()\n"
        f"b = can.Bus(interface='socketcand', host='127.0.0.1', port={port}, channel='can0')\n"
        f"for i in range({n}):\n"
        f"    for m in {frames}:\n"
        "        b.send(m)\n"
        f"    time.sleep({period_s})\n"
        "b.shutdown()\n"
    )
    return [PY, "-c", code]


def test_bench_hub_refuses_a_non_loopback_address(capsys):
    assert main(["hub", "0.0.0.0:29536"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: 0.0.0.0: not a loopback address")
    assert "--listen-address 0.0.0.0" in err[0]


def test_bench_hub_address_and_channel_flags(capsys):
    assert main(["hub", "1", "--port", "2"]) == 2
    assert "give the port once" in capsys.readouterr().err
    assert main(["hub", "--channel", "a=", "--port", "0"]) == 2
    assert "expected NAME or NAME=BUS" in capsys.readouterr().err
    assert main(["hub", "localhost", "--port", "0", "--channel", "can0", "--channel", "can1", "--duration", "0.2"]) == 0
    err = capsys.readouterr().err
    assert re.search(r"serving channel can0 \(in-process bus.*as socketcand on localhost:\d+", err)
    assert "serving channel can1" in err and "0 client(s) now, 0 in all" in err


def test_bench_hub_two_scripts_and_sigterm(tmp_path):
    hub = HubProcess("--stats-json", str(tmp_path / "hub.json"))
    try:
        a = can.Bus(interface="socketcand", host="127.0.0.1", port=hub.port, channel="can0")
        b = can.Bus(interface="socketcand", host="127.0.0.1", port=hub.port, channel="can0")
        try:
            a.send(can.Message(arbitration_id=0x10, data=b"\x01", is_extended_id=False))
            b.send(can.Message(arbitration_id=0x18DAF110, data=b"\x02\x03", is_extended_id=True))
            got_b, got_a = b.recv(5.0), a.recv(5.0)
            assert (got_b.arbitration_id, bytes(got_b.data)) == (0x10, b"\x01")
            assert (got_a.arbitration_id, got_a.is_extended_id, bytes(got_a.data)) == (0x18DAF110, True, b"\x02\x03")
            hub.wait_line(r"joined channel can0")
        finally:
            a.shutdown()
            b.shutdown()
        hub.wait_line(r"left channel can0 \(closed by the client\): 1 frame\(s\) sent to it, 0 dropped, 1 from it")
    finally:
        rc = hub.stop(signal.SIGTERM)
    assert rc == 0
    assert re.search(r"2 in all; 2 bus frame\(s\), 2 sent to clients, 0 dropped", hub.lines[-1])
    doc = json.loads((tmp_path / "hub.json").read_text())
    assert doc["clients_total"] == 2 and doc["frames_from_clients"] == 2 and doc["dropped"] == 0


def test_sigint_stops_the_hub_and_closes_its_clients():
    hub = HubProcess()
    c = can.Bus(interface="socketcand", host="127.0.0.1", port=hub.port, channel="can0")
    try:
        hub.wait_line("joined channel can0")
        assert hub.stop(signal.SIGINT) == 0
        assert any("left channel can0 (hub stopped)" in ln for ln in hub.lines)
    finally:
        c.shutdown()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_can_viewer_attaches_to_the_hub(root):
    hub = HubProcess()
    viewer = Tmux(
        f"{shlex.quote(PY)} -m can.viewer -i socketcand -c can0 --bus-kwargs host=127.0.0.1 port={hub.port}",
        100,
        30,
        cwd=str(root),
    )
    sender = None
    try:
        hub.wait_line("joined channel can0")  # the viewer
        frames = "[can.Message(arbitration_id=0x123, data=[i % 256, 0xAB, 0xCD], is_extended_id=False)]"
        sender = subprocess.Popen(_sender_script(hub.port, frames, 400, 0.02), cwd=root)
        screen = viewer.wait_for(lambda t: re.search(r"0x123\s+3\s+[0-9A-F]{2} AB CD", t) is not None)
        count = int(re.search(r"^(\d+)\s+\S+\s+\S+\s+0x123", screen, re.M).group(1))
        assert count > 0
    finally:
        viewer.close()
        if sender is not None:
            sender.kill()
            sender.wait()
        hub.stop()
    # the viewer was a client of its own, and frames were sent to it
    left = [ln for ln in hub.lines if "left channel can0" in ln]
    assert any(int(re.search(r"(\d+) frame\(s\) sent to it", ln).group(1)) > 0 for ln in left)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_cantools_monitor_attaches_to_the_hub(root):
    cantools = shutil.which("cantools", path=str(__import__("pathlib").Path(PY).parent))
    if cantools is None:
        pytest.skip("cantools' console script is not installed beside this Python")
    hub = HubProcess()
    monitor = Tmux(
        f"{shlex.quote(cantools)} monitor dbc/bench.dbc -i socketcand -c can0 "
        f"--bus-kwargs host=127.0.0.1 port={hub.port}",
        120,
        30,
        cwd=str(root),
    )
    sender = None
    try:
        hub.wait_line("joined channel can0")
        frames = "[codec.encode('BENCH_SOC', {'SocSim': 77.5, 'EnergyUsed': 0.25, 'Distance': 3.5})]"
        sender = subprocess.Popen(_sender_script(hub.port, frames, 400, 0.02), cwd=root)
        screen = monitor.wait_for(lambda t: "BENCH_SOC(" in t and "SocSim: 77.5 %" in t)
        assert "Distance: 3.5 km" in screen
        assert re.search(r"Received: [1-9]\d*, Discarded: 0, Errors: 0", screen)
    finally:
        monitor.close()
        if sender is not None:
            sender.kill()
            sender.wait()
        hub.stop()


_LISTENER = r"""
import sys, time
from bench.bus.spec import open_bus
bus = open_bus(sys.argv[1])
out = open(sys.argv[2], "w")
print("listening", flush=True)
last = time.monotonic()
start = last
while time.monotonic() - last < 3.0 and time.monotonic() - start < 120:
    m = bus.recv(0.2)
    if m is None:
        continue
    last = time.monotonic()
    out.write(f"{m.timestamp:.6f} {m.arbitration_id:X} {bytes(m.data).hex()}\n")
out.close()
bus.shutdown()
"""


@pytest.mark.slow
def test_bench_run_serve_shows_a_second_process_the_same_frames(short_drives, root, tmp_path):
    """bench run in one process (the in-process bus), a python-can client joined through
    'socketcand:127.0.0.1:PORT' in another: every frame the bench's own bus carried after the
    client joined reaches it, with the same timestamp, id and data."""
    rec = tmp_path / "bench_bus.log"
    got = tmp_path / "client.txt"
    run = subprocess.Popen(
        [
            PY,
            "-m",
            "bench",
            "run",
            str(short_drives["electric"]),
            "--vehicle",
            "dbc/c30_electric.yaml",
            "--plant",
            "c30_electric",
            "--no-offline",
            "--speed",
            "2",
            "--duration",
            "12",
            "--record",
            str(rec),
            "--serve",
            "127.0.0.1:0",
            "--json",
            str(tmp_path / "run.json"),
            "--quiet",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=root,
    )
    assert run.stderr is not None
    port = None
    err_lines = []
    for line in run.stderr:
        err_lines.append(line)
        m = SERVING.search(line)
        if m:
            port = int(m.group(1))
            break
    assert port is not None, "".join(err_lines)
    listener = subprocess.run(
        [PY, "-c", _LISTENER, f"socketcand:127.0.0.1:{port}", str(got)], capture_output=True, text=True, timeout=150
    )
    assert listener.returncode == 0, listener.stderr
    out, err = run.communicate(timeout=120)
    assert run.returncode == 0, err
    client = got.read_text().splitlines()
    assert len(client) > 1000
    bench_bus = []
    for ln in rec.read_text().splitlines():
        ts, _, frame = ln.split()[:3]  # (TS) CHANNEL ID#DATA [R|T]
        can_id, _, data = frame.partition("#")
        bench_bus.append(f"{ts.strip('()')} {int(can_id, 16):X} {data.lower()}")
    first = bench_bus.index(client[0])
    assert bench_bus[first : first + len(client)] == client
    hub = json.loads((tmp_path / "run.json").read_text())["nodes"]["hub"]
    assert hub["dropped"] == 0 and hub["clients_total"] == 1
    assert hub["frames_to_clients"] == len(client)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_bench_dash_in_a_second_process_shows_the_served_runs_frames(short_drives, root, tmp_path):
    """bench run --serve in one process, bench dash --bus socketcand:… in a second one (tmux):
    the dashboard's frame table has a row for every id the run's own bus carried."""
    rec = tmp_path / "bench_bus.log"
    run = subprocess.Popen(
        [PY, "-m", "bench", "run", str(short_drives["electric"]), "--vehicle", "dbc/c30_electric.yaml",
         "--plant", "c30_electric", "--no-offline", "--speed", "2", "--duration", "25", "--record", str(rec),
         "--serve", "127.0.0.1:0", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=root,
    )  # fmt: skip
    dash = None
    try:
        assert run.stderr is not None
        port = None
        for line in run.stderr:
            m = SERVING.search(line)
            if m:
                port = int(m.group(1))
                break
        assert port is not None
        dash = Tmux(
            f"env -u COLUMNS -u LINES {shlex.quote(PY)} -m bench dash --bus socketcand:127.0.0.1:{port} "
            "--vehicle dbc/c30_electric.yaml; sleep 30",
            160,
            48,
            cwd=root,
        )
        dash.wait_for(lambda t: "BENCH_" in t, 60)
        dash.keys("2")  # the frame table
        screen = dash.wait_for(lambda t: re.search(r"(\d+) of \1 rows", t) is not None and "BENCH_FEXT" in t, 60)
        time.sleep(3.0)  # every id of the run seen (the slowest bench frames cycle in 1 s)
        screen = dash.capture()
        rows = int(re.search(r"(\d+) of (\d+) rows", screen).group(2))
    finally:
        if dash is not None:
            dash.close()
        run.send_signal(signal.SIGTERM)
        run.communicate(timeout=60)
    ids = {ln.split()[2].partition("#")[0] for ln in rec.read_text().splitlines() if ln.startswith("(")}
    assert rows == len(ids), (rows, sorted(ids), screen)

"""Every long-running command stops on SIGTERM (and SIGINT) within a second or so, with its
outputs readable and no ``.tmp.*`` file left (issue 15).

Each command runs as a ``bench`` subprocess on a python-can virtual bus of its own. The signal
is sent once the command obeys it: the real-time nodes print their start line only then; for
the offline commands the test waits until the process has a SIGTERM handler
(``SigCgt`` in ``/proc/PID/status``: ``bench`` installs it first thing) and is computing. The
bound asserted is a generous :data:`DEADLINE_S`: on a loaded machine (load 10 on 2 cores) the
nodes exit 0.6-1.1 s after the signal, a sweep up to 2.3 s (the interpreter's own teardown after
the table is written); docs/commands give the figures.
"""

from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time
import uuid

import can
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
REC = str(ROOT / "recordings/N.blf")
REC_S = str(ROOT / "recordings/S.blf")
#: How long a command may take to exit after the signal before the test fails [s].
DEADLINE_S = 10.0
#: How long a command may take to start (imports in a loaded machine) [s].
START_S = 90.0

pytestmark = pytest.mark.slow


def _start(argv: list[str], tmp_path: pathlib.Path) -> tuple[subprocess.Popen, pathlib.Path, pathlib.Path]:
    out, err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    # files, not pipes: a child process holding a pipe open must not count as "still running"
    with open(out, "w") as fo, open(err, "w") as fe:
        p = subprocess.Popen(
            [sys.executable, "-m", "bench", *argv],
            stdout=fo,
            stderr=fe,
            stdin=subprocess.DEVNULL,
            cwd=ROOT,
            env=dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT), COLUMNS="100", LINES="40"),
        )
    return p, out, err


def _wait_for(p: subprocess.Popen, what, err: pathlib.Path) -> None:
    t_end = time.monotonic() + START_S
    while not what():
        if p.poll() is not None:
            pytest.fail(f"exited early ({p.returncode}): {err.read_text()}")
        if time.monotonic() > t_end:
            p.kill()
            p.wait()
            pytest.fail(f"did not start within {START_S:g} s: {err.read_text()}")
        time.sleep(0.05)


def _handles_sigterm(pid: int) -> bool:
    for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    return False


def _children(pid: int) -> list[str]:
    try:
        return pathlib.Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:  # gone
        return []


def _signal_and_wait(p: subprocess.Popen, sig: int) -> float:
    t0 = time.monotonic()
    p.send_signal(sig)
    try:
        p.wait(timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        pytest.fail(f"still running {DEADLINE_S:g} s after {signal.Signals(sig).name}")
    return time.monotonic() - t0


def _no_temporary_files(folder: pathlib.Path) -> None:
    assert [f.name for f in folder.iterdir() if f.name.startswith(".tmp.")] == []


NODES = {
    "replay": (["replay", REC, "--bus", "{bus}", "--stats-json", "{tmp}/stats.json"], "replaying"),
    "record": (["record", "{tmp}/rec.blf", "--bus", "{bus}"], "recording"),
    "estimate": (
        ["estimate", "--vehicle", "c30_electric", "--bus", "{bus}", "--stats-json", "{tmp}/stats.json"],
        "estimate: ",
    ),
    "plant": (["plant", "--plant", "c30_electric", "--bus", "{bus}", "--stats-json", "{tmp}/stats.json"], "plant: "),
    "ecu-bms": (["ecu", "bms", "--bus", "{bus}"], "bench ecu bms: on"),
    "ecu-inverter-babble": (
        ["ecu", "inverter", "--bus", "{bus}", "--fault", "babble", "--babble-hz", "10000", "--fault-message", "all"],
        "bench ecu inverter: on",
    ),
}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "sigint"])
@pytest.mark.parametrize("node", sorted(NODES))
def test_a_node_stops_on_a_signal_and_writes_its_summary(tmp_path, node, sig):
    argv, ready = NODES[node]
    bus = f"virtual:sig-{uuid.uuid4().hex[:8]}"
    argv = [a.format(bus=bus, tmp=tmp_path) for a in argv]
    p, out, err = _start(argv, tmp_path)
    _wait_for(p, lambda: ready in err.read_text(), err)
    time.sleep(0.3)  # a few steps
    _signal_and_wait(p, sig)
    text = err.read_text()
    assert p.returncode == 0, text
    assert "Traceback" not in text
    if "--stats-json" in argv:
        assert json.loads((tmp_path / "stats.json").read_text())  # the summary, complete
    if node == "record":
        with can.BLFReader(str(tmp_path / "rec.blf")) as rd:
            assert list(rd) == []  # nothing on its own bus, but a finished, readable file
    if node.startswith("ecu"):
        assert " frames (" in text.splitlines()[-1]  # "bench ecu ...: sent N frames (...)"
    _no_temporary_files(tmp_path)


def test_the_babble_fault_honours_duration(tmp_path):
    # babbling at the bus's full rate on every message, the emulator still ends on time
    bus = f"virtual:sig-{uuid.uuid4().hex[:8]}"
    argv = ["ecu", "bms", "--bus", bus, "--fault", "babble", "--babble-hz", "5319", "--fault-message", "all"]
    p, out, err = _start([*argv, "--duration", "1.5"], tmp_path)
    _wait_for(p, lambda: "bench ecu bms: on" in err.read_text(), err)
    t0 = time.monotonic()
    p.wait(timeout=1.5 + DEADLINE_S)
    assert time.monotonic() - t0 < 1.5 + DEADLINE_S
    assert p.returncode == 0, err.read_text()
    n = int(err.read_text().split("sent ")[1].split(" frames")[0])
    assert 0 < n <= 2 * 5319 * 1.5 + 1000  # two messages babbled: never more than the rate allows


def test_the_dashboard_stops_on_sigterm(tmp_path):
    import pty

    bus = f"virtual:sig-{uuid.uuid4().hex[:8]}"
    master, slave = pty.openpty()  # a terminal, so the dashboard draws as it runs
    err = tmp_path / "stderr.txt"
    with open(err, "w") as fe:
        p = subprocess.Popen(
            [sys.executable, "-m", "bench", "dash", "--bus", bus],
            stdin=slave,
            stdout=slave,
            stderr=fe,
            cwd=ROOT,
            env=dict(os.environ, PYTHONPATH=str(ROOT), TERM="xterm", COLUMNS="100", LINES="40"),
        )
    os.close(slave)
    screen = bytearray()

    def drawn() -> bool:
        import select

        while select.select([master], [], [], 0)[0]:
            try:
                screen.extend(os.read(master, 65536))
            except OSError:
                break
        return b"xev-bench dash" in screen

    try:
        _wait_for(p, drawn, err)
        _signal_and_wait(p, signal.SIGTERM)
    finally:
        os.close(master)
    assert p.returncode == 0, err.read_text()
    assert "Traceback" not in err.read_text()


def test_an_in_process_run_stops_on_sigterm(tmp_path):
    rec = tmp_path / "run.blf"
    argv = ["run", REC, "--vehicle", "c30_electric", "--plant", "c30_electric", "--no-offline", "--quiet"]
    p, out, err = _start([*argv, "--record", str(rec)], tmp_path)
    _wait_for(p, lambda: rec.exists() and rec.stat().st_size > 0, err)
    _signal_and_wait(p, signal.SIGTERM)
    assert p.returncode == 143, err.read_text()
    assert "interrupted: all nodes stopped" in err.read_text()
    with can.BLFReader(str(rec)) as rd:
        assert sum(1 for _ in rd) > 0


OFFLINE = {
    "simulate": (
        ["simulate", REC, "--vehicle", "c30_electric", "--plant", "c30_electric", "--csv", "{tmp}/out.csv"],
        "out.csv",
    ),
    "forces": (["forces", REC, REC_S, "--vehicle", "c30_electric", "--csv", "{tmp}/forces"], "forces"),
    "synth": (["synth", "--route", "torslanda-saro", "--out", "{tmp}/drive.blf"], "drive.blf"),
    "sweep": (
        [
            "sweep",
            REC,
            "--vehicle",
            "dbc/c30_electric.yaml",
            "--plant",
            "c30_electric",
            "--set",
            "motor.torque_scale=0.8,0.9,1.0,1.1,1.2,1.3",
            "--workers",
            "1",
            "--out",
            "{tmp}/sweep.csv",
        ],
        "sweep.csv",
    ),  # fmt: skip
}


@pytest.mark.parametrize("command", sorted(OFFLINE))
def test_an_offline_command_stops_on_sigterm_while_computing(tmp_path, command):
    argv, output = OFFLINE[command]
    argv = [a.format(tmp=tmp_path) for a in argv]
    p, out, err = _start(argv, tmp_path)
    if command == "sweep":
        # the pool's worker processes (children of the forkserver, a child) are up: simulating
        _wait_for(p, lambda: any(_children(int(c)) for c in _children(p.pid)), err)
        time.sleep(1.0)
    else:
        _wait_for(p, lambda: _handles_sigterm(p.pid), err)
        # imports done, reading or computing; simulate (compiled plant) takes about 4 s in all,
        # so it is signalled earlier, before it can be shutting down (where SIGTERM is SIG_DFL again)
        time.sleep(2.0 if command == "simulate" else 4.0)
    if p.poll() is not None:
        pytest.skip(f"{command} finished before the signal")
    _signal_and_wait(p, signal.SIGTERM)
    text = err.read_text()
    assert p.returncode == 143, text
    assert "Traceback" not in text
    _no_temporary_files(tmp_path)
    target = tmp_path / output
    if command == "sweep":
        assert target.read_text().startswith("key,status,")  # the table so far, readable
    elif command == "forces":
        assert not target.exists() or all(not f.name.startswith(".tmp.") for f in target.iterdir())
    else:
        assert not target.exists()  # not half-written

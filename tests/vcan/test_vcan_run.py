"""`bench run` on a kernel SocketCAN bus: replay, estimator, plant and recorder as separate processes.

Natively where vcan0 exists, otherwise in the QEMU guest. The guest's Python is 20-30x
slower and each node process imports numpy/scipy/cantools, so one run does everything:
the nodes must talk over the kernel bus (the recorder, a process of its own, sees the
estimator's and the plant's frames), then the plant process is killed, and the run must
report it, stop every node with exit code 1 and leave the recording readable.
"""

from __future__ import annotations

import signal
import subprocess
import time

import can
import pytest

from vcan_helpers import bench, timeout_s

# each node process imports numpy/scipy/cantools on the guest's emulated CPU: minutes, not seconds
pytestmark = [pytest.mark.vcan, pytest.mark.slow, pytest.mark.timeout(1200)]


def test_bench_run_as_processes_on_vcan0_and_a_killed_node(vcan0, root, tmp_path):
    from bench.codec.frames import BenchCodec

    codec = BenchCodec()
    rec = tmp_path / "run.blf"
    argv = bench(
        "run",
        str(root / "recordings" / "N.blf"),
        "--vehicle",
        str(root / "dbc/c30_electric.yaml"),
        "--plant",
        "c30_electric",
        "--bus",
        "vcan0",
        "--speed",
        "1",
        "--no-offline",
        "--listen-before-tx",
        "0.2",
        "--startup-timeout",
        "600",
        "--quiet",
        "--record",
        str(rec),
    )
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        # the plant reports RUN only once BENCH_FEXT crossed the kernel bus from the estimator's
        # process, which needs the replay's frames to have reached the estimator's
        status_id = codec.frame_id("BENCH_STATUS_PLANT")
        running = False
        deadline = time.monotonic() + timeout_s(60, 600)
        with can.Bus(interface="socketcan", channel="vcan0") as bus:
            while not running and time.monotonic() < deadline and p.poll() is None:
                m = bus.recv(1.0)
                if m is not None and m.arbitration_id == status_id:
                    running = codec.decode(m)[1]["NodeState"] == 1
        assert running, f"the plant never ran on estimator frames over vcan0 (exit {p.poll()})"
        subprocess.run(["pkill", "-KILL", "-f", "bench.orchestrate.node plant"], check=False)  # the plant process
        _, err = p.communicate(timeout=timeout_s(30, 120))
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGKILL)
            p.wait()
    assert p.returncode == 1, err[-2000:]
    assert "node plant died" in err
    with can.BLFReader(str(rec)) as rd:  # stopped by the supervisor: complete and readable
        frames = list(rd)
    ids = {m.arbitration_id for m in frames}
    for name in ("BENCH_FEXT", "BENCH_SOC", "BENCH_STATUS_PLANT", "BENCH_STATUS_EST"):
        assert codec.frame_id(name) in ids, name
    states = {codec.decode(m)[1]["NodeState"] for m in frames if m.arbitration_id == status_id}
    assert 1 in states, states  # the recorder, a process of its own, saw it too

"""`bench run` on a kernel SocketCAN bus: replay, estimator, plant and recorder as separate processes.

Natively where vcan0 exists, otherwise in the QEMU guest. The guest's Python is 20-30x
slower and each node process imports numpy/scipy/cantools, so the drive is cut to a few
seconds (--duration) and the offline comparison is skipped; the tests assert that the
processes talk over the kernel bus, and that a node that dies stops the run with exit 1.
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

STARTUP_S = "600"  # node processes importing numpy/scipy in the guest


def _run_argv(root, tmp_path, *extra):
    return bench("run", str(root / "recordings" / "N.blf"), "--vehicle", str(root / "dbc/c30_electric.yaml"),
                 "--plant", "c30_electric", "--bus", "vcan0", "--speed", "1", "--no-offline",
                 "--listen-before-tx", "0.2", "--startup-timeout", STARTUP_S, "--quiet", *extra)


def test_bench_run_separate_processes_on_vcan0(vcan0, root, tmp_path):
    import json

    rec = tmp_path / "run.blf"
    out = tmp_path / "run.json"
    r = subprocess.run(_run_argv(root, tmp_path, "--duration", "4", "--record", str(rec), "--json", str(out)),
                       capture_output=True, text=True, timeout=timeout_s(60, 1200), stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads(out.read_text())
    nodes = rep["nodes"]
    assert nodes["plant"]["steps"] > 0 and nodes["estimate"]["steps"] > 0
    assert nodes["plant"]["rx_frames"] > 0  # BENCH_FEXT crossed the kernel bus from the estimator's process
    assert rep["realtime"]["e_batt_sim_kwh"] > 0
    from bench.frames import BenchCodec

    codec = BenchCodec()
    with can.BLFReader(str(rec)) as rd:
        ids = {m.arbitration_id for m in rd}
    for name in ("BENCH_FEXT", "BENCH_SOC", "BENCH_BATT", "BENCH_STATUS_PLANT"):
        assert codec.frame_id(name) in ids, name


def test_a_killed_node_stops_the_run_with_exit_1(vcan0, root, tmp_path):
    p = subprocess.Popen(_run_argv(root, tmp_path, "--duration", "600"), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout_s(60, 600)
        from bench.frames import BenchCodec

        soc_id = BenchCodec().frame_id("BENCH_SOC")
        with can.Bus(interface="socketcan", channel="vcan0") as bus:
            while time.monotonic() < deadline:
                m = bus.recv(1.0)
                if m is not None and m.arbitration_id == soc_id:
                    break
            else:
                pytest.fail("the plant never published BENCH_SOC")
        subprocess.run(["pkill", "-KILL", "-f", "bench plant --bus vcan0"], check=False)
        _, err = p.communicate(timeout=timeout_s(30, 60))
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGKILL)
            p.wait()
    assert p.returncode == 1
    assert "node plant died" in err

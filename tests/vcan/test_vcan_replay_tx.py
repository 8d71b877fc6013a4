"""The replay's transmit guard on a kernel bus: candump on vcan0 is the independent listener of a
multi-process ``bench run`` (replay, estimator and plant each a process) beside an emulated BMS
(``bench ecu``, a process too), with a session that owns ids the recording also carries (the
BMS's, the plant's, the estimator's). Not one frame outside the senders' allow-lists reaches the
bus, nor one of the recording's stale copies of the others' frames; the replay counts what it
dropped, per id. Natively where vcan0 exists, otherwise in the QEMU guest; no timing asserted."""

from __future__ import annotations

import json
import signal
import subprocess

import can
import pytest

from bench.hil.session_file import load_session
from tx_rig import OWNED, allowed_on_bus, outside, with_stale_frames, write_session
from vcan_helpers import Candump, StderrWatcher, bench, timeout_s

# each node process imports numpy/scipy/cantools on the guest's emulated CPU: minutes, not seconds
pytestmark = [pytest.mark.vcan, pytest.mark.slow, pytest.mark.timeout(1500)]


def _node_logs() -> str:
    """The last bench run's node logs (its temporary folder), for a failure message."""
    import glob
    import os

    runs = sorted(glob.glob("/tmp/bench-run-*"), key=os.path.getmtime)
    if not runs:
        return "(no node logs)"
    return "\n".join(f"{p}: {open(p).read()[-800:]}" for p in sorted(glob.glob(f"{runs[-1]}/*.err")))


def test_candump_sees_nothing_outside_the_allow_lists(vcan0, root, tmp_path):
    rec = tmp_path / "stale.blf"
    counts = with_stale_frames(root / "recordings" / "N.blf", rec, until_s=8.0)
    with can.BLFReader(str(rec)) as rd:
        rec_ids = {m.arbitration_id for m in rd}
    session_path = write_session(tmp_path / "s.yaml", vcan0, root, listen_s=0.2)
    allowed = allowed_on_bus(load_session(session_path), rec_ids)
    assert OWNED.keys() <= rec_ids and not OWNED.keys() & allowed["replay"]

    dump = Candump(tmp_path / "candump.log", vcan0).start()
    ecu = subprocess.Popen(
        bench("ecu", "--session", str(session_path), "--node", "bms_emulator"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    out = tmp_path / "run.json"
    try:
        watch = StderrWatcher(ecu)
        assert watch.wait_for("bench ecu bms", 120), watch.text[-2000:]
        argv = ["run", str(rec), "--vehicle", str(root / "dbc/c30_electric.yaml"), "--plant", "c30_electric"]
        # no --duration: the run ends when the replay has sent the whole 8 s recording (a replay
        # stopped by SIGTERM on the guest's starved CPU may not write its summary in time)
        argv += ["--bus", vcan0, "--session", str(session_path), "--speed", "1"]
        argv += ["--no-offline", "--listen-before-tx", "0.2", "--startup-timeout", "900", "--quiet"]
        run = subprocess.run(
            bench(*argv, "--json", str(out)),
            capture_output=True,
            text=True,
            stdin=subprocess.DEVNULL,
            timeout=timeout_s(60, 960),
        )
    finally:
        if ecu.poll() is None:
            ecu.send_signal(signal.SIGTERM)
            try:
                ecu.wait(timeout_s(10))
            except subprocess.TimeoutExpired:
                ecu.kill()
                ecu.wait()
        frames = dump.stop()
    assert run.returncode == 0, run.stderr[-3000:]
    doc = json.loads(out.read_text())
    assert "replay" in doc["nodes"], (doc["events"], run.stdout[-2000:], _node_logs())
    replay = doc["nodes"]["replay"]
    assert replay["frames_sent"] > 0 and replay["frames_failed"] == 0
    seen = [(f.arbitration_id, f.data) for f in frames]
    assert outside(seen, allowed) == []
    ids_seen = {i for i, _ in seen}
    # every sender was on the bus: the replay, the estimator (BENCH_FEXT), the plant (BMS_PackMeas), the BMS
    assert allowed["replay"] & ids_seen and {0x6A0, 0x518, 0x510} <= ids_seen
    refused = replay["refused_by_id"]
    assert set(refused) == {f"0x{i:X}" for i in OWNED}
    assert sum(refused.values()) == replay["frames_refused"] and all(
        n <= counts[int(k, 16)] for k, n in refused.items()
    )

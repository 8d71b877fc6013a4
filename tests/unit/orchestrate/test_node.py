"""bench run's node processes: each gets its typed job as JSON and runs the stage's API."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from bench.bus.spec import BusSettings
from bench.bus.txsafety import TxSafety
from bench.estimator.runner import EstimateJob
from bench.hil.runner import PlantJob
from bench.orchestrate.node import decode, encode, node_argv
from bench.recording.recorder import RecordJob
from bench.replay.runner import ReplayJob

BUS = BusSettings("vcan0", bitrate=500_000, fd=True, data_bitrate=2_000_000)
TX = TxSafety(allow_tx=True, listen_before_tx_s=0.2)


@pytest.mark.parametrize(
    "kind, job",
    [
        (
            "replay",
            ReplayJob(
                recordings=["a.blf", "b.blf"],
                bus=BUS,
                maps=[("1", "vcan1")],
                speed=2.5,
                commands=False,
                keys=False,
                include="0x100-0x1FF",
                tx=TX,
                refuse_ids=[0x510, 0x6A0],
            ),
        ),
        ("estimate", EstimateJob(vehicle="c30_electric", bus=BUS, tx=TX, drive_kgm2=0.0, time_scale=10.0)),
        (
            "plant",
            PlantJob(
                plant="c30_electric",
                session="s.yaml",
                node="plant",
                bus=BUS,
                tx=TX,
                soc_initial=0.8123456789,
                sets=["motor.torque_scale=0.8"],
                time_scale=10.0,
            ),
        ),
        ("record", RecordJob(out="out.blf", bus=BusSettings("vcan0"), include="0x500")),
    ],
)
def test_jobs_round_trip_through_json(kind, job):
    k, back, stats = decode(encode(kind, job, "/tmp/x.json"))
    assert (k, back, stats) == (kind, job, "/tmp/x.json")
    assert type(back.bus) is BusSettings


def test_a_job_of_the_wrong_kind_is_refused():
    with pytest.raises(TypeError, match="a plant node takes a PlantJob"):
        encode("plant", RecordJob(out="x.blf"))


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(p) for p in sys.path if p])
    return env


def test_replay_node_process_writes_its_stats(data_dir, vchannel, tmp_path):
    stats = tmp_path / "replay.json"
    job = ReplayJob(
        recordings=[str(data_dir / "replay_mixed.blf")],
        bus=BusSettings(f"virtual:{vchannel}"),
        speed=float("inf"),
        commands=False,
        keys=False,
    )
    p = subprocess.run(node_argv("replay", job, str(stats)), capture_output=True, text=True, timeout=120, env=_env())
    assert p.returncode == 0, p.stderr
    doc = json.loads(stats.read_text())
    assert doc["frames_sent"] > 0 and doc["frames_failed"] == 0 and doc["speed"] == "max"


def test_node_process_error_is_one_line_with_the_exit_code(tmp_path):
    job = ReplayJob(recordings=[str(tmp_path / "nosuch.blf")], bus=BusSettings("virtual:x"), keys=False)
    p = subprocess.run(node_argv("replay", job), capture_output=True, text=True, timeout=120, env=_env())
    assert p.returncode == 2
    assert p.stderr.startswith("error: ") and "nosuch.blf: no such file" in p.stderr and p.stderr.count("\n") == 1


def test_plant_node_process_runs_for_its_duration(vchannel, tmp_path):
    stats = tmp_path / "plant.json"
    job = PlantJob(plant="c30_electric", bus=BusSettings(f"virtual:{vchannel}"), duration_s=0.3)
    p = subprocess.run(node_argv("plant", job, str(stats)), capture_output=True, text=True, timeout=120, env=_env())
    assert p.returncode == 0, p.stderr
    assert json.loads(stats.read_text())["steps"] == 30


def test_plant_node_process_stops_on_sigterm_and_writes_its_summary(vchannel, tmp_path):
    stats = tmp_path / "plant.json"
    job = PlantJob(plant="c30_electric", bus=BusSettings(f"virtual:{vchannel}"))
    p = subprocess.Popen(
        node_argv("plant", job, str(stats)), stderr=subprocess.PIPE, text=True, env=_env(), start_new_session=True
    )
    try:
        assert p.stderr is not None
        first = p.stderr.readline()  # the start line: printed once the node obeys SIGTERM
        assert first.startswith("plant: "), first
        time.sleep(0.2)  # a few steps
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, first + err
    assert json.loads(stats.read_text())["steps"] > 0


def test_a_node_whose_supervisor_died_stops_itself_and_writes_its_summary(vchannel, tmp_path):
    """A supervisor killed with SIGKILL leaves no orphan node running on the bus: the node sees it
    was re-parented and stops as on SIGTERM, summary written."""
    stats = tmp_path / "plant.json"
    pid_file = tmp_path / "node.pid"
    job = PlantJob(plant="c30_electric", bus=BusSettings(f"virtual:{vchannel}"))
    # a stand-in supervisor: starts the node, waits for its start line, then dies at once
    supervisor = (
        "import subprocess, sys, os\n"
        f"p = subprocess.Popen({node_argv('plant', job, str(stats))!r}, stderr=subprocess.PIPE, text=True)\n"
        f"open({str(pid_file)!r}, 'w').write(str(p.pid))\n"
        "p.stderr.readline()\n"
        "os._exit(0)\n"
    )
    subprocess.run([sys.executable, "-c", supervisor], timeout=120, env=_env(), check=True)
    pid = int(pid_file.read_text())
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(pid, signal.SIGKILL)
        pytest.fail("the orphaned node kept running")
    assert json.loads(stats.read_text())["steps"] > 0  # stopped cleanly, as on SIGTERM

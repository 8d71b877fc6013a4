"""`bench replay` and `bench record` on a kernel SocketCAN bus, with can-utils as peers.

Natively where vcan0 exists, otherwise in the QEMU guest (tests/vm); see vcan_support.
Recordings are small (about a thousand frames) because Python in the guest is 20-30x
slower; the tests assert frames, counts and exit codes, never timing.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import signal
import subprocess
import time

import pytest

from vcan_helpers import (
    Candump,
    Frame,
    StderrWatcher,
    bench,
    make_messages,
    read_frames,
    run,
    timeout_s,
    wait_frames,
    write_blf,
    write_canplayer_log,
)

pytestmark = pytest.mark.vcan


def _need_command(name: str) -> None:
    if importlib.util.find_spec(f"bench.cli.{name}") is None:
        pytest.skip(f"bench {name} not available")


def _need_tool(name: str) -> None:
    if shutil.which(name) is None:
        pytest.skip(f"{name} not found (apt: can-utils)")


def _span(msgs) -> float:
    return msgs[-1].timestamp - msgs[0].timestamp


@pytest.fixture(scope="module")
def small_log(tmp_path_factory):
    """800 frames at ~150 frames/s (5.3 s): 11/29-bit ids, DLC 0-8, remote and CAN FD frames.
    The rate leaves a python-can receiver in the loaded guest (~400 frames/s) a margin."""
    msgs = make_messages(800, 150.0, seed=11)
    return write_blf(tmp_path_factory.mktemp("log") / "small.blf", msgs), msgs


@pytest.fixture(scope="module")
def bench_replay_seen(tmp_path_factory, small_log):
    """What candump saw while `bench replay --speed max` played small_log onto vcan0 (run once)."""
    _need_command("replay")
    _need_tool("candump")
    from vcan_support import vcan_status

    ok, why = vcan_status("vcan0")
    if not ok:
        pytest.skip(f"vcan0: {why}")
    path, msgs = small_log
    d = tmp_path_factory.mktemp("replay")
    dump = Candump(d / "candump.log").start()
    try:
        res = run(
            bench("replay", str(path), "--bus", "vcan0", "--fd", "--speed", "max", "--stats-json", str(d / "s.json")),
            host_s=5,
        )
    finally:
        seen = dump.stop()
    return res, json.loads((d / "s.json").read_text()) if (d / "s.json").exists() else None, seen


def test_candump_sees_exactly_the_frames_of_the_log(bench_replay_seen, small_log):
    res, stats, seen = bench_replay_seen
    _, msgs = small_log
    assert res.returncode == 0, res.stderr
    assert stats["frames_sent"] == len(msgs) and stats["frames_failed"] == 0
    assert seen == [Frame.of(m) for m in msgs]


def test_canplayer_and_bench_replay_put_the_same_frames_on_the_bus(tmp_path, bench_replay_seen, small_log, vcan0):
    _need_tool("canplayer")
    _, msgs = small_log
    conv = write_canplayer_log(tmp_path / "small.canplayer.log", msgs, channel=vcan0)
    dump = Candump(tmp_path / "candump.log", vcan0).start()
    try:
        res = run(["canplayer", "-t", "-I", str(conv)], host_s=5)
    finally:
        seen_canplayer = dump.stop()
    assert res.returncode == 0, res.stderr
    _, _, seen_bench = bench_replay_seen
    assert len(seen_canplayer) == len(msgs)
    assert seen_canplayer == seen_bench


def test_replay_to_vcan0_and_record_is_a_round_trip(tmp_path, small_log, vcan0):
    """bench record hears on vcan0 exactly what bench replay --speed 1 puts there, paced by the log."""
    _need_command("replay")
    _need_command("record")
    path, msgs = small_log
    out = tmp_path / "rec.blf"
    rec = subprocess.Popen(
        bench("record", "--bus", vcan0, "--fd", str(out)),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    watch = StderrWatcher(rec)
    try:
        assert watch.wait_for("recording", host_s=4), f"bench record did not start: {watch.text}"
        res = run(
            bench("replay", str(path), "--bus", vcan0, "--fd", "--stats-json", str(tmp_path / "s.json")),
            host_s=5,
            realtime_s=_span(msgs),
        )
        assert res.returncode == 0, res.stderr
        # every frame is in the recorder's socket by now; give it time to take them out
        time.sleep(max(0.5, timeout_s(0.1)))
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout_s(10))
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    watch.join(5)
    assert rec.returncode == 0, watch.text
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["frames_sent"] == len(msgs) and stats["frames_failed"] == 0
    got = read_frames(out)
    assert [Frame.of(m) for m in got] == [Frame.of(m) for m in msgs]
    # --speed 1 is paced by the log: the frames cannot all arrive faster than it spans
    assert _span(got) >= 0.8 * _span(msgs)


def test_recorder_reads_what_cangen_sends(tmp_path, vcan0):
    """bench record logs exactly the frames candump sees from cangen's mix (11/29-bit, RTR, FD, BRS)."""
    _need_command("record")
    _need_tool("cangen")
    _need_tool("candump")
    n = 300
    out = tmp_path / "cangen.blf"
    dump = Candump(tmp_path / "candump.log", vcan0).start()
    rec = subprocess.Popen(
        bench("record", "--bus", vcan0, "--fd", str(out)),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    watch = StderrWatcher(rec)
    try:
        assert watch.wait_for("recording", host_s=4), f"bench record did not start: {watch.text}"
        gen = run(["cangen", vcan0, "-m", "-n", str(n), "-g", "6", "-p", "100"], host_s=4, realtime_s=n * 0.006)
        assert gen.returncode == 0, gen.stderr
        seen = dump.stop()
        time.sleep(max(0.5, timeout_s(0.1)))
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout_s(10))
    finally:
        dump.kill()
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    watch.join(5)
    assert rec.returncode == 0, watch.text
    assert len(seen) == n
    got = [Frame.of(m) for m in read_frames(out)]
    got = [f for f in got if not (f.arbitration_id == 0x1FFFFF5A and f.is_extended_id)]  # candump's markers
    assert got == seen
    assert {f.is_fd for f in got} == {True, False} and any(f.is_extended_id for f in got)


def test_speed_max_with_a_small_txqueue_loses_nothing(tmp_path, shaped_vcan0, net_admin):
    """On a bus that drains 100 frames/s through a 10-frame queue (slower than even the guest's
    emulated CPU sends), --speed max meets ENOBUFS, retries, and every frame arrives once, in order."""
    _need_command("replay")
    _need_tool("candump")
    msgs = make_messages(400, 1000.0, seed=5, fd=False)
    log = write_blf(tmp_path / "burst.blf", msgs)
    shaped_vcan0(100, queue_frames=10)
    dump = Candump(tmp_path / "candump.log", net_admin).start()
    try:
        res = run(
            bench("replay", str(log), "--bus", net_admin, "--speed", "max", "--stats-json", str(tmp_path / "s.json")),
            host_s=5,
            realtime_s=len(msgs) / 100,
        )
    finally:
        seen = dump.stop()
    assert res.returncode == 0, res.stdout + res.stderr
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["frames_sent"] == len(msgs)
    assert stats["frames_failed"] == 0
    assert stats["tx_retries"] > 0, "the 10-frame queue never filled: the test did not exercise ENOBUFS"
    assert seen == [Frame.of(m) for m in msgs]


def test_bus_going_down_mid_replay_is_reported_not_hung(tmp_path, net_admin):
    """`ip link set vcan0 down` during a replay: the frames not sent are counted and named,
    the exit code is 1, and the replay ends instead of hanging."""
    _need_command("replay")
    msgs = make_messages(1500, 300.0, seed=3, fd=False)  # ~5 s of log
    log = write_blf(tmp_path / "long.blf", msgs)
    stats_path = tmp_path / "s.json"
    proc = subprocess.Popen(
        bench("replay", str(log), "--bus", net_admin, "--stats-json", str(stats_path)),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_frames(net_admin, 100, host_s=4) == 100, "the replay never got going"
        down = subprocess.run(["ip", "link", "set", net_admin, "down"], capture_output=True, text=True)
        assert down.returncode == 0, down.stderr
        out, err = proc.communicate(timeout=timeout_s(10, _span(msgs)))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, out + err
    stats = json.loads(stats_path.read_text())
    assert stats["frames_failed"] > 0
    assert stats["frames_sent"] >= 100
    assert stats["frames_sent"] + stats["frames_failed"] + stats["frames_skipped"] == len(msgs)
    assert "could not be sent" in out + err

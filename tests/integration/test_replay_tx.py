"""The replay transmits through the same guard as every node, inside ``bench run`` too.

An independent listener (a python-can virtual bus of its own on the run's channel) sees the
replay, the estimator, the plant and an emulated BMS together in a ``bench run`` whose session
owns ids the recording also carries: not one frame outside their allow-lists, and not one of
the recording's stale copies of the others' frames.
"""

from __future__ import annotations

import json
import threading

import can
import pytest

from bench.bus.spec import open_bus
from bench.bus.txsafety import TxSafety, make_tx_guard
from bench.cli import main
from bench.codec.frames import BenchCodec
from bench.codec.protected import ProtectedDatabase
from bench.core.clock import MonotonicClock
from bench.ecu.bms import BmsEmulator
from bench.hil.session import DEFAULT_DBC
from bench.hil.session_file import load_session
from bench.orchestrate.run import Run, RunConfig
from tx_rig import OWNED, allowed_on_bus, outside, with_stale_frames, write_session


@pytest.fixture(scope="module")
def stale_drive(short_drives, tmp_path_factory):
    """The short electric drive's first 30 s with stale copies of frames the run's nodes own."""
    out = tmp_path_factory.mktemp("stale") / "stale.blf"
    counts = with_stale_frames(short_drives["electric"], out, until_s=30.0)
    return out, counts


def _ids(path):
    with can.BLFReader(str(path)) as rd:
        return {m.arbitration_id for m in rd}


@pytest.mark.slow
def test_run_on_a_virtual_bus_with_a_session_puts_nothing_outside_the_allow_lists(
    stale_drive, root, tmp_path, vchannel, capsys
):
    rec, counts = stale_drive
    spec = f"virtual:{vchannel}"
    session_path = write_session(tmp_path / "s.yaml", spec, root)
    session = load_session(session_path)
    allowed = allowed_on_bus(session, _ids(rec))
    assert OWNED.keys() & allowed["replay"] == set()  # the case: the recording holds ids others own

    db = ProtectedDatabase(DEFAULT_DBC["bms"])
    stop = threading.Event()
    out = tmp_path / "run.json"
    with open_bus(spec) as listener, open_bus(spec) as bms_bus:
        # the emulated BMS the session names, through its own guard
        guard = make_tx_guard(bms_bus, spec, session.allow_list("bms_emulator"), TxSafety(), name="bms")
        emu = BmsEmulator(db, guard)
        th = threading.Thread(target=emu.run, args=(bms_bus, MonotonicClock(), stop), daemon=True)
        th.start()
        try:
            argv = ["run", str(rec), "--vehicle", str(root / "dbc/c30_electric.yaml"), "--plant", "c30_electric"]
            argv += ["--bus", spec, "--session", str(session_path), "--speed", "5", "--duration", "12"]
            rc = main([*argv, "--no-offline", "--quiet", "--json", str(out)])
        finally:
            stop.set()
            th.join(5)
        seen = []
        while (m := listener.recv(0.0)) is not None:
            seen.append((m.arbitration_id, bytes(m.data)))
    assert rc == 0, capsys.readouterr().err
    assert emu.sent > 0 and guard.refused == 0
    assert outside(seen, allowed) == []
    ids_seen = {i for i, _ in seen}
    # every sender was there: the replay's vehicle frames, the estimator's, the plant's, the BMS's
    assert allowed["replay"] & ids_seen and 0x6A0 in ids_seen and 0x518 in ids_seen and 0x510 in ids_seen
    rep = json.loads(out.read_text())
    replay = rep["nodes"]["replay"]
    refused = replay["refused_by_id"]
    assert set(refused) == {f"0x{i:X}" for i in OWNED}  # dropped and counted, per id
    assert sum(refused.values()) == replay["frames_refused"] > 0 and replay["frames_failed"] == 0
    assert all(n <= counts[int(k, 16)] for k, n in refused.items())
    assert any("refused, never sent" in e and "0x510" in e for e in rep["events"])


@pytest.mark.slow
def test_in_process_run_drops_the_recordings_bench_frames(stale_drive, root):
    """No session: the replay drops every bench.dbc id (the live nodes own them), counted per id;
    the vehicle's frames all go out."""
    rec, counts = stale_drive
    cfg = RunConfig(
        recordings=[str(rec)],
        vehicle_path=str(root / "dbc/c30_electric.yaml"),
        plant="c30_electric",
        speed=20.0,
        offline=False,
        quiet=True,
    )
    r = Run(cfg)
    assert r.execute() == 0
    replay = r.report()["nodes"]["replay"]
    bench_ids = {i for i in OWNED if BenchCodec().knows(i)}
    assert replay["refused_by_id"] == {f"0x{i:X}": counts[i] for i in sorted(bench_ids)}
    # the BMS frames in the log are not the run's: without a session they are replayed
    with can.BLFReader(str(rec)) as rd:
        n_not_bench = sum(1 for m in rd if m.arbitration_id not in bench_ids)
    assert replay["frames_sent"] == n_not_bench and replay["frames_failed"] == 0
    assert any("refused, never sent" in e for e in r.events)


def test_replay_guard_and_the_replay_node_job(root, tmp_path):
    rec = str(root / "recordings" / "N.blf")
    base = dict(recordings=[rec], vehicle_path=str(root / "dbc/c30_electric.yaml"), plant="c30_electric")
    bench_ids = frozenset(BenchCodec().by_id)
    tx, refuse = Run(RunConfig(**base)).replay_guard()
    assert refuse == bench_ids and tx == TxSafety()
    session_path = write_session(tmp_path / "s.yaml", "vcan0", root, listen_s=0.25)
    session = load_session(session_path)
    r = Run(RunConfig(**base, bus="vcan0", session=str(session_path), allow_tx=True))
    tx, refuse = r.replay_guard()
    assert refuse == bench_ids | session.owned_ids("bench") and {0x510, 0x511, 0x518} <= refuse
    assert tx == TxSafety(allow_tx=True, listen_before_tx_s=0.25)  # the session's bus, --allow-tx added
    job, _ = r._node_jobs(tmp_path)["replay"]
    assert job.tx == tx and set(job.refuse_ids) == refuse


def test_duration_counts_from_the_replays_first_frame_not_an_ecus():
    from bench.orchestrate.run import RealtimeResults

    r = RealtimeResults()
    r.not_replayed = frozenset({0x510, 0x511})
    r.feed(can.Message(arbitration_id=0x510, is_extended_id=False, data=bytes(8)))  # the BMS, before the replay
    r.feed(can.Message(arbitration_id=BenchCodec().frame_id("BENCH_STATUS_EST"), is_extended_id=False, data=bytes(8)))
    assert r.first_other_s is None
    r.feed(can.Message(arbitration_id=0x130, is_extended_id=False, data=bytes(8)))
    assert r.first_other_s is not None

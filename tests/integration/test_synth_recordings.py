"""The committed thesis drives: present, small, replayable, every frame known to its DBC, truth beside them."""

from __future__ import annotations

import json
import pathlib

import can
import cantools
import numpy as np
import pytest

from bench.cli import main
from bench.recording.reader import read_log

DRIVES = {"N": "electric", "S": "electric", "N1": "diesel", "N2": "diesel", "S1": "diesel", "S2": "diesel"}


ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def dbs():
    return {
        k: cantools.database.load_file(str(ROOT / "dbc" / f"c30_{k}.dbc"), strict=True) for k in ("electric", "diesel")
    }


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DRIVES))
def test_recording_reads_and_every_frame_is_known(root, dbs, name):
    blf = root / "recordings" / f"{name}.blf"
    assert blf.stat().st_size < 5.5e6
    db = dbs[DRIVES[name]]
    lengths = {m.frame_id: m.length for m in db.messages}
    n = 0
    last = -1.0
    rng = np.random.default_rng(0)
    for msg in read_log(blf):
        assert lengths.get(msg.arbitration_id) == msg.dlc, f"{name}: frame {n} id 0x{msg.arbitration_id:X}"
        assert msg.timestamp >= last
        last = msg.timestamp
        if rng.random() < 0.01:
            db.decode_message(msg.arbitration_id, msg.data)
        n += 1
    tr = json.loads((root / "recordings" / f"{name}.truth.json").read_text())
    assert tr["vehicle"] == DRIVES[name] and tr["route"] == "torslanda-saro" and tr["direction"] == name[0]
    assert 26.5e3 < tr["distance_m"] < 27.5e3
    assert abs(tr["energy_balance"]["residual_rel"]) < 1e-3
    assert 200 < tr["f_ext"]["mean_moving_n"] < 800
    ts = np.load(root / "recordings" / f"{name}.truth.npz")
    assert ts["t"][-1] == pytest.approx(tr["duration_s"], abs=0.2)
    assert n > 100_000


@pytest.mark.slow
@pytest.mark.parametrize("name", list(DRIVES))
def test_recording_replays_onto_a_bus_and_decodes(root, dbs, vchannel, name, capsys, tmp_path):
    """The whole drive through `bench replay`; every frame on the bus decodes with its DBC."""
    db = dbs[DRIVES[name]]
    rx = can.Bus(interface="virtual", channel=vchannel, receive_own_messages=False)
    stats = tmp_path / "stats.json"
    n = 0
    try:
        rc = main(
            [
                "replay",
                str(root / "recordings" / f"{name}.blf"),
                "--bus",
                f"virtual:{vchannel}",
                "--speed",
                "max",
                "-q",
                "--stats-json",
                str(stats),
            ]
        )
        assert rc == 0
        while (m := rx.recv(0)) is not None:
            db.decode_message(m.arbitration_id, m.data)  # raises on an unknown id or a malformed frame
            n += 1
    finally:
        rx.shutdown()
    sent = json.loads(stats.read_text())
    assert sent["frames_failed"] == 0 and sent["frames_skipped"] == 0
    assert n == sent["frames_sent"] > 400_000


@pytest.mark.slow
def test_logged_signals_agree_with_the_truth(root, dbs):
    """Battery energy from the logged BMS V and I, and the logged fuel counter, match the truth."""
    tr = json.loads((root / "recordings" / "S.truth.json").read_text())
    db = dbs["electric"]
    pack = db.get_message_by_name("BMS_Pack")
    t, p = [], []
    for m in read_log(root / "recordings" / "S.blf"):
        if m.arbitration_id == pack.frame_id:
            d = pack.decode(m.data)
            t.append(m.timestamp)
            p.append(d["BattVolt"] * d["BattCurr"])
    e_kwh = float(np.sum(np.diff(t) * np.array(p[:-1]))) / 3.6e6
    # 100 ms samples, 0.15 A current-sensor offset: within 1 % of the true terminal energy
    assert e_kwh == pytest.approx(tr["electric"]["batt_energy_kwh"], rel=0.01)
    tr2 = json.loads((root / "recordings" / "S2.truth.json").read_text())
    fuel = dbs["diesel"].get_message_by_name("ECM_Fuel")
    last = None
    for m in read_log(root / "recordings" / "S2.blf"):
        if m.arbitration_id == fuel.frame_id:
            last = fuel.decode(m.data)["FuelCons"]
    assert last == pytest.approx(tr2["diesel"]["fuel_counter_end_ul"], abs=1500)  # last 100 ms of idling
    assert last / 1e6 == pytest.approx(tr2["diesel"]["fuel_l"], rel=0.002)

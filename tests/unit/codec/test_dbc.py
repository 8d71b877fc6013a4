"""The three databases load strictly, and every message round-trips encode -> decode."""

from __future__ import annotations

import random

import cantools
import pytest

DBCS = ["c30_electric.dbc", "c30_diesel.dbc", "bench.dbc"]


@pytest.fixture(params=DBCS)
def db(request, root):
    return cantools.database.load_file(str(root / "dbc" / request.param), strict=True)


def _random_value(sig, rng):
    lo = sig.minimum if sig.minimum is not None else sig.offset
    hi = sig.maximum if sig.maximum is not None else sig.offset + sig.scale * (2**sig.length - 1)
    if sig.choices:
        return rng.choice(sorted(int(k) for k in sig.choices))
    raw_lo = round((lo - sig.offset) / sig.scale)
    raw_hi = round((hi - sig.offset) / sig.scale)
    # stay inside both the physical and the raw range
    raw = rng.randint(int(raw_lo), int(raw_hi))
    return raw * sig.scale + sig.offset


def test_every_message_round_trips(db):
    rng = random.Random(1)
    for m in db.messages:
        for _ in range(20):
            values = {s.name: _random_value(s, rng) for s in m.signals}
            data = m.encode(values, strict=True)
            assert len(data) == m.length
            back = m.decode(data, decode_choices=False)
            for s in m.signals:
                assert back[s.name] == pytest.approx(values[s.name], abs=s.scale / 2 + 1e-9), (m.name, s.name)


def test_every_message_has_cycle_time_sender_and_units(db):
    for m in db.messages:
        assert m.senders, m.name
        assert m.comment, m.name
        if m.name != "BENCH_CMD":
            assert m.cycle_time in (10, 20, 100, 1000), m.name
        for s in m.signals:
            assert s.minimum is not None and s.maximum is not None, (m.name, s.name)


def test_ids_do_not_collide(root):
    dbs = {n: cantools.database.load_file(str(root / "dbc" / n), strict=True) for n in DBCS}
    bench_ids = {m.frame_id for m in dbs["bench.dbc"].messages}
    assert all(0x6A0 <= i <= 0x6BF for i in bench_ids)
    for veh in ("c30_electric.dbc", "c30_diesel.dbc"):
        ids = {m.frame_id for m in dbs[veh].messages}
        assert not ids & bench_ids
        assert all(0x100 <= i <= 0x4FF for i in ids)


def test_vehicle_signals_of_the_thesis(root):
    el = cantools.database.load_file(str(root / "dbc" / "c30_electric.dbc"), strict=True)
    di = cantools.database.load_file(str(root / "dbc" / "c30_diesel.dbc"), strict=True)
    assert el.get_message_by_name("MCU_Torque").cycle_time == 10
    assert el.get_message_by_name("ABS_Brake").cycle_time == 20
    assert el.get_message_by_name("BMS_Pack").cycle_time == 100
    assert el.get_message_by_name("BMS_Soc").cycle_time == 1000
    soc = el.get_message_by_name("BMS_Soc").get_signal_by_name("BattSOC")
    assert soc.scale == pytest.approx(0.32)
    names = {s.name for m in di.messages for s in m.signals}
    assert {"VehSpd", "BrkPress", "PropTrq", "FuelCons", "ClutchPedalSw", "EngSpd", "EngTrq"} <= names
    assert not any("gear" in n.lower() for n in names)  # the thesis: no gear signal
    assert di.get_message_by_name("ECM_Fuel").get_signal_by_name("FuelCons").unit == "ul"


def test_bench_frames_all_have_counter_and_checksum(root):
    db = cantools.database.load_file(str(root / "dbc" / "bench.dbc"), strict=True)
    required = {
        "BENCH_FEXT",
        "BENCH_AUX",
        "BENCH_ROADLOAD",
        "BENCH_DRIVER",
        "BENCH_MOTOR",
        "BENCH_BATT",
        "BENCH_SOC",
        "BENCH_STATUS_EST",
        "BENCH_STATUS_PLANT",
        "BENCH_STATUS_REPLAY",
        "BENCH_STATUS_SESSION",
        "BENCH_HEALTH_PLANT",
        "BENCH_HEALTH_EST",
        "BENCH_CMD",
    }
    assert required <= {m.name for m in db.messages}
    for m in db.messages:
        sigs = {s.name: s for s in m.signals}
        assert sigs["AliveCounter"].length == 4 and sigs["Checksum"].length == 8
        assert sigs["Checksum"].start == 56 and m.length == 8
    st = db.get_message_by_name("BENCH_STATUS_PLANT").get_signal_by_name("NodeState")
    assert {str(v) for v in st.choices.values()} == {"INIT", "RUN", "SAFE", "FAULT", "STOPPED"}

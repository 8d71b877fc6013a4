"""Dashboard model and rendering, fed with synthetic bench and vehicle frames (no bus, no clock)."""

from __future__ import annotations

import math

import can
import pytest

from bench.bus.load import frame_bits
from bench.codec.frames import BenchCodec
from bench.codec.profile import load_profile
from bench.dashboard import Dashboard, DashboardModel, sparkline
from bench.dashboard.render import health_panel, layout_kind
from dash_frames import T0, synthetic_drive, vehicle_frame
from dash_screen import screen, styles_of


@pytest.fixture(scope="module")
def profile():
    return load_profile("dbc/c30_electric.yaml")


@pytest.fixture
def model():
    m = DashboardModel(bitrate=500_000)
    m.feed_all(synthetic_drive(10.0))
    return m


def test_values_and_rates_from_frame_timestamps(model):
    s = model.snapshot()
    assert s.get("speed_sim_kmh").value == pytest.approx(71.7)
    assert s.get("speed_logged_kmh").value == pytest.approx(72.0)
    assert s.get("f_ext_n").value == 480.0 and s.get("f_ext_n").unit == "N"
    assert s.get("batt_current_a").value == pytest.approx(52.0)
    assert s.est_valid is True
    rates = {r.name: r.fps for r in s.bus.rows}
    assert rates["BENCH_FEXT"] == pytest.approx(100.0)
    assert rates["BENCH_BATT"] == pytest.approx(50.0)
    assert rates["BENCH_SOC"] == pytest.approx(10.0)
    # per second: 3 × 100 + 50 + 4 × 10 = 390 frames of 8 bytes, 11-bit ids, 135 bits worst case
    assert s.bus.total_fps == pytest.approx(390.0)
    assert s.bus.load_pct == pytest.approx(390 * frame_bits(False, False, 8, "worst") / 500_000 * 100)
    assert s.bus.load_pct == pytest.approx(10.53)


def test_kwh_per_100km_and_reset(model):
    s = model.snapshot()
    # 52 A × 370 V = 19.24 kW at 20 m/s: 19.24 kW / 72 km/h × 100 = 26.7 kWh/100 km
    # (EnergyUsed and Distance are quantised to 1 Wh and 10 m in bench.dbc)
    assert s.kwh_per_100km == pytest.approx(19.24 / 72 * 100, rel=0.03)
    model.reset_energy()
    assert model.snapshot().kwh_per_100km is None  # no distance since the reset yet
    later = synthetic_drive(20.0, t0=T0)[len(synthetic_drive(10.0)) :]
    model.feed_all(later)
    assert model.snapshot().kwh_per_100km == pytest.approx(19.24 / 72 * 100, rel=0.03)


def test_kwh_per_100km_when_the_plant_restarts_its_counters():
    codec = BenchCodec()
    m = DashboardModel(bench_codec=codec)

    def soc(ts, e_kwh, d_km):
        m.feed(codec.encode("BENCH_SOC", {"SocSim": 80.0, "EnergyUsed": e_kwh, "Distance": d_km}, timestamp=ts))

    soc(T0, 3.0, 20.0)
    assert m.snapshot().kwh_per_100km == pytest.approx(15.0)
    m.reset_energy()
    soc(T0 + 0.1, 0.0, 0.0)  # the plant obeyed ResetEnergy: both counters restart
    soc(T0 + 60.0, 0.2, 1.0)
    assert m.snapshot().kwh_per_100km == pytest.approx(20.0)
    m.reset_energy()  # a plant that keeps counting: the dashboard's baselines do the work
    soc(T0 + 120.0, 0.5, 3.0)
    assert m.snapshot().kwh_per_100km == pytest.approx(15.0)


def test_render_wide_has_every_panel(model):
    text = screen(model.snapshot(), 160, 40, bus_name="virtual:test")
    for word in ("vehicle", "powertrain", "battery", "last 60 s", "health", "bus", "virtual:test"):
        assert word in text
    assert "72.0 km/h" in text and "71.7 km/h" in text and "480 N" in text
    assert "120.5 Nm" in text and "4520 rpm" in text and "35 %" in text
    assert "52.0 A" in text and "370.0 V" in text and "19.24 kW" in text
    assert "kWh/100 km" in text and "26." in text
    assert "390 frames/s" in text and "load 10.5 %" in text and "500 kbit/s" in text
    assert "FExt=480 N" in text  # per-id rows show decoded signals
    assert "▄" in text or "▅" in text  # sparklines
    lines = text.rstrip("\n").split("\n")
    assert len(lines) == 40 and max(len(x) for x in lines) <= 160


def test_render_80x24_degrades(model):
    snap = model.snapshot()
    assert layout_kind(snap, 80, 24) == "compact"
    text = screen(snap, 80, 24)
    lines = text.rstrip("\n").split("\n")
    assert len(lines) == 24 and max(len(x) for x in lines) <= 80
    for word in ("vehicle", "battery", "powertrain", "health", "bus", "quit"):
        assert word in text
    assert "last 60 s" not in text  # sparklines need ≥ 32 rows here
    assert "72.0 km/h" in text and "84.9" in text
    # the busiest ids first in the short bus panel
    assert "BENCH_FEXT" in text and "more ids" in text
    # a tall 80-column terminal gets the sparklines back
    assert "last 60 s" in screen(snap, 80, 40)


def test_faults_highlighted_and_listed_first():
    m = DashboardModel()
    m.feed_all(synthetic_drive(2.0, plant_faults=0b10001))
    s = m.snapshot()
    plant = [n for n in s.nodes if n.node == "plant"][0]
    assert plant.faults == ("input timeout", "ECU watchdog") and plant.bad
    text = screen(s, 80, 24)
    plant_line = [ln for ln in text.split("\n") if "plant" in ln][0]
    assert "FAULT" in plant_line and "input timeout" in plant_line
    styles = styles_of(health_panel(s), "FAULT", width=60)
    assert styles and all(st.bold and st.color.name == "red" for st in styles)
    # the faulted node is the first row of the health panel
    health = text.split("health")[1]
    assert health.index("plant") < health.index("replay")


def test_silent_node_and_stale_values(model):
    s = model.snapshot(now=model.last_ts + 3.0)
    assert all(n.silent for n in s.nodes)
    assert s.get("f_ext_n").stale
    assert s.bus.total_fps == 0.0 and s.bus.load_pct == 0.0
    text = screen(s, 120, 30)
    assert "SILENT" in text and "stale" in text


def test_bad_checksum_discarded_and_counted():
    codec = BenchCodec()
    m = DashboardModel(bench_codec=codec)
    good = codec.encode(
        "BENCH_FEXT", {"FExt": 480.0, "TExt": 147.2, "VehSpdRef": 72.0, "FExtValid": 1, "StaleMask": 0}, timestamp=T0
    )
    bad = codec.encode(
        "BENCH_FEXT", {"FExt": 9000.0, "TExt": 0, "VehSpdRef": 0, "FExtValid": 1, "StaleMask": 0}, timestamp=T0 + 0.01
    )
    bad.data[7] ^= 0x01
    m.feed(good)
    m.feed(bad)
    s = m.snapshot()
    assert s.get("f_ext_n").value == 480.0
    assert s.bench_bad_frames == 1
    assert [r.bad for r in s.bus.rows if r.name == "BENCH_FEXT"] == [1]
    assert "1 bad checksum" in screen(s, 120, 30)


def test_alive_counter_skip_counted():
    frames = [f for f in synthetic_drive(1.0) if f.arbitration_id == 0x6A0]
    del frames[10]  # one lost frame
    m = DashboardModel()
    m.feed_all(frames)
    assert m.snapshot().bench_counter_errors == 1


def test_unknown_and_error_frames():
    m = DashboardModel()
    m.feed(can.Message(timestamp=T0, arbitration_id=0x7E8, is_extended_id=False, data=bytes(8)))
    m.feed(can.Message(timestamp=T0, arbitration_id=0x18DAF110, is_extended_id=True, data=bytes(3)))
    m.feed(can.Message(timestamp=T0, is_error_frame=True))
    b = m.snapshot().bus
    assert b.unknown_ids == ("7E8", "18DAF110") and b.unknown_frames == 2 and b.error_frames == 1
    assert b.load_pct == pytest.approx((135 + frame_bits(False, True, 3, "worst")) / 500_000 * 100)


def test_vehicle_profile_signals_are_the_logged_values(profile):
    m = DashboardModel(profile=profile)
    m.feed_all(synthetic_drive(5.0, profile=profile))
    s = m.snapshot()
    assert s.get("speed_logged_kmh").value == pytest.approx(72.1)  # ABS_VehSpd beats VehSpdRef
    assert "ABS_VehSpd.VehSpd" in s.get("speed_logged_kmh").source
    assert s.get("soc_logged_pct").value == pytest.approx(84.8, abs=0.01)
    assert s.get("batt_current_logged_a").value == pytest.approx(50.0)
    # logged battery energy ∫ V·I dt: 371 V × 50 A over 4.9 s between the first and last BMS_Pack
    assert s.energy_logged_kwh == pytest.approx(371 * 50 * 4.9 / 3.6e6, rel=1e-3)
    assert "log 50.0 A" in screen(s, 160, 40)


def test_dbc_only_is_a_monitor(profile):
    m = DashboardModel(bench_codec=False, dbs=[profile.db])
    vehicle_only = [f for f in synthetic_drive(2.0, profile=profile) if f.arbitration_id < 0x6A0]
    m.feed_all(vehicle_only)
    s = m.snapshot()
    assert not s.has_bench and layout_kind(s, 80, 24) == "monitor"
    text = screen(s, 100, 24)
    assert "VehSpd=72.1 km/h" in text and "BattCurr=50 A" in text
    assert (
        "50 frames/s" in text.split("ABS_VehSpd")[1].split("\n")[0]
        or " 50 " in text.split("ABS_VehSpd")[1].split("\n")[0]
    )
    assert "health" not in text


def test_dod_role_converts_to_soc():
    import dataclasses

    from bench.codec.profile import SignalRef

    real = load_profile("dbc/c30_electric.yaml")
    soc_msg = real.db.get_message_by_name("BMS_Soc")
    # a profile whose only SOC role is the depth of discharge
    prof = dataclasses.replace(real, signals={"dod": SignalRef("dod", "BMS_Soc", "BattDOD", soc_msg.frame_id, 1.0)})
    m = DashboardModel(profile=prof, bench_codec=False)
    m.feed(vehicle_frame(prof.db, "BMS_Soc", {"BattDOD": 16.0, "BattSOC": 0, "BattEnergyAvail": 0}, T0))  # 0.32 % steps
    assert m.snapshot().get("soc_logged_pct").value == pytest.approx(84.0)


def test_sparkline():
    assert sparkline([0, 1, 2, 3, 4, 5, 6, 7], 8) == "▁▂▃▄▅▆▇█"
    assert sparkline([1.0, math.nan, 1.0], 3) == "▄ ▄"
    assert sparkline([], 4) == "    "
    assert sparkline(list(range(100)), 10)[-1] == "█" and len(sparkline(list(range(100)), 10)) == 10
    assert sparkline([0, 9], 2, ascii_only=True) == ".@"
    assert sparkline([5, 6], 4) == "  ▁█"  # newest on the right


def test_keys_send_bench_cmd_frames(model):
    codec = BenchCodec()
    sent: list[can.Message] = []
    dash = Dashboard(model, send=sent.append)
    dash.key(" ")
    assert model.operator.paused
    dash.key(" ")
    assert not model.operator.paused
    dash.key("r")
    dash.key("c")
    dash.key("q")
    assert dash.quit
    decoded = [codec.decode(m)[1] for m in sent]
    assert [(d["Pause"], d["Resume"], d["ResetEnergy"], d["ClearFault"]) for d in decoded] == [
        (1, 0, 0, 0),
        (0, 1, 0, 0),
        (0, 0, 1, 0),
        (0, 0, 0, 1),
    ]
    assert [d["CmdTarget"] for d in decoded] == [0, 0, 2, 0]  # ALL, ALL, PLANT, ALL
    assert [d["AliveCounter"] for d in decoded] == [0, 1, 2, 3]
    assert "sent clear fault" in screen(model.snapshot(), 120, 30)


def test_listen_only_sends_nothing_and_says_so(model):
    sent: list[can.Message] = []
    dash = Dashboard(model, send=sent.append, listen_only=True)
    for ch in " rc":
        dash.key(ch)
    assert sent == [] and not model.operator.paused
    text = screen(model.snapshot(), 120, 30)
    assert "listen-only" in text and "nothing is sent" in text


def test_model_is_deterministic():
    a, b = DashboardModel(), DashboardModel()
    frames = synthetic_drive(3.0)
    a.feed_all(frames)
    b.feed_all(frames)
    assert screen(a.snapshot(), 120, 30) == screen(b.snapshot(), 120, 30)


def test_external_bms_soc_and_limits_shown():
    import cantools

    bms_db = cantools.database.load_file("dbc/ecu_bms.dbc")
    m = DashboardModel(dbs=[bms_db])
    m.feed_all(synthetic_drive(1.0))
    m.feed(
        vehicle_frame(
            bms_db,
            "BMS_Status",
            {
                "Checksum": 0,
                "AliveCounter": 0,
                "BmsState": 1,
                "SOC": 83.4,
                "PackVoltage": 370.0,
                "PackCurrent": 52.0,
                "CellTempMax": 25,
            },
            T0 + 0.99,
        )
    )
    m.feed(
        vehicle_frame(
            bms_db,
            "BMS_Limits",
            {
                "Checksum": 0,
                "AliveCounter": 0,
                "MaxDischargePower": 80.0,
                "MaxChargePower": 30.0,
                "MaxDischargeCurrent": 200,
                "MaxChargeCurrent": 80,
            },
            T0 + 0.99,
        )
    )
    s = m.snapshot()
    assert s.get("soc_bms_pct").value == pytest.approx(83.4)
    for w, h in ((80, 24), (160, 40)):
        text = screen(s, w, h)
        assert "SOC BMS" in text and "83.4 %" in text and "lim 80/30 kW" in text and "kWh/100 km" in text
        assert len(text.rstrip("\n").split("\n")) == h


def test_bms_soc_option_validated_at_load():
    import cantools

    from bench.core.errors import DatabaseError

    bms_db = cantools.database.load_file("dbc/ecu_bms.dbc")
    assert DashboardModel(dbs=[bms_db], bms_soc="BMS_Status.SOC").quantities["soc_bms_pct"][1] == (
        ("dbc", "BMS_Status", "SOC"),
    )
    with pytest.raises(DatabaseError, match="BMS_Status has no signal 'Soc'; it has: .*SOC"):
        DashboardModel(dbs=[bms_db], bms_soc="BMS_Status.Soc")
    with pytest.raises(DatabaseError, match="messages: .*BMS_Limits"):
        DashboardModel(dbs=[bms_db], bms_soc="Nope.SOC")


def test_road_load_estimates_shown_with_validity():
    codec = BenchCodec()
    m = DashboardModel(bench_codec=codec)
    m.feed_all(synthetic_drive(0.5, codec=codec))
    m.feed(
        codec.encode(
            "BENCH_ROADLOAD_MG",
            {"MassEst": 1841.0, "GradeEst": -0.6, "MassValid": 0, "GradeValid": 1},
            timestamp=T0 + 0.5,
        )
    )
    text = screen(m.snapshot(), 80, 24)
    mass = [ln for ln in text.split("\n") if "mass est" in ln][0]
    grade = [ln for ln in text.split("\n") if "grade est" in ln][0]
    assert "1841 kg" in mass and "not yet valid" in mass
    assert "-0.6 %" in grade and "not yet valid" not in grade


def test_from_log_reports_a_bad_log_before_the_screen_is_drawn(data_dir, monkeypatch):
    import bench.dashboard.app as app
    from bench.core.errors import RecordingError
    from bench.dashboard.live import DashJob, run_live_dashboard

    drawn = []
    monkeypatch.setattr(app, "run_dashboard", lambda *a, **kw: drawn.append(1))
    for bad in ("bad_corrupt.blf", "bad_garbage.asc", "bad/blf_obj_size_zero.blf"):
        with pytest.raises(RecordingError, match=str(data_dir / bad)):
            run_live_dashboard(DashJob(from_log=str(data_dir / bad)))
    assert drawn == []


def test_a_log_that_fails_while_playing_stops_the_dashboard(data_dir):
    import threading

    from bench.core.errors import RecordingError
    from bench.dashboard.feeder import LogFeeder

    stop = threading.Event()
    feeder = LogFeeder(str(data_dir / "bad_corrupt.blf"), speed=1000.0, loop=1, on_error=stop).start()
    try:
        assert stop.wait(10.0)
        assert isinstance(feeder.error, RecordingError)
    finally:
        feeder.close()

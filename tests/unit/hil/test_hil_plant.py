"""The plant's hook for external ECUs: BMS limits and inverter actuals (``Plant.step(limits=,
motor=)``), the real-time plant node with a session's external ECUs, and ``bench plant --session``."""

from __future__ import annotations

import threading

import can
import pytest

from bench.bus.node import TxGuard
from bench.codec.frames import BenchCodec
from bench.core.clock import FakeClock, MonotonicClock
from bench.core.resources import data_dir
from bench.ecu.bms import BmsEmulator, BmsParams
from bench.ecu.faults import FaultSpec
from bench.hil.hil_plant import HilPlant
from bench.hil.plant_node import STATE_RUN, STATE_SAFE, PlantNode
from bench.hil.session_file import load_session
from bench.hil.supervise import EventLog
from bench.plant import kernel
from bench.plant.external import BatteryLimits, MotorActuals
from bench.plant.model import Plant
from bench.plant.offline import LOSS_KEYS
from bench.plant.params import load_plant
from hil_rig import DBS, STEP_S, Rig, drain


def balance_pct(plant: Plant) -> float:
    e = plant.energies_j
    out = e["ext_work_j"] + e["kinetic_change_j"] + sum(e[k] for k in LOSS_KEYS)
    gross = abs(e["batt_chem_j"]) + e["fuel_j"] + e["regen_dc_j"] + e["motor_dc_j"]
    return 100.0 * abs(e["batt_chem_j"] + e["fuel_j"] - out) / gross


def _ref(t):
    """0 → 25 m/s, cruise, brake hard to 0 (m/s)."""
    if t < 12.0:
        return 2.0 * t
    if t < 20.0:
        return 24.0
    return max(0.0, 24.0 - 4.0 * (t - 20.0))


def test_limits_that_never_bind_change_nothing(c30):
    # an external BMS's limits are ordinary inputs of the one step: limits far above what the
    # plant draws, applied on top of its own tables, leave every figure as without them
    a, b = Plant(c30), Plant(c30)
    for k in range(3000):
        t = k * 0.01
        a.step(0.01, _ref(t), 200.0, 5.0)
        kernel.step(
            *b._pk.vectors(), b._st, b._acc, 0.01, _ref(t), 200.0, 5.0, 1e7, 1e7, 1e5, 1e5, False, False, 0.0, 0.0
        )
    assert list(b._st) == list(a._st) and list(b._acc) == list(a._acc)


def test_plant_obeys_discharge_and_charge_limits(c30):
    free, lim = Plant(c30), Plant(c30)
    limits = BatteryLimits(max_discharge_w=20e3, max_charge_w=8e3)
    p_free = p_dis = p_chg = 0.0
    for k in range(int(26.0 / 0.01)):
        t = k * 0.01
        s0 = free.step(0.01, _ref(t), 150.0)
        s1 = lim.step(0.01, _ref(t), 150.0, limits=limits)
        p_free = max(p_free, s0.v_batt_v * s0.i_batt_a)
        p = s1.v_batt_v * s1.i_batt_a
        p_dis, p_chg = max(p_dis, p), min(p_chg, p)
    assert p_free > 50e3  # the C30's own tables allow far more
    assert 15e3 < p_dis <= 20e3 * (1 + 1e-6)  # the BMS's discharge limit, used up to it
    assert -8e3 * (1 + 1e-6) <= p_chg < -4e3  # the BMS's charge limit while braking from 86 km/h
    assert balance_pct(lim) < 1e-6


def test_current_limit_and_zero_limits(c30):
    p = Plant(c30)
    for _ in range(800):
        s = p.step(0.01, 25.0, 100.0, limits=BatteryLimits(90e3, 40e3, max_discharge_a=50.0))
        assert s.i_batt_a <= 50.0 * (1 + 1e-6)
    p = Plant(c30)
    for _ in range(100):
        s = p.step(0.01, 20.0, 100.0, limits=BatteryLimits(0.0, 0.0, 0.0, 0.0))
    assert s.t_motor_nm == 0.0 and s.i_batt_a == pytest.approx(0.0, abs=1e-9)


def test_external_motor_books_the_inverters_current(c30):
    p = Plant(c30)
    s0 = p.state
    s = p.step(0.01, 10.0, 0.0, 3.0, motor=MotorActuals(torque_nm=100.0, speed_rpm=0.0, dc_current_a=20.0))
    assert s.t_motor_nm == 100.0  # the inverter's torque, not the model's
    assert s.i_batt_a == pytest.approx(23.0)  # its DC current plus the aux current
    ocv = s0.v_batt_v  # at rest OCV = terminal voltage
    assert s.v_batt_v == pytest.approx(ocv - c30.battery.r_pack_ohm * 23.0)
    assert p.torque_request_nm > 0  # what the driver asked of the inverter
    assert balance_pct(p) < 1e-9


def test_plant_follows_speed_with_an_emulated_inverter(vchannel, c30):
    """The inverter emulator on the same virtual bus provides the torque and DC current."""
    with Rig(vchannel, ecus=("inverter",)) as rig:
        plant = Plant(c30)
        hp = HilPlant(plant, external_motor=True)
        errs, dc = [], []
        for k in range(int(26.0 / STEP_S)):
            t = k * STEP_S
            rig.sig = hp.signals()
            hin = rig.step()
            st = hp.step(STEP_S, _ref(t), 150.0 + 0.35 * plant.state.v_mps**2, 0.0, hin)
            if t > 2.0:
                errs.append(abs(st.v_mps - _ref(t)))
            if hin.motor is not None:
                dc.append(hin.motor.dc_current_a)
        inv = rig.emulators["inverter"]
        assert rig.node.supervisor.state == 1 and hp.safe_steps == 0
        # it tracks as well as the simulated motor does on the same drive (0.64 m/s at the ramp's corner)
        sim = Plant(c30)
        sim_errs = []
        for k in range(int(26.0 / STEP_S)):
            t = k * STEP_S
            x = sim.step(STEP_S, _ref(t), 150.0 + 0.35 * sim.state.v_mps**2)
            if t > 2.0:
                sim_errs.append(abs(x.v_mps - _ref(t)))
        assert max(errs) < max(sim_errs) + 0.1 and sum(errs) / len(errs) < 1.3 * sum(sim_errs) / len(sim_errs)
        assert max(dc) > 50.0 and min(dc) < -10.0  # it drove and regenerated
        e = plant.energies_j
        # the inverter's constant 90 % efficiency shows as the drive's loss (motor_loss_j), not the plant's maps
        assert e["inverter_loss_j"] == 0.0 and e["motor_loss_j"] > 0.05 * e["motor_dc_j"]
        assert balance_pct(plant) < 0.1
        assert inv.torque_nm == pytest.approx(plant.state.t_motor_nm, abs=5.0)


def _session_node(vchannel, session_file, clock):
    s = load_session(data_dir("sessions") / session_file)
    bus = can.Bus(interface="virtual", channel=vchannel)
    hil = s.make_hil_node(None, log=EventLog())
    node = PlantNode(
        load_plant(s.nodes["plant"].plant_path),
        None,
        clock,
        dt_s=s.step_s,
        hil=hil,
        external_motor=s.plant_sources["motor"] is not None,
    )
    assert set(node.ids()) == set(s.allow_list("plant"))
    node.tx = hil.tx = TxGuard(bus, s.allow_list("plant"), name="plant")
    return s, node, bus


def test_bms_silence_gives_zero_torque_within_two_cycles_and_recovers(vchannel):
    clock = FakeClock()
    s, node, bus = _session_node(vchannel, "bench_bms_hil.yaml", clock)
    emu_bus = can.Bus(interface="virtual", channel=vchannel)
    db = s.ecus["bms"].db
    emu = BmsEmulator(
        db,
        TxGuard(emu_bus, [pm.frame_id for pm in db.sent_by("BMS")], name="bms"),
        faults=[FaultSpec("silence", at_s=2.0, for_s=0.5)],
        step_s=STEP_S,
        params=BmsParams(max_discharge_kw=30.0),
    )
    codec = BenchCodec()
    feed = TxGuard(can.Bus(interface="virtual", channel=vchannel), [codec.frame_id("BENCH_FEXT")], name="est")
    probe = can.Bus(interface="virtual", channel=vchannel)
    status_pm = DBS["bench"]["BENCH_STATUS_SESSION"]
    try:
        flags = []
        rows = []
        for k in range(int(5.0 / STEP_S)):
            t = round(k * STEP_S, 9)
            clock.sleep_until(t)
            emu.step(t, drain(emu_bus))
            feed.send(
                codec.encode(
                    "BENCH_FEXT", {"FExt": 200.0, "TExt": 60.0, "VehSpdRef": 80.0, "FExtValid": 1, "StaleMask": 0}
                )
            )
            for m in drain(bus):
                node.rx.on_message_received(m)
            node.step(t, t)
            st = node.plant.state
            rows.append((t, node.state, st.t_motor_nm, st.v_batt_v * st.i_batt_a))
            for m in drain(probe):
                if m.arbitration_id == status_pm.frame_id:
                    flags.append((t, int(status_pm.check(m.data).values["FaultFlags"])))
        run_p = [p for t, s_, _tq, p in rows if s_ == STATE_RUN]
        assert run_p and max(run_p) <= 30e3 * (1 + 1e-6)  # the BMS's 30 kW, not the plant's ~90 kW
        # silence from 2.0 s: BMS_Status times out after 60 ms (3 cycles); torque 0 within two of our cycles
        t_safe = next(t for t, s_, _tq, _p in rows if t > 2.0 and s_ == STATE_SAFE)
        assert 2.04 <= t_safe <= 2.06 + 2 * STEP_S
        assert all(tq == 0.0 for t, s_, tq, _p in rows if s_ == STATE_SAFE)
        t_back = next(t for t, s_, _tq, _p in rows if t > t_safe and s_ == STATE_RUN)
        assert 2.5 + s.recover_s() - 0.05 <= t_back <= 2.5 + s.recover_s() + 0.2  # healthy for recover_s
        assert rows[-1][1] == STATE_RUN and rows[-1][2] > 0
        summ = node.summary()
        assert summ["hil_safe_steps"] > 0 and summ["soc_bms"] == pytest.approx(0.8, abs=0.01)
        assert summ["soc"] == pytest.approx(0.9, abs=0.01) and summ["tx_refused"] == 0
        # the fault flag goes out in BENCH_STATUS_SESSION at the step the fault is seen
        t_flag = next(t for t, f in flags if f != 0)
        assert t_flag == pytest.approx(t_safe, abs=1e-9) and flags[-1][1] == 0
    finally:
        for b in (bus, emu_bus, feed.bus, probe):
            b.shutdown()


def test_bench_plant_session_end_to_end_with_the_bms_emulator(vchannel, tmp_path, capsys):
    """``bench plant --session sessions/bench_bms_hil.yaml`` on a virtual bus, the BMS emulator
    and an F_ext source beside it, 3 s of real time (300 plant steps)."""
    import json

    from bench.cli import main

    s = load_session(data_dir("sessions") / "bench_bms_hil.yaml")
    db = s.ecus["bms"].db
    stop = threading.Event()
    buses = [can.Bus(interface="virtual", channel=vchannel) for _ in range(3)]
    emu_bus, feed_bus, probe = buses
    emu = BmsEmulator(
        db,
        TxGuard(emu_bus, [pm.frame_id for pm in db.sent_by("BMS")], name="bms"),
        step_s=0.02,
        params=BmsParams(max_discharge_kw=25.0, soc0_pct=75.0),
    )
    codec = BenchCodec()

    def feed():
        clock = MonotonicClock()
        t = clock.now()
        while not stop.is_set():
            feed_bus.send(
                codec.encode(
                    "BENCH_FEXT", {"FExt": 250.0, "TExt": 75.0, "VehSpdRef": 100.0, "FExtValid": 1, "StaleMask": 0}
                )
            )
            t += 0.01
            clock.sleep_until(t)

    threads = [
        threading.Thread(target=emu.run, args=(emu_bus, MonotonicClock(), stop), daemon=True),
        threading.Thread(target=feed, daemon=True),
    ]
    out = tmp_path / "plant.json"
    try:
        for th in threads:
            th.start()
        rc = main(
            [
                "plant",
                "--session",
                str(data_dir("sessions") / "bench_bms_hil.yaml"),
                "--bus",
                f"virtual:{vchannel}",
                "--duration",
                "3",
                "--stats-json",
                str(out),
            ]
        )
        stop.set()
        for th in threads:
            th.join(5)
        seen = []
        while (m := probe.recv(0)) is not None:
            seen.append(m)
    finally:
        stop.set()
        for b in buses:
            b.shutdown()
    assert rc == 0
    summ = json.loads(out.read_text())
    assert summ["steps"] == 300
    assert summ["soc_bms"] == pytest.approx(0.75, abs=0.01)  # the BMS's SOC beside the simulated one
    assert summ["soc"] == pytest.approx(0.9, abs=0.01)
    assert summ["tx_refused"] == 0 and summ["hil_frames_sent"] > 100
    # everything the bench sent is in the session's plant allow-list; it sent the BMS its measurements
    mine = {m.arbitration_id for m in seen} - {pm.frame_id for pm in db.sent_by("BMS")} - {codec.frame_id("BENCH_FEXT")}
    assert mine <= set(s.allow_list("plant"))
    assert db["BMS_PackMeas"].frame_id in mine and s.bench_db["BENCH_STATUS_SESSION"].frame_id in mine
    batt = [codec.decode(m)[1] for m in seen if m.arbitration_id == codec.frame_id("BENCH_BATT")]
    assert max(b["BattCurrent"] * b["BattVoltage"] for b in batt) <= 25e3 * 1.01  # BENCH_BATT is scaled
    import re

    assert re.search(r"HIL: \d+ safe steps, .* BMS SOC 7[45]\.\d\d %", capsys.readouterr().err)

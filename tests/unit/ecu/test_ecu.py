"""ECU databases, protected frames, fault injection and the emulators' own models."""

import subprocess
import sys

import pytest
from cantools.autosar import check_profile2_crc

from bench.bus.spec import open_bus
from bench.cli import main
from bench.codec.crc import crc8_sae_j1850
from bench.codec.protected import CHECKSUM, RANGE, ProtectedDatabase
from bench.core.errors import DatabaseError, ParameterError
from bench.ecu.bms import FAULT as BMS_FAULT
from bench.ecu.bms import BmsEmulator, BmsParams
from bench.ecu.faults import FaultInjector, FaultSpec
from bench.ecu.inverter import InverterEmulator, InverterParams
from hil_rig import DBS, drain


@pytest.mark.parametrize("db", ["bms", "inverter"])
def test_every_message_round_trips_with_counter_and_checksum(db):
    for pm in DBS[db].by_name.values():
        assert pm.cycle_s and pm.checksum_signal and pm.counter_signal
        for k in range(16):
            vals = {name: (lo + hi) / 2 for name, lo, hi in pm.ranges}
            msg = pm.encode(vals, k)
            d = pm.check(msg.data)
            assert d.problems == () and d.counter == k
            for name, _lo, _hi in pm.ranges:
                s = pm.msg.get_signal_by_name(name)
                assert d.values[name] == pytest.approx(vals[name], abs=s.scale)


def test_inverter_checksum_is_the_bench_crc8_j1850():
    pm = DBS["inverter"]["INV_TrqReq"]
    msg = pm.encode({"TorqueReq": 12.3, "Enable": 1}, 7)
    assert msg.data[7] == crc8_sae_j1850(msg.data[:7])
    assert crc8_sae_j1850(b"123456789") == 0x4B


def test_bms_checksum_is_autosar_e2e_profile2():
    pm = DBS["bms"]["BMS_Status"]
    for k in range(16):
        msg = pm.encode({"SOC": 50.0}, k)
        assert msg.data[1] & 0x0F == k
        assert check_profile2_crc(bytes(msg.data), pm.data_ids[k])
        assert not check_profile2_crc(bytes(msg.data), pm.data_ids[(k + 1) % 16])


def test_corrupt_frames_are_found():
    pm = DBS["bms"]["BMS_Status"]
    good = pm.encode({"SOC": 50.0}, 3)
    flipped = bytearray(good.data)
    flipped[3] ^= 0x04
    assert pm.check(flipped).problems == (CHECKSUM,) and pm.check(flipped).values is None
    assert pm.check(good.data[:7]).problems == ("length",)
    oor = pm.encode({"SOC": pm.raw_out_of_range("SOC")}, 3)
    assert pm.check(oor.data).problems == (RANGE,)


def test_bad_protection_in_a_dbc_names_file_and_message(tmp_path):
    src = (DBS["inverter"].path).read_text().replace('"CRC8_SAE_J1850"', '"CRC99"', 1)
    p = tmp_path / "bad.dbc"
    p.write_text(src)
    with pytest.raises(DatabaseError, match=r"bad.dbc: message INV_TrqReq: ChecksumAlgorithm 'CRC99' unknown"):
        ProtectedDatabase(p)
    src = DBS["bms"].path.read_text().replace('"0x10,0x11,', '"0x10,', 1)
    p.write_text(src)
    with pytest.raises(DatabaseError, match="BMS_Status: AUTOSAR_E2E_P2 needs E2EDataIDList with 16"):
        ProtectedDatabase(p)
    with pytest.raises(DatabaseError, match=r"none\.dbc: no such file$"):
        ProtectedDatabase(tmp_path / "none.dbc")


def _emit(kind, n=6, **kw):
    pm = DBS["inverter"]["INV_Status"]
    inj = FaultInjector(FaultSpec(kind, at_s=0.02, **kw), "INV_Status", "TorqueAct")
    out = []
    last = {}
    for k in range(n):
        t = k * 0.01
        frames = inj.emit(t, pm, {"TorqueAct": 10.0}, k % 16)
        for f in frames:
            last[pm.name] = f
        frames += inj.tick(t, 0.01, last)
        out.append([pm.check(f.data) for f in frames])
    return out


def test_injected_faults_do_what_they_say():
    assert [len(x) for x in _emit("silence")] == [1, 1, 0, 0, 0, 0]
    assert [x[0].counter for x in _emit("stuck_counter")] == [0, 1, 2, 2, 2, 2]
    assert [x[0].counter for x in _emit("skip_counter")] == [0, 1, 2, 4, 6, 8]
    assert [x[0].problems for x in _emit("bad_checksum")] == [
        (),
        (),
        (CHECKSUM,),
        (CHECKSUM,),
        (CHECKSUM,),
        (CHECKSUM,),
    ]
    assert [x[0].problems for x in _emit("out_of_range")][1:3] == [(), (RANGE,)]
    # delay 30 ms: the frame due at 20 ms goes out at 50 ms
    assert [[d.counter for d in x] for x in _emit("delay", delay_s=0.03)] == [[0], [1], [], [], [], [2]]
    # babble at 2 kHz: 20 extra copies of the last frame per 10 ms step
    assert [len(x) for x in _emit("babble")] == [1, 1, 21, 21, 21, 21]
    # a fault that ends: frames come back normal
    assert [len(x) for x in _emit("silence", for_s=0.02)] == [1, 1, 0, 0, 1, 1]


def test_fault_spec_is_validated():
    with pytest.raises(ParameterError, match="unknown"):
        FaultSpec("smoke")
    with pytest.raises(ParameterError, match="for_s"):
        FaultSpec("silence", for_s=0)
    with pytest.raises(ParameterError, match="does not send 'BMS_PackMeas'"):
        BmsEmulator(DBS["bms"], None, faults=[FaultSpec("silence", message="BMS_PackMeas")])


def _bms_step(emu, t, current_a, meas_counter):
    pm = DBS["bms"]["BMS_PackMeas"]
    f = pm.encode({"PackCurrent": current_a, "PackVoltage": 360.0, "CellTemp": 25.0}, meas_counter)
    return emu.step(t, [f])


def test_bms_counts_coulombs_and_derates():
    emu = BmsEmulator(DBS["bms"], None, params=BmsParams(capacity_ah=66.0, soc0_pct=80.0))
    for k in range(3601):  # 66 A for 36 s = 0.66 Ah = 1 % of 66 Ah
        _bms_step(emu, k * 0.01, 66.0, k)
    assert emu.soc_pct == pytest.approx(79.0, abs=0.01)
    lim = emu.values("BMS_Limits", 36.0)
    assert (lim["MaxDischargePower"], lim["MaxChargePower"]) == (90.0, 40.0)  # inside 20..80 %: full power
    emu.soc_pct = 15.0  # half way down the 20 -> 10 % discharge ramp
    assert emu.values("BMS_Limits", 36.0)["MaxDischargePower"] == pytest.approx(45.0)
    emu.soc_pct = 85.0  # half way down the 80 -> 90 % charge ramp
    assert emu.values("BMS_Limits", 36.0)["MaxChargePower"] == pytest.approx(20.0)


def test_bms_without_measurements_faults_with_zero_limits():
    emu = BmsEmulator(DBS["bms"], None)
    for k in range(10):
        _bms_step(emu, k * 0.01, 10.0, k)
    for k in range(10, 20):
        emu.step(k * 0.01, [])
    assert emu.state == BMS_FAULT
    assert all(v == 0 for v in emu.values("BMS_Limits", 0.2).values())


def test_bms_sends_at_its_cycle_times():
    emu = BmsEmulator(DBS["bms"], None)
    sent = []
    for k in range(100):
        sent += [m.arbitration_id for m in _bms_step(emu, k * 0.01, 0.0, k)]
    assert sent.count(0x510) == 50 and sent.count(0x511) == 20


def _inv(emu, t, trq, k, speed=3000.0, enable=1):
    db = DBS["inverter"]
    frames = [
        db["INV_TrqReq"].encode({"TorqueReq": trq, "Enable": enable}, k),
        db["INV_RigState"].encode({"MotorSpeed": speed, "DcVoltage": 360.0}, k),
    ]
    emu.step(t, frames)


def test_inverter_follows_request_within_its_envelope():
    emu = InverterEmulator(DBS["inverter"], None, params=InverterParams(tau_s=0.02))
    _inv(emu, 0.0, 100.0, 0)
    _inv(emu, 0.01, 100.0, 1)
    assert 0 < emu.torque_nm < 100  # first-order lag
    for k in range(2, 30):
        _inv(emu, k * 0.01, 300.0, k, speed=6000.0)  # 82 kW / 628 rad/s = 130.5 Nm
    assert emu.torque_nm == pytest.approx(82e3 / (6000 * 3.14159265 / 30), rel=1e-3)
    assert emu.dc_current_a > 0
    for k in range(30, 60):
        _inv(emu, k * 0.01, -50.0, k)
    assert emu.torque_nm == pytest.approx(-50.0, abs=0.01) and emu.dc_current_a < 0
    for k in range(60, 100):  # request stops: its own watchdog takes the torque to zero
        emu.step(k * 0.01, [])
    assert emu.torque_nm == 0.0 and emu.state == 1
    _inv(emu, 1.0, 50.0, 100, enable=0)
    assert emu.torque_nm == 0.0


def test_inverter_ignores_corrupt_requests():
    emu = InverterEmulator(DBS["inverter"], None)
    bad = DBS["inverter"]["INV_TrqReq"].encode({"TorqueReq": 100.0, "Enable": 1}, 0, corrupt_checksum=True)
    emu.step(0.0, [bad])
    assert emu.bad_inputs == 1 and emu.torque_req_nm == 0.0


def test_bench_ecu_cli_sends_valid_frames(vchannel, capsys):
    with open_bus(f"virtual:{vchannel}") as listener:
        rc = main(["ecu", "inverter", "--bus", f"virtual:{vchannel}", "--duration", "0.2"])
        frames = drain(listener)
    assert rc == 0
    pm = DBS["inverter"]["INV_Status"]
    assert frames and all(m.arbitration_id == pm.frame_id and pm.check(m.data).problems == () for m in frames)
    assert "sent" in capsys.readouterr().err


def test_bench_ecu_cli_fault_and_errors(vchannel, capsys):
    with open_bus(f"virtual:{vchannel}") as listener:
        rc = main(["ecu", "bms", "--bus", f"virtual:{vchannel}", "--duration", "0.3", "--fault", "bad_checksum"])
        frames = drain(listener)
    assert rc == 0
    st = [DBS["bms"]["BMS_Status"].check(m.data) for m in frames if m.arbitration_id == 0x510]
    assert st and all(d.problems == (CHECKSUM,) for d in st)
    assert (
        main(["ecu", "bms", "--bus", f"virtual:{vchannel}", "--fault", "out_of_range", "--fault-signal", "Nope"]) == 2
    )
    assert "has no ranged signal 'Nope'" in capsys.readouterr().err
    assert main(["ecu", "bms", "--bus", "pcan:PCAN_USBBUS1", "--duration", "0.1"]) == 2


def test_bench_ecu_help_has_examples():
    out = subprocess.run([sys.executable, "-m", "bench", "ecu", "--help"], capture_output=True, text=True)
    assert (
        out.returncode == 0
        and "examples:" in out.stdout
        and "--fault-at" in out.stdout
        and "--listen-only" in out.stdout
    )


def test_bench_ecu_runs_a_session_emulator_node(vchannel, tmp_path, capsys, root):
    text = (root / "sessions" / "bench_bms_hil.yaml").read_text().replace("virtual:hil", f"virtual:{vchannel}")
    text = text.replace("../", f"{root}/").replace("at_s: 30, for_s: 2", "at_s: 0.0, for_s: 10")
    p = tmp_path / "s.yaml"
    p.write_text(text)
    with open_bus(f"virtual:{vchannel}") as listener:
        assert main(["ecu", "--session", str(p), "--duration", "0.3"]) == 0
        frames = drain(listener)
    # the session's fault: BMS_Status silent, BMS_Limits still sent
    assert frames and {m.arbitration_id for m in frames} == {0x511}
    assert "fault silence at 0 s for 10 s" in capsys.readouterr().err
    assert main(["ecu", "--session", str(p), "--node", "plant"]) == 2
    assert "no emulator node 'plant' (emulator nodes: bms_emulator)" in capsys.readouterr().err
    assert main(["ecu", "inverter", "--session", str(p)]) == 2
    assert "emulates kind bms, not inverter" in capsys.readouterr().err
    assert main(["ecu"]) == 2

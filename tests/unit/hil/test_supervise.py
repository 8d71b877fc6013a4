"""Supervision of external ECUs on the virtual bus with a FakeClock: every injected fault is
detected within its budget, the bench is in its safe state within two bench cycles of the
detection (as an independent listener sees it: torque request 0, Enable 0, a status frame
with the fault flag), and recovers after the healthy time or by ClearFault."""

import can
import pytest

from bench.ecu.faults import FaultSpec
from bench.hil.adapters import ZERO_LIMITS
from bench.hil.supervise import (
    FAULT_BABBLE,
    FAULT_CHECKSUM,
    FAULT_COUNTER,
    FAULT_RANGE,
    FAULT_TIMEOUT,
    INIT,
    RUN,
    SAFE,
    EventLog,
    MessageMonitor,
    MonitorConfig,
    Supervisor,
)
from hil_rig import DBS, STEP_S, Rig

EXPECTED_BIT = {
    "silence": FAULT_TIMEOUT,
    "delay": FAULT_TIMEOUT,
    "stuck_counter": FAULT_COUNTER,
    "skip_counter": FAULT_COUNTER,
    "bad_checksum": FAULT_CHECKSUM,
    "out_of_range": FAULT_RANGE,
    "babble": FAULT_BABBLE,
}
MAIN = {"bms": "BMS_Status", "inverter": "INV_Status"}
T_FAULT, FOR_S, RECOVER_S = 1.0, 0.5, 0.5


@pytest.mark.parametrize("ecu", ["bms", "inverter"])
@pytest.mark.parametrize("kind", sorted(EXPECTED_BIT))
def test_fault_detected_safe_within_two_cycles_and_recovered(vchannel, ecu, kind):
    with Rig(vchannel, faults={ecu: [FaultSpec(kind, at_s=T_FAULT, for_s=FOR_S)]}, recover_s=RECOVER_S) as rig:
        rig.run_until(T_FAULT - STEP_S)
        assert rig.node.supervisor.state == RUN
        rig.run_until(T_FAULT + FOR_S + RECOVER_S + 0.5)
        sup = rig.node.supervisor
        cyc = DBS[ecu][MAIN[ecu]].cycle_s
        timeout = 3 * cyc
        # detection
        t_det = rig.first_state(SAFE)
        assert t_det is not None
        budget = (timeout if kind in ("silence", "delay") else cyc) + STEP_S
        assert T_FAULT <= t_det <= T_FAULT + budget + 1e-9
        flags = next(f for t, s, f in rig.states if t == t_det)
        assert flags & EXPECTED_BIT[kind]
        faults = rig.log.of_kind("FAULT")
        assert faults and faults[0].t == t_det and faults[0].source == f"{ecu}/{MAIN[ecu]}"
        # safe state on the bus, seen by the independent listener, within two bench cycles
        req = [(t, d.values) for t, d in rig.frames("INV_TrqReq", "inverter") if t >= t_det - 1e-9]
        assert req[0][0] <= t_det + 2 * STEP_S and req[0][1]["TorqueReq"] == 0 and req[0][1]["Enable"] == 0
        st = [(t, d.values) for t, d in rig.frames("BENCH_STATUS_SESSION", "bench") if t >= t_det - 1e-9]
        assert st[0][0] <= t_det + 2 * STEP_S
        assert st[0][1]["NodeState"] == SAFE and int(st[0][1]["FaultFlags"]) & EXPECTED_BIT[kind]
        # no torque requested at all while safe
        t_rec = rig.first_state(RUN, after=t_det)
        assert t_rec is not None, "session did not recover"
        assert all(v["TorqueReq"] == 0 for t, v in req if t < t_rec)
        assert all(
            h.battery_limits == ZERO_LIMITS
            for t, h in rig.inputs
            if t_det <= t < t_rec and h.battery_limits is not None
        )
        # recovery only after the healthy time, and not long after the fault ended
        assert t_rec - sup.last_bad_t >= RECOVER_S - 1e-9
        # (a delayed stream drains 5 cycles late; the babbling window is 10 cycles long)
        assert t_rec <= T_FAULT + FOR_S + 10 * cyc + RECOVER_S + 2 * STEP_S
        assert rig.log.of_kind("RECOVERED")
        # torque comes back after recovery
        assert any(v["TorqueReq"] > 0 for t, v in req if t > t_rec)
        assert sup.state == RUN and sup.faults_total == 1


def test_starts_in_init_and_a_missing_ecu_is_a_timeout(vchannel):
    with Rig(vchannel, ecus=("bms",)) as rig:
        rig.emulators.clear()  # the BMS never shows up
        rig.run_until(0.05)
        assert rig.node.supervisor.state == INIT and rig.inputs[-1][1].safe
        rig.run_until(0.2)
        assert rig.node.supervisor.state == SAFE
        assert rig.node.supervisor.fault_flags & FAULT_TIMEOUT
        st = rig.frames("BENCH_STATUS_SESSION", "bench")
        assert st[0][1].values["NodeState"] == INIT and st[-1][1].values["NodeState"] == SAFE


def test_clear_fault_by_operator_only_when_healthy(vchannel):
    f = FaultSpec("bad_checksum", at_s=0.5, for_s=0.3)
    with Rig(vchannel, ecus=("bms", "inverter"), faults={"bms": [f]}, recover_s=100.0) as rig:
        rig.run_until(0.6)
        assert rig.node.supervisor.state == SAFE
        rig.clear_fault()  # the BMS still sends bad checksums: refused
        rig.run_until(0.7)
        assert rig.node.supervisor.state == SAFE and rig.log.of_kind("CLEAR_REFUSED")
        rig.run_until(1.5)  # healthy again but recover_s is 100 s: still safe
        assert rig.node.supervisor.state == SAFE
        rig.clear_fault()
        rig.step()
        assert rig.node.supervisor.state == RUN and rig.log.of_kind("CLEARED")
        # a ClearFault with a bad checksum is ignored
        rig.node.supervisor.state = SAFE
        bad = DBS["bench"]["BENCH_CMD"].encode({"CmdTarget": 4, "ClearFault": 1}, 5, corrupt_checksum=True)
        rig.ops.send(bad)
        rig.step()
        assert rig.node.bad_commands == 1


def test_status_frame_on_state_change_and_cyclic(vchannel):
    with Rig(vchannel, ecus=("inverter",)) as rig:
        rig.run_until(1.0)
        st = rig.frames("BENCH_STATUS_SESSION", "bench")
        # 100 ms cycle, plus one at INIT -> RUN
        assert 10 <= len(st) <= 12
        assert all(d.problems == () for _t, d in st)
        assert [d.values["NodeState"] for _t, d in st][-1] == RUN


def test_external_values_reach_the_plant(vchannel):
    with Rig(vchannel) as rig:
        rig.run_until(0.5)
        hin = rig.inputs[-1][1]
        assert not hin.safe
        assert hin.battery_limits.max_discharge_w == pytest.approx(90e3, rel=1e-3)
        assert hin.bms_soc_pct == pytest.approx(80.0, abs=0.2)
        # the inverter follows the 80 Nm request at 3000 rpm and draws current from 360 V
        assert hin.motor.torque_nm == pytest.approx(80.0, abs=0.5)
        assert hin.motor.speed_rpm == 3000
        assert hin.motor.dc_current_a == pytest.approx((80 * 3000 * 3.14159265 / 30 / 0.9 + 150) / 360, rel=0.02)


def test_monitor_counts_wrap_and_length():
    pm = DBS["inverter"]["INV_Status"]
    mon = MessageMonitor(pm, "inv")
    for k in range(40):  # counter wraps 15 -> 0 without a fault
        bits, why = mon.on_frame(pm.encode({"TorqueAct": 1.0}, k % 16), k * 0.01)
        assert bits == 0, why
    bits, why = mon.on_frame(can.Message(arbitration_id=pm.frame_id, data=b"\x00" * 5), 0.41)
    assert bits == FAULT_CHECKSUM and "length 5" in why
    # after a corrupt frame the counter resynchronises on the next good one
    assert mon.on_frame(pm.encode({}, 9), 0.42) == (0, "")


def test_monitor_checks_can_be_switched_off():
    pm = DBS["inverter"]["INV_Status"]
    mon = MessageMonitor(pm, "inv", MonitorConfig(check_counter=False, check_checksum=False, timeout_s=1.0))
    assert mon.timeout_s == 1.0
    assert mon.on_frame(pm.encode({}, 3), 0.0)[0] == 0
    assert mon.on_frame(pm.encode({}, 3, corrupt_checksum=True), 0.01)[0] == 0
    assert not mon.poll(1.0) and mon.poll(1.02)


def test_supervisor_logs_one_line_per_fault_kind():
    pm = DBS["inverter"]["INV_Status"]
    log = EventLog()
    sup = Supervisor([MessageMonitor(pm, "inv")], recover_s=0.1, log=log)
    t = 0.0
    for k in range(5):
        sup.feed(pm.encode({}, k), t)
        sup.update(t)
        t += 0.01
    for k in range(20):  # 20 bad checksums: one FAULT line, one SAFE line
        sup.feed(pm.encode({}, 5 + k, corrupt_checksum=True), t)
        sup.update(t)
        t += 0.01
    assert len(log.of_kind("FAULT")) == 1 and len(log.of_kind("SAFE")) == 1
    line = log.of_kind("FAULT")[0].line()
    assert "inv/INV_Status" in line and "checksum mismatch" in line


def test_a_stalled_bench_is_not_a_babbling_ecu():
    """Frames that queued up while the bench's step was late arrive together: not babbling."""
    pm = DBS["inverter"]["INV_Status"]
    mon = MessageMonitor(pm, "inv")
    k = 0
    for step in range(20):  # 10 ms cycle, on time
        assert mon.on_frame(pm.encode({}, k % 16), step * 0.01)[0] == 0
        k += 1
    # a 90 ms stall shorter than the 100 ms window: 9 frames drained in one step
    for _ in range(9):
        assert mon.on_frame(pm.encode({}, k % 16), 0.29)[0] == 0
        k += 1
    # a 300 ms stall, reported by the node as a late step (bunched): still no verdict
    for _ in range(30):
        assert mon.on_frame(pm.encode({}, k % 16), 0.59, bunched=True)[0] == 0
        k += 1
    # the next on-time steps: the bunched frames do not count against the sender
    for step in range(3):
        assert mon.on_frame(pm.encode({}, k % 16), 0.60 + step * 0.01)[0] == 0
        k += 1
    # a real flood: many frames per step, on time
    bits = 0
    for step in range(3):
        for _ in range(20):
            bits |= mon.on_frame(pm.encode({}, k % 16), 0.63 + step * 0.01)[0]
            k += 1
    assert bits == FAULT_BABBLE

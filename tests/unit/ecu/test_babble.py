"""The babble fault fits the bus: a bounded rate on an absolute grid, bounded memory per step,
--duration kept by the clock, a full transmit queue never stalls a step."""

from __future__ import annotations

import math
import threading

import can
import pytest

from bench.bus.load import max_frame_rate_hz
from bench.bus.node import TxGuard
from bench.core.clock import FakeClock
from bench.core.errors import ParameterError
from bench.ecu.bms import BmsEmulator
from bench.ecu.faults import MAX_BABBLE_HZ, FaultInjector, FaultSpec, check_fault_rates
from hil_rig import DBS


def test_the_bus_frame_rate_is_shortest_frames_back_to_back():
    # 47 bits: SOF..DLC 19, CRC field 16, ACK + EOF 9, intermission 3 (no payload, no stuffing)
    assert math.floor(max_frame_rate_hz(500_000)) == 10638
    assert math.floor(max_frame_rate_hz()) == 10638  # no bitrate (a virtual bus): 500 kbit/s assumed
    assert math.floor(MAX_BABBLE_HZ) == 21276  # 1 Mbit/s, the most of any CAN bus
    with pytest.raises(ValueError, match="bitrate"):
        max_frame_rate_hz(0)


@pytest.mark.parametrize("hz", [1e12, math.inf, math.nan, 0.0, -5.0, 21277.0])
def test_a_babble_rate_no_bus_carries_is_refused(hz):
    with pytest.raises(ParameterError, match=r"babble_hz must be > 0 and <= 21276 frames/s"):
        FaultSpec("babble", babble_hz=hz)


def test_a_babble_rate_is_checked_against_the_bus_bitrate():
    fast = [FaultSpec("babble", babble_hz=20_000.0)]
    check_fault_rates(fast, 1_000_000)
    with pytest.raises(ParameterError, match=r"<= 10638 frames/s, the most a bus at 500000 bit/s \(no --bitrate"):
        check_fault_rates(fast, None)
    with pytest.raises(ParameterError, match=r"<= 2659 frames/s, the most a bus at 125000 bit/s carries"):
        check_fault_rates([FaultSpec("babble", babble_hz=5000.0)], 125_000)
    check_fault_rates([FaultSpec("silence")], 125_000)  # only babble has a rate
    # on every message of a BMS (two): each babbles at the rate
    every = [FaultSpec("babble", message="all", babble_hz=6000.0)]
    check_fault_rates(every, None)
    with pytest.raises(ParameterError, match=r"babble_hz x 2 messages must be <= 10638 frames/s"):
        check_fault_rates(every, None, messages=2)


def _ticks(spec: FaultSpec, times: list[float], step_s: float = 0.01) -> list[int]:
    pm = DBS["inverter"]["INV_Status"]
    inj = FaultInjector(spec, "INV_Status", "TorqueAct")
    last = {pm.name: pm.encode({"TorqueAct": 1.0}, 0)}
    return [len(inj.tick(t, step_s, last)) for t in times]


def test_babble_follows_the_absolute_grid_without_drift():
    # 3 kHz over 1000 steps of 10 ms: exactly 30,000 repeats (+= 1/3000 would drift)
    n = _ticks(FaultSpec("babble", at_s=0.0, babble_hz=3000.0), [k * 0.01 for k in range(1000)])
    assert sum(n) == 30_000 and set(n) == {30}
    # a rate that does not divide the step: 7 Hz is 7 frames a second, however the steps fall
    n = _ticks(FaultSpec("babble", at_s=0.5, babble_hz=7.0), [k * 0.01 for k in range(150)])
    assert sum(n) == 7 and n[:50] == [0] * 50
    # the fault's end is kept: 0.25 s at 2 kHz is 500 frames
    n = _ticks(FaultSpec("babble", at_s=0.0, for_s=0.25, babble_hz=2000.0), [k * 0.01 for k in range(100)])
    assert sum(n) == 500


def test_a_stalled_emulator_skips_the_backlog_instead_of_sending_it():
    # the step after a 5 s stall sends one step's worth (a step's frames plus one), not 5 s of frames
    n = _ticks(FaultSpec("babble", babble_hz=10_000.0), [0.0, 0.01, 5.01, 5.02])
    assert n[0] == n[1] == n[3] == 100 and n[2] <= 101


class _FullBus(can.BusABC):
    """A bus whose transmit queue is full: every send times out."""

    def __init__(self) -> None:
        super().__init__(channel="full")
        self.attempts = 0

    def send(self, msg, timeout=None):
        self.attempts += 1
        raise can.CanOperationError("Transmit buffer full")

    def _recv_internal(self, timeout):
        return None, False


def test_a_full_transmit_queue_does_not_make_a_step_wait_per_babbled_frame():
    bus = _FullBus()
    try:
        db = DBS["bms"]
        tx = TxGuard(bus, [pm.frame_id for pm in db.sent_by("BMS")], name="ecu bms")
        emu = BmsEmulator(db, tx, faults=[FaultSpec("babble", babble_hz=10_000.0)])
        emu.step(0.0)
        # 2 scheduled frames tried, then one babbled frame; the other 99 counted, not tried
        assert bus.attempts == 3 and tx.failed == 2 + 100
    finally:
        bus.shutdown()


class _SlowClock(FakeClock):
    """Every step takes 0.5 s (an overloaded machine)."""

    def sleep_until(self, deadline: float) -> None:
        super().sleep_until(deadline)
        self.advance(0.5)


def test_duration_is_kept_by_the_clock_when_steps_are_slow(vchannel):
    bus = can.Bus(interface="virtual", channel=vchannel)
    try:
        emu = BmsEmulator(DBS["bms"], None, faults=[FaultSpec("babble", babble_hz=10_000.0)])
        clock = _SlowClock()
        st = emu.run(bus, clock, threading.Event(), duration_s=2.0)
        # 200 steps of 10 ms were asked for, but 2 s of the clock are over after 4 steps
        assert st.steps <= 5 and 2.0 <= clock.now() <= 3.0
    finally:
        bus.shutdown()

import threading

import can
import pytest

from bench.bus.node import PeriodicRunner, RxQueue, TxGuard, TxRefused, check_ids_free
from bench.bus.spec import open_bus
from bench.core.clock import FakeClock


def test_runner_hits_absolute_deadlines_without_drift():
    clock = FakeClock(100.0)
    seen = []

    def step(t):
        seen.append(t)
        clock.advance(0.0004)  # compute time

    st = PeriodicRunner(0.01, clock).run(step, max_steps=1000)
    assert st.steps == 1000 and st.missed_deadlines == 0 and st.late_steps == 0
    assert seen[0] == 100.0 and seen[-1] == pytest.approx(100.0 + 999 * 0.01, abs=1e-9)
    assert st.compute.percentile_us(50) == pytest.approx(400, rel=0.011)


def _overrun_at_third_step(clock, seen):
    def step(t):
        seen.append(round(t, 6))
        if len(seen) == 3:
            clock.advance(0.035)  # overruns 3.5 periods

    return step


def test_runner_catches_up_after_a_short_stall():
    clock, seen = FakeClock(0.0), []
    st = PeriodicRunner(0.01, clock).run(_overrun_at_third_step(clock, seen), max_steps=7)
    # every tick is served, the overdue ones back to back at 0.055 (late), then on time again
    assert seen == [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
    assert st.missed_deadlines == 0 and st.late_steps == 3
    assert clock.now() == pytest.approx(0.06)


def test_runner_skips_and_counts_missed_deadlines_past_the_catch_up_budget():
    clock, seen = FakeClock(0.0), []
    st = PeriodicRunner(0.01, clock, max_catch_up_s=0.0).run(_overrun_at_third_step(clock, seen), max_steps=6)
    assert seen[:3] == [0.0, 0.01, 0.02]
    # ended at 0.055: ticks 0.03 and 0.04 are over a period late and skipped; 0.05 runs late
    assert seen[3] == 0.05 and seen[4] == 0.06
    assert st.missed_deadlines == 2 and st.late_steps == 1


def test_runner_stops_on_event():
    clock = FakeClock()
    stop = threading.Event()

    def step(t):
        if t >= 0.05:
            stop.set()

    st = PeriodicRunner(0.01, clock).run(step, stop)
    assert st.steps == 6


def test_txguard_refuses_outside_allowlist_and_listen_only(vchannel):
    with open_bus(f"virtual:{vchannel}") as tx, open_bus(f"virtual:{vchannel}") as rx:
        g = TxGuard(tx, [0x6A0], name="est")
        assert g.send(can.Message(arbitration_id=0x6A0, data=b"\x00"))
        with pytest.raises(TxRefused, match="0x123 is not in"):
            g.send(can.Message(arbitration_id=0x123, data=b"\x00"))
        lo = TxGuard(tx, [0x6A0], listen_only=True)
        with pytest.raises(TxRefused, match="listen-only"):
            lo.send(can.Message(arbitration_id=0x6A0, data=b"\x00"))
        got = []
        while (m := rx.recv(0.05)) is not None:
            got.append(m.arbitration_id)
    assert got == [0x6A0] and g.sent == 1 and g.refused == 1 and lo.refused == 1


def test_rxqueue_only_enqueues_and_counts_overflow():
    q = RxQueue(maxlen=3)
    for i in range(5):
        q.on_message_received(can.Message(arbitration_id=i))
    assert q.overflows == 2 and [m.arbitration_id for m in q.drain()] == [2, 3, 4] and len(q) == 0


def test_rxqueue_stamps_receive_times_and_wakes_on_its_ids():
    from bench.core.clock import FakeClock

    clock = FakeClock(10.0)
    q = RxQueue(maxlen=3, clock=clock, wake_ids=[0x7])
    for i in range(5):
        clock.advance(0.01)
        q.on_message_received(can.Message(arbitration_id=i, timestamp=99.0))
    assert not q.wake.is_set() and q.overflows == 2 and len(q) == 3
    got = q.drain_stamped()
    assert [m.arbitration_id for m, _ in got] == [2, 3, 4]
    assert [t for _, t in got] == pytest.approx([10.03, 10.04, 10.05])  # the clock's, not the frame's
    q.on_message_received(can.Message(arbitration_id=0x7))
    assert q.wake.is_set() and [m.arbitration_id for m in q.drain()] == [0x7] and len(q) == 0
    plain = RxQueue()
    plain.on_message_received(can.Message(arbitration_id=1, timestamp=5.0))
    assert [(m.arbitration_id, t) for m, t in plain.drain_stamped()] == [(1, 5.0)]


def test_check_ids_free_detects_owner(vchannel):
    with open_bus(f"virtual:{vchannel}") as a, open_bus(f"virtual:{vchannel}") as b:
        a.send(can.Message(arbitration_id=0x6A1, data=b""))
        with pytest.raises(Exception, match="0x6A1 already on the bus"):
            check_ids_free(b, [0x6A0, 0x6A1], 0.05, name="plant")
        check_ids_free(b, [0x6A0], 0.02)


def test_step_times_books_compute_lateness_and_the_seconds_health():
    from bench.bus.node import StepTimes

    t = StepTimes(0.01)  # late: more than 1 ms after the deadline
    assert t.book(0.0, 0.0002, None) is None  # no deadline: compute only
    assert t.book(1.0005, 1.0008, 1.0) == pytest.approx(0.0005)  # 0.5 ms late: not a late step
    assert t.late_steps == 0 and t.last_lateness_us == pytest.approx(500.0)
    assert t.book(2.003, 2.0031, 2.0) == pytest.approx(0.003)
    assert t.late_steps == 1 and t.late_1s == 1 and t.compute.count == 3
    h = t.health_values()
    assert h["LateSteps"] == 1 and h["StepTimeMax"] == pytest.approx(300.0, rel=0.02)
    assert t.health_values()["LateSteps"] == 0 and t.late_steps == 1  # a new second; the run's count stays


def test_a_duration_ends_on_time_even_when_steps_were_skipped():
    """--duration is time on the grid: skipped ticks count, so an overloaded node still stops on time
    (max_steps counts served steps only and would run on past it)."""
    clock, seen = FakeClock(0.0), []
    st = PeriodicRunner(0.01, clock, max_catch_up_s=0.0).run(_overrun_at_third_step(clock, seen), duration_s=0.07)
    assert seen == [0.0, 0.01, 0.02, 0.05, 0.06]  # 0.03 and 0.04 skipped; tick 0.07 is the end
    assert st.steps == 5 and st.missed_deadlines == 2
    clock2, seen2 = FakeClock(0.0), []
    st2 = PeriodicRunner(0.01, clock2, max_catch_up_s=0.0).run(_overrun_at_third_step(clock2, seen2), max_steps=7)
    assert st2.steps == 7 and seen2[-1] == 0.08  # served steps: past 0.07

"""The in-process LocalBus: one order of frames for every subscriber, whoever sends."""

from __future__ import annotations

import sys
import threading

import can
import pytest

from bench.bus.hub import LocalBus


class _Log(can.Listener):
    def __init__(self) -> None:
        self.frames: list[tuple[float, int, int]] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.append((msg.timestamp, msg.arbitration_id, msg.data[0]))


def test_concurrent_senders_reach_every_subscriber_in_one_order():
    bus = LocalBus("order")
    logs = [_Log(), _Log(), _Log()]
    for lg in logs:
        bus.subscribe(lg)
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # hand the GIL over as often as possible: senders interleave

    def sender(can_id: int) -> None:
        for i in range(5000):
            bus.send(can.Message(arbitration_id=can_id, data=[i % 256], is_extended_id=False))

    try:
        threads = [threading.Thread(target=sender, args=(0x100 + k,)) for k in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)
    assert len(logs[0].frames) == 15000 and bus.sent == 15000
    assert logs[0].frames == logs[1].frames == logs[2].frames
    ts = [f[0] for f in logs[0].frames]
    assert all(a <= b for a, b in zip(ts, ts[1:]))


def test_unsubscribe_and_shutdown():
    bus = LocalBus("u")
    a, b = _Log(), _Log()
    bus.subscribe(a)
    bus.subscribe(b)
    bus.send(can.Message(arbitration_id=1, data=[0], is_extended_id=False))
    bus.unsubscribe(a)
    bus.unsubscribe(a)  # not subscribed any more: nothing happens
    bus.send(can.Message(arbitration_id=2, data=[1], is_extended_id=False))
    assert [f[1] for f in a.frames] == [1] and [f[1] for f in b.frames] == [1, 2]
    bus.shutdown()
    with pytest.raises(can.CanOperationError, match="shut down"):
        bus.send(can.Message(arbitration_id=3, data=[2], is_extended_id=False))

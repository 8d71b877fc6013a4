"""Transmit safety on a kernel SocketCAN bus (vcan0): an ECU emulator owns its ids, a second
node that would send one of them refuses to start after listening, and a listen-only node
puts nothing on the bus (counted by a third socket). In-process, so cheap in the guest;
no timing is asserted."""

from __future__ import annotations

import threading

import can
import pytest

from bench.bus.node import TxRefused
from bench.bus.spec import open_bus
from bench.bus.txsafety import TxSafety, make_tx_guard
from bench.codec.protected import ProtectedDatabase
from bench.core.clock import MonotonicClock
from bench.core.errors import SessionError
from bench.ecu.bms import BmsEmulator
from bench.hil.session import DEFAULT_DBC

pytestmark = pytest.mark.vcan


def _args(listen_only=False, listen_before_tx=1.0):
    return TxSafety(listen_only=listen_only, allow_tx=False, listen_before_tx_s=listen_before_tx)


def test_listen_before_tx_and_listen_only_on_vcan(vcan0):
    db = ProtectedDatabase(DEFAULT_DBC["bms"])
    ids = [pm.frame_id for pm in db.sent_by("BMS")]
    stop = threading.Event()
    with open_bus(vcan0) as ecu_bus, open_bus(vcan0) as other, open_bus(vcan0) as quiet:
        emu = BmsEmulator(db, make_tx_guard(ecu_bus, vcan0, ids, _args(listen_before_tx=0.2), name="bms"))
        th = threading.Thread(target=emu.run, args=(ecu_bus, MonotonicClock(), stop), daemon=True)
        th.start()
        try:
            # a second BMS on the same bus: refused before it sends anything
            with pytest.raises(SessionError, match="0x510.*already on the bus"):
                make_tx_guard(other, vcan0, ids, _args(listen_before_tx=2.0), name="second bms")
            # an id nobody sends is free
            g = make_tx_guard(other, vcan0, [0x520], _args(listen_before_tx=0.5))
            assert g.allowed == {0x520}
            # listen-only: the guard and the socket itself refuse; a third socket counts nothing from us
            with open_bus(vcan0) as counter:
                lo = make_tx_guard(quiet, vcan0, [0x6B3], _args(listen_only=True))
                for _ in range(10):
                    with pytest.raises(TxRefused):
                        lo.send(can.Message(arbitration_id=0x6B3, data=bytes(8), is_extended_id=False))
                    with pytest.raises(TxRefused):
                        quiet.send(can.Message(arbitration_id=0x6B3, data=bytes(8), is_extended_id=False))
                seen = []
                while (m := counter.recv(0.5)) is not None and len(seen) < 200:
                    seen.append(m.arbitration_id)
                assert 0x6B3 not in seen and set(seen) <= set(ids)
        finally:
            stop.set()
            th.join(10)
    assert emu.sent > 0

"""Transmit safety: listen-only sends nothing (counted on the bus), the allow-list refuses in
code even past the guard, real interfaces need --allow-tx, and an id already on a bus that is
not virtual stops the node before it sends anything."""

import argparse

import can
import pytest

from bench.bus.node import TxRefused
from bench.bus.spec import BusSpec, open_bus
from bench.bus.txsafety import TxSafety, make_tx_guard
from bench.cli.options import add_tx_safety_arguments, tx_safety
from bench.core.errors import SessionError

VCAN0 = BusSpec("socketcan", "vcan0")
PCAN = BusSpec("pcan", "PCAN_USBBUS1")


def _parse(*argv):
    p = argparse.ArgumentParser()
    add_tx_safety_arguments(p)
    return p.parse_args(list(argv))


def _args(*argv):
    """The transmit-safety settings the flags give."""
    return tx_safety(_parse(*argv))


def _count(bus):
    n = []
    while (m := bus.recv(0.02)) is not None:
        n.append(m.arbitration_id)
    return n


def test_flags_parse_and_exclude_each_other():
    a = _args()
    # not given: None, so a session's listen_before_tx_s can apply (make_tx_guard falls back to 1 s)
    assert a == TxSafety(allow_tx=False, listen_only=False, listen_before_tx_s=None)
    assert _args("--listen-before-tx", "0.2").listen_before_tx_s == 0.2
    with pytest.raises(SystemExit):
        _parse("--allow-tx", "--listen-only")


def test_listen_only_sends_nothing_counted_on_the_bus(vchannel):
    with open_bus(f"virtual:{vchannel}") as bus, open_bus(f"virtual:{vchannel}") as listener:
        guard = make_tx_guard(bus, f"virtual:{vchannel}", [0x520, 0x6B3], _args("--listen-only"), name="dash")
        for i in (0x520, 0x6B3, 0x123):
            with pytest.raises(TxRefused, match="listen-only"):
                guard.send(can.Message(arbitration_id=i, data=b"\x00"))
            with pytest.raises(TxRefused, match="listen-only"):
                bus.send(can.Message(arbitration_id=i, data=b"\x00"))  # even past the guard
        with pytest.raises(TxRefused):
            bus.send_periodic(can.Message(arbitration_id=0x520), 0.01)
        assert _count(listener) == [] and guard.sent == 0 and guard.refused == 3


def test_listen_only_needs_no_allow_tx_on_a_real_interface(vchannel):
    with open_bus(f"virtual:{vchannel}") as bus:
        g = make_tx_guard(bus, PCAN, [0x520], _args("--listen-only"))
        assert g.listen_only


def test_allow_list_refuses_in_code_even_past_the_guard(vchannel):
    with open_bus(f"virtual:{vchannel}") as bus, open_bus(f"virtual:{vchannel}") as listener:
        guard = make_tx_guard(bus, f"virtual:{vchannel}", [0x520], _args(), name="plant")
        assert guard.send(can.Message(arbitration_id=0x520, data=b"\x01"))
        with pytest.raises(TxRefused, match="0x521 is not in"):
            guard.send(can.Message(arbitration_id=0x521, data=b"\x01"))
        with pytest.raises(TxRefused, match="0x510 is not in"):
            bus.send(can.Message(arbitration_id=0x510, data=b"\x01"))
        assert _count(listener) == [0x520]


def test_real_interface_needs_allow_tx(vchannel):
    with open_bus(f"virtual:{vchannel}") as bus:
        with pytest.raises(SessionError, match="real interface pcan:PCAN_USBBUS1 without --allow-tx"):
            make_tx_guard(bus, PCAN, [0x520], _args(), name="plant")
        g = make_tx_guard(bus, PCAN, [0x520], _args("--allow-tx", "--listen-before-tx", "0.05"), name="plant")
        assert g.allowed == {0x520}


def test_vcan_needs_no_allow_tx_but_listens_first(vchannel):
    with open_bus(f"virtual:{vchannel}") as bus, open_bus(f"virtual:{vchannel}") as other:
        other.send(can.Message(arbitration_id=0x524, data=b""))  # traffic, but not our ids
        g = make_tx_guard(bus, VCAN0, [0x520], _args("--listen-before-tx", "0.05"))
        assert g.allowed == {0x520}
    with (
        open_bus(f"virtual:{vchannel}") as bus,
        open_bus(f"virtual:{vchannel}") as other,
        open_bus(f"virtual:{vchannel}") as listener,
    ):
        other.send(can.Message(arbitration_id=0x520, data=b""))
        with pytest.raises(SessionError, match="0x520 already on the bus"):
            make_tx_guard(bus, VCAN0, [0x520, 0x521], _args("--listen-before-tx", "0.05"), name="plant")
        assert _count(listener) == [0x520]  # only the other node's frame: we sent nothing


def test_virtual_bus_skips_the_listen(vchannel):
    with open_bus(f"virtual:{vchannel}") as bus, open_bus(f"virtual:{vchannel}") as other:
        other.send(can.Message(arbitration_id=0x520, data=b""))
        make_tx_guard(bus, f"virtual:{vchannel}", [0x520], _args())  # virtual: no listen, no refusal


def test_negative_listen_time_is_refused(vchannel):
    with open_bus(f"virtual:{vchannel}") as bus:
        with pytest.raises(SessionError, match="must be >= 0"):
            make_tx_guard(bus, VCAN0, [1], TxSafety(listen_before_tx_s=-1.0))


def test_listen_only_nodes_run_and_send_nothing(vchannel):
    """An emulator and the HIL node under --listen-only: they step normally, the bus stays silent."""
    from bench.ecu.bms import BmsEmulator
    from bench.hil.adapters import ExternalBms, HilNode, PlantSignals
    from bench.hil.supervise import EventLog
    from hil_rig import DBS, drain

    with (
        open_bus(f"virtual:{vchannel}") as a,
        open_bus(f"virtual:{vchannel}") as b,
        open_bus(f"virtual:{vchannel}") as listener,
    ):
        emu = BmsEmulator(DBS["bms"], make_tx_guard(a, f"virtual:{vchannel}", [0x510, 0x511], _args("--listen-only")))
        node = HilNode([ExternalBms(DBS["bms"])], DBS["bench"], None, log=EventLog())
        node.tx = make_tx_guard(b, f"virtual:{vchannel}", node.tx_ids, _args("--listen-only"))
        for k in range(100):
            emu.step(k * 0.01)
            node.step(k * 0.01, drain(b), PlantSignals(10.0, 360.0))
        assert drain(listener) == []
        assert emu.tx.refused == 70 and emu.sent == 0  # 50 BMS_Status + 20 BMS_Limits held back
        assert node.tx.refused >= 100 and node.sent == 0

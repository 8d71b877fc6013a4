"""A deterministic HIL rig for tests: emulated ECUs and the bench's HilNode on one virtual
bus, stepped in lock-step on a FakeClock, with an independent listener counting frames."""

from __future__ import annotations

import can

from bench.bus.node import TxGuard
from bench.bus.spec import open_bus
from bench.codec.protected import ProtectedDatabase
from bench.core.clock import FakeClock
from bench.ecu.bms import BmsEmulator
from bench.ecu.inverter import InverterEmulator
from bench.hil.adapters import ExternalBms, ExternalInverter, HilNode, PlantSignals
from bench.hil.session import DEFAULT_DBC
from bench.hil.supervise import EventLog

DBS = {k: ProtectedDatabase(v) for k, v in DEFAULT_DBC.items()}
STEP_S = 0.01


def drain(bus: can.BusABC) -> list[can.Message]:
    out = []
    while (m := bus.recv(0)) is not None:
        out.append(m)
    return out


#: the simulated pack and motor while cruising: 40 A, 360 V, 25 °C, 80 Nm, 3000 rpm
CRUISE = PlantSignals(40.0, 360.0, 25.0, 80.0, 3000.0)


class Rig:
    """``with Rig(vchannel, faults_bms=[...]) as rig: rig.run_until(3.0)``; ``rig.seen`` holds
    every frame on the bus as (t, frame), as an independent listener received it."""

    def __init__(
        self, channel: str, *, ecus=("bms", "inverter"), faults=None, recover_s=0.5, params=None, signals=CRUISE
    ):
        faults = faults or {}
        params = params or {}
        self.clock = FakeClock(0.0)
        self.t = 0.0
        self.sig = signals
        self._buses = []
        self.bench_bus = self._open(channel)
        self.listener = self._open(channel)
        self.ops_bus = self._open(channel)
        self.emulators = {}
        adapters = []
        for e in ecus:
            db = DBS[e]
            b = self._open(channel)
            cls, node = (BmsEmulator, "BMS") if e == "bms" else (InverterEmulator, "INV")
            self.emulators[e] = cls(
                db,
                TxGuard(b, [pm.frame_id for pm in db.sent_by(node)], name=e),
                faults=faults.get(e, ()),
                step_s=STEP_S,
                **({"params": params[e]} if e in params else {}),
            )
            self.emulators[e]._bus = b
            adapters.append(ExternalBms(db) if e == "bms" else ExternalInverter(db))
        self.log = EventLog()
        self.node = HilNode(adapters, DBS["bench"], None, recover_s=recover_s, log=self.log)
        self.node.tx = TxGuard(self.bench_bus, self.node.tx_ids, name="bench")
        self.ops = TxGuard(self.ops_bus, [DBS["bench"]["BENCH_CMD"].frame_id], name="ops")
        self.seen: list[tuple[float, can.Message]] = []
        self.states: list[tuple[float, int, int]] = []  # (t, state, fault flags) per step
        self.inputs = []
        self._cmd_counter = 0

    def _open(self, ch):
        b = open_bus(f"virtual:{ch}")
        self._buses.append(b)
        return b

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for b in self._buses:
            b.shutdown()

    def step(self):
        t = self.t
        self.clock.sleep_until(t)
        for e in self.emulators.values():
            e.step(t, drain(e._bus))
        hin = self.node.step(t, drain(self.bench_bus), self.sig)
        sup = self.node.supervisor
        self.states.append((t, sup.state, sup.fault_flags))
        self.inputs.append((t, hin))
        for m in drain(self.listener):
            self.seen.append((t, m))
        drain(self.ops_bus)
        self.t = round(t + STEP_S, 9)
        return hin

    def run_until(self, t_end: float):
        while self.t <= t_end + 1e-9:
            self.step()

    def clear_fault(self):
        pm = DBS["bench"]["BENCH_CMD"]
        self.ops.send(pm.encode({"CmdTarget": 4, "ClearFault": 1}, self._cmd_counter))
        self._cmd_counter += 1

    # -- what the independent listener saw ---------------------------------------------------
    def frames(self, name: str, db: str):
        pm = DBS[db][name]
        return [(t, pm.check(m.data)) for t, m in self.seen if m.arbitration_id == pm.frame_id]

    def first_state(self, state: int, after: float = 0.0):
        return next((t for t, s, _f in self.states if s == state and t >= after - 1e-9), None)

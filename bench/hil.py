"""External ECUs in the plant's loop: an external BMS and an external inverter controller.

The plant node calls :meth:`HilNode.step` once per plant step with the frames it received
and what its simulated powertrain has now (:class:`PlantSignals`); it gets back what the
external ECUs say (:class:`HilInputs`) and uses it in place of its own model:

* :class:`ExternalBms` publishes the simulated pack current, voltage and cell temperature
  (``BMS_PackMeas``: what the BMS's sensors would measure) and reads the BMS's SOC and its
  discharge/charge power and current limits (``BMS_Status``, ``BMS_Limits``). The plant
  obeys those limits instead of its own tables; on a BMS fault they are zero.
* :class:`ExternalInverter` sends the driver's torque request (``INV_TrqReq``) and the rig
  state (``INV_RigState``: shaft speed, DC-link voltage), and reads actual torque, speed and
  DC current (``INV_Status``), which replace the plant's motor and inverter model.

The plant hook (what the plant's step needs to accept), in the plant node's loop::

    hil_in = hil.step(t, frames, PlantSignals(i_batt_a, v_batt_v, temp_c, trq_req_nm, speed_rpm))
    plant.step(dt, limits_override=hil_in.battery_limits, motor_override=hil_in.motor,
               safe=hil_in.safe)

On any fault (:mod:`bench.supervise`) the node is in its safe state at the step it sees the
fault: the torque request it sends is 0 with Enable 0, ``HilInputs.safe`` is True (the
plant holds zero torque), and a ``BENCH_STATUS_SESSION`` frame with the fault flags goes
out at once (besides its 100 ms cycle), so the dashboard shows it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable

import can

from bench.ecu.codec import ProtectedDatabase, ProtectedMessage
from bench.node import TxGuard
from bench.supervise import INIT, RUN, SAFE, EventLog, MessageMonitor, MonitorConfig, Supervisor


@dataclasses.dataclass(frozen=True)
class PlantSignals:
    """What the simulated powertrain has at this step (inputs to the external ECUs)."""

    pack_current_a: float = 0.0  # positive = discharge
    pack_voltage_v: float = 0.0
    cell_temp_c: float = 25.0
    torque_req_nm: float = 0.0  # the driver's request after the plant's own limits
    motor_speed_rpm: float = 0.0


@dataclasses.dataclass(frozen=True)
class BatteryLimits:
    """What the BMS allows now; positive magnitudes [W], [A]."""

    max_discharge_w: float
    max_charge_w: float
    max_discharge_a: float
    max_charge_a: float


ZERO_LIMITS = BatteryLimits(0.0, 0.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class MotorActuals:
    """What the inverter reports: shaft torque [Nm], speed [rpm], DC current [A] (+ = drawn)."""

    torque_nm: float
    speed_rpm: float
    dc_current_a: float


@dataclasses.dataclass(frozen=True)
class HilInputs:
    """What the external ECUs give the plant this step (None: that component is simulated)."""

    safe: bool
    battery_limits: BatteryLimits | None = None
    bms_soc_pct: float | None = None
    motor: MotorActuals | None = None


class Cyclic:
    """A bench-sent protected message on its own absolute schedule with its own counter."""

    def __init__(self, pm: ProtectedMessage, cycle_s: float | None = None) -> None:
        self.pm = pm
        self.cycle_s = cycle_s or pm.cycle_s
        if not self.cycle_s:
            raise ValueError(f"message {pm.name} has no cycle time")
        self.next_t: float | None = None
        self.counter = 0

    def due(self, t: float) -> bool:
        """True (and the schedule advanced) when a frame is due at ``t``."""
        if self.next_t is None:
            self.next_t = t
        if t + 1e-9 < self.next_t:
            return False
        k = math.floor((t - self.next_t) / self.cycle_s + 1e-9) + 1
        self.next_t += k * self.cycle_s
        return True

    def frame(self, values: dict[str, float]) -> can.Message:
        msg = self.pm.encode(values, self.counter)
        self.counter = (self.counter + 1) % (self.pm.counter_modulo or 1)
        return msg


class ExternalBms:
    """The bench's side of an external BMS (dbc/ecu_bms.dbc by default names)."""

    component = "battery"

    def __init__(self, db: ProtectedDatabase, *, ecu: str = "bms", cfg: dict[str, MonitorConfig] | None = None,
                 status: str = "BMS_Status", limits: str = "BMS_Limits", meas: str = "BMS_PackMeas") -> None:
        cfg = cfg or {}
        self.ecu = ecu
        self.status = MessageMonitor(db[status], ecu, cfg.get(status, MonitorConfig()))
        self.limits_mon = MessageMonitor(db[limits], ecu, cfg.get(limits, MonitorConfig()))
        self.monitors = [self.status, self.limits_mon]
        self.meas = Cyclic(db[meas])
        self.tx_messages = [db[meas]]

    def outgoing(self, t: float, sig: PlantSignals, safe: bool) -> list[can.Message]:
        if not self.meas.due(t):
            return []
        return [self.meas.frame({
            "PackCurrent": max(-1500.0, min(1500.0, sig.pack_current_a)),
            "PackVoltage": max(0.0, min(800.0, sig.pack_voltage_v)),
            "CellTemp": max(-40.0, min(100.0, sig.cell_temp_c)),
        })]

    def contribute(self, safe: bool, out: dict) -> None:
        v = self.limits_mon.values
        if safe or v is None:
            out["battery_limits"] = ZERO_LIMITS
        else:
            out["battery_limits"] = BatteryLimits(
                v["MaxDischargePower"] * 1e3, v["MaxChargePower"] * 1e3, v["MaxDischargeCurrent"], v["MaxChargeCurrent"]
            )
        s = self.status.values
        out["bms_soc_pct"] = None if s is None else s["SOC"]


class ExternalInverter:
    """The bench's side of an external inverter controller (dbc/ecu_inverter.dbc names)."""

    component = "motor"

    def __init__(self, db: ProtectedDatabase, *, ecu: str = "inverter", cfg: dict[str, MonitorConfig] | None = None,
                 status: str = "INV_Status", request: str = "INV_TrqReq", rig: str = "INV_RigState") -> None:
        cfg = cfg or {}
        self.ecu = ecu
        self.status = MessageMonitor(db[status], ecu, cfg.get(status, MonitorConfig()))
        self.monitors = [self.status]
        self.request = Cyclic(db[request])
        self.rig = Cyclic(db[rig])
        self.tx_messages = [db[request], db[rig]]
        self.last_torque_req_nm: float | None = None

    def outgoing(self, t: float, sig: PlantSignals, safe: bool) -> list[can.Message]:
        out = []
        if self.request.due(t):
            trq = 0.0 if safe else max(-400.0, min(400.0, sig.torque_req_nm))
            self.last_torque_req_nm = trq
            out.append(self.request.frame({"TorqueReq": trq, "Enable": 0 if safe else 1}))
        if self.rig.due(t):
            out.append(self.rig.frame({
                "MotorSpeed": max(-15000.0, min(15000.0, sig.motor_speed_rpm)),
                "DcVoltage": max(0.0, min(800.0, sig.pack_voltage_v)),
            }))
        return out

    def contribute(self, safe: bool, out: dict) -> None:
        v = self.status.values
        if safe or v is None:
            out["motor"] = MotorActuals(0.0, (v or {}).get("MotorSpeed", 0.0), 0.0)
        else:
            out["motor"] = MotorActuals(v["TorqueAct"], v["MotorSpeed"], v["DcCurrent"])


class HilNode:
    """Runs the external-ECU adapters and the :class:`~bench.supervise.Supervisor` in a node's step.

    :param adapters: :class:`ExternalBms` / :class:`ExternalInverter` instances.
    :param bench_db: dbc/bench.dbc, for ``BENCH_STATUS_SESSION`` (sent) and ``BENCH_CMD`` (read).
    :param tx: the node's transmit guard; its allow-list must hold :attr:`tx_ids`.
    :param recover_s: healthy time before leaving the safe state [s].
    """

    def __init__(self, adapters: Iterable, bench_db: ProtectedDatabase, tx: TxGuard | None, *,
                 recover_s: float = 1.0, log: EventLog | None = None) -> None:
        self.adapters = list(adapters)
        self.supervisor = Supervisor([m for a in self.adapters for m in a.monitors], recover_s=recover_s, log=log)
        self.tx = tx
        self.status = Cyclic(bench_db["BENCH_STATUS_SESSION"])
        self.cmd = bench_db["BENCH_CMD"]
        self.tx_ids = frozenset([self.status.pm.frame_id] + [pm.frame_id for a in self.adapters for pm in a.tx_messages])
        self._last_state: int | None = None
        self._last_flags = 0
        self.deadline_misses = 0
        self.step_lateness_us = 0.0
        self.sent = 0
        self.bad_commands = 0

    @property
    def log(self) -> EventLog:
        return self.supervisor.log

    def step(self, t: float, frames: Iterable[can.Message], sig: PlantSignals) -> HilInputs:
        """One step at ``t`` [s]: check frames, update the safe state, send what is due."""
        sup = self.supervisor
        cmd_id = self.cmd.frame_id
        for m in frames:
            if m.arbitration_id == cmd_id:
                self._command(m, t)
            else:
                sup.feed(m, t)
        state = sup.update(t)
        safe = sup.safe
        out: list[can.Message] = []
        for a in self.adapters:
            out.extend(a.outgoing(t, sig, safe))
        flags = sup.fault_flags
        changed = state != self._last_state or flags != self._last_flags
        if self.status.due(t) or changed:
            out.append(self.status.frame({
                "NodeState": state,
                "FaultFlags": flags,
                "StepLateness": min(65535.0, self.step_lateness_us),
                "DeadlineMisses": min(65535, self.deadline_misses),
                "WatchdogState": sup.watchdog_state(t),
            }))
        self._last_state, self._last_flags = state, flags
        if self.tx is not None:
            for f in out:
                if self.tx.send(f):
                    self.sent += 1
        res: dict = {}
        for a in self.adapters:
            a.contribute(safe, res)
        return HilInputs(safe=safe, **res)

    def _command(self, m: can.Message, t: float) -> None:
        d = self.cmd.check(m.data)
        if d.values is None:
            self.bad_commands += 1
            return
        if d.values.get("ClearFault", 0) >= 0.5 and int(d.values.get("CmdTarget", 0)) in (0, 4):
            self.supervisor.clear_fault(t)

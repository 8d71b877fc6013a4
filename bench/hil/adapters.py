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
    plant.step(dt, v_ref, f_ext, i_aux, limits=hil_in.battery_limits, motor=hil_in.motor)
    # or plant.safe_step(dt) when hil_in.safe (bench.hil.hil_plant.HilPlant does this)

On any fault (:mod:`bench.hil.supervise`) the node is in its safe state at the step it sees the
fault: the torque request it sends is 0 with Enable 0, ``HilInputs.safe`` is True (the
plant holds zero torque), and a ``BENCH_STATUS_SESSION`` frame with the fault flags goes
out at once (besides its 100 ms cycle), so the dashboard shows it.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Iterable
from typing import overload

import can

from bench.bus.node import TxGuard
from bench.codec.protected import ProtectedDatabase, ProtectedMessage
from bench.hil.supervise import EventLog, MessageMonitor, MonitorConfig, Supervisor
from bench.plant.external import ZERO_LIMITS, BatteryLimits, MotorActuals  # noqa: F401 - re-exported


@dataclasses.dataclass(frozen=True)
class PlantSignals:
    """What the simulated powertrain has at this step (inputs to the external ECUs)."""

    pack_current_a: float = 0.0  # positive = discharge
    pack_voltage_v: float = 0.0
    cell_temp_c: float = 25.0
    torque_req_nm: float = 0.0  # the driver's request after the plant's own limits
    motor_speed_rpm: float = 0.0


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
        cyc = cycle_s or pm.cycle_s
        if not cyc:
            raise ValueError(f"message {pm.name} has no cycle time")
        self.cycle_s: float = cyc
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


#: unit a role wants → DBC units it accepts and their factor to the wanted unit
_UNITS = {
    "W": {"W": 1.0, "kW": 1e3},
    "A": {"A": 1.0},
    "V": {"V": 1.0},
    "Nm": {"Nm": 1.0, "N.m": 1.0, "N*m": 1.0},
    "rpm": {"rpm": 1.0, "1/min": 1.0},
    "%": {"%": 1.0},
    "degC": {"degC": 1.0, "°C": 1.0, "C": 1.0, "deg C": 1.0},
    "": {"": 1.0},
}


@dataclasses.dataclass(frozen=True)
class Role:
    """One quantity an adapter exchanges: its unit and whether a session must map it."""

    unit: str
    required: bool = True
    default: str | None = None  # "Message.Signal" in the shipped ECU database


class SignalMapError(ValueError):
    """A role's signal mapping is wrong (the session loader turns it into a SessionError)."""

    def __init__(self, role: str, text: str) -> None:
        super().__init__(text)
        self.role = role


def resolve_roles(
    db: ProtectedDatabase, roles: dict[str, Role], mapping: dict[str, str] | None
) -> dict[str, tuple[str, str, float]]:
    """``role → (message, signal, factor to the role's unit)`` from ``mapping`` over the defaults.

    :raises SignalMapError: unknown role, bad ``Message.Signal``, missing signal, unit that
        cannot be converted, a required role unmapped.
    """
    mapping = dict(mapping or {})
    for r in mapping:
        if r not in roles:
            raise SignalMapError(r, f"unknown role {r!r} (known: {', '.join(roles)})")
    out = {}
    for r, role in roles.items():
        ref = mapping.get(r, role.default)
        if ref is None:
            if role.required:
                raise SignalMapError(r, f"role {r} must be mapped to a Message.Signal")
            continue
        if not isinstance(ref, str) or ref.count(".") != 1:
            raise SignalMapError(r, f"role {r}: {ref!r} is not 'Message.Signal'")
        mname, sname = ref.split(".")
        if mname not in db.by_name:
            raise SignalMapError(
                r, f"role {r}: {db.path} has no message {mname!r} (known: {', '.join(sorted(db.by_name))})"
            )
        msg = db.by_name[mname].msg
        try:
            sig = msg.get_signal_by_name(sname)
        except KeyError:
            known = ", ".join(s.name for s in msg.signals)
            raise SignalMapError(r, f"role {r}: message {mname} has no signal {sname!r} (known: {known})") from None
        unit = (sig.unit or "").strip()
        factors = _UNITS.get(role.unit, {role.unit: 1.0})
        if unit not in factors and not (unit == "" and role.unit in ("%", "")):
            raise SignalMapError(
                r, f"role {r}: signal {ref} is in {unit or 'no unit'!r}, expected {role.unit} ({'/'.join(factors)})"
            )
        out[r] = (mname, sname, factors.get(unit, 1.0))
    return out


class ExternalEcu(abc.ABC):
    """The bench's side of one external ECU: monitors what it sends, sends what it reads.

    Subclasses declare ``IN_ROLES`` (read from the ECU) and ``OUT_ROLES`` (sent to it);
    a session maps each role to a ``Message.Signal`` of the ECU's DBC (defaults: the
    shipped dbc/ecu_*.dbc).

    :param receive: extra messages to supervise besides those the roles read.
    :param cfg: per-message supervision settings.
    :raises SignalMapError: see :func:`resolve_roles`.
    """

    component = ""
    IN_ROLES: dict[str, Role] = {}
    OUT_ROLES: dict[str, Role] = {}

    def __init__(
        self,
        db: ProtectedDatabase,
        *,
        ecu: str,
        signals: dict[str, str] | None = None,
        receive: Iterable[str] = (),
        cfg: dict[str, MonitorConfig] | None = None,
    ) -> None:
        cfg = cfg or {}
        self.ecu = ecu
        self.db = db
        signals = dict(signals or {})
        roles = {**self.IN_ROLES, **self.OUT_ROLES}
        self.map = resolve_roles(db, roles, signals)
        in_msgs = list(dict.fromkeys([self.map[r][0] for r in self.IN_ROLES if r in self.map] + list(receive)))
        out_msgs = list(dict.fromkeys(self.map[r][0] for r in self.OUT_ROLES if r in self.map))
        clash = set(in_msgs) & set(out_msgs)
        if clash:
            raise SignalMapError(
                next(iter(self.OUT_ROLES)), f"message(s) {', '.join(sorted(clash))} both read from and sent to {ecu}"
            )
        self.monitors = [MessageMonitor(db[n], ecu, cfg.get(n, MonitorConfig())) for n in in_msgs]
        self._mon = {m.name: m for m in self.monitors}
        self.cyclic = [Cyclic(db[n]) for n in out_msgs]
        self.tx_messages = [c.pm for c in self.cyclic]

    @overload
    def read(self, role: str) -> float | None: ...
    @overload
    def read(self, role: str, default: float) -> float: ...
    def read(self, role: str, default: float | None = None) -> float | None:
        """Last good value of ``role`` in the role's unit (``default`` when unmapped or unseen)."""
        ref = self.map.get(role)
        if ref is None:
            return default
        v = self._mon[ref[0]].values
        return default if v is None else v[ref[1]] * ref[2]

    def outgoing(self, t: float, sig: PlantSignals, safe: bool) -> list[can.Message]:
        vals = self.out_values(sig, safe)
        out = []
        for c in self.cyclic:
            if c.due(t):
                frame = {}
                for role, (m, s, f) in self.map.items():
                    if m == c.pm.name and role in vals:
                        frame[s] = _clamped(c.pm, s, vals[role] / f)
                out.append(c.frame(frame))
        return out

    @abc.abstractmethod
    def out_values(self, sig: PlantSignals, safe: bool) -> dict[str, float]:
        """Subclass hook."""

    @abc.abstractmethod
    def contribute(self, safe: bool, out: dict) -> None:
        """Subclass hook."""


def _clamped(pm: ProtectedMessage, signal: str, v: float) -> float:
    s = pm.msg.get_signal_by_name(signal)
    if s.minimum is not None and v < s.minimum:
        return float(s.minimum)
    if s.maximum is not None and v > s.maximum:
        return float(s.maximum)
    return v


class ExternalBms(ExternalEcu):
    """An external BMS: the plant obeys its limits and shows its SOC (dbc/ecu_bms.dbc defaults)."""

    component = "battery"
    IN_ROLES = {
        "soc_pct": Role("%", default="BMS_Status.SOC"),
        "max_discharge_w": Role("W", default="BMS_Limits.MaxDischargePower"),
        "max_charge_w": Role("W", default="BMS_Limits.MaxChargePower"),
        "max_discharge_a": Role("A", required=False, default="BMS_Limits.MaxDischargeCurrent"),
        "max_charge_a": Role("A", required=False, default="BMS_Limits.MaxChargeCurrent"),
    }
    OUT_ROLES = {
        "pack_current_a": Role("A", default="BMS_PackMeas.PackCurrent"),
        "pack_voltage_v": Role("V", default="BMS_PackMeas.PackVoltage"),
        "cell_temp_c": Role("degC", required=False, default="BMS_PackMeas.CellTemp"),
    }

    def __init__(self, db: ProtectedDatabase, *, ecu: str = "bms", **kw) -> None:
        super().__init__(db, ecu=ecu, **kw)

    def out_values(self, sig: PlantSignals, safe: bool) -> dict[str, float]:
        # the BMS keeps measuring in the safe state: its SOC must not lose track
        return {
            "pack_current_a": sig.pack_current_a,
            "pack_voltage_v": sig.pack_voltage_v,
            "cell_temp_c": sig.cell_temp_c,
        }

    def contribute(self, safe: bool, out: dict) -> None:
        dis_w, chg_w = self.read("max_discharge_w"), self.read("max_charge_w")
        if safe or dis_w is None or chg_w is None:
            out["battery_limits"] = ZERO_LIMITS
        else:
            inf = float("inf")
            out["battery_limits"] = BatteryLimits(
                dis_w, chg_w, self.read("max_discharge_a", inf), self.read("max_charge_a", inf)
            )
        out["bms_soc_pct"] = self.read("soc_pct")


class ExternalInverter(ExternalEcu):
    """An external inverter controller: its actuals replace the plant's motor and inverter model."""

    component = "motor"
    IN_ROLES = {
        "torque_nm": Role("Nm", default="INV_Status.TorqueAct"),
        "speed_rpm": Role("rpm", default="INV_Status.MotorSpeed"),
        "dc_current_a": Role("A", default="INV_Status.DcCurrent"),
    }
    OUT_ROLES = {
        "torque_req_nm": Role("Nm", default="INV_TrqReq.TorqueReq"),
        "enable": Role("", required=False, default="INV_TrqReq.Enable"),
        "rig_speed_rpm": Role("rpm", required=False, default="INV_RigState.MotorSpeed"),
        "dc_voltage_v": Role("V", required=False, default="INV_RigState.DcVoltage"),
    }

    def __init__(self, db: ProtectedDatabase, *, ecu: str = "inverter", **kw) -> None:
        super().__init__(db, ecu=ecu, **kw)
        self.last_torque_req_nm: float | None = None

    def out_values(self, sig: PlantSignals, safe: bool) -> dict[str, float]:
        trq = 0.0 if safe else sig.torque_req_nm
        self.last_torque_req_nm = trq
        return {
            "torque_req_nm": trq,
            "enable": 0.0 if safe else 1.0,
            "rig_speed_rpm": sig.motor_speed_rpm,
            "dc_voltage_v": sig.pack_voltage_v,
        }

    def contribute(self, safe: bool, out: dict) -> None:
        trq, spd, cur = self.read("torque_nm"), self.read("speed_rpm"), self.read("dc_current_a")
        if safe or trq is None or spd is None or cur is None:
            out["motor"] = MotorActuals(0.0, spd or 0.0, 0.0)
        else:
            out["motor"] = MotorActuals(trq, spd, cur)


class HilNode:
    """Runs the external-ECU adapters and the :class:`~bench.hil.supervise.Supervisor` in a node's step.

    :param adapters: :class:`ExternalBms` / :class:`ExternalInverter` instances.
    :param bench_db: dbc/bench.dbc, for ``BENCH_STATUS_SESSION`` (sent) and ``BENCH_CMD`` (read).
    :param tx: the node's transmit guard; its allow-list must hold :attr:`tx_ids`.
    :param recover_s: healthy time before leaving the safe state [s].
    :param step_s: the calling node's step [s] (a step later than half of it bunches arrivals).
    """

    def __init__(
        self,
        adapters: Iterable,
        bench_db: ProtectedDatabase,
        tx: TxGuard | None,
        *,
        recover_s: float = 1.0,
        log: EventLog | None = None,
        step_s: float = 0.01,
    ) -> None:
        self.step_s = step_s
        self.adapters = list(adapters)
        self.supervisor = Supervisor([m for a in self.adapters for m in a.monitors], recover_s=recover_s, log=log)
        self.tx = tx
        self.status = Cyclic(bench_db["BENCH_STATUS_SESSION"])
        self.cmd = bench_db["BENCH_CMD"]
        self.tx_ids = frozenset(
            [self.status.pm.frame_id] + [pm.frame_id for a in self.adapters for pm in a.tx_messages]
        )
        self._last_state: int | None = None
        self._last_flags = 0
        self.deadline_misses = 0
        self.step_lateness_us = 0.0
        self.sent = 0
        self.bad_commands = 0

    @property
    def log(self) -> EventLog:
        return self.supervisor.log

    def step(self, t: float, frames: Iterable[can.Message], sig: PlantSignals, *, late_s: float = 0.0) -> HilInputs:
        """One step at ``t`` [s] (its deadline): check frames, update the safe state, send what is due.

        :param late_s: how late this step started [s] (the node's clock minus ``t``).
        """
        sup = self.supervisor
        cmd_id = self.cmd.frame_id
        bunched = late_s > self.step_s / 2
        for m in frames:
            if m.arbitration_id == cmd_id:
                self._command(m, t)
            else:
                sup.feed(m, t, bunched=bunched)
        state = sup.update(t)
        safe = sup.safe
        out: list[can.Message] = []
        for a in self.adapters:
            out.extend(a.outgoing(t, sig, safe))
        flags = sup.fault_flags
        changed = state != self._last_state or flags != self._last_flags
        if self.status.due(t) or changed:
            out.append(
                self.status.frame(
                    {
                        "NodeState": state,
                        "FaultFlags": flags,
                        "StepLateness": min(65535.0, self.step_lateness_us),
                        "DeadlineMisses": min(65535, self.deadline_misses),
                        "WatchdogState": sup.watchdog_state(t),
                    }
                )
            )
        self._last_state, self._last_flags = state, flags
        if self.tx is not None:
            if self.tx.listen_only:  # nothing may leave; the guard counts what was held back
                self.tx.refused += len(out)
            else:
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

"""An emulated inverter (motor) controller on a rig.

The bench sends a torque request (``INV_TrqReq``) and the rig's state (``INV_RigState``:
the load machine holds the shaft at the plant's motor speed, the DC link is at the
simulated battery's voltage). The inverter follows the request with a first-order lag,
limited by its torque–power envelope (``min(T_peak, P_max/ω)``, defaults: the Brusa 82 kW
machine of the C30 Electric, 220 Nm peak), and reports actual torque, measured speed and
the DC current it draws, ``(T·ω ± losses)/V_dc`` with a constant efficiency. Without a
fresh, enabled request for 3 cycles it ramps the torque to zero (its own watchdog).
"""

from __future__ import annotations

import dataclasses
import math

from bench.core.errors import ParameterError
from bench.ecu.base import EcuEmulator

INIT, READY, RUN, DERATE, FAULT = range(5)


@dataclasses.dataclass(frozen=True)
class InverterParams:
    """The emulated inverter's own parameters.

    :raises ParameterError: a value outside its physical range.
    """

    peak_torque_nm: float = 220.0
    peak_power_kw: float = 82.0
    tau_s: float = 0.02  # torque response time constant
    efficiency: float = 0.9  # motor and inverter together
    idle_loss_w: float = 150.0  # switching and control losses while enabled

    def __post_init__(self) -> None:
        if not (self.peak_torque_nm > 0 and self.peak_power_kw > 0 and self.tau_s >= 0):
            raise ParameterError("inverter parameters peak_torque_nm, peak_power_kw must be > 0, tau_s >= 0")
        if not 0 < self.efficiency <= 1:
            raise ParameterError("inverter parameter efficiency must be within (0, 1]")
        if self.idle_loss_w < 0:
            raise ParameterError("inverter parameter idle_loss_w must be >= 0")


class InverterEmulator(EcuEmulator):
    """Inverter: reads ``INV_TrqReq`` and ``INV_RigState``; sends ``INV_Status``."""

    node = "INV"
    main_message = "INV_Status"
    main_signal = "TorqueAct"

    def __init__(self, db, tx, *, params: InverterParams = InverterParams(), **kw) -> None:
        super().__init__(db, tx, **kw)
        self.p = params
        self.torque_req_nm = 0.0
        self.enable = False
        self.speed_rpm = 0.0
        self.dc_voltage_v = 0.0
        self.torque_nm = 0.0
        self.dc_current_a = 0.0
        self.state = INIT
        self._t_last: float | None = None

    def on_input(self, name: str, values: dict[str, float], t: float) -> None:
        if name == "INV_TrqReq":
            self.torque_req_nm = values["TorqueReq"]
            self.enable = values["Enable"] >= 0.5
        else:
            self.speed_rpm = values["MotorSpeed"]
            self.dc_voltage_v = values["DcVoltage"]

    def torque_limit_nm(self, speed_rpm: float) -> float:
        """Envelope at ``speed_rpm``: min(peak torque, peak power / ω) [Nm]."""
        w = abs(speed_rpm) * math.pi / 30.0
        return self.p.peak_torque_nm if w < 1e-6 else min(self.p.peak_torque_nm, self.p.peak_power_kw * 1e3 / w)

    def update(self, t: float) -> None:
        dt = 0.0 if self._t_last is None else t - self._t_last
        self._t_last = t
        commanded = self.input_fresh("INV_TrqReq", t) and self.enable and self.input_fresh("INV_RigState", t)
        lim = self.torque_limit_nm(self.speed_rpm)
        target = max(-lim, min(lim, self.torque_req_nm)) if commanded else 0.0
        a = 1.0 if self.p.tau_s == 0 else 1.0 - math.exp(-dt / self.p.tau_s)
        self.torque_nm += (target - self.torque_nm) * a
        if not commanded and abs(self.torque_nm) < 0.05:
            self.torque_nm = 0.0
        w = self.speed_rpm * math.pi / 30.0
        p_mech = self.torque_nm * w
        p_dc = (p_mech / self.p.efficiency if p_mech >= 0 else p_mech * self.p.efficiency) + (
            self.p.idle_loss_w if commanded else 0.0
        )
        self.dc_current_a = p_dc / self.dc_voltage_v if self.dc_voltage_v > 1.0 else 0.0
        if "INV_TrqReq" not in self.last_input_t:
            self.state = INIT
        elif not commanded:
            self.state = READY
        else:
            self.state = DERATE if abs(self.torque_req_nm) > lim else RUN

    def values(self, name: str, t: float) -> dict[str, float]:
        return {
            "TorqueAct": max(-400.0, min(400.0, self.torque_nm)),
            "MotorSpeed": max(-15000.0, min(15000.0, self.speed_rpm)),
            "DcCurrent": max(-800.0, min(800.0, self.dc_current_a)),
            "InvState": self.state,
        }

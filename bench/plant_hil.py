"""The plant with external ECUs: :class:`HilPlant` wraps :class:`bench.plant.model.Plant`.

Per step the plant node does::

    hil_in = hil.step(t, frames, hil_plant.signals())     # bench.hil.HilNode
    state = hil_plant.step(dt, v_ref_mps, f_ext_n, i_aux_a, hil_in)

* ``hil_in.safe`` (a fault, or an ECU not seen yet): the plant's safe step — zero motor
  torque (:meth:`Plant.safe_step`).
* ``hil_in.battery_limits`` (an external BMS): the step's discharge and charge power and
  current limits are the BMS's instead of the plant's tables, and the plant's own SOC
  window does not cut power (the BMS decides). Applied by replacing the limit fields of
  the plant's packed parameters for that step only (``Plant._pk`` ``pdis``/``pchg``/
  ``i_dis_max``/``i_chg_max``/``soc_min``/``soc_max``).
* ``hil_in.motor`` (an external inverter) needs the plant's step to take the inverter's
  torque and DC current in place of its motor and inverter model. :class:`HilPlant`
  passes ``motor_override=MotorActuals`` to ``Plant.step`` when that accepts it, and
  refuses at construction otherwise (:class:`~bench.errors.SessionError`), rather than
  pretending.
"""

from __future__ import annotations

import inspect
import math

from bench.errors import SessionError
from bench.hil import BatteryLimits, HilInputs, PlantSignals


def supports_motor_override(plant) -> bool:
    """True when ``plant.step`` takes ``motor_override`` (the external-inverter hook)."""
    try:
        return "motor_override" in inspect.signature(plant.step).parameters
    except (TypeError, ValueError):
        return False


class HilPlant:
    """A plant whose battery limits and/or motor come from external ECUs.

    :param plant: a :class:`bench.plant.model.Plant`.
    :param external_motor: the session makes the motor an external inverter.
    :raises SessionError: an external inverter, but the plant's step has no ``motor_override``.
    """

    def __init__(self, plant, *, external_motor: bool = False) -> None:
        if external_motor and not supports_motor_override(plant):
            raise SessionError(
                "this plant cannot use an external inverter yet: bench.plant.model.Plant.step needs a "
                "motor_override=MotorActuals(torque_nm, speed_rpm, dc_current_a) argument"
            )
        self.plant = plant
        self.external_motor = external_motor
        self.safe_steps = 0

    def signals(self) -> PlantSignals:
        """What the external ECUs get from the simulated powertrain now."""
        st = self.plant.state
        return PlantSignals(
            pack_current_a=st.i_batt_a,
            pack_voltage_v=st.v_batt_v,
            cell_temp_c=self.plant.params.battery.cell_temp_c,
            torque_req_nm=st.t_motor_nm,
            motor_speed_rpm=st.motor_speed_radps * 30.0 / math.pi,
        )

    def step(self, dt_s: float, v_ref_mps: float, f_ext_n: float, i_aux_a: float, hil_in: HilInputs):
        """One plant step with the external ECUs' inputs; returns the plant's state."""
        p = self.plant
        if hil_in.safe:
            self.safe_steps += 1
            return p.safe_step(dt_s)
        saved = p._pk
        if hil_in.battery_limits is not None:
            p._pk = _with_limits(saved, hil_in.battery_limits)
        try:
            if self.external_motor and hil_in.motor is not None:
                return p.step(dt_s, v_ref_mps, f_ext_n, i_aux_a, motor_override=hil_in.motor)
            return p.step(dt_s, v_ref_mps, f_ext_n, i_aux_a)
        finally:
            p._pk = saved


def _const(v: float) -> tuple:
    """A packed 1-D table (x0, 1/dx, n, values) equal to ``v`` everywhere."""
    return (0.0, 1.0, 2, (float(v), float(v)))


def _with_limits(pk, lim: BatteryLimits):
    """Packed plant parameters with the BMS's limits in place of the plant's own."""
    big = 1e9  # "no current limit" when the BMS gives only power limits
    return pk._replace(
        pdis=_const(lim.max_discharge_w), pchg=_const(lim.max_charge_w),
        i_dis_max=min(lim.max_discharge_a, big), i_chg_max=min(lim.max_charge_a, big),
        soc_min=-1.0, soc_max=2.0,
    )

"""What external ECUs give the plant for one step (:meth:`bench.plant.model.Plant.step`).

:class:`BatteryLimits` comes from an external BMS, :class:`MotorActuals` from an external
inverter controller (read off the bus by :mod:`bench.hil.adapters`).
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class BatteryLimits:
    """What the BMS allows now; positive magnitudes [W], [A] (``inf``: no current limit)."""

    max_discharge_w: float
    max_charge_w: float
    max_discharge_a: float = float("inf")
    max_charge_a: float = float("inf")


ZERO_LIMITS = BatteryLimits(0.0, 0.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class MotorActuals:
    """What the inverter reports: shaft torque [Nm], speed [rpm], DC current [A] (+ = drawn).

    The plant uses ``torque_nm`` and ``dc_current_a``; ``speed_rpm`` is the inverter's measurement
    of the shaft the plant itself turns (the rig holds it at the plant's speed), kept for logs.
    """

    torque_nm: float
    speed_rpm: float
    dc_current_a: float

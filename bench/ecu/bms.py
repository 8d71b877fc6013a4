"""An emulated battery management system (BMS).

It does what a real BMS does with the sensor values the bench gives it (``BMS_PackMeas``):
counts coulombs from its own initial SOC (so its SOC drifts from the plant's if their
capacities or starting points differ, as a real BMS's would), and allows discharge and
charge power and current from its own derating rules (SOC window and cell temperature).
Without fresh measurements for 3 cycles it goes to FAULT and allows nothing — the
Battery-Emulator pattern (zero limits when the battery goes missing).
"""

from __future__ import annotations

import dataclasses

from bench.core.errors import ParameterError
from bench.ecu.base import EcuEmulator

INIT, STANDBY, RUN, DERATE, FAULT = range(5)


@dataclasses.dataclass(frozen=True)
class BmsParams:
    """The emulated BMS's own parameters (defaults: a 24 kWh, ~360 V pack of the C30's era).

    :raises ParameterError: a value outside its physical range.
    """

    capacity_ah: float = 66.0
    soc0_pct: float = 80.0
    max_discharge_kw: float = 90.0
    max_charge_kw: float = 40.0
    max_discharge_a: float = 300.0
    max_charge_a: float = 120.0
    soc_min_pct: float = 10.0  # no discharge at or below
    soc_derate_low_pct: float = 20.0  # full discharge power above
    soc_derate_high_pct: float = 80.0  # full charge power below
    soc_max_pct: float = 90.0  # no charge at or above
    temp_derate_c: float = 45.0  # full power below
    temp_max_c: float = 60.0  # nothing at or above

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not v == v:
                raise ParameterError(f"BMS parameter {f.name} is NaN")
        if self.capacity_ah <= 0:
            raise ParameterError("BMS parameter capacity_ah must be > 0")
        if not 0 <= self.soc0_pct <= 100:
            raise ParameterError("BMS parameter soc0_pct must be within 0..100")
        if not self.soc_min_pct < self.soc_derate_low_pct <= self.soc_derate_high_pct < self.soc_max_pct:
            raise ParameterError(
                "BMS parameters need soc_min_pct < soc_derate_low_pct <= soc_derate_high_pct < soc_max_pct"
            )
        if not self.temp_derate_c < self.temp_max_c:
            raise ParameterError("BMS parameters need temp_derate_c < temp_max_c")


def _ramp(x: float, x0: float, x1: float) -> float:
    """0 at x0, 1 at x1, linear between, clamped (x0 > x1 allowed: falling ramp)."""
    f = (x - x0) / (x1 - x0)
    return 0.0 if f < 0 else 1.0 if f > 1 else f


class BmsEmulator(EcuEmulator):
    """BMS: reads ``BMS_PackMeas``; sends ``BMS_Status`` and ``BMS_Limits``."""

    node = "BMS"
    main_message = "BMS_Status"
    main_signal = "SOC"

    def __init__(self, db, tx, *, params: BmsParams = BmsParams(), **kw) -> None:
        super().__init__(db, tx, **kw)
        self.p = params
        self.soc_pct = params.soc0_pct
        self.current_a = 0.0
        self.voltage_v = 0.0
        self.temp_c = 25.0
        self._t_last: float | None = None
        self.state = INIT

    def on_input(self, name: str, values: dict[str, float], t: float) -> None:
        self.current_a = values["PackCurrent"]
        self.voltage_v = values["PackVoltage"]
        self.temp_c = values["CellTemp"]

    def update(self, t: float) -> None:
        fresh = self.input_fresh("BMS_PackMeas", t)
        if self._t_last is not None and fresh:
            dt = t - self._t_last
            self.soc_pct -= 100.0 * self.current_a * dt / 3600.0 / self.p.capacity_ah
            self.soc_pct = min(100.0, max(0.0, self.soc_pct))
        self._t_last = t
        if not fresh:
            self.state = FAULT if "BMS_PackMeas" in self.last_input_t else INIT
        else:
            dis, chg = self._derate()
            self.state = RUN if dis >= 1.0 and chg >= 1.0 else DERATE

    def _derate(self) -> tuple[float, float]:
        p = self.p
        temp = _ramp(self.temp_c, p.temp_max_c, p.temp_derate_c)
        dis = _ramp(self.soc_pct, p.soc_min_pct, p.soc_derate_low_pct) * temp
        chg = _ramp(self.soc_pct, p.soc_max_pct, p.soc_derate_high_pct) * temp
        return dis, chg

    def values(self, name: str, t: float) -> dict[str, float]:
        if name == "BMS_Status":
            return {
                "BmsState": self.state,
                "SOC": self.soc_pct,
                "PackVoltage": min(max(self.voltage_v, 0.0), 800.0),
                "PackCurrent": min(max(self.current_a, -1500.0), 1500.0),
                "CellTempMax": min(max(self.temp_c, -40.0), 100.0),
            }
        dis, chg = self._derate() if self.state in (RUN, DERATE) else (0.0, 0.0)
        p = self.p
        return {
            "MaxDischargePower": p.max_discharge_kw * dis,
            "MaxChargePower": p.max_charge_kw * chg,
            "MaxDischargeCurrent": p.max_discharge_a * dis,
            "MaxChargeCurrent": p.max_charge_a * chg,
        }

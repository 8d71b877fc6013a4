"""Li-ion battery (thesis 2.3.5 and A.2 "The battery block").

OCV = V_max − DOD_fact·(1 − SOC) (2.15); terminal V = OCV − R·i (2.16 with i + discharging);
R = R_cell(T)·cells_series/cells_parallel; SOC by coulomb counting from the capacity (2.13);
loss i²R (2.14); maximum charge and discharge power = min(table(SOC, T), V × current limit).
The model's SOC window is 10–90 % (thesis A.2): below ``soc_min`` no discharge power, above
``soc_max`` no charge power. SOC itself is not clamped (auxiliaries keep drawing), so the
energy books stay closed.
"""

from __future__ import annotations

from dataclasses import dataclass

from bench.plant.component_file import ComponentFile
from bench.plant.tables import Table1D, Table2D


@dataclass
class Battery:
    name: str
    path: str
    cells_series: int
    cells_parallel: int
    capacity_ah: float
    v_max_v: float
    dod_fact_v: float
    soc_min: float
    soc_max: float
    current_discharge_max_a: float
    current_charge_max_a: float
    r_cell: Table1D
    pwr_discharge_max: Table2D
    pwr_charge_max: Table2D
    cell_temp_c: float
    soc_initial: float

    @classmethod
    def load(cls, path, *, cell_temp_c: float | None, soc_initial: float, capacity_scale: float = 1.0) -> "Battery":
        f = ComponentFile(path, "battery")
        temp = f.scalar("cell_temp_default_c", default=25.0) if cell_temp_c is None else float(cell_temp_c)
        return cls(
            name=f.name, path=f.path,
            cells_series=int(f.scalar("cells_series", lo=1)), cells_parallel=int(f.scalar("cells_parallel", lo=1, default=1)),
            capacity_ah=f.scalar("capacity_usable_ah", lo=0.01) * capacity_scale,
            v_max_v=f.scalar("v_max_v", lo=1.0), dod_fact_v=f.scalar("dod_fact_v", lo=0.0),
            soc_min=f.scalar("soc_min", lo=0.0, hi=1.0, default=0.10), soc_max=f.scalar("soc_max", lo=0.0, hi=1.0, default=0.90),
            current_discharge_max_a=f.scalar("current_discharge_max_a", lo=0.0),
            current_charge_max_a=f.scalar("current_charge_max_a", lo=0.0),
            r_cell=f.table("r_cell_ohm", 1), pwr_discharge_max=f.table("pwr_discharge_max_w", 2),
            pwr_charge_max=f.table("pwr_charge_max_w", 2), cell_temp_c=temp, soc_initial=soc_initial,
        )

    @property
    def r_pack_ohm(self) -> float:
        """Pack resistance at the cell temperature [Ω]."""
        return float(self.r_cell(self.cell_temp_c)) * self.cells_series / self.cells_parallel

    def ocv_v(self, soc):
        """Open-circuit voltage (2.15) [V]."""
        return self.v_max_v - self.dod_fact_v * (1.0 - soc)

    def power_limits_w(self, soc: float, v_batt: float) -> tuple[float, float]:
        """(max discharge, max charge) power at the terminals [W], both >= 0."""
        pd = min(float(self.pwr_discharge_max(soc, self.cell_temp_c)), v_batt * self.current_discharge_max_a)
        pc = min(float(self.pwr_charge_max(soc, self.cell_temp_c)), v_batt * self.current_charge_max_a)
        return (pd if soc > self.soc_min else 0.0, pc if soc < self.soc_max else 0.0)

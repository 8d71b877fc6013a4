"""Chassis of the simulated vehicle (thesis A.2 "Chassis block").

F_ext (from the estimator, the bus or a CSV) acts on the body; the thesis turns it into a wheel
torque with the simulated vehicle's own wheel radius, which is the same as applying the force
to the body. Friction brakes give ``brake_fraction × brake_force_max_n``; wheel-axle drag is a
torque table of wheel speed (at 100 °C). Mass and inertias are the simulated vehicle's own.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.core.errors import ParameterError
from bench.plant.component_file import ComponentFile
from bench.plant.tables import Table1D


@dataclass
class Drag:
    name: str
    path: str
    torque_nm: Table1D  #: wheel-axle drag torque vs wheel speed [Nm]

    @classmethod
    def load(cls, path: str | Path) -> Drag:
        f = ComponentFile(path, "drag")
        t = f.table("torque_nm", 1)
        if np.any(t.y < 0):
            raise ParameterError(f"{f.path}: tables.torque_nm must be >= 0 (drag opposes rotation)")
        return cls(name=f.name, path=f.path, torque_nm=t)


@dataclass
class Chassis:
    """:param mass_kg: curb plus driver and load [kg]; :param wheel_inertia_kgm2: all wheels together."""

    mass_kg: float
    wheel_radius_m: float
    wheel_inertia_kgm2: float
    brake_force_max_n: float
    drag: Drag

    def equivalent_mass_kg(self, motor_side_inertia_kgm2: float, ratio: float) -> float:
        """Mass plus every inertia reflected to the body [kg] (rotating parts move with the wheel)."""
        r = self.wheel_radius_m
        return self.mass_kg + self.wheel_inertia_kgm2 / r**2 + motor_side_inertia_kgm2 * ratio**2 / r**2

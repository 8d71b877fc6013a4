"""The F_ext equation, once, for the offline driver and the real-time estimator (thesis 4.1).

``T_ext = T_prop − T_brake − m·r·dv/dt`` (4.3–4.4), ``F_ext = T_ext / r`` (4.5),
``T_brake = c·max(0, p − p_pushout)`` (4.6), with ``m`` (plus the rotating inertias of
:class:`DriveInertia`) and ``r`` those of the *logged* vehicle.

Propulsion torque at the wheel axle, electric (4.9): ``T_prop = T_motor·g·η`` while motoring
and ``T_motor·g/η`` while regenerating: η is applied in the direction of power flow, so the
gearbox always loses power. A diesel's ECU signal is already at the wheels (crank torque ×
ratio); its gearbox efficiency is applied the same way with ``g = 1``
(:func:`drivetrain_torque_nm`).

:func:`t_ext_nm` and :func:`f_ext_n` are plain arithmetic and take floats (the real-time path,
one call per 10 ms step) or numpy arrays (offline, a whole drive) with the same expression.
:func:`brake_torque_nm` and :func:`prop_torque_electric` branch, so they take a float down a
scalar path and an array down ``np.where``; both paths compute the same IEEE operations.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, TypeVar, overload

import numpy as np
import numpy.typing as npt

from bench.core.errors import ParameterError

if TYPE_CHECKING:
    from bench.codec.profile import VehicleProfile

__all__ = [
    "G_MPS2",
    "ROLLING_COEFF",
    "MOVING_KMH",
    "STOPPED_KMH",
    "DriveInertia",
    "brake_torque_nm",
    "drivetrain_torque_nm",
    "prop_torque_electric",
    "t_ext_nm",
    "f_ext_n",
    "mass_compensation_n",
    "electric_reduction",
]

Array = npt.NDArray[np.float64]
#: a float (the real-time path) or an array of float64 (offline); the same expression for both
FloatOrArray = TypeVar("FloatOrArray", float, Array)

G_MPS2 = 9.81
#: Rolling-resistance coefficient used for mass compensation (thesis 5.1.2: asphalt, ≈ 0.013).
ROLLING_COEFF = 0.013
#: Speed above which the vehicle counts as moving (F_ext 0 below; Table 5.1 statistics) [km/h].
MOVING_KMH = 1.0
#: Raw speed at or below which the wheels are taken as stopped (brake torque static) [km/h].
STOPPED_KMH = 0.05


def t_ext_nm(
    t_prop_nm: FloatOrArray, t_brake_nm: FloatOrArray, accel_mps2: FloatOrArray, m_eff_kg: float, wheel_radius_m: float
) -> FloatOrArray:
    """External torque at the wheel axle ``T_prop − T_brake − m·r·a`` [Nm] (thesis eq. 4.3–4.4)."""
    return t_prop_nm - t_brake_nm - m_eff_kg * wheel_radius_m * accel_mps2


def f_ext_n(t_ext: FloatOrArray, wheel_radius_m: float, mass_comp_n: FloatOrArray | float = 0.0) -> FloatOrArray:
    """External road load ``T_ext / r`` [N] (eq. 4.5), plus the mass compensation [N] (5.1.2)."""
    return t_ext / wheel_radius_m + mass_comp_n


def mass_compensation_n(mass_difference_kg: float | None) -> float:
    """Rolling resistance ``f_r·g·Δm`` of the simulated − logged mass difference [N] (thesis 5.1.2)."""
    return ROLLING_COEFF * G_MPS2 * float(mass_difference_kg) if mass_difference_kg else 0.0


@overload
def brake_torque_nm(p_bar: float, c_nm_per_bar: float, pushout_bar: float = 0.0) -> float: ...
@overload
def brake_torque_nm(p_bar: Array, c_nm_per_bar: float, pushout_bar: float = 0.0) -> Array: ...
def brake_torque_nm(p_bar: float | Array, c_nm_per_bar: float, pushout_bar: float = 0.0) -> float | Array:
    """Friction-brake torque ``c·max(0, p − p_pushout)`` [Nm] (4.6 with the push-out pressure).

    Below the push-out pressure the pistons only take up the pad clearance (and the sensor's
    noise around zero never becomes torque). Works on floats and arrays.
    """
    if isinstance(p_bar, float):
        return c_nm_per_bar * (p_bar - pushout_bar) if p_bar > pushout_bar else 0.0
    return c_nm_per_bar * np.maximum(np.asarray(p_bar, dtype=np.float64) - pushout_bar, 0.0)


@overload
def drivetrain_torque_nm(t_in_nm: float, eff: float) -> float: ...
@overload
def drivetrain_torque_nm(t_in_nm: Array, eff: float | Array) -> Array: ...
def drivetrain_torque_nm(t_in_nm: float | Array, eff: float | Array) -> float | Array:
    """Torque through a drivetrain part of efficiency ``eff``, in the direction of power flow [Nm].

    Driving (``T ≥ 0``): ``T·η``; overrun or regenerating: ``T/η``. Works on floats and arrays.
    """
    if isinstance(t_in_nm, float) and isinstance(eff, float):
        return t_in_nm * eff if t_in_nm >= 0.0 else t_in_nm / eff
    t = np.asarray(t_in_nm, dtype=np.float64)
    out: Array = np.where(t >= 0.0, t * eff, t / eff)
    return out


@overload
def prop_torque_electric(t_motor_nm: float, gear_ratio: float, trans_eff: float) -> float: ...
@overload
def prop_torque_electric(t_motor_nm: Array, gear_ratio: float, trans_eff: float | Array) -> Array: ...
def prop_torque_electric(t_motor_nm: float | Array, gear_ratio: float, trans_eff: float | Array) -> float | Array:
    """Wheel-axle torque from motor torque (4.9), η in the direction of power flow [Nm].

    Motoring (``T_motor ≥ 0``): ``T·g·η``; regenerating: ``T·g/η``. Works on floats and arrays.
    """
    if isinstance(t_motor_nm, float) and isinstance(trans_eff, float):
        return drivetrain_torque_nm(t_motor_nm * gear_ratio, trans_eff)
    return drivetrain_torque_nm(np.asarray(t_motor_nm, dtype=np.float64) * gear_ratio, trans_eff)


def electric_reduction(profile: VehicleProfile) -> tuple[float, float]:
    """An electric profile's ``(gear_ratio, trans_eff)``.

    :raises ParameterError: the profile lacks one (load_profile requires both for electric).
    """
    if profile.gear_ratio is None or profile.trans_eff is None:
        raise ParameterError(f"{profile.path}: an electric profile needs gear_ratio and trans_eff")
    return float(profile.gear_ratio), float(profile.trans_eff)


@dataclasses.dataclass(frozen=True)
class DriveInertia:
    """Rotating inertias of the logged car, which the thesis's m·a leaves out [kg·m²].

    ``wheels_kgm2``: all wheels with tyres (adds J/r² to the mass). ``drive_kgm2``: electric,
    the motor rotor and reduction input (adds J·(g/r)²); diesel, the crankshaft and flywheel,
    whose torque ``J·dω_e/dt`` is in the ECU's crank torque but never reaches the wheels.
    """

    wheels_kgm2: float = 0.0
    drive_kgm2: float = 0.0
    #: diesel: gearbox input shaft with the clutch disc, spun with the wheels through the engaged
    #: gear whatever the clutch does: adds ``J·(G/r)²`` to the mass while gear ``G`` is in
    gearbox_input_kgm2: float = 0.0

    @classmethod
    def of(cls, profile: VehicleProfile) -> DriveInertia:
        """The profile's ``inertia_kgm2`` (the logged car's), or none (the thesis's body mass only)."""
        ine = profile.inertia_kgm2
        return cls(*ine) if ine else cls()

    def effective_mass_kg(self, profile: VehicleProfile) -> float:
        """The mass in ``m·r·a`` [kg]: body, wheels ``J/r²`` and (electric) the rotor ``J·(g/r)²``."""
        r = float(profile.wheel_radius_m)
        m_eff = float(profile.mass_kg) + self.wheels_kgm2 / r**2
        if profile.kind == "electric":
            gear_ratio, _ = electric_reduction(profile)
            m_eff += self.drive_kgm2 * (gear_ratio / r) ** 2
        return m_eff

"""bench.estimator.fext: the F_ext equation, its scalar (real-time) and array (offline) forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.estimator.fext import (
    DriveInertia,
    brake_torque_nm,
    drivetrain_torque_nm,
    f_ext_n,
    mass_compensation_n,
    prop_torque_electric,
    t_ext_nm,
)
from fext_synth import load_profile


def test_efficiency_in_direction_of_power_flow():
    assert prop_torque_electric(100.0, 8.0, 0.95) == pytest.approx(760.0)
    assert prop_torque_electric(-100.0, 8.0, 0.95) == pytest.approx(-800.0 / 0.95)
    assert drivetrain_torque_nm(100.0, 0.9) == pytest.approx(90.0)
    assert drivetrain_torque_nm(-90.0, 0.9) == pytest.approx(-100.0)


def test_brake_torque_has_no_torque_below_the_pushout():
    assert brake_torque_nm(0.25, 64.9, 0.3) == 0.0
    assert brake_torque_nm(1.3, 64.9, 0.3) == pytest.approx(64.9)
    np.testing.assert_allclose(brake_torque_nm(np.array([0.0, 0.3, 2.3]), 10.0, 0.3), [0.0, 0.0, 20.0])
    assert brake_torque_nm(2.0, 10.0) == pytest.approx(20.0)


def test_equation_is_thesis_4_3_to_4_5():
    # T_ext = T_prop − T_brake − m·r·a, F_ext = T_ext / r (+ the mass compensation)
    assert t_ext_nm(600.0, 100.0, 0.5, 1800.0, 0.3) == pytest.approx(600.0 - 100.0 - 1800.0 * 0.3 * 0.5)
    assert f_ext_n(230.0, 0.3) == pytest.approx(230.0 / 0.3)
    assert f_ext_n(230.0, 0.3, 19.5) == pytest.approx(230.0 / 0.3 + 19.5)
    assert mass_compensation_n(150.0) == pytest.approx(0.013 * 9.81 * 150.0)
    assert mass_compensation_n(None) == 0.0 and mass_compensation_n(0.0) == 0.0


def test_offline_and_realtime_forms_agree():
    """The array form (offline, a whole drive) and the scalar form (real time, one step) agree to 1e-12."""
    rng = np.random.default_rng(7)
    n = 5000
    t_motor = rng.normal(0.0, 120.0, n)
    p_bar = rng.uniform(-0.5, 30.0, n)
    accel = rng.normal(0.0, 1.5, n)
    eff = rng.uniform(0.85, 0.98, n)
    m_eff, r, comp = 1934.6, 0.3067, mass_compensation_n(120.0)

    tp_a = prop_torque_electric(t_motor, 9.3, eff)
    tb_a = brake_torque_nm(p_bar, 64.9, 0.3)
    f_a = f_ext_n(t_ext_nm(tp_a, tb_a, accel, m_eff, r), r, np.full(n, comp))

    f_s = np.empty(n)
    for i in range(n):
        tp = prop_torque_electric(float(t_motor[i]), 9.3, float(eff[i]))
        tb = brake_torque_nm(float(p_bar[i]), 64.9, 0.3)
        assert isinstance(tp, float) and isinstance(tb, float)
        f_s[i] = f_ext_n(t_ext_nm(tp, tb, float(accel[i]), m_eff, r), r, comp)
    np.testing.assert_allclose(f_s, f_a, rtol=1e-12, atol=1e-12)
    d_a = drivetrain_torque_nm(t_motor, 0.93)
    d_s = np.array([drivetrain_torque_nm(float(x), 0.93) for x in t_motor])
    np.testing.assert_allclose(d_s, d_a, rtol=1e-12, atol=1e-12)


def test_effective_mass_adds_the_rotating_inertias():
    prof = load_profile("electric")
    r, g = prof.wheel_radius_m, prof.gear_ratio
    assert DriveInertia().effective_mass_kg(prof) == prof.mass_kg
    ine = DriveInertia(wheels_kgm2=3.6, drive_kgm2=0.041)
    assert ine.effective_mass_kg(prof) == pytest.approx(prof.mass_kg + 3.6 / r**2 + 0.041 * (g / r) ** 2)
    diesel = load_profile("diesel")
    # a diesel's crank inertia is in its ECU torque, not in the mass
    assert ine.effective_mass_kg(diesel) == pytest.approx(diesel.mass_kg + 3.6 / diesel.wheel_radius_m**2)
    assert DriveInertia.of(dataclasses.replace(prof, inertia_kgm2=(1.0, 2.0, 0.0))) == DriveInertia(1.0, 2.0, 0.0)

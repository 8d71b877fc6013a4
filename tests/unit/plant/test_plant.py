"""The electric powertrain plant: parameters, component behaviour, energy books."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from bench.core.errors import ParameterError
from bench.plant import kernel
from bench.plant.model import Plant
from bench.plant.offline import LOSS_KEYS, simulate_arrays
from bench.plant.params import PLANTS_DIR, load_plant
from bench.plant.tables import Table1D, Table2D
from plain_kernel import plain_kernel
from plant_files import copy_plant

ROOT = Path(__file__).resolve().parents[3]


def drive(duration_s=600.0, dt=0.1, seed=3, mass=1890.0):
    """A synthetic drive: stop-and-go plus cruise, ±2 % grade; F_ext = rolling + aero + grade."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s + dt / 2, dt)
    target = np.zeros(t.size)
    k = 0
    while k < t.size:
        seg = int(rng.uniform(15, 60) / dt)
        target[k : k + seg] = rng.choice([0.0, 30.0, 50.0, 80.0, 110.0]) / 3.6
        k += seg
    v = np.zeros(t.size)
    for i in range(1, t.size):
        v[i] = v[i - 1] + np.clip(target[i] - v[i - 1], -1.5 * dt, 1.2 * dt)
    grade = 0.02 * np.sin(2 * np.pi * t / 300.0)
    f = np.where(v > 0.05, 0.013 * mass * 9.81 + 0.5 * 1.2 * 0.28 * 2.18 * v**2 + mass * 9.81 * grade, 0.0)
    return t, v, f


def test_all_plants_load():
    for name in ("c30_electric", "v60_ev", "c30_range_extender"):
        p = load_plant(name)
        assert p.transmission.ratio == pytest.approx(9.3)
        assert p.battery.r_pack_ohm == pytest.approx(0.0042 * 96 / 4)
    assert load_plant("c30_range_extender").genset is not None
    assert load_plant("v60_ev").chassis.wheel_radius_m != load_plant("c30_electric").chassis.wheel_radius_m


def test_unknown_plant_lists_known():
    with pytest.raises(ParameterError, match="known: .*c30_electric"):
        load_plant("no_such_plant")


def test_non_monotonic_axis_names_file_and_key(tmp_path):
    plant = copy_plant(tmp_path)
    f = tmp_path / "components" / "brusa_hsm1_motor.yaml"
    doc = yaml.safe_load(f.read_text())
    doc["axes"]["battery_v"][3] = doc["axes"]["battery_v"][2]
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(
        ParameterError,
        match=r"brusa_hsm1_motor\.yaml: tables\.torque_tractive_max_nm: axis battery_v not strictly increasing at index 3",
    ):
        load_plant(plant)


def test_wrong_shape_and_missing_scalar(tmp_path):
    plant = copy_plant(tmp_path)
    f = tmp_path / "components" / "brusa_inverter.yaml"
    doc = yaml.safe_load(f.read_text())
    doc["tables"]["loss_w"]["values"].pop()
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(
        ParameterError,
        match=r"brusa_inverter\.yaml: tables\.loss_w: values have shape \(44, 45\), axes need \(45, 45\)",
    ):
        load_plant(plant)
    f = tmp_path / "components" / "c30e_reduction.yaml"
    doc = yaml.safe_load(f.read_text())
    del doc["scalars"]["ratio"]
    f.write_text(yaml.safe_dump(doc))
    shutil.copy(PLANTS_DIR / "components" / "brusa_inverter.yaml", tmp_path / "components" / "brusa_inverter.yaml")
    with pytest.raises(ParameterError, match=r"c30e_reduction\.yaml: missing scalar 'scalars\.ratio'"):
        load_plant(plant)


def test_plant_file_key_errors(tmp_path):
    plant = copy_plant(tmp_path)
    doc = yaml.safe_load(plant.read_text())
    doc["chassis"]["mass_kg"] = 1800
    plant.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError, match=r"p\.yaml: chassis\.mass_kg: unknown key"):
        load_plant(plant)
    del doc["chassis"]["mass_kg"]
    doc["components"]["battery"] = "components/nope.yaml"
    plant.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError, match=r"p\.yaml: components\.battery: file not found"):
        load_plant(plant)
    doc["components"]["battery"] = "components/brusa_inverter.yaml"
    plant.write_text(yaml.safe_dump(doc))
    with pytest.raises(
        ParameterError, match=r"brusa_inverter\.yaml: key 'component' is 'inverter', this slot needs 'battery'"
    ):
        load_plant(plant)


def test_overrides_validated_and_applied(c30):
    p = c30.with_overrides({"motor.torque_scale": 0.8, "chassis.mass_curb_kg": 1800})
    assert p.motor.torque_scale == 0.8
    assert p.motor.torque_tractive_max_nm(100.0, 360.0) == pytest.approx(
        0.8 * c30.motor.torque_tractive_max_nm(100.0, 360.0)
    )
    assert p.chassis.mass_kg == pytest.approx(c30.chassis.mass_kg + 65)
    with pytest.raises(ParameterError, match="override 'motor.torq': unknown key"):
        c30.with_overrides({"motor.torq": 1})
    with pytest.raises(ParameterError, match=r"motor\.torque_scale = 50 outside"):
        c30.with_overrides(["motor.torque_scale=50"])


def test_tables_clamp_and_bilinear():
    t = Table1D([0, 1, 3], [0, 10, 30])
    assert t(-1) == 0 and t(5) == 30 and t(2) == pytest.approx(20)
    t2 = Table2D([0, 1], [0, 2], [[0, 2], [1, 3]])
    assert t2(0.5, 1.0) == pytest.approx(1.5)
    u = t2.uniform()
    tab = np.array([u.x0, u.inv_dx, u.nx, u.y0, u.inv_dy, u.ny, *u.values])
    assert kernel._l2(tab, 0, 0.25, 1.5) == pytest.approx(float(t2(0.25, 1.5)))
    # non-uniform axes are resampled; values at the breakpoints are kept
    t3 = Table1D([0, 1, 10], [0, 1, 2]).uniform()
    tab = np.array([0.0, 0.0, t3.x0, t3.inv_dx, len(t3.values), *t3.values])  # at offset 2
    assert kernel._l1(tab, 2, 1.0) == pytest.approx(1.0)
    assert kernel._l1(tab, 2, -5.0) == 0.0 and kernel._l1(tab, 2, 50.0) == pytest.approx(2.0)


def test_battery_equations(c30):
    b = c30.battery
    assert b.ocv_v(1.0) == pytest.approx(393.6)
    assert b.ocv_v(0.0) == pytest.approx(393.6 - 62.4)
    # coulomb-counted usable energy of the linear OCV equals the stated 22.7 kWh
    assert b.capacity_ah * (b.ocv_v(0.0) + b.ocv_v(1.0)) / 2 == pytest.approx(22_700, rel=1e-4)
    cold = c30.with_overrides({"battery.cell_temp_c": -20}).battery
    assert cold.r_pack_ohm == pytest.approx(4.0 * b.r_pack_ohm)
    pd, pc = b.power_limits_w(0.5, 360.0)
    assert pd == pytest.approx(min(100e3, 360 * 300)) and pc == pytest.approx(min(60e3, 360 * 200))
    assert b.power_limits_w(0.05, 340.0)[0] == 0.0 and b.power_limits_w(0.95, 390.0)[1] == 0.0


def test_driver_anti_windup(c30):
    p = c30.with_overrides({"driver.kp_per_radps": 1.0, "driver.ki_per_rad": 10.0})
    plant = Plant(p)
    for _ in range(100):
        s = plant.step(0.01, 40.0, 0.0)  # 40 m/s asked from rest: saturated throughout
    assert s.pedal == 1.0 and plant._st[kernel.S_DRIVER_INTEG] == 0.0  # saturated from the first step: no wind-up
    plant._st[kernel.S_DRIVER_INTEG] = 0.5
    plant.step(0.01, s.v_mps - 0.2 * c30.chassis.wheel_radius_m, 0.0)  # a small negative error: integrates down
    assert plant._st[kernel.S_DRIVER_INTEG] < 0.5


@pytest.mark.parametrize("name", ["c30_electric", "v60_ev"])
def test_energy_balance_closes_and_tracks(name):
    p = load_plant(name)
    t, v, f = drive()
    r = simulate_arrays(p, t, v, f, 8.0, soc_initial=0.8)
    assert r.balance_error_pct < 1e-6  # the brief asks 0.1 %; the books close to rounding error
    assert r.speed_rms_kmh < 0.5
    e = r.energies_j
    for k in LOSS_KEYS[:7]:
        assert e[k] >= 0.0, k
    assert e["regen_dc_j"] > 0.0 and e["brake_loss_j"] > 0.0
    # SOC drop is the coulomb count of the battery current
    assert r.soc_initial - r.soc_final == pytest.approx(
        e["batt_chem_j"]
        / (p.battery.capacity_ah * 3600)
        / np.mean(p.battery.ocv_v(np.array([r.soc_initial, r.soc_final]))),
        rel=2e-3,
    )
    # aux energy is the pack voltage times the aux current
    assert e["aux_j"] == pytest.approx(8.0 * np.mean(r.history["v_batt_v"]) * r.duration_s, rel=5e-3)


def test_heavier_body_costs_more_energy(c30):
    t, v, f = drive(seed=5)
    e1 = simulate_arrays(c30, t, v, f).energies_j["batt_chem_j"]
    e2 = simulate_arrays(c30.with_overrides({"chassis.mass_extra_kg": 300}), t, v, f).energies_j["batt_chem_j"]
    assert e2 > e1 * 1.01


def test_no_regeneration_at_high_soc(c30):
    t, v, f = drive(duration_s=300.0, seed=7)
    high = simulate_arrays(c30, t, v, f, soc_initial=0.99)
    assert high.soc_final > 0.9
    assert high.energies_j["regen_dc_j"] == 0.0
    low = simulate_arrays(c30, t, v, f, soc_initial=0.5)
    assert low.energies_j["regen_dc_j"] > 0.0
    assert high.energies_j["brake_loss_j"] > 2 * low.energies_j["brake_loss_j"]


def test_no_traction_below_soc_min(c30):
    t = np.arange(0, 60.0, 0.1)
    v = np.minimum(t, 20.0)
    r = simulate_arrays(c30, t, v, np.full(t.size, 300.0), soc_initial=0.09)
    assert r.energies_j["motor_dc_j"] == 0.0
    assert r.history["v_mps"].max() < 0.5


def test_discharge_power_limit_holds(c30):
    # full throttle from rest at 12 % SOC: the pack's 40-ish kW limit, not the motor's 82 kW, bounds the power
    t = np.arange(0, 30.0, 0.1)
    r = simulate_arrays(
        c30, t, np.where(t < 0.05, 0.0, 30.0), np.full(t.size, 300.0), soc_initial=0.12, record_dt_s=0.01
    )
    h = r.history
    p_term = h["v_batt_v"] * h["i_batt_a"]
    lim = np.interp(h["soc"], [0.1, 0.5], [40e3, 100e3])
    assert p_term.max() <= lim.max() * 1.02
    assert p_term.max() > 0.8 * lim.min()


def test_no_losses_below_500_rpm(c30):
    t = np.arange(0, 60.0, 0.1)
    v = np.full(t.size, 1.0)  # 1 m/s: wheel 3.3 rad/s, motor 30 rad/s < 52 rad/s
    r = simulate_arrays(c30, t, v, np.full(t.size, 250.0))
    assert r.energies_j["motor_loss_j"] == 0.0 and r.energies_j["inverter_loss_j"] == 0.0
    assert r.energies_j["motor_dc_j"] > 0.0


def test_range_extender_runs_genset_and_balances():
    p = load_plant("c30_range_extender")
    t, v, f = drive(duration_s=900.0)
    r = simulate_arrays(p, t, v, f, 10.0, soc_initial=0.305)
    e = r.energies_j
    assert e["fuel_g"] > 0 and e["engine_loss_j"] > 0 and e["generator_loss_j"] > 0
    assert r.history["gen_on"].max() == 1.0
    assert r.balance_error_pct < 1e-6
    bsfc_g_per_kwh = e["fuel_g"] / ((e["fuel_j"] - e["engine_loss_j"]) / 3.6e6)
    assert 200 < bsfc_g_per_kwh < 300


def test_stepper_matches_offline(c30):
    t, v, f = drive(duration_s=60.0)
    r = simulate_arrays(c30, t, v, f, 3.0, dt_s=0.1, record_dt_s=0.1)
    plant = Plant(c30)
    plant._st[0] = v[0]
    for k in range(len(t) - 1):
        s = plant.step(0.1, v[k], f[k], 3.0)
    # offline interpolates inputs linearly between samples; at dt == input spacing both use sample k
    assert s.soc == pytest.approx(r.soc_final, abs=1e-12)
    assert s.v_mps == pytest.approx(r.history["v_mps"][-1], abs=1e-12)


def test_nan_input_is_named(c30):
    t = np.arange(0, 10.0, 0.1)
    f = np.zeros(t.size)
    f[42] = math.nan
    with pytest.raises(ParameterError, match="f_ext_n is NaN or infinite at sample 42"):
        simulate_arrays(c30, t, np.ones(t.size), f)


def test_batch_matches_scalar(c30):
    from bench.plant.batch import simulate_batch

    t, v, f = drive(duration_s=90.0, seed=11)
    variants = [
        c30,
        c30.with_overrides({"motor.torque_scale": 0.8}),
        c30.with_overrides({"chassis.mass_extra_kg": 250}),
    ]
    b = simulate_batch(variants, t, v, f, 4.0, soc_initial=0.7, dt_s=0.05)
    for j, p in enumerate(variants):
        r = simulate_arrays(p, t, v, f, 4.0, soc_initial=0.7, dt_s=0.05)
        assert b.soc_final[j] == pytest.approx(r.soc_final, abs=1e-12)
        for k in ("batt_chem_j", "motor_loss_j", "brake_loss_j", "ext_work_j"):
            assert b.energies_j[k][j] == pytest.approx(r.energies_j[k], rel=1e-9, abs=1e-6)
    assert b.balance_error_pct.max() < 1e-6


def test_batch_runs_variants_on_different_grids(tmp_path, c30):
    from bench.plant.batch import simulate_batch

    plant = copy_plant(tmp_path)
    f = tmp_path / "components" / "c30e_axle_drag_100c.yaml"
    doc = yaml.safe_load(f.read_text())
    doc["axes"]["wheel_speed_radps"] = [x * 2 for x in doc["axes"]["wheel_speed_radps"]]
    doc["axes"]["wheel_speed_radps"].append(doc["axes"]["wheel_speed_radps"][-1] * 1.5)
    for name in doc["tables"]:
        doc["tables"][name]["values"].append(doc["tables"][name]["values"][-1])
    f.write_text(yaml.safe_dump(doc))
    t, v, fe = drive(duration_s=120.0, seed=13)
    variants = [c30, load_plant(plant)]
    b = simulate_batch(variants, t, v, fe, 2.0, soc_initial=0.7)
    for j, p in enumerate(variants):
        r = simulate_arrays(p, t, v, fe, 2.0, soc_initial=0.7)
        assert b.soc_final[j] == pytest.approx(r.soc_final, abs=1e-12)
        assert b.energies_j["drag_loss_j"][j] == pytest.approx(r.energies_j["drag_loss_j"], rel=1e-12)
    assert b.energies_j["drag_loss_j"][0] != pytest.approx(b.energies_j["drag_loss_j"][1], rel=1e-3)


def test_compiled_and_plain_python_step_are_equal(c30):
    from bench.plant.batch import simulate_batch

    t, v, f = drive(duration_s=120.0, seed=13)
    variants = [c30, c30.with_overrides({"motor.torque_scale": 0.9})]
    a = simulate_arrays(c30, t, v, f, 4.0, soc_initial=0.7)
    nb = simulate_batch(variants, t, v, f, 4.0, soc_initial=0.7)
    with plain_kernel():
        b = simulate_arrays(c30, t, v, f, 4.0, soc_initial=0.7)
        pb = simulate_batch(variants, t, v, f, 4.0, soc_initial=0.7)
    assert b.soc_final == a.soc_final and b.energies_j == a.energies_j
    assert all(np.array_equal(a.history[k], b.history[k]) for k in a.history)
    assert np.array_equal(nb.soc_final, pb.soc_final) and np.array_equal(nb.speed_rms_kmh, pb.speed_rms_kmh)
    assert nb.soc_final[0] == a.soc_final

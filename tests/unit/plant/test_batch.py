"""The batch (every variant through the one step function) against single runs on the paths the quick match test does not reach.

Power limits that bind (traction and regeneration), the range extender's genset, tables that
do not share a grid (each looked up on its own), a pack without resistance, mixed plants, the
optional RC branch (alone and mixed with R-only variants).
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.plant import kernel
from bench.plant.batch import simulate_batch
from bench.plant.offline import simulate_arrays
from bench.plant.params import load_plant
from plant_files import copy_plant, cycle

KEYS = (
    "batt_chem_j",
    "batt_terminal_j",
    "motor_loss_j",
    "inverter_loss_j",
    "transmission_loss_j",
    "battery_loss_j",
    "brake_loss_j",
    "drag_loss_j",
    "aux_j",
    "ext_work_j",
    "regen_dc_j",
    "motor_dc_j",
    "fuel_g",
    "fuel_j",
    "engine_loss_j",
    "generator_loss_j",
    "battery_rc_loss_j",
)


def hard_drive(duration_s=80.0, dt=0.1):
    """Full-throttle launches to 120 km/h and hard stops, uphill: the battery's limits bind."""
    return cycle(duration_s, 40.0, 20.0, 3.0, 33.0, 5.0, f_extra_n=1500.0, dt=dt)


def assert_same(b, variants, t, v, f, i_aux, soc0, dt_s):
    for j, p in enumerate(variants):
        r = simulate_arrays(p, t, v, f, i_aux, soc_initial=soc0, dt_s=dt_s)
        assert b.soc_final[j] == pytest.approx(r.soc_final, abs=1e-12)
        assert b.dist_m[j] == pytest.approx(r.dist_m, rel=1e-9)
        for k in KEYS:
            assert b.energies_j[k][j] == pytest.approx(r.energies_j[k], rel=1e-9, abs=1e-6), k
    assert b.balance_error_pct.max() < 1e-6


@pytest.mark.parametrize("soc0", [0.12, 0.89])
def test_power_limits_bind_same_as_scalar(soc0):
    # cold pack (low power limits) and a strong motor: traction limited near empty, regeneration near full
    c30 = load_plant("c30_electric")
    variants = [c30.with_overrides({"battery.cell_temp_c": -20.0, "motor.torque_scale": s}) for s in (1.5, 2.5)]
    variants.append(c30)
    t, v, f = hard_drive()
    b = simulate_batch(variants, t, v, f, 6.0, soc_initial=soc0, dt_s=0.02)
    # the limit binds: the cold pack's terminal power reaches its limit (discharge near empty, charge near full)
    r = simulate_arrays(variants[1], t, v, f, 6.0, soc_initial=soc0, dt_s=0.02, record_dt_s=0.02)
    h = r.history
    lims = np.array([variants[1].battery.power_limits_w(s, u) for s, u in zip(h["soc"], h["v_batt_v"])])
    p_w = h["v_batt_v"] * h["i_batt_a"]
    hit = p_w > 0.97 * lims[:, 0] if soc0 < 0.5 else -p_w > 0.97 * lims[:, 1]
    assert np.count_nonzero(hit & (np.abs(p_w) > 1e3)) > 10
    assert_same(b, variants, t, v, f, 6.0, soc0, 0.02)


def test_range_extender_genset_same_as_scalar():
    rex = load_plant("c30_range_extender")
    variants = [rex, rex.with_overrides({"genset.soc_on": 0.32, "genset.soc_off": 0.36})]
    t, v, f = hard_drive(120.0)
    b = simulate_batch(variants, t, v, f, 6.0, soc_initial=0.31, dt_s=0.05)
    assert np.all(b.energies_j["fuel_g"] > 0)
    assert_same(b, variants, t, v, f, 6.0, 0.31, 0.05)


def test_mixed_plants_same_as_scalar():
    variants = [
        load_plant("c30_electric"),
        load_plant("v60_ev"),
        load_plant("c30_electric", {"chassis.mass_extra_kg": 300}),
    ]
    t, v, f = hard_drive(60.0)
    b = simulate_batch(variants + variants[:1], t, v, f, 3.0, soc_initial=0.6, dt_s=0.01)
    assert_same(b, variants + variants[:1], t, v, f, 3.0, 0.6, 0.01)


def _edited_plant(tmp_path):

    def motor(doc):  # the regenerative torque on its own speed grid
        doc["axes"]["motor_speed_regen_radps"] = [x * 1.25 for x in doc["axes"]["motor_speed_radps"]]
        doc["tables"]["torque_regen_max_nm"]["axes"] = ["motor_speed_regen_radps", "battery_v"]

    def inverter(doc):  # inverter loss map on other speeds than the motor's
        doc["axes"]["motor_speed_radps"] = [x * 1.5 for x in doc["axes"]["motor_speed_radps"]]

    def battery(doc):  # charge power on its own SOC grid
        doc["axes"]["soc_charge"] = [x * 0.95 for x in doc["axes"]["soc"]]
        doc["tables"]["pwr_charge_max_w"]["axes"] = ["soc_charge", "cell_temp_c"]

    def drag(doc):  # drag on other wheel speeds than the transmission efficiency
        doc["axes"]["wheel_speed_radps"] = [x * 2 for x in doc["axes"]["wheel_speed_radps"]]

    return copy_plant(
        tmp_path,
        {
            "brusa_hsm1_motor.yaml": motor,
            "brusa_inverter.yaml": inverter,
            "enerdel_24kwh_battery.yaml": battery,
            "c30e_axle_drag_100c.yaml": drag,
        },
    )


def test_tables_on_their_own_grids_same_as_scalar(tmp_path):
    p = load_plant(_edited_plant(tmp_path))
    pk = kernel.pack(p)

    def grid(i, dim):  # a table's header (origin, 1/step, size per axis)
        o = int(pk.par[i])
        return tuple(pk.tab[o : o + 3 * dim])

    assert grid(kernel.P_TAB_TORQUE_TRACTION, 2) != grid(kernel.P_TAB_TORQUE_REGEN, 2)
    assert grid(kernel.P_TAB_LOSS_MOTOR, 2) != grid(kernel.P_TAB_LOSS_INVERTER, 2)
    assert grid(kernel.P_TAB_POWER_DISCHARGE, 1) != grid(kernel.P_TAB_POWER_CHARGE, 1)
    assert grid(kernel.P_TAB_EFFICIENCY, 1) != grid(kernel.P_TAB_DRAG, 1)
    variants = [p, p.with_overrides({"motor.torque_scale": 0.9})]
    t, v, f = hard_drive(60.0)
    for soc0 in (0.5, 0.88):
        b = simulate_batch(variants, t, v, f, 4.0, soc_initial=soc0, dt_s=0.05)
        assert_same(b, variants, t, v, f, 4.0, soc0, 0.05)


def test_pack_without_resistance_same_as_scalar(tmp_path):
    def no_r(doc):
        doc["tables"]["r_cell_ohm"]["values"] = [0.0 for _ in doc["tables"]["r_cell_ohm"]["values"]]

    dst = copy_plant(tmp_path, {"enerdel_24kwh_battery.yaml": no_r})
    variants = [load_plant(dst), load_plant("c30_electric")]
    assert variants[0].battery.r_pack_ohm == 0.0
    t, v, fe = hard_drive(40.0)
    b = simulate_batch(variants, t, v, fe, 4.0, soc_initial=0.6, dt_s=0.05)
    assert np.all(np.isfinite(b.soc_final))
    assert_same(b, variants, t, v, fe, 4.0, 0.6, 0.05)


RC = {"battery.rc_r1_ratio": 0.5, "battery.rc_tau_s": 30.0}


@pytest.mark.parametrize("soc0", [0.12, 0.6, 0.89])
def test_rc_branch_same_as_scalar(soc0):
    # RC variants beside R-only ones (which skip nothing: they run the RC arithmetic with R1 = 0),
    # a cold pack whose limits bind, and a scaled R0
    c30 = load_plant("c30_electric")
    variants = [
        c30.with_overrides(RC),
        c30,
        c30.with_overrides({**RC, "battery.cell_temp_c": -20.0, "motor.torque_scale": 2.0}),
        c30.with_overrides({"battery.r0_scale": 1.3, "battery.rc_r1_ratio": 1.2, "battery.rc_tau_s": 5.0}),
    ]
    t, v, f = hard_drive()
    b = simulate_batch(variants, t, v, f, 6.0, soc_initial=soc0, dt_s=0.02)
    assert np.all(b.energies_j["battery_rc_loss_j"][[0, 2, 3]] > 0) and b.energies_j["battery_rc_loss_j"][1] == 0.0
    assert_same(b, variants, t, v, f, 6.0, soc0, 0.02)


def test_rc_only_batch_same_as_scalar():
    c30 = load_plant("c30_electric")
    variants = [c30.with_overrides(RC), c30.with_overrides({**RC, "battery.rc_tau_s": 90.0})]
    t, v, f = hard_drive(60.0)
    b = simulate_batch(variants, t, v, f, 3.0, soc_initial=0.7, dt_s=0.01)
    assert_same(b, variants, t, v, f, 3.0, 0.7, 0.01)

"""The plant battery's optional RC branch, R0 scale and OCV offset: physics, books, validation, engines."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from bench.core.errors import ParameterError
from bench.plant import kernel
from bench.plant.model import Plant
from bench.plant.offline import LOSS_KEYS, simulate_arrays
from bench.plant.params import load_plant
from plain_kernel import plain_kernel
from plant_files import copy_plant, cycle

RC = {"battery.rc_r1_ratio": 0.5, "battery.rc_tau_s": 20.0}


def stop_and_go(duration_s=240.0, dt=0.1):
    return cycle(duration_s, 60.0, 25.0, 1.5, 20.0, 2.0, dt=dt)


def test_without_rc_keys_the_r_only_model_exactly(c30):
    # an RC branch of zero resistance, whatever its time constant, is the thesis's model to the bit
    t, v, f = stop_and_go()
    a = simulate_arrays(c30, t, v, f, 6.0, soc_initial=0.7)
    b = simulate_arrays(
        c30.with_overrides({"battery.rc_r1_ratio": 0.0, "battery.rc_tau_s": 7.0}), t, v, f, 6.0, soc_initial=0.7
    )
    assert a.soc_final == b.soc_final
    assert a.energies_j == b.energies_j
    assert a.energies_j["battery_rc_loss_j"] == 0.0


def test_current_step_relaxes_with_the_time_constant(c30):
    # standing still, a constant 60 A auxiliary load: the terminal voltage drops by R0·i at once,
    # then by R1·i·(1 − exp(−t/τ)) more
    p = c30.with_overrides({**RC, "battery.r0_scale": 1.2})
    b = p.battery
    r0 = b.r_pack_ohm
    assert r0 == pytest.approx(1.2 * 0.0042 * 96 / 4)
    assert b.r1_pack_ohm == pytest.approx(0.5 * r0)
    plant = Plant(p)
    plant._st[1] = 0.6
    i = 60.0
    volts = {}
    for k in range(1, 6001):
        s = plant.step(0.01, 0.0, 0.0, i)
        if k in (1, 2000, 6000):
            volts[k] = (s.v_batt_v, b.ocv_v(s.soc), s.i_batt_a)
    for k, (vb, ocv, ib) in volts.items():
        assert ib == pytest.approx(i)
        t_s = (k - 1) * 0.01  # the RC voltage in step k is the one at its start
        expect = ocv - r0 * i - b.r1_pack_ohm * i * (1.0 - math.exp(-t_s / 20.0))
        assert vb == pytest.approx(expect, abs=2e-3)  # the OCV moved by the step's own SOC change only
    assert volts[1][0] - volts[6000][0] > 0.9 * b.r1_pack_ohm * i


def test_books_close_with_the_rc_loss(c30):
    t, v, f = stop_and_go()
    base = simulate_arrays(c30, t, v, f, 6.0, soc_initial=0.7)
    r = simulate_arrays(c30.with_overrides(RC), t, v, f, 6.0, soc_initial=0.7)
    assert "battery_rc_loss_j" in LOSS_KEYS
    assert r.energies_j["battery_rc_loss_j"] > 0.0
    assert r.balance_error_pct < 1e-9
    # the same load through a sagging voltage takes more current: more charge, more chemical energy
    assert r.soc_final < base.soc_final
    assert r.energies_j["batt_chem_j"] > base.energies_j["batt_chem_j"]


def test_ocv_offset_shifts_the_open_circuit_voltage(c30):
    p = c30.with_overrides({"battery.ocv_offset_v": -2.0})
    assert p.battery.ocv_v(0.5) == pytest.approx(c30.battery.ocv_v(0.5) - 2.0)
    st = kernel.initial_state(kernel.pack(p), p.battery.soc_initial)
    assert st[kernel.S_V_BATT_V] == pytest.approx(p.battery.ocv_v(p.battery.soc_initial))
    t, v, f = stop_and_go(60.0)
    assert (
        simulate_arrays(p, t, v, f, 6.0, soc_initial=0.7).soc_final
        < simulate_arrays(c30, t, v, f, 6.0, soc_initial=0.7).soc_final
    )


def test_realtime_step_matches_the_offline_loop_with_rc(c30):
    p = c30.with_overrides(RC)
    a = Plant(p)
    ref = np.array(
        [min(2.0 * k * 0.01, 24.0) if k < 2000 else max(0.0, 24.0 - 4.0 * (k - 2000) * 0.01) for k in range(3001)]
    )
    for k in range(3000):
        a.step(0.01, float(ref[k]), 200.0, 5.0)
    pk = kernel.pack(p)
    st = kernel.initial_state(pk, p.battery.soc_initial)
    acc = np.zeros(kernel.N_ACC)
    n = ref.size
    kernel.run(pk, st, acc, ref, np.full(n, 200.0), np.full(n, 5.0), 0.01, 0.0, 0.01, 3000, 0, np.zeros((1, 12)))
    assert a._st[kernel.S_V_RC_V] != 0.0
    assert list(st) == pytest.approx(list(a._st), rel=1e-12, abs=1e-9)
    assert list(acc) == pytest.approx(list(a._acc), rel=1e-12, abs=1e-6)


def test_component_file_keys_and_plant_file_precedence(tmp_path):
    dst = copy_plant(tmp_path)
    f = tmp_path / "components" / "enerdel_24kwh_battery.yaml"
    doc = yaml.safe_load(f.read_text())
    doc["scalars"].update(rc_r1_ratio=0.4, rc_tau_s=30.0, r0_scale=1.1)
    f.write_text(yaml.safe_dump(doc))
    b = load_plant(dst).battery
    assert (b.rc_r1_ratio, b.rc_tau_s, b.r0_scale) == (0.4, 30.0, 1.1)
    b = load_plant(dst, {"battery.rc_tau_s": 45.0}).battery
    assert (b.rc_r1_ratio, b.rc_tau_s) == (0.4, 45.0)
    doc["scalars"]["rc_r1_ratio"] = -0.1
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError, match=r"enerdel_24kwh_battery.yaml: scalars.rc_r1_ratio"):
        load_plant(dst)


def test_rc_without_time_constant_is_refused(c30):
    with pytest.raises(ParameterError, match=r"c30_electric.yaml: battery rc_r1_ratio = 0.5 needs rc_tau_s"):
        load_plant("c30_electric", {"battery.rc_r1_ratio": 0.5})
    with pytest.raises(ParameterError, match=r"c30_electric.yaml: battery.rc_tau_s = 0 outside"):
        load_plant("c30_electric", {**RC, "battery.rc_tau_s": 0.0})
    with pytest.raises(ParameterError, match=r"battery.r0_scale = 0 outside"):
        load_plant("c30_electric", {"battery.r0_scale": 0.0})


def test_compiled_and_plain_python_with_rc(c30):
    p = c30.with_overrides(RC)
    t, v, f = stop_and_go(120.0)
    a = simulate_arrays(p, t, v, f, 4.0, soc_initial=0.7)
    with plain_kernel():
        b = simulate_arrays(p, t, v, f, 4.0, soc_initial=0.7)
    assert b.soc_final == a.soc_final
    assert b.energies_j["battery_rc_loss_j"] == pytest.approx(a.energies_j["battery_rc_loss_j"], rel=1e-9)
    assert np.allclose(a.history["v_batt_v"], b.history["v_batt_v"], atol=1e-9)
